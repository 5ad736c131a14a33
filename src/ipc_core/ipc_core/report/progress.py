"""Progress lines of a long run on stderr: one when a phase starts, one when it ends.

The scripts (``bench.py``, ``reproduce_thesis.py``, ``demo.py``) take minutes; a line per
phase with the elapsed wall time says what runs and how far it got, without touching
stdout (where ``bench.py --json`` writes its result)::

    [bench    0.0 s] sample states ...
    [bench    3.1 s] sample states done (3.1 s)
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TextIO

__all__ = ["PhaseLog"]


class PhaseLog:
    """Timestamped progress lines of one run.

    Args:
        name: what runs (the lines' prefix).
        stream: where the lines go (default: ``sys.stderr`` at the time of writing).
        clock: wall-time source [s] (injectable for tests).
    """

    def __init__(self, name: str, stream: TextIO | None = None,
                 clock: Callable[[], float] = time.perf_counter) -> None:
        self.name = name
        self.stream = stream
        self.clock = clock
        self.start = clock()

    @property
    def elapsed(self) -> float:
        """Wall seconds since the log was created."""
        return self.clock() - self.start

    def line(self, text: str) -> None:
        """One line ``[name elapsed s] text``."""
        out = self.stream if self.stream is not None else sys.stderr
        print(f"[{self.name} {self.elapsed:7.1f} s] {text}", file=out, flush=True)

    @contextmanager
    def phase(self, label: str) -> Iterator[None]:
        """A line when ``label`` starts and one with its duration when it ends."""
        self.line(f"{label} ...")
        t0 = self.clock()
        yield
        self.line(f"{label} done ({self.clock() - t0:.1f} s)")
