"""The simulated Robotics Cape behind the fake ``rcpy``: motors, encoders, the MPU9250's DMP.

Not part of rcpy's API: tests reach it as ``rcpy._board.BOARD`` to script the IMU and to see
what the motors were told. Time is simulated: each blocking DMP read advances it by one sample
period (1 / ``dmp_sample_rate``), moving the wheels by the motors' duties in the meantime, so
tests run as fast as the CPU allows and are deterministic.

Wheel model (deliberately simple): a motor channel in duty mode turns its shaft at
``duty × free_speed`` (rad/s at the wheel); free-spin and brake stop it. Each encoder channel
counts the shaft of the same-numbered motor channel, with ``encoder_polarity`` saying how that
encoder is wired relative to its motor (+1: positive duty counts up). ``external_speed`` adds
motion the motors did not cause (a push, the robot carried).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

CHANNELS = (1, 2, 3, 4)
COUNTS_PER_WHEEL_REV = 48 * 20.4
"""The report's gearmotor: 48 CPR on the motor shaft times the 20.4:1 gearbox."""


@dataclass(frozen=True)
class ImuSample:
    """What one DMP sample reports, in rcpy's units."""

    accel: tuple[float, float, float] = (0.0, 0.0, 9.81)
    """m/s² on the board's x, y, z."""
    gyro: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """deg/s about the board's x, y, z."""
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    tb: tuple[float, float, float] = (math.pi, 0.0, 0.0)
    """Tait-Bryan pitch (about x), roll (about y), yaw (about z), rad."""


@dataclass
class Board:
    state: int = 2
    """rcpy state: IDLE 0, RUNNING 1, PAUSED 2, EXITING 3 (rcpy leaves PAUSED after import)."""
    cleaned_up: bool = False
    mode: dict[int, str] = field(default_factory=lambda: dict.fromkeys(CHANNELS, "free"))
    """"duty", "free" (free spin) or "brake", per motor channel."""
    duty: dict[int, float] = field(default_factory=lambda: dict.fromkeys(CHANNELS, 0.0))
    """Duty the H-bridge applies (clamped to [-1, 1], as librobotcontrol does)."""
    requested: dict[int, list[float]] = field(default_factory=lambda: {ch: [] for ch in CHANNELS})
    """Every duty passed to ``set``, unclamped, for the tests to inspect."""
    battery_v: float = 11.1
    """What ``rcpy.adc.battery.get_voltage()`` reads, V (a 3-cell LiPo at its nominal)."""
    free_speed: float = 40.0
    """Wheel speed at full duty, rad/s (report Table 1: ~40 rad/s no-load at 11.1 V)."""
    encoder_polarity: dict[int, int] = field(default_factory=lambda: dict.fromkeys(CHANNELS, 1))
    external_speed: dict[int, float] = field(default_factory=lambda: dict.fromkeys(CHANNELS, 0.0))
    shaft_angle: dict[int, float] = field(default_factory=lambda: dict.fromkeys(CHANNELS, 0.0))
    count_offset: dict[int, int] = field(default_factory=lambda: dict.fromkeys(CHANNELS, 0))
    imu_config: dict | None = None
    """The keyword arguments of the last ``mpu9250.initialize``; None before it."""
    imu_script: Callable[[float], ImuSample] = field(default=lambda t: ImuSample())
    """The IMU reading at simulated time t (s); tests replace it."""
    t: float = 0.0
    samples: int = 0

    def encoder_count(self, channel: int) -> int:
        raw = self.shaft_angle[channel] * COUNTS_PER_WHEEL_REV / (2.0 * math.pi)
        return self.encoder_polarity[channel] * math.floor(raw + 0.5) + self.count_offset[channel]

    def set_encoder(self, channel: int, count: int) -> None:
        self.count_offset[channel] += count - self.encoder_count(channel)

    def advance(self, dt: float) -> None:
        """Move the wheels for ``dt`` seconds at the current duties."""
        for ch in CHANNELS:
            speed = self.duty[ch] * self.free_speed if self.mode[ch] == "duty" else 0.0
            self.shaft_angle[ch] += (speed + self.external_speed[ch]) * dt
        self.t += dt
        self.samples += 1


BOARD = Board()
