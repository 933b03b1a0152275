"""Obstacle distances, the elastic-band smoother and the choice of the fastest smoothing."""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from balancebot.model.limits import default_limits
from balancebot.planner_service.trajectory.checks import check
from balancebot.planner_service.trajectory.obstacles import Obstacles, distance
from balancebot.planner_service.trajectory.optimize import STOPS, crossing_points, fastest
from balancebot.planner_service.trajectory.path import path_geometry, resample
from balancebot.planner_service.trajectory.smoothing import (
    SmoothingOptions,
    gate_crossing,
    smooth_route,
)
from balancebot.planner_service.trajectory.stops import time_polyline_with_stops
from balancebot.planner_service.trajectory.timing import time_path

LIMITS = default_limits()
R = 0.1225
"""The report robot's footprint radius, m."""

SCENE = Obstacles.build(
    circles=[(1.0, 0.0, 0.02), (2.5, 1.0, 0.3)],
    capsules=[(0.0, 2.0, 1.0, 2.0, 0.05)],
    polygons=[[(3.0, 0.0), (4.0, 0.0), (4.0, 1.0), (3.5, 0.4), (3.0, 1.0)]],
    box=(-1.0, 5.0, -1.0, 3.0),
)


@pytest.mark.parametrize(
    ("point", "expected", "grad"),
    [
        ((1.5, 0.0), 0.48, (1.0, 0.0)),  # circle
        ((1.0, 0.01), -0.01, (0.0, 1.0)),  # inside the circle
        ((0.5, 2.3), 0.25, (0.0, 1.0)),  # capsule
        ((3.5, 0.1), -0.1, (0.0, -1.0)),  # inside the non-convex polygon, near its base
        ((3.5, 0.8), 0.2 / math.sqrt(0.61), None),  # in its notch, outside
        ((-0.9, -0.5), 0.1, (1.0, 0.0)),  # near the west wall
    ],
)
def test_signed_distance_of_each_kind(point, expected, grad):
    d, g = SCENE.distance(np.array([point]))
    assert d[0] == pytest.approx(expected, abs=1e-9)
    if grad is not None:
        assert g[0] == pytest.approx(grad)


@given(st.floats(-0.9, 4.9), st.floats(-0.9, 2.9))
def test_the_gradient_is_the_distances_slope(x, y):
    p = np.array([[x, y]])
    d, g = SCENE.distance(p)
    assert np.hypot(*g[0]) == pytest.approx(1.0)
    eps = 1e-6
    probe = np.array([[x + eps, y], [x - eps, y], [x, y + eps], [x, y - eps]])
    dp, _ = SCENE.distance(probe)
    slope = np.array([dp[0] - dp[1], dp[2] - dp[3]]) / (2 * eps)
    # On a surface or a ridge (two obstacles equally near) the slope is not defined.
    if abs(d[0]) > 1e-5 and np.hypot(*slope) > 1.0 - 1e-6:
        assert slope == pytest.approx(g[0], abs=1e-4)


def test_points_see_only_their_own_set():
    bar = Obstacles.build(capsules=[(0.0, 1.0, 2.0, 1.0, 0.0)])
    empty = Obstacles.build(box=(-5.0, 5.0, -5.0, 5.0))
    pts = np.array([[1.0, 0.9], [1.0, 0.9]])
    d, _ = distance(pts, [bar, empty], np.array([0, 1]))
    assert d[0] == pytest.approx(0.1) and d[1] == pytest.approx(4.0)


def clearance(xy: np.ndarray, obstacles: Obstacles) -> float:
    """Least distance of a 2 mm resampling of ``xy`` to the obstacles, less R (independent)."""
    d, _ = obstacles.distance(resample(xy, 0.002))
    return float(d.min()) - R


POST = Obstacles.build(circles=[(1.0, 0.0, 0.02)], box=(-0.5, 2.5, -1.0, 1.0))
_BEND = (R + 0.02) / math.sqrt(1.0 - (R + 0.02) ** 2)
HUGGING = np.array([[0.0, 0.0], [1.0, _BEND], [2.0, 0.0]])
"""A route bent over the post, both its segments tangent to the footprint's clearance."""


