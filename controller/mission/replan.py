"""When to replan: the controller's side of plans from a state (docs/interface.md, "Plan
request": ``state``, ``progress``).

Pure: no Zenoh, no clock of its own; the runner feeds it what it observes each period and asks
:meth:`ReplanPolicy.due` whether to send a replan now, and why. A replan is due

- at once when the trajectory became invalid (``invalidate``: the world changed under it, the
  limits changed), or after a hold, a take-over or a re-arm (``after_interruption``);
- when the robot strays: cross-track error above ``stray_m`` or time behind its reference
  above ``behind_s``, and only again once it has come back under half of each (hysteresis: a
  robot at the threshold does not replan over and over);

never more often than ``min_interval_s`` (at most 2 a second by default) and never while one
is out (``sent`` .. ``answered``). :class:`ReplanLog` keeps what the summary reports: each
replan's reason, when it was asked, how long it took and whether it was used.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class ReplanParams:
    """Thresholds of :class:`ReplanPolicy`.

    stray_m: cross-track error beyond which the robot has strayed, m.
    behind_s: reference time lost beyond which the robot has strayed, s.
    rearm_fraction: the robot must come back under this fraction of both thresholds before
        straying can trigger again (hysteresis).
    min_interval_s: the least time between two replans asked, s (0.5: at most 2 a second).
    """

    stray_m: float = 0.15
    behind_s: float = 1.0
    rearm_fraction: float = 0.5
    min_interval_s: float = 0.5


@dataclass
class ReplanRecord:
    """One replan: why, when it was asked (robot time, s), how long its answer took (s; None
    while out) and whether its plan was used (None while out)."""

    reason: str
    asked_at: float
    took_s: float | None = None
    used: bool | None = None

    def to_json(self) -> dict:
        return {
            "reason": self.reason,
            "asked_at": self.asked_at,
            "took_s": self.took_s,
            "used": self.used,
        }


@dataclass
class ReplanLog:
    """Every replan of a run, for the summary: count, time each took, reasons."""

    records: list[ReplanRecord] = field(default_factory=list)

    def summary(self) -> dict:
        took = [r.took_s for r in self.records if r.took_s is not None]
        return {
            "replans": len(self.records),
            "replans_used": sum(1 for r in self.records if r.used),
            "replan_took_s": took,
            "replan_reasons": [r.reason for r in self.records],
        }


class ReplanPolicy:
    """Decides when a replan is due (module docstring)."""

    def __init__(self, params: ReplanParams | None = None) -> None:
        self.params = params if params is not None else ReplanParams()
        self.log = ReplanLog()
        self._pending: str | None = None  # an event's reason waiting for the throttle
        self._armed = True
        self._last_asked = -float("inf")
        self._out: ReplanRecord | None = None

    @property
    def outstanding(self) -> bool:
        """A replan was sent and has not been answered yet."""
        return self._out is not None

    def invalidate(self, reason: str) -> None:
        """The trajectory is no longer valid (the world or the limits changed): replan."""
        self._pending = reason

    def after_interruption(self, what: str) -> None:
        """A hold, a take-over or a re-arm ended: replan from where the robot is."""
        self._pending = f"after {what}"

    def due(self, t: float, cross_track_m: float, behind_s: float) -> str | None:
        """The reason to send a replan now (robot time ``t``, s), or None."""
        p = self.params
        strayed = abs(cross_track_m) > p.stray_m or behind_s > p.behind_s
        back = (
            abs(cross_track_m) < p.rearm_fraction * p.stray_m
            and behind_s < p.rearm_fraction * p.behind_s
        )
        if back:
            self._armed = True
        reason = self._pending
        if reason is None and strayed and self._armed:
            reason = (
                f"strayed {abs(cross_track_m):.2f} m off the trajectory"
                if abs(cross_track_m) > p.stray_m
                else f"{behind_s:.1f} s behind the trajectory"
            )
        if reason is None or self.outstanding or t - self._last_asked < p.min_interval_s:
            return None
        return reason

    def sent(self, t: float, reason: str) -> None:
        """The replan for ``reason`` went out at robot time ``t``."""
        self._pending = None
        self._armed = False
        self._last_asked = t
        self._out = ReplanRecord(reason, t)
        self.log.records.append(self._out)

    def answered(self, t: float, used: bool) -> None:
        """The replan's answer came at robot time ``t``; ``used``: its plan was swapped in."""
        if self._out is None:
            return
        self._out.took_s = t - self._out.asked_at
        self._out.used = used
        self._out = None
