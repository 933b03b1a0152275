"""Planning clearance: the path keeps the extra room where it fits, and only there."""

from __future__ import annotations

from dataclasses import replace

import pytest
from plan_checks import plan_points
from shapely.geometry import LineString, Point

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface.plan import PlanOptions
from balancebot.interface.plan_request import build_request
from balancebot.planner_service.mission.clearance import usable_clearance
from balancebot.planner_service.mission.planner import plan_mission
from balancebot.planner_service.service.intake import parse_request
from balancebot.scenario.loader import load_scenario
from balancebot.scenario.model import RobotSpec


def post_clearance(scenario, points) -> float:
    """Smallest distance from the footprint's edge to any post (independent of the planner)."""
    line = LineString(points)
    r = scenario.robot.radius
    return min(
        line.distance(Point(p)) - g.post_radius - r
        for g in scenario.gates
        for p in (g.left, g.right)
    )


@pytest.mark.parametrize("planner", ["astar", "exact"])
def test_the_path_keeps_the_requested_clearance(planner):
    scenario = load_scenario("seed-gates-x10")
    tight = plan_mission(scenario, PlanOptions(planner=planner))
    roomy = plan_mission(scenario, PlanOptions(planner=planner, clearance_m=0.05))
    assert roomy.extra["clearance_m"] == 0.05
    assert post_clearance(scenario, plan_points(tight)) < 0.01
    assert post_clearance(scenario, plan_points(roomy)) >= 0.05 - 1e-6
    assert roomy.length_m > tight.length_m


def test_narrow_gates_lower_the_clearance():
    scenario = load_scenario("tight-gates")  # 1.5 cm to spare in all
    assert usable_clearance(scenario, 0.05) == pytest.approx(0.45 * 0.015)
    wide = replace(scenario, robot=RobotSpec(0.3))
    assert usable_clearance(wide, 0.05) == 0.0
    plan = plan_mission(scenario, PlanOptions(planner="exact", clearance_m=0.05))
    assert plan.extra["clearance_m"] == pytest.approx(0.45 * 0.015)


def test_falls_back_to_the_true_footprint_when_the_wide_one_cannot_start():
    scenario = load_scenario("task2-line")  # the arena is 2 m wide
    start_near_wall = replace(scenario, start=replace(scenario.start, y=-0.86))
    plan = plan_mission(start_near_wall, PlanOptions(planner="exact", clearance_m=0.05))
    assert plan.extra["clearance_m"] == 0.0


@pytest.mark.parametrize("bad", [-0.1, 0.6, float("nan")])
def test_bad_clearance_is_refused(bad):
    with pytest.raises(BalanceBotError) as info:
        plan_mission(load_scenario("seed-gates-x10"), PlanOptions(clearance_m=bad))
    assert info.value.code == ErrorCode.INVALID_REQUEST
    assert info.value.field == "clearance_m"


def test_clearance_travels_on_the_wire():
    import json

    request = build_request("seed-gates-x10", clearance_m=0.04)
    _, options = parse_request(json.dumps(request).encode())
    assert options.clearance_m == 0.04
    request["options"]["clearance_m"] = "wide"
    with pytest.raises(BalanceBotError) as info:
        parse_request(json.dumps(request).encode())
    assert info.value.field == "options.clearance_m"
