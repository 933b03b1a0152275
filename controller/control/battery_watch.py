"""Limits that follow the battery: the voltage the robot reads, the limits it has now, and how
much the current trajectory must slow down to stay within them.

The robot reads its battery (``Sensors.battery_v``: rcpy's ADC on the board, the battery model
in the simulator), low-passed by the cascade (``BalanceController.battery_v``). Every
``period_s`` the watch derives the drive limits for that voltage with the same derivation the
planner uses (``controller/limits.py``: the rim speed bound scales with the voltage) and
compares them with the limits the trajectory was planned for (its ``limits``, which say which
``battery_v`` they assumed). When the trajectory asks more than the limits now allow, the
reference is time-scaled (``TrajectoryTracker.rate_cap``): a rate ``s`` scales speeds and yaw
rates by ``s`` and accelerations by ``s²`` (:meth:`DriveLimits.time_scale_to`). The scale only
rises again once the voltage allows ``hysteresis`` more, so a voltage that recovers as the robot
slows does not make the reference hunt. Each change is logged and kept in :attr:`changes` (the
telemetry's ``time_scale``; docs/interface.md).

The robot derives its limits for its *nominal* model (``default_robot``): it does not know how
its true mass or motors differ.

Pure: no simulator, no Zenoh (it runs on the robot).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

from balancebot.model.limits import DriveLimits, LimitMargins, derive_limits
from balancebot.model.params import NOMINAL_BATTERY_V, RobotParams, default_robot

LOG = logging.getLogger(__name__)


def planning_voltage(reading: float) -> float:
    """The voltage a plan is asked for on a battery that reads ``reading`` V: the reading, but
    never above the nominal 11.1 V. The limits were validated on the simulator up to the
    nominal (the lateral bound and the balancing reserve were measured there); a full pack
    would allow a rim speed of 1.51 m/s no tracker has been checked at (a 12.5 V world of
    ``bench robust`` touched a post at it), so above the nominal the robot keeps its limits."""
    return min(float(reading), NOMINAL_BATTERY_V)


@dataclass(frozen=True)
class BatteryWatchParams:
    """period_s: seconds between derivations (rc_balance reads its battery at 5 Hz).
    hysteresis: how far the allowed scale must rise above the current one before the reference
        speeds up again, dimensionless.
    reserve_v: volts kept below the reading when deriving the limits (the sag the next
        acceleration will cause), V."""

    period_s: float = 0.2
    hysteresis: float = 0.03
    reserve_v: float = 0.0


@dataclass
class BatteryWatch:
    """Decides the time scale of a trajectory planned at ``planned`` limits."""

    planned: DriveLimits
    robot: RobotParams = field(default_factory=default_robot)
    margins: LimitMargins = field(default_factory=LimitMargins)
    params: BatteryWatchParams = field(default_factory=BatteryWatchParams)

    def __post_init__(self) -> None:
        self.scale = 1.0
        self.min_scale = 1.0
        self.min_voltage = math.inf
        self.limits: DriveLimits | None = None
        self.changes: list[dict] = []
        self._next_t = -math.inf

    def update(self, t: float, volts: float) -> float:
        """The time scale at time ``t`` (s) for a battery reading of ``volts`` (V; NaN: none)."""
        if not (math.isfinite(volts) and volts > 0.0) or t < self._next_t - 1e-9:
            return self.scale
        self._next_t = t + self.params.period_s
        self.min_voltage = min(self.min_voltage, float(volts))
        usable = max(volts - self.params.reserve_v, 0.5)
        self.limits = derive_limits(self.robot, self.margins, voltage=usable)
        allowed = self.planned.time_scale_to(self.limits)
        if allowed < self.scale - 0.005 or allowed > self.scale + self.params.hysteresis:
            new = min(1.0, allowed)
            if abs(new - self.scale) > 1e-9:
                self.changes.append({"t": t, "battery_v": float(volts), "time_scale": new})
                LOG.warning(
                    "battery %.2f V: the trajectory planned at %.2f V is driven at %.0f %% "
                    "of its speed",
                    volts,
                    self.planned.battery_v,
                    100.0 * new,
                )
            self.scale = new
            self.min_scale = min(self.min_scale, new)
        return self.scale

    def summary(self) -> dict:
        """The ``battery`` object of a task's JSON (docs/interface.md)."""
        return {
            "plan_battery_v": self.planned.battery_v,
            "min_battery_v": self.min_voltage if math.isfinite(self.min_voltage) else None,
            "min_time_scale": self.min_scale,
            "time_scale_changes": len(self.changes),
        }


def battery_fields(watch: BatteryWatch | None, volts: float) -> dict:
    """The telemetry's ``battery_v`` (null before a reading) and ``time_scale``."""
    return {
        "battery_v": float(volts) if math.isfinite(volts) else None,
        "time_scale": 1.0 if watch is None else watch.scale,
    }
