"""A stand-in Robotics Cape: rcpy's modules as :class:`RobotPlant` uses them, on a linear model.

``balancebot bench control`` times what the robot runs each period with the real
:class:`~balancebot.controller.robot.plant.RobotPlant` (its sensor conversion, its safety
rules) on this cape instead of rcpy, so it runs anywhere the robot's install does (no numba,
no hardware) and never drives real motors. The robot behind it is the simulator's
linearisation at upright rest (``sim.linear.linearize_analytic``), discretised with a
zero-order hold at the DMP period, so the cascade balances it and the tracker drives it as on
the simulators, closed loop. While the motors free-spin (before arming) the body is held
upright at rest, as the operator holds the robot for the arming gesture.

The model is stepped inside ``IMU.read()``, where the real cape blocks for the next DMP
sample: the plant counts that call's wall time as waiting, and the cape counts its CPU time in
:attr:`StandInCape.model_cpu_s`, so a benchmark never times the model as the robot's work.
``realtime=True`` also sleeps there until the next DMP period, as the DMP does.
"""

from __future__ import annotations

import math
import time
from types import SimpleNamespace

import numpy as np

from balancebot.controller.robot.params import RobotPlantParams
from balancebot.controller.sim.linear import (
    N_STATES,
    PITCH,
    PITCH_RATE,
    WHEEL_L,
    WHEEL_R,
    YAW,
    YAW_RATE,
    linearize_analytic,
)
from balancebot.model.params import GRAVITY, RobotParams

RUNNING, PAUSED, EXITING = 1, 2, 3
COUNTS_PER_RADIAN = 48 * 20.4 / (2.0 * math.pi)


