#!/usr/bin/env python3
"""`make demo`: an IPC-IF grasp of the sphere, rotz(0.6 rad) then tranx(0.40), with plots.

Runs the in-process closed loop (simulation + normals + controller, no ROS) on the 'demo'
scenario, prints the final pose errors and writes the plots and the recording to --out.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from ipc_core.plots import plot_run
from ipc_core.rotations import quat_to_mat, rotation_angle
from ipc_core.runner import InProcessRunner
from ipc_core.scenario import scenario_by_name


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("out/demo"))
    parser.add_argument("--mode", choices=("ipc", "ipc_if"), default="ipc_if")
    parser.add_argument("--scenario", default="demo")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    scenario = scenario_by_name(args.scenario)
    runner = InProcessRunner(config_overrides={"mode": args.mode})
    start = time.perf_counter()
    rec = runner.run(scenario)
    wall = time.perf_counter() - start
    pos_err = rec["frame_pos"][-1] - rec["desired_pos"][-1]
    rot_err = rotation_angle(quat_to_mat(rec["frame_quat"][-1]),
                             quat_to_mat(rec["desired_quat"][-1]))
    moved = rec["object_pos"][-1] - rec["object_pos"][0]
    turned = rotation_angle(quat_to_mat(rec["object_quat"][0]), quat_to_mat(rec["object_quat"][-1]))
    rec.save(str(args.out / "recording.npz"))
    paths = plot_run(rec.arrays, args.out, f"{args.scenario}_{args.mode}")
    print(f"scenario {scenario.name} ({scenario.duration:.1f} s simulated, {wall:.1f} s wall), "
          f"controller {args.mode}")
    print(f"final virtual-frame position error [mm]: {np.round(pos_err * 1e3, 3).tolist()}"
          f"  |e| = {np.linalg.norm(pos_err) * 1e3:.3f} mm")
    print(f"final virtual-frame orientation error: {rot_err * 1e3:.3f} mrad")
    print(f"object moved {np.round(moved, 4).tolist()}, turned {turned:.4f} rad")
    print(f"fingertip contacts kept throughout: {bool(rec['contact_count'].min() >= 1)}")
    print("plots:", ", ".join(str(p) for p in paths))
    return 0


if __name__ == "__main__":
    sys.exit(main())
