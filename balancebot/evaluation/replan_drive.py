"""A mission driven with replanning in one process: the controller's runner, guard and
:class:`~balancebot.controller.mission.replan.Replanner` on the dynamic simulator, each replan
planned by the planner's own ``plan_from_state`` (what ``balancebot serve`` runs), and a world's
events applied on the way (``controller/sim/world.py``).

The simulated clock keeps to the wall clock while a replan is out, as ``balancebot control``
does (``controller/node/loop.py``): an answer is swapped in once as much robot time has passed
as its planning took in wall time (:class:`LocalFetch`), so a replan costs the simulated robot
what it would cost a real one. The outcome is scored from the true pose
(:class:`~balancebot.controller.mission.report.MissionMetrics`), never from the plan's progress.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field

from balancebot.controller.mission.fused_pose import FusedPose
from balancebot.controller.mission.guard import MissionGuard
from balancebot.controller.mission.options import TaskOptions, task_robot
from balancebot.controller.mission.replan import Replanner
from balancebot.controller.mission.report import MissionMetrics
from balancebot.controller.mission.runner import MissionRunner, MissionState
from balancebot.controller.node.process import make_rig
from balancebot.controller.sim.mocap import MocapFaults
from balancebot.controller.sim.world import WorldEvents
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.evaluation.gates_task import PLAN_MARGIN
from balancebot.interface import plan_request as wire
from balancebot.interface.plan_check import decode_plan
from balancebot.planner_service.mission.planner import plan_mission
from balancebot.planner_service.service import intake
from balancebot.scenario.loader import load_scenario
from balancebot.scenario.world import World


class LocalFetch:
    """A replan answered in process by the planner's own ``plan_from_state``. It is ready once
    ``latency_s`` of robot time has passed since it was asked, or, with None, once as much
    robot time has passed as its planning took in wall time (the lockstep of a replan through
    the chain). The planning's wall time is appended to ``log`` if one is given; a fault of the
    planner's own is answered ``INTERNAL``, as the service answers it."""

    def __init__(
        self, rig, request: dict, log: list[float] | None = None, latency_s: float | None = None
    ) -> None:
        from balancebot.planner_service.mission.replan import plan_from_state

        began = time.perf_counter()
        self.plan, self.error = None, None
        try:
            decoded = wire.decode_request(json.dumps(request).encode())
            scenario, options = intake.resolve(decoded)
            self.plan = plan_from_state(scenario, options, **decoded.replan_args()).to_json()
        except BalanceBotError as exc:
            self.error = exc
        except Exception as exc:  # the service answers INTERNAL to its own faults, as here
            self.error = BalanceBotError.of(
                ErrorCode.INTERNAL, f"internal error: {type(exc).__name__}: {exc}", None
            )
        took = time.perf_counter() - began
        if log is not None:
            log.append(took)
        self.ready_at = rig.t + (took if latency_s is None else latency_s)
        self.rig = rig

    def poll(self, _now: float):
        if self.rig.t < self.ready_at - 1e-9:
            return None
        if self.error is not None:
            raise self.error
        return self.plan


@dataclass
class ReplanDrive:
    """What a drive left: the runner, its replanner, the true-path metrics and the events."""

    runner: MissionRunner
    replanner: Replanner
    metrics: MissionMetrics
    world: WorldEvents
    changes: list = field(default_factory=list)

    @property
    def mission_s(self) -> float | None:
        r = self.runner
        if r.state != MissionState.DONE or r.started_at is None:
            return None
        return r.finished_at - r.started_at

    def summary(self) -> dict:
        """The outcome as the controller's summary tells it (true path), with the replans."""
        scored = self.metrics.summary()
        laps = self.runner.guard.scorer.laps if self.runner.guard is not None else 0
        return {
            "state": str(self.runner.state),
            "laps_completed": scored["laps_completed"],
            "laps_scored": laps,
            "gates_passed": self.runner.guard.scorer.gates_passed,
            "contact": scored["contact"],
            "min_clearance_m": scored["min_clearance_m"],
            "mission_time_s": self.mission_s,
            "replan": self.replanner.policy.log.summary(),
            "events": list(self.world.applied),
        }


def drive_with_replans(
    scenario_name: str,
    world: World | None = None,
    *,
    mocap: bool = False,
    max_time_s: float = 90.0,
    hook=None,
) -> ReplanDrive:
    """Drive ``scenario_name``'s time plan on the dynamic simulator, replanning, with
    ``world``'s events; ``mocap``: the pose is fused with the simulated capture system (no
    dropouts). ``hook(rig, runner)`` is called before each period (a test's own disturbance)."""
    scenario = load_scenario(scenario_name)
    base = wire.build_request(scenario_name, objective="time", clearance_m=PLAN_MARGIN)
    plan = plan_mission(*intake.resolve(wire.decode_request(json.dumps(base).encode())))
    options = TaskOptions(plant="dynamic", tracker="trajectory", robot=task_robot())
    rig = make_rig("dynamic", scenario, options)  # as `balancebot control` makes it
    if mocap:
        rig.estimator = FusedPose.simulated(MocapFaults(dropout_every_s=0.0), seed=1)
    runner = MissionRunner(rig, options, guard=MissionGuard(scenario))
    decoded, trajectory = decode_plan(plan.to_json())
    runner.set_plan(list(decoded.waypoints), trajectory.rows())
    replanner = Replanner(
        runner,
        base,
        lambda req, _now: LocalFetch(rig, req),
        len(scenario.gates),
        scenario.laps,
        scenario=scenario,
    )
    metrics = MissionMetrics(scenario)

    def changed(now_world) -> None:  # the simulator's event reaches the controller at once
        metrics.world_changed(now_world)
        runner.guard.update_world(now_world)
        replanner.world_is(now_world, "the world changed (a simulator event)")

    events = WorldEvents(world, scenario, on_change=changed)
    runner.world = events
    rig.start()
    while not runner.finished and rig.t < max_time_s:
        if hook is not None:
            hook(rig, runner)
        replanner.step(rig.t)
        runner.step(rig.t)
        metrics.add(rig)
    return ReplanDrive(runner, replanner, metrics, events)
