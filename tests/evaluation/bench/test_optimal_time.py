"""The minimum-time reference (CasADi + IPOPT, the optional ``reference`` extra) on cases with
a known optimum, and as ``bench planners --optimal``'s column."""

from __future__ import annotations

import pytest

from balancebot.interface.plan import PlanOptions
from balancebot.interface.trajectory import from_wire
from balancebot.model.limits import default_limits
from balancebot.planner_service.mission.planner import plan_mission
from balancebot.planner_service.trajectory.timing import lower_bound_s
from balancebot.scenario.model import Arena, CircleObstacle, GateSpec, Pose, RobotSpec, Scenario

pytest.importorskip("casadi")

from balancebot.evaluation.bench.optimal_time import solve

DOOR = Scenario(
    name="door",
    arena=Arena(-1.5, 1.5, -1.0, 1.0),
    robot=RobotSpec(0.2),
    start=Pose(-1.2, 0.0),
    goal=Pose(1.2, 0.0),
    gates=(GateSpec("door", (0.0, 0.4), (0.0, -0.4), 0.02),),
)
"""A gate straight between start and goal, facing +x: the optimum is the straight trapezoid."""


def reference(scenario: Scenario):
    traj = from_wire(plan_mission(scenario, PlanOptions(objective="time")).extra["trajectory"])
    return traj, solve(scenario, traj.rows(), default_limits())


def test_through_a_gate_on_the_straight_line_the_optimum_is_the_trapezoid():
    traj, found = reference(DOOR)
    assert found.duration_s == pytest.approx(lower_bound_s(2.4, default_limits()), rel=0.005)
    assert found.duration_s <= traj.duration_s + 1e-6


def test_a_post_in_the_way_costs_time_and_the_optimum_beats_our_plan():
    blocked = Scenario(**{**DOOR.__dict__, "obstacles": (CircleObstacle((-0.6, 0.0), 0.1),)})
    traj, found = reference(blocked)
    assert found.duration_s > lower_bound_s(2.4, default_limits()) + 0.05
    assert found.duration_s <= traj.duration_s + 1e-6
