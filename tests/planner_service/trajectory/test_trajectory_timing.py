"""Time-optimal timing: analytic cases, TOPP-RA against the forward-backward pass, invariants."""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from balancebot.model.limits import default_limits
from balancebot.planner_service.trajectory.checks import check
from balancebot.planner_service.trajectory.mission import time_mission
from balancebot.planner_service.trajectory.path import path_geometry, resample
from balancebot.planner_service.trajectory.pieces import Trapezoid
from balancebot.planner_service.trajectory.stops import (
    duration_with_stops,
    time_polyline_with_stops,
)
from balancebot.planner_service.trajectory.timing import (
    lower_bound_s,
    path_piece,
    speeds_forward_backward,
    speeds_toppra,
    time_path,
)

LIMITS = default_limits()


def trapezoid_time(length: float, v: float, a: float, d: float) -> float:
    """Rest to rest over ``length``: the textbook trapezoid, or the triangle when short."""
    if length * 2.0 * a * d / (a + d) <= v * v:
        return math.sqrt(2.0 * length * (a + d) / (a * d))
    return length / v + v / (2.0 * a) + v / (2.0 * d)


def wavy(length: float = 25.0, amplitude: float = 0.6, waves: float = 4.0, h: float = 0.02):
    """A curvature-continuous sine path about ``length`` metres long, sampled every ``h``."""
    x = np.linspace(0.0, length, round(length / h) + 1)
    return np.column_stack([x, amplitude * np.sin(2.0 * math.pi * waves * x / length)])


@pytest.mark.parametrize("length", [0.05, 0.5, 1.0, 3.0, 11.0])
def test_a_straight_line_takes_the_trapezoid_time(length):
    v, a, d = LIMITS.wheel_speed_mps, LIMITS.accel_mps2, LIMITS.decel_mps2
    expected = trapezoid_time(length, v, a, d)
    xy = resample(np.array([[0.0, 0.0], [length, 0.0]]), min(0.01, length / 50))
    piece = path_piece(path_geometry(xy), LIMITS)
    assert piece.duration == pytest.approx(expected, rel=2e-3)
    traj = time_path(xy, LIMITS)
    assert expected - 1e-9 <= traj.duration_s < expected + 0.02 + 2e-3 * expected
    peak = min(v, math.sqrt(2 * length * a * d / (a + d)))
    assert max(piece.v) == pytest.approx(peak, rel=1e-2)
    assert peak - a * traj.dt_s <= max(traj.v) <= peak + 1e-9
    assert check(traj) == []
    assert lower_bound_s(length, LIMITS) == pytest.approx(expected)


def circle(radius: float, turns: float = 1.0, h: float = 0.01) -> np.ndarray:
    n = max(8, round(2 * math.pi * radius * turns / h))
    a = np.linspace(0.0, 2 * math.pi * turns, n + 1)
    return np.column_stack([radius * np.sin(a), radius * (1.0 - np.cos(a))])


