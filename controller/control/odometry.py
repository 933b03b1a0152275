"""Dead reckoning from the wheel encoders: the report's eq. 10-12, corrected, plus gyrodometry.

The report's eq. 12 prints ``d = R_enc u pi D`` (counts missing, resolution multiplied). Per
wheel, ``Delta counts / (R_enc u)`` revolutions of a wheel of diameter ``D`` cover

    d = 2 pi (Delta counts / (R_enc u)) (D / 2) = pi D Delta counts / (R_enc u).

Eq. 10 advances x, y with the heading at the start of the step; here the heading at the middle
of the step is used (Delta x = Delta d cos(theta + Delta theta / 2)), which is the chord direction
of the arc of eq. 11 and removes the first-order error on turns.

Gyrodometry (Borenstein & Feng 1996; Team 8 / aditya in research section 2): per step, when the
gyro's yaw increment differs from the encoders' by more than a threshold (a wheel slipped), the
gyro's increment is used, otherwise the encoders'. ``heading_source="gyro"`` always integrates
the gyro (after the bias measured at calibration is removed).

The encoders count the wheels' turn *against the body* (the motors are bolted to it), so a
balancing robot that leans forward by ``d pitch`` reads ``d pitch`` of wheel turn less than it
rolled: every lean would look like motion (the cascade's speed has the same correction, the
``R pitch_rate`` term of ``cascade.py``). Given the body's pitch, the odometry adds its change
back to both wheels' counts. On task 4's tight gates this was most of the pose error: up to
1.6 cm transient (r x 0.3 rad of lean at the hardest braking), 0.6 cm without it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

HeadingSource = Literal["encoders", "gyrodometry", "gyro"]
HEADING_SOURCES: tuple[str, ...] = ("encoders", "gyrodometry", "gyro")

COUNTS_PER_WHEEL_REV = 48 * 20.4
"""Encoder counts per wheel revolution: 48 CPR (R_enc) times the 20.4:1 gearbox (u), Table 3."""


@dataclass(frozen=True)
class OdometryParams:
    """What the odometry believes about the robot (report Table 3 by default).

    wheel_diameter_left, wheel_diameter_right: wheel diameters D in metres.
    wheel_base: wheel separation b in metres.
    counts_per_rev: encoder counts per wheel revolution (R_enc x u).
    heading_source: "encoders" (eq. 11), "gyrodometry", or "gyro".
    gyro_threshold_rad: gyrodometry switch, radians per step. The default is five standard
        deviations of the simulated gyro's noise over a 10 ms step (3e-3 rad/s x 0.01 s).
        Team 8 used 0.0037 rad at 100 Hz; against the simulator's 1 % scrub on spot turns
        (3e-4 rad per step at 3 rad/s) such a threshold never trips, and gyrodometry is then
        the encoders' heading.
    """

    wheel_diameter_left: float = 80.06e-3
    wheel_diameter_right: float = 80.06e-3
    wheel_base: float = 211.65e-3
    counts_per_rev: float = COUNTS_PER_WHEEL_REV
    heading_source: HeadingSource = "encoders"
    gyro_threshold_rad: float = 1.5e-4

    def __post_init__(self) -> None:
        if self.heading_source not in HEADING_SOURCES:
            raise ValueError(f"heading_source must be one of {HEADING_SOURCES}")
        if min(self.wheel_diameter_left, self.wheel_diameter_right, self.wheel_base) <= 0.0:
            raise ValueError("wheel diameters and base must be positive")

    @property
    def wheel_diameter(self) -> float:
        """Mean wheel diameter in metres."""
        return 0.5 * (self.wheel_diameter_left + self.wheel_diameter_right)

    def with_heading(self, source: HeadingSource) -> OdometryParams:
        return replace(self, heading_source=source)

    def wheel_distance(self, delta_counts: float, diameter: float) -> float:
        """Eq. 12, corrected: metres rolled by a wheel of ``diameter`` for ``delta_counts``."""
        return math.pi * diameter * delta_counts / self.counts_per_rev


@dataclass(frozen=True)
class OdometryPose:
    """Estimated pose: x, y in metres, theta in radians (unwrapped, so laps accumulate)."""

    x: float
    y: float
    theta: float


class Odometry:
    """Integrates cumulative encoder counts (and optionally the yaw gyro) into a pose."""

    def __init__(
        self,
        params: OdometryParams,
        pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
        gyro_bias: float = 0.0,
    ):
        self.params = params
        self.gyro_bias = gyro_bias
        self.reset(pose)

    def reset(self, pose: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        """Set the pose; the next update only records the encoder counts it is given."""
        self.x, self.y, self.theta = (float(v) for v in pose)
        self._last_counts: tuple[float, float] | None = None
        self._last_pitch: float | None = None
        self.distance = 0.0
        self.gyro_steps = 0

    @property
    def pose(self) -> OdometryPose:
        return OdometryPose(self.x, self.y, self.theta)

    def _heading_increment(self, d_theta_enc: float, yaw_rate: float | None, dt: float) -> float:
        source = self.params.heading_source
        if source == "encoders" or yaw_rate is None:
            return d_theta_enc
        d_theta_gyro = (yaw_rate - self.gyro_bias) * dt
        if source == "gyro" or abs(d_theta_gyro - d_theta_enc) > self.params.gyro_threshold_rad:
            self.gyro_steps += 1
            return d_theta_gyro
        return d_theta_enc

    def update(
        self,
        counts_left: float,
        counts_right: float,
        yaw_rate: float | None = None,
        dt: float = 0.0,
        pitch: float | None = None,
    ) -> OdometryPose:
        """Advance with the cumulative counts of each wheel, the gyro yaw rate (rad/s) and the
        body's pitch (rad, forward lean positive; None: the encoders alone, a body that does
        not lean)."""
        if self._last_counts is None:
            self._last_counts = (counts_left, counts_right)
            self._last_pitch = pitch
            return self.pose
        p = self.params
        lean = 0.0  # counts the body's lean since the last update took from both wheels
        if pitch is not None and self._last_pitch is not None:
            lean = (pitch - self._last_pitch) * p.counts_per_rev / (2.0 * math.pi)
        self._last_pitch = pitch
        d_left = p.wheel_distance(counts_left - self._last_counts[0] + lean, p.wheel_diameter_left)
        d_right = p.wheel_distance(
            counts_right - self._last_counts[1] + lean, p.wheel_diameter_right
        )
        self._last_counts = (counts_left, counts_right)
        d_center = 0.5 * (d_left + d_right)
        d_theta = self._heading_increment((d_right - d_left) / p.wheel_base, yaw_rate, dt)
        heading = self.theta + 0.5 * d_theta
        self.x += d_center * math.cos(heading)
        self.y += d_center * math.sin(heading)
        self.theta += d_theta
        self.distance += abs(d_center)
        return self.pose