def zero_order_hold(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Ad, Bd) of x' = A x + B u held constant over ``dt``: exp([[A, B], [0, 0]] dt) by
    scaling and squaring of its Taylor series (numpy only; no SciPy on the robot)."""
    n, m = a.shape[0], b.shape[1]
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = a * dt, b * dt
    squarings = max(0, math.ceil(math.log2(max(np.abs(block).sum(axis=1).max(), 1e-12))) + 1)
    scaled = block / 2.0**squarings
    term, total = np.eye(n + m), np.eye(n + m)
    for k in range(1, 18):
        term = term @ scaled / k
        total = total + term
    for _ in range(squarings):
        total = total @ total
    return total[:n, :n], total[:n, n:]


class _Channel:
    """One motor channel (duty or free spin) and the encoder of the same number."""

    def __init__(self) -> None:
        self.duty = 0.0
        self.driving = False
        self.count_offset = 0

    def set(self, duty: float) -> None:
        self.duty = max(-1.0, min(1.0, float(duty)))
        self.driving = True

    def free_spin(self) -> None:
        self.duty, self.driving = 0.0, False


class StandInCape:
    """The cape's motors, encoders and DMP on the linear robot; :meth:`modules` is what
    ``RobotPlant(rcpy=...)`` takes."""

    def __init__(
        self,
        robot: RobotParams,
        plant: RobotPlantParams | None = None,
        *,
        realtime: bool = False,
    ) -> None:
        self.robot = robot
        self.plant = plant if plant is not None else RobotPlantParams()
        self.realtime = realtime
        self.dt = self.plant.dt
        self.ad, self.bd = zero_order_hold(*linearize_analytic(robot), self.dt)
        self.state = np.zeros(N_STATES)
        self.channels = {ch: _Channel() for ch in (1, 2, 3, 4)}
        self.rcpy_state = PAUSED
        self.samples = 0
        self.model_cpu_s = 0.0
        """CPU seconds spent in :meth:`read` (the model and the sample), not the robot's work."""
        self._next_tick: float | None = None

    def modules(self) -> dict[str, SimpleNamespace]:
        """rcpy's ``""``, ``".motor"``, ``".encoder"`` and ``".mpu9250"`` on this cape."""
        ch = self.channels
        cape = self

        class _Encoder:
            def __init__(self, channel: int) -> None:
                self.channel = channel

            def get(self) -> int:
                return cape.encoder_count(self.channel)

            def reset(self) -> None:
                cape.channels[self.channel].count_offset -= cape.encoder_count(self.channel)

        return {
            "": SimpleNamespace(
                RUNNING=RUNNING,
                PAUSED=PAUSED,
                EXITING=EXITING,
                get_state=lambda: self.rcpy_state,
                set_state=self._set_state,
            ),
            ".motor": SimpleNamespace(error=RuntimeError, **{f"motor{n}": ch[n] for n in ch}),
            ".encoder": SimpleNamespace(**{f"encoder{n}": _Encoder(n) for n in ch}),
            ".mpu9250": SimpleNamespace(IMU=lambda **_: SimpleNamespace(read=self.read)),
        }

    def _set_state(self, state: int) -> None:
        self.rcpy_state = state

    def _side_duty(self, motor: int, sign: int) -> float:
        channel = self.channels[motor]
        return sign * channel.duty if channel.driving else 0.0

    def wheel_rel(self, side: int) -> float:
        """Wheel angle relative to the body, rad (+ forward), of side 0 (left) or 1 (right)."""
        return float(self.state[(WHEEL_L, WHEEL_R)[side]] - self.state[PITCH])

    def encoder_count(self, channel: int) -> int:
        w = self.plant.wiring
        sides = {
            w.left_encoder: (0, w.left_encoder_sign),
            w.right_encoder: (1, w.right_encoder_sign),
        }
        if channel not in sides:
            return self.channels[channel].count_offset
        side, sign = sides[channel]
        counts = math.floor(self.wheel_rel(side) * COUNTS_PER_RADIAN + 0.5)
        return sign * counts + self.channels[channel].count_offset

    def _advance(self) -> None:
        w = self.plant.wiring
        left = self._side_duty(w.left_motor, w.left_motor_sign)
        right = self._side_duty(w.right_motor, w.right_motor_sign)
        if not (self.channels[w.left_motor].driving or self.channels[w.right_motor].driving):
            return  # free spin: held upright at rest for the arming gesture
        volts = np.array([left, right]) * self.robot.sim.battery_voltage
        self.state = self.ad @ self.state + self.bd @ volts

    def _wait_for_tick(self) -> None:
        now = time.monotonic()
        if self._next_tick is None or now - self._next_tick > self.dt:
            self._next_tick = now
        self._next_tick += self.dt
        delay = self._next_tick - time.monotonic()
        if delay > 0.0:
            time.sleep(delay)

    def read(self) -> dict:
        """The next DMP sample (``IMU.read()``): the model steps one period first."""
        began = time.thread_time()
        try:
            return self._read()
        finally:
            self.model_cpu_s += time.thread_time() - began

    def _read(self) -> dict:
        if self.realtime:
            self._wait_for_tick()
        if self.samples:
            self._advance()
        self.samples += 1
        x, imu = self.state, self.plant.imu
        pitch, yaw = float(x[PITCH]), float(x[YAW])
        body_gyro = (0.0, math.degrees(float(x[PITCH_RATE])), math.degrees(float(x[YAW_RATE])))
        body_accel = (-GRAVITY * math.sin(pitch), 0.0, GRAVITY * math.cos(pitch))
        tb = math.remainder(imu.upright_pitch + imu.pitch_sign * pitch, 2.0 * math.pi)
        return {
            "accel": _to_board(body_accel, imu.body_axes, imu.body_signs),
            "gyro": _to_board(body_gyro, imu.body_axes, imu.body_signs),
            "quat": (1.0, 0.0, 0.0, 0.0),
            "tb": (tb, 0.0, yaw),
        }


def _to_board(body, axes, signs) -> tuple[float, float, float]:
    """The inverse of ``ImuMounting.to_body``: body-axis values on the board's axes."""
    board = [0.0, 0.0, 0.0]
    for value, axis, sign in zip(body, axes, signs, strict=True):
        board[axis] = sign * value
    return board[0], board[1], board[2]
