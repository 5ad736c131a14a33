"""Health counters of a node (message-free): rejected inputs, active fallbacks, events.

A node owns one :class:`Health`; its callbacks call :meth:`Health.reject` for every
rejected message (which also decides whether the warning is due, throttled per input and
field), :meth:`Health.set_fallback` when a fallback starts or ends, and :meth:`Health.event`
for things worth counting (watchdog trips, resets, saturation). :meth:`Health.status` turns
the counters into (level, summary, key/value pairs), which the node copies into a
``diagnostic_msgs/DiagnosticStatus`` on ``/diagnostics``.

The level is decided here, for every node alike, as ``diagnostic_updater`` users read it:

* ERROR while a fallback of :data:`ERROR_FALLBACKS` is active (the hand is no longer
  controlled by the control law: the simulator's command watchdog holds the joints, the
  controller holds them), and in the report that follows an event of :data:`ERROR_EVENTS`
  (a divergence: the simulator restored a checkpoint);
* WARN while any other fallback is active (a degraded input: normals held, the IPC springs
  instead of IPC-IF, a lost contact, a finger near slip, an ill-conditioned inertia), and in
  the report that follows a rejected message;
* OK otherwise.

An event or a rejection raises the level of the one report after it (what happened since
the previous :meth:`Health.status`), so a recovered divergence shows once as ERROR and the
status then returns to what is active now.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from .input_checks import CheckResult

OK_LEVEL, WARN_LEVEL, ERROR_LEVEL = 0, 1, 2

__all__ = ["Health", "OK_LEVEL", "WARN_LEVEL", "ERROR_LEVEL", "ERROR_FALLBACKS",
           "ERROR_EVENTS", "fallback_level"]

#: fallbacks during which the hand is not under the control law: level ERROR
ERROR_FALLBACKS = frozenset({"watchdog_hold", "hold", "state_timeout", "shutdown"})
#: events that make the next report ERROR (counted, then recovered from)
ERROR_EVENTS = frozenset({"divergence"})


def fallback_level(name: str) -> int:
    """The diagnostic level of fallback ``name`` while it is active (ERROR or WARN)."""
    return ERROR_LEVEL if name in ERROR_FALLBACKS else WARN_LEVEL


@dataclass
class _Fallback:
    active: bool = False
    since: float = 0.0
    activations: int = 0
    reason: str = ""


@dataclass
class Health:
    """Counters and throttling of one node.

    Args:
        name: node name (the diagnostic status name).
        throttle_s: minimum wall time between two warnings of the same input and field.
        clock: monotonic time source (injectable for tests).
    """

    name: str
    throttle_s: float = 2.0
    clock: Callable[[], float] = time.monotonic
    rejected: dict[str, int] = field(default_factory=dict)
    events: dict[str, int] = field(default_factory=dict)
    fallbacks: dict[str, _Fallback] = field(default_factory=dict)
    last_rejection: str = ""
    _last_warn: dict[tuple[str, str], float] = field(default_factory=dict)
    _suppressed: dict[tuple[str, str], int] = field(default_factory=dict)
    _n_active: int = 0
    _reported_events: dict[str, int] = field(default_factory=dict)
    _reported_rejected: int = 0

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())

    @property
    def active_fallbacks(self) -> list[str]:
        return sorted(k for k, f in self.fallbacks.items() if f.active)

    @property
    def any_active(self) -> bool:
        """Whether a fallback is active (cheap: the controller asks every tick)."""
        return self._n_active > 0

    def reject(self, source: str, result: CheckResult) -> str | None:
        """Count a rejected message of ``source``; return the warning text if it is due."""
        self.rejected[source] = self.rejected.get(source, 0) + 1
        text = f"rejected {source}: {result.message}"
        self.last_rejection = text
        return self._throttled((source, result.field.split("[")[0]), text)

    def _throttled(self, key: tuple[str, str], text: str) -> str | None:
        now = self.clock()
        last = self._last_warn.get(key)
        if last is not None and now - last < self.throttle_s:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return None
        n = self._suppressed.pop(key, 0)
        self._last_warn[key] = now
        return text + (f" ({n} similar suppressed)" if n else "")

    def warn_due(self, key: str, text: str) -> str | None:
        """Throttle an arbitrary warning (not counted as a rejection)."""
        return self._throttled(("warn", key), text)

    def event(self, name: str, n: int = 1) -> None:
        self.events[name] = self.events.get(name, 0) + n

    def set_fallback(self, name: str, active: bool, reason: str = "") -> bool:
        """Mark fallback ``name`` (in)active; True when the state changed (log it then)."""
        fb = self.fallbacks.setdefault(name, _Fallback())
        if fb.active == active:
            if active and reason:
                fb.reason = reason
            return False
        fb.active = active
        self._n_active += 1 if active else -1
        if active:
            fb.since = self.clock()
            fb.activations += 1
            fb.reason = reason
        return True

    def status(self, extra: dict[str, object] | None = None
               ) -> tuple[int, str, list[tuple[str, str]]]:
        """(level, message, key/value pairs) for a DiagnosticStatus.

        The level is the highest of the active fallbacks' (:func:`fallback_level`), ERROR
        after an event of :data:`ERROR_EVENTS` and WARN after a rejected message since the
        previous call (which this call marks as reported)."""
        active = self.active_fallbacks
        level = max((fallback_level(k) for k in active), default=OK_LEVEL)
        parts = []
        if active:
            parts.append("fallback active: " + ", ".join(
                f"{k} ({self.fallbacks[k].reason})" if self.fallbacks[k].reason else k
                for k in active))
        for name in sorted(ERROR_EVENTS):
            n = self.events.get(name, 0) - self._reported_events.get(name, 0)
            if n > 0:
                level = ERROR_LEVEL
                parts.append(f"{name} since the last report ({n})")
        self._reported_events = {k: v for k, v in self.events.items() if k in ERROR_EVENTS}
        new_rejected = self.rejected_total - self._reported_rejected
        self._reported_rejected = self.rejected_total
        if new_rejected > 0:
            level = max(level, WARN_LEVEL)
            parts.append(f"{new_rejected} messages rejected since the last report")
        msg = "; ".join(parts) if parts else "ok"
        kv: list[tuple[str, str]] = [
            ("rejected_total", str(self.rejected_total)),
            ("active_fallbacks", str(len(active))),
            ("active_fallback_names", ",".join(active)),
        ]
        kv += [(f"rejected:{k}", str(v)) for k, v in sorted(self.rejected.items())]
        kv += [(f"fallback:{k}", str(f.activations)) for k, f in sorted(self.fallbacks.items())]
        kv += [(f"event:{k}", str(v)) for k, v in sorted(self.events.items())]
        if self.last_rejection:
            kv.append(("last_rejection", self.last_rejection))
        for k, v in (extra or {}).items():
            kv.append((k, str(v)))
        return level, msg, kv
