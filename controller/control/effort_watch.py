"""Effort headroom: slow the trajectory down when the balance loop runs out of duty.

The drive limits are derived for the robot's *nominal* model (``balancebot/model/limits.py``):
a robot whose centre of mass sits higher, whose gearboxes are stiffer or whose sensors lag
needs more duty for the same trajectory, and the robot cannot see any of that. What it can see
is its own effort: the duty the cascade commands. A wheel at full duty has nothing left for
balancing or turning (the pitch loop takes its duty first and the turning loop gets what is
left, ``cascade.py``): at 9.9 V with a centre of mass 16 % higher and gearbox friction twice the
model's, both wheels sit at +-1 for 0.2-0.5 s at a time in every bend, the turn is lost, and
after a few laps a stretch of 1.8 s at +-1 ends in a fall.

Every period the watch fills a leaky bucket with the time any wheel's duty is at or above
``saturation`` (rc_balance disarms after 0.4 s above 0.95) and drains it at ``leak`` seconds per
second otherwise. When the bucket holds ``trigger_s`` the trajectory's time rate is lowered by
``step`` (speeds times ``step``, accelerations times ``step²``: :class:`~balancebot.controller.
tracking.trajectory.TrajectoryTracker`'s ``rate_cap``), never below ``min_scale``, and the bucket
empties; a ``cooldown_s`` lets the slower reference take effect before the next step. The nominal
robot saturates a wheel in 6 % of task4's periods, never for more than 0.17 s at a time: the
bucket never reaches its trigger there.

The scale does not rise again within a mission: what it learned (a robot weaker than its model)
does not go away. Each change is logged and kept in :attr:`changes` (the summary's ``effort``,
the telemetry's ``effort_scale``; docs/interface.md).

Pure: no simulator, no Zenoh (it runs on the robot).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class EffortWatchParams:
    """saturation: |duty| at which a wheel counts as saturated (rc_balance's 0.95), dimensionless.
    trigger_s: saturated seconds in the bucket that lower the scale, s.
    leak: seconds drained from the bucket per second without saturation, dimensionless.
    step: factor on the scale at each trigger, dimensionless.
    min_scale: the lowest scale the watch sets, dimensionless.
    cooldown_s: seconds after a change during which the bucket stays empty, s."""

    saturation: float = 0.95
    trigger_s: float = 0.2
    leak: float = 1.0
    step: float = 0.96
    min_scale: float = 0.8
    cooldown_s: float = 0.7


@dataclass
class EffortWatch:
    """Decides the time scale a trajectory is driven at for the duty it takes."""

    params: EffortWatchParams = field(default_factory=EffortWatchParams)

    def __post_init__(self) -> None:
        self.scale = 1.0
        self.bucket = 0.0
        self.saturated_s = 0.0
        """Seconds any wheel's duty was at or above ``saturation`` while watched."""
        self.watched_s = 0.0
        self.changes: list[dict] = []
        self._quiet_until = -math.inf
        self.min_scale = 1.0

    def update(self, t: float, duty_left: float, duty_right: float, dt: float) -> float:
        """The time scale after a period of ``dt`` s ending at ``t`` (s) with these duties."""
        p = self.params
        if not (math.isfinite(duty_left) and math.isfinite(duty_right)):
            return self.scale
        self.watched_s += dt
        saturated = max(abs(duty_left), abs(duty_right)) >= p.saturation
        if saturated:
            self.saturated_s += dt
        if t < self._quiet_until:
            return self.scale
        self.bucket = max(0.0, self.bucket + (dt if saturated else -p.leak * dt))
        if self.bucket >= p.trigger_s - 1e-9 and self.scale > p.min_scale + 1e-9:
            self._change(t, max(p.min_scale, self.scale * p.step))
            self.bucket = 0.0
            LOG.warning(
                "the wheels' duty sat at %.2f or more for %.2f s: the trajectory is driven at "
                "%.0f %% of its speed",
                p.saturation,
                p.trigger_s,
                100.0 * self.scale,
            )
        return self.scale

    def _change(self, t: float, scale: float) -> None:
        self.scale = scale
        self.min_scale = min(self.min_scale, scale)
        self._quiet_until = t + self.params.cooldown_s
        self.changes.append({"t": t, "effort_scale": scale})

    def summary(self) -> dict:
        """The ``effort`` object of a task's JSON (docs/interface.md)."""
        share = self.saturated_s / self.watched_s if self.watched_s > 0.0 else 0.0
        return {
            "min_effort_scale": self.min_scale,
            "effort_scale_changes": len(self.changes),
            "saturated_share": share,
        }


def trajectory_rate(t: float, rig, battery=None, effort=None) -> float:
    """The rate a trajectory is driven at at mission time ``t`` (s): the slower of the battery
    watch's (for the voltage ``rig`` reads) and the effort watch's (for its controller's last
    period's duties); 1 without either. ``rig``: a ``controller.rig.Rig``."""
    scale = 1.0
    if battery is not None:
        scale = battery.update(t, rig.battery_v)
    if effort is not None:
        duty = rig.controller.duty
        scale = min(scale, effort.update(t, duty.left, duty.right, rig.dt))
    return scale


def effort_fields(effort: EffortWatch | None) -> dict:
    """The telemetry's ``effort_scale``: the effort watch's rate, 1 without one."""
    return {"effort_scale": 1.0 if effort is None else effort.scale}
