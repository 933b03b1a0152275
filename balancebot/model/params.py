"""Physical parameters of the simulated BalanceBot, each with its unit and source.

Sources, abbreviated below:
- *report*: ``balancebot-report.txt`` (Table 1 motors, Table 3 odometry, BOM).
- *research*: ``research/balancing-robot.md`` §1 "Typical parameters" (ROB550 robots with the
  same BOM: Team 5's measurements and ``ROB550_Balancebot_LQR.m``, written LQR.m here).
- *assumed*: our own engineering choice, stated as such.

All values are SI (m, kg, s, rad, V, A, Ω). Build the defaults with :func:`default_robot`;
vary them with ``dataclasses.replace`` (every class is frozen, nothing is global).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

NOMINAL_BATTERY_V = 11.1
"""Nominal 3-cell LiPo voltage (3 × 3.7 V), V. BOM: "3 cell, 1500mAh Lithium Polymer battery"."""

GRAVITY = 9.81
"""Gravitational acceleration, m/s²."""


@dataclass(frozen=True)
class MotorParams:
    """One gearmotor as seen at the gearbox output (report Table 1, gear ratio folded in).

    The report measured ``resistance`` and derived ``torque_constant`` K = (V − i r)/ω (eq. 2) at
    the wheel shaft, so K is both the back-EMF constant (V·s/rad) and the torque constant (N·m/A)
    at the output. The model is τ = K (V − K ω_rel)/R − b ω_rel, with ω_rel the wheel speed
    relative to the body. Table 1's no-load speed and stall torque are *derived* figures: at the
    nominal 11.1 V, V/K gives 39.2 / 39.9 rad/s (Table 1: 39.85 / 40.42, within 2 %) and K V/R
    (eq. 3) gives 0.668 / 0.561 N·m (Table 1: 0.67 / 0.55). So we simulate with R and K, and
    keep Table 1's two derived columns only as a documented cross-check (see ``motor.py``).
    With the gearbox friction b the simulated no-load speeds are 38.3 / 38.8 rad/s, a top speed
    of ≈ 1.53 m/s on the 40 mm wheels.
    """

    resistance: float
    """Armature resistance R, Ω (report Table 1, multimeter)."""
    torque_constant: float
    """K at the gearbox output, N·m/A = V·s/rad (report Table 1, eq. 2)."""
    no_load_speed_table: float
    """Table 1 no-load speed at full duty, rad/s (cross-check only)."""
    stall_torque_table: float
    """Table 1 stall torque, N·m (cross-check only)."""
    viscous_friction: float = 4.0e-4
    """Gearbox viscous friction b on the relative wheel speed, N·m·s/rad, at the output (research:
    Team 5 b = 0.0004; it matches their no-load current, K·I_NL/ω_NL = 0.2274·0.091/49.85)."""


@dataclass(frozen=True)
class BodyParams:
    """Rigid-body geometry and inertia of the robot (the true values the simulator uses)."""

    body_mass: float = 1.1124
    """Mass M of everything but the wheels, kg (research: LQR.m; Team 5 weighed 1.0886)."""
    wheel_mass: float = 0.094
    """Mass m of one wheel, kg (research: LQR.m / Team 5)."""
    wheel_radius: float = 0.08006 / 2.0
    """Mean wheel radius R, m (report Table 3: D = 80.06 mm)."""
    wheel_base: float = 0.21165
    """Track b between the wheel contact points, m (report Table 3)."""
    com_height: float = 0.0844
    """Distance L from the axle to the body's centre of mass, m (research: LQR.m)."""
    pitch_inertia: float = 0.005869
    """Body inertia about the lateral axis through its CoM, kg·m² (research: LQR.m I_body)."""
    roll_inertia: float = 0.0070
    """Body inertia about its forward axis through the CoM, kg·m² (research: Team 5 Jxx,
    assumed to be the roll axis; the bifilar reports label axes differently)."""
    yaw_inertia: float = 0.0043
    """Body inertia about its long (vertical when upright) axis, kg·m² (research: Team 5 Jzz)."""
    gear_inertia: float = 3.14e-5
    """Rotor + gearbox inertia reflected to the wheel shaft, per side, kg·m²
    (research: LQR.m "gearbox+armature"; assumed to be already reflected by n²)."""

    @property
    def wheel_spin_inertia(self) -> float:
        """Wheel inertia about its axle, kg·m² (assumed solid disc, m R²/2, as NXTway-GS)."""
        return self.wheel_mass * self.wheel_radius**2 / 2.0

    @property
    def wheel_diametral_inertia(self) -> float:
        """Wheel inertia about a diameter, kg·m² (assumed solid disc, m R²/4)."""
        return self.wheel_mass * self.wheel_radius**2 / 4.0


