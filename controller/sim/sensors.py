"""Encoder and IMU models: what the robot's software reads, built from the simulator state.

Conventions (both plants):
- Encoders count wheel rotation *relative to the body* (the motors are bolted to it), as
  cumulative signed integers per side, positive when rolling forward, 48 × 20.4 = 979.2 counts
  per wheel revolution. The counter starts mid-way between two edges, so
  ``count = floor(angle · 979.2 / 2π + ½)`` (round to nearest): a robot at rest reads exactly 0
  and ten wheel revolutions read exactly 9792.
- IMU at the body's centre of mass, body axes x forward, y left, z along the body (up when
  upright). ``pitch_raw`` follows :class:`ImuParams`' wrap convention, to be decoded with the
  report's "subtract 2π if > 0, then subtract the mean of the first three samples". Gyro rates
  are body-axis rates: ``gyro_pitch`` = ψ̇, ``gyro_yaw`` = r cos ψ (≈ the heading rate upright).
  Accelerations are specific force (gravity reads +g on z when upright at rest).
"""

from __future__ import annotations

import math

import numpy as np

from balancebot.controller.sim.linear import (
    PITCH,
    PITCH_RATE,
    WHEEL_L,
    WHEEL_R,
    YAW_RATE,
    V,
)
from balancebot.geometry.angles import wrap_angle
from balancebot.model.params import GRAVITY, RobotParams


def calibrate_pitch(raw: float, offset: float) -> float:
    """The report's decoding of one raw pitch sample (reference for tests and controllers).

    ``offset`` is the mean of the first three samples after the same 2π fix.
    """
    fixed = raw - 2.0 * math.pi if raw > 0.0 else raw
    return fixed - offset


class EncoderModel:
    """Quantised wheel encoders with optional turning slip and random slip.

    Slip is kinematic: the wheels turn more than the ground motion needs, so the counts (and
    any odometry built on them) over-read, while the true pose follows the rolling constraint.
    """

    def __init__(self, params: RobotParams, rng: np.random.Generator) -> None:
        self._cpr = params.encoder.counts_per_wheel_rev
        self._turn_slip = params.sim.turn_slip
        self._noise = params.sim.slip_noise_std
        self._radius = params.body.wheel_radius
        self._rng = rng
        self._zero = np.zeros(2)
        self._slip = np.zeros(2)
        self._last = np.zeros(2)

    def reset(self, state: np.ndarray) -> None:
        """Zero the counters at the body-relative wheel angles of ``state``."""
        self._last = state[[WHEEL_L, WHEEL_R]].copy()
        self._zero = self._last - state[PITCH]
        self._slip = np.zeros(2)

    def read(self, state: np.ndarray) -> tuple[int, int]:
        """Counts for ``state``, accumulating slip on the wheel motion since the last read."""
        wheels = state[[WHEEL_L, WHEEL_R]]
        delta = wheels - self._last
        self._last = wheels.copy()
        differential = 0.5 * (delta[1] - delta[0])
        self._slip += self._turn_slip * differential * np.array([-1.0, 1.0])
        if self._noise > 0.0:
            travel = np.abs(delta) * self._radius
            self._slip += self._noise * np.sqrt(travel) * self._rng.standard_normal(2)
        angles = wheels + self._slip - state[PITCH] - self._zero
        counts = np.floor(angles * self._cpr / (2.0 * math.pi) + 0.5)
        return int(counts[0]), int(counts[1])


class ImuModel:
    """DMP pitch, gyro and accelerometer with seeded Gaussian noise and per-reset gyro bias."""

    def __init__(self, params: RobotParams, rng: np.random.Generator) -> None:
        self._imu = params.imu
        self._ell = params.body.com_height
        self._rng = rng
        self._bias = np.zeros(2)

    def reset(self) -> None:
        """Draw new constant gyro biases (pitch, yaw axes), as after a power cycle."""
        self._bias = self._imu.gyro_bias_std * self._rng.standard_normal(2)
        self._bias += (self._imu.gyro_bias_pitch, self._imu.gyro_bias_yaw)

    def read(self, state: np.ndarray, dstate: np.ndarray) -> tuple[float, ...]:
        """(pitch_raw, gyro_pitch, gyro_yaw, accel_x, accel_y, accel_z) for ``state``.

        ``dstate`` is d(state)/dt at ``state`` (for the accelerations).
        """
        imu, ell = self._imu, self._ell
        noise = self._rng.standard_normal(6)
        psi, dpsi, r = state[PITCH], state[PITCH_RATE], state[YAW_RATE]
        sp, cp = math.sin(psi), math.cos(psi)
        pitch_raw = wrap_angle(math.pi + psi + imu.mount_offset + imu.pitch_noise_std * noise[0])
        gyro_pitch = dpsi + self._bias[0] + imu.gyro_noise_std * noise[1]
        gyro_yaw = r * cp + self._bias[1] + imu.gyro_noise_std * noise[2]
        dv, ddpsi, dr = dstate[V], dstate[PITCH_RATE], dstate[YAW_RATE]
        # CoM acceleration in the heading frame (forward, left, up), then into body axes.
        a_f = dv + ell * (cp * ddpsi - sp * dpsi**2) - r * ell * sp * r
        a_l = ell * (cp * dpsi * r + sp * dr) + r * (state[V] + ell * cp * dpsi)
        a_z = -ell * (cp * dpsi**2 + sp * ddpsi) + GRAVITY
        sd = imu.accel_noise_std
        accel_x = cp * a_f - sp * a_z + sd * noise[3]
        accel_y = a_l + sd * noise[4]
        accel_z = sp * a_f + cp * a_z + sd * noise[5]
        values = (pitch_raw, gyro_pitch, gyro_yaw, accel_x, accel_y, accel_z)
        return tuple(float(value) for value in values)
