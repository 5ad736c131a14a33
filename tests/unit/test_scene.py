"""Scene primitives (what the RViz markers draw) sit on MuJoCo's geoms and fill their
bounding boxes."""

from __future__ import annotations

import mujoco
import numpy as np

from ipc_core.model.hand_description import thesis_hand
from ipc_core.model.mjcf import build_mjcf
from ipc_core.model.objects import ObjectSpec
from ipc_core.sim.scene import primitive_poses, scene_primitives


def _quat_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _model() -> mujoco.MjModel:
    xml = build_mjcf(thesis_hand(), ObjectSpec(), object_pos=np.array([0.1, 0.0, 0.9]))
    return mujoco.MjModel.from_xml_string(xml)


def test_primitive_poses_equal_mujocos_geom_poses() -> None:
    model = _model()
    data = mujoco.MjData(model)
    prims = scene_primitives(model)
    rng = np.random.default_rng(11)
    for _ in range(20):
        data.qpos[:16] = rng.uniform(-1.0, 1.0, 16)
        quat = rng.normal(size=4)
        data.qpos[16 + 3:16 + 7] = quat / np.linalg.norm(quat)
        mujoco.mj_kinematics(model, data)
        pos, quats = primitive_poses(model, data, prims)
        for k, p in enumerate(prims):
            rot = data.geom_xmat[p.geom].reshape(3, 3)
            assert np.abs(_quat_matrix(quats[k]) - rot).max() < 1e-12, p.name
            expected = data.geom_xpos[p.geom] + p.offset * rot[:, 2]
            assert np.abs(pos[k] - expected).max() < 1e-12, p.name


def test_primitives_fill_each_geoms_bounding_box() -> None:
    model = _model()
    prims = scene_primitives(model)
    drawn = {p.geom for p in prims}
    assert drawn == set(range(model.ngeom))  # no mesh or height field in this model
    for g in drawn:
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        for p in (p for p in prims if p.geom == g):
            half = np.asarray(p.scale) / 2.0
            centre = np.array([0.0, 0.0, p.offset])
            lo, hi = np.minimum(lo, centre - half), np.maximum(hi, centre + half)
        aabb_centre, aabb_half = model.geom_aabb[g][:3], model.geom_aabb[g][3:]
        assert np.allclose((hi + lo) / 2, aabb_centre, atol=1e-12)
        assert np.allclose((hi - lo) / 2, aabb_half, rtol=1e-9), g


def test_capsule_is_a_cylinder_and_two_caps() -> None:
    prims = scene_primitives(_model())
    link = [p for p in prims if p.name.startswith("finger1_link1")]
    assert [p.shape for p in link] == ["cylinder", "sphere", "sphere"]
    assert link[0].scale[2] == 1.0  # Table 4.3's l1
