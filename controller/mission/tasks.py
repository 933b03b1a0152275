"""The report's tasks 1, 2 and 4 in simulation, scored like the report (CONTRACT section 1).

- ``square`` (task 1): a 1 m square driven ``laps`` times by RTR on odometry feedback; scored by
  the mean of truth - odometry over the run (the report's Table 4) and at the end.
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

import math
from dataclasses import dataclass, field, replace

import numpy as np
import shapely

from balancebot.controller.control.gains import DEFAULT, GainProfile
from balancebot.controller.control.odometry import HeadingSource, OdometryParams, wrap_angle
from balancebot.controller.control.umbmark import UmbmarkCorrection, calibrate
from balancebot.controller.mission.experiments import Rig, nominal_odometry
from balancebot.controller.mission.gate_scoring import GateScorer
from balancebot.controller.mission.guard import GuardModes, MissionGuard, guarded_step
from balancebot.controller.params import RobotParams, default_robot
from balancebot.controller.tracking.pursuit import PurePursuitTracker, PursuitParams
from balancebot.controller.tracking.rtr import RtrParams, RtrTracker
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.scenario.model import CircleObstacle, PolygonObstacle, Scenario

TRACKERS: tuple[str, ...] = ("rtr", "pursuit")
HOLD_S = 1.0
"""Seconds the robot keeps balancing after the last waypoint (a fall then still counts)."""


def task_robot(diameter_mismatch: float = 0.005, turn_slip: float = 0.01) -> RobotParams:
    """The default robot with the odometry-spoiling imperfections named in the module doc."""
    robot = default_robot()
    sim = replace(robot.sim, diameter_mismatch=diameter_mismatch, turn_slip=turn_slip)
    return replace(robot, sim=sim)


@dataclass(frozen=True)
class TaskOptions:
    """What to drive with.

    plant: "dynamic" or "kinematic". tracker: "rtr" or "pursuit". heading: odometry heading
    source. seed: simulator seed. speed: cruise speed, m/s. timeout_s: give up after this
    (simulated seconds); None = a budget from the path length.
    """

    plant: str = "dynamic"
    tracker: str = "rtr"
    heading: HeadingSource = "gyrodometry"
    seed: int = 0
    speed: float = 0.6
    timeout_s: float | None = None
    profile: GainProfile = DEFAULT
    robot: RobotParams = field(default_factory=task_robot)


def make_tracker(
    options: TaskOptions,
    waypoints,
    start,
    final_heading: float | None = None,
    max_accel: float = 1.0,
):
    """An RTR or pursuit tracker over ``waypoints`` (the pursuit path starts at ``start``)."""
    if options.tracker == "rtr":
        params = RtrParams(
            max_speed=options.speed, final_heading=final_heading, max_accel=max_accel
        )
        return RtrTracker(waypoints, params, options.profile)
    if options.tracker == "pursuit":
        params = PursuitParams(
            desired_speed=options.speed, max_accel=max_accel, approach_decel=0.75 * max_accel
        )
        return PurePursuitTracker([start[:2], *waypoints], params)
    raise BalanceBotError.of(
        ErrorCode.INVALID_REQUEST,
        f"unknown tracker {options.tracker!r}: use one of {TRACKERS}",
        "tracker",
    )


@dataclass
class Drive:
    """The outcome of driving a tracker to the end: the rig (with its trace) and the time."""

    rig: Rig
    duration_s: float
    completed: bool

    @property
    def fell(self) -> bool:
        return self.rig.fallen


def _references(rig: Rig, tracker) -> tuple[float, float]:
    if isinstance(tracker, PurePursuitTracker):
        return tracker.step(rig.dt, rig.pose, rig.speed)
    return tracker.step(rig.dt, rig.pose)


def drive(rig: Rig, tracker, timeout_s: float, guard=None) -> Drive:
    """Step ``tracker`` on the odometry pose until done, fallen or timed out; then hold still.
    Every command goes through ``guard`` (a ``MissionGuard``, or None) to the cascade."""
    rig.start()
    began = rig.t
    while not tracker.done and not rig.fallen and rig.t - began < timeout_s:
        guarded_step(rig, guard, *_references(rig, tracker), manual=False)
    duration = rig.t - began
    completed = tracker.done and not rig.fallen
    for _ in range(round(HOLD_S / rig.dt)):
        if rig.fallen:
            break
        guarded_step(rig, guard, *_references(rig, tracker), manual=False)
    return Drive(rig, duration, completed)


def _rig(options: TaskOptions, start=(0.0, 0.0, 0.0), odometry=None) -> Rig:
    if odometry is None:
        odometry = nominal_odometry(options.robot, options.heading)
    return Rig(
        options.plant,
        options.profile,
        seed=options.seed,
        robot=options.robot,
        odometry=odometry,
        start_pose=start,
    )


def square_waypoints(side: float, laps: int, direction: str = "ccw") -> list[tuple[float, float]]:
    """The square's corners from the origin facing +x, ``laps`` times (cw turns right)."""
    s = side if direction == "ccw" else -side
    return [(side, 0.0), (side, s), (0.0, s), (0.0, 0.0)] * laps


