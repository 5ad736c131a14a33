"""The core library never imports rclpy or ROS message packages."""

from __future__ import annotations

import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import ipc_core

CORE_DIR = Path(ipc_core.__file__).parent


def test_importing_every_core_module_loads_no_ros() -> None:
    modules = [m.name for m in pkgutil.walk_packages([str(CORE_DIR)], "ipc_core.")]
    assert len(modules) > 10
    code = ("import sys\n" + "".join(f"import {m}\n" for m in modules) +
            "bad = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosidl_runtime_py')"
            " or m.split('.')[0].endswith('_msgs') or m.split('.')[0].endswith('_srvs')]\n"
            "print(','.join(bad))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True)
    assert out.stdout.strip() == "", f"core pulled in ROS modules: {out.stdout}"


def test_no_ros_import_statement_in_core_sources() -> None:
    pattern = re.compile(r"^\s*(from|import)\s+(rclpy|\w+_msgs|\w+_srvs)\b", re.MULTILINE)
    offenders = [p.name for p in CORE_DIR.rglob("*.py") if pattern.search(p.read_text())]
    assert offenders == []