def test_a_route_hugging_a_post_becomes_smooth_clear_and_faster():
    assert clearance(HUGGING, POST) == pytest.approx(0.0, abs=1e-5)
    result = smooth_route(HUGGING, POST, R)
    assert result.ok, result.message
    assert clearance(result.xy, POST) >= 0.0
    assert result.min_clearance_m >= 0.0
    kappa = path_geometry(result.xy).kappa
    assert np.max(np.abs(kappa)) < 2.0  # the route's corner turns 0.5 rad in a point
    assert np.allclose(result.xy[[0, -1]], HUGGING[[0, -1]])
    timed = time_path(result.xy, LIMITS, start_heading=0.0)
    assert check(timed) == []
    stops = time_polyline_with_stops(HUGGING, LIMITS, start_heading=0.0)
    assert timed.duration_s < stops.duration_s


GATE_LEFT, GATE_RIGHT = (1.0, 0.4), (1.0, -0.4)
GATE = Obstacles.build(
    circles=[(*GATE_LEFT, 0.02), (*GATE_RIGHT, 0.02)], box=(-0.5, 2.5, -1.5, 1.5)
)


def test_a_crossing_stays_in_the_gates_clear_width_and_passes_it_forwards():
    route = np.array([[0.0, -0.8], [1.0, 0.0], [2.0, -0.8]])
    crossing = gate_crossing(1, GATE_LEFT, GATE_RIGHT, 0.02, R)
    result = smooth_route(route, GATE, R, crossings=[crossing])
    assert result.ok, result.message
    (point,) = crossing_points(result, [crossing])
    a, b = np.array(crossing.a), np.array(crossing.b)
    u = float(np.dot(point - a, b - a) / np.dot(b - a, b - a))
    assert 0.0 <= u <= 1.0
    cross = (b - a)[0] * (point - a)[1] - (b - a)[1] * (point - a)[0]
    assert abs(float(cross)) < 1e-9
    i = result.anchors[1]
    side = (result.xy - a) @ crossing.normal
    assert np.all(side[i - 5 : i] < 0.0) and np.all(side[i + 1 : i + 6] > 0.0)
    assert clearance(result.xy, GATE) >= 0.0


def test_gate_crossing_refuses_a_gate_too_narrow_for_the_footprint():
    with pytest.raises(ValueError, match="too narrow"):
        gate_crossing(1, (0.0, 0.1), (0.0, -0.1), 0.02, R)


def test_a_route_that_cannot_be_cleared_is_reported_not_returned():
    corridor = Obstacles.build(
        circles=[(1.0, 0.12, 0.02), (1.0, -0.12, 0.02)], box=(-0.5, 2.5, -0.3, 0.3)
    )
    result = smooth_route(np.array([[0.0, 0.0], [2.0, 0.0]]), corridor, R)
    assert not result.ok and result.xy is None
    assert "too close" in result.message and result.min_clearance_m < 0.0


def test_each_segment_is_kept_clear_of_its_own_set():
    bar = Obstacles.build(capsules=[(1.25, -0.3, 1.25, 0.3, 0.0)], box=(-1.0, 3.0, -1.0, 1.5))
    open_gate = Obstacles.build(box=(-1.0, 3.0, -1.0, 1.5))
    route = np.array([[0.0, 0.0], [1.0, 0.0], [1.25, 0.36], [2.0, 0.36]])
    sets = [open_gate, bar]
    result = smooth_route(route, sets, R, segment_sets=np.array([1, 0, 0]), fixed=[0, 1, 3])
    assert result.ok, result.message
    to_bar, _ = bar.distance(result.xy)
    assert np.all(to_bar[result.which == 1] >= R)
    assert np.any(to_bar[result.which == 0] < R)  # past the vertex the bar is no obstacle
    everywhere = smooth_route(route, bar, R, fixed=[0, 1, 3])
    if everywhere.ok:
        assert clearance(everywhere.xy, bar) >= 0.0


