"""RTR and regulated pure pursuit: waypoints reached on the kinematic plant, and lap times."""

from __future__ import annotations

import math

import numpy as np
import pytest

from balancebot.controller.control.gains import DEFAULT
from balancebot.controller.sim.rig import SimRig
from balancebot.controller.tracking.pursuit import PurePursuitTracker, PursuitParams, _stops
from balancebot.controller.tracking.rtr import RtrParams, RtrTracker
from balancebot.model.params import default_robot

SQUARE = [(1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.0)]


def drive(tracker, start=(0.0, 0.0, 0.0), limit_s: float = 60.0) -> SimRig:
    rig = SimRig("kinematic", DEFAULT, seed=2, robot=default_robot(), start_pose=start)
    rig.start()
    while not tracker.done and rig.t < limit_s:
        rig.step(*tracker.step(rig.dt, rig.pose))
    return rig


def closest_approach(rig: SimRig, point) -> float:
    xy = rig.trace.array("truth")[:, :2]
    return float(np.min(np.hypot(xy[:, 0] - point[0], xy[:, 1] - point[1])))


def test_rtr_drives_the_kinematic_plant_through_every_waypoint():
    params = RtrParams(final_heading=math.pi / 2)
    tracker = RtrTracker(SQUARE, params, DEFAULT)
    rig = drive(tracker)
    assert tracker.done
    assert tracker.reached == len(SQUARE)
    for point in SQUARE:
        assert closest_approach(rig, point) < params.position_tolerance + 0.01
    truth = rig.truth
    assert abs(truth.theta % (2 * math.pi) - math.pi / 2) < 2 * params.heading_tolerance


def test_rtr_rotates_before_it_translates():
    tracker = RtrTracker([(0.0, 1.0)], RtrParams(), DEFAULT)
    v, omega = tracker.step(0.01, (0.0, 0.0, 0.0))
    assert v == 0.0 and omega > 0.0
    assert tracker.phase == "rotate"
    # Facing the waypoint, it translates.
    for _ in range(5):
        v, omega = tracker.step(0.01, (0.0, 0.0, math.pi / 2))
    assert tracker.phase == "translate"
    assert v > 0.0


def test_rtr_turns_the_short_way_across_pi():
    tracker = RtrTracker([(-1.0, -0.01)], RtrParams(), DEFAULT)
    _, omega = tracker.step(0.01, (0.0, 0.0, 3.0))
    assert omega > 0.0  # from +3.0 rad to about -3.13 rad is a small left turn


def test_pursuit_follows_a_square_on_the_kinematic_plant():
    tracker = PurePursuitTracker([(0.0, 0.0), *SQUARE], PursuitParams())
    rig = drive(tracker)
    assert tracker.done
    assert tracker.reached == len(SQUARE)
    for point in SQUARE:
        assert closest_approach(rig, point) < 0.05


def test_pursuit_stops_only_at_sharp_corners():
    circle = [(math.cos(a), math.sin(a)) for a in np.linspace(0.0, 2 * math.pi, 33)]
    assert _stops(np.asarray(circle), 0.5) == [32]
    assert _stops(np.asarray([(0, 0), *SQUARE]), 0.5) == [1, 2, 3, 4]


def test_pursuit_keeps_to_a_bend_within_about_max_cut():
    # A half circle of radius 0.3 m made of gentle vertices: plain pursuit with a 0.3 m+
    # lookahead would cut it by centimetres.
    arc = [(0.3 * math.sin(a), 0.3 - 0.3 * math.cos(a)) for a in np.linspace(0, math.pi, 25)]
    params = PursuitParams(desired_speed=0.4, max_cut=0.01)
    tracker = PurePursuitTracker(arc, params)
    rig = drive(tracker)
    assert tracker.done
    xy = rig.trace.array("truth")[:, :2]
    radial = np.hypot(xy[:, 0], xy[:, 1] - 0.3)
    assert np.min(radial) > 0.3 - 0.02


def lap_time(tracker, length: float, top_speed: float) -> float:
    rig = drive(tracker, limit_s=120.0)
    assert tracker.done
    seconds = rig.t - rig.started_at
    assert seconds > length / top_speed  # it did drive the whole course
    return seconds


def test_pursuit_laps_a_smooth_course_faster_than_rtr():
    # A 24-gon of radius 1 m: RTR stops and turns at every vertex, pursuit flows through.
    course = [(math.sin(a), 1.0 - math.cos(a)) for a in np.linspace(0, 2 * math.pi, 25)[1:]]
    length = 24 * 2 * math.sin(math.pi / 24)
    rtr = lap_time(RtrTracker(course, RtrParams(max_speed=0.6), DEFAULT), length, 0.6)
    pursuit = lap_time(PurePursuitTracker([(0.0, 0.0), *course], PursuitParams()), length, 0.6)
    assert pursuit < 0.6 * rtr


def test_pursuit_rejects_a_degenerate_path():
    with pytest.raises(ValueError):
        PurePursuitTracker([(0.0, 0.0), (0.0, 0.0)], PursuitParams())
    with pytest.raises(ValueError):
        RtrTracker([], RtrParams(), DEFAULT)
