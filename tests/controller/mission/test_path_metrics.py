"""The driven path's clearance, kept up as it is driven: exact, from geometry built once, and a
MissionMetrics whose memory does not grow with the run."""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from balancebot.controller.mission.path_metrics import ClearanceField
from balancebot.controller.mission.report import MissionMetrics
from balancebot.scenario.model import (
    Arena,
    CircleObstacle,
    GateSpec,
    PolygonObstacle,
    Pose,
    RobotSpec,
    Scenario,
)

GATE = GateSpec("g1", left=(0.6, 0.3), right=(0.6, -0.3), post_radius=0.02)


def scenario(obstacles=(), gates=(GATE,), width: float = 0.245) -> Scenario:
    return Scenario(
        name="metrics",
        arena=Arena(-10.0, 10.0, -10.0, 10.0),
        robot=RobotSpec(width),
        start=Pose(0.0, 0.0, 0.0),
        goal=Pose(0.0, 0.0),
        gates=gates,
        obstacles=tuple(obstacles),
    )


def brute_force(xy: np.ndarray, world: Scenario) -> np.ndarray:
    """Every point against every post and obstacle: the definition, slowly."""
    best = np.full(len(xy), math.inf)
    for g in world.gates:
        for cx, cy in (g.left, g.right):
            best = np.minimum(best, np.hypot(xy[:, 0] - cx, xy[:, 1] - cy) - g.post_radius)
    for ob in world.obstacles:
        if isinstance(ob, CircleObstacle):
            d = np.hypot(xy[:, 0] - ob.center[0], xy[:, 1] - ob.center[1]) - ob.radius
        else:
            d = shapely.distance(shapely.Polygon(ob.vertices), shapely.points(xy))
        best = np.minimum(best, d)
    return best - world.robot.radius


coordinate = st.floats(-3.0, 3.0)
circles = st.builds(CircleObstacle, st.tuples(coordinate, coordinate), st.floats(0.001, 0.8))
triangles = st.tuples(coordinate, coordinate, st.floats(0.05, 1.0)).map(
    lambda c: PolygonObstacle(((c[0], c[1]), (c[0] + c[2], c[1]), (c[0], c[1] + c[2])))
)


@settings(max_examples=150, deadline=None)
@given(
    obstacles=st.lists(st.one_of(circles, triangles), max_size=12),
    points=st.lists(st.tuples(coordinate, coordinate), min_size=1, max_size=30),
    width=st.sampled_from([0.0, 0.245]),
)
def test_clearance_is_exactly_the_brute_force_minimum(obstacles, points, width):
    world = scenario(obstacles, width=width)
    xy = np.asarray(points)
    field = ClearanceField(world)
    expected = brute_force(xy, world)
    assert field.at(xy) == pytest.approx(expected, abs=1e-9)
    # Batch after batch, each looking only at what could beat the least so far.
    least = math.inf
    for batch in np.array_split(xy, 3):
        least = field.min_over(batch, least)
    assert least == pytest.approx(float(expected.min()), abs=1e-9)


def test_nothing_to_hit_is_infinitely_clear():
    assert ClearanceField(scenario(gates=())).min_over(np.zeros((3, 2))) == math.inf


class _Truth:
    def __init__(self, t: float, x: float, y: float) -> None:
        self.t, self.x, self.y, self.theta, self.pitch = t, x, y, 0.0, 0.0


class _CircleRig:
    """Drives round a circle of 1 m through the gate (along +x at its centre), 0.01 s a period."""

    def __init__(self) -> None:
        self.t = -0.05
        self.step()

    def step(self) -> None:
        self.t += 0.01
        a = 0.5 * self.t
        x, y = 0.6 + math.sin(a), 1.0 - math.cos(a)
        self.truth = _Truth(self.t, x, y)
        self.pose = (x, y, a)


def test_the_obstacle_geometry_is_built_once_however_many_batches(monkeypatch):
    polygons = [PolygonObstacle(((3.0 + i, 3.0), (3.5 + i, 3.0), (3.0 + i, 3.5))) for i in range(5)]
    made = []
    real = shapely.Polygon

    def counted(*args, **kwargs):
        made.append(args)
        return real(*args, **kwargs)

    monkeypatch.setattr(shapely, "Polygon", counted)
    metrics = MissionMetrics(scenario(polygons), batch=16)
    rig = _CircleRig()
    for _ in range(16 * 5):  # five batches
        rig.step()
        metrics.add(rig)
    assert metrics.min_clearance_m < math.inf
    assert len(made) == len(polygons)


def test_metrics_memory_does_not_grow_with_the_run():
    metrics = MissionMetrics(scenario(), batch=64)
    rig = _CircleRig()

    def drive(periods: int) -> None:
        for _ in range(periods):
            rig.step()
            metrics.add(rig)

    drive(2_000)
    tracemalloc.start()
    try:
        before = tracemalloc.take_snapshot()
        drive(20_000)  # 200 s of robot time: 10,000 samples
        after = tracemalloc.take_snapshot()
    finally:
        tracemalloc.stop()
    grown = sum(stat.size_diff for stat in after.compare_to(before, "filename"))
    assert grown < 50_000, f"{grown} bytes more after 20,000 periods"
    summary = metrics.summary()
    assert summary["laps_completed"] >= 10  # 0.5 rad/s for 220 s: 17 turns, each a lap
    assert summary["odometry_drift_m"] == pytest.approx(0.0, abs=1e-12)
