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
