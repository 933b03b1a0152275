"""The simulated rig: a plant (dynamic or kinematic) with the cascade and odometry, per period.

It implements :class:`balancebot.controller.rig.Rig`, as the robot's rig does
(:class:`balancebot.controller.robot.rig.RobotRig`); the mission runner drives either.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from balancebot.controller.control.cascade import CascadeConfig, ImuCalibration
from balancebot.controller.control.gains import DEFAULT, GainProfile
from balancebot.controller.control.lqr import make_controller
from balancebot.controller.control.odometry import Odometry, OdometryParams
from balancebot.controller.mission.options import nominal_odometry
from balancebot.controller.sim.dynamic_plant import DynamicPlant
from balancebot.controller.sim.kinematic_plant import KinematicPlant
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.model.params import RobotParams, default_robot

PLANTS: tuple[str, ...] = ("dynamic", "kinematic")


@dataclass
class Trace:
    """Per-period record of truth, odometry, references and duties (SI units)."""

    t: list[float] = field(default_factory=list)
    truth: list[tuple[float, ...]] = field(default_factory=list)
    """(x, y, theta, pitch, v, omega) per period."""
    odometry: list[tuple[float, float, float]] = field(default_factory=list)
    estimate: list[tuple[float, float, float]] = field(default_factory=list)
    """The pose the trackers steered by: the estimator's, else the odometry's."""
    reference: list[tuple[float, float]] = field(default_factory=list)
    duty: list[tuple[float, float]] = field(default_factory=list)

    def array(self, name: str) -> np.ndarray:
        return np.asarray(getattr(self, name), dtype=float)


class SimRig:
    """A plant with its controller and odometry, stepped one control period at a time.

    On the dynamic plant ``step(v_ref, omega_ref)`` goes through the balance controller
    (``controller``: ``cascade`` or ``lqr``, see ``control/lqr.py``); on the kinematic
    plant the references are the plant's velocity commands. ``realtime_factor`` is simulated
    time over the wall time spent in :meth:`step` (plant, cascade and odometry together).

    ``estimator`` (optional, e.g. :class:`~balancebot.controller.mission.fused_pose.FusedPose`)
    is told the odometry every period (``reset(pose, t)``, ``update(rig)``) and its ``pose``
    is then the rig's :attr:`pose`; the odometry alone stays in :attr:`odometry`.
    """

    def __init__(
        self,
        plant: str = "dynamic",
        profile: GainProfile = DEFAULT,
        seed: int = 0,
        robot: RobotParams | None = None,
        odometry: OdometryParams | None = None,
        cascade: CascadeConfig | None = None,
        start_pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
        record: bool = True,
        estimator=None,
        controller: str = "cascade",
    ):
        if plant not in PLANTS:
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST, f"unknown plant {plant!r}: use one of {PLANTS}", "plant"
            )
        self.kind = plant
        self.robot = robot if robot is not None else default_robot()
        self.config = cascade if cascade is not None else CascadeConfig()
        self.dt = self.config.dt
        odo_params = odometry if odometry is not None else nominal_odometry(self.robot)
        self.odometry = Odometry(odo_params, start_pose)
        self.start_pose = start_pose
        if plant == "dynamic":
            self.plant = DynamicPlant(self.robot, seed=seed, start_pose=start_pose)
        else:
            self.plant = KinematicPlant(self.robot, seed=seed, start_pose=start_pose)
        self.controller = make_controller(controller, profile, odo_params, self.config)
        self.trace = Trace() if record else None
        self.estimator = estimator
        self._wall = 0.0
        self._sensors = None
        self.started_at = 0.0

    @property
    def t(self) -> float:
        return self.plant.t

    @property
    def truth(self):
        return self.plant.truth

    @property
    def pose(self) -> tuple[float, float, float]:
        """The pose (x, y, theta) the trackers steer by: the estimator's, else the odometry's."""
        if self.estimator is not None:
            return self.estimator.pose
        return self.odometry.x, self.odometry.y, self.odometry.theta

    @property
    def speed(self) -> float | None:
        """The cascade's measured forward speed, m/s (None on the kinematic plant)."""
        return self.controller.v if self.kind == "dynamic" else None

    @property
    def battery_v(self) -> float:
        """The battery voltage the robot reads, V: the cascade's filtered value on the dynamic
        plant, the last sample's on the kinematic one (NaN before any)."""
        if self.kind == "dynamic":
            return self.controller.battery_v
        return math.nan if self._sensors is None else self._sensors.battery_v

    @property
    def fallen(self) -> bool:
        return self.plant.fallen or (self.kind == "dynamic" and not self.controller.active)

    @property
    def realtime_factor(self) -> float:
        simulated = self.plant.t - self.started_at
        return simulated / self._wall if self._wall > 0.0 else math.inf

    def start(self) -> None:
        """Reset the plant at the start pose and calibrate at rest (references zero).

        Returns once the IMU offsets and gyro biases are known; the odometry starts there.
        """
        self._sensors = self.plant.reset(self.start_pose)
        self.odometry.reset(self.start_pose)
        self.controller.reset()
        calibration = self.controller.calibration
        if self.kind == "kinematic":
            cfg = self.config
            calibration = ImuCalibration(cfg.calibration_samples, cfg.gyro_calibration_samples)
        while not calibration.gyro_done:
            s = self._sensors
            if self.kind == "dynamic" and not self.controller.active:
                # It fell (or was stopped) while calibrating: the calibration never completes.
                self.plant.disarm()
                break
            if self.kind == "dynamic":
                duty = self.controller.step(s)
                self._sensors = self.plant.step(duty.left, duty.right, self.dt)
            else:
                calibration.add(s.pitch_raw, s.gyro_pitch, s.gyro_yaw)
                self._sensors = self.plant.step_velocity(0.0, 0.0, self.dt)
        self.odometry.gyro_bias = calibration.gyro_yaw_bias
        self.odometry.update(self._sensors.enc_left, self._sensors.enc_right)
        self.started_at = self.plant.t
        if self.estimator is not None:
            self.estimator.reset(self.start_pose, self.plant.t)

    def step(self, v_ref: float, omega_ref: float, pitch_offset: float = 0.0) -> None:
        """One control period with these references (m/s, rad/s; pitch offset in rad)."""
        if self._sensors is None:
            raise RuntimeError("SimRig.start() first")
        began = time.perf_counter()
        if self.kind == "dynamic":
            duty = self.controller.step(self._sensors, v_ref, omega_ref, pitch_offset)
            if not self.controller.active:
                self.plant.disarm()
            s = self.plant.step(duty.left, duty.right, self.dt)
            duties = (duty.left, duty.right)
        else:
            s = self.plant.step_velocity(v_ref, omega_ref, self.dt)
            duties = (math.nan, math.nan)
        # The gyro turns with the body: a lean of pitch shows the heading rate as r cos(pitch).
        # (The lean is bounded so a fallen robot's reading stays finite.)
        pitch = min(abs(self.controller.pitch), 1.0) if self.kind == "dynamic" else 0.0
        # The encoders count the wheels against the body: its lean is added back (odometry.py).
        lean = self.controller.pitch if self.kind == "dynamic" else None
        yaw_rate = s.gyro_yaw / math.cos(pitch)
        self.odometry.update(s.enc_left, s.enc_right, yaw_rate, self.dt, pitch=lean)
        self._sensors = s
        if self.estimator is not None:
            self.estimator.update(self)
        self._wall += time.perf_counter() - began
        if self.trace is not None:
            tr = self.plant.truth
            self.trace.t.append(tr.t)
            self.trace.truth.append((tr.x, tr.y, tr.theta, tr.pitch, tr.v, tr.omega))
            odometry = self.odometry
            self.trace.odometry.append((odometry.x, odometry.y, odometry.theta))
            self.trace.estimate.append(self.pose)
            self.trace.reference.append((v_ref, omega_ref))
            self.trace.duty.append(duties)
