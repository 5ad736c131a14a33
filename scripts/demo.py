#!/usr/bin/env python3
"""`make demo`: an IPC-IF grasp of the sphere, rotz(0.6 rad) then tranx(0.40), with plots.

By default it runs the ROS 2 node graph through the launcher (``ipc_bringup``) on the
'demo' scenario in lockstep, records every topic into a rosbag2 bag (``--out``/bag), reads
the bag back with rosbags into arrays, prints the final pose errors and writes the plots, the
recording (recording.npz) and a video of the grasp (MP4, rendered offscreen with MuJoCo) to
``--out``. ``--backend inprocess`` runs the in-process closed
loop instead (simulation + normals + controller, no ROS; the same trajectory).

``--out DIR`` also gets ``summary.json``: the run's figures in SI
(``ipc_core.report.summary.run_summary``: hand, object, scenario, mode, contacts_kept,
object_displacement_max_m, frame_position_error_final_m, frame_orientation_error_final_rad,
saturated_fraction, ...; lengths in metres by ``metres_per_length_unit``). The console
lines give lengths in mm for an SI hand, in the hand's own unit otherwise (``length_text``).
``--json`` prints the same summary as the last line of stdout (one JSON object).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

from ipc_core.report.render import ensure_offscreen_gl

# offscreen GL for the video, chosen before anything imports mujoco or OpenGL (they read it
# at import; the call in render_video comes too late here)
ensure_offscreen_gl()


from ipc_core.control.controller_config import MODES  # noqa: E402
from ipc_core.io.cli_specs import (  # noqa: E402
    OBJECT_SPEC_HELP,
    hand_arg,
    hand_help,
    object_arg,
    object_spec_text,
)
from ipc_core.loop.runner import BACKENDS, InProcessRunner  # noqa: E402
from ipc_core.loop.scenario import builtin_scenarios, scenario_by_name  # noqa: E402
from ipc_core.model.hand_description import hand_by_name  # noqa: E402
from ipc_core.model.rotations import quat_to_mat, rotation_angle  # noqa: E402
from ipc_core.report.plots import PlotUnits, plot_run  # noqa: E402
from ipc_core.report.progress import PhaseLog  # noqa: E402
from ipc_core.report.summary import (  # noqa: E402
    length_text,
    metres_per_length_unit,
    run_summary,
)
from ipc_core.report.video import render_video  # noqa: E402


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
    parser.add_argument("--hand", default="thesis", type=hand_arg, metavar="NAME",
                        help=hand_help())
    parser.add_argument("--object", default=None, type=object_arg, metavar="SPEC",
                        help=OBJECT_SPEC_HELP)
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="simulated seconds (default: the scenario's)")
    parser.add_argument("--json", action="store_true",
                        help="print the run's summary (OUT/summary.json) as the last line "
                             "of stdout, one JSON object")
    parser.add_argument("--no-video", action="store_true", help="skip the MP4")
    args = parser.parse_args(argv)
    log = PhaseLog("demo")
    hand = hand_by_name(args.hand)
    scenario = scenario_by_name(args.scenario, hand.length_unit)
    if args.duration is not None:
        try:
            scenario = replace(scenario, duration=args.duration)
        except ValueError as exc:  # ConfigError: names the field and the rule
            parser.error(str(exc))
    args.out.mkdir(parents=True, exist_ok=True)
    # the in-process loop of the run: on the ros backend, the model hand_sim simulates (the
    # video's) and the controller's configuration (its torque limit), built the same way
    runner = InProcessRunner(hand, args.object, config_overrides={"mode": args.mode})
    obj = runner.obj  # --object, else the default
    start = time.perf_counter()
    if args.backend == "ros":
        from ipc_bringup.experiments import run_scenario_ros

        with log.phase(f"{scenario.name} ({scenario.duration:g} s sim) through the ROS graph"):
            arrays = run_scenario_ros(scenario, args.mode, args.out, hand=args.hand,
                                      obj=object_spec_text(obj))
        where = f"ROS graph, lockstep, bag {args.out / 'bag'}"
    else:
        with log.phase(f"{scenario.name} ({scenario.duration:g} s sim) in-process"):
            rec = runner.run(scenario)
        rec.save(str(args.out / "recording.npz"))
        arrays = rec.arrays
        where = "in-process"
    wall = time.perf_counter() - start
    summary = run_summary(arrays, hand, obj, hand_name=args.hand, scenario=scenario.name,
                          mode=args.mode, torque_limit=runner.config.torque_limit,
                          backend=args.backend)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n",
                                           encoding="utf-8")
    moved = (arrays["object_pos"][-1] - arrays["object_pos"][0]) * metres_per_length_unit(hand)
    turned = rotation_angle(quat_to_mat(arrays["object_quat"][0]),
                            quat_to_mat(arrays["object_quat"][-1]))
    with log.phase("plots"):
        paths = plot_run(arrays, args.out, f"{args.scenario}_{args.mode}",
                         units=PlotUnits.of(hand))
    print(f"scenario {scenario.name} ({scenario.duration:.1f} s simulated, {wall:.1f} s wall, "
          f"{where}), controller {args.mode}, hand {args.hand}, object {summary['object']}")
    print(f"final virtual-frame position error: "
          f"{length_text(summary['frame_position_error_final_m'], hand)}")
    print(f"final virtual-frame orientation error: "
          f"{summary['frame_orientation_error_final_rad'] * 1e3:.3f} mrad")
    print(f"object moved {length_text(moved, hand)} (at most "
          f"{length_text(summary['object_displacement_max_m'], hand)}), turned {turned:.4f} rad")
    print(f"fingertip contacts kept throughout: {summary['contacts_kept']}")
    print(f"ticks with a joint at its torque limit: {summary['saturated_fraction']:.2%}")
    print(f"recording: {args.out / 'recording.npz'}, summary: {args.out / 'summary.json'}")
    print("plots:", ", ".join(str(p) for p in paths))
    if not args.no_video:
        video = render_video(runner.sim.xml, arrays, args.out / f"{args.scenario}_{args.mode}.mp4")
        print(f"video: {video.path} ({video.size_bytes / 1e3:.0f} kB, {video.frames} frames, "
              f"{video.seconds:.1f} s simulated)")
    if args.json:
        print(json.dumps(summary), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
