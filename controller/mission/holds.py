"""The runner's two ways of standing still: the manual set-point's deadman, and balancing in
place at the pose where the robot came to rest (after a take-over, until told to resume)."""

from __future__ import annotations

import math

from balancebot.controller.control.cascade import PoseLoops
from balancebot.controller.mission.options import TaskOptions


class Deadman:
    """The latest manual set-point, zero once ``timeout_s`` has passed without a new one."""

    def __init__(self, timeout_s: float):
        self.timeout_s = timeout_s
        self._command = (0.0, 0.0)
        self._at = -math.inf

    def command(self, linear: float, angular: float, now: float) -> None:
        self._command = (linear, angular)
        self._at = now

    def expired(self, now: float) -> bool:
        return now - self._at > self.timeout_s

    def setpoint(self, now: float) -> tuple[float, float]:
        return (0.0, 0.0) if self.expired(now) else self._command


HOLD_STOPPED_SPEED = 0.01
"""m/s below which a braking robot counts as stopped and its pose is latched for the hold."""


class PoseHold:
    """Balance in place: brake to a stop, then the Position and Heading Controllers steer back
    to the pose where the robot came to rest.

    The pose is latched once stopped, not when the hold begins: a robot told to hold at speed
    would otherwise overshoot the point where it was told and drive back to it.
    """

    def __init__(self, options: TaskOptions):
        self.pose: tuple[float, float, float] | None = None
        self.held = 0.0
        """Seconds of steps since the pose was latched."""
        self.resume_asked = False
        """Whether the hold was told to end (``NS/robot/resume``, for a hold after a take-over)."""
        self._last: tuple[float, float, float] | None = None
        self._loops = PoseLoops(options.profile)

    def resumes(self, hold_s: float) -> bool:
        """Told to end, and held at least ``hold_s`` seconds since the robot came to rest."""
        return self.resume_asked and self.pose is not None and self.held >= hold_s

    def step(self, dt: float, pose: tuple[float, float, float]) -> tuple[float, float]:
        if self.pose is None:
            # The speed is measured between two steps, one period apart: the pose the hold was
            # made at may be the same pose as the first step's (no period in between), which
            # would read as standing still and latch the point the robot was told at.
            last, self._last = self._last, pose
            if last is None or math.dist(pose[:2], last[:2]) / dt >= HOLD_STOPPED_SPEED:
                return 0.0, 0.0
            self.pose = pose
        self.held += dt
        x, y, theta = pose
        hx, hy, htheta = self.pose
        along = (hx - x) * math.cos(theta) + (hy - y) * math.sin(theta)
        return (
            self._loops.linear_velocity(dt, along),
            self._loops.turning_velocity(dt, theta, htheta),
        )
