"""The figures of one run, in SI, as one flat JSON-able dict (``scripts/demo.py --json``).

:func:`run_summary` reads a recording's arrays (the in-process runner's, or the same keys
read back from a ROS bag) and reports what a user or a CI job checks first:

* ``contacts_kept``: every fingertip in contact at every tick (from the per-tick,
  per-finger contact counts ``contact_count``); ``contact_lost_ticks`` counts the ticks
  where one was not, ``fingers_lost`` names which fingers ever lost it;
* ``object_displacement_max_m``: the largest distance of the object's centre from its
  position at the first tick;
* ``frame_position_error_final_m``, ``frame_orientation_error_final_rad``: the virtual
  frame's distance and rotation angle from the desired pose at the last tick;
* ``saturated_fraction``: the fraction of ticks at which the command had any joint at its
  torque limit (``|tau_j| >= limit_j``, from the commanded ``tau``: the bag has no
  saturation flag, the command is on both backends).

Lengths are converted to metres with :func:`metres_per_length_unit` (1.0 for an SI model,
else the hand's ``length_unit``). The summary also carries ``length_unit_m``, so a figure
can be taken back to the model's units. :func:`length_text` shows such a length to a person
(``scripts/demo.py``'s console lines): in mm for an SI model, else in the model's own unit.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..io.cli_specs import object_dimensions, object_spec_text
from ..model.hand_description import HandDescription
from ..model.objects import ObjectSpec
from ..model.rotations import quat_to_mat, rotation_angle

__all__ = ["SUMMARY_KEYS", "run_summary", "saturated_ticks", "contact_kept_ticks",
           "metres_per_length_unit", "length_text"]

#: the keys every summary has (more may follow)
SUMMARY_KEYS = ("hand", "object", "scenario", "mode", "contacts_kept",
                "object_displacement_max_m", "frame_position_error_final_m",
                "frame_orientation_error_final_rad", "saturated_fraction")

# a command within this relative distance of its limit is at the limit (the controller
# clips to the limit exactly; the tolerance only absorbs a limit given in another rounding)
AT_LIMIT_RTOL = 1e-9


def metres_per_length_unit(hand: HandDescription) -> float:
    """Metres per model length of ``hand``.

    1.0 for a model in SI (``length_unit_name`` ``m``): its ``length_unit`` is then its
    scale against the thesis hand (0.075 for ``dlr_hand2``, whose lengths are metres
    already), not a conversion. Otherwise the hand's ``length_unit`` (1.0 for the thesis
    hand: its lengths are reported as they are).
    """
    return 1.0 if hand.length_unit_name == "m" else float(hand.length_unit)


def length_text(metres: ArrayLike, hand: HandDescription) -> str:
    """A length, or a vector of lengths, in metres as :func:`run_summary` gives them, as a
    person reads it: in mm (3 decimals) for a model in SI, else in the model's own unit
    (``length_unit_name``, 6 decimals: the same resolution for a metre-sized unit)."""
    m = np.asarray(metres, dtype=float)
    if hand.length_unit_name == "m":
        value, unit, decimals = m * 1e3, "mm", 3
    else:
        value, unit, decimals = m / metres_per_length_unit(hand), hand.length_unit_name, 6
    if value.ndim == 0:
        return f"{float(value):.{decimals}f} {unit}"
    return f"{np.round(value, decimals).tolist()} {unit}"


def contact_kept_ticks(contact_count: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Per tick: every finger had at least one contact (``contact_count`` (T, N_f))."""
    cc = np.asarray(contact_count, dtype=float)
    return np.all(cc >= 1.0, axis=1)


def saturated_ticks(tau: NDArray[np.float64], torque_limit: ArrayLike) -> NDArray[np.bool_]:
    """Per tick: some joint's command at its limit (``tau`` (T, n_j); the limit scalar or
    per joint)."""
    t = np.abs(np.asarray(tau, dtype=float))
    lim = np.broadcast_to(np.asarray(torque_limit, dtype=float), t.shape[1:])
    return np.any(t >= lim * (1.0 - AT_LIMIT_RTOL), axis=1)


def run_summary(arrays: Mapping[str, NDArray[np.float64]], hand: HandDescription,
                obj: ObjectSpec, *, hand_name: str, scenario: str, mode: str,
                torque_limit: ArrayLike | None = None, **extra: Any) -> dict[str, Any]:
    """The summary of a run (see the module docstring for the figures).

    Args:
        arrays: the recording (keys ``t``, ``object_pos``, ``frame_pos``, ``frame_quat``,
            ``desired_pos``, ``desired_quat``, ``tau``, ``contact_count``).
        hand: the hand that ran (:func:`metres_per_length_unit` converts its lengths).
        obj: the grasped object.
        hand_name: the hand as the user named it (``--hand``).
        scenario: the scenario's name.
        mode: the controller mode.
        torque_limit: the joint torque limit the controller applied (scalar or per joint;
            default: the hand's).
        extra: further JSON-able entries, appended as given.
    """
    t = np.asarray(arrays["t"], dtype=float).reshape(-1)
    if t.size == 0:
        raise ValueError("run_summary: the recording has no ticks")
    lu = metres_per_length_unit(hand)
    obj_pos = np.asarray(arrays["object_pos"], dtype=float)
    moved = np.linalg.norm(obj_pos - obj_pos[0], axis=1)
    pos_err = np.asarray(arrays["frame_pos"][-1], float) - np.asarray(arrays["desired_pos"][-1],
                                                                       float)
    rot_err = rotation_angle(quat_to_mat(np.asarray(arrays["frame_quat"][-1], float)),
                             quat_to_mat(np.asarray(arrays["desired_quat"][-1], float)))
    kept = contact_kept_ticks(arrays["contact_count"])
    cc = np.asarray(arrays["contact_count"], dtype=float)
    limit = hand.torque_limit if torque_limit is None else torque_limit
    sat = saturated_ticks(arrays["tau"], limit)
    out: dict[str, Any] = {
        "hand": hand_name,
        "object": object_spec_text(obj),
        "scenario": scenario,
        "mode": mode,
        "contacts_kept": bool(kept.all()),
        "object_displacement_max_m": float(moved.max() * lu),
        "frame_position_error_final_m": float(np.linalg.norm(pos_err) * lu),
        "frame_orientation_error_final_rad": float(rot_err),
        "saturated_fraction": float(sat.mean()),
        "contact_lost_ticks": int((~kept).sum()),
        "fingers_lost": [int(f) for f in np.flatnonzero(np.any(cc < 1.0, axis=0))],
        "object_displacement_final_m": float(moved[-1] * lu),
        "ticks": int(t.size),
        # to the ns of the stamps: a bag's times and the runner's sums differ below that
        "duration_s": round(float(t[-1] - t[0] + hand.timestep), 9),
        "object_size_m": [float(d * lu) for d in object_dimensions(obj)],
        "object_mass_kg": float(obj.mass),
        "length_unit_m": lu,
        "torque_limit": (float(limit) if np.ndim(limit) == 0
                         else [float(v) for v in np.asarray(limit).reshape(-1)]),
    }
    out.update(extra)
    return out
