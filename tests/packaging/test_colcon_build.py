"""The workspace builds with colcon into the layout that `ros2 run` expects.

`ros2 run <pkg> <exe>` finds a package through the ament resource index
(``share/ament_index/resource_index/packages/<pkg>``) and runs ``lib/<pkg>/<exe>``.
The build goes to a temporary directory; the repository itself is only read.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.packaging

REPO = Path(__file__).resolve().parents[2]
CORE_PACKAGE = "ipc_core"
NODE_PACKAGES = {
    "hand_sim_pkg": "hand_sim",
    "surface_normals_pkg": "surface_normals",
    "disturbance_pkg": "disturbance",
    "ipc_controller_pkg": "ipc_controller",
}
BRINGUP_PACKAGE = "ipc_bringup"
BRINGUP_EXECUTABLES = {"ipc_launch": "ipc_bringup.cli:main",
                       "ipc_dds_round_trip": "ipc_bringup.dds_round_trip:main"}
BRINGUP_MODULES = ("graph", "recorder", "bag_reader", "lockstep_bench", "dds_round_trip",
                   "experiments", "cli")
BUILD_TIMEOUT_S = 100.0


def _colcon_executable() -> Path:
    candidates = [REPO / ".venv" / "bin" / "colcon", Path(sys.executable).parent / "colcon"]
    which = shutil.which("colcon")
    if which:
        candidates.append(Path(which))
    for candidate in candidates:
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return candidate
    pytest.fail("colcon not found; run `make venv` (it installs colcon-core and colcon-ros)")


@pytest.fixture(scope="module")
def colcon_build(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Run one `colcon build` of the repository; return the build, install and log bases."""
    root = tmp_path_factory.mktemp("colcon")
    paths = {name: root / name for name in ("build", "install", "log")}
    colcon = _colcon_executable()
    env = dict(os.environ)
    # colcon runs `setup.py` with the interpreter it runs in; keep that interpreter (the
    # venv's) first on PATH, and keep user-level colcon defaults out of the build.
    env["PATH"] = os.pathsep.join([str(colcon.parent), env.get("PATH", "")])
    env["COLCON_HOME"] = str(root / "colcon_home")
    env.pop("COLCON_DEFAULTS_FILE", None)
    repo_log = REPO / "log"
    repo_log_existed = repo_log.exists()
    cmd = [
        str(colcon),
        "--log-base",
        str(paths["log"]),
        "build",
        "--base-paths",
        str(REPO),
        "--build-base",
        str(paths["build"]),
        "--install-base",
        str(paths["install"]),
        "--event-handlers",
        "console_direct-",
    ]
    try:
        proc = subprocess.run(
            cmd, cwd=root, env=env, capture_output=True, text=True, timeout=BUILD_TIMEOUT_S
        )
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"colcon build did not finish within {BUILD_TIMEOUT_S} s: {exc}")
    assert proc.returncode == 0, (
        f"colcon build failed (exit {proc.returncode})\n"
        f"--- stdout ---\n{proc.stdout}\n--- stderr ---\n{proc.stderr}"
    )
    assert repo_log.exists() == repo_log_existed, "colcon wrote a log/ directory into the repo"
    paths["stdout"] = root / "stdout.txt"
    paths["stdout"].write_text(proc.stdout)
    return paths


def test_exactly_the_project_packages_are_built(colcon_build: dict[str, Path]) -> None:
    """colcon must not crawl into .venv (it holds ROS package.xml files), out/ or tests/."""
    install = colcon_build["install"]
    built = sorted(p.name for p in install.iterdir() if p.is_dir())
    assert built == sorted([CORE_PACKAGE, "ipc_ros_common", BRINGUP_PACKAGE, *NODE_PACKAGES])
    finished = [
        line.split()[2]
        for line in colcon_build["stdout"].read_text().splitlines()
        if line.startswith("Finished <<<")
    ]
    assert sorted(finished) == built