@pytest.mark.parametrize(
    ("radius", "limits", "binding"),
    [
        # With the tyres' lateral bound (the default now) the wheels bind; at 2 m/s^2 the
        # lateral bound does.
        (0.1, LIMITS, "wheel"),
        (0.5, LIMITS, "wheel"),
        (0.5, replace(LIMITS, lateral_accel_mps2=2.0), "lateral"),
        (0.3, replace(LIMITS, yaw_rate_rps=2.0), "yaw"),
        (0.3, replace(LIMITS, lateral_accel_mps2=1.0), "lateral"),
    ],
)
def test_a_circle_is_driven_at_the_binding_limit(radius, limits, binding):
    caps = {
        "wheel": limits.wheel_speed_mps / (1.0 + limits.wheel_base_m / (2.0 * radius)),
        "lateral": math.sqrt(limits.lateral_accel_mps2 * radius),
        "yaw": limits.yaw_rate_rps * radius,
    }
    assert min(caps, key=caps.get) == binding
    geometry = path_geometry(circle(radius, turns=2.0))
    v = speeds_forward_backward(geometry, limits)
    steady = v[len(v) // 2]
    assert steady == pytest.approx(caps[binding], rel=1e-3)
    traj = time_path(circle(radius, turns=2.0), limits)
    assert check(traj) == []
    middle = len(traj) // 2
    assert abs(traj.omega[middle]) == pytest.approx(steady / radius, rel=1e-2)


def test_toppra_and_forward_backward_agree_on_a_25_m_path():
    geometry = path_geometry(wavy())
    fb = path_piece(geometry, LIMITS, method="forward-backward")
    tp = path_piece(geometry, LIMITS, method="toppra")
    assert tp.duration == pytest.approx(fb.duration, rel=0.02)
    assert np.max(np.abs(tp.v - fb.v)) < 0.03 * LIMITS.wheel_speed_mps


@settings(max_examples=5)
@given(st.integers(0, 2**32 - 1))
def test_toppra_and_forward_backward_agree_on_random_paths(seed):
    geometry = path_geometry(random_smooth_path(np.random.default_rng(seed)))
    fb = speeds_forward_backward(geometry, LIMITS)
    tp = speeds_toppra(geometry, LIMITS)
    assert np.max(np.abs(tp - fb)) < 0.03 * LIMITS.wheel_speed_mps


def test_timing_a_25_m_path_is_fast():
    xy = wavy()
    best = min(_timed(lambda: time_path(xy, LIMITS)) for _ in range(5))
    assert best < 0.05


def _timed(fn) -> float:
    began = time.perf_counter()
    fn()
    return time.perf_counter() - began


def random_smooth_path(rng: np.random.Generator) -> np.ndarray:
    """A smooth random path: a few random sine terms along a random direction, 2 cm apart."""
    length = rng.uniform(0.5, 8.0)
    s = np.linspace(0.0, length, max(3, round(length / 0.02)) + 1)
    heading = rng.uniform(-math.pi, math.pi)
    bend = np.zeros_like(s)
    for _ in range(3):
        bend += rng.uniform(-1.0, 1.0) * np.sin(2 * math.pi * rng.uniform(0.1, 1.0) * s)
    theta = heading + np.cumsum(bend) * (s[1] - s[0])
    steps = np.column_stack([np.cos(theta), np.sin(theta)]) * (s[1] - s[0])
    return rng.uniform(-2.0, 2.0, 2) + np.vstack([[0.0, 0.0], np.cumsum(steps[:-1], axis=0)])


@given(st.integers(0, 2**32 - 1), st.floats(-math.pi, math.pi), st.booleans())
def test_random_smooth_paths_are_timed_within_the_limits(seed, heading, turn_at_end):
    xy = random_smooth_path(np.random.default_rng(seed))
    end = heading if turn_at_end else None
    traj = time_path(xy, LIMITS, start_heading=heading, end_heading=end)
    assert check(traj) == []
    assert np.allclose([traj.x[0], traj.y[0]], xy[0]) and np.allclose(
        [traj.x[-1], traj.y[-1]], xy[-1]
    )
    if turn_at_end:
        assert abs(float(np.angle(np.exp(1j * (traj.theta[-1] - heading))))) < 1e-9


def test_a_start_heading_off_the_tangent_turns_in_place_first():
    xy = resample(np.array([[0.0, 0.0], [2.0, 0.0]]), 0.02)
    traj = time_path(xy, LIMITS, start_heading=math.pi / 2)
    turn = Trapezoid(math.pi / 2, LIMITS.yaw_rate_rps, LIMITS.yaw_accel_rps2, LIMITS.yaw_accel_rps2)
    during = traj.t < turn.duration - 1e-9
    assert np.all(traj.v[during] == 0.0) and np.all(traj.omega[during] <= 0.0)
    assert np.allclose(traj.x[during], 0.0)
    straight = trapezoid_time(2.0, LIMITS.wheel_speed_mps, LIMITS.accel_mps2, LIMITS.decel_mps2)
    assert traj.duration_s == pytest.approx(turn.duration + straight, abs=0.02 + 1e-2)
    assert check(traj) == []


def test_a_square_with_stops_takes_four_trapezoids_and_the_turns():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]], dtype=float)
    traj = time_polyline_with_stops(square, LIMITS, start_heading=0.0, end_heading=0.0)
    side = trapezoid_time(1.0, LIMITS.wheel_speed_mps, LIMITS.accel_mps2, LIMITS.decel_mps2)
    quarter = Trapezoid(
        math.pi / 2, LIMITS.yaw_rate_rps, LIMITS.yaw_accel_rps2, LIMITS.yaw_accel_rps2
    ).duration
    expected = 4 * side + 4 * quarter
    assert duration_with_stops(square, LIMITS, 0.0, 0.0) == pytest.approx(expected)
    assert expected <= traj.duration_s < expected + 0.02
    assert check(traj) == []
    for corner in square[1:4]:
        at = np.hypot(traj.x - corner[0], traj.y - corner[1]) < 1e-9
        assert np.any(at & (traj.v == 0.0))


def test_a_mission_of_many_laps_matches_timing_the_whole_path():
    t = np.linspace(-math.pi / 2, 3 * math.pi / 2, 401)
    lap = np.column_stack([1.5 * np.cos(t), 0.7 * np.sin(t)])
    first, last = np.array([[-1.0, -0.7], [0.0, -0.7]]), np.array([[0.0, -0.7], [1.0, -0.7]])
    count = 7
    mission = time_mission(first, lap, count, last, LIMITS, start_heading=0.0)
    whole = np.vstack([first[:-1], *[lap[:-1]] * count, lap[-1:], last[1:]])
    reference = time_path(whole, LIMITS, start_heading=0.0)
    lap_s = mission.repeat.rows * mission.dt_s
    assert mission.repeat.count == count - 4
    assert reference.duration_s <= mission.duration_s + 1e-9
    assert mission.duration_s <= reference.duration_s * (1.0 + mission.dt_s / (lap_s - 0.02)) + 0.02
    assert check(mission) == []
    few = time_mission(first, lap, 2, last, LIMITS, start_heading=0.0)
    assert few.repeat is None and check(few) == []
