"""The trajectory tracker: follows a timed trajectory on time, slows the reference when the
robot falls behind, leans before it accelerates, resumes where the robot stands."""

from __future__ import annotations

import math

import numpy as np
import pytest

from balancebot.controller.sim.rig import SimRig
from balancebot.controller.tracking.trajectory import (
    TrajectoryParams,
    TrajectoryTracker,
    prepare_track,
    waypoint_times,
)
from balancebot.model.limits import default_limits
from balancebot.planner_service.trajectory.timing import time_path


def circle_path(radius: float = 0.6, turns: float = 1.0, n: int = 400) -> np.ndarray:
    """A circle entered on a tangent straight: (0, 0) facing +x, then counter-clockwise."""
    a = np.linspace(0.0, 2.0 * math.pi * turns, n)
    arc = np.column_stack([1.0 + radius * np.sin(a), radius * (1.0 - np.cos(a))])
    lead = np.column_stack([np.linspace(0.0, 1.0, 50, endpoint=False), np.zeros(50)])
    return np.vstack([lead, arc])


def rows_of(xy: np.ndarray) -> np.ndarray:
    return time_path(xy, default_limits(), start_heading=0.0).rows()


def drive(rig: SimRig, tracker: TrajectoryTracker, limit_s: float) -> np.ndarray:
    rig.start()
    poses = []
    while not tracker.done and rig.t < limit_s and not rig.fallen:
        v, w = tracker.step(rig.dt, rig.pose)
        rig.step(v, w, tracker.pitch_offset)
        truth = rig.truth
        poses.append((rig.t, truth.x, truth.y, truth.theta))
    return np.asarray(poses)


