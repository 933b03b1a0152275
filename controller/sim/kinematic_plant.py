"""A kinematic plant: a unicycle whose speeds follow the commands through a first-order lag.

For planners and trackers that do not need the balance loop. It keeps the dynamic plant's
interface (``reset``, ``truth``, ``disarm``, the same :class:`Sensors`), so odometry runs on its
encoders unchanged; the body stays upright (pitch 0) and the IMU still reports noise and bias.
Wheel speeds are limited to the motors' no-load speed at the battery voltage.
"""

from __future__ import annotations

import math

import numpy as np

from balancebot.controller.sensors import Sensors
from balancebot.controller.sim.dynamic_plant import (
    PoseInput,
    TruthState,
    initial_state,
    truth_from_state,
)
from balancebot.controller.sim.dynamics import (
    N_STATES,
    WHEEL_L,
    WHEEL_R,
    YAW,
    YAW_RATE,
    V,
    X,
    Y,
    wheel_radii,
)
from balancebot.controller.sim.sensors import EncoderModel, ImuModel
from balancebot.model.motor import no_load_speed
from balancebot.model.params import RobotParams, default_robot

DEFAULT_TIME_CONSTANT = 0.1
"""Velocity lag of the kinematic plant, s (assumed: the balancing loop's speed response)."""


class KinematicPlant:
    """Unicycle with lagged speeds, integrated exactly for the lag and by sub-steps for the pose."""

    def __init__(
        self,
        params: RobotParams | None = None,
        seed: int = 0,
        start_pose: PoseInput = None,
        time_constant: float = DEFAULT_TIME_CONSTANT,
    ) -> None:
        if time_constant <= 0.0:
            raise ValueError(f"time_constant must be positive, got {time_constant}")
        self.params = params if params is not None else default_robot()
        self.time_constant = time_constant
        self._radii = wheel_radii(self.params)
        vbat = self.params.sim.battery_voltage
        top = min(no_load_speed(m, vbat) for m in (self.params.left, self.params.right))
        self.max_wheel_speed = top * self.params.body.wheel_radius
        """Fastest ground speed of either wheel, m/s."""
        self._h = 1.0 / self.params.sim.physics_rate_hz
        self._rng = np.random.default_rng(seed)
        self._encoders = EncoderModel(self.params, self._rng)
        self._imu = ImuModel(self.params, self._rng)
        self.reset(start_pose)

    def reset(self, pose: PoseInput = None) -> Sensors:
        """Put the robot at rest at ``pose``, armed, and return the first sample (t = 0)."""
        self._state = initial_state(pose, 0.0)
        self._t = 0.0
        self._armed = True
        self._encoders.reset(self._state)
        self._imu.reset()
        return self._read(0.0, 0.0)

    @property
    def truth(self) -> TruthState:
        return truth_from_state(self._t, self._state, False)

    @property
    def battery_voltage(self) -> float:
        """What the board reads, V: the battery's initial voltage (no motors to sag it here)."""
        if self.params.battery is not None:
            return self.params.battery.initial_voltage
        return self.params.sim.battery_voltage

    @property
    def fallen(self) -> bool:
        """A unicycle never falls."""
        return False

    @property
    def armed(self) -> bool:
        return self._armed

    @property
    def t(self) -> float:
        return self._t

    def state(self) -> np.ndarray:
        """A copy of the 9-element state (same layout as the dynamic plant; pitch stays 0)."""
        return self._state.copy()

    def disarm(self) -> None:
        """Ignore commands from now on: the speeds decay to zero through the lag."""
        self._armed = False

    def limit(self, v_cmd: float, omega_cmd: float) -> tuple[float, float]:
        """Scale (v, ω) down together so that neither wheel exceeds :attr:`max_wheel_speed`."""
        half = 0.5 * self.params.body.wheel_base
        fastest = abs(v_cmd) + half * abs(omega_cmd)
        scale = min(1.0, self.max_wheel_speed / fastest) if fastest > 0.0 else 1.0
        return v_cmd * scale, omega_cmd * scale

    def step_velocity(self, v_cmd: float, omega_cmd: float, dt: float) -> Sensors:
        """Hold the commands (m/s, rad/s) for ``dt`` seconds, then sample the sensors."""
        if dt <= 0.0:
            raise ValueError(f"dt must be positive, got {dt}")
        if not (math.isfinite(v_cmd) and math.isfinite(omega_cmd)):
            raise ValueError(f"commands must be finite, got {v_cmd!r}, {omega_cmd!r}")
        target = self.limit(v_cmd, omega_cmd) if self._armed else (0.0, 0.0)
        n = max(1, math.ceil(dt / self._h - 1e-9))
        h = dt / n
        decay = math.exp(-h / self.time_constant)
        s = self._state
        half = 0.5 * self.params.body.wheel_base
        for _ in range(n):
            v0, w0 = s[V], s[YAW_RATE]
            s[V] = target[0] + (v0 - target[0]) * decay
            s[YAW_RATE] = target[1] + (w0 - target[1]) * decay
            v_mid, w_mid = 0.5 * (v0 + s[V]), 0.5 * (w0 + s[YAW_RATE])
            heading = s[YAW] + 0.5 * h * w_mid
            s[X] += h * v_mid * math.cos(heading)
            s[Y] += h * v_mid * math.sin(heading)
            s[YAW] += h * w_mid
            s[WHEEL_L] += h * (v_mid - half * w_mid) / self._radii[0]
            s[WHEEL_R] += h * (v_mid + half * w_mid) / self._radii[1]
        self._t += dt
        accel = (s[V] - v0) / h
        return self._read(accel, (s[YAW_RATE] - w0) / h)

    def _read(self, accel: float, yaw_accel: float) -> Sensors:
        dstate = np.zeros(N_STATES)
        dstate[V], dstate[YAW_RATE] = accel, yaw_accel
        enc_left, enc_right = self._encoders.read(self._state)
        imu = self._imu.read(self._state, dstate)
        return Sensors(self._t, enc_left, enc_right, *imu, battery_v=self.battery_voltage)