@dataclass(frozen=True)
class SquareResult:
    laps: int
    fell: bool
    duration_s: float
    realtime_factor: float
    mean_diff: tuple[float, float, float]
    final_error: tuple[float, float, float]
    drive: Drive = field(repr=False, compare=False)

    def to_json(self) -> dict:
        keys = ("x", "y", "theta")
        return {
            "ok": True,
            "task": "square",
            "laps": self.laps,
            "fell": self.fell,
            "duration_s": self.duration_s,
            "realtime_factor": self.realtime_factor,
            "mean_diff": dict(zip(keys, self.mean_diff, strict=True)),
            "final_error": dict(zip(keys, self.final_error, strict=True)),
        }


def truth_minus_odometry(rig: Rig) -> np.ndarray:
    """Per-period (x, y, theta) of truth - odometry (theta wrapped)."""
    truth = rig.trace.array("truth")[:, :3]
    diff = truth - rig.trace.array("odometry")
    diff[:, 2] = [wrap_angle(a) for a in diff[:, 2]]
    return diff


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
    waypoints = square_waypoints(side, laps, direction)
    tracker = make_tracker(options, waypoints, (0.0, 0.0, 0.0), final_heading=0.0)
    timeout = options.timeout_s or laps * 4 * (side / options.speed + 6.0)
    result = drive(_rig(options, odometry=odometry), tracker, timeout)
    diff = truth_minus_odometry(result.rig)
    return SquareResult(
        laps=tracker.reached // 4,
        fell=result.fell,
        duration_s=result.duration_s,
        realtime_factor=result.rig.realtime_factor,
        mean_diff=tuple(float(v) for v in diff.mean(axis=0)),
        final_error=tuple(float(v) for v in diff[-1]),
        drive=result,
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
            "ok": True,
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
    tracker = make_tracker(options, [(length, 0.0)], (0.0, 0.0, 0.0), max_accel=2.0)
    timeout = options.timeout_s or 3.0 * length / options.speed + 5.0
    result = drive(_rig(options), tracker, timeout)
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


def post_disks(scenario: Scenario) -> np.ndarray:
    """(cx, cy, r) of every post and circle obstacle."""
    disks = [(*p, g.post_radius) for g in scenario.gates for p in (g.left, g.right)]
    disks += [(*o.center, o.radius) for o in scenario.obstacles if isinstance(o, CircleObstacle)]
    return np.asarray(disks, dtype=float).reshape(-1, 3)


def min_clearance(xy: np.ndarray, scenario: Scenario) -> float:
    """Least distance, m, from the footprint disk at any of ``xy`` to a post or an obstacle."""
    radius = scenario.robot.radius
    best = math.inf
    disks = post_disks(scenario)
    if len(disks):
        d = np.hypot(xy[:, None, 0] - disks[None, :, 0], xy[:, None, 1] - disks[None, :, 1])
        best = float(np.min(d - disks[None, :, 2]))
    points = shapely.points(xy)
    for ob in scenario.obstacles:
        if isinstance(ob, PolygonObstacle):
            best = min(best, float(np.min(shapely.distance(shapely.Polygon(ob.vertices), points))))
    return best - radius


def laps_completed(xy: np.ndarray, scenario: Scenario) -> int:
    """Laps of the true path: every gate crossed between its posts, in its direction, in order
    (scored as :class:`~balancebot.controller.mission.gate_scoring.GateScorer` scores them)."""
    if not scenario.gates:
        return 0
    scorer = GateScorer.for_scenario(scenario)
    for i, (x, y) in enumerate(xy):
        scorer.update(float(i), float(x), float(y))
    return scorer.laps


@dataclass(frozen=True)
class GatesResult:
    scenario: str
    planner: str
    laps_completed: int
    fell: bool
    min_clearance_m: float
    duration_s: float
    realtime_factor: float
    plan_length_m: float
    plan_margin_m: float
    drive: Drive = field(repr=False, compare=False)
    guard: dict | None = None
    """The guard's summary (gates scored from the pose, its interventions), if it ran."""

    def to_json(self) -> dict:
        return {
            "ok": True,
            "task": "gates",
            "scenario": self.scenario,
            "planner": self.planner,
            "laps_completed": self.laps_completed,
            "fell": self.fell,
            "min_clearance_m": self.min_clearance_m,
            "duration_s": self.duration_s,
            "realtime_factor": self.realtime_factor,
            "plan_length_m": self.plan_length_m,
            "plan_margin_m": self.plan_margin_m,
            "contact": self.min_clearance_m < 0.0,
            **(self.guard or {}),
        }


PLAN_MARGIN = 0.05
"""Metres of tracking margin: gates are planned for a footprint this much wider on each side.

Shortest paths run tangent to the inflated posts, so a tracker that deviates by a centimetre
would touch them; the plan keeps this margin and the score uses the true footprint. Narrow
gates lower it (``planner_service/clearance.py``)."""


def plan_gates(
    scenario: Scenario,
    planner: str = "astar",
    margin: float = PLAN_MARGIN,
    seed: int = 0,
    time_limit_s: float = 1.0,
):
    """Plan the mission in-process keeping ``margin`` metres of clearance where it fits.

    Returns ``(plan, margin_used)``: the planner lowers the margin to fit narrow gates and plans
    for the true footprint (margin 0) where the wider one cannot plan
    (``planner_service/clearance.py``).
    """
    # Imported here: only the gates task needs the planners.
    from balancebot.planner_service.api import PlanOptions
    from balancebot.planner_service.mission.planner import plan_mission

    options = PlanOptions(planner=planner, time_limit_s=time_limit_s, seed=seed, clearance_m=margin)
    plan = plan_mission(scenario, options)
    return plan, plan.extra.get("clearance_m", 0.0)


def run_gates(
    options: TaskOptions,
    scenario: Scenario,
    plan,
    plan_margin: float = 0.0,
    guard: GuardModes | None = None,
) -> GatesResult:
    """Task 4: drive ``plan`` (of ``scenario``, planned with ``plan_margin``) and score it,
    every command through the collision monitor unless ``guard`` turns it off for the plan."""
    start = (scenario.start.x, scenario.start.y, scenario.start.theta)
    waypoints = [(w.x, w.y) for w in plan.waypoints[1:]]
    tracker = make_tracker(options, waypoints, start)
    timeout = options.timeout_s or 30.0 + 4.0 * plan.length_m / options.speed
    mission_guard = MissionGuard(scenario, guard)
    rig = _rig(options, start)
    result = drive(rig, tracker, timeout + 3.0 * len(waypoints), mission_guard)
    xy = result.rig.trace.array("truth")[:, :2]
    return GatesResult(
        scenario=scenario.name,
        planner=plan.planner,
        laps_completed=laps_completed(np.vstack([start[:2], xy]), scenario),
        fell=result.fell,
        min_clearance_m=min_clearance(xy, scenario),
        duration_s=result.duration_s,
        realtime_factor=result.rig.realtime_factor,
        plan_length_m=plan.length_m,
        plan_margin_m=plan_margin,
        drive=result,
        guard=mission_guard.summary(rig.started_at, rig.dt),
    )


def run_umbmark(
    options: TaskOptions, side: float = 1.0, runs: int = 1, passes: int = 2
) -> list[UmbmarkCorrection]:
    """UMBmark on the simulated robot: CW/CCW single-lap squares on encoder odometry.

    Returns the passes of :func:`balancebot.controller.control.umbmark.calibrate`; the last one's
    ``params`` are the calibrated wheel diameters and base.
    """
    options = replace(options, heading="encoders")

    def square(params: OdometryParams, direction: str) -> tuple[float, float]:
        result = run_square(options, laps=1, side=side, direction=direction, odometry=params)
        return result.final_error[0], result.final_error[1]

    start = nominal_odometry(options.robot, "encoders")
    return calibrate(square, start, side=side, runs=runs, passes=passes)
