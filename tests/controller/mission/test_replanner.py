"""The runner replans when the robot is displaced (controller/mission/replan.Replanner), in
process: the replan is planned by the planner's own ``plan_from_state`` and swapped in after
its planning time has passed in simulated time, as a service's answer would be."""

from __future__ import annotations

import json

import numpy as np
import pytest

from balancebot.controller.mission.fused_pose import FusedPose
from balancebot.controller.mission.guard import MissionGuard
from balancebot.controller.mission.options import TaskOptions, task_robot
from balancebot.controller.mission.replan import Replanner
from balancebot.controller.mission.report import MissionMetrics
from balancebot.controller.mission.runner import (
    MissionRunner,
    MissionState,
)
from balancebot.controller.node.process import make_rig
from balancebot.controller.sim.dynamics import X, Y
from balancebot.controller.sim.mocap import MocapFaults
from balancebot.evaluation.gates_task import PLAN_MARGIN
from balancebot.evaluation.replan_drive import LocalFetch
from balancebot.interface import plan_request as wire
from balancebot.interface.plan_check import decode_plan
from balancebot.planner_service.mission.planner import plan_mission
from balancebot.planner_service.service import intake
from balancebot.scenario.loader import load_scenario

SCENARIO = "seed-gates-x10"


def _drive(shove_m: float, at_s: float = 2.0, *, mocap: bool = False, scenario_name=SCENARIO):
    """Drive ``scenario_name``'s time plan; ``at_s`` into it the robot skids ``shove_m``
    sideways: the plant is moved, no wheel turns (the encoders see nothing). With ``mocap``
    the simulated capture system sees it; without, the robot is told (its odometry moved too),
    as if its pose came from capture exactly."""
    scenario = load_scenario(scenario_name)
    base = wire.build_request(scenario_name, objective="time", clearance_m=PLAN_MARGIN)
    decoded = wire.decode_request(json.dumps(base).encode())
    plan = plan_mission(*intake.resolve(decoded)).to_json()
    options = TaskOptions(plant="dynamic", tracker="trajectory", robot=task_robot())
    rig = make_rig("dynamic", scenario, options)  # as `balancebot control` makes it
    if mocap:
        rig.estimator = FusedPose.simulated(MocapFaults(dropout_every_s=0.0), seed=1)
    runner = MissionRunner(rig, options, guard=MissionGuard(scenario))
    decoded, trajectory = decode_plan(plan)
    runner.set_plan(list(decoded.waypoints), trajectory.rows())
    replanner = Replanner(
        runner, base, lambda req, _now: LocalFetch(rig, req), len(scenario.gates), scenario.laps
    )
    metrics = MissionMetrics(scenario)
    rig.start()
    shoved = False
    while not runner.finished and rig.t < 60.0:
        if not shoved and runner.started_at is not None and rig.t - runner.started_at >= at_s:
            shoved = True
            theta = rig.pose[2]
            side = np.array([-np.sin(theta), np.cos(theta)]) * shove_m
            rig.plant._state[[X, Y]] += side
            if not mocap:
                rig.odometry.x += side[0]
                rig.odometry.y += side[1]
                rig.estimator.reset((rig.odometry.x, rig.odometry.y, theta), rig.t)
        replanner.step(rig.t)
        runner.step(rig.t)
        metrics.add(rig)
    return runner, replanner, metrics


def test_a_known_sideways_displacement_is_replanned_and_the_mission_finishes():
    calm, _, _ = _drive(0.0)
    runner, replanner, metrics = _drive(0.2)
    assert calm.state == MissionState.DONE
    assert runner.state == MissionState.DONE, runner.message
    log = replanner.policy.log.summary()
    assert log["replans"] >= 1 and log["replans_used"] >= 1
    assert "strayed" in log["replan_reasons"][0]
    assert runner.gates_passed == calm.gates_passed
    assert not metrics.contact
    lost = (runner.finished_at - runner.started_at) - (calm.finished_at - calm.started_at)
    assert lost < 2.0
    # What each event lost, as projected when its replan was swapped in (the live view's
    # figure), adds up to what the finished run lost against its own first plan.
    planned = runner.started_at + calm_plan_s(calm)
    told = sum(log["replan_lost_s"])
    assert len(log["replan_lost_s"]) == log["replans_used"]
    assert told == pytest.approx(replanner.telemetry()["lost_s"])
    assert abs(told - (runner.finished_at - planned)) < 0.3


def calm_plan_s(calm) -> float:
    """The undisturbed run's own plan's duration, s (the first plan of every run)."""
    rows = calm.trajectory
    return float(rows[-1, 0] - rows[0, 0])


def test_a_skid_seen_only_by_capture_is_replanned_without_contact():
    """0.3 m sideways, no wheel turning: the fusion rejects capture for a few samples (telling
    it), then believes it; the robot has strayed, replans and finishes clear of the posts
    (without replanning the same skid ends in contact: see the report of issue 25). The skid
    comes 1.8 s in: at 2.0 s the time plan (its racing line) has the robot beside g1's left
    post, and the skid itself would set it down on the post."""
    calm, _, _ = _drive(0.0, mocap=True)
    runner, replanner, metrics = _drive(0.3, at_s=1.8, mocap=True)
    assert runner.state == MissionState.DONE, runner.message
    assert replanner.policy.log.summary()["replans_used"] >= 1
    assert runner.guard.scorer.gates_passed == calm.guard.scorer.gates_passed
    assert metrics.summary()["laps_completed"] == 1
    assert not metrics.contact
    lost = (runner.finished_at - runner.started_at) - (calm.finished_at - calm.started_at)
    assert lost < 2.0
