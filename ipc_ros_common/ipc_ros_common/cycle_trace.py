"""Opt-in timestamps of the lockstep critical path, for the cycle budget of scripts/bench.py.

With ``IPC_TRACE_DIR`` set, a node appends ``(mark, time.monotonic_ns())`` at its marks and
writes them to ``<dir>/<node>.npy`` at exit; without it, :meth:`CycleTrace.mark` is one
attribute test. CLOCK_MONOTONIC is one clock for all processes of the machine, so the marks
of hand_sim (command in, state out) and ipc_controller (state in, command out) interleave
into the four segments of one lockstep cycle (:func:`cycle_budget`).

:func:`process_cpu_seconds` is the other half of the budget: the CPU a whole process (every
thread, DDS threads included) has used, whose difference over a run divided by its steps is
that node's CPU per cycle. The segments say where the latency of one cycle goes; the CPU per
cycle says whether the machine's cores can carry the cycle rate at all.
"""

from __future__ import annotations

import array
import atexit
import os
import time
from pathlib import Path

import numpy as np

COMMAND_IN, STATE_OUT, STATE_IN, COMMAND_OUT = 0, 1, 2, 3
SEGMENTS = ("hand_sim: command in -> joint state published",
            "DDS: joint state -> controller callback",
            "controller: joint state in -> command published",
            "DDS: command -> hand_sim callback")


def process_cpu_seconds(pid: int | str = "self") -> float:
    """CPU time [s] used so far by every thread of process ``pid`` (user + system).

    Summed from ``/proc/<pid>/task/*/schedstat`` (nanoseconds); where scheduler statistics
    are not available, from ``/proc/<pid>/stat`` (clock ticks, 10 ms). Raises OSError when
    the process is gone. Threads that already ended are not counted (the nodes' DDS threads
    live as long as the process).
    """
    base = Path("/proc") / str(pid)
    total = 0
    try:
        for task in (base / "task").iterdir():
            try:
                total += int((task / "schedstat").read_text().split()[0])
            except (FileNotFoundError, ProcessLookupError):
                continue  # a thread that just ended
        return total * 1e-9
    except (FileNotFoundError, IndexError, ValueError):
        if not base.exists():
            raise
    fields = (base / "stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class CycleTrace:
    def __init__(self, node: str) -> None:
        out = os.environ.get("IPC_TRACE_DIR", "")
        self.enabled = bool(out)
        self._buf = array.array("q")
        if self.enabled:
            path = Path(out) / f"{node}.npy"
            atexit.register(self._dump, path)

    def mark(self, code: int) -> None:
        if self.enabled:
            self._buf.append(code)
            self._buf.append(time.monotonic_ns())

    def _dump(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.save(path, np.frombuffer(self._buf, dtype=np.int64).reshape(-1, 2))


def cycle_budget(trace_dir: str | Path, skip: float = 0.1) -> dict[str, dict[str, float]]:
    """Median / mean / p90 [us] of each segment over the complete cycles of a traced run
    (the first ``skip`` fraction dropped as start-up)."""
    parts = [np.load(p) for p in Path(trace_dir).glob("*.npy")]
    if not parts:
        return {}
    ev = np.concatenate(parts)
    ev = ev[np.argsort(ev[:, 1], kind="stable")]
    codes, t = ev[:, 0], ev[:, 1]
    # a complete cycle: COMMAND_IN, STATE_OUT, STATE_IN, COMMAND_OUT, COMMAND_IN in a row
    n = codes.size - 4
    if n <= 0:
        return {}
    ok = np.ones(n, dtype=bool)
    for j, c in enumerate((COMMAND_IN, STATE_OUT, STATE_IN, COMMAND_OUT, COMMAND_IN)):
        ok &= codes[j:j + n] == c
    idx = np.flatnonzero(ok)
    idx = idx[int(skip * idx.size):]
    out: dict[str, dict[str, float]] = {}
    total = np.zeros(idx.size)
    for j, name in enumerate(SEGMENTS):
        d = (t[idx + j + 1] - t[idx + j]) / 1e3
        total += d
        out[name] = {"median": round(float(np.median(d)), 1), "mean": round(float(d.mean()), 1),
                     "p90": round(float(np.percentile(d, 90)), 1)}
    out["cycle"] = {"median": round(float(np.median(total)), 1),
                    "mean": round(float(total.mean()), 1),
                    "p90": round(float(np.percentile(total, 90)), 1), "n": int(idx.size)}
    return out
