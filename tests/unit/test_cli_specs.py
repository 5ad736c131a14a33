"""``--object sphere:D:M | cylinder:D:H:M | box:X:Y:Z:M`` (ipc_core.io.cli_specs): the
parsed objects, the errors naming the field, and where the option goes (InProcessRunner,
the graph's node parameters, the bag's metadata)."""

from __future__ import annotations

import argparse

import pytest

from ipc_core.errors import ConfigError
from ipc_core.io.cli_specs import (
    hand_arg,
    object_arg,
    object_dimensions,
    object_spec_text,
    parse_object_spec,
)
from ipc_core.model.objects import ObjectSpec


@pytest.mark.parametrize("text,shape,size,mass", [
    ("sphere:0.54:0.8", "sphere", (0.27,), 0.8),
    ("cylinder:0.04:0.1:0.06", "cylinder", (0.02, 0.05), 0.06),
    ("box:1:2:3:0.5", "box", (0.5, 1.0, 1.5), 0.5),
    (" Box : 1e-2 : 2e-2 : 3e-2 : 5e-3 ", "box", (0.005, 0.01, 0.015), 0.005),
])
def test_specs_parse_to_half_sizes(text: str, shape: str, size: tuple[float, ...],
                                   mass: float) -> None:
    obj = parse_object_spec(text)
    assert obj == ObjectSpec(shape, size, mass)
    assert object_dimensions(obj) == pytest.approx(tuple(2 * s for s in size), rel=1e-15)
    assert parse_object_spec(object_spec_text(obj)) == obj  # the text round-trips


def test_default_object_text() -> None:
    assert object_spec_text(ObjectSpec()) == "sphere:0.54:0.8"


@pytest.mark.parametrize("text,words", [
    ("cube:1:1", ["shape", "'cube'", "sphere:D:M", "cylinder:D:H:M", "box:X:Y:Z:M"]),
    ("", ["shape", "sphere:D:M"]),
    ("sphere:0.5", ["1 value(s)", "must be 2", "sphere:D:M"]),
    ("cylinder:0.5:0.8", ["2 value(s)", "must be 3", "cylinder:D:H:M"]),
    ("box:1:2:3:4:5", ["5 value(s)", "must be 4", "box:X:Y:Z:M"]),
    ("sphere:abc:0.8", ["field D (diameter)", "'abc'", "a number"]),
    ("cylinder:0.5:-1:0.8", ["field H (height", "'-1'", "> 0"]),
    ("box:1:0:1:1", ["field Y", "'0'", "> 0"]),
    ("box:1:1:1:nan", ["field M (mass [kg])", "'nan'", "finite"]),
    ("sphere:inf:1", ["field D", "'inf'", "finite"]),
])
def test_errors_name_the_field(text: str, words: list[str]) -> None:
    with pytest.raises(ConfigError) as exc:
        parse_object_spec(text)
    msg = str(exc.value)
    assert msg.startswith(f"--object {text!r}")
    for w in words:
        assert w in msg, msg
    # the argparse type shows the same message
    with pytest.raises(argparse.ArgumentTypeError, match="must be"):
        object_arg(text)


def test_hand_arg_passes_the_name_through_once_hand_by_name_takes_it() -> None:
    assert hand_arg("thesis") == "thesis"
    with pytest.raises(argparse.ArgumentTypeError, match="hand.name = 'nope'"):
        hand_arg("nope")


def test_in_process_runner_takes_a_spec() -> None:
    from ipc_core.loop.runner import InProcessRunner

    runner = InProcessRunner(obj="cylinder:0.5:0.6:0.6")
    assert runner.obj == ObjectSpec("cylinder", (0.25, 0.3), 0.6)
    assert runner.config.object_mass == 0.6  # the controller's model of it too


def test_graph_options_set_every_node_that_models_the_object() -> None:
    pytest.importorskip("ipc_bringup.graph")
    from ipc_bringup.cli import options, parser
    from ipc_bringup.graph import GraphOptions, bag_custom_data, node_commands

    opts = options(parser().parse_args(["--object", "box:0.4:0.5:0.6:0.7"]))
    assert opts.object == "box:0.4:0.5:0.6:0.7"
    cmds = node_commands(opts)

    def params(node: str) -> dict[str, str]:
        return params_of(cmds, node)

    size = "[0.2, 0.25, 0.3]"
    assert params("hand_sim")["object_shape"] == "box"
    assert params("hand_sim")["object_size"] == size
    assert params("hand_sim")["object_mass"] == "0.7"
    assert params("ipc_controller")["object_size"] == size
    assert params("ipc_controller")["object_model_mass"] == "0.7"
    assert params("surface_normals")["object_size"] == size
    assert "object_shape" not in params("disturbance")
    data = bag_custom_data(opts)
    assert data["object"] == "box" and data["object_size"] == str([0.2, 0.25, 0.3])
    # without --object the nodes keep their parameter files' object
    assert "object_shape" not in params_of(node_commands(GraphOptions()), "hand_sim")
    with pytest.raises(ValueError, match="field X"):
        GraphOptions(object="box:x:1:1:1")


def params_of(cmds: dict[str, list[str]], node: str) -> dict[str, str]:
    argv = cmds[node]
    return dict(argv[i + 1].split(":=", 1) for i, a in enumerate(argv) if a == "-p")