def course(laps: int = 3) -> tuple[np.ndarray, list, Obstacles]:
    """A two-gate loop around a central block, ``laps`` times: about 7 m a lap."""
    block = [(-0.8, -0.2), (0.8, -0.2), (0.8, 0.2), (-0.8, 0.2)]
    south = ((0.0, -0.25), (0.0, -0.95))  # passed towards +x
    north = ((0.0, 0.25), (0.0, 0.95))  # passed towards -x
    posts = [(*p, 0.02) for gate in (south, north) for p in gate]
    obstacles = Obstacles.build(circles=posts, polygons=[block], box=(-1.6, 1.6, -1.2, 1.2))
    lap = [
        (0.0, -0.6),
        (1.0, -0.6),
        (1.25, 0.0),
        (1.0, 0.6),
        (0.0, 0.6),
        (-1.0, 0.6),
        (-1.25, 0.0),
        (-1.0, -0.6),
    ]
    route = [(-0.5, -0.6), *lap * laps, (0.0, -0.6), (0.5, -0.6)]
    crossings = []
    for i, p in enumerate(route):
        if p == (0.0, -0.6):
            crossings.append(gate_crossing(i, *south, 0.02, R))
        elif p == (0.0, 0.6):
            crossings.append(gate_crossing(i, *north, 0.02, R))
    return np.array(route), crossings, obstacles


def test_a_three_lap_course_smooths_fast_and_clear():
    route, crossings, obstacles = course()
    assert 20.0 < np.sum(np.hypot(*np.diff(route, axis=0).T)) < 24.0
    smooth_route(route, obstacles, R, crossings=crossings)  # warm the caches
    began = time.perf_counter()
    result = smooth_route(route, obstacles, R, crossings=crossings)
    elapsed = time.perf_counter() - began
    assert result.ok, result.message
    assert elapsed < 1.0  # ~0.1 s on an idle core; generous for a shared machine
    assert clearance(result.xy, obstacles) >= 0.0
    timed = time_path(result.xy, LIMITS, start_heading=0.0)
    assert check(timed) == []
    assert timed.duration_s < time_polyline_with_stops(route, LIMITS, 0.0).duration_s


def test_a_closed_lap_smooths_without_a_seam():
    route, crossings, obstacles = course(1)
    loop = np.vstack([route[1:9], route[1:2]])
    south, north = crossings[0], crossings[1]
    gates = [replace(south, vertex=0), replace(north, vertex=4)]
    result = smooth_route(loop, obstacles, R, crossings=gates, closed=True)
    assert result.ok, result.message
    assert np.allclose(result.xy[0], result.xy[-1])
    assert clearance(result.xy, obstacles) >= 0.0
    # The heading runs on smoothly across the seam: unwrapping one lap after another.
    theta = path_geometry(np.vstack([result.xy, result.xy[1:]])).theta
    assert np.max(np.abs(np.diff(theta))) < 0.2


def test_fastest_keeps_the_quickest_candidate_and_never_loses_to_stops():
    route, crossings, obstacles = course(1)
    best = fastest(route, obstacles, R, LIMITS, 0.0, crossings=crossings, radii=(0.15, 0.5))
    assert best.trajectory.duration_s == min(best.durations.values())
    assert best.durations[STOPS] >= best.trajectory.duration_s
    assert best.choice != STOPS and best.smooth.ok
    assert check(best.trajectory) == []
    assert set(best.durations) == {STOPS, "r*=0.15", "r*=0.5"}


def test_stronger_smoothing_settles_on_wider_turns():
    peaks = []
    for radius in (0.1, 0.3, 0.8):
        result = smooth_route(HUGGING, POST, R, options=SmoothingOptions(turn_radius_m=radius))
        assert result.ok, result.message
        peaks.append(float(np.max(np.abs(path_geometry(result.xy).kappa))))
    assert peaks[0] > peaks[1] > peaks[2]
