#!/usr/bin/env python3
"""`make demo`: an IPC-IF grasp of the sphere, rotz(0.6 rad) then tranx(0.40), with plots.

By default it runs the ROS 2 node graph through the launcher (``ipc_bringup``) on the
'demo' scenario in lockstep, records every topic into a rosbag2 bag (``--out``/bag), reads
the bag back with rosbags into arrays, prints the final pose errors and writes the plots, the
recording (recording.npz) and a video of the grasp (MP4, rendered offscreen with MuJoCo) to
``--out``. ``--backend inprocess`` runs the in-process closed
loop instead (simulation + normals + controller, no ROS; the same trajectory).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from ipc_core.control.controller_config import MODES
from ipc_core.loop.runner import BACKENDS, InProcessRunner
from ipc_core.loop.scenario import builtin_scenarios, scenario_by_name
from ipc_core.model.hand_description import hand_by_name
from ipc_core.model.rotations import quat_to_mat, rotation_angle
from ipc_core.report.plots import PlotUnits, plot_run
from ipc_core.report.progress import PhaseLog
from ipc_core.report.video import render_video

HAND = "thesis"  # the demo's hand, on both backends


def _simulation_xml() -> str:
    """The MJCF both backends simulate: the demo's hand and the default object."""
    from ipc_core.model.objects import ObjectSpec
    from ipc_core.sim.simulation import HandSimulation

    return HandSimulation(hand_by_name(HAND), ObjectSpec()).xml


def main(argv: list[str] | None = None) -> int:
    """Run the demo and write its outputs; 0 on success."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    scenarios = sorted(builtin_scenarios())
    parser.add_argument("--out", type=Path, default=Path("out/demo"), metavar="DIR",
                        help="output folder: recording.npz, the plots (PNG), the bag "
                             "(ros backend) (default out/demo)")
    parser.add_argument("--mode", choices=MODES, default="ipc_if",
                        help=f"controller: {', '.join(MODES)} (default ipc_if)")
    parser.add_argument("--scenario", default="demo", choices=scenarios, metavar="NAME",
                        help=f"built-in scenario: {', '.join(scenarios)} (default demo)")
    parser.add_argument("--backend", choices=sorted(BACKENDS), default="ros",
                        help="; ".join(f"{k}: {v}" for k, v in sorted(BACKENDS.items()))
                             + " (default ros; the bag goes to OUT/bag)")
    args = parser.parse_args(argv)
    log = PhaseLog("demo")
    hand = hand_by_name(HAND)
    args.out.mkdir(parents=True, exist_ok=True)
    scenario = scenario_by_name(args.scenario, hand.length_unit)
    start = time.perf_counter()
    if args.backend == "ros":
        from ipc_bringup.experiments import run_scenario_ros

        with log.phase(f"{scenario.name} ({scenario.duration:g} s sim) through the ROS graph"):
            arrays = run_scenario_ros(scenario, args.mode, args.out, hand=HAND)
        where = f"ROS graph, lockstep, bag {args.out / 'bag'}"
    else:
        with log.phase(f"{scenario.name} ({scenario.duration:g} s sim) in-process"):
            rec = InProcessRunner(hand, config_overrides={"mode": args.mode}).run(scenario)
        rec.save(str(args.out / "recording.npz"))
        arrays = rec.arrays
        where = "in-process"
    wall = time.perf_counter() - start
    pos_err = arrays["frame_pos"][-1] - arrays["desired_pos"][-1]
    rot_err = rotation_angle(quat_to_mat(arrays["frame_quat"][-1]),
                             quat_to_mat(arrays["desired_quat"][-1]))
    moved = arrays["object_pos"][-1] - arrays["object_pos"][0]
    turned = rotation_angle(quat_to_mat(arrays["object_quat"][0]),
                            quat_to_mat(arrays["object_quat"][-1]))
    with log.phase("plots"):
        paths = plot_run(arrays, args.out, f"{args.scenario}_{args.mode}",
                         units=PlotUnits.of(hand))
    print(f"scenario {scenario.name} ({scenario.duration:.1f} s simulated, {wall:.1f} s wall, "
          f"{where}), controller {args.mode}")
    print(f"final virtual-frame position error [mm]: {np.round(pos_err * 1e3, 3).tolist()}"
          f"  |e| = {np.linalg.norm(pos_err) * 1e3:.3f} mm")
    print(f"final virtual-frame orientation error: {rot_err * 1e3:.3f} mrad")
    print(f"object moved {np.round(moved, 4).tolist()}, turned {turned:.4f} rad")
    print(f"fingertip contacts kept throughout: {bool(arrays['contact_count'].min() >= 1)}")
    print(f"recording: {args.out / 'recording.npz'}")
    print("plots:", ", ".join(str(p) for p in paths))
    video = render_video(_simulation_xml(), arrays, args.out / f"{args.scenario}_{args.mode}.mp4")
    print(f"video: {video.path} ({video.size_bytes / 1e3:.0f} kB, {video.frames} frames, "
          f"{video.seconds:.1f} s simulated)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
