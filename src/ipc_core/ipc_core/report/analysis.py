"""Metrics of recorded runs: step responses, stiffness fits, gravity sag (thesis chapter 4).

Every function takes a recording as a plain ``dict[str, ndarray]`` (the arrays of a
:class:`~ipc_core.loop.runner.Recording`, or the same keys read back from a ROS bag), so the
analysis does not care which backend produced the run.

Conventions:
    * Positions, forces and torques are in the palm (world) frame.
    * Orientation changes are rotation vectors of ``R R_ref^T`` (world frame), so that they are
      paired with torques in the same frame. The commanded stiffness lives in the virtual frame,
      ``K_world = R_o K R_o^T``; for isotropic gains it equals K in any frame.
    * Steady-state samples are averages over the last ``settle_fraction`` (30 %) of a
      staircase step; the residual motion over that window is reported, so one can check that
      the step really settled.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..model.rotations import quat_to_mat
from ..sim.disturbance import WrenchProfile

Arr = NDArray[np.float64]


# -- rotations ------------------------------------------------------------------------------
def rotvec(rot: Arr) -> Arr:
    """Rotation vector (axis * angle) of a rotation matrix (log map), shape (3,)."""
    c = np.clip(0.5 * (np.trace(rot) - 1.0), -1.0, 1.0)
    angle = float(np.arccos(c))
    w = np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]])
    if angle < 1e-9:
        return 0.5 * w
    if np.pi - angle < 1e-6:  # pragma: no cover - not reached by the experiments
        vals, vecs = np.linalg.eigh(0.5 * (rot + rot.T))
        return vecs[:, -1] * angle
    return w * (angle / (2.0 * np.sin(angle)))


def quats_to_mats(quats: Arr) -> Arr:
    """Rotation matrices (K, 3, 3) of quaternions (K, 4) (w, x, y, z), normalised first
    (:func:`ipc_core.model.rotations.quat_to_mat` for many at once)."""
    q = np.atleast_2d(np.asarray(quats, dtype=float))
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], axis=1)


def rotvecs_relative(quats: Arr, quat_ref: Arr) -> Arr:
    """Rotation vectors of ``R(q_k) R(q_ref)^T`` for quaternions (K, 4) (w, x, y, z):
    :func:`rotvec` of each, vectorised."""
    rel = quats_to_mats(quats) @ quat_to_mat(quat_ref).T
    c = np.clip(0.5 * (np.trace(rel, axis1=1, axis2=2) - 1.0), -1.0, 1.0)
    angle = np.arccos(c)
    w = np.stack([rel[:, 2, 1] - rel[:, 1, 2], rel[:, 0, 2] - rel[:, 2, 0],
                  rel[:, 1, 0] - rel[:, 0, 1]], axis=1)
    small = angle < 1e-9
    scale = np.where(small, 0.5, angle / (2.0 * np.sin(np.where(small, 1.0, angle))))
    out = w * scale[:, None]
    for k in np.nonzero(np.pi - angle < 1e-6)[0]:  # pragma: no cover - near pi
        out[k] = rotvec(rel[k])
    return np.asarray(out, dtype=float)


def window(t: Arr, t0: float, t1: float) -> NDArray[np.bool_]:
    """Mask of samples with t0 <= t < t1."""
    return (t >= t0 - 1e-12) & (t < t1 - 1e-12)


# -- step responses -------------------------------------------------------------------------
@dataclass
class StepMetrics:
    """Step response of one scalar coordinate (step of ``size`` at ``t_step``)."""

    size: float
    final_value: float
    overshoot: float            # (peak - size) / size, >= 0
    settling_time_s: float      # after t_step, last exit from the +-2 % band of the step size
    settled: bool


def step_metrics(t: Arr, y: Arr, size: float, t_step: float, band: float = 0.02) -> StepMetrics:
    """Settling time (``band`` of the step size around the step target), overshoot."""
    after = t >= t_step
    ta, ya = t[after], y[after]
    err = np.abs(ya - size)
    outside = np.nonzero(err > band * abs(size))[0]
    if outside.size == 0:
        settle = 0.0
    elif outside[-1] == ta.size - 1:
        settle = float("nan")
    else:
        settle = float(ta[outside[-1] + 1] - t_step)
    peak = float(np.max(ya * np.sign(size)))
    overshoot = max(0.0, (peak - abs(size)) / abs(size))
    return StepMetrics(size=size, final_value=float(ya[-1]), overshoot=overshoot,
                       settling_time_s=settle, settled=bool(np.isfinite(settle)))


def step_response(rec: dict[str, Arr], kind: str, size: float, t_step: float,
                  axis: int, tail: float = 0.3) -> dict[str, Any]:
    """Metrics of a translational (``kind='trans'``) or rotational step along ``axis``.

    Returns a JSON-ready dict: settling time, overshoot, steady-state pose error of the
    virtual frame (|frame - desired| at the end: position [m] and angle [rad]), the
    steady-state impedance force / torque error (mean over the last ``tail`` s, norm and per
    axis), and the coupling into the other axes (peak and final displacement).
    """
    t = rec["t"]
    if kind == "trans":
        disp = rec["frame_pos"] - rec["frame_pos"][0]
        obj = rec["object_pos"] - rec["object_pos"][0]
    else:
        disp = rotvecs_relative(rec["frame_quat"], rec["frame_quat"][0])
        obj = rotvecs_relative(rec["object_quat"], rec["object_quat"][0])
    m = step_metrics(t, disp[:, axis], size, t_step)
    mo = step_metrics(t, obj[:, axis], size, t_step)
    end = window(t, t[-1] - tail, t[-1] + 1.0)
    pos_err = rec["frame_pos"][-1] - rec["desired_pos"][-1]
    rot_err = rotvec(quat_to_mat(rec["frame_quat"][-1])
                     @ quat_to_mat(rec["desired_quat"][-1]).T)
    force = rec["force"][end].mean(axis=0)
    torque = rec["torque"][end].mean(axis=0)
    others = [k for k in range(3) if k != axis]
    tr = rec["frame_pos"] - rec["frame_pos"][0]
    ro = rotvecs_relative(rec["frame_quat"], rec["frame_quat"][0])
    coupling_tr = tr[:, others] if kind == "trans" else tr
    coupling_ro = ro if kind == "trans" else ro[:, others]
    tail_motion = float(np.ptp(disp[end, axis]))
    return {
        "step_size": size,
        "settling_time_s": m.settling_time_s,
        "overshoot": m.overshoot,
        "object_settling_time_s": mo.settling_time_s,
        "object_overshoot": mo.overshoot,
        "final_displacement": m.final_value,
        "object_final_displacement": mo.final_value,
        "steady_state_error": float(np.linalg.norm(pos_err)),
        "steady_state_error_vec_m": pos_err.tolist(),
        "steady_state_rotation_error_rad": float(np.linalg.norm(rot_err)),
        "impedance_force_error": float(np.linalg.norm(force)),
        "impedance_force_error_vec_N": force.tolist(),
        "impedance_torque_error": float(np.linalg.norm(torque)),
        "impedance_torque_error_vec_Nm": torque.tolist(),
        "coupling_translation_peak_m": float(np.max(np.abs(coupling_tr))),
        "coupling_translation_final_m": float(np.max(np.abs(coupling_tr[-1]))),
        "coupling_rotation_peak_rad": float(np.max(np.abs(coupling_ro))),
        "coupling_rotation_final_rad": float(np.max(np.abs(coupling_ro[-1]))),
        "residual_motion_tail": tail_motion,
    }


# -- stiffness ------------------------------------------------------------------------------
@dataclass
class StaircaseSamples:
    """Steady-state samples of a staircase: wrench (K, 6), displacements (K, 3) each."""

    axis: NDArray[np.int64]
    level: NDArray[np.int64]
    wrench: Arr
    frame_dx: Arr
    frame_dr: Arr
    object_dx: Arr
    object_dr: Arr
    residual_motion: Arr       # max peak-to-peak motion of the frame over the window (K,)
    residual_rotation: Arr


def _reference_window(t: Arr, start: float, width: float) -> NDArray[np.bool_]:
    """Mask of the zero-wrench samples the staircase's displacements are taken from: the
    last ``width`` before ``start`` (clipped at t = 0), or the first sample where that
    window holds none (a staircase from t = 0)."""
    ref = window(t, start - min(width, start), start)
    if not ref.any():
        ref = np.zeros_like(t, dtype=bool)
        ref[0] = True
    return ref


def staircase_samples(rec: dict[str, Arr], profile: WrenchProfile,
                      settle_fraction: float = 0.3) -> StaircaseSamples:
    """Average the pose over the last ``settle_fraction`` of every staircase level.

    Displacements are taken from the zero-wrench steady state just before the staircase
    (the last ``settle_fraction * step_time`` before ``profile.start``), for the virtual frame
    and the object alike. Zero-wrench samples at the end of each rest period are included too
    (level 0), so hysteresis or drift shows up in the fit.
    """
    t = rec["t"]
    st, w = profile.step_time, settle_fraction * profile.step_time
    ref = _reference_window(t, profile.start, w)
    p_ref = rec["frame_pos"][ref].mean(axis=0)
    po_ref = rec["object_pos"][ref].mean(axis=0)
    q_ref = rec["frame_quat"][np.nonzero(ref)[0][-1]]
    qo_ref = rec["object_quat"][np.nonzero(ref)[0][-1]]
    fr = rotvecs_relative(rec["frame_quat"], q_ref)
    orr = rotvecs_relative(rec["object_quat"], qo_ref)
    rows: dict[str, list[Any]] = {k: [] for k in ("axis", "level", "wrench", "fdx", "fdr",
                                                    "odx", "odr", "res", "resr")}
    for axis in range(6):
        t_axis = profile.start + axis * profile.staircase_axis_time
        ends = [(lv, t_axis + lv * st) for lv in range(1, profile.steps_per_axis + 1)]
        ends.append((0, t_axis + profile.staircase_axis_time))  # end of the rest
        for lv, t_end in ends:
            mask = window(t, t_end - w, t_end)
            if mask.sum() < 2:
                continue
            rows["axis"].append(axis)
            rows["level"].append(lv)
            rows["wrench"].append(rec["external_wrench"][mask].mean(axis=0))
            rows["fdx"].append(rec["frame_pos"][mask].mean(axis=0) - p_ref)
            rows["fdr"].append(fr[mask].mean(axis=0))
            rows["odx"].append(rec["object_pos"][mask].mean(axis=0) - po_ref)
            rows["odr"].append(orr[mask].mean(axis=0))
            rows["res"].append(float(np.max(np.ptp(rec["frame_pos"][mask], axis=0))))
            rows["resr"].append(float(np.max(np.ptp(fr[mask], axis=0))))
    return StaircaseSamples(
        axis=np.array(rows["axis"]), level=np.array(rows["level"]),
        wrench=np.array(rows["wrench"]), frame_dx=np.array(rows["fdx"]),
        frame_dr=np.array(rows["fdr"]), object_dx=np.array(rows["odx"]),
        object_dr=np.array(rows["odr"]), residual_motion=np.array(rows["res"]),
        residual_rotation=np.array(rows["resr"]))


@dataclass
class StiffnessFit:
    """K (3x3) = argmin sum ||F - K dx - b||^2 over the samples; b is a constant offset."""

    stiffness: Arr
    offset: Arr
    rms_relative_residual: float      # sqrt(sum ||r||^2 / sum ||F||^2)
    mse_per_axis: Arr                 # thesis Table 4.4/4.5 style, see apparent_stiffness_mse
    apparent_stiffness: dict[int, list[float]] = field(default_factory=dict)


def fit_stiffness(wrench: Arr, disp: Arr, intercept: bool = True) -> tuple[Arr, Arr, Arr]:
    """Least-squares K (3, 3) and offset b (3,) with F = K dx + b; returns (K, b, residuals)."""
    a = np.hstack([disp, np.ones((disp.shape[0], 1))]) if intercept else disp
    sol, *_ = np.linalg.lstsq(a, wrench, rcond=None)
    k = sol[:3].T
    b = sol[3] if intercept else np.zeros(3)
    return k, b, wrench - disp @ k.T - b


def apparent_stiffness_mse(wrench: Arr, disp: Arr, axis_of_sample: NDArray[np.int64],
                           level: NDArray[np.int64], reference: Arr
                           ) -> tuple[Arr, dict[int, list[float]]]:
    """The thesis's per-axis MSE ``sum_i e_i^2 / N`` (Tables 4.4, 4.5).

    For every loaded sample i along axis a (level >= 1), the apparent stiffness is
    ``k_i = F_a / dx_a`` with dx taken from the zero-wrench sample just before that axis'
    staircase; ``e_i = k_i - reference[a]`` (reference = the fitted diagonal). The thesis does
    not define e; this is our reading of "mean square errors with respect to the apparent
    stiffness" [(N/m)^2 or (N m/rad)^2].
    """
    mse = np.zeros(3)
    apparent: dict[int, list[float]] = {}
    for a in range(3):
        idx = np.nonzero((axis_of_sample == a) & (level >= 1))[0]
        prev = np.nonzero((axis_of_sample == a - 1) & (level == 0))[0]
        base = disp[prev[-1], a] if prev.size else 0.0
        k_i = np.array([wrench[i, a] / (disp[i, a] - base) for i in idx])
        apparent[a] = k_i.tolist()
        mse[a] = float(np.mean((k_i - reference[a]) ** 2)) if k_i.size else float("nan")
    return mse, apparent


def stiffness_fits(samples: StaircaseSamples) -> dict[str, StiffnessFit]:
    """Translational fit on the force axes, rotational fit on the torque axes, from the
    virtual frame ('translational', 'rotational') and the object (..._object)."""
    out: dict[str, StiffnessFit] = {}
    force_rows = samples.axis < 3
    torque_rows = samples.axis >= 3
    sets = {
        "translational": (samples.wrench[force_rows, :3], samples.frame_dx[force_rows],
                          force_rows, 0),
        "rotational": (samples.wrench[torque_rows, 3:], samples.frame_dr[torque_rows],
                       torque_rows, 3),
        "translational_object": (samples.wrench[force_rows, :3],
                                 samples.object_dx[force_rows], force_rows, 0),
        "rotational_object": (samples.wrench[torque_rows, 3:], samples.object_dr[torque_rows],
                              torque_rows, 3),
    }
    for name, (f, dx, rows, shift) in sets.items():
        k, b, res = fit_stiffness(f, dx)
        rms = float(np.sqrt(np.sum(res ** 2) / max(np.sum(f ** 2), 1e-300)))
        mse, apparent = apparent_stiffness_mse(f, dx, samples.axis[rows] - shift,
                                               samples.level[rows], np.diag(k))
        out[name] = StiffnessFit(stiffness=k, offset=b, rms_relative_residual=rms,
                                 mse_per_axis=mse, apparent_stiffness=apparent)
    return out


def coupling(k: Arr) -> float:
    """max_{i != j} |K_ij| / K_ii (largest off-diagonal relative to its row's diagonal)."""
    k = np.asarray(k, dtype=float)
    off = np.abs(k - np.diag(np.diag(k)))
    return float(np.max(off / np.abs(np.diag(k))[:, None]))


def diagonal_error(k: Arr, commanded: Arr) -> Arr:
    """Relative error of the diagonal vs the commanded diagonal, per axis."""
    d = np.diag(np.asarray(k, dtype=float))
    return (d - np.asarray(commanded, dtype=float)) / np.asarray(commanded, dtype=float)


# -- gravity --------------------------------------------------------------------------------
def gravity_metrics(rec: dict[str, Arr], gravity_on_at: float, compensation_on_at: float,
                    tail: float = 0.2) -> dict[str, Any]:
    """Sag and tilt of the object from its pose just before gravity is switched on.

    Before compensation: mean over the ``tail`` s before ``compensation_on_at``; after: mean
    over the last ``tail`` s of the run. Tilt is the rotation angle vs the pre-gravity pose.
    The residual motion over each window shows whether it settled.
    """
    t = rec["t"]
    pre = np.nonzero(t < gravity_on_at - 1e-12)[0][-1]
    p0, q0 = rec["object_pos"][pre], rec["object_quat"][pre]
    before = window(t, compensation_on_at - tail, compensation_on_at)
    after = window(t, t[-1] - tail, t[-1] + 1.0)
    rv = rotvecs_relative(rec["object_quat"], q0)
    dp = rec["object_pos"] - p0

    def stats(mask: NDArray[np.bool_]) -> tuple[Arr, Arr, float, float]:
        d, r = dp[mask].mean(axis=0), rv[mask].mean(axis=0)
        return d, r, float(np.max(np.ptp(dp[mask], axis=0))), float(np.max(np.ptp(rv[mask],
                                                                                 axis=0)))

    db, rb, mb, mrb = stats(before)
    da, ra, ma, mra = stats(after)
    peak = float(np.max(np.linalg.norm(dp[t >= gravity_on_at], axis=1)))
    extra: dict[str, Any] = {}
    if "frame_pos" in rec and "frame_quat" in rec:
        # the virtual frame (what the controller regulates), and the object's motion
        # relative to it (creep of the contacts): slope over the last 0.5 s [m/s]
        fdp = rec["frame_pos"] - rec["frame_pos"][pre]
        frv = rotvecs_relative(rec["frame_quat"], rec["frame_quat"][pre])
        rel = dp - fdp
        late = window(t, t[-1] - 0.5, t[-1] + 1.0)
        slope = np.polyfit(t[late], rel[late], 1)[0] if late.sum() > 2 else np.zeros(3)
        extra = {
            "frame_error_before_compensation_m": float(np.linalg.norm(fdp[before].mean(0))),
            "frame_error_after_compensation_m": float(np.linalg.norm(fdp[after].mean(0))),
            "frame_tilt_before_compensation_rad": float(np.linalg.norm(frv[before].mean(0))),
            "frame_tilt_after_compensation_rad": float(np.linalg.norm(frv[after].mean(0))),
            "object_minus_frame_after_compensation_m": rel[after].mean(0).tolist(),
            "object_creep_rate_mps": float(np.linalg.norm(slope)),
        }
    return {**extra,
        "error_before_compensation_m": float(np.linalg.norm(db)),
        "error_after_compensation_m": float(np.linalg.norm(da)),
        "tilt_before_compensation_rad": float(np.linalg.norm(rb)),
        "tilt_after_compensation_rad": float(np.linalg.norm(ra)),
        "displacement_before_compensation_m": db.tolist(),
        "displacement_after_compensation_m": da.tolist(),
        "peak_sag_m": peak,
        "residual_motion_before_m": mb,
        "residual_motion_after_m": ma,
        "residual_rotation_before_rad": mrb,
        "residual_rotation_after_rad": mra,
        "reduction_factor": float(np.linalg.norm(db) / max(np.linalg.norm(da), 1e-12)),
    }


# -- internal forces ------------------------------------------------------------------------
def internal_resultant(normals_out: Arr, points: Arr, magnitudes: Arr, center: Arr) -> Arr:
    """Resultant wrench (6,) on the object of normal forces ``-n_i f_i`` at ``points`` about
    ``center`` (the IPC-IF internal forces)."""
    forces = -np.asarray(normals_out) * np.asarray(magnitudes)[:, None]
    lever = np.asarray(points) - np.asarray(center)
    return np.concatenate([forces.sum(axis=0), np.cross(lever, forces).sum(axis=0)])


def connection_resultant(tips: Arr, k_conn: Arr, rest: Arr, center: Arr) -> Arr:
    """Resultant wrench (6,) about ``center`` of the IPC connection-spring tip forces."""
    from ..control.potentials import connection
    _, grad, _, _ = connection(tips, k_conn, rest)
    forces = -grad
    lever = np.asarray(tips) - np.asarray(center)
    return np.concatenate([forces.sum(axis=0), np.cross(lever, forces).sum(axis=0)])


# -- object-level stiffness: where the object's extra compliance comes from -----------------
def _rigid_fit(delta: Arr, points: Arr) -> Arr:
    """(translation, rotation) (6,) of the small rigid motion closest to the point
    displacements ``delta`` (n, 3) of ``points`` (n, 3): delta_i ~ t + w x p_i."""
    rows = []
    for p in points:
        skew = np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])
        rows.append(np.hstack([np.eye(3), -skew]))
    sol, *_ = np.linalg.lstsq(np.vstack(rows), delta.reshape(-1), rcond=None)
    return np.asarray(sol, dtype=float)


