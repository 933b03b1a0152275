"""The report's tasks 1, 2 and 4 in simulation, scored like the report (docs/interface.md, "The
command line").

- ``square`` (task 1): a 1 m square driven ``laps`` times by RTR on odometry feedback; scored by
  the mean of truth - odometry over the run (the report's Table 4) and at the end; with
  ``TaskOptions.mocap``, of the pose fused with motion capture (``pose_score.py``).
- ``line`` (task 2): 11 m straight ahead and stop; scored by the time to stop at the end point
  (by odometry), the true distance covered and the largest true lateral deviation.
- ``gates`` (task 4): plan the scenario's whole mission in-process, drive it, count the laps
  the *true* trajectory completes (each gate crossed between its posts, in its direction, in
  order) and the minimum true clearance from the footprint disk to any post or obstacle.

The simulated robot for the tasks (:func:`task_robot`) has the imperfections that make
odometry drift as on the real robot: a 0.5 % wheel-diameter mismatch and wheels that over-read
turns by 1 % (scrub on the spot turns, the report's explanation of its Fig. 8).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace

import numpy as np

from balancebot.controller.control.effort_watch import trajectory_rate
from balancebot.controller.control.odometry import OdometryParams
from balancebot.controller.mission.fused_pose import FusedPose
from balancebot.controller.mission.guard import guarded_step
from balancebot.controller.mission.options import TaskOptions, make_tracker, nominal_odometry
from balancebot.controller.mission.path_metrics import min_clearance, post_disks
from balancebot.controller.mission.pose_score import PoseScore, pose_report
from balancebot.controller.sim.rig import SimRig
from balancebot.controller.tracking.pursuit import PurePursuitTracker
from balancebot.evaluation.umbmark import UmbmarkCorrection, calibrate

__all__ = ["min_clearance", "post_disks"]  # their home: path_metrics
LOG = logging.getLogger(__name__)
HOLD_S = 1.0
"""Seconds the robot keeps balancing after the last waypoint (a fall then still counts)."""


@dataclass
class Drive:
    """The outcome of driving a tracker to the end: the rig (with its trace) and the time."""

    rig: SimRig
    duration_s: float
    completed: bool

    @property
    def fell(self) -> bool:
        return self.rig.fallen


def _references(rig: SimRig, tracker) -> tuple[float, float, float]:
    """``v_ref, omega_ref`` and the pitch offset (the trajectory tracker's lean feed-forward)."""
    if isinstance(tracker, PurePursuitTracker):
        return (*tracker.step(rig.dt, rig.pose, rig.speed), 0.0)
    v, omega = tracker.step(rig.dt, rig.pose)
    return v, omega, getattr(tracker, "pitch_offset", 0.0)


def drive(
    rig: SimRig, tracker, timeout_s: float, guard=None, watch=None, world=None, effort=None
) -> Drive:
    """Step ``tracker`` on the odometry pose until done, fallen or timed out; then hold still.
    Every command goes through ``guard`` (a ``MissionGuard``, or None) to the cascade.
    ``watch`` (a ``BatteryWatch``) time-scales a trajectory tracker to the battery's limits,
    ``effort`` (an ``EffortWatch``) to the duty its balance loop has left;
    ``world`` (a ``WorldEvents``) applies a world's events to the simulated world."""
    rig.start()
    began = rig.t
    while not tracker.done and not rig.fallen and rig.t - began < timeout_s:
        if hasattr(tracker, "rate_cap"):
            tracker.rate_cap = trajectory_rate(rig.t - began, rig, watch, effort)
        if world is not None:
            world.update(rig, rig.t - began)
        v, omega, lean = _references(rig, tracker)
        ahead = tracker.ahead(rig.pose) if hasattr(tracker, "ahead") else None
        share = guarded_step(rig, guard, v, omega, manual=False, pitch_offset=lean, ahead=ahead)
        if hasattr(tracker, "guard_share"):
            tracker.guard_share = share
    duration = rig.t - began
    completed = tracker.done and not rig.fallen
    for _ in range(round(HOLD_S / rig.dt)):
        if rig.fallen:
            break
        v, omega, lean = _references(rig, tracker)
        ahead = tracker.ahead(rig.pose) if hasattr(tracker, "ahead") else None
        guarded_step(rig, guard, v, omega, manual=False, pitch_offset=lean, ahead=ahead)
    return Drive(rig, duration, completed)


def rest_voltage(robot) -> float:
    """What the robot reads from its battery at rest before a mission, V (the planner is asked
    for limits at this voltage)."""
    if robot.battery is None:
        return robot.sim.battery_voltage
    from balancebot.controller.sim.battery import Battery

    return Battery(robot.battery).voltage


def battery_speed_scale(robot) -> float:
    """The factor on a cruise speed chosen for the nominal robot at the battery the robot reads
    now: the time scale from the nominal's limits to the limits at this voltage (1 at or above
    the nominal; ``battery_watch.py`` does the same for a trajectory while it drives)."""
    from balancebot.model.limits import derive_limits

    return derive_limits().time_scale_to(derive_limits(voltage=rest_voltage(robot)))


def _at_battery(options: TaskOptions) -> TaskOptions:
    scale = battery_speed_scale(options.robot)
    if scale < 1.0:
        LOG.warning(
            "battery %.2f V: cruise speed %.2f m/s lowered to %.2f m/s",
            rest_voltage(options.robot),
            options.speed,
            options.speed * scale,
        )
    return replace(options, speed=options.speed * scale)


def task_rig(options: TaskOptions, start=(0.0, 0.0, 0.0), odometry=None) -> SimRig:
    if odometry is None:
        odometry = nominal_odometry(options.robot, options.heading)
    mocap = options.mocap
    return SimRig(
        options.plant,
        options.profile,
        seed=options.seed,
        robot=options.robot,
        odometry=odometry,
        start_pose=start,
        estimator=None if mocap is None else FusedPose.simulated(mocap, options.seed),
        controller=options.controller,
    )


def square_waypoints(side: float, laps: int, direction: str = "ccw") -> list[tuple[float, float]]:
    """The square's corners from the origin facing +x, ``laps`` times (cw turns right)."""
    s = side if direction == "ccw" else -side
    return [(side, 0.0), (side, s), (0.0, s), (0.0, 0.0)] * laps


@dataclass(frozen=True)
class SquareResult:
    laps: int
    laps_requested: int
    fell: bool
    duration_s: float
    realtime_factor: float
    mean_diff: tuple[float, float, float]
    final_error: tuple[float, float, float]
    drive: Drive = field(repr=False, compare=False)
    pose: dict = field(default_factory=dict, compare=False)

    def to_json(self) -> dict:
        return {
            "ok": self.laps >= self.laps_requested and not self.fell,
            "task": "square",
            "laps": self.laps,
            "laps_requested": self.laps_requested,
            "fell": self.fell,
            "duration_s": self.duration_s,
            "realtime_factor": self.realtime_factor,
            **self.pose,
        }


def run_square(
    options: TaskOptions,
    laps: int = 4,
    side: float = 1.0,
    direction: str = "ccw",
    odometry: OdometryParams | None = None,
) -> SquareResult:
    """Task 1: the square by RTR on odometry (the tracker option is honoured too).

    ``odometry`` replaces the nominal odometry parameters (UMBmark drives with candidates).
    """
    options = _at_battery(options)
    waypoints = square_waypoints(side, laps, direction)
    tracker = make_tracker(options, waypoints, (0.0, 0.0, 0.0), final_heading=0.0)
    timeout = options.timeout_s or laps * 4 * (side / options.speed + 6.0)
    result = drive(task_rig(options, odometry=odometry), tracker, timeout)
    score = PoseScore.of_trace(result.rig.trace)
    return SquareResult(
        laps=tracker.reached // 4,
        laps_requested=laps,
        fell=result.fell,
        duration_s=result.duration_s,
        realtime_factor=result.rig.realtime_factor,
        mean_diff=score.mean_diff,
        final_error=score.final_error,
        drive=result,
        pose=pose_report(result.rig),
    )


@dataclass(frozen=True)
class LineResult:
    distance_m: float
    duration_s: float
    lateral_error_m: float
    final_lateral_m: float
    fell: bool
    completed: bool
    realtime_factor: float
    drive: Drive = field(repr=False, compare=False)

    def to_json(self) -> dict:
        return {
            "ok": self.completed and not self.fell,
            "task": "line",
            "distance_m": self.distance_m,
            "duration_s": self.duration_s,
            "lateral_error_m": self.lateral_error_m,
            "final_lateral_m": self.final_lateral_m,
            "completed": self.completed,
            "fell": self.fell,
            "realtime_factor": self.realtime_factor,
        }


LINE_OPTIONS = {"tracker": "pursuit", "speed": 1.35}
"""Task 2 defaults: the drag race wants the tracker that does not stop at every metre."""


def run_line(options: TaskOptions, length: float = 11.0) -> LineResult:
    """Task 2: drive ``length`` metres straight ahead on odometry and stop."""
    options = _at_battery(options)
    tracker = make_tracker(options, [(length, 0.0)], (0.0, 0.0, 0.0), max_accel=2.0)
    timeout = options.timeout_s or 3.0 * length / options.speed + 5.0
    result = drive(task_rig(options), tracker, timeout)
    truth = result.rig.trace.array("truth")
    return LineResult(
        distance_m=float(truth[-1, 0]),
        duration_s=result.duration_s,
        lateral_error_m=float(np.max(np.abs(truth[:, 1]))),
        final_lateral_m=float(truth[-1, 1]),
        fell=result.fell,
        completed=result.completed,
        realtime_factor=result.rig.realtime_factor,
        drive=result,
    )


def run_umbmark(
    options: TaskOptions, side: float = 1.0, runs: int = 1, passes: int = 2
) -> list[UmbmarkCorrection]:
    """UMBmark on the simulated robot: CW/CCW single-lap squares on encoder odometry.

    Returns the passes of :func:`balancebot.evaluation.umbmark.calibrate`; the last one's
    ``params`` are the calibrated wheel diameters and base.
    """
    options = replace(options, heading="encoders")

    def square(params: OdometryParams, direction: str) -> tuple[float, float]:
        result = run_square(options, laps=1, side=side, direction=direction, odometry=params)
        return result.final_error[0], result.final_error[1]

    start = nominal_odometry(options.robot, "encoders")
    return calibrate(square, start, side=side, runs=runs, passes=passes)
