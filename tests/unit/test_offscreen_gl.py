"""The offscreen-GL choice of ``ipc_core.report.render`` (scripts/demo.py and
reproduce_thesis.py call it before MuJoCo is imported): which variables it sets for which
environment, and that importing it imports neither MuJoCo nor PyOpenGL."""

from __future__ import annotations

import subprocess
import sys

import pytest

from ipc_core.report.render import offscreen_gl_defaults

OSMESA = {"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"}


@pytest.mark.parametrize("keep_display", [True, False])
def test_no_backend_and_no_display_is_osmesa(keep_display: bool) -> None:
    assert offscreen_gl_defaults({}, keep_display) == OSMESA
    assert offscreen_gl_defaults({"DISPLAY": ""}, keep_display) == OSMESA


@pytest.mark.parametrize("keep_display", [True, False])
@pytest.mark.parametrize("backend", ["egl", "osmesa", "glfw", ""])
def test_a_chosen_backend_is_left_alone(backend: str, keep_display: bool) -> None:
    # PYOPENGL_PLATFORM too: MuJoCo sets the one of its backend, osmesa would break egl
    assert offscreen_gl_defaults({"MUJOCO_GL": backend}, keep_display) == {}
    assert offscreen_gl_defaults({"MUJOCO_GL": backend, "DISPLAY": ":0"}, keep_display) == {}


def test_a_display_is_kept_unless_told_otherwise() -> None:
    assert offscreen_gl_defaults({"DISPLAY": ":0"}) == {}
    assert offscreen_gl_defaults({"DISPLAY": ":0"}, keep_display=False) == OSMESA


def test_a_chosen_pyopengl_platform_is_kept() -> None:
    assert offscreen_gl_defaults({"PYOPENGL_PLATFORM": "egl"}) == {"MUJOCO_GL": "osmesa"}


def test_ensure_offscreen_gl_sets_the_environment_without_importing_mujoco() -> None:
    code = ("import os, sys\n"
            "for k in ('MUJOCO_GL', 'PYOPENGL_PLATFORM', 'DISPLAY'):\n"
            "    os.environ.pop(k, None)\n"
            "from ipc_core.report.render import ensure_offscreen_gl\n"
            "ensure_offscreen_gl()\n"
            "assert 'mujoco' not in sys.modules and 'OpenGL' not in sys.modules\n"
            "print(os.environ['MUJOCO_GL'], os.environ['PYOPENGL_PLATFORM'])\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["osmesa", "osmesa"]
