"""The collision monitor's obstacles: a scenario's posts, bars, obstacles and walls as numpy
primitives, built once (the per-period check then needs nothing else)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from balancebot.geometry.gates import BAR_HALF_THICKNESS, make_gate
from balancebot.scenario.model import CircleObstacle, Scenario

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
    gates = [make_gate(spec, scenario.robot.radius) for spec in scenario.gates]
    circles, names = [], []
    for g in gates:
        for side, post in (("left", g.left), ("right", g.right)):
            circles.append((*post, g.post_radius))
            names.append(f"{g.name} {side} post")
    segments = [(*g.right, *g.left, BAR_HALF_THICKNESS) for g in gates]
    segment_names = [f"{g.name} bar" for g in gates]
    for i, ob in enumerate(scenario.obstacles):
        if isinstance(ob, CircleObstacle):
            circles.append((*ob.center, ob.radius))
            names.append(f"obstacles[{i}]")
            continue
        vertices = ob.vertices
        for a, b in zip(vertices, vertices[1:] + vertices[:1], strict=True):
            segments.append((*a, *b, 0.0))
            segment_names.append(f"obstacles[{i}]")
    a = scenario.arena
    sides = (
        ((a.xmin, a.ymin), (a.xmin, a.ymax)),
        ((a.xmax, a.ymin), (a.xmax, a.ymax)),
        ((a.xmin, a.ymin), (a.xmax, a.ymin)),
        ((a.xmin, a.ymax), (a.xmax, a.ymax)),
    )
    segments += [(*p, *q, 0.0) for p, q in sides]
    return MonitorObstacles(
        circles=np.asarray(circles, dtype=float).reshape(-1, 3),
        segments=np.asarray(segments, dtype=float).reshape(-1, 5),
        bar_count=len(gates),
        radius=scenario.robot.radius,
        names=(*names, *segment_names, *WALLS),
    )
