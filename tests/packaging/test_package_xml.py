"""Every ROS package declares in its package.xml what its Python code imports.

On a ROS machine `rosdep install --from-paths .` installs a package's dependencies from its
package.xml alone; an import that is not declared there works in this repository's venv
and fails on a user's workspace. The imports are read from the sources (every ``import``
and ``from ... import`` statement, function-level ones included), not from a list.
"""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PACKAGE_XMLS = sorted(p for p in REPO.glob("*/package.xml")) + [REPO / "src/ipc_core/package.xml"]

# Python modules with a rosdep key (rosdistro's python.yaml), by import name.
ROSDEP_KEYS = {
    "numpy": "python3-numpy",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "numba": "python3-numba",
    "tqdm": "python3-tqdm",
    "pytest": "python3-pytest",
}
# Modules without a rosdep key: installed by pip from requirements.txt. A package that
# imports one says so in a comment of its package.xml that names the module and
# requirements.txt (the documented pip step).
PIP_ONLY = {"mujoco", "llvmlite", "rosbags", "imageio_ffmpeg"}
# Imported by the packaging tooling only, never at run time.
BUILD_ONLY = {"setuptools"}


def _is_ros_package(name: str) -> bool:
    return (name in {"rclpy", "rcl_interfaces", "builtin_interfaces", "rosidl_runtime_py",
                     "ament_index_python"}
            or name.endswith(("_msgs", "_srvs")))


def _imports(sources: list[Path]) -> set[str]:
    found: set[str] = set()
    for path in sources:
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                found.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found.add(node.module.split(".")[0])
    return found


def _declared(xml_path: Path) -> tuple[str, set[str], str]:
    root = ET.parse(xml_path).getroot()
    name = root.findtext("name")
    assert name, f"{xml_path}: no <name>"
    keys = {el.text.strip() for tag in ("depend", "exec_depend", "build_depend",
                                         "test_depend", "build_export_depend")
            for el in root.iter(tag) if el.text}
    return name, keys, xml_path.read_text()


@pytest.mark.parametrize("xml_path", PACKAGE_XMLS, ids=lambda p: p.parent.name)
def test_package_xml_declares_every_import(xml_path: Path) -> None:
    name, keys, text = _declared(xml_path)
    code_dir = xml_path.parent / name
    sources = sorted(code_dir.rglob("*.py"))
    assert sources, f"{xml_path}: no Python sources under {code_dir}"
    project = {_declared(p)[0] for p in PACKAGE_XMLS}
    missing: list[str] = []
    for module in sorted(_imports(sources)):
        if module in sys.stdlib_module_names or module == name or module in BUILD_ONLY:
            continue
        if module in project or _is_ros_package(module):
            if module not in keys:
                missing.append(f"<exec_depend>{module}</exec_depend>")
        elif module in ROSDEP_KEYS:
            if ROSDEP_KEYS[module] not in keys:
                missing.append(f"<exec_depend>{ROSDEP_KEYS[module]}</exec_depend>")
        elif module in PIP_ONLY:
            if not ("requirements.txt" in text and module in text):
                missing.append(f"a comment naming the pip dependency {module!r} "
                               "and requirements.txt")
        else:
            missing.append(f"{module!r}: no known rosdep key; add it to this test's tables")
    assert not missing, f"{xml_path.relative_to(REPO)} lacks: " + ", ".join(missing)


@pytest.mark.parametrize("xml_path", PACKAGE_XMLS, ids=lambda p: p.parent.name)
def test_package_license_matches_the_license_file(xml_path: Path) -> None:
    root = ET.parse(xml_path).getroot()
    licenses = [el.text for el in root.iter("license")]
    assert licenses == ["Apache-2.0"], licenses
    assert "Apache License" in (REPO / "LICENSE").read_text()[:200]
    setup_py = (xml_path.parent / "setup.py").read_text()
    assert 'license="Apache-2.0"' in setup_py
