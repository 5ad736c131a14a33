"""A node's object parameters: another shape than the hand's default object's without its
size is refused at start-up (configuration error, exit code 2) with the parameter named,
by each node that models the object."""

from __future__ import annotations

import subprocess
import sys

import pytest

from ipc_bringup.graph import NODES

pytestmark = pytest.mark.graph


@pytest.mark.parametrize("node", ["hand_sim", "ipc_controller", "surface_normals"])
def test_a_shape_without_its_size_is_refused_naming_the_parameter(
        ros_env: dict[str, str], node: str) -> None:
    module, _pkg = NODES[node]
    cmd = [sys.executable, "-m", module, "--ros-args", "-p", "hand:=dlr_hand2",
           "-p", "object_shape:=box"]
    proc = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=120)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 2, out
    # the declared default, [0.0], is "not given"
    assert f"{node}.object_size = [0.0]: must be given for object_shape 'box'" in out, out
