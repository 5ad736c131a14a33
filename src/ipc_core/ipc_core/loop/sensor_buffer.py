"""Stamped sensor samples paired with joint states, message-free.

Two pairing rules (:data:`PAIRINGS`), one buffer:

* ``exact`` (lockstep): the sample stamped exactly as asked (the controller asks for the
  previous state's normals), else the latest earlier one, which the caller treats as a
  degraded input. Deterministic: what is used never depends on arrival times.
* ``latest`` (real time, a real hand): the latest sample not newer than the state, if it
  is at most ``max_age`` older than the state; an older one is stale (the caller falls
  back). Never a wait: sensors at their own rates (a 30 Hz tracker beside 1 kHz joint
  states) pair with every state.

Stamps are integer nanoseconds (a ROS header's stamp), all of one clock.
"""

from __future__ import annotations

from typing import Generic, TypeVar

__all__ = ["PAIRINGS", "SensorBuffer"]

#: the pairing rules of a sensor with the joint states
PAIRINGS = ("exact", "latest")

T = TypeVar("T")


class SensorBuffer(Generic[T]):
    """The last ``capacity`` samples of one sensor, by stamp.

    Args:
        capacity: samples kept; the oldest goes when a new one would exceed it, >= 1.
    """

    def __init__(self, capacity: int = 8) -> None:
        if not (isinstance(capacity, int) and capacity >= 1):
            raise ValueError(f"SensorBuffer.capacity = {capacity!r}: must be an int >= 1")
        self.capacity = capacity
        self._samples: dict[int, T] = {}

    def __len__(self) -> int:
        return len(self._samples)

    def __contains__(self, ns: int) -> bool:
        return ns in self._samples

    def __bool__(self) -> bool:
        return bool(self._samples)

    @property
    def newest(self) -> int | None:
        """The newest stamp held, or None."""
        return max(self._samples) if self._samples else None

    def offer(self, ns: int, value: T) -> None:
        """The sample stamped ``ns`` (a repeated stamp replaces the earlier sample)."""
        store = self._samples
        store[ns] = value
        while len(store) > self.capacity:
            del store[min(store)]

    def get(self, ns: int) -> T | None:
        """The sample stamped exactly ``ns``, or None."""
        return self._samples.get(ns)

    def latest(self, ns: int) -> tuple[int, T] | None:
        """(stamp, sample) of the newest sample stamped ``<= ns``, or None."""
        store = self._samples
        value = store.get(ns)
        if value is not None:
            return ns, value
        older = [k for k in store if k <= ns]
        if not older:
            return None
        k = max(older)
        return k, store[k]

    def paired(self, ns: int, max_age_ns: int) -> tuple[int, T] | None:
        """The ``latest`` rule: (stamp, sample) of the newest sample stamped ``<= ns`` and
        ``>= ns - max_age_ns``, or None (none yet, or all stale)."""
        got = self.latest(ns)
        if got is None or ns - got[0] > max_age_ns:
            return None
        return got

    def forget_before(self, ns: int) -> None:
        """Drop the samples stamped ``< ns``."""
        store = self._samples
        for k in [k for k in store if k < ns]:
            del store[k]

    def keep_not_newer(self, ns: int) -> None:
        """Drop the samples stamped ``> ns`` (after a stamp went back: a new run)."""
        store = self._samples
        for k in [k for k in store if k > ns]:
            del store[k]

    def clear(self) -> None:
        self._samples.clear()