@dataclass(frozen=True)
class EncoderParams:
    """Quadrature encoders on the motor shafts (report BOM and Table 3).

    Research §2 quotes 979.62 counts/rev from Team 8's ``mb_defs.h``; 48 × 20.4 is exactly
    979.2, which is what the report's eq. 1/4/12 use, so we use 48 × 20.4 exactly.
    """

    counts_per_motor_rev: int = 48
    """Encoder counts per motor-shaft revolution, counts (report Table 3, R_enc = 48)."""
    gear_ratio: float = 20.4
    """Gearbox ratio u (report Table 3 and BOM "20.4:1")."""

    @property
    def counts_per_wheel_rev(self) -> float:
        """Counts per wheel revolution: 48 × 20.4 = 979.2."""
        return self.counts_per_motor_rev * self.gear_ratio

    @property
    def rad_per_count(self) -> float:
        """Wheel angle per count, rad."""
        return 2.0 * math.pi / self.counts_per_wheel_rev


@dataclass(frozen=True)
class ImuParams:
    """MPU9250 with its DMP, as the report's pitch controller sees it.

    Raw-pitch convention (chosen so that the report's calibration is exactly right):
    ``pitch_raw = wrap(π + pitch + mount_offset + noise)`` into [−π, π). Upright, the raw value
    sits near ±π and jumps between them as the robot rocks; "subtract 2π if > 0" makes it
    continuous near −π + mount_offset, and subtracting the mean of the first three samples
    (taken upright) leaves the pitch. Positive pitch = leaning forward (the way it drives).
    Noise magnitudes are assumed, of the order of the MPU9250 datasheet noise density
    (0.01 °/s/√Hz) at a 100 Hz DMP rate, and of the DMP's residual bias after its own gyro
    calibration.
    """

    mount_offset: float = 0.03
    """Pitch the board reads when the body is exactly upright, rad (assumed; the report says
    the upright reading is nonzero)."""
    pitch_noise_std: float = 1.0e-3
    """White noise on the DMP pitch, rad (assumed)."""
    gyro_noise_std: float = 3.0e-3
    """White noise on each gyro axis, rad/s (assumed, ≈ 0.17 °/s)."""
    gyro_bias_std: float = 5.0e-4
    """Std of the constant per-axis gyro bias drawn at each reset, rad/s (assumed)."""
    accel_noise_std: float = 0.05
    """White noise on each accelerometer axis, m/s² (assumed)."""
    gyro_bias_pitch: float = 0.0
    """Constant pitch-gyro bias on top of the drawn one, rad/s (a world's deviation)."""
    gyro_bias_yaw: float = 0.0
    """Constant yaw-gyro bias on top of the drawn one, rad/s (a world's deviation)."""