def path_deviation(poses: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Each pose's distance to the trajectory's path (dense samples)."""
    d = np.hypot(poses[:, None, 1] - rows[None, :, 1], poses[:, None, 2] - rows[None, :, 2])
    return d.min(axis=1)


@pytest.fixture(scope="module")
def circle_rows() -> np.ndarray:
    return rows_of(circle_path())


def test_the_kinematic_robot_follows_a_circle_on_time(circle_rows):
    rig = SimRig("kinematic", seed=1, start_pose=(0.0, 0.0, 0.0))
    tracker = TrajectoryTracker(circle_rows)
    poses = drive(rig, tracker, 30.0)
    assert tracker.done
    duration = circle_rows[-1, 0]
    assert poses[-1, 0] - poses[0, 0] <= duration * 1.05 + 0.5
    # Timed at the tyres' lateral limit (the wheel bound's 4.0 m/s^2 here, was 2.0), the
    # kinematic robot runs 2.1 cm off at worst: inside the plans' 5 cm tracking margin.
    assert path_deviation(poses, circle_rows).max() < 0.025


def test_the_balancing_robot_follows_a_circle_at_speed(circle_rows):
    rig = SimRig("dynamic", seed=1, start_pose=(0.0, 0.0, 0.0))
    tracker = TrajectoryTracker(circle_rows)
    poses = drive(rig, tracker, 30.0)
    assert tracker.done and not rig.fallen
    assert circle_rows[:, 4].max() > 0.9  # it was asked to drive fast
    assert poses[-1, 0] - poses[0, 0] <= circle_rows[-1, 0] * 1.15
    assert path_deviation(poses, circle_rows).max() < 0.05


def test_the_lean_comes_before_the_speed(circle_rows):
    tracker = TrajectoryTracker(circle_rows)
    accelerating = next(i for i, v in enumerate(circle_rows[:, 4]) if v > 0.05)
    t_accel = circle_rows[accelerating, 0]
    tracker.tau = max(0.0, t_accel - 0.1)
    tracker.step(0.01, tuple(circle_rows[accelerating, 1:4]))
    assert tracker.pitch_offset > 0.02  # forward lean ahead of the speed-up
    tracker = TrajectoryTracker(circle_rows)
    tracker.tau = circle_rows[-1, 0] - 0.3  # braking into the goal: lean back
    tracker.step(0.01, tuple(circle_rows[-20, 1:4]))
    assert tracker.pitch_offset < 0.0


def test_a_robot_held_back_slows_the_reference_instead_of_cutting_across(circle_rows):
    tracker = TrajectoryTracker(circle_rows, TrajectoryParams())
    stuck = (0.0, 0.0, 0.0)
    for _ in range(300):
        tracker.step(0.01, stuck)
    # Held at the start for 3 s, the reference has gone no farther than the slack allows.
    x, y, *_ = tracker.reference(tracker.tau)
    assert math.hypot(x, y) < TrajectoryParams().slack_m + 0.15
    assert tracker.rate < 0.2


def unicycle_offset(speed: float, offset: float, seconds: float, params=None) -> float:
    """The cross-track error left after ``seconds`` of following a straight line at ``speed``
    from ``offset`` metres beside it (an exact unicycle: the commands are driven as given)."""
    n = 400
    t = np.linspace(0.0, n * 0.02, n + 1)
    rows = np.column_stack([t, speed * t, 0 * t, 0 * t, np.full(n + 1, speed), 0 * t])
    tracker = TrajectoryTracker(rows, params)
    x, y, theta = 0.0, offset, 0.0
    for _ in range(round(seconds / 0.01)):
        v, w = tracker.step(0.01, (x, y, theta))
        x, y = (
            x + v * 0.01 * math.cos(theta + 0.005 * w),
            y + v * 0.01 * math.sin(theta + 0.005 * w),
        )
        theta += w * 0.01
    return abs(y)


def test_a_slow_robot_steers_out_a_cross_track_error_as_quickly_as_a_fast_one():
    # Per metre driven Kanayama's gains steer 2 cm out over ~30 cm: at 0.1 m/s, 3 s. The
    # lateral bandwidth floor keeps the time it takes (the fast robot's ~1 s) at any speed.
    slow, fast = unicycle_offset(0.1, 0.02, 1.5), unicycle_offset(1.0, 0.02, 1.5)
    assert fast < 0.003
    assert slow < 0.003
    unfloored = TrajectoryParams(lateral_bandwidth_rps=0.0)
    assert unicycle_offset(0.1, 0.02, 1.5, unfloored) > 0.005  # what the floor is for


def test_a_command_the_monitor_cuts_slows_the_reference_as_much(circle_rows):
    tracker = TrajectoryTracker(circle_rows)

    def follow(periods: int) -> None:  # the robot exactly on its reference
        for _ in range(periods):
            tracker.step(0.01, tracker.reference(tracker.tau)[:3])

    follow(100)
    assert tracker.rate == pytest.approx(1.0)
    tracker.guard_share = 0.5
    follow(1)
    # The rate falls at most by ``rate_accel`` per second, toward half of what it was.
    assert tracker.rate == pytest.approx(1.0 - TrajectoryParams().rate_accel * 0.01)
    follow(30)
    assert tracker.rate < 0.5 + 1e-9
    tracker.guard_share = 1.0  # let through again: it ramps back up
    follow(50)
    assert tracker.rate == pytest.approx(1.0)


def test_a_resumed_tracker_starts_where_the_robot_stands_and_at_rest(circle_rows):
    mid = len(circle_rows) // 2
    pose = tuple(circle_rows[mid, 1:4])
    tracker = TrajectoryTracker.resumed_at(circle_rows, pose, after_tau=circle_rows[mid - 50, 0])
    assert tracker.tau == pytest.approx(circle_rows[mid, 0], abs=0.03)
    v, _ = tracker.step(0.01, pose)
    assert abs(v) < 0.05  # ramps up from rest, not at the planned speed


@pytest.mark.parametrize("facing", [1.0, -1.0])
def test_a_tracker_resumed_off_the_path_is_not_sent_off_at_speed(circle_rows, facing):
    """Half a metre beside the path after a take-over, facing it (or away): the nearest point
    is picked up, and the along-track feedback is bounded (k_x e_x alone was 1 m/s)."""
    mid = len(circle_rows) // 2
    x, y, theta = circle_rows[mid, 1:4]
    off = (x - 0.5 * math.sin(theta), y + 0.5 * math.cos(theta))  # 0.5 m to the left
    heading = theta - math.pi / 2 if facing > 0 else theta + math.pi / 2
    pose = (*off, heading)
    tracker = TrajectoryTracker.resumed_at(circle_rows, pose, after_tau=circle_rows[mid - 50, 0])
    nearest = np.hypot(circle_rows[:, 1] - off[0], circle_rows[:, 2] - off[1])
    window = (circle_rows[:, 0] >= circle_rows[mid - 50, 0]) & (circle_rows[:, 0] <= tracker.tau)
    assert nearest[window].min() >= nearest[np.searchsorted(circle_rows[:, 0], tracker.tau)] - 1e-9
    v, _ = tracker.step(0.01, pose)
    assert abs(v) <= TrajectoryParams().max_correction_mps + 1e-9


def test_waypoint_times_follow_the_driving_order_over_repeated_laps():
    """The same points passed once per turn: each waypoint's time is its own lap's, searched a
    lap at a time as the full search finds them, and a tracker resumed in the second turn (as
    the runner resumes one: on the whole plan's times) counts only what lies behind it."""
    rows = rows_of(circle_path(turns=2.0))
    top, bottom = (1.0, 1.2), (1.0, 0.0)  # passed once per turn each
    points = [top, bottom, top, bottom]
    first, _, second, _ = times = waypoint_times(rows, points)
    assert np.all(np.diff(times) > 0.5) and second - first > 1.0  # a whole turn apart
    lap = int(np.searchsorted(rows[:, 0], second - first))
    assert waypoint_times(rows, points, window_rows=lap) == pytest.approx(times)
    track = prepare_track(rows, points, lap_rows=lap)
    tau_stood = first + 0.25 * (second - first)  # held a quarter turn past the first top
    x, y = TrajectoryTracker(track).reference(tau_stood)[:2]
    resumed = TrajectoryTracker.resumed_at(track, (x, y, 0.0), after_tau=tau_stood - 0.2)
    assert resumed.tau == pytest.approx(tau_stood, abs=0.05)
    assert resumed.reached == 1  # the first top only, not the later turn's


def test_too_few_rows_are_refused():
    with pytest.raises(ValueError, match="two rows"):
        TrajectoryTracker(np.zeros((1, 6)))
