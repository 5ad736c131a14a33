"""Offscreen MuJoCo renderings of a grasp (thesis Figures 4.4-4.6, 4.37).

Uses ``mujoco.Renderer``; on a headless machine set ``MUJOCO_GL=osmesa`` (Debian's
``libosmesa6``) before MuJoCo creates its first context - :func:`ensure_offscreen_gl` does so
when no GL backend was chosen.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numpy.typing import NDArray


def ensure_offscreen_gl() -> None:
    """Default ``MUJOCO_GL`` to osmesa when no display and no backend is set."""
    if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
        os.environ["MUJOCO_GL"] = "osmesa"
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")


def render_state(model: object, data: object, q: NDArray[np.float64] | None,
                 object_pos: NDArray[np.float64] | None, object_quat: NDArray[np.float64] | None,
                 cameras: tuple[str, ...] = ("front", "top"), width: int = 480,
                 height: int = 360) -> dict[str, NDArray[np.uint8]]:
    """Images (H, W, 3) of the hand at joint angles ``q`` with the object at the given pose.

    ``data`` is modified (qpos set, velocities zeroed, mj_forward). The object's free joint
    follows the hand joints in qpos (as :class:`~ipc_core.simulation.HandSimulation` builds it).
    """
    ensure_offscreen_gl()
    import mujoco

    if q is not None:
        nq = len(q)
        data.qpos[:nq] = q
        if object_pos is not None:
            data.qpos[nq:nq + 3] = object_pos
        if object_quat is not None:
            data.qpos[nq + 3:nq + 7] = object_quat
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    renderer = mujoco.Renderer(model, height, width)
    try:
        images = {}
        for cam in cameras:
            renderer.update_scene(data, camera=cam)
            images[cam] = renderer.render().copy()
    finally:
        renderer.close()
    return images


def save_png(path: Path, image: NDArray[np.uint8]) -> Path:
    """Write an RGB image as PNG (through matplotlib, already a dependency)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image as mpimg

    path.parent.mkdir(parents=True, exist_ok=True)
    mpimg.imsave(str(path), image)
    return path
