"""Every ``ipc_core`` module imports on its own, in a fresh interpreter: no import cycle,
no module that works only because another one happened to be imported first."""

from __future__ import annotations

import pkgutil
import subprocess
import sys

import pytest

import ipc_core

MODULES = sorted(m.name for m in pkgutil.walk_packages(ipc_core.__path__, "ipc_core."))


def test_the_core_has_subpackages_by_idea() -> None:
    subpackages = {m.name for m in pkgutil.iter_modules(ipc_core.__path__) if m.ispkg}
    assert subpackages == {"model", "control", "sim", "io", "loop", "report"}


@pytest.mark.parametrize("module", MODULES)
def test_module_imports_alone(module: str) -> None:
    proc = subprocess.run([sys.executable, "-c", f"import {module}"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


def test_public_api_resolves() -> None:
    code = ("import ipc_core\n"
            "missing = [n for n in ipc_core.__all__ if getattr(ipc_core, n, None) is None]\n"
            "assert not missing, missing\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
