"""The speed a plan may drive where the room is small (planner_service/mission/room.py): the
tracker's error and the plan monitor's margin at that speed must fit the footprint's clearance,
the monitor's out to its braking distance, so narrow gates are passed slowly and wide courses
are not slowed at all."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from balancebot.controller.mission.path_metrics import post_disks
from balancebot.interface.plan import PlanOptions
from balancebot.interface.trajectory import from_wire
from balancebot.model import margins
from balancebot.planner_service.mission import timed
from balancebot.planner_service.mission.planner import plan_mission
from balancebot.planner_service.mission.room import monitored_speeds, room_speeds
from balancebot.scenario.loader import load_scenario

TIME = PlanOptions(objective="time", clearance_m=0.05)


def test_the_speed_grows_with_the_room_and_stops_where_there_is_none():
    c = np.array([0.0, 0.002, 0.005, 0.0075, 0.01, 0.02, 0.05])
    # Each clearance along a whole straight metre of its own.
    v = np.array([room_speeds(np.linspace(0.0, 1.0, 11), np.full(11, room))[0] for room in c])
    assert v[0] == v[1] == 0.0
    assert np.all(np.diff(v[1:]) > 0.0)
    # 7.5 mm a side (tight-gates): crept through as the monitor's margin allows there...
    assert margins.stop_margin(v[3]) <= 0.0075 + 1e-12
    assert v[3] < 0.12
    # ...and a 5 cm margin caps no robot's speed.
    assert v[-1] > 2.0


def test_the_monitor_lets_the_capped_speed_through_out_to_its_braking_distance():
    # A straight path 2 m long with 5 cm of room but for 7 mm at 1.5 m.
    s = np.linspace(0.0, 2.0, 201)
    c = np.where(np.abs(s - 1.5) < 0.02, 0.007, 0.05)
    v = monitored_speeds(s, c)
    for i in range(len(s)):
        ahead = (s >= s[i]) & (s <= s[i] + margins.braking_distance(v[i]))
        assert c[ahead].min() >= margins.stop_margin(v[i]) - 1e-12
    assert v[150] == pytest.approx((0.007 - margins.STOP_MARGIN_FLOOR_M) / 0.05, abs=0.006)
    assert v[0] > 1.0  # far from the narrow spot: whatever the robot can
    assert np.all(np.diff(v[:140]) <= 1e-12)  # slowing into it


def clearance(scenario, xy: np.ndarray) -> np.ndarray:
    disks = post_disks(scenario)
    d = np.hypot(xy[:, None, 0] - disks[None, :, 0], xy[:, None, 1] - disks[None, :, 1])
    return (d - disks[None, :, 2]).min(axis=1) - scenario.robot.radius


def test_tight_gates_are_passed_slowly_as_the_monitor_lets_them():
    scenario = replace(load_scenario("tight-gates"), laps=1)
    traj = from_wire(plan_mission(scenario, TIME).extra["trajectory"])
    xy = np.column_stack([traj.x, traj.y])
    c = clearance(scenario, xy)
    # Wherever the room is under the monitor's full margin, the plan is slow enough for its
    # margin (it was crossing the gates at 0.58 m/s, and the monitor cut it under the tracker).
    narrow = c < margins.PLAN_STOP_MARGIN_M
    assert narrow.any()
    margin = np.array([margins.stop_margin(v) for v in traj.v[narrow]])
    assert np.all(margin <= c[narrow] + 1e-4)
    assert traj.v[narrow].max() < 0.17


@pytest.mark.parametrize("name", ["task4-gates-3laps", "slalom", "cluttered-field"])
def test_a_course_with_room_is_not_slowed(name, monkeypatch):
    scenario = load_scenario(name)
    capped = from_wire(plan_mission(scenario, TIME).extra["trajectory"]).duration_s
    monkeypatch.setattr(timed, "room_cap", lambda *_: None)
    assert from_wire(plan_mission(scenario, TIME).extra["trajectory"]).duration_s == capped
