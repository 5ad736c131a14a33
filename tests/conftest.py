"""Set-up shared by every test layer."""

from __future__ import annotations

import os

# MuJoCo picks its GL backend when it is first imported (any layer's conftest may import it
# first): offscreen unless the user chose a backend
os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
