"""A scenario's obstacles as plain shapes: the one description every model of them builds from.

Pure numpy (no shapely, no FCL), so the robot's light install builds the collision monitor
from it too. The shapes, in metres, uninflated:

- ``disks`` ``(N, 3)``: ``cx, cy, radius``: every gate's two posts first (left then right, in
  gate order), then the circle obstacles;
- ``bars`` ``(G, 5)``: ``ax, ay, bx, by, half_thickness``: gate ``i``'s bar from its right post
  to its left post (a closed gate is a wall; :data:`~balancebot.geometry.gates.BAR_HALF_THICKNESS`);
- ``polygons``: each polygon obstacle's ``(K, 2)`` vertices, as the scenario gives them;
- ``box``: the arena, ``(xmin, xmax, ymin, ymax)``;
- names for each disk, bar and polygon (``g1 left post``, ``g1 bar``, ``obstacles[3]``), for
  messages that say what was hit.

The shapely C-space and FCL world (:mod:`balancebot.geometry.obstacles`), the planner's smoother
(:mod:`balancebot.planner_service.mission.shaping`), the mission's clearance metrics and the
collision monitor all start here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from balancebot.geometry.gates import BAR_HALF_THICKNESS
from balancebot.scenario.model import CircleObstacle, Scenario


def _frozen(rows, width: int) -> np.ndarray:
    array = np.asarray(rows, dtype=float).reshape(-1, width)
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class ObstacleShapes:
    """The obstacles of one scenario as plain shapes (see the module's docstring)."""

    disks: np.ndarray
    disk_names: tuple[str, ...]
    bars: np.ndarray
    bar_names: tuple[str, ...]
    polygons: tuple[np.ndarray, ...]
    polygon_names: tuple[str, ...]
    box: tuple[float, float, float, float]

    @property
    def post_count(self) -> int:
        """The posts among :attr:`disks` (the first ``2 * gates`` rows)."""
        return 2 * len(self.bars)


def obstacle_shapes(scenario: Scenario) -> ObstacleShapes:
    """Every post, bar, obstacle and the arena box of ``scenario``."""
    disks, disk_names = [], []
    for g in scenario.gates:
        for side, post in (("left", g.left), ("right", g.right)):
            disks.append((*post, g.post_radius))
            disk_names.append(f"{g.name} {side} post")
    bars = [(*g.right, *g.left, BAR_HALF_THICKNESS) for g in scenario.gates]
    polygons, polygon_names = [], []
    for i, ob in enumerate(scenario.obstacles):
        if isinstance(ob, CircleObstacle):
            disks.append((*ob.center, ob.radius))
            disk_names.append(f"obstacles[{i}]")
        else:
            vertices = np.asarray(ob.vertices, dtype=float).reshape(-1, 2)
            vertices.setflags(write=False)
            polygons.append(vertices)
            polygon_names.append(f"obstacles[{i}]")
    a = scenario.arena
    return ObstacleShapes(
        disks=_frozen(disks, 3),
        disk_names=tuple(disk_names),
        bars=_frozen(bars, 5),
        bar_names=tuple(f"{g.name} bar" for g in scenario.gates),
        polygons=tuple(polygons),
        polygon_names=tuple(polygon_names),
        box=(a.xmin, a.xmax, a.ymin, a.ymax),
    )
