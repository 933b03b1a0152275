"""The last bound on every command the runner hands the cascade: the drive limits and a slew.

Whatever produced a command (a tracker, ``cmd_vel``, a hold), :class:`CommandBound` clamps it
to the robot's drive limits (``balancebot/model/limits.py``: ``|v|`` and each wheel's
``|v +- omega b / 2|`` within the rim speed, ``|omega|`` within the yaw rate; a command beyond
them is scaled down whole, keeping its curvature) and limits how fast each reference changes,
so no state change, resume or tracker ever steps the cascade's set-points (a balancer must lean
before it accelerates). The rates are the runner's own for holds, ``cmd_vel`` and the waypoint
trackers; a timed trajectory is planned up to the limits' acceleration, and its turning rate
changes as fast as its bends (the limits' ``yaw_accel_rps2``, 32 rad/s^2, yet up to 74 rad/s^2
between samples on the shipped scenarios, tight-gates' turns; the tracker's feedback adds to
it), so the trajectory tracker gets :class:`SlewRates` of its own.

Pure: no numpy even (it runs every period on the robot).
"""

from __future__ import annotations

from dataclasses import dataclass

from balancebot.controller.control.pid import SlewLimiter
from balancebot.model.limits import DriveLimits


@dataclass(frozen=True)
class SlewRates:
    """How fast the references may change: ``linear`` m/s^2, ``angular`` rad/s^2."""

    linear: float
    angular: float


PLAN_TURN_ACCEL = 150.0
"""rad/s^2 the trajectory tracker's turning reference may change by (twice the 74 rad/s^2 the
shipped scenarios' samples show: the slew only stops steps, such as a resume's)."""


def plan_rates(limits: DriveLimits) -> SlewRates:
    """The trajectory tracker's rates: the limits' acceleration, and :data:`PLAN_TURN_ACCEL`."""
    return SlewRates(max(limits.accel_mps2, limits.decel_mps2), PLAN_TURN_ACCEL)


class CommandBound:
    """Clamps ``(v, omega)`` to ``limits`` and slew-limits them (module docstring)."""

    def __init__(self, limits: DriveLimits, rates: SlewRates) -> None:
        self.limits = limits
        self.rates = rates
        self.plan = plan_rates(limits)
        """The trajectory tracker's rates (:func:`plan_rates`)."""
        self._v = SlewLimiter(rates.linear)
        self._omega = SlewLimiter(rates.angular)

    def reset(self) -> None:
        """References back to zero (the robot is not balancing: nothing to ramp from)."""
        self._v.reset()
        self._omega.reset()

    def step(self, dt: float, v: float, omega: float, rates: SlewRates | None = None):
        """The bounded ``(v, omega)`` for this period of ``dt`` s; ``rates`` for this period
        (default: the bound's own). The command is clamped, then slewed; the turning rate then
        gets what the rim speed leaves beside the slewed ``v`` (that budget shrinks only as
        fast as ``v`` changes, so the turning reference never steps either)."""
        rates = rates if rates is not None else self.rates
        self._v.rate, self._omega.rate = rates.linear, rates.angular
        v, omega = self.clamp(v, omega)
        v = self._v.step(dt, v)
        lim = self.limits
        budget = min(lim.yaw_rate_rps, (lim.wheel_speed_mps - abs(v)) / (0.5 * lim.wheel_base_m))
        omega = max(-budget, min(budget, self._omega.step(dt, omega)))
        self._omega.value = omega
        return v, omega

    def clamp(self, v: float, omega: float) -> tuple[float, float]:
        """``(v, omega)`` scaled down whole to within the limits (curvature kept)."""
        lim = self.limits
        half = 0.5 * lim.wheel_base_m
        scale = min(
            1.0,
            lim.wheel_speed_mps / max(abs(v) + abs(omega) * half, 1e-12),
            lim.yaw_rate_rps / max(abs(omega), 1e-12),
        )
        return v * scale, omega * scale
