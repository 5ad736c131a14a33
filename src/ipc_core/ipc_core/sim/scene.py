"""The simulated scene as visualization primitives posed in the world frame.

RViz shows a ``visualization_msgs/MarkerArray`` without a TF tree when every marker is
posed in the fixed frame. This module turns a MuJoCo model's geoms into such primitives
(message-free: the node fills the markers): spheres, boxes and cylinders as they are, a
capsule as a cylinder and two end spheres, an ellipsoid as a scaled sphere, a plane as a
thin box. Meshes and height fields are left out.

:func:`scene_primitives` is evaluated once per model; :func:`primitive_poses` gives their
world poses at the current ``MjData`` (after ``mj_kinematics`` or a step).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

#: extent [model length units] of a plane that MuJoCo declares infinite (size 0)
INFINITE_PLANE_EXTENT = 4.0


@dataclass(frozen=True)
class ScenePrimitive:
    """One drawable primitive of a geom.

    Attributes:
        name: ``<geom name>`` or ``<geom name>/cap0|cap1`` for a capsule's end spheres.
        geom: MuJoCo geom index.
        shape: 'sphere', 'box' or 'cylinder' (the cylinder's axis is its local z).
        scale: full extents (3,) as ``visualization_msgs/Marker.scale`` takes them.
        offset: position along the geom's local z axis (a capsule's caps), model units.
        rgba: colour (4,).
    """

    name: str
    geom: int
    shape: str
    scale: tuple[float, float, float]
    offset: float
    rgba: tuple[float, float, float, float]


def scene_primitives(model: mujoco.MjModel) -> list[ScenePrimitive]:
    """The drawable primitives of every geom of ``model``, in geom order."""
    prims: list[ScenePrimitive] = []
    for g in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
        size = [float(v) for v in model.geom_size[g]]
        rgba = tuple(float(v) for v in model.geom_rgba[g])
        gtype = int(model.geom_type[g])

        def add(label: str, shape: str, scale: tuple[float, float, float],
                offset: float = 0.0, g: int = g, rgba: tuple = rgba) -> None:
            prims.append(ScenePrimitive(label, g, shape, scale, offset, rgba))  # type: ignore[arg-type]

        if gtype == mujoco.mjtGeom.mjGEOM_SPHERE:
            add(name, "sphere", (2 * size[0],) * 3)
        elif gtype == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
            add(name, "sphere", (2 * size[0], 2 * size[1], 2 * size[2]))
        elif gtype == mujoco.mjtGeom.mjGEOM_BOX:
            add(name, "box", (2 * size[0], 2 * size[1], 2 * size[2]))
        elif gtype == mujoco.mjtGeom.mjGEOM_CYLINDER:
            add(name, "cylinder", (2 * size[0], 2 * size[0], 2 * size[1]))
        elif gtype == mujoco.mjtGeom.mjGEOM_CAPSULE:
            add(name, "cylinder", (2 * size[0], 2 * size[0], 2 * size[1]))
            add(f"{name}/cap0", "sphere", (2 * size[0],) * 3, size[1])
            add(f"{name}/cap1", "sphere", (2 * size[0],) * 3, -size[1])
        elif gtype == mujoco.mjtGeom.mjGEOM_PLANE:
            ex = 2 * size[0] if size[0] > 0 else INFINITE_PLANE_EXTENT
            ey = 2 * size[1] if size[1] > 0 else INFINITE_PLANE_EXTENT
            add(name, "box", (ex, ey, 1e-3 * max(ex, ey)))
    return prims


def primitive_poses(model: mujoco.MjModel, data: mujoco.MjData,
                    prims: list[ScenePrimitive]
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """World positions (K, 3) and quaternions (K, 4; w, x, y, z) of the primitives."""
    del model
    pos = np.empty((len(prims), 3))
    quat = np.empty((len(prims), 4))
    xpos, xmat = data.geom_xpos, data.geom_xmat
    q = np.empty(4)
    last = -1
    for k, p in enumerate(prims):
        if p.geom != last:
            mujoco.mju_mat2Quat(q, xmat[p.geom])
            last = p.geom
        rot_z = xmat[p.geom].reshape(3, 3)[:, 2]
        pos[k] = xpos[p.geom] + p.offset * rot_z
        quat[k] = q
    return pos, quat
