"""The mission's obstacles as plain 2-D shapes, shared by the shapely and FCL models.

Both :mod:`balancebot.geometry.cspace` and :mod:`balancebot.geometry.world` build from this,
which builds from the one plain description of :mod:`balancebot.geometry.shapes` (the planner's
smoother, the metrics and the collision monitor start there too), so none can disagree about
what an obstacle is:

- every gate's two posts (disks of the gate's ``post_radius``), whether the gate is open or not;
- a closed gate's bar: the rectangle of half-thickness :data:`BAR_HALF_THICKNESS` whose mid-line
  joins the post centres;
- circle obstacles (disks) and polygon obstacles (simple polygons, exact).

The arena boundary is not an obstacle here; each model treats it on its own. Lengths in metres.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
import shapely
from shapely.geometry import Polygon

from balancebot.geometry.gates import BAR_HALF_THICKNESS, Gate, make_gate
from balancebot.geometry.shapes import obstacle_shapes
from balancebot.scenario.model import Scenario

MIN_SEGMENT_LENGTH = 1e-12
"""Metres below which both models check a segment as the footprint at its start point."""


@dataclass(frozen=True, eq=False)
class MissionObstacles:
    """The raw (uninflated) obstacles of a scenario, before any gate is opened.

    ``disks`` is an ``(N, 3)`` read-only array of ``(cx, cy, radius)`` rows: the posts of every
    gate first (left then right, in gate order), then the circle obstacles. ``polygons`` holds the
    polygon obstacles, ``bars`` each gate's bar rectangle by gate name, ``gates`` the resolved
    gates in mission order.
    """

    gates: tuple[Gate, ...]
    disks: np.ndarray
    polygons: tuple[Polygon, ...]
    bars: Mapping[str, Polygon]

    def check_gate_names(self, names: Iterable[str]) -> frozenset[str]:
        """``names`` as a frozenset; raises ``ValueError`` naming any gate the mission lacks."""
        chosen = frozenset(names)
        unknown = chosen - self.bars.keys()
        if unknown:
            raise ValueError(f"unknown gate(s): {', '.join(sorted(unknown))}")
        return chosen

    def closed_set(self, closed_gates: Iterable[str] | None) -> frozenset[str]:
        """The closed gates: every gate when ``closed_gates`` is None, else the names given."""
        if closed_gates is None:
            return frozenset(self.bars)
        return self.check_gate_names(closed_gates)


def bar_corners(gate: Gate) -> np.ndarray:
    """The four corners ``(4, 2)`` of a closed gate's bar, in order around the rectangle."""
    left, right = np.asarray(gate.left), np.asarray(gate.right)
    offset = BAR_HALF_THICKNESS * np.asarray(gate.normal)
    return np.array([left + offset, left - offset, right - offset, right + offset])


def mission_obstacles(scenario: Scenario) -> MissionObstacles:
    """Collect the scenario's obstacles; raises ``ValueError`` on a polygon that is not simple.

    The loader already rejects non-simple polygons; the check here keeps hand-built scenarios
    from silently giving the two models different shapes.
    """
    gates = tuple(make_gate(spec, scenario.robot.radius) for spec in scenario.gates)
    shapes = obstacle_shapes(scenario)
    polygons: list[Polygon] = []
    for vertices, name in zip(shapes.polygons, shapes.polygon_names, strict=True):
        polygon = Polygon(vertices)
        if not polygon.is_valid or polygon.area <= 0.0:
            raise ValueError(f"{name}: not a simple polygon with an area")
        polygons.append(shapely.normalize(polygon))
    disks = shapes.disks
    bars = MappingProxyType({g.name: Polygon(bar_corners(g)) for g in gates})
    return MissionObstacles(gates=gates, disks=disks, polygons=tuple(polygons), bars=bars)
