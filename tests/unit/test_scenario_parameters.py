"""A scenario handed to the graph as node parameters is the same scenario when the nodes
parse it back (the launcher's Scenario objects and the built-ins alike)."""

from __future__ import annotations

import pytest

from ipc_core.errors import IpcError
from ipc_core.loop.scenario import (
    NormalsDropout,
    PoseStep,
    Scenario,
    builtin_scenarios,
    node_parameters,
    parse_dropouts,
    parse_pose_steps,
)
from ipc_core.sim.disturbance import WrenchProfile


def _round_trip(s: Scenario) -> Scenario:
    per = node_parameters(s)
    ctl, sim, nrm = per["ipc_controller"], per["hand_sim"], per["surface_normals"]
    wrench = {k: (tuple(v) if isinstance(v, list) else v) for k, v in per["disturbance"].items()}
    return Scenario(
        s.name, s.duration,
        pose_steps=parse_pose_steps(ctl.get("pose_steps", [])),
        wrench=WrenchProfile(**wrench),
        gravity_on_at=sim.get("gravity_on_at"),
        compensation_on_at=ctl.get("compensation_on_at"),
        normals_dropouts=parse_dropouts(nrm.get("normals_dropouts", [])))


@pytest.mark.parametrize("name", sorted(builtin_scenarios()))
def test_builtin_scenarios_survive_the_parameters(name: str) -> None:
    s = builtin_scenarios()[name]
    assert _round_trip(s) == s


def test_a_scenario_of_every_kind_survives_the_parameters() -> None:
    s = Scenario("mine", 2.0,
                 pose_steps=(PoseStep(0.1, (0.1, -0.2, 0.3), (0.0, 0.4, -0.5)),
                             PoseStep(1.0, (0.0, 0.0, 0.1))),
                 wrench=WrenchProfile(kind="step", start=0.5,
                                      wrench=(1.0, 2.0, 3.0, 0.1, 0.2, 0.3)),
                 gravity_on_at=0.2, compensation_on_at=0.7,
                 normals_dropouts=(NormalsDropout(2, 0.3, 0.05),))
    assert _round_trip(s) == s


def test_a_bad_flat_layout_names_the_parameter() -> None:
    with pytest.raises(IpcError, match="pose_steps"):
        parse_pose_steps([0.0, 1.0])
