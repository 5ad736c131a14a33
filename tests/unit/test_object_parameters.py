"""The nodes' object parameters: what is not given is the hand's default object's
(ipc_core.model.scales.object_from_parameters), so a node started with a hand and no object
grasps that hand's object, as the in-process runner does."""

from __future__ import annotations

import pytest

from ipc_core.errors import ConfigError
from ipc_core.model.hand_description import hand_by_name
from ipc_core.model.objects import ObjectSpec
from ipc_core.model.scales import default_object, object_from_parameters


@pytest.mark.parametrize("name", ["thesis", "dlr_hand2", "tripod"])
def test_no_object_parameter_is_the_hand_default_object(name: str) -> None:
    hand = hand_by_name(name)
    assert object_from_parameters(hand) == default_object(hand)
    # the nodes' declared defaults: "", [0.0], 0.0, 0.0
    assert object_from_parameters(hand, "", [0.0], 0.0, 0.0) == default_object(hand)


def test_the_thesis_hand_keeps_the_thesis_sphere() -> None:
    assert object_from_parameters(hand_by_name("thesis")) == ObjectSpec("sphere", (0.27,), 0.8,
                                                                        1.0)


def test_each_parameter_given_overrides_only_itself() -> None:
    hand = hand_by_name("dlr_hand2")
    ref = default_object(hand)
    assert object_from_parameters(hand, mass=0.1) == ObjectSpec("sphere", ref.size, 0.1,
                                                                ref.friction)
    assert object_from_parameters(hand, size=[0.03]) == ObjectSpec("sphere", (0.03,), ref.mass,
                                                                   ref.friction)
    assert object_from_parameters(hand, friction=0.5).friction == 0.5
    box = object_from_parameters(hand, "box", [0.01, 0.02, 0.03], 0.2, 0.7)
    assert box == ObjectSpec("box", (0.01, 0.02, 0.03), 0.2, 0.7)


def test_another_shape_needs_its_size_and_the_error_names_the_parameter() -> None:
    hand = hand_by_name("dlr_hand2")
    with pytest.raises(ConfigError, match=r"hand_sim\.object_size = \[\]: must be given for "
                                          r"object_shape 'box'"):
        object_from_parameters(hand, "box", [], owner="hand_sim")
    with pytest.raises(ConfigError, match=r"ipc_controller\.object_size = \(0\.01, 0\.02\): "
                                          r"must be 3 values"):
        object_from_parameters(hand, "box", [0.01, 0.02], owner="ipc_controller")
    with pytest.raises(ConfigError, match=r"hand_sim\.object_shape = 'cube'"):
        object_from_parameters(hand, "cube", [0.01], owner="hand_sim")
    with pytest.raises(ConfigError, match=r"hand_sim\.object_mass = -1\.0: must be > 0"):
        object_from_parameters(hand, mass=-1.0, owner="hand_sim")


def test_graph_records_the_object_hand_sim_resolves() -> None:
    pytest.importorskip("ipc_bringup.graph")
    from ipc_bringup.graph import GraphOptions, bag_custom_data

    data = bag_custom_data(GraphOptions(hand="dlr_hand2"))
    assert (data["object"], data["object_size"], data["object_mass"]) == \
        ("sphere", "[0.02025]", "0.06")
    data = bag_custom_data(GraphOptions())
    assert (data["object"], data["object_size"], data["object_mass"]) == \
        ("sphere", "[0.27]", "0.8")
    data = bag_custom_data(GraphOptions(hand="dlr_hand2",
                                        params={"hand_sim": ["object_mass:=0.1"]}))
    assert (data["object_size"], data["object_mass"]) == ("[0.02025]", "0.1")
