"""The collision monitor's obstacles: a scenario's posts, bars, obstacles and walls as numpy
primitives, built once (the per-period check then needs nothing else)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from balancebot.geometry.shapes import obstacle_shapes
from balancebot.scenario.model import Scenario

WALLS: tuple[str, ...] = ("wall xmin", "wall xmax", "wall ymin", "wall ymax")


@dataclass(frozen=True, eq=False)
class MonitorObstacles:
    """A scenario's obstacles as numpy primitives (metres), for the footprint of ``radius``.

    circles ``(N, 3)``: cx, cy, radius (posts first, left then right in gate order, then the
    circle obstacles). segments ``(M, 5)``: ax, ay, bx, by, half thickness: the gates' bars
    first (bar ``i`` is gate ``i``'s, ``bar_count`` of them), then the polygon obstacles'
    edges, then the arena's four sides (a footprint inside the arena is as far from a side
    as from its wall). names: one per circle and segment, in that order.
    """

    circles: np.ndarray
    segments: np.ndarray
    bar_count: int
    radius: float
    names: tuple[str, ...]


def monitor_obstacles(scenario: Scenario) -> MonitorObstacles:
    """Every post, bar, obstacle and wall of ``scenario`` (bars are masked per check)."""
    shapes = obstacle_shapes(scenario)
    edges, edge_names = [], []
    for vertices, name in zip(shapes.polygons, shapes.polygon_names, strict=True):
        for a, b in zip(vertices, np.roll(vertices, -1, axis=0), strict=True):
            edges.append((*a, *b, 0.0))
            edge_names.append(name)
    xmin, xmax, ymin, ymax = shapes.box
    sides = (
        ((xmin, ymin), (xmin, ymax)),
        ((xmax, ymin), (xmax, ymax)),
        ((xmin, ymin), (xmax, ymin)),
        ((xmin, ymax), (xmax, ymax)),
    )
    edges += [(*p, *q, 0.0) for p, q in sides]
    segments = np.vstack([shapes.bars, np.asarray(edges, dtype=float).reshape(-1, 5)])
    return MonitorObstacles(
        circles=np.array(shapes.disks),
        segments=segments,
        bar_count=len(shapes.bars),
        radius=scenario.robot.radius,
        names=(*shapes.disk_names, *shapes.bar_names, *edge_names, *WALLS),
    )
