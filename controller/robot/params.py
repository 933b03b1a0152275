"""The real robot's wiring, IMU mounting, arming rule and loop rate: the parameters of
:class:`~balancebot.controller.robot.plant.RobotPlant`, each with its unit and source."""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Wiring:
    """Which cape channel drives and reads each wheel, and the signs that make + mean forward.

    Motor channels and encoder channels are 1-4 (rcpy's ``motor1..4``, ``encoder1..4``). A
    sign of −1 flips a mirrored motor or encoder. Defaults: the ROB550 MBot template
    (``mb_defs.h``: left 1, right 2, right motor and encoder reversed); check them on your
    robot with ``docs/robot.md``.
    """

    left_motor: int = 1
    right_motor: int = 2
    left_motor_sign: int = 1
    right_motor_sign: int = -1
    left_encoder: int = 1
    right_encoder: int = 2
    left_encoder_sign: int = 1
    right_encoder_sign: int = -1

    def __post_init__(self) -> None:
        channels = (self.left_motor, self.right_motor, self.left_encoder, self.right_encoder)
        if any(ch not in (1, 2, 3, 4) for ch in channels):
            raise ValueError(f"cape channels are 1-4, got {channels}")
        if self.left_motor == self.right_motor or self.left_encoder == self.right_encoder:
            raise ValueError("left and right need different channels")
        signs = (
            self.left_motor_sign,
            self.right_motor_sign,
            self.left_encoder_sign,
            self.right_encoder_sign,
        )
        if any(sign not in (1, -1) for sign in signs):
            raise ValueError(f"signs are +1 or -1, got {signs}")


@dataclass(frozen=True)
class ImuMounting:
    """How the MPU9250 sits in the body (x forward, y left, z up the body).

    orientation: rcpy/librobotcontrol orientation code passed to the DMP (an int: rcpy 0.5's
      ``ORIENTATION_*`` constants are 1-tuples by a typo). 396 = ORIENTATION_Z_DOWN, the ROB550
      template's (research section 2).
    upright_pitch: ``tb[0]`` with the body upright, rad (the report: near ±π).
    pitch_sign: +1 if ``tb[0]`` grows when the body leans forward, else −1.
    body_axes: the board axis (0 x, 1 y, 2 z) along the body's x, y and z, for gyro and accel.
    body_signs: the sign of each of those board axes along the body axis.
    """

    orientation: int = 396
    upright_pitch: float = math.pi
    pitch_sign: float = 1.0
    body_axes: tuple[int, int, int] = (1, 0, 2)
    body_signs: tuple[float, float, float] = (-1.0, 1.0, 1.0)

    def __post_init__(self) -> None:
        if sorted(self.body_axes) != [0, 1, 2]:
            raise ValueError(f"body_axes must be a permutation of 0, 1, 2: {self.body_axes}")
        if any(abs(s) != 1.0 for s in (*self.body_signs, self.pitch_sign)):
            raise ValueError("IMU signs are +1 or -1")

    def to_body(self, board: tuple[float, float, float]) -> tuple[float, float, float]:
        """A board-frame vector in body axes (x forward, y left, z up)."""
        x, y, z = (
            sign * board[axis] for axis, sign in zip(self.body_axes, self.body_signs, strict=True)
        )
        return x, y, z


@dataclass(frozen=True)
class ArmingRule:
    """rc_balance's arming and disarming thresholds (``rc_balance_defs.h``).

    start_angle: |pitch| bound of the arming gesture, rad (START_ANGLE 0.3).
    start_delay: how long each half of the gesture must hold, s (START_DELAY 0.4).
    tip_first: require the robot to lie tipped before being held upright (rc_balance: yes).
    tip_angle: |pitch| that counts as a fall while armed, rad (TIP_ANGLE 0.85).
    saturation_duty: mean |duty| that counts as saturated (0.95).
    saturation_time: how long saturation may last before disarming, s (0.4; inf = never).
    """

    start_angle: float = 0.3
    start_delay: float = 0.4
    tip_first: bool = True
    tip_angle: float = 0.85
    saturation_duty: float = 0.95
    saturation_time: float = 0.4


@dataclass(frozen=True)
class RobotPlantParams:
    """Everything :class:`RobotPlant` needs besides the hardware.

    dmp_rate_hz: DMP sample rate = control rate, Hz (must divide 200; report: 100).
    max_duty: duties are clamped to ±max_duty (1 = full battery voltage).
    sensor_timeout_s: seconds an IMU read may block before a watchdog frees the motors and
        latches the plant disarmed (a loose IMU cable blocks the DMP read for ever, with the
        last duty still applied). Ten DMP periods by default.
    """

    wiring: Wiring = field(default_factory=Wiring)
    imu: ImuMounting = field(default_factory=ImuMounting)
    arming: ArmingRule = field(default_factory=ArmingRule)
    dmp_rate_hz: int = 100
    max_duty: float = 1.0
    sensor_timeout_s: float = 0.1

    def __post_init__(self) -> None:
        if not self.sensor_timeout_s > 0.0:
            raise ValueError(f"sensor_timeout_s must be positive, got {self.sensor_timeout_s}")
        if not (4 <= self.dmp_rate_hz <= 200 and 200 % self.dmp_rate_hz == 0):
            raise ValueError(f"the DMP rate must divide 200 (4-200 Hz), got {self.dmp_rate_hz}")
        if not 0.0 < self.max_duty <= 1.0:
            raise ValueError(f"max_duty must be in (0, 1], got {self.max_duty}")

    @property
    def dt(self) -> float:
        """Control period, s."""
        return 1.0 / self.dmp_rate_hz
