"""What a ``hand_sim`` run leaves behind: the state trajectory (npz), the run statistics
(json) and the real-time factor, counted from the first command (before it the simulator
only re-publishes its initial state)."""

from __future__ import annotations

import json
import time
from typing import Any

import numpy as np

from ipc_core.sim.simulation import HandSimulation
from ipc_ros_common.cycle_trace import process_cpu_seconds


class RunRecord:
    """The trajectory and the wall/CPU window of the run statistics.

    Args:
        timestep: the physics step [s] (the real-time factor's sim time per step).
        trajectory_file: write the trajectory here ('' = not recorded).
        stats_file: write the statistics here ('' = not written).
        joint_names: the joint names saved with the trajectory.
    """

    def __init__(self, timestep: float, trajectory_file: str, stats_file: str,
                 joint_names: list[str]) -> None:
        self.timestep = timestep
        self.trajectory_file = trajectory_file
        self.stats_file = stats_file
        self.joint_names = joint_names
        self.traj: list[np.ndarray] = []
        self.wall_start: float | None = None
        self.steps_at_start = 0
        self.cpu_at_start = 0.0

    def command(self, steps: int, first: bool) -> None:
        """A command was taken after ``steps`` steps (``first``: no command before it in
        this run): the window starts at the first one."""
        if self.wall_start is None or first:
            self.wall_start = time.perf_counter()
            self.steps_at_start = steps
            self.cpu_at_start = process_cpu_seconds()

    def elapsed(self) -> float:
        """Wall seconds since the first command (the window of the rates), 0 before."""
        return (time.perf_counter() - self.wall_start) if self.wall_start else 0.0

    def state(self, sim: HandSimulation) -> None:
        """A state went out: into the trajectory (once per sim time)."""
        if self.trajectory_file and (not self.traj or self.traj[-1][0] != sim.time):
            self.traj.append(np.concatenate([[sim.time], sim.object_pos, sim.object_quat,
                                             sim.q, sim.qd]))

    def figures(self, steps: int, with_cpu: bool) -> dict[str, Any]:
        """Wall time, real-time factor, steps and step rate of the window; its CPU (all
        threads of this process; ``with_cpu``: reads /proc, ~20 files) or 0."""
        wall = self.elapsed()
        n = steps - self.steps_at_start
        return {"wall_time": wall, "rtf": n * self.timestep / wall if wall > 0 else 0.0,
                "run_steps": n,
                "cpu_s": process_cpu_seconds() - self.cpu_at_start
                if self.wall_start and with_cpu else 0.0,
                "rate_hz": n / wall if wall > 0 else 0.0}

    def write(self, stats: dict[str, Any]) -> None:
        """The trajectory and ``stats`` into their files (those configured)."""
        if self.trajectory_file and self.traj:
            np.savez(self.trajectory_file, traj=np.array(self.traj),
                     joint_names=self.joint_names)
        if self.stats_file:
            with open(self.stats_file, "w", encoding="utf-8") as fh:
                json.dump(stats, fh, indent=1)
