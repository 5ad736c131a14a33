"""Loading the optional compiled (numba) modules of the core.

Every compiled path has a Python reference path with the same results; the compiled module
is used when it imports (numba installed, and for the modules that call MuJoCo's C API,
MuJoCo's shared library found) and ``IPC_CORE_NO_JIT`` is unset or "0" (read when the
object using it is constructed, or when a run starts).
"""

from __future__ import annotations

import importlib
import os
from types import ModuleType


def jit_disabled() -> bool:
    """IPC_CORE_NO_JIT is set to something other than '' or '0'."""
    return os.environ.get("IPC_CORE_NO_JIT", "") not in ("", "0")


def load_kernel(name: str) -> ModuleType | None:
    """The module ``ipc_core.<name>``, or None when it cannot be imported or JIT is off."""
    if jit_disabled():
        return None
    try:
        return importlib.import_module(f"{__package__}.{name}")
    except (ImportError, OSError):  # no numba, or no MuJoCo library for the linker
        return None
