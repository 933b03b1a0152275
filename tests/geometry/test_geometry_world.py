"""The FCL world on hand-computed cases: posts, bars, circles, polygons, walls, gate toggling."""

from __future__ import annotations

import math

import pytest

from balancebot.geometry.world import FclWorld
from balancebot.scenario.model import (
    Arena,
    CircleObstacle,
    GateSpec,
    PolygonObstacle,
    Pose,
    RobotSpec,
    Scenario,
)

R = 0.1
L_SHAPE = ((0.0, 0.0), (1.0, 0.0), (1.0, 0.2), (0.2, 0.2), (0.2, 1.0), (0.0, 1.0))
GATE = GateSpec("g", (0.0, 0.5), (0.0, -0.5), 0.02)


def scenario(radius=R, gates=(), obstacles=()) -> Scenario:
    arena = Arena(-2.0, 2.0, -2.0, 2.0)
    return Scenario(
        "t", arena, RobotSpec(2 * radius), Pose(0, 0), Pose(0, 0), gates, (), 1, obstacles
    )


def test_post_clearance_is_exact_and_contact_collides():
    world = FclWorld(scenario(gates=(GATE,)), closed_gates=[])
    assert world.clearance(0.4, 0.5) == pytest.approx(0.4 - 0.02 - R, abs=1e-9)
    assert not world.disk_collides(0.0, 0.5 + 0.02 + R + 1e-4)
    assert world.disk_collides(0.0, 0.5 + 0.02 + R - 1e-4)
    assert world.clearance(0.0, 0.5) == 0.0


def test_gate_bar_follows_open_and_close():
    world = FclWorld(scenario(gates=(GATE,)))
    assert world.closed_gates == frozenset({"g"})
    crossing = ((-0.5, 0.0), (0.5, 0.0))
    assert world.segment_collides(*crossing)
    assert world.clearance(-0.3, 0.0) == pytest.approx(0.3 - 0.001 - R, abs=1e-9)
    world.set_gate_open("g", True)
    assert world.closed_gates == frozenset()
    assert not world.segment_collides(*crossing)
    nearest_post = math.hypot(0.3, 0.5) - 0.02 - R
    assert world.clearance(-0.3, 0.0) == pytest.approx(nearest_post, abs=1e-9)
    assert world.segment_collides((-0.5, 0.5), (0.5, 0.5))  # the posts stay
    world.set_closed_gates(["g"])
    assert world.segment_collides(*crossing)
    with pytest.raises(ValueError, match="nope"):
        world.set_gate_open("nope", True)


def test_circle_and_non_convex_polygon():
    obstacles = (CircleObstacle((-1.0, -1.0), 0.3), PolygonObstacle(L_SHAPE))
    world = FclWorld(scenario(obstacles=obstacles))
    assert world.clearance(-1.0, -0.4) == pytest.approx(0.6 - 0.3 - R, abs=1e-9)
    assert world.clearance(0.6, 0.6) == pytest.approx(0.4 - R, abs=1e-9)  # in the notch
    assert not world.disk_collides(0.6, 0.6)
    assert world.disk_collides(0.6, 0.25)  # over the lower arm
    assert world.segment_collides((0.6, 0.6), (-0.5, 0.6))  # through the vertical arm


def test_footprint_wholly_inside_an_obstacle_collides():
    big = PolygonObstacle(((-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)))
    world = FclWorld(scenario(obstacles=(big,)))
    assert world.disk_collides(0.0, 0.0)
    assert world.segment_collides((-0.2, 0.0), (0.2, 0.0))
    assert world.clearance(0.0, 0.0) == 0.0


def test_arena_walls():
    world = FclWorld(scenario())
    assert world.clearance(1.5, 0.0) == pytest.approx(0.5 - R, abs=1e-9)
    assert world.disk_collides(1.95, 0.0)
    assert world.disk_collides(3.0, 3.0)  # outside, beyond a corner
    assert world.segment_collides((0.0, 0.0), (1.95, 1.0))
    assert not world.segment_collides((0.0, 0.0), (1.85, 1.0))


def test_point_robot_and_zero_length_segments():
    world = FclWorld(scenario(radius=0.0, obstacles=(PolygonObstacle(L_SHAPE),)))
    assert world.radius == 0.0
    assert world.clearance(0.5, 0.6) == pytest.approx(0.3, abs=1e-9)
    assert not world.disk_collides(0.5, 0.2 + 1e-6)
    assert world.disk_collides(0.5, 0.1)
    assert world.segment_collides((0.5, 0.5), (0.5, 0.5)) is False
    assert world.segment_collides((0.5, 0.1), (0.5, 0.1)) is True
    assert world.segment_collides((0.5, 0.5), (0.5, 0.15))


def test_path_collides_reports_the_first_bad_segment():
    world = FclWorld(scenario(obstacles=(CircleObstacle((0.0, 0.0), 0.3),)))
    square = [(-1.0, -1.0), (-1.0, 1.0), (1.0, 1.0), (1.0, -1.0)]
    assert world.path_collides(square) is None
    assert world.path_collides([*square, (-1.0, 1.0)]) == 3  # the diagonal back
    assert world.path_collides([(0.0, 0.0)]) == 0
    assert world.path_collides([(1.0, 1.0)]) is None
