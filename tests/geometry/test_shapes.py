"""One description of the obstacles: every model of them is built from obstacle_shapes."""

from __future__ import annotations

import numpy as np
import pytest

from balancebot.controller.mission.path_metrics import post_disks
from balancebot.controller.tracking.monitor_obstacles import monitor_obstacles
from balancebot.geometry.obstacles import mission_obstacles
from balancebot.geometry.shapes import obstacle_shapes
from balancebot.scenario import catalog
from balancebot.scenario.loader import load_scenario
from balancebot.scenario.model import CircleObstacle, PolygonObstacle


@pytest.mark.parametrize("name", catalog.names())
def test_every_model_has_the_same_disks_bars_and_polygons(name):
    try:
        scenario = load_scenario(name)
    except Exception:  # a scenario shipped to show a refusal
        pytest.skip(f"{name} does not load")
    shapes = obstacle_shapes(scenario)
    circles = [o for o in scenario.obstacles if isinstance(o, CircleObstacle)]
    polygons = [o for o in scenario.obstacles if isinstance(o, PolygonObstacle)]
    assert len(shapes.disks) == 2 * len(scenario.gates) + len(circles) == len(shapes.disk_names)
    assert len(shapes.bars) == len(scenario.gates) and len(shapes.polygons) == len(polygons)
    assert shapes.post_count == 2 * len(scenario.gates)
    np.testing.assert_array_equal(post_disks(scenario), shapes.disks)
    np.testing.assert_array_equal(mission_obstacles(scenario).disks, shapes.disks)
    monitor = monitor_obstacles(scenario)
    np.testing.assert_array_equal(monitor.circles, shapes.disks)
    np.testing.assert_array_equal(monitor.segments[: monitor.bar_count], shapes.bars)
    edges = sum(len(p) for p in shapes.polygons)
    assert len(monitor.segments) == len(shapes.bars) + edges + 4
    assert monitor.names[: len(shapes.disks)] == shapes.disk_names


def test_the_shapes_are_read_only_and_named():
    scenario = load_scenario("task4-gates-3laps")
    shapes = obstacle_shapes(scenario)
    with pytest.raises(ValueError):
        shapes.disks[0, 0] = 1.0
    first = scenario.gates[0]
    assert shapes.disk_names[:2] == (f"{first.name} left post", f"{first.name} right post")
    assert tuple(shapes.disks[0]) == (*first.left, first.post_radius)
    assert shapes.bar_names[0] == f"{first.name} bar"
    assert tuple(shapes.bars[0, :4]) == (*first.right, *first.left)
