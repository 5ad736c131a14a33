"""Offscreen MuJoCo renderings of a grasp (thesis Figures 4.4-4.6, 4.37).

Uses ``mujoco.Renderer``; on a headless machine set ``MUJOCO_GL=osmesa`` (Debian's
``libosmesa6``) before MuJoCo creates its first context - :func:`ensure_offscreen_gl` does so
when no GL backend was chosen.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from numpy.typing import NDArray


def offscreen_gl_defaults(env: Mapping[str, str], keep_display: bool = True
                          ) -> dict[str, str]:
    """The variables to add to ``env`` so that MuJoCo renders offscreen through OSMesa.

    ``MUJOCO_GL=osmesa``, with ``PYOPENGL_PLATFORM=osmesa`` unless that is set, where
    ``env`` chose no backend; nothing where ``MUJOCO_GL`` is set (egl, osmesa, glfw: the
    user's choice, and PyOpenGL's platform is left to MuJoCo, which sets the one matching
    it) or, with ``keep_display``, where a display is (MuJoCo's default GLFW context works
    there).
    """
    if "MUJOCO_GL" in env or (keep_display and env.get("DISPLAY")):
        return {}
    chosen = {"MUJOCO_GL": "osmesa"}
    if "PYOPENGL_PLATFORM" not in env:
        chosen["PYOPENGL_PLATFORM"] = "osmesa"
    return chosen


def ensure_offscreen_gl(keep_display: bool = True) -> None:
    """Apply :func:`offscreen_gl_defaults` to ``os.environ``.

    MuJoCo and PyOpenGL read the variables when they are imported, so a script calls this
    before importing anything that imports them; this module imports neither.
    """
    os.environ.update(offscreen_gl_defaults(os.environ, keep_display))


#: free-camera views (azimuth, elevation) [deg] for the named cameras; the model's fixed
#: cameras of the same name are placed for the whole workspace and show the grasp too small.
VIEWS: dict[str, tuple[float, float]] = {"front": (90.0, -20.0), "top": (90.0, -89.9),
                                         "side": (0.0, -15.0)}


def grasp_camera(model: object, data: object, cam: str, zoom: float) -> object:
    """A free camera looking at the grasp (fingertips, object and palm) from ``VIEWS[cam]``."""
    import mujoco

    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    pts = np.asarray(data.xpos[1:], dtype=float)  # every body but the world
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")
    if body >= 0:  # the whole object and its axes, not only its centre
        reach = 1.6 * float(np.max(model.geom_rbound[model.geom_bodyid == body]))
        pts = np.vstack([pts, data.xpos[body] + reach * np.eye(3),
                         data.xpos[body] - reach * np.eye(3)])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    camera.lookat[:] = 0.5 * (lo + hi)
    camera.distance = zoom * float(np.linalg.norm(hi - lo))
    camera.azimuth, camera.elevation = VIEWS[cam]
    return camera


def add_frame_axes(scene: object, pos: NDArray[np.float64], rot: NDArray[np.float64],
                   length: float, width: float, alpha: float = 1.0) -> None:
    """Frame axes (x red, y green, z blue) as rods in a ``MjvScene``, so that rotations
    are visible; ``alpha`` < 1 draws them translucent (e.g. a desired frame)."""
    import mujoco

    for axis, rgb in enumerate(((1, 0.1, 0.1), (0.1, 0.8, 0.1), (0.1, 0.3, 1))):
        rgba = (*rgb, alpha)
        if scene.ngeom >= scene.maxgeom:
            return
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3),
                            np.zeros(9), np.asarray(rgba, dtype=np.float32))
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, width, pos,
                             pos + length * rot[:, axis])
        geom.category = mujoco.mjtCatBit.mjCAT_DECOR
        scene.ngeom += 1


def render_state(model: object, data: object, q: NDArray[np.float64] | None,
                 object_pos: NDArray[np.float64] | None, object_quat: NDArray[np.float64] | None,
                 cameras: tuple[str, ...] = ("front", "top"), width: int = 640,
                 height: int = 480, zoom: float = 0.95, object_axes: bool = True
                 ) -> dict[str, NDArray[np.uint8]]:
    """Images (H, W, 3) of the hand at joint angles ``q`` with the object at the given pose.

    ``data`` is modified (qpos set, velocities zeroed, mj_forward). The object's free joint
    follows the hand joints in qpos (as :class:`~ipc_core.sim.simulation.HandSimulation` builds it).
    Cameras named in :data:`VIEWS` are free cameras framing the grasp (``zoom`` scales the
    distance, in bounding-box diagonals); other names are the model's fixed cameras. With
    ``object_axes`` the object's body frame is drawn as three rods (x red, y green, z blue).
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
            camera = grasp_camera(model, data, cam, zoom) if cam in VIEWS else cam
            renderer.update_scene(data, camera=camera)
            if object_axes and q is not None and object_pos is not None:
                nq = len(q)
                pos = np.array(data.qpos[nq:nq + 3], dtype=float)
                rot = np.zeros(9)
                mujoco.mju_quat2Mat(rot, np.array(data.qpos[nq + 3:nq + 7], dtype=float))
                body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")
                radius = float(np.max(model.geom_rbound[model.geom_bodyid == body]))
                add_frame_axes(renderer.scene, pos, rot.reshape(3, 3), 1.7 * radius,
                          0.04 * radius)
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
