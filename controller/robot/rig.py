"""The real robot as a rig: :class:`~balancebot.controller.robot.plant.RobotPlant` with the cascade
and the odometry, stepped like the simulators'
:class:`~balancebot.controller.sim.rig.SimRig`.

Differences from the simulated rig, all from the hardware:

- ``step`` blocks on the IMU's DMP, which paces the 100 Hz loop (no sleeping on top of it);
- the plant starts disarmed and arms itself on rc_balance's gesture (lay it down, hold it
  upright). While it is disarmed the duties are zero and the cascade is not stepped; each time
  it arms, the cascade is reset, so the IMU calibration averages upright samples, and the
  odometry restarts at the start pose (the operator put the robot there). ``ready`` is True once
  the cascade is armed and its gyro biases are known: then the mission may drive;
- ``truth`` is None: there is no ground truth on the robot;
- ``estimator`` (optional, e.g. :class:`~balancebot.controller.mission.fused_pose.FusedPose`):
  restarted with the odometry and told it every period; its ``pose`` is then the rig's.
"""

from __future__ import annotations

import math
import time

from balancebot.controller.control.cascade import ZERO_DUTY, CascadeConfig, ControllerState
from balancebot.controller.control.gains import DEFAULT, GainProfile
from balancebot.controller.control.lqr import make_controller
from balancebot.controller.control.odometry import Odometry, OdometryParams


class RobotRig:
    """The balance controller (``cascade`` or ``lqr``) and odometry on a :class:`RobotPlant`
    (or anything with its interface)."""

    kind = "robot"
    truth = None

    def __init__(
        self,
        plant,
        odometry: OdometryParams,
        profile: GainProfile = DEFAULT,
        cascade: CascadeConfig | None = None,
        start_pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
        estimator=None,
        controller: str = "cascade",
    ):
        self.plant = plant
        self.estimator = estimator
        self.config = cascade if cascade is not None else CascadeConfig()
        self.dt = self.config.dt
        self.start_pose = start_pose
        self.controller = make_controller(controller, profile, odometry, self.config)
        self.odometry = Odometry(odometry, start_pose)
        self._sensors = None
        self._was_armed = False
        self._bias_set = False
        self._began = time.monotonic()

    @property
    def t(self) -> float:
        return self.plant.t

    @property
    def pose(self) -> tuple[float, float, float]:
        if self.estimator is not None:
            return self.estimator.pose
        return self.odometry.x, self.odometry.y, self.odometry.theta

    @property
    def armed(self) -> bool:
        return self.plant.armed

    @property
    def ready(self) -> bool:
        """Balancing with a complete calibration: the mission may start driving."""
        return (
            self.plant.armed
            and self.controller.state == ControllerState.ARMED
            and self.controller.calibration.gyro_done
        )

    @property
    def battery_v(self) -> float:
        """The battery voltage the cascade reads (low-passed), V; NaN before any reading."""
        return self.controller.battery_v

    @property
    def fallen(self) -> bool:
        return self.plant.fallen or self.controller.state == ControllerState.FALLEN

    @property
    def realtime_factor(self) -> float:
        """Robot time over wall time: 1 when the DMP keeps its pace."""
        wall = time.monotonic() - self._began
        return self.plant.t / wall if wall > 0.0 else math.inf

    def start(self) -> None:
        """Reset the plant (disarmed, encoders zeroed) and take its first sample."""
        self._sensors = self.plant.reset()
        self.controller.reset()
        self._restart_pose()
        self._was_armed = False
        self._began = time.monotonic()

    def step(self, v_ref: float, omega_ref: float, pitch_offset: float = 0.0) -> None:
        """One DMP period with these references (m/s, rad/s; the lean feed-forward in rad)."""
        if self._sensors is None:
            raise RuntimeError("RobotRig.start() first")
        armed = self.plant.armed
        if armed and not self._was_armed:
            self.controller.reset()
            self._restart_pose()
            self._bias_set = False
        self._was_armed = armed
        duty = ZERO_DUTY
        if armed:
            duty = self.controller.step(self._sensors, v_ref, omega_ref, pitch_offset)
            if not self.controller.active:
                self.plant.disarm(self.controller.reason or "controller stopped")
        s = self.plant.step(duty.left, duty.right, self.dt)
        if self.controller.calibration.gyro_done and not self._bias_set:
            self.odometry.gyro_bias = self.controller.calibration.gyro_yaw_bias
            self._bias_set = True
        # The gyro turns with the body: a lean of pitch shows the heading rate as r cos(pitch);
        # the encoders count the wheels against the body, so its lean is added back.
        pitch = self.controller.pitch
        yaw_rate = s.gyro_yaw / math.cos(pitch)
        self.odometry.update(s.enc_left, s.enc_right, yaw_rate, self.dt, pitch=pitch)
        self._sensors = s
        if self.estimator is not None:
            self.estimator.update(self)

    def _restart_pose(self) -> None:
        self.odometry.reset(self.start_pose)
        if self.estimator is not None:
            self.estimator.reset(self.start_pose, self.plant.t)
