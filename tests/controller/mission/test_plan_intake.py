"""Plan intake: a plan's trajectory decoded by the one decoder, checked against the robot's own
limits and prepared for the tracker once, off the loop (through the plan fetch's thread); a
plan refused there is a malformed reply, asked again, never the end of the controller."""

from __future__ import annotations

import copy
import math
from functools import partial

import numpy as np
import pytest

from balancebot.controller.mission.plan_intake import prepare_plan
from balancebot.controller.node.link import PlanFetch
from balancebot.controller.tracking.trajectory import TrajectoryTracker, waypoint_times
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.model.limits import default_limits
from balancebot.planner_service.trajectory.mission import time_mission

LIMITS = default_limits()
RADIUS = 0.6
TOP = (1.0, 2.0 * RADIUS)


def circle(turns: float, n: int = 200) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * math.pi * turns, n)
    return np.column_stack([1.0 + RADIUS * np.sin(a), RADIUS * (1.0 - np.cos(a))])


def mission_plan(laps: int, max_rows: int = 10_000) -> dict:
    """A plan object of ``laps`` circles from a lead-in (its trajectory compact on the wire
    above ``max_rows``, from four laps on), a ``cross`` waypoint at the top of each lap."""
    lead = np.column_stack([np.linspace(0.0, 1.0, 20), np.zeros(20)])
    traj = time_mission(lead, circle(1.0), laps, circle(0.25, 50), LIMITS, start_heading=0.0)
    end = (float(traj.x[-1]), float(traj.y[-1]))
    waypoints = [{"x": 0.0, "y": 0.0, "kind": "start", "gate": None}]
    waypoints += [{"x": TOP[0], "y": TOP[1], "kind": "cross", "gate": "g1"}] * laps
    waypoints.append({"x": end[0], "y": end[1], "kind": "goal", "gate": None})
    return {
        "planner": "test",
        "scenario": "circles",
        "length_m": 1.0,
        "planning_time_s": 0.0,
        "waypoints": waypoints,
        "legs": [],
        "trajectory": traj.to_wire(max_rows),
    }


@pytest.fixture(scope="module")
def plan3() -> dict:
    return mission_plan(3)


def refused(plan: dict) -> BalanceBotError:
    with pytest.raises(BalanceBotError) as caught:
        prepare_plan(plan, LIMITS)
    return caught.value


def test_a_plan_is_prepared_for_the_tracker(plan3):
    prepared = prepare_plan(plan3, LIMITS)
    assert len(prepared.waypoints) == 5 and prepared.plan is plan3
    times = prepared.track.waypoint_times
    assert len(times) == 4 and np.all(np.diff(times) > 1.0)  # a lap apart, in driving order
    tracker = TrajectoryTracker(prepared.track)
    assert tracker.duration == pytest.approx(plan3["trajectory"]["duration_s"], abs=1e-3)


def test_a_trajectory_timed_for_a_faster_robot_is_refused(plan3):
    """Its declared limits beyond the robot's (a 6 m/s trajectory), or its samples beyond its
    declared limits: refused with the field at fault, not driven."""
    fast = copy.deepcopy(plan3)
    fast["trajectory"]["limits"]["wheel_speed_mps"] = 6.0
    error = refused(fast)
    assert error.code == ErrorCode.LIMIT_EXCEEDED
    assert error.field == "plan.trajectory.limits.wheel_speed_mps" and "6" in error.message
    speeding = copy.deepcopy(plan3)
    k = len(speeding["trajectory"]["samples"]) // 2
    speeding["trajectory"]["samples"][k][4] = 6.0
    error = refused(speeding)
    assert error.field == f"plan.trajectory.samples[{k}][4]"


def test_unknown_trajectory_keys_are_refused_by_name(plan3):
    """docs/interface.md lets the plan object grow, not the trajectory: an unknown key there
    (a newer service's ``frame``) could change what the samples mean."""
    newer = copy.deepcopy(plan3)
    newer["trajectory"]["frame"] = "map"
    assert refused(newer).field == "plan.trajectory.frame"
    newer = copy.deepcopy(plan3)
    newer["colour"] = "red"  # the plan object may grow: passes
    assert prepare_plan(newer, LIMITS).track is not None


class _Handle:
    def __init__(self, plan) -> None:
        self.plan = plan

    def done(self) -> bool:
        return True

    def result(self, timeout=None):
        return self.plan


class _Client:
    namespace = "test"

    def __init__(self, plans) -> None:
        self.plans = list(plans)

    def plan(self, request, timeout=None) -> _Handle:
        return _Handle(self.plans.pop(0))


def test_a_bad_trajectory_is_a_malformed_reply_asked_again(plan3):
    bad = copy.deepcopy(plan3)
    bad["trajectory"]["frame"] = "map"
    fetch = PlanFetch(
        _Client([bad, plan3]), {}, 30.0, 0.0, "here", prepare=partial(prepare_plan, limits=LIMITS)
    )
    for now in (0.0, 0.1):
        assert fetch.poll(now) is None
        fetch.wait_read(10.0)
    assert fetch.poll(0.2) is None
    assert "malformed plan: plan.trajectory.frame unknown key 'frame'" in fetch.malformed
    assert fetch.poll(1.2) is None  # asked again
    fetch.wait_read(10.0)
    fetch.poll(1.3)
    fetch.wait_read(10.0)
    prepared = fetch.poll(1.4)
    assert prepared is not None and prepared.plan is plan3


def test_a_forty_lap_plan_is_searched_a_lap_at_a_time():
    """Per waypoint a lap's rows (the repeat block), with the same times as the whole search;
    a resume searches one lap, however many the plan has."""
    plan = mission_plan(40, max_rows=2000)
    assert "repeat" in plan["trajectory"]
    prepared = prepare_plan(plan, LIMITS)
    track = prepared.track
    lap = plan["trajectory"]["repeat"]["stop"] - plan["trajectory"]["repeat"]["start"]
    assert track.search_rows == lap and len(track.t) > 20 * lap
    rows = np.column_stack([track.t, track.xy, track.theta, track.v, track.omega])
    points = [(w.x, w.y) for w in prepared.waypoints[1:]]
    assert track.waypoint_times == pytest.approx(waypoint_times(rows, points))
    # Resumed at the top of lap 21 from lap 20's time: the top of lap 21, not of a later lap.
    after = track.waypoint_times[19] + 0.5
    resumed = TrajectoryTracker.resumed_at(track, (*TOP, math.pi), after)
    assert resumed.tau == pytest.approx(track.waypoint_times[20], abs=0.05)
    assert resumed.reached == 21
