"""IPC-IF passivity with the contacts and the object (thesis 3.1.4, 3.4.1).

The storage function is the kinetic energy of hand *and object* plus the designed potential
(V_o,t + V_o,r; the null-space subtask off, see test_closed_loop.py for why) plus the energy
in the contacts' normal compliance, ``1/2 sum_c f_c p_c`` (normal force times penetration of
every fingertip/object contact; MuJoCo's contact is a spring-damper on the penetration, and
the IPC-IF squeeze does work on the hand/object system only through it: its forces have no
resultant on the rigid object, so their net power is the force times the penetration rate).

The run starts with the impedance springs stretched (the desired pose offset at t = 0) and
nothing acts afterwards: no pose change, no external wrench, no object gravity (the hand's
gravity is cancelled by g(theta)). A passive closed loop then never gains storage.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
import pytest

from ipc_core.loop.runner import InProcessRunner
from ipc_core.loop.scenario import PoseStep, Scenario

OFFSETS = {
    "translation_rotation": PoseStep(0.0, translation=(0.02, -0.01, 0.01),
                                     rotation=(0.0, 0.05, 0.1)),
    "rotation_x": PoseStep(0.0, rotation=(0.12, 0.0, 0.0)),
    "translation_z": PoseStep(0.0, translation=(0.0, 0.0, -0.05)),
}


def _contact_energy(sim: Any) -> float:
    """1/2 sum_c f_c p_c over the object's contacts at the current state."""
    m, d, og = sim.model, sim.data, sim.object_geom
    f6 = np.zeros(6)
    e = 0.0
    for i in range(d.ncon):
        c = d.contact[i]
        if og not in (c.geom1, c.geom2):
            continue
        mujoco.mj_contactForce(m, d, i, f6)
        e += 0.5 * f6[0] * max(-c.dist, 0.0)
    return e


#: object-level damping ratios: the controller's default (0.9), and a light one, so that
#: dissipation does not mask energy a wrong law injects (the connection coordinates keep
#: 0.9: without it the fingers' null motion is undamped)
DAMPING = {"default": None, "light": (0.2, 0.2, 0.9)}


def _storage(offset: PoseStep, damping: tuple[float, float, float] | None = None,
             duration: float = 1.5) -> tuple[np.ndarray, np.ndarray, Any]:
    overrides: dict[str, Any] = {"mode": "ipc_if", "null_stiffness": 0.0, "null_damping": 0.0}
    if damping is not None:
        overrides["damping_ratio"] = damping
    runner = InProcessRunner(config_overrides=overrides, record_energy=True)
    contact: list[float] = []

    def after_step(k: int, steps: int) -> None:  # the state of step k + 1
        contact.append(_contact_energy(runner.sim))

    rec = runner.run(Scenario("offset", duration, (offset,)), progress=after_step)
    designed = (rec["kinetic"] + rec["potential"])[1:]
    return designed, np.asarray(contact[:-1]), rec


def _largest_growth(s: np.ndarray) -> float:
    """max over t1 <= t2 of s(t2) - s(t1)."""
    return float(np.max(s - np.minimum.accumulate(s)))


@pytest.mark.parametrize("damping", sorted(DAMPING))
@pytest.mark.parametrize("name", sorted(OFFSETS))
def test_ipc_if_storage_with_contacts_and_object_never_grows(name: str, damping: str) -> None:
    """The bound, 1e-6 of the initial storage: the contact term 1/2 f p is exact for a
    linear spring, and MuJoCo's contact is close to one but not exactly (its impedance
    varies from 0.95 to 0.99 over the solimp width, and its force has a damping part).
    Measured: no growth at all at the default damping, at most 5e-8 of the initial storage
    with the light damping; a law whose translational force is 1.1 times the potential's
    gradient grows it by 8e-5 of it (translation_z, light damping)."""
    designed, contact, rec = _storage(OFFSETS[name], DAMPING[damping])
    total = designed + contact
    growth = _largest_growth(total)
    print(f"{name} ({damping} damping): storage {total[0]:.4f} -> {total[-1]:.4f} J "
          f"(designed {designed[0]:.4f} -> {designed[-1]:.4f}, contacts "
          f"{contact.min():.4f}..{contact.max():.4f}); "
          f"largest growth: total {growth:.2e}, designed alone {_largest_growth(designed):.2e}")
    assert rec["contact_count"].min() >= 1, "a fingertip lost contact"
    assert designed[0] > 0.5, "the springs did not start stretched"
    assert total[-1] < 0.5 * total[0], "the loop did not dissipate"
    assert growth <= 1e-6 * total[0], growth


@pytest.mark.parametrize("name", sorted(OFFSETS))
def test_ipc_if_designed_storage_gains_at_most_what_the_contacts_release(name: str) -> None:
    """Without the contact term, the storage (kinetic energy of hand and object + designed
    potential) can grow, but only by the energy the contacts' compliance gives back: over
    any interval by at most the range of the contact energy over the run."""
    designed, contact, _ = _storage(OFFSETS[name])
    growth = _largest_growth(designed)
    bound = float(contact.max() - contact.min())
    print(f"{name}: designed storage grows by at most {growth:.3e} J; contact energy range "
          f"{bound:.3e} J")
    assert growth <= bound