def test_core_package_is_installed(colcon_build: dict[str, Path]) -> None:
    prefix = colcon_build["install"] / CORE_PACKAGE
    index = prefix / "share" / "ament_index" / "resource_index" / "packages" / CORE_PACKAGE
    assert index.is_file()
    assert (prefix / "share" / CORE_PACKAGE / "package.xml").is_file()
    site = prefix / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}"
    assert (site / "site-packages" / CORE_PACKAGE / "__init__.py").is_file()


@pytest.mark.parametrize(("package", "executable"), sorted(NODE_PACKAGES.items()))
def test_node_package_is_runnable_by_ros2_run(
    colcon_build: dict[str, Path], package: str, executable: str
) -> None:
    prefix = colcon_build["install"] / package
    index = prefix / "share" / "ament_index" / "resource_index" / "packages" / package
    assert index.is_file(), f"{package} is missing from the ament resource index"

    exe = prefix / "lib" / package / executable
    assert exe.is_file(), f"{exe} not installed (setup.cfg install_scripts?)"
    assert os.access(exe, os.X_OK), f"{exe} is not executable"
    assert exe.read_text().startswith("#!"), f"{exe} has no shebang"

    share = prefix / "share" / package
    assert (share / "package.xml").is_file()
    assert (share / "config" / f"{executable}.yaml").is_file()

    site = prefix / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}"
    egg_infos = list((site / "site-packages").glob(f"{package}-*.egg-info"))
    assert len(egg_infos) == 1, egg_infos
    entry_points = (egg_infos[0] / "entry_points.txt").read_text()
    assert f"{executable} = {package}.{executable}_node:main" in entry_points


def test_bringup_package_is_runnable_by_ros2_run(colcon_build: dict[str, Path]) -> None:
    """`ros2 run ipc_bringup ipc_launch` finds the launcher: index, executables, modules."""
    prefix = colcon_build["install"] / BRINGUP_PACKAGE
    index = prefix / "share" / "ament_index" / "resource_index" / "packages" / BRINGUP_PACKAGE
    assert index.is_file(), f"{BRINGUP_PACKAGE} is missing from the ament resource index"
    assert (prefix / "share" / BRINGUP_PACKAGE / "package.xml").is_file()
    # the diagnostic_aggregator analyzers ship with the launcher
    assert (prefix / "share" / BRINGUP_PACKAGE / "config" / "diagnostic_analyzers.yaml").is_file()
    # and the Fast DDS discovery profile graph_env points the node processes at
    assert (prefix / "share" / BRINGUP_PACKAGE / "config" / "fastdds_discovery.xml").is_file()
    for executable in BRINGUP_EXECUTABLES:
        exe = prefix / "lib" / BRINGUP_PACKAGE / executable
        assert exe.is_file(), f"{exe} not installed (setup.cfg install_scripts?)"
        assert os.access(exe, os.X_OK), f"{exe} is not executable"
        assert exe.read_text().startswith("#!"), f"{exe} has no shebang"
    site = prefix / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}"
    for module in BRINGUP_MODULES:
        assert (site / "site-packages" / BRINGUP_PACKAGE / f"{module}.py").is_file(), module
    egg_infos = list((site / "site-packages").glob(f"{BRINGUP_PACKAGE}-*.egg-info"))
    assert len(egg_infos) == 1, egg_infos
    entry_points = (egg_infos[0] / "entry_points.txt").read_text()
    for executable, target in BRINGUP_EXECUTABLES.items():
        assert f"{executable} = {target}" in entry_points, entry_points


def test_rviz_configuration_is_installed(colcon_build: dict[str, Path]) -> None:
    """`rviz2 -d $(ros2 pkg prefix hand_sim_pkg)/share/hand_sim_pkg/rviz/ipc_hand.rviz`."""
    installed = (colcon_build["install"] / "hand_sim_pkg" / "share" / "hand_sim_pkg" / "rviz"
                 / "ipc_hand.rviz")
    assert installed.is_file()
    assert installed.read_bytes() == (REPO / "hand_sim_pkg/rviz/ipc_hand.rviz").read_bytes()
