"""The racing line (issue 26: the path shaped for time): its timing is the planner's timing,
its gradient is the timing's, and the path it returns is faster, inside its corridor, and
holds its fixed nodes."""

from __future__ import annotations

import numpy as np
import pytest

from balancebot.model.limits import derive_limits
from balancebot.model.margins import planned_limits
from balancebot.planner_service.trajectory import racing_line as rl
from balancebot.planner_service.trajectory.obstacles import Obstacles, distance
from balancebot.planner_service.trajectory.path import path_geometry
from balancebot.planner_service.trajectory.timing import (
    HEADING_SMOOTHING_M,
    speed_caps,
    time_path,
)

LIMITS = planned_limits(derive_limits())
RADIUS = 0.12


def hairpin(n: int = 240) -> np.ndarray:
    """An open path 1 cm apart: a straight, a half turn of 0.3 m radius, a straight back."""
    s = np.linspace(0.0, 1.0, n)
    angle = np.clip((s - 0.3) / 0.4, 0.0, 1.0) * np.pi
    straight_in = np.clip(s, 0.0, 0.3)
    straight_out = np.clip(s - 0.7, 0.0, 0.3)
    x = straight_in + 0.3 * np.sin(angle) - straight_out
    y = 0.3 - 0.3 * np.cos(angle)
    return np.column_stack([x, y]) * 2.0


def loop(n: int = 400) -> np.ndarray:
    """A closed elliptic lap 1-2 cm apart (its last node its first)."""
    t = np.linspace(0.0, 2.0 * np.pi, n)
    return np.column_stack([1.0 * np.cos(t), 0.45 * np.sin(t)])


def half_ellipse(n: int = 250) -> np.ndarray:
    """An open path whose curvature changes everywhere (no two speed caps tie exactly, as they
    do on an exact arc, where the time has a kink)."""
    t = np.linspace(-0.5 * np.pi, 0.5 * np.pi, n)
    return np.column_stack([1.0 * np.cos(t), 0.45 * np.sin(t)])


@pytest.mark.parametrize("xy", [hairpin(), hairpin()[::-1] * [1.0, 0.7]])
def test_the_caps_are_the_timings_own(xy):
    caps = rl._Caps(xy, LIMITS, closed=False)
    expected = speed_caps(path_geometry(xy, HEADING_SMOOTHING_M), LIMITS)
    np.testing.assert_allclose(np.sqrt(caps.cap2), expected, rtol=1e-9)


def test_the_open_time_is_the_planned_trajectorys():
    xy = hairpin()
    assert rl.path_time(xy, LIMITS, closed=False) == pytest.approx(
        time_path(xy, LIMITS).duration_s, abs=0.03
    )


def test_a_closed_lap_is_timed_as_a_middle_lap_of_many():
    xy = loop()
    laps = np.vstack([xy[:-1]] * 5 + [xy[-1:]])
    lap = rl.path_time(xy, LIMITS, closed=True)
    many = time_path(laps, LIMITS).duration_s
    one = time_path(np.vstack([xy[:-1]] * 4 + [xy[-1:]]), LIMITS).duration_s
    assert many - one == pytest.approx(lap, abs=0.03)


@pytest.mark.parametrize("closed", [False, True])
def test_the_gradient_is_the_times(closed):
    xy = loop() if closed else half_ellipse()
    timing = rl._Timing(xy, LIMITS, closed)
    grad = timing.gradient()
    rng = np.random.default_rng(1)
    checked = 0
    for i in rng.choice(np.arange(5, len(xy) - 5), 12, replace=False):
        for axis in (0, 1):
            h = 1e-6
            up, down = xy.copy(), xy.copy()
            up[i, axis] += h
            down[i, axis] -= h
            fd = (rl.path_time(up, LIMITS, closed) - rl.path_time(down, LIMITS, closed)) / (2 * h)
            assert grad[i, axis] == pytest.approx(fd, rel=0.05, abs=2e-4)
            checked += 1
    assert checked == 24


def test_the_margin_grows_with_speed_and_lateral_acceleration():
    options = rl.RacingOptions()
    v = np.array([0.0, 0.5, LIMITS.wheel_speed_mps, 2.0])
    m = rl.margin(v, np.zeros(4), LIMITS, options)
    assert m[0] == options.margin_slow_m
    assert np.all(np.diff(m) >= 0.0) and m[1] > m[0]
    assert m[-1] == m[-2] == options.margin_fast_m
    turning = rl.margin(v[1:2], np.array([10.0]), LIMITS, options)
    assert m[1] < turning[0] <= options.margin_fast_m


def _post_course():
    """A hairpin round a post with room to cut inside and a wall beyond it."""
    post = Obstacles.build(circles=[(0.0, 0.6, 0.05)], box=(-1.0, 1.5, -0.6, 1.6))
    return [post]


def test_the_racing_line_is_faster_clear_and_holds_its_ends():
    xy = hairpin()
    sets = _post_course()
    which = np.zeros(len(xy), dtype=int)
    line = rl.racing_line(xy, sets, which, RADIUS, LIMITS, closed=False)
    assert line.time_s < line.start_time_s - 0.05
    assert line.time_s == pytest.approx(rl.path_time(line.xy, LIMITS, closed=False))
    np.testing.assert_allclose(line.xy[[0, -1]], xy[[0, -1]])
    d, _ = distance(line.xy, sets, which)
    # Every node keeps its margin at its speed (the corridor's sampling: 1 mm).
    assert np.all(d - RADIUS >= line.margins - 1e-3)


def test_a_closed_racing_line_stays_closed_and_holds_its_fixed_nodes():
    xy = loop()
    sets = [Obstacles.build(circles=[(0.0, 0.0, 0.1)], box=(-1.5, 1.5, -1.0, 1.0))]
    which = np.zeros(len(xy), dtype=int)
    held = list(range(10))
    line = rl.racing_line(xy, sets, which, RADIUS, LIMITS, closed=True, fixed=held)
    assert line.time_s <= line.start_time_s
    np.testing.assert_allclose(line.xy[-1], line.xy[0])
    np.testing.assert_allclose(line.xy[held], xy[held])
