"""What a mission reports: its telemetry message and the running totals of its summary.

Pure (no Zenoh): :func:`telemetry_message` builds the ``NS/robot/telemetry`` payload of
docs/interface.md, "Zenoh" from a rig and its
:class:`~balancebot.controller.mission.runner.MissionRunner`;
:class:`MissionMetrics` accumulates the lengths, clearance, pitch and drift of the run.
"""

from __future__ import annotations

import math

from balancebot.controller.mission.gate_scoring import GateScorer
from balancebot.controller.mission.pose_score import odometry_pose, pose_fields
from balancebot.controller.mission.runner import MissionRunner


def telemetry_message(rig, runner: MissionRunner, metrics: MissionMetrics | None = None) -> dict:
    """The ``NS/robot/telemetry`` payload (docs/interface.md, "Zenoh") plus the mission's progress
    (and, given the run's ``metrics``, whether the footprint has touched anything: ``contact``).

    ``pitch``, ``v`` and ``omega`` are the controller's estimates; the kinematic plant has no
    cascade, so there they are its true speeds, and the duties are null. ``pose`` is the pose the
    controller steers by (``pose_source``: odometry, or fused with motion capture).
    """
    truth = rig.truth
    controller = rig.controller
    if rig.kind == "kinematic":
        pitch, v, omega, duty = 0.0, truth.v, truth.omega, (None, None)
    else:
        pitch, v, omega = controller.pitch, controller.v, controller.omega
        duty = (controller.duty.left, controller.duty.right)
    message = {
        "version": 1,
        "t": rig.t,
        **pose_fields(rig),
        "pose_true": None if truth is None else {"x": truth.x, "y": truth.y, "theta": truth.theta},
        "pitch": pitch,
        "v": v,
        "omega": omega,
        "duty_left": duty[0],
        "duty_right": duty[1],
        "state": str(runner.state),
        "controller": str(controller.state),
    }
    message.update(runner.progress())
    if metrics is not None:
        message["contact"] = metrics.contact
    return message


class MissionMetrics:
    """Running totals for the mission's summary, fed the rig after every period.

    Lengths, clearance and the lap count use the true path when the rig has one (the
    simulators), else the odometry path. Nothing grows with the run: the obstacle geometry is
    built once (``path_metrics.ClearanceField``), the clearance is brought up to date a batch
    of ``batch`` periods at a time (a query of only the geometry that could beat
    the least so far: about a millisecond with the loader's 1000 obstacles), laps are scored
    (:class:`GateScorer`) on a sample every ``sample_period_s`` of rig time as it comes, and
    only the last sample (t, odometry x, y, theta, true x, y, theta or NaN) is kept, for the
    drift.
    """

    def __init__(self, scenario, sample_period_s: float = 0.02, batch: int = 256):
        self.scenario = scenario
        self.sample_period_s = sample_period_s
        self.last_sample: tuple[float, ...] | None = None
        self.driven_length_m = 0.0
        self.max_abs_pitch = 0.0
        # shapely: the simulators' metrics (the robot keeps RobotMetrics, without it).
        from balancebot.controller.mission.path_metrics import ClearanceField

        self._clearance = ClearanceField(scenario)
        self._laps = GateScorer.for_scenario(scenario) if scenario.gates else None
        self._min_clearance = math.inf
        self._batch: list[tuple[float, float]] = []
        self._batch_size = batch
        self._last_xy: tuple[float, float] | None = None
        self._last_sample = -math.inf

    def add(self, rig) -> None:
        truth = rig.truth
        odom = odometry_pose(rig)
        xy = (truth.x, truth.y) if truth is not None else rig.pose[:2]
        pitch = truth.pitch if truth is not None else rig.controller.pitch
        self.max_abs_pitch = max(self.max_abs_pitch, abs(pitch))
        if self._last_xy is not None:
            self.driven_length_m += math.dist(self._last_xy, xy)
        self._last_xy = xy
        self._batch.append(xy)
        if len(self._batch) >= self._batch_size:
            self._flush()
        if rig.t - self._last_sample >= self.sample_period_s - 1e-9:
            self._last_sample = rig.t
            true = (truth.x, truth.y, truth.theta) if truth is not None else (math.nan,) * 3
            self.last_sample = (rig.t, *odom, *true)
            if self._laps is not None:  # on the true path, else the odometry's
                lap_xy = true[:2] if truth is not None else odom[:2]
                self._laps.update(rig.t, float(lap_xy[0]), float(lap_xy[1]))

    def world_changed(self, scenario) -> None:
        """From now on the true world is ``scenario`` (an obstacle appeared, a gate moved):
        the path so far is scored against the old one, the rest against this."""
        from balancebot.controller.mission.path_metrics import ClearanceField
        from balancebot.geometry.gates import make_gate

        self._flush()
        self.scenario = scenario
        self._clearance = ClearanceField(scenario)
        if self._laps is not None:  # a moved gate counts where it is now
            self._laps.move_gates([make_gate(g, scenario.robot.radius) for g in scenario.gates])

    def _flush(self) -> None:
        if self._batch:
            self._min_clearance = self._clearance.min_over(self._batch, self._min_clearance)
            self._batch.clear()

    @property
    def min_clearance_m(self) -> float:
        self._flush()
        return self._min_clearance

    @property
    def contact(self) -> bool:
        """Whether the footprint touched a post or an obstacle at any moment so far."""
        return self.min_clearance_m < 0.0

    def summary(self) -> dict:
        """Driven length, clearance, |pitch|, odometry drift and laps of the path so far."""
        last = self.last_sample
        has_truth = last is not None and math.isfinite(last[4]) and math.isfinite(last[5])
        drift = math.hypot(last[4] - last[1], last[5] - last[2]) if has_truth else None
        return {
            "laps_completed": 0 if self._laps is None else self._laps.laps,
            "driven_length_m": self.driven_length_m,
            "min_clearance_m": self.min_clearance_m,
            "contact": self.contact,
            "max_abs_pitch": self.max_abs_pitch,
            "odometry_drift_m": drift,
        }
