"""M(theta) and g(theta) of the controller's model against the thesis's tables, computed
without MuJoCo.

The hand model (``HandModel``) gets M and g from MuJoCo on the generated MJCF; the test in
``test_kinematics.py`` compares them with MuJoCo on the same file, which cannot catch a wrong
MJCF (a link mass on the wrong body, a capsule on the wrong axis, a missing inertia). Here
they come from the DH chain of Table 3.1 (eq. 3.1 written out again below, not the
project's ``dh_kinematics``) and the link data of Table 4.3: each link a capsule of
uniform density along its x axis (a cylinder of length l and two hemispherical caps of
radius r), each finger's abduction body a point-like inertia at the base. Then

    M = sum_b  m_b Jv_b^T Jv_b + Jw_b^T (R_b I_b R_b^T) Jw_b   (+ armature on the diagonal)
    g = -sum_b m_b Jv_b^T g_world

with Jv_b, Jw_b the Jacobians of body b's centre of mass: the composite-body definition of
the joint-space inertia, independent of MuJoCo's recursive algorithms.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ipc_core.model.hand_description import FingerSpec, HandDescription, dlr_hand2, thesis_hand
from ipc_core.model.hand_model import HandModel


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


_RX90 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def capsule_inertia(mass: float, length: float, radius: float) -> np.ndarray:
    """Principal inertia about the centre of mass of a uniform capsule along x (closed form:
    cylinder plus two hemispheres, each cap's centroid 3r/8 from its flat face)."""
    v_cyl = math.pi * radius ** 2 * length
    v_caps = 4.0 / 3.0 * math.pi * radius ** 3
    m_cyl = mass * v_cyl / (v_cyl + v_caps)
    m_caps = mass - m_cyl
    axial = m_cyl * radius ** 2 / 2.0 + m_caps * 2.0 * radius ** 2 / 5.0
    transverse = (m_cyl * (radius ** 2 / 4.0 + length ** 2 / 12.0)
                  + m_caps * (2.0 * radius ** 2 / 5.0 + length ** 2 / 4.0
                              + 3.0 * length * radius / 8.0))
    return np.diag([axial, transverse, transverse])


def finger_bodies(f: FingerSpec, q: np.ndarray) -> list[tuple[float, np.ndarray, np.ndarray,
                                                               np.ndarray, np.ndarray]]:
    """(mass, com, world inertia, Jv (3, 4), Jw (3, 4)) of each moving body of one finger."""
    rot = _rz(f.base_yaw)
    origin = np.asarray(f.base_pos, dtype=float)
    axes: list[np.ndarray] = [rot[:, 2].copy()]
    origins: list[np.ndarray] = [origin.copy()]
    bodies = []

    def jacobians(point: np.ndarray, n_joints: int) -> tuple[np.ndarray, np.ndarray]:
        jv, jw = np.zeros((3, 4)), np.zeros((3, 4))
        for j in range(n_joints):
            jv[:, j] = np.cross(axes[j], point - origins[j])
            jw[:, j] = axes[j]
        return jv, jw

    # the abduction body: mass at the base, diagonal inertia 0.4 m r^2 (a small sphere)
    r0 = f.link_radii[0]
    i_abd = np.eye(3) * 0.4 * f.base_mass * r0 * r0
    jv, jw = jacobians(origin, 1)
    bodies.append((f.base_mass, origin.copy(), i_abd, jv, jw))
    frame = rot @ _rz(q[0]) @ _RX90
    pos = origin.copy()
    for k in range(3):
        axes.append(frame[:, 2].copy())
        origins.append(pos.copy())
        frame = frame @ _rz(q[k + 1])
        length = f.link_lengths[k]
        com = pos + frame[:, 0] * (length / 2.0)
        inertia = frame @ capsule_inertia(f.link_masses[k], length, f.link_radii[k]) @ frame.T
        jv, jw = jacobians(com, k + 2)
        bodies.append((f.link_masses[k], com, inertia, jv, jw))
        pos = pos + frame[:, 0] * length
    return bodies


def independent_mass_and_gravity(hand: HandDescription, q: np.ndarray
                                 ) -> tuple[np.ndarray, np.ndarray]:
    nv = 4 * hand.n_fingers
    mass = np.zeros((nv, nv))
    grav = np.zeros(nv)
    g_world = np.asarray(hand.gravity, dtype=float)
    for i, f in enumerate(hand.fingers):
        sl = slice(4 * i, 4 * i + 4)
        for m, _com, inertia, jv, jw in finger_bodies(f, q[sl]):
            mass[sl, sl] += m * jv.T @ jv + jw.T @ inertia @ jw
            grav[sl] -= m * jv.T @ g_world
    mass += np.eye(nv) * hand.armature
    return mass, grav


@pytest.mark.parametrize("make_hand", [thesis_hand, dlr_hand2], ids=["thesis", "dlr_hand2"])
def test_mass_matrix_and_gravity_equal_the_tables(make_hand) -> None:  # noqa: ANN001
    hand = make_hand()
    model = HandModel(hand)
    rng = np.random.default_rng(7)
    lo = np.array([lim[0] for f in hand.fingers for lim in f.joint_limits])
    hi = np.array([lim[1] for f in hand.fingers for lim in f.joint_limits])
    for _ in range(100):
        q = rng.uniform(lo, hi)
        model.update(q)
        m_ref, g_ref = independent_mass_and_gravity(hand, q)
        m_model = model.mass_matrix()
        scale_m = np.abs(m_ref).max()
        scale_g = np.abs(g_ref).max()
        assert np.abs(m_model - m_ref).max() <= 1e-9 * scale_m
        assert np.abs(model.gravity - g_ref).max() <= 1e-9 * scale_g


def test_table_4_3_link_data_of_the_thesis_hand() -> None:
    """The thesis hand carries Table 4.3's links: lengths 1 / 0.53 / 0.53, masses
    2.49 / 1.25 / 1.25, radii 0.04 / 0.04 / 0.02, four fingers at the 4.1.3 bases."""
    hand = thesis_hand()
    assert hand.n_fingers == 4
    for f in hand.fingers:
        assert f.link_lengths == (1.0, 0.53, 0.53)
        assert f.link_masses == (2.49, 1.25, 1.25)
        assert f.link_radii == (0.04, 0.04, 0.02)
    assert [f.base_pos for f in hand.fingers] == [
        (-0.7, 0.0, 0.0), (0.6, -0.4, 0.0), (0.7, 0.0, 0.0), (0.6, 0.4, 0.0)]
