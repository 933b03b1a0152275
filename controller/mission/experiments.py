"""The closed-loop rig (plant + cascade + odometry) and the report's impulse experiments (Fig. 5-7).

Impulse experiment, exactly. The robot is calibrated (IMU offsets, duty 0) and balances at rest
for ``lead_s`` with all references 0; then, at t = 0:

- on the dynamic plant, a *push*: the plant's state gets an instantaneous kick of ``amplitude``
  in the loop's own variable (pitch: pitch rate, rad/s; velocity: forward speed, m/s; turn: yaw
  rate, rad/s), a true impulse of force or torque, while the references stay 0;
- on the kinematic plant (no body to push), a *set-point pulse*: the linear- or turning-velocity
  command is ``amplitude`` for ``width_s`` (there is no pitch loop there).

The response ``y`` is the true pitch, forward speed or yaw rate from the plant (the report's
Optitrack role), recorded for ``record_s`` from t = 0. With ``y_f`` the mean of its last 0.5 s:

- ``peak``: the extreme of ``y - y_f`` (signed, in the loop's unit: rad, m/s, rad/s);
- ``overshoot``: the largest swing of ``y - y_f`` past zero to the side opposite the peak,
  after the peak, as a fraction of ``|peak|`` (how far the loop overshoots equilibrium on its
  way back; the report's Fig. 6 "overshoot larger than the impulse" is > 1);
- ``settling_time_s``: from t = 0 to the last sample outside ``y_f +- 2 % |peak|`` (the whole
  record if it never settles);
- ``fell``: whether the robot fell (then overshoot and settling are infinite).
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
from balancebot.controller.params import RobotParams, default_robot
from balancebot.controller.sim.dynamic_plant import DynamicPlant
from balancebot.controller.sim.kinematic_plant import KinematicPlant
from balancebot.errors import BalanceBotError, ErrorCode

PLANTS: tuple[str, ...] = ("dynamic", "kinematic")
LOOPS: tuple[str, ...] = ("pitch", "velocity", "turn")
SETTLING_BAND = 0.02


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


class Rig:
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
            raise RuntimeError("Rig.start() first")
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
        self.odometry.update(s.enc_left, s.enc_right, s.gyro_yaw / math.cos(pitch), self.dt)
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


@dataclass(frozen=True)
class ImpulseSpec:
    """One impulse: a push (``width_s`` 0) or a set-point pulse, and the record to keep."""

    loop: str
    amplitude: float
    width_s: float
    record_s: float
    lead_s: float = 1.0

    @property
    def kind(self) -> str:
        return "push" if self.width_s == 0.0 else "pulse"


PUSHES: dict[str, ImpulseSpec] = {
    "pitch": ImpulseSpec("pitch", amplitude=2.0, width_s=0.0, record_s=2.0),
    "velocity": ImpulseSpec("velocity", amplitude=0.5, width_s=0.0, record_s=4.0),
    "turn": ImpulseSpec("turn", amplitude=3.0, width_s=0.0, record_s=1.5),
}
"""The dynamic plant's impulses (pitch rate rad/s, speed m/s, yaw rate rad/s)."""

PULSES: dict[str, ImpulseSpec] = {
    "velocity": ImpulseSpec("velocity", amplitude=0.5, width_s=0.2, record_s=2.0),
    "turn": ImpulseSpec("turn", amplitude=3.0, width_s=0.1, record_s=1.5),
}
"""The kinematic plant's set-point pulses (m/s, rad/s for ``width_s`` seconds)."""

_TRUTH_COLUMN = {"pitch": 3, "velocity": 4, "turn": 5}


def default_spec(loop: str, plant: str) -> ImpulseSpec:
    """The documented impulse of ``loop`` on ``plant``."""
    if loop not in LOOPS:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"unknown loop {loop!r}: use one of {LOOPS}", "loop"
        )
    if plant == "kinematic":
        if loop == "pitch":
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST,
                "the kinematic plant has no pitch: use --plant dynamic",
                "plant",
            )
        return PULSES[loop]
    return PUSHES[loop]


@dataclass(frozen=True)
class ImpulseResult:
    """Metrics and the recorded response of one impulse experiment."""

    loop: str
    plant: str
    spec: ImpulseSpec
    overshoot: float
    settling_time_s: float
    peak: float
    fell: bool
    t: tuple[float, ...]
    response: tuple[float, ...]
    reference: tuple[float, ...]

    def to_json(self) -> dict:
        return {
            "ok": not self.fell,
            "loop": self.loop,
            "overshoot": self.overshoot,
            "settling_time_s": self.settling_time_s,
            "peak": self.peak,
            "fell": self.fell,
            "plant": self.plant,
            "impulse": {
                "kind": self.spec.kind,
                "amplitude": self.spec.amplitude,
                "width_s": self.spec.width_s,
                "record_s": self.spec.record_s,
            },
        }


def impulse_metrics(t: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """(overshoot, settling_time_s, peak) of response ``y`` sampled at ``t`` (onset at 0)."""
    final = float(np.mean(y[t >= t[-1] - 0.5]))
    e = y - final
    i_peak = int(np.argmax(np.abs(e)))
    peak = float(e[i_peak])
    if peak == 0.0:
        return 0.0, 0.0, 0.0
    swing = float(np.max(-np.sign(peak) * e[i_peak:]))
    overshoot = max(0.0, swing) / abs(peak)
    outside = np.nonzero(np.abs(e) > SETTLING_BAND * abs(peak))[0]
    settling = float(t[outside[-1]]) if len(outside) else 0.0
    return overshoot, settling, peak


def _kick(rig: Rig, spec: ImpulseSpec) -> None:
    pushes = {
        "pitch": {"dpitch_rate": spec.amplitude},
        "velocity": {"dv": spec.amplitude},
        "turn": {"dyaw_rate": spec.amplitude},
    }
    rig.plant.push(**pushes[spec.loop])


def run_impulse(
    loop: str,
    plant: str = "dynamic",
    profile: GainProfile = DEFAULT,
    seed: int = 0,
    spec: ImpulseSpec | None = None,
    cascade: CascadeConfig | None = None,
    controller: str = "cascade",
) -> ImpulseResult:
    """Run one impulse experiment and measure it (see the module docstring)."""
    spec = spec if spec is not None else default_spec(loop, plant)
    rig = Rig(plant, profile, seed=seed, cascade=cascade, controller=controller)
    rig.start()
    for _ in range(round(spec.lead_s / rig.dt)):
        rig.step(0.0, 0.0)
    onset = rig.t
    if spec.kind == "push":
        _kick(rig, spec)
    ts, ys, refs = [], [], []
    column = _TRUTH_COLUMN[spec.loop]
    for k in range(round(spec.record_s / rig.dt)):
        pulse = spec.amplitude if k * rig.dt < spec.width_s - 1e-9 else 0.0
        refs.append(pulse)
        rig.step(pulse if spec.loop == "velocity" else 0.0, pulse if spec.loop == "turn" else 0.0)
        ts.append(rig.t - onset)
        ys.append(rig.trace.truth[-1][column])
        if rig.fallen:
            break
    fell = rig.fallen
    if fell:
        overshoot, settling, peak = math.inf, math.inf, float(np.max(np.abs(ys)))
    else:
        overshoot, settling, peak = impulse_metrics(np.asarray(ts), np.asarray(ys))
    return ImpulseResult(
        spec.loop, plant, spec, overshoot, settling, peak, fell, tuple(ts), tuple(ys), tuple(refs)
    )
