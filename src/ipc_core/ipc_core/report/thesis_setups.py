"""The thesis's experimental set-ups where they differ from the project's defaults.

* Section 4.5 (Figure 4.37) runs gravity compensation on a *cylinder*; the thesis gives no
  dimensions. :data:`THESIS_CYLINDER` keeps the sphere's radius and mass and takes a height
  equal to the diameter, so the shape is the only change (axis vertical, along the palm z,
  so the initial grasp's horizontal rays meet its mantle).
* Sections 4.2.2 and 4.3.2 apply the staircase "at the frame H_o", along H_o's axes; the
  builtin scenario applies it at the object's centre of mass along the palm axes.
  :class:`FrameWrenchProfile` is the same staircase expressed at a frame: its force and
  torque act along the frame's axes at the frame's origin, carried to the centre of mass
  (where the simulation applies an external wrench) as ``F = R f``,
  ``M = R m + r x F``.

The frame is H_o at the start of the run (the initial grasp, where the controller's
virtual frame is), held fixed in the palm; its origin is a point of the object. The lever
``r`` is taken constant: the object turns by at most a few mrad under the force steps
(reported), which moves the lever by micrometres.

:func:`in_frame` re-expresses a recording in that frame (positions and rotation vectors in
H_o axes, the object's displacement as that of its point at H_o's origin, the wrench as the
staircase's own levels), so :func:`ipc_core.report.analysis.staircase_samples` and
:func:`~ipc_core.report.analysis.stiffness_fits` fit the stiffness the thesis measured.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ..loop.scenario import Scenario
from ..model.objects import ObjectSpec
from ..model.rotations import mat_to_quat, quat_to_mat
from ..sim.disturbance import WrenchProfile
from ..validation import fail, finite_vector

Arr = NDArray[np.float64]

#: the cylinder of Figure 4.37: the sphere's radius (0.27) and mass (0.8), height 0.54
THESIS_CYLINDER = ObjectSpec("cylinder", (0.27, 0.27), 0.8)


@dataclass(frozen=True)
class FrameWrenchProfile(WrenchProfile):
    """A :class:`WrenchProfile` whose wrench acts along a frame's axes at its origin.

    Attributes:
        rotation: the frame's rotation in the palm frame, row-major (9 values).
        lever: the frame's origin minus the object's centre of mass, palm frame (3 values).

    ``__call__`` returns the wrench at the centre of mass in the palm frame (what the
    simulation applies and the recording stores); :meth:`local` the profile's own wrench
    (along the frame's axes, at its origin).
    """

    rotation: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    lever: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        super().__post_init__()
        rot = finite_vector("FrameWrenchProfile", "rotation", self.rotation, 9).reshape(3, 3)
        if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-9) or np.linalg.det(rot) < 0.0:
            raise fail("FrameWrenchProfile", "rotation", self.rotation,
                       "a proper rotation matrix, row-major")
        finite_vector("FrameWrenchProfile", "lever", self.lever, 3)

    @property
    def matrix(self) -> Arr:
        return np.asarray(self.rotation, dtype=float).reshape(3, 3)

    def local(self, t: float) -> Arr:
        """The wrench along the frame's axes at its origin, shape (6,)."""
        return WrenchProfile.__call__(self, t)

    def __call__(self, t: float) -> Arr:
        w = self.local(t)
        rot = self.matrix
        force = rot @ w[:3]
        torque = rot @ w[3:] + np.cross(np.asarray(self.lever, dtype=float), force)
        return np.concatenate([force, torque])


def initial_frame(mode: str, obj: ObjectSpec | None = None) -> tuple[Arr, Arr, Arr]:
    """(H_o origin, H_o rotation, object COM) at the first tick of a run of ``mode``.

    One step of the in-process runner: the frame the controller builds from the initial
    grasp (tip centres for IPC, contact points for IPC-IF).
    """
    from ..loop.runner import InProcessRunner

    runner = InProcessRunner(obj=obj, config_overrides={"mode": mode})
    rec = runner.run(Scenario("initial_frame", runner.hand.timestep))
    return (rec["frame_pos"][0].copy(), quat_to_mat(rec["frame_quat"][0]),
            rec["object_pos"][0].copy())


def staircase_at_frame(scenario: Scenario, pos: Arr, rot: Arr, com: Arr) -> Scenario:
    """``scenario`` with its staircase applied at the frame (pos, rot) instead of the COM."""
    w = scenario.wrench
    profile = FrameWrenchProfile(**{f: getattr(w, f) for f in w.__dataclass_fields__},
                                 rotation=tuple(float(v) for v in np.asarray(rot).reshape(-1)),
                                 lever=tuple(float(v) for v in np.asarray(pos) - np.asarray(com)))
    return replace(scenario, name=f"{scenario.name}_ho", wrench=profile)


def in_frame(rec: dict[str, Arr], profile: FrameWrenchProfile) -> dict[str, Arr]:
    """The recording of a run under ``profile`` expressed in the profile's frame.

    ``frame_pos`` and ``object_pos`` (the object's point at the frame origin, which moves
    with the object) in the frame's axes, the orientations premultiplied by the frame's
    transpose (so rotation vectors of ``R R_ref^T`` come out in the frame's axes), and
    ``external_wrench`` the profile's own wrench, ``points`` and ``normals`` (when recorded) in
    the frame's axes. Other keys are passed through.
    """
    from .analysis import quats_to_mats

    rot = profile.matrix
    lever = np.asarray(profile.lever, dtype=float)
    r_obj0 = quat_to_mat(rec["object_quat"][0])
    body_lever = r_obj0.T @ lever  # the point in the object's body frame
    rots = quats_to_mats(rec["object_quat"])
    point = rec["object_pos"] + rots @ body_lever
    conj = mat_to_quat(rot) * np.array([1.0, -1.0, -1.0, -1.0])  # R^T
    out = dict(rec)
    out["frame_pos"] = rec["frame_pos"] @ rot
    out["object_pos"] = point @ rot
    out["frame_quat"] = _quat_mul(conj, rec["frame_quat"])
    out["object_quat"] = _quat_mul(conj, rec["object_quat"])
    out["external_wrench"] = _levels(profile, rec["t"])
    for key in ("points", "normals"):  # the contact points and normals the controller used
        if key in rec:
            out[key] = np.asarray(rec[key]) @ rot
    return out


def _quat_mul(a: Arr, b: Arr) -> Arr:
    """a * b for one quaternion a (4,) and many b (K, 4) (w, x, y, z)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = np.asarray(b, dtype=float).T
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=1)


def _levels(profile: FrameWrenchProfile, t: Arr) -> Arr:
    """The profile's own wrench at the times ``t`` (its value changes only at the staircase's
    levels: evaluated once per level)."""
    out = np.zeros((len(t), 6))
    last: tuple[int, int] | None = None
    value = np.zeros(6)
    for k, tk in enumerate(t):
        seg = profile.staircase_segment(float(tk)) if profile.kind == "staircase" else None
        if seg is None or seg != last:
            value = profile.local(float(tk))
            last = seg
        out[k] = value
    return out
