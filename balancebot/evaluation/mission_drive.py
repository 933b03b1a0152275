"""A gate mission driven as ``balancebot control`` drives it, in one process: the mission runner
with its guard, battery and effort watches, the replanner (``controller/mission/replan.py``)
asking the planner in this process, and a world's events applied on the way.

The replan's answer is the planner's own ``plan_from_state``, computed at once and handed to the
robot :data:`REPLAN_LATENCY_S` of robot time later (the service's replan p95 and a network hop,
docs/interface.md "bench service"), so that a run does not depend on how busy the machine is;
the compute time is recorded too (``replan_drive.py`` keeps the lockstep of the chain instead:
an answer costs the robot the wall time its planning took). A world's obstacle that appears or
gate that moves is told to the runner's guard and to the replanner (``Replanner.world_is``).
Unlike ``replan_drive.py`` the robot is any world's (``options.robot``) and the plan's limits
reach the battery and effort watches.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

from balancebot.controller.mission.options import TaskOptions
from balancebot.scenario.model import Scenario

REPLAN_LATENCY_S = 0.1
"""Robot seconds between a replan's request and its answer in this process, s."""
MAX_REFUSALS_KEPT = 5
"""Replan refusals a run keeps (their codes and messages), the first ones."""
SETTLE_BUDGET_S = 30.0
"""Robot seconds allowed beyond three times the plan's duration before the run is cut off."""


@dataclass
class MissionRun:
    """What a mission driven by :func:`drive_mission` left: outcome, times, replans."""

    fell: bool
    contact: bool
    laps_completed: int
    laps_requested: int
    mission_time_s: float
    planned_time_s: float | None
    min_clearance_m: float
    wrong_way: int
    at_goal: bool
    battery: dict | None
    effort: dict | None
    replan: dict
    events: list[dict] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return (
            self.laps_completed >= self.laps_requested
            and not self.fell
            and not self.contact
            and not self.wrong_way
        )


def plan_request(scenario: Scenario, battery_v: float, margin: float) -> dict:
    """The mission's plan request, as the controller sends it (a time plan at ``battery_v``)."""
    from balancebot.interface import plan_request as wire

    return wire.build_request(
        scenario.name, objective="time", clearance_m=margin, battery_v=battery_v
    )


def timed_plan(request: dict) -> dict:
    """``request`` planned in this process, as the service would answer it (its JSON)."""
    from balancebot.interface import plan_request as wire
    from balancebot.planner_service.mission.planner import plan_mission
    from balancebot.planner_service.service import intake

    decoded = wire.decode_request(json.dumps(request).encode())
    return plan_mission(*intake.resolve(decoded)).to_json()


def drive_mission(
    options: TaskOptions, scenario: Scenario, request: dict, plan: dict | None = None
) -> MissionRun:
    """Drive ``plan`` (default: ``request`` planned here) on ``options``' simulated robot,
    replanning as the controller does; ``options.world``'s events are applied and told
    (module doc)."""
    from balancebot.controller.mission.guard import MissionGuard
    from balancebot.controller.mission.replan import Replanner
    from balancebot.controller.mission.report import MissionMetrics
    from balancebot.controller.mission.runner import MissionRunner, MissionState
    from balancebot.controller.node.process import make_rig
    from balancebot.controller.sim.world import WorldEvents
    from balancebot.interface.plan_check import decode_plan

    plan = plan if plan is not None else timed_plan(request)
    from balancebot.evaluation.replan_drive import LocalFetch
    from balancebot.model.limits import derive_limits

    rig = make_rig(options.plant, scenario, options)
    # The controller's own limits are its nominal model's: a world's true robot is the
    # simulator's secret (its replans would be refused against weaker true motors).
    runner = MissionRunner(rig, options, guard=MissionGuard(scenario), limits=derive_limits())
    decoded, trajectory = decode_plan(plan)
    runner.set_plan(list(decoded.waypoints), trajectory.rows(), trajectory.limits)
    compute: list[float] = []
    refusals: list[str] = []

    def say(message: str) -> None:  # the replanner's words: the refusals are kept
        if "refused" in message and len(refusals) < MAX_REFUSALS_KEPT:
            refusals.append(replanner.last_error or message)

    replanner = Replanner(
        runner,
        request,
        lambda req, _now: LocalFetch(rig, req, compute, REPLAN_LATENCY_S),
        len(scenario.gates),
        scenario.laps,
        say=say,
        scenario=scenario,
    )
    metrics = MissionMetrics(scenario)

    def changed(world: Scenario) -> None:  # the simulator's event reaches the controller
        metrics.world_changed(world)
        runner.guard.update_world(world)
        replanner.world_is(world, "the world changed (a simulator event)")

    runner.world = WorldEvents(options.world, scenario, on_change=changed)
    budget = SETTLE_BUDGET_S + 3.0 * trajectory.duration_s
    rig.start()
    while not runner.finished and rig.t - rig.started_at < budget:
        replanner.step(rig.t)
        runner.step(rig.t)
        metrics.add(rig)
    scored = metrics.summary()
    done = runner.state == MissionState.DONE and runner.started_at is not None
    end = runner.finished_at if done else rig.t
    log = replanner.policy.log.summary()
    guard = runner.guard.summary(runner.started_at, rig.dt)
    return MissionRun(
        fell=rig.fallen,
        contact=bool(scored["contact"]),
        laps_completed=int(scored["laps_completed"]),
        laps_requested=scenario.laps,
        mission_time_s=float(end - (runner.started_at or rig.started_at)),
        planned_time_s=float(trajectory.duration_s),
        min_clearance_m=float(scored["min_clearance_m"]),
        wrong_way=int(guard.get("wrong_way", 0)),
        at_goal=runner.at_goal,
        battery=None if runner.battery_watch is None else runner.battery_watch.summary(),
        effort=None if runner.effort_watch is None else runner.effort_watch.summary(),
        replan={**log, "replan_compute_s": compute, "replan_refusals": refusals},
        events=list(runner.world.applied),
    )