def contact_point_motion(rec: dict[str, Arr], profile: WrenchProfile,
                         settle_fraction: float = 0.3) -> dict[str, Any]:
    """Split the object's compliance beyond the frame's into rolling and contact compliance.

    A frame built from the contact points moves rigidly with the object as long as the
    points stay where they are on the object. The object therefore moves relative to the
    frame only by the points' motion over its surface. In the object's body frame, each
    point's displacement from its zero-wrench position is split into a part along the
    contact normal (the penetration changing: contact compliance) and a part across it
    (the fingertip rolling or slipping over the surface). The rigid motion (t, w) closest
    to each part is what it moves the frame by relative to the object.

    Uses the staircase windows of :func:`staircase_samples` and the recorded ``points`` and
    ``normals`` (the ones the controller used; outward object normals). Compliances are
    least-squares slopes (affine fit, as the stiffness) of displacement over load:

    * ``frame`` and ``object``: the diagonal of the inverse of the fitted stiffness;
    * ``object_minus_frame``: the measured object-minus-frame displacement per load;
    * ``rolling`` and ``penetration``: the same predicted from the tangential and the normal
      point motion; ``closure`` = object_minus_frame - rolling - penetration.

    Returns:
        {'translational': {...}, 'rotational': {...}} with per-axis lists [m/N], [rad/(N m)].
    """
    t = rec["t"]
    st, w = profile.step_time, settle_fraction * profile.step_time
    ref = _reference_window(t, profile.start, w)

    def body(mask: NDArray[np.bool_]) -> tuple[Arr, Arr, Arr]:
        """Mean contact points and normals over the window, object body frame; and the
        frame origin in the body frame."""
        idx = np.nonzero(mask)[0]
        pts, nrm, org = [], [], []
        for k in idx:
            r = quat_to_mat(rec["object_quat"][k])
            o = rec["object_pos"][k]
            pts.append((rec["points"][k] - o) @ r)
            nrm.append(rec["normals"][k] @ r)
            org.append((rec["frame_pos"][k] - o) @ r)
        n = np.mean(nrm, axis=0)
        return (np.mean(pts, axis=0), n / np.linalg.norm(n, axis=1, keepdims=True),
                np.mean(org, axis=0))

    p_ref, n_ref, o_ref = body(ref)
    r_ref = quat_to_mat(rec["object_quat"][np.nonzero(ref)[0][-1]])
    p0 = rec["frame_pos"][ref].mean(axis=0)
    po0 = rec["object_pos"][ref].mean(axis=0)
    qf0 = rec["frame_quat"][np.nonzero(ref)[0][-1]]
    qo0 = rec["object_quat"][np.nonzero(ref)[0][-1]]
    rows: dict[str, list[Any]] = {k: [] for k in ("axis", "wrench", "rel", "roll", "pen")}
    for axis in range(6):
        t_axis = profile.start + axis * profile.staircase_axis_time
        ends = [t_axis + lv * st for lv in range(1, profile.steps_per_axis + 1)]
        ends.append(t_axis + profile.staircase_axis_time)
        for t_end in ends:
            mask = window(t, t_end - w, t_end)
            if mask.sum() < 2:
                continue
            pts, _, _ = body(mask)
            delta = pts - p_ref
            normal = np.sum(delta * n_ref, axis=1, keepdims=True) * n_ref
            parts = []
            for d in (delta - normal, normal):
                tw = _rigid_fit(d, p_ref)
                # the frame origin's motion relative to the object, and the rotation
                parts.append(np.concatenate([r_ref @ (tw[:3] + np.cross(tw[3:], o_ref)),
                                             r_ref @ tw[3:]]))
            fdx = rec["frame_pos"][mask].mean(axis=0) - p0
            odx = rec["object_pos"][mask].mean(axis=0) - po0
            fdr = rotvecs_relative(rec["frame_quat"][mask], qf0).mean(axis=0)
            odr = rotvecs_relative(rec["object_quat"][mask], qo0).mean(axis=0)
            rows["axis"].append(axis)
            rows["wrench"].append(rec["external_wrench"][mask].mean(axis=0))
            # the object moves against the frame by minus the points' motion on it
            rows["rel"].append(np.concatenate([odx - fdx, odr - fdr]))
            rows["roll"].append(-parts[0])
            rows["pen"].append(-parts[1])
    axis = np.array(rows["axis"])
    wrench = np.array(rows["wrench"])
    out: dict[str, Any] = {}
    for kind, sel, sh in (("translational", axis < 3, 0), ("rotational", axis >= 3, 3)):
        load = wrench[sel, sh:sh + 3]
        res: dict[str, list[float]] = {}
        for key in ("rel", "roll", "pen"):
            c, _, _ = fit_stiffness(np.array(rows[key])[sel, sh:sh + 3], load)
            res[key] = np.diag(c).tolist()
        out[kind] = {"object_minus_frame": res["rel"], "rolling": res["roll"],
                     "penetration": res["pen"],
                     "closure": (np.array(res["rel"]) - res["roll"] - res["pen"]).tolist()}
    return out
