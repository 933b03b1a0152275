"""Replanning in process on the dynamic simulator (balancebot/evaluation/replan_drive.py): the
world's events reach the controller at once, replans are planned by the service's own
``plan_from_state`` and cost the robot their planning time in robot time."""

from __future__ import annotations

from balancebot.controller.mission.runner import MissionState
from balancebot.evaluation.replan_drive import drive_with_replans
from balancebot.scenario.world import parse_world


def _world(*events) -> object:
    return parse_world({"events": list(events)})


def test_an_obstacle_put_down_1m_ahead_at_speed_stops_the_robot_short_then_it_goes_round():
    """At 3 s the robot drives at about 1.3 m/s; a box 1 m ahead on its path. The gentle stop
    (0.6 m/s^2) needed 1.4 m and ran into it; the stop brakes in the room there is, the replan
    from the stop goes round, and the lap is finished from the true pose, clear of the box."""
    world = _world({"at": {"time_s": 3.0}, "obstacle_ahead": {"distance_m": 1.0, "radius": 0.05}})
    drive = drive_with_replans("seed-gates-x10", world, max_time_s=30.0)
    out = drive.summary()
    assert out["events"][0]["applied"]
    assert not out["contact"], out["min_clearance_m"]
    assert drive.runner.state == MissionState.DONE, drive.runner.message
    assert out["laps_completed"] == 1
    assert out["replan"]["replans_used"] >= 1
    assert "world changed" in out["replan"]["replan_reasons"][0]


def test_a_gate_moved_past_the_robot_is_driven_back_to_and_counted_where_it_is():
    """g1 moves 0.2 m across its line just before the robot gets there: the robot is now on
    its exit side, never having crossed it. Before, the plan's own count (its reference had
    crossed g1's old place) went into the replan's progress, the planner took a robot within
    two footprint radii across the line for one that had passed it, and the robot drove on to
    g2: 3 gates of 4 scored. Now the old trajectory is seen to miss g1, the robot stops, and
    the replan from the pose-scored count goes back through g1."""
    world = _world({"at": {"time_s": 2.0}, "gate_moves": {"gate": "next", "offset": [0.2, 0.0]}})
    drive = drive_with_replans("seed-gates-x10", world, max_time_s=40.0)
    out = drive.summary()
    assert out["events"][0]["gate"] == "g1"
    assert out["gates_passed"] == 4 and out["laps_completed"] == 1
    assert not out["contact"]
    assert drive.runner.state == MissionState.DONE
    moved_g1 = [c for c in drive.runner.guard.scorer.crossings if c.gate == "g1"]
    assert moved_g1[0].result == "counted" and moved_g1[0].point[0] > 0.8  # where it is now
