"""Post-processing: shortcutting keeps every segment free and converges on the taut path;
pruning follows the report's 0.5 rad rule without ever giving up freedom."""

from __future__ import annotations

import itertools
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from balancebot.geometry.cspace import ConfigurationSpace
from balancebot.interface.plan import PlanOptions
from balancebot.planner_service.mission.postprocess import (
    heading_change,
    line_of_sight,
    polyline_length,
    postprocess,
    prune,
    shortcut,
    without_straight_runs,
)
from balancebot.planner_service.mission.sequencing import mission_legs
from balancebot.planner_service.planners.astar_planner import GridLegPlanner
from balancebot.scenario.loader import load_scenario
from balancebot.scenario.model import Arena, CircleObstacle, Pose, RobotSpec, Scenario


def _disks_free(disks: list[tuple[float, float, float]]):
    """Analytic segment check against disks (centre, radius): free when strictly outside."""

    def free(p, q) -> bool:
        for cx, cy, rad in disks:
            dx, dy = q[0] - p[0], q[1] - p[1]
            L2 = dx * dx + dy * dy
            t = 0.0 if L2 == 0 else min(1.0, max(0.0, ((cx - p[0]) * dx + (cy - p[1]) * dy) / L2))
            if math.hypot(p[0] + t * dx - cx, p[1] + t * dy - cy) <= rad:
                return False
        return True

    return free


def _detour_length(a, b, c, rad) -> float:
    """Shortest path from a to b round a disk (centre c, radius rad): tangent, arc, tangent."""
    da, db = math.dist(a, c), math.dist(b, c)
    ta, tb = math.sqrt(da * da - rad * rad), math.sqrt(db * db - rad * rad)
    angle = math.acos(((a[0] - c[0]) * (b[0] - c[0]) + (a[1] - c[1]) * (b[1] - c[1])) / (da * db))
    arc = angle - math.acos(rad / da) - math.acos(rad / db)
    return ta + tb + rad * arc


def _staircase(a, b, c, rad, cell: float) -> list[tuple[float, float]]:
    """A grid-like path from a to b passing above the disk: up, across, down in cell steps."""
    top = c[1] + rad + 2 * cell
    pts = [a]
    for y in np.arange(a[1] + cell, top, cell):
        pts.append((a[0], float(y)))
    for x in np.arange(a[0] + cell, b[0], cell):
        pts.append((float(x), top))
    for y in np.arange(top - cell, b[1], -cell):
        pts.append((b[0], float(y)))
    pts.append(b)
    return pts


def test_single_disk_detour_converges_on_tangent_arc_tangent() -> None:
    a, b, c, rad = (-1.0, 0.0), (1.0, 0.0), (0.0, 0.0), 0.4
    free = _disks_free([(c[0], c[1], rad)])
    raw = _staircase(a, b, c, rad, 0.01)
    assert all(free(p, q) for p, q in itertools.pairwise(raw))
    path = shortcut(raw, free)
    optimum = _detour_length(a, b, c, rad)
    assert path[0] == a and path[-1] == b
    assert all(free(p, q) for p, q in itertools.pairwise(path))
    assert optimum <= polyline_length(path) <= 1.003 * optimum


def test_shortcut_on_the_real_configuration_space() -> None:
    r = 0.1
    scenario = Scenario(
        name="one-disk",
        arena=Arena(-2, 2, -2, 2),
        robot=RobotSpec(2 * r),
        start=Pose(-1, 0),
        goal=Pose(1, 0),
        obstacles=(CircleObstacle((0.0, 0.0), 0.3),),
    )
    space = ConfigurationSpace(scenario)
    raw = _staircase((-1.0, 0.0), (1.0, 0.0), (0.0, 0.0), 0.3 + r, 0.01)
    assert space.path_free(raw)
    path = postprocess(raw, space.segment_free)
    optimum = _detour_length((-1.0, 0.0), (1.0, 0.0), (0.0, 0.0), 0.3 + r)
    assert space.path_free(path)
    assert optimum <= polyline_length(path) <= 1.005 * optimum
    assert len(path) < len(raw) / 10


