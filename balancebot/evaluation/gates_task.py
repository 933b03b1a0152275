"""Task 4 in simulation: plan the gates in-process, drive them, score the true path.

The laps the *true* trajectory completes are counted gate by gate (each crossed between its
posts, in its direction, in order), with the minimum true clearance from the footprint disk to
any post or obstacle.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from balancebot.controller.mission.gate_scoring import GateScorer
from balancebot.controller.mission.guard import GuardModes, MissionGuard
from balancebot.controller.mission.pose_score import pose_report
from balancebot.evaluation.tasks import (
    Drive,
    TaskOptions,
    drive,
    make_tracker,
    min_clearance,
    rest_voltage,
    task_rig,
)
from balancebot.scenario.model import Scenario


def true_path_score(xy: np.ndarray, scenario: Scenario) -> tuple[int, int]:
    """``(laps, wrong-way passes)`` of the true path: a lap is every gate crossed between its
    posts, in its direction, in order; a wrong-way pass any crossing against a gate's direction
    between its posts (scored as
    :class:`~balancebot.controller.mission.gate_scoring.GateScorer` scores them)."""
    if not scenario.gates:
        return 0, 0
    scorer = GateScorer.for_scenario(scenario)
    for i, (x, y) in enumerate(xy):
        scorer.update(float(i), float(x), float(y))
    return scorer.laps, scorer.wrong_way


def laps_completed(xy: np.ndarray, scenario: Scenario) -> int:
    """Laps of the true path (:func:`true_path_score`)."""
    return true_path_score(xy, scenario)[0]


@dataclass(frozen=True)
class GatesResult:
    """Task 4's score. ``mission_time_s``: from the start until the tracker has stopped at the
    goal (its ``duration_s`` too); ``planned_time_s``: the plan's trajectory duration (None
    without one); ``contact``: the true footprint touched a post or an obstacle at some moment.
    A mission succeeds when every lap is done with neither a fall, a contact nor a wrong-way
    pass (``true_wrong_way`` on the true path, the guard's ``wrong_way`` from the pose)."""

    scenario: str
    planner: str
    objective: str
    tracker: str
    laps_requested: int
    laps_completed: int
    fell: bool
    min_clearance_m: float
    duration_s: float
    planned_time_s: float | None
    realtime_factor: float
    plan_length_m: float
    plan_margin_m: float
    drive: Drive = field(repr=False, compare=False)
    guard: dict | None = None
    """The guard's summary (gates scored from the pose, its interventions), if it ran."""
    pose: dict = field(default_factory=dict, compare=False)
    """The pose score (``pose_score.pose_report``): mean_diff of the pose steered by, ..."""
    battery: dict | None = None
    """The battery watch's summary (``battery_watch.BatteryWatch.summary``)."""
    effort: dict | None = None
    """The effort watch's summary (``effort_watch.EffortWatch.summary``)."""
    events: tuple[dict, ...] = ()
    """The world's events as they were applied (``controller/sim/world.py``)."""
    true_wrong_way: int = 0
    """Passes of the true path against a gate's direction between its posts."""

    @property
    def contact(self) -> bool:
        return self.min_clearance_m < 0.0

    @property
    def ok(self) -> bool:
        laps_done = self.laps_completed >= self.laps_requested
        return laps_done and not self.fell and not self.contact and not self.wrong_way

    @property
    def wrong_way(self) -> int:
        """Wrong-way passes: the true path's or the pose's, whichever saw more."""
        return max(self.true_wrong_way, int((self.guard or {}).get("wrong_way", 0)))

    def to_json(self) -> dict:
        return {
            "ok": self.ok,
            "task": "gates",
            "scenario": self.scenario,
            "planner": self.planner,
            "objective": self.objective,
            "tracker": self.tracker,
            "laps_requested": self.laps_requested,
            "laps_completed": self.laps_completed,
            "fell": self.fell,
            "contact": self.contact,
            "min_clearance_m": self.min_clearance_m,
            "duration_s": self.duration_s,
            "mission_time_s": self.duration_s,
            "planned_time_s": self.planned_time_s,
            "realtime_factor": self.realtime_factor,
            "plan_length_m": self.plan_length_m,
            "plan_margin_m": self.plan_margin_m,
            "battery": self.battery,
            "effort": self.effort,
            "events": list(self.events),
            **(self.guard or {}),
            "wrong_way": self.wrong_way,
            **self.pose,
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
    objective: str = "time",
    battery_v: float | None = None,
):
    """Plan the mission in-process keeping ``margin`` metres of clearance where it fits.

    Returns ``(plan, margin_used)``: the planner lowers the margin to fit narrow gates and plans
    for the true footprint (margin 0) where the wider one cannot plan
    (``planner_service/clearance.py``). ``battery_v``: the voltage the robot reads, which the
    trajectory's limits are derived for (None: the nominal).
    """
    # Imported here: only the gates task needs the planners.
    from balancebot.interface.plan import PlanOptions
    from balancebot.planner_service.mission.planner import plan_mission

    options = PlanOptions(
        planner=planner,
        time_limit_s=time_limit_s,
        seed=seed,
        clearance_m=margin,
        objective=objective,
        battery_v=battery_v,
    )
    plan = plan_mission(scenario, options)
    return plan, plan.extra.get("clearance_m", 0.0)


def trajectory_rows(plan) -> np.ndarray | None:
    """The plan's trajectory as rows t, x, y, theta, v, omega (None without one)."""
    from balancebot.interface.trajectory import from_wire

    wire = plan.extra.get("trajectory")
    return None if wire is None else from_wire(wire).rows()


def plan_voltage(options: TaskOptions) -> float:
    """The voltage the simulated robot asks its plan for: what it reads at rest before it
    plans, at most the nominal (``battery_watch.planning_voltage``), V."""
    from balancebot.controller.control.battery_watch import planning_voltage

    return planning_voltage(rest_voltage(options.robot))


def plan_limits(plan):
    """The drive limits ``plan``'s trajectory was timed for (None without a trajectory)."""
    from balancebot.interface.trajectory import from_wire

    wire = plan.extra.get("trajectory")
    return None if wire is None else from_wire(wire).limits


def run_gates(
    options: TaskOptions,
    scenario: Scenario,
    plan,
    plan_margin: float = 0.0,
    guard: GuardModes | None = None,
) -> GatesResult:
    """Task 4: drive ``plan`` (of ``scenario``, planned with ``plan_margin``) and score it,
    every command through the collision monitor unless ``guard`` turns it off for the plan.
    The trajectory is time-scaled when the battery no longer allows its limits
    (``battery_watch.py``), and ``options.world``'s events are applied on the way."""
    from balancebot.controller.control.battery_watch import BatteryWatch
    from balancebot.controller.control.effort_watch import EffortWatch
    from balancebot.controller.sim.world import WorldEvents

    start = (scenario.start.x, scenario.start.y, scenario.start.theta)
    waypoints = [(w.x, w.y) for w in plan.waypoints[1:]]
    tracker = make_tracker(options, waypoints, start, trajectory=trajectory_rows(plan))
    timeout = options.timeout_s or 30.0 + 4.0 * plan.length_m / options.speed
    mission_guard = MissionGuard(scenario, guard)
    rig = task_rig(options, start)
    limits = plan_limits(plan)
    watch = None if limits is None else BatteryWatch(limits)
    effort = None if limits is None or options.plant != "dynamic" else EffortWatch()
    world = WorldEvents(options.world, scenario)
    budget = timeout + 3.0 * len(waypoints)
    result = drive(rig, tracker, budget, mission_guard, watch=watch, world=world, effort=effort)
    t = np.asarray(result.rig.trace.t) - rig.started_at
    xy = result.rig.trace.array("truth")[:, :2]
    laps, wrong_way = true_path_score(np.vstack([start[:2], xy]), scenario)
    traj = plan.extra.get("trajectory")
    return GatesResult(
        scenario=scenario.name,
        planner=plan.planner,
        objective=plan.extra.get("objective", "length"),
        tracker=options.tracker,
        laps_requested=scenario.laps,
        planned_time_s=None if traj is None else traj["duration_s"],
        laps_completed=laps,
        fell=result.fell,
        min_clearance_m=clearance_in_changing_world(t, xy, scenario, world.changes),
        duration_s=result.duration_s,
        realtime_factor=result.rig.realtime_factor,
        plan_length_m=plan.length_m,
        plan_margin_m=plan_margin,
        drive=result,
        guard=mission_guard.summary(rig.started_at, rig.dt),
        pose=pose_report(result.rig),
        battery=None if watch is None else watch.summary(),
        effort=None if effort is None else effort.summary(),
        events=tuple(world.applied),
        true_wrong_way=wrong_way,
    )


def clearance_in_changing_world(
    t: np.ndarray, xy: np.ndarray, scenario: Scenario, changes
) -> float:
    """Least clearance of the path ``xy`` (at mission times ``t``) to the world as it was at each
    moment: ``scenario`` until the first of ``changes`` (time, world), and so on."""
    if len(xy) == 0 or not changes:
        return min_clearance(xy, scenario)
    worlds = [(-np.inf, scenario), *changes]
    least = np.inf
    for k, (t0, world) in enumerate(worlds):
        t1 = worlds[k + 1][0] if k + 1 < len(worlds) else np.inf
        part = xy[(t >= t0) & (t < t1)]
        if len(part):
            least = min(least, min_clearance(part, world))
    return float(least)
