"""Drive limits of the BalanceBot for timed trajectories (docs/interface.md, "Timed trajectories"),
from its physics.

Every limit is derived from the parameters in ``params.py`` with a stated margin; nothing here is
tuned to make a course fast. Figures are for :func:`default_robot` (11.1 V, report Table 1
motors, Table 3 wheels) with the default :class:`LimitMargins`.

**Wheel (rim) speed**, each wheel's ``|v ± ω b/2|``. A motor's torque vanishes at its no-load
speed ``ω_nl = K V / (K² + b_f R)`` (``motor.no_load_speed``: V/K less the gearbox friction, as
the simulator has it): 38.3 rad/s for the left motor (39.2 rad/s = V/K without friction), 38.8
for the right; times the 40.03 mm wheel radius, 1.534 m/s for the slower side (report Table 1:
1.60 / 1.62 m/s without friction). A balancing robot needs voltage above the back-EMF to make
balancing torque at any speed: rc_balance disarms when the balance duty stays above 0.95
(research/balancing-robot.md section 2), and the cascade's pitch loop takes its torque from the
same duty. We keep ``voltage_headroom`` = 15 % of the nominal voltage (1.67 V) for
balancing, so the rim speed bound is 0.85 × 1.534 = 1.30 m/s. The bound follows the battery
(``derive_limits``'s ``voltage``): the no-load speed scales with the volts left after that
reserve, which is the same at any voltage (balancing needs the same torque), so at 9.9 V it is
1.13 m/s. Checked on the simulator (tests/test_limits.py): a speed-reference step from rest to
it is survived with the duty below 1; a ramp to 1.5 m/s (the friction no-load speed) saturates
the duty and the robot falls forward.

**Forward acceleration and braking.** A balancing robot accelerates by leaning: with the lean
``ψ`` held, the pitch and wheel equations of ``dynamics.py`` (ψ̇ = ψ̈ = 0) give
``a = M g L sinψ / (M L cosψ − 2 J_g/R + m_vv R)``, with ``m_vv = M + 2m + 2(J_w + J_g)/R²``
the wheels' and gears' inertia included (``g tanψ`` holds only for massless wheels: it would
give 2.63 m/s² at 15°, this 1.63). The lean is bounded by ``lean_max_rad`` = 15° (0.26 rad),
inside the velocity loop's 0.35 rad set-point clamp (``gains.py``) and rc_balance's
THETA_REF_MAX of 0.33 rad. The robot is non-minimum-phase: to lean forward it first rolls its
wheels back, so the lean lags the command; ``lean_derate`` = 0.9 leaves the lean that lag's
room, giving 1.46 m/s². The motors must also supply ``m_vv R a`` of torque at speed: at the
rim speed bound with the full battery the weaker motor pair gives 3.1 m/s², so the lean binds.
Braking is limited by the lean alone (the back-EMF helps the motors brake), so ``decel`` is
the same 1.46 m/s².

**Lateral acceleration** ``|v ω|``. Two bounds: tyre friction, with ``friction`` μ = 0.5
(assumed: rubber on a lab floor is 0.5-0.8; the report names wheel slip as its odometry error,
so we take the low end), of which the tangential acceleration takes its share (friction circle:
``sqrt((μ g)² − a_t²)`` = 4.68 m/s²); and tipping sideways, which begins at ``g (b/2)/h`` with
``h`` the height of the whole robot's centre of mass (wheels included) above the floor, 0.112 m:
9.25 m/s². Well before it tips, the inner wheel loses the load it needs for traction and for
the balancing torque; keeping ``inner_load_share`` = half its static load allows half of that,
4.63 m/s². The robot's own turning follows that at the nominal 11.1 V (``turn_tracking_mps2``
= 4.6 m/s², measured with the yaw acceleration bounded; see :class:`LimitMargins`), and the
wheel bound keeps ``|v ω| ≤ v_w² / (2 b)`` = 4.0 m/s² on any turn. The turning loop gets the
duty balancing leaves, so below the nominal voltage this bound (and the yaw acceleration's)
shrinks as the rim speed bound does, with the volts beyond the balancing reserve; above it,
it stays as measured.

**Yaw rate**: spinning in place, each wheel's rim speed is ``ω b/2``, so ``ω ≤ v_w / (b/2)``
= 12.3 rad/s (the wheel bound implies it; it is stated for the in-place rotations). Checked on
the simulator: a yaw-rate reference ramped to it at the yaw acceleration below is followed.
**Yaw acceleration** ``|dω/dt|``, in place and along a path (``dω/dt = κ' v² + κ dv/dt``, a
constraint of the timing): the weaker motor's torque at the rim speed bound, less what the
forward acceleration takes, pushes the wheels opposite ways against the yaw inertia (body,
wheels at ``b/2``, spin reflected): :func:`yaw_acceleration`, 32.0 rad/s²; a trajectory asks
at most ``turn_accel_rps2`` = 25 rad/s² of it, which keeps its samples consistent to 0.01 rad
(:class:`LimitMargins`; checked on the simulator).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from balancebot.model.motor import motor_torque, no_load_speed
from balancebot.model.params import GRAVITY, NOMINAL_BATTERY_V, RobotParams, default_robot


@dataclass(frozen=True)
class DriveLimits:
    """What a timed trajectory may demand of the robot (docs/interface.md, "Timed trajectories")."""

    wheel_speed_mps: float
    """Bound on each wheel's rim speed ``|v ± ω b/2|``, m/s."""
    accel_mps2: float
    """Forward acceleration bound ``dv/dt``, m/s²."""
    decel_mps2: float
    """Braking bound ``-dv/dt``, m/s² (positive)."""
    lateral_accel_mps2: float
    """Bound on the centripetal acceleration ``|v ω|``, m/s²."""
    yaw_rate_rps: float
    """Bound on ``|ω|``, rad/s."""
    wheel_base_m: float
    """Track ``b`` between the wheels' contact points, m (the wheel bound needs it)."""
    yaw_accel_rps2: float
    """Bound on the yaw acceleration ``|dω/dt|``, rad/s², in place and along a path."""
    battery_v: float = NOMINAL_BATTERY_V
    """The battery voltage the limits were derived for, V (wire key ``battery_v``)."""

    def __post_init__(self) -> None:
        for name in (*WIRE_KEYS, "wheel_base_m", "battery_v"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")

    def as_dict(self) -> dict[str, float]:
        """The interface's ``limits`` object (the wheel base is the robot's, not a limit), with
        the voltage they assumed (``battery_v``, docs/interface.md)."""
        return {key: float(getattr(self, key)) for key in (*WIRE_KEYS, "battery_v")}

    def time_scale_to(self, other: DriveLimits) -> float:
        """The largest time rate ``s`` <= 1 at which a trajectory within these limits stays
        within ``other``: speeds and the yaw rate scale with ``s``, accelerations with ``s²``."""
        speed = min(
            other.wheel_speed_mps / self.wheel_speed_mps, other.yaw_rate_rps / self.yaw_rate_rps
        )
        accel = min(
            other.accel_mps2 / self.accel_mps2,
            other.decel_mps2 / self.decel_mps2,
            other.lateral_accel_mps2 / self.lateral_accel_mps2,
            other.yaw_accel_rps2 / self.yaw_accel_rps2,
        )
        return min(1.0, speed, accel**0.5)


WIRE_KEYS: tuple[str, ...] = (
    "wheel_speed_mps",
    "accel_mps2",
    "decel_mps2",
    "lateral_accel_mps2",
    "yaw_rate_rps",
    "yaw_accel_rps2",
)
"""The keys of :meth:`DriveLimits.as_dict`, in the interface's order."""


@dataclass(frozen=True)
class LimitMargins:
    """The margins :func:`derive_limits` applies (reasons in the module docstring)."""

    voltage_headroom: float = 0.15
    """Volts kept for balancing torque at top speed, as a fraction of the *nominal* battery
    voltage (11.1 V: 1.67 V), dimensionless. The torque balancing needs does not shrink with
    the battery, so neither does the voltage kept for it: at 9.9 V the rim speed bound is
    (9.9 - 1.67) / (11.1 - 1.67) of the nominal's, not 9.9 / 11.1."""
    lean_max_rad: float = math.radians(15.0)
    """Largest forward or backward lean a trajectory may ask for, rad."""
    lean_derate: float = 0.9
    """Factor on the steady-lean acceleration for the non-minimum-phase lag, dimensionless."""
    friction: float = 0.5
    """Tyre-floor friction coefficient μ, dimensionless (assumed)."""
    inner_load_share: float = 0.5
    """Share of its static load the inner wheel keeps in a turn, dimensionless."""
    turn_tracking_mps2: float = 4.6
    """Lateral acceleration the cascade's turning loop follows, m/s² (measured on the dynamic
    simulator with the trajectory tracker). At 2.0 it had been cut to: without a yaw
    acceleration bound omega jumped at hairpins and the footprint ran 9 cm off its path at 4.6.
    With ``turn_accel_rps2`` in the timing, a steady turn at 3.95 m/s² is held (duty 0.95) and
    every shipped course is driven within 2.3 cm of its plan at 4.0 and above; the wheel bound
    caps ``|v ω|`` at ``v_w² / (2 b)`` = 4.0 m/s² anyway, so the tyres' 4.6 is stated."""
    turn_accel_rps2: float = 25.0
    """Yaw acceleration a trajectory may ask of the turning loop, rad/s² (followed on the dynamic
    simulator: tests/controller/test_limits.py). It keeps a trajectory's heading within 0.01 rad
    of one 0.02 s step's integration of its own yaw rate: ``α dt²`` = 0.01 rad in the worst
    case, a step that spans two of the timed path's curvature steps."""


def rim_no_load_speed(robot: RobotParams, volts: float | None = None) -> float:
    """Rim speed of the slower wheel at full duty from ``volts`` (default: the robot's battery
    voltage) and no load, m/s."""
    volts = robot.sim.battery_voltage if volts is None else volts
    slower = min(no_load_speed(m, volts) for m in (robot.left, robot.right))
    return slower * robot.body.wheel_radius


def translational_mass(robot: RobotParams) -> float:
    """``m_vv``, kg: the mass a wheel force accelerates, with wheel and gear inertia."""
    b = robot.body
    return (
        b.body_mass
        + 2.0 * b.wheel_mass
        + 2.0 * (b.wheel_spin_inertia + b.gear_inertia) / (b.wheel_radius**2)
    )


def lean_acceleration(robot: RobotParams, lean_rad: float) -> float:
    """Steady acceleration, m/s², of the robot holding a lean of ``lean_rad`` (module doc)."""
    b = robot.body
    m_vp = b.body_mass * b.com_height * math.cos(lean_rad) - 2.0 * b.gear_inertia / b.wheel_radius
    denominator = m_vp + translational_mass(robot) * b.wheel_radius
    return b.body_mass * GRAVITY * b.com_height * math.sin(lean_rad) / denominator


def motor_acceleration(robot: RobotParams, speed_mps: float, volts: float | None = None) -> float:
    """Acceleration, m/s², both motors give at full duty from ``volts`` (default: the robot's
    battery voltage) at ``speed_mps`` (weaker side x 2)."""
    omega = speed_mps / robot.body.wheel_radius
    volts = robot.sim.battery_voltage if volts is None else volts
    weakest = min(motor_torque(volts, omega, m) for m in (robot.left, robot.right))
    return 2.0 * weakest / (translational_mass(robot) * robot.body.wheel_radius)


def yaw_inertia(robot: RobotParams) -> float:
    """Inertia about the vertical axis through the axle's middle, kg·m²: the body, the wheels
    (mass at ``b/2``, diametral inertia) and the wheels' and gears' spin reflected as the rims
    turn opposite ways (``(J_w + J_g) (b/2)² / R²`` each)."""
    b = robot.body
    half = 0.5 * b.wheel_base
    spin = (b.wheel_spin_inertia + b.gear_inertia) * half**2 / b.wheel_radius**2
    return b.yaw_inertia + 2.0 * (b.wheel_mass * half**2 + b.wheel_diametral_inertia + spin)


def yaw_acceleration(
    robot: RobotParams, accel_mps2: float, speed_mps: float, volts: float | None = None
) -> float:
    """Yaw acceleration, rad/s², that the weaker motor's torque from ``volts`` (default: the
    robot's battery voltage) at ``speed_mps`` gives beyond what the forward ``accel_mps2`` takes
    of it (the wheels push opposite ways)."""
    omega = speed_mps / robot.body.wheel_radius
    volts = robot.sim.battery_voltage if volts is None else volts
    torque = min(motor_torque(volts, omega, m) for m in (robot.left, robot.right))
    forward = 0.5 * translational_mass(robot) * robot.body.wheel_radius * accel_mps2
    spare = max(torque - forward, 0.0)
    half = 0.5 * robot.body.wheel_base
    return 2.0 * spare * half / (robot.body.wheel_radius * yaw_inertia(robot))


def com_height_above_floor(robot: RobotParams) -> float:
    """Height of the whole robot's centre of mass (body and wheels) above the floor, m."""
    b = robot.body
    body = b.body_mass * (b.wheel_radius + b.com_height)
    wheels = 2.0 * b.wheel_mass * b.wheel_radius
    return (body + wheels) / (b.body_mass + 2.0 * b.wheel_mass)


def derive_limits(
    robot: RobotParams | None = None,
    margins: LimitMargins | None = None,
    voltage: float | None = None,
) -> DriveLimits:
    """The drive limits of ``robot`` (default: the report's) with ``margins`` (module doc), for
    a battery at ``voltage`` V (default: the robot's ``sim.battery_voltage``, 11.1 V): the rim
    speed bound scales with it, and the motors' acceleration at that speed too."""
    robot = robot if robot is not None else default_robot()
    margins = margins if margins is not None else LimitMargins()
    volts = robot.sim.battery_voltage if voltage is None else float(voltage)
    if not (math.isfinite(volts) and volts > 0.0):
        raise ValueError(f"voltage must be a positive finite number, got {voltage!r}")
    half_base = 0.5 * robot.body.wheel_base
    reserve = margins.voltage_headroom * NOMINAL_BATTERY_V
    wheel_speed = rim_no_load_speed(robot, max(volts - reserve, 0.05 * volts))
    lean = margins.lean_derate * lean_acceleration(robot, margins.lean_max_rad)
    accel = min(lean, motor_acceleration(robot, wheel_speed, volts))
    decel = lean
    grip = margins.friction * GRAVITY
    friction_left = math.sqrt(max(grip**2 - max(accel, decel) ** 2, 0.0))
    tipping = GRAVITY * half_base / com_height_above_floor(robot)
    # The turning loop's authority is the duty balancing leaves: the volts beyond the reserve.
    # Measured at the nominal voltage, it shrinks with them below it (and is not raised above).
    authority = min(1.0, (volts - reserve) / (NOMINAL_BATTERY_V - reserve))
    turning = margins.turn_tracking_mps2 * max(authority, 0.05)
    lateral = min(friction_left, margins.inner_load_share * tipping, turning)
    return DriveLimits(
        wheel_speed_mps=wheel_speed,
        accel_mps2=accel,
        decel_mps2=decel,
        lateral_accel_mps2=lateral,
        yaw_rate_rps=wheel_speed / half_base,
        wheel_base_m=robot.body.wheel_base,
        yaw_accel_rps2=min(
            yaw_acceleration(robot, accel, wheel_speed, volts),
            margins.turn_accel_rps2 * max(authority, 0.05),
        ),
        battery_v=volts,
    )


def default_limits() -> DriveLimits:
    """:func:`derive_limits` of the report's robot with the default margins."""
    return derive_limits()


MANUAL_SPEED_SHARE = 0.6
"""Share of the rim speed a person may command by hand: the rest is room for balancing and for
the slew limiter's lag behind a key that is let go."""
MANUAL_TURN_SHARE = 0.25
"""Share of the yaw-rate limit a person may command by hand (a quarter keeps a turn on the spot
gentle enough to stop within one key repeat)."""


@dataclass(frozen=True)
class ManualCaps:
    """Caps on set-points given by hand: teleop's keys, the web console, a take-over.

    linear: speed cap, m/s. angular: turning-rate cap, rad/s. Every manual path derives its caps
    from :func:`manual_caps`, so they follow the drive limits (one source, not one per tool).
    """

    linear: float
    angular: float

    def __post_init__(self) -> None:
        if not (self.linear > 0.0 and self.angular > 0.0):
            raise ValueError("manual speed caps must be positive")


def manual_caps(limits: DriveLimits | None = None) -> ManualCaps:
    """The manual caps under ``limits`` (default: the report's robot's)."""
    lim = limits if limits is not None else default_limits()
    return ManualCaps(
        linear=MANUAL_SPEED_SHARE * lim.wheel_speed_mps,
        angular=MANUAL_TURN_SHARE * lim.yaw_rate_rps,
    )


MANUAL = manual_caps()
"""The report's robot's manual caps (about 0.78 m/s and 3.1 rad/s)."""
