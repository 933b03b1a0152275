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
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from balancebot.controller.sensors import Sensors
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
from balancebot.model.params import RobotParams, default_robot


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
        self.reset(start_pose, start_pitch)

    def reset(self, pose: PoseInput = None, pitch: float = 0.0) -> Sensors:
        """Put the robot at rest at ``pose``, armed, and return the first sample (t = 0)."""
        self._state = initial_state(pose, pitch)
        self._t = 0.0
        self._armed = True
        self._fallen = False
        self._resting = False
        self._inputs[:] = 0.0
        self._encoders.reset(self._state)
        self._imu.reset()
        return self._read()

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

    def drive_torques(self) -> tuple[float, float]:
        """Electrical (K·i) torque of each motor now, N·m; exactly zero when disarmed.

        Gearbox friction acts on top of this, armed or not.
        """
        if not self._armed:
            return 0.0, 0.0
        p, s = self.params, self._state
        half = 0.5 * p.body.wheel_base
        torques = []
        sides = ((p.left, self._inputs[0], -1.0), (p.right, self._inputs[1], 1.0))
        for motor, volts, sign in sides:
            w_rel = (s[V] + sign * half * s[YAW_RATE]) / p.body.wheel_radius - s[PITCH_RATE]
            ideal = replace(motor, viscous_friction=0.0)
            torques.append(float(motor_torque(float(volts), float(w_rel), ideal)))
        return torques[0], torques[1]

    def step(self, duty_left: float, duty_right: float, dt: float) -> Sensors:
        """Hold the duties (saturated to ±1) for ``dt`` seconds, then sample the sensors."""
        if dt <= 0.0:
            raise ValueError(f"dt must be positive, got {dt}")
        vbat = self.params.sim.battery_voltage
        self._inputs[0] = saturate_duty(duty_left) * vbat
        self._inputs[1] = saturate_duty(duty_right) * vbat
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
        self._t += dt
        return self._read()

    def _read(self) -> Sensors:
        dstate = np.zeros(N_STATES)
        if not self._resting:
            derivatives_raw(self._state, self._inputs, self._p, self._armed, dstate)
        enc_left, enc_right = self._encoders.read(self._state)
        imu = self._imu.read(self._state, dstate)
        return Sensors(self._t, enc_left, enc_right, *imu)
