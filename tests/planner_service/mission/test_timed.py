"""Every plan carries its trajectory; the time objective drives the gates without stopping.

Each shipped scenario (and generated ones) is planned with objective ``time``; its trajectory's
sampled path must pass the independent checker (tests/plan_checks.py), obey its limits, cross
each gate as a ``cross`` waypoint, beat the length plan driven with stops, and stay above the
floor ``L / v_max + v_max / a_max`` of the exact shortest route.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from plan_checks import assert_plan_ok, plan_problems

from balancebot.interface import plan_reply, plan_request
from balancebot.interface.plan import PlanOptions
from balancebot.interface.trajectory import from_wire
from balancebot.model.limits import default_limits
from balancebot.planner_service.mission.planner import plan_mission
from balancebot.planner_service.service import intake
from balancebot.planner_service.trajectory.checks import check
from balancebot.scenario import catalog
from balancebot.scenario.generate import LayoutOptions, generate_layout
from balancebot.scenario.loader import load_scenario

SHIPPED = catalog.valid_names()
TIME = PlanOptions(objective="time", clearance_m=0.05)


def timed(scenario, options=TIME):
    plan = plan_mission(scenario, options)
    return plan, from_wire(plan.extra["trajectory"])


CONSISTENT = 0.02
"""Samples agree with their speeds to within 2 cm / 0.02 rad in one step: the timing bounds no
yaw acceleration, so at a hairpin omega changes faster than 0.02 s samples show (the worst
seen: 0.016 rad in one step, on a generated layout)."""
VISIT_M = 0.03
"""A sampled trajectory passes a scenario waypoint between samples 0.02 s apart (< 3 cm)."""


def sampled_path(traj) -> list[tuple[float, float]]:
    xy = np.column_stack([traj.x, traj.y])
    keep = np.concatenate([[True], np.hypot(*np.diff(xy, axis=0).T) > 1e-9])
    return [tuple(p) for p in xy[keep]]


def generated(seed: int):
    """A generated layout: 3 to 5 gates, circle obstacles in every other one, 1 or 2 laps."""
    options = LayoutOptions(gates=3 + seed % 3, obstacles=2 * (seed % 2), laps=1 + seed % 2)
    return generate_layout(seed, options)


def floor_s(scenario) -> float:
    """``L / v_max + v_max / a_max`` with L the exact planner's optimum (footprint only)."""
    limits = default_limits()
    exact = plan_mission(scenario, PlanOptions(planner="exact"))
    v, a = limits.wheel_speed_mps, limits.accel_mps2
    return exact.optimal_length_m / v + v / a


@pytest.mark.parametrize("name", SHIPPED)
def test_the_time_plan_of_every_shipped_scenario_is_valid_and_fast(name):
    scenario = load_scenario(name)
    plan, traj = timed(scenario)
    assert check(traj, tol=CONSISTENT) == [], name
    # The robot's footprint along the sampled trajectory, checked by the independent checker.
    assert plan_problems(scenario, sampled_path(traj), VISIT_M) == [], name
    crossings = [w.gate for w in plan.waypoints if w.kind == "cross"]
    assert crossings == [g.name for g in scenario.gates] * scenario.laps
    length = plan_mission(scenario, PlanOptions(clearance_m=0.05))
    assert traj.duration_s <= length.extra["trajectory"]["duration_s"]
    assert traj.duration_s >= floor_s(scenario) - 1e-6


@pytest.mark.parametrize("seed", range(20))
def test_the_time_plan_of_generated_layouts_passes_the_checker(seed):
    scenario = generated(seed)
    _, traj = timed(scenario)
    assert check(traj, tol=CONSISTENT) == []
    assert plan_problems(scenario, sampled_path(traj), VISIT_M) == []


def test_a_time_plan_lies_on_its_trajectory_and_names_its_crossings():
    scenario = load_scenario("seed-gates-x10")
    plan, traj = timed(scenario)
    assert plan.extra["objective"] == "time"
    xy = np.column_stack([traj.x, traj.y])
    for w in plan.waypoints:
        assert np.min(np.hypot(xy[:, 0] - w.x, xy[:, 1] - w.y)) < 0.03
    assert_plan_ok(scenario, replace(plan, length_m=plan.length_m))
    assert plan.waypoints[0].kind == "start" and plan.waypoints[-1].kind == "goal"


def test_a_length_plan_carries_its_polyline_driven_with_stops():
    scenario = load_scenario("seed-gates-x10")
    plan = plan_mission(scenario, PlanOptions())
    assert plan.extra["objective"] == "length"
    traj = from_wire(plan.extra["trajectory"])
    assert check(traj, tol=CONSISTENT) == []
    assert traj.v[0] == traj.v[-1] == 0.0
    # Every corner of the polyline is a stop: the speed is zero at each waypoint's time.
    for w in plan.waypoints[1:-1]:
        at = np.argmin(np.hypot(traj.x - w.x, traj.y - w.y))
        assert abs(traj.v[at]) < 0.05


def test_many_laps_are_sent_as_a_repeated_block_within_the_wire_limit():
    scenario = replace(load_scenario("seed-gates-x10"), laps=1000)
    plan, traj = timed(scenario)
    payload = plan_reply.ok_reply(plan.to_json())
    assert len(payload) <= plan_request.MAX_PAYLOAD_BYTES
    sent = json.loads(payload)["plan"]["trajectory"]
    assert "repeat" in sent and sent["repeat"]["count"] > 900
    assert from_wire(sent).duration_s == pytest.approx(traj.duration_s)


def test_the_objective_travels_on_the_wire_and_bad_ones_are_refused():
    request = plan_request.build_request("seed-gates-x10", objective="time")
    _, options = intake.parse_request(json.dumps(request).encode())
    assert options.objective == "time"
    assert intake.parse_request(json.dumps(plan_request.build_request("seed-gates-x10")).encode())[
        1
    ].objective == ("length")
    for bad in ({"objective": "fast"}, {"options": {"objective": 3}}):
        payload = json.dumps({**plan_request.build_request("seed-gates-x10"), **bad}).encode()
        with pytest.raises(Exception) as caught:
            intake.parse_request(payload)
        assert "objective" in str(caught.value)


@pytest.mark.parametrize("objective", ["length", "time"])
@pytest.mark.parametrize("laps", [10, 20])
def test_every_lap_count_fits_the_wire(objective, laps):
    scenario = replace(load_scenario("task4-gates-3laps"), laps=laps)
    plan = plan_mission(scenario, PlanOptions(objective=objective, clearance_m=0.05))
    payload = plan_reply.ok_reply(plan.to_json())
    assert len(payload) <= plan_request.MAX_PAYLOAD_BYTES
    sent = plan_reply.decode_reply(payload, is_error=False)["plan"]
    traj = from_wire(sent["trajectory"])
    assert check(traj, tol=CONSISTENT) == []
    assert traj.duration_s == pytest.approx(plan.extra["trajectory"]["duration_s"])
    assert [w["kind"] for w in sent["waypoints"]] == [w.kind for w in plan.waypoints]