def test_line_of_sight_keeps_only_the_blocking_corner() -> None:
    free = _disks_free([(0.5, 0.5, 0.3)])
    # Round the disk by its lower-right corner: (1, 0) is needed, the others are not.
    raw = [(0.0, 0.0), (0.5, 0.0), (1.0, 0.0), (1.0, 0.5), (1.0, 1.0)]
    assert line_of_sight(raw, free) == [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)]


def test_straight_runs_merge_and_corners_stay() -> None:
    raw = [(0.0, 0.0), (0.01, 0.0), (0.02, 0.0), (0.03, 0.01), (0.04, 0.02), (0.04, 0.03)]
    assert without_straight_runs(raw) == [(0.0, 0.0), (0.02, 0.0), (0.04, 0.02), (0.04, 0.03)]


def test_heading_change() -> None:
    assert math.isclose(heading_change((0, 0), (1, 0), (1, 1)), math.pi / 2)
    assert math.isclose(heading_change((0, 0), (1, 0), (2, 0)), 0.0, abs_tol=1e-15)
    assert math.isclose(heading_change((0, 0), (1, 0), (0, 1e-9)), math.pi, rel_tol=1e-6)
    assert math.isclose(heading_change((0, 0), (1, 0), (2, -1)), math.pi / 4)


def test_prune_drops_gentle_turns_and_keeps_sharp_ones() -> None:
    free = _disks_free([])
    gentle = [(0.0, 0.0), (1.0, 0.1), (2.0, 0.0)]  # turns by about 0.2 rad
    sharp = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)]  # turns by pi / 2
    assert prune(gentle, free) == [(0.0, 0.0), (2.0, 0.0)]
    assert prune(sharp, free) == sharp


def test_prune_keeps_a_gentle_turn_that_an_obstacle_needs() -> None:
    free = _disks_free([(1.0, -0.05, 0.1)])
    gentle = [(0.0, 0.0), (1.0, 0.1), (2.0, 0.0)]
    assert free(gentle[0], gentle[1]) and free(gentle[1], gentle[2])
    assert prune(gentle, free) == gentle


_disk = st.tuples(st.floats(-0.8, 0.8), st.floats(-0.8, 0.8), st.floats(0.05, 0.3))


@settings(max_examples=40, deadline=None)
@given(st.lists(_disk, max_size=6), st.integers(0, 2**32 - 1))
def test_postprocess_keeps_freedom_ends_and_never_lengthens(disks, seed) -> None:
    free = _disks_free(disks)
    rng = np.random.default_rng(seed)
    # A random free polyline: a random walk that only takes free steps.
    pts = [(-1.0, -1.0)]
    if not free(pts[0], pts[0]):
        return
    for _ in range(60):
        step = tuple(np.clip(np.asarray(pts[-1]) + rng.normal(0, 0.15, 2), -1.0, 1.0))
        if free(pts[-1], step):
            pts.append(step)
    if len(pts) < 3:
        return
    short = shortcut(pts, free)
    pruned = prune(short, free)
    for path in (short, pruned):
        assert path[0] == pts[0] and path[-1] == pts[-1]
        assert all(free(p, q) for p, q in itertools.pairwise(path))
    assert polyline_length(pruned) <= polyline_length(short) + 1e-12
    assert polyline_length(short) <= polyline_length(pts) + 1e-12


def test_on_real_astar_legs_each_stage_is_free_and_no_longer() -> None:
    scenario = load_scenario("task4-gates-3laps")
    grid = GridLegPlanner(scenario, PlanOptions())
    base = ConfigurationSpace(scenario)
    for leg in mission_legs(scenario)[:9]:
        if leg.gate_pass:
            continue
        space = base.with_closed_gates(leg.closed_gates)
        raw = list(grid.plan_leg(leg.start, leg.goal, leg.closed_gates, 1.0).points)
        short = shortcut(raw, space.segment_free)
        pruned = prune(short, space.segment_free)
        assert space.path_free(short) and space.path_free(pruned)
        assert polyline_length(pruned) <= polyline_length(short) <= polyline_length(raw)
        assert pruned[0] == leg.start and pruned[-1] == leg.goal
