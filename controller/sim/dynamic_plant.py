"""The dynamic plant: the nonlinear model of ``dynamics.py`` driven by PWM duty, with sensors.

One :meth:`DynamicPlant.step` is one control period: the duties are held (zero-order hold)
while RK4 runs at ``SimParams.physics_rate_hz``. Once |pitch| exceeds the tip angle the motors
disarm for good (free spin) and the plant is ``fallen``; the body then drops to the floor
(|pitch| = π/2) and rests there. :meth:`DynamicPlant.disarm` frees the motors without a fall.

Sign conventions: positive duty drives that wheel forward; equal positive duties accelerate the
robot forward and, by reaction, pitch the body backwards, so a forward lean (pitch > 0) is
caught with positive duty. Right faster than left turns counter-clockwise (+yaw).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from balancebot.controller.sensors import Sensors
from balancebot.controller.sim.battery import Battery
from balancebot.controller.sim.dynamics import (
    FLOOR_ANGLE,
    N_STATES,
    PITCH,
    PITCH_RATE,
    STEP_RESTING,
    STEP_TIPPED,
    WHEEL_L,
    WHEEL_R,
    YAW,
    YAW_RATE,
    V,
    X,
    Y,
    derivatives_raw,
    pack_params,
    rk4_steps,
)
from balancebot.controller.sim.sensors import EncoderModel, ImuModel
from balancebot.model.motor import motor_torque, saturate_duty
from balancebot.model.params import GRAVITY, RobotParams, default_robot


class PoseLike(Protocol):
    """Anything with x, y (m) and theta (rad), such as ``balancebot.scenario.model.Pose``."""

    @property
    def x(self) -> float: ...

    @property
    def y(self) -> float: ...

    @property
    def theta(self) -> float: ...


PoseInput = PoseLike | tuple[float, float, float] | None


def pose_tuple(pose: PoseInput) -> tuple[float, float, float]:
    """(x, y, theta) from a ``Pose``-like object, a 3-tuple, or None (the origin)."""
    if pose is None:
        return 0.0, 0.0, 0.0
    if isinstance(pose, tuple):
        x, y, theta = pose
        return float(x), float(y), float(theta)
    return float(pose.x), float(pose.y), float(pose.theta)


class Plant(Protocol):
    """What the dynamic and kinematic plants share (their ``step`` methods differ)."""

    @property
    def truth(self) -> TruthState: ...

    @property
    def fallen(self) -> bool: ...

    @property
    def armed(self) -> bool: ...

    @property
    def t(self) -> float: ...

    def disarm(self) -> None: ...

    def state(self) -> np.ndarray: ...


@dataclass(frozen=True)
class TruthState:
    """Ground truth (what the report's Optitrack saw), SI units."""

    t: float
    """Simulation time, s."""
    x: float
    """Axle centre, world x, m."""
    y: float
    """Axle centre, world y, m."""
    theta: float
    """Heading, rad, counter-clockwise from +x; continuous (not wrapped)."""
    pitch: float
    """Body pitch, rad (+ leaning forward)."""
    pitch_rate: float
    """rad/s."""
    v: float
    """Forward speed of the axle, m/s."""
    omega: float
    """Yaw rate, rad/s."""
    fallen: bool
    """True once |pitch| exceeded the tip angle (motors disarmed for good)."""


def truth_from_state(t: float, state: np.ndarray, fallen: bool) -> TruthState:
    """The :class:`TruthState` view of a 9-element plant state."""
    return TruthState(
        t=t,
        x=float(state[X]),
        y=float(state[Y]),
        theta=float(state[YAW]),
        pitch=float(state[PITCH]),
        pitch_rate=float(state[PITCH_RATE]),
        v=float(state[V]),
        omega=float(state[YAW_RATE]),
        fallen=fallen,
    )


def initial_state(pose: PoseInput, pitch: float) -> np.ndarray:
    """A plant state at rest at ``pose`` with the body at ``pitch`` rad."""
    x, y, theta = pose_tuple(pose)
    state = np.zeros(N_STATES)
    state[[X, Y, YAW, PITCH]] = x, y, theta, pitch
    # Wheel angles start at the pitch so the body-relative (encoder) angle starts at zero.
    state[[WHEEL_L, WHEEL_R]] = pitch
    return state


def push_velocity_change(
    params: RobotParams, forward_ns: float, height_m: float, pitch: float = 0.0
) -> tuple[float, float]:
    """The jump of (forward speed, pitch rate), m/s and rad/s, that a forward impulse of
    ``forward_ns`` N s at ``height_m`` above the axle gives a robot pitched ``pitch`` rad:
    M(pitch)^-1 (J, J h cos pitch) with the mass matrix of ``dynamics.py``
    (:meth:`DynamicPlant.apply_push`)."""
    b = params.body
    cp = math.cos(pitch)
    rad, jg = b.wheel_radius, b.gear_inertia
    m_vv = b.body_mass + 2.0 * b.wheel_mass + 2.0 * (b.wheel_spin_inertia + jg) / rad**2
    m_vp = b.body_mass * b.com_height * cp - 2.0 * jg / rad
    m_pp = b.body_mass * b.com_height**2 + b.pitch_inertia + 2.0 * jg
    q_v, q_p = forward_ns, forward_ns * height_m * cp
    det = m_vv * m_pp - m_vp**2
    return (m_pp * q_v - m_vp * q_p) / det, (m_vv * q_p - m_vp * q_v) / det


class DynamicPlant:
    """The balancing robot simulated with full nonlinear dynamics."""

    def __init__(
        self,
        params: RobotParams | None = None,
        seed: int = 0,
        start_pose: PoseInput = None,
        start_pitch: float = 0.0,
    ) -> None:
        self.params = params if params is not None else default_robot()
        self._p = pack_params(self.params)
        sim = self.params.sim
        self._h = 1.0 / sim.physics_rate_hz
        self._rng = np.random.default_rng(seed)
        self._encoders = EncoderModel(self.params, self._rng)
        self._imu = ImuModel(self.params, self._rng)
        self._inputs = np.zeros(2)
        self.battery = None if self.params.battery is None else Battery(self.params.battery)
        self._latency_s = sim.sensor_latency_s
        self._latency = 0
        self._delayed: deque[Sensors] = deque()
        self.reset(start_pose, start_pitch)

    def reset(self, pose: PoseInput = None, pitch: float = 0.0) -> Sensors:
        """Put the robot at rest at ``pose``, armed, and return the first sample (t = 0)."""
        self._state = initial_state(pose, pitch)
        self._t = 0.0
        self._armed = True
        self._fallen = False
        self._resting = False
        self._inputs[:] = 0.0
        self._slide = np.zeros(2)
        self._encoders.reset(self._state)
        self._imu.reset()
        if self.battery is not None:
            self.battery.reset()
        self._delayed.clear()
        return self._read()

    @property
    def battery_voltage(self) -> float:
        """The battery's terminal voltage now, V (the ideal source's without a battery model)."""
        return self.params.sim.battery_voltage if self.battery is None else self.battery.voltage

    def _wheel_speeds_rel(self) -> tuple[float, float]:
        """Each wheel's speed relative to the body, rad/s (what the back-EMF sees)."""
        p, s = self.params, self._state
        half = 0.5 * p.body.wheel_base
        return tuple(
            (s[V] + sign * half * s[YAW_RATE]) / p.body.wheel_radius - s[PITCH_RATE]
            for sign in (-1.0, 1.0)
        )

    @property
    def truth(self) -> TruthState:
        """Ground truth now."""
        return truth_from_state(self._t, self._state, self._fallen)

    @property
    def fallen(self) -> bool:
        return self._fallen

    @property
    def armed(self) -> bool:
        """False after :meth:`disarm` or a fall."""
        return self._armed

    @property
    def t(self) -> float:
        return self._t

    def state(self) -> np.ndarray:
        """A copy of the full 9-element state (see ``dynamics.STATE_NAMES``)."""
        return self._state.copy()

    def disarm(self) -> None:
        """Free the motors (H-bridge off) until the next :meth:`reset`."""
        self._armed = False

    def push(self, dv: float = 0.0, dpitch_rate: float = 0.0, dyaw_rate: float = 0.0) -> None:
        """An instantaneous disturbance: add to the forward, pitch and yaw velocities."""
        if not self._resting:
            self._state[[V, PITCH_RATE, YAW_RATE]] += dv, dpitch_rate, dyaw_rate

    def apply_push(self, impulse_ns: float, height_m: float, direction_rad: float) -> None:
        """A horizontal shove of ``impulse_ns`` N·s at ``height_m`` m above the wheel axle.

        ``direction_rad`` is relative to the robot's heading: 0 pushes it forward, π/2 to its
        left. The point pushed lies on the body's axis, ``height_m`` from the axle (its height
        when upright; 0 pushes at the axle, ``com_height`` at the centre of mass). The public
        signature is stable: the worlds' ``events`` call it (docs/interface.md).

        - The forward component J cos(direction) is an impulse on the rolling robot: with the
          mass matrix M(ψ) of ``dynamics.py`` over (v, ψ̇) and the pushed point's forward speed
          v + h cosψ ψ̇, the velocities jump by M⁻¹ (J, J h cosψ). The floor is assumed to
          take whatever friction rolling needs (the wheels do not skid forwards).
        - The sideways component J sin(direction): the model has no lateral or roll degree of
          freedom (the wheels never slip sideways on their own), so the push is taken as
          lasting ``SimParams.push_duration_s``, during which the floor's friction holds at most
          μ (M + 2m) g T of it. The excess sets the whole robot sliding sideways (world frame,
          along the push) at excess / (M + 2m), slowed by friction at μ g until it stops; the
          slide moves x and y only: the wheels do not turn (the encoders count nothing), the
          heading, pitch and gyros are unchanged, and the roll moment of a high push is
          ignored (the model cannot tip sideways).
        - A robot already lying on the floor is not moved.
        """
        for name, value in (("impulse_ns", impulse_ns), ("height_m", height_m)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
        if not math.isfinite(direction_rad):
            raise ValueError(f"direction_rad must be finite, got {direction_rad!r}")
        if self._resting:
            return
        b, sim = self.params.body, self.params.sim
        s = self._state
        forward = impulse_ns * math.cos(direction_rad)
        side = impulse_ns * math.sin(direction_rad)
        dv, dpitch_rate = push_velocity_change(self.params, forward, height_m, float(s[PITCH]))
        s[V] += dv
        s[PITCH_RATE] += dpitch_rate
        mass = b.body_mass + 2.0 * b.wheel_mass
        held = sim.tyre_friction * mass * GRAVITY * sim.push_duration_s
        excess = math.copysign(max(0.0, abs(side) - held), side)
        if excess != 0.0:
            left = s[YAW] + 0.5 * math.pi
            self._slide[0] += excess / mass * math.cos(left)
            self._slide[1] += excess / mass * math.sin(left)

    @property
    def slide_speed(self) -> float:
        """Speed of the sideways skid a push started (:meth:`apply_push`), m/s; 0 when none."""
        return float(math.hypot(*self._slide))

    def _advance_slide(self, dt: float) -> None:
        speed = self.slide_speed
        if speed == 0.0:
            return
        decel = self.params.sim.tyre_friction * GRAVITY
        if decel * dt >= speed:
            distance, remaining = speed**2 / (2.0 * decel), 0.0
        else:
            distance, remaining = speed * dt - 0.5 * decel * dt**2, speed - decel * dt
        self._state[X] += distance * self._slide[0] / speed
        self._state[Y] += distance * self._slide[1] / speed
        self._slide *= remaining / speed

    def drive_torques(self) -> tuple[float, float]:
        """Electrical (K·i) torque of each motor now, N·m; exactly zero when disarmed.

        Gearbox friction acts on top of this, armed or not.
        """
        if not self._armed:
            return 0.0, 0.0
        p = self.params
        torques = []
        sides = zip((p.left, p.right), self._inputs, self._wheel_speeds_rel(), strict=True)
        for motor, volts, w_rel in sides:
            ideal = replace(motor, viscous_friction=0.0)
            torques.append(float(motor_torque(float(volts), float(w_rel), ideal)))
        return torques[0], torques[1]

    def step(self, duty_left: float, duty_right: float, dt: float) -> Sensors:
        """Hold the duties (saturated to ±1) for ``dt`` seconds, then sample the sensors."""
        if dt <= 0.0:
            raise ValueError(f"dt must be positive, got {dt}")
        self._latency = round(self._latency_s / dt) if self._latency_s > 0.0 else 0
        duties = (saturate_duty(duty_left), saturate_duty(duty_right))
        if self.battery is None:
            vbat = self.params.sim.battery_voltage
        else:
            motors = (self.params.left, self.params.right)
            speeds = self._wheel_speeds_rel()
            vbat = self.battery.step(duties, speeds, motors, dt, self._armed and not self._resting)
        self._inputs[0] = duties[0] * vbat
        self._inputs[1] = duties[1] * vbat
        if not self._resting:
            n = max(1, math.ceil(dt / self._h - 1e-9))
            tip = self.params.sim.tip_angle
            status, _ = rk4_steps(
                self._state, self._inputs, self._p, self._armed, dt / n, n, tip, FLOOR_ANGLE
            )
            if status == STEP_TIPPED or abs(self._state[PITCH]) > tip:
                self._fallen = True
                self._armed = False
            self._resting = status == STEP_RESTING
            if self._resting:
                self._slide[:] = 0.0
            self._advance_slide(dt)
        self._t += dt
        return self._read()

    def _read(self) -> Sensors:
        dstate = np.zeros(N_STATES)
        if not self._resting:
            derivatives_raw(self._state, self._inputs, self._p, self._armed, dstate)
        enc_left, enc_right = self._encoders.read(self._state)
        imu = self._imu.read(self._state, dstate)
        sample = Sensors(self._t, enc_left, enc_right, *imu, battery_v=self.battery_voltage)
        if not self._latency:
            return sample
        # Sensor latency: the controller gets the sample of ``_latency`` periods ago.
        self._delayed.append(sample)
        if len(self._delayed) > self._latency + 1:
            self._delayed.popleft()
        return self._delayed[0]
