"""Bad configuration fails at construction with a message naming the field."""

from __future__ import annotations

import numpy as np
import pytest

from ipc_core.control.controller import IpcController
from ipc_core.control.controller_config import ControllerConfig
from ipc_core.errors import ConfigError
from ipc_core.model.grasp import GraspSpec
from ipc_core.model.hand_description import thesis_hand
from ipc_core.model.objects import ObjectSpec
from ipc_core.sim.disturbance import WrenchProfile
from ipc_core.sim.normals import NormalsConfig


@pytest.mark.parametrize(("changes", "field"), [
    ({"stiffness_translational": (700.0, -1.0, 700.0)}, "stiffness_translational"),
    ({"stiffness_rotational": [[200, 300, 0], [300, 200, 0], [0, 0, 200]]},
     "stiffness_rotational"),
    ({"stiffness_rotational": [[200, 1, 0], [0, 200, 0], [0, 0, 200]]}, "stiffness_rotational"),
    ({"stiffness_translational": (0.0, 0.0, 0.0)}, "stiffness_translational"),
    ({"stiffness_translational": (np.nan, 700.0, 700.0)}, "stiffness_translational"),
    ({"damping_ratio": (0.9, 1.2, 0.9)}, "damping_ratio"),
    ({"damping_ratio": (-0.1, 0.9, 0.9)}, "damping_ratio"),
    ({"rest_length": -0.15}, "rest_length"),
    ({"rest_length": (0.15, 0.15, -0.1, 0.15)}, "rest_length"),
    ({"connection_stiffness": (800.0, 800.0, 800.0)}, "connection_stiffness"),
    ({"connection_stiffness": 0.0}, "connection_stiffness"),
    ({"internal_force": -5.0}, "internal_force"),
    ({"mode": "pid"}, "mode"),
    ({"coupling": 1.5}, "coupling"),
    ({"null_stiffness": -1.0}, "null_stiffness"),
    ({"torque_limit": 0.0}, "torque_limit"),
    ({"n_fingers": 2}, "n_fingers"),
    ({"internal_force_mode": "optimal"}, "internal_force_mode"),
    ({"friction_coefficient": 0.0}, "friction_coefficient"),
    ({"friction_coefficient": np.inf}, "friction_coefficient"),
    ({"friction_cone_margin": 0.0}, "friction_cone_margin"),
    ({"friction_cone_margin": 1.2}, "friction_cone_margin"),
    ({"internal_force_max_scale": 0.9}, "internal_force_max_scale"),
    ({"internal_force_max_scale": np.nan}, "internal_force_max_scale"),
])
def test_bad_controller_config_names_the_field(changes, field) -> None:
    with pytest.raises(ConfigError, match=field):
        ControllerConfig(**changes)


def test_with_changes_validates_and_keeps_the_original() -> None:
    cfg = ControllerConfig()
    with pytest.raises(ConfigError, match="stiffness_translational"):
        cfg.with_changes(stiffness_translational=(-700.0, 700.0, 700.0))
    with pytest.raises(ConfigError, match="no field"):
        cfg.with_changes(stiffnes=1.0)
    assert np.allclose(np.diag(cfg.k_trans), 700.0)
    softer = cfg.with_changes(stiffness_translational=500.0 * np.ones(3))
    assert np.allclose(np.diag(softer.k_trans), 500.0)


def test_wrong_number_of_fingers_for_the_hand() -> None:
    with pytest.raises(ConfigError, match="n_fingers"):
        IpcController(thesis_hand(), ControllerConfig(n_fingers=3))


@pytest.mark.parametrize(("factory", "field"), [
    (lambda: ObjectSpec("torus"), "shape"),
    (lambda: ObjectSpec("box", (0.1, 0.2)), "size"),
    (lambda: ObjectSpec(mass=-1.0), "mass"),
    (lambda: GraspSpec(coupling=2.0), "coupling"),
    (lambda: WrenchProfile(kind="ramp"), "kind"),
    (lambda: WrenchProfile(step_time=0.0), "step_time"),
    (lambda: NormalsConfig(source="camera"), "source"),
    (lambda: NormalsConfig(noise_std=-1.0), "noise_std"),
])
def test_other_configs_name_the_field(factory, field) -> None:
    with pytest.raises(ConfigError, match=field):
        factory()