@dataclass(frozen=True)
class SimParams:
    """Integration and the optional imperfections that make odometry drift."""

    physics_rate_hz: float = 1000.0
    """RK4 sub-step rate, Hz (issue 5: ≥ 1 kHz)."""
    battery_voltage: float = NOMINAL_BATTERY_V
    """Voltage at full duty, V (BOM 3-cell LiPo, nominal)."""
    tip_angle: float = 0.85
    """|pitch| beyond which the robot has fallen and the motors disarm, rad
    (research §2: rc_balance TIP_ANGLE)."""
    diameter_mismatch: float = 0.0
    """True D_right/D_left − 1 (UMBmark E_d − 1); the mean diameter stays Table 3's, so odometry
    with the nominal D drifts in heading. Dimensionless (research §3: Team 5 measured E_d 1.01)."""
    turn_slip: float = 0.0
    """Fraction by which the wheels over-rotate on the differential (turning) part of the motion,
    as when they scrub while turning on the spot (report §III.B blames slip at the vertices).
    Dimensionless; 0.02 makes encoder yaw over-read turns by 2 %."""
    slip_noise_std: float = 0.0
    """Random extra wheel rotation per metre of wheel travel, rad/√m (assumed; 0 = off)."""
    tyre_friction: float = 0.8
    """Coulomb friction coefficient of the tyres on the floor, dimensionless (assumed: rubber on
    a lab floor); bounds the sideways impulse the floor takes during a push (``apply_push``)."""
    push_duration_s: float = 0.02
    """How long a push (``DynamicPlant.apply_push``) lasts, s (assumed: a short shove by hand);
    the floor's friction can take at most mu (M + 2 m) g times this of it sideways."""
    sensor_latency_s: float = 0.0
    """Age of every sensor sample the controller gets, s, rounded to whole control periods
    (0 = the sample of the step just taken)."""

    def __post_init__(self) -> None:
        if not self.physics_rate_hz >= 1000.0:
            raise ValueError(f"physics_rate_hz must be >= 1000 Hz, got {self.physics_rate_hz}")
        if not 0.0 < self.tip_angle < math.pi / 2:
            raise ValueError(f"tip_angle must be in (0, π/2) rad, got {self.tip_angle}")
        if not self.battery_voltage > 0.0:
            raise ValueError(f"battery_voltage must be positive, got {self.battery_voltage}")
        if not self.tyre_friction >= 0.0:
            raise ValueError(f"tyre_friction must be >= 0, got {self.tyre_friction}")
        if not self.push_duration_s >= 0.0:
            raise ValueError(f"push_duration_s must be >= 0 s, got {self.push_duration_s}")
        if not -0.5 < self.diameter_mismatch < 0.5:
            raise ValueError(
                f"diameter_mismatch must be in (-0.5, 0.5), got {self.diameter_mismatch}"
            )


@dataclass(frozen=True)
class BatteryParams:
    """A 3-cell LiPo with internal resistance and a finite charge (``sim/battery.py``).

    research/robustness-and-racing.md "Batteries": 12.6 V full (4.2 V a cell), 11.1 V nominal,
    9.9-10.5 V late in a run under load, 9.0 V the usual cut-off; the sag under current is the
    pack's internal resistance, tens of milliohms a cell for a small pack.
    """

    initial_voltage: float = NOMINAL_BATTERY_V
    """Open-circuit voltage at the start of the run, V (it sets the initial state of charge)."""
    internal_resistance: float = 0.15
    """Pack resistance, Ω (assumed: 3 cells x 50 mΩ, a small, used 1500 mAh pack)."""
    capacity_ah: float = 1.5
    """Charge from full to empty, A·h (BOM: 1500 mAh)."""
    idle_current_a: float = 0.35
    """Current the board, IMU and encoders draw besides the motors, A (assumed: ~4 W)."""

    def __post_init__(self) -> None:
        if not 9.0 <= self.initial_voltage <= 12.6:
            raise ValueError(
                f"initial_voltage must be in [9.0, 12.6] V, got {self.initial_voltage}"
            )
        if not 0.0 <= self.internal_resistance <= 2.0:
            raise ValueError(
                f"internal_resistance must be in [0, 2] ohm, got {self.internal_resistance}"
            )
        if not 0.0 < self.capacity_ah <= 20.0:
            raise ValueError(f"capacity_ah must be in (0, 20] A h, got {self.capacity_ah}")
        if not 0.0 <= self.idle_current_a <= 5.0:
            raise ValueError(f"idle_current_a must be in [0, 5] A, got {self.idle_current_a}")


@dataclass(frozen=True)
class RobotParams:
    """Everything the simulator needs.

    ``battery``: None for an ideal source at ``sim.battery_voltage`` (no sag); otherwise the
    dynamic plant's voltage follows :class:`BatteryParams` (``sim/battery.py``).
    """

    left: MotorParams
    right: MotorParams
    body: BodyParams = field(default_factory=BodyParams)
    encoder: EncoderParams = field(default_factory=EncoderParams)
    imu: ImuParams = field(default_factory=ImuParams)
    sim: SimParams = field(default_factory=SimParams)
    battery: BatteryParams | None = None


def report_motors() -> tuple[MotorParams, MotorParams]:
    """The left and right motors of report Table 1."""
    left = MotorParams(4.7, 0.283, no_load_speed_table=39.85, stall_torque_table=0.67)
    right = MotorParams(5.5, 0.278, no_load_speed_table=40.42, stall_torque_table=0.55)
    return left, right


def default_robot() -> RobotParams:
    """The report's robot: Table 1 motors (they differ left/right), Table 3 wheels, 11.1 V."""
    left, right = report_motors()
    return RobotParams(left=left, right=right)
