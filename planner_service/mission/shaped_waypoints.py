"""The time plan's waypoints: its shaped path (:mod:`.shaping`) simplified, each gate crossing
a ``cross`` waypoint, so that RTR and pursuit can drive a time plan too."""

from __future__ import annotations

import itertools

import numpy as np
import shapely

from balancebot.interface.plan import Waypoint
from balancebot.planner_service.mission.shaping import Shaped
from balancebot.scenario.model import Scenario

WAYPOINT_TOLERANCE_M = 0.01
"""The time plan's waypoints follow its shaped path within this, m (for RTR and pursuit)."""


def waypoints_of(
    scenario: Scenario, shaped: Shaped, parts
) -> tuple[list[Waypoint], tuple[int, int] | None]:
    """The time plan's waypoints: its shaped path simplified within
    :data:`WAYPOINT_TOLERANCE_M`, each gate crossing a ``cross`` waypoint, start and goal; and
    the ``[start, stop)`` range of the first of the lap's ``count`` copies (None: one lap)."""
    out = [Waypoint(*map(float, shaped.first[0]), kind="start")]
    out += _part_waypoints(shaped.first, shaped.crossings[0])
    block = None
    if shaped.lap is not None:
        lap = _part_waypoints(shaped.lap, shaped.crossings[1])
        block = (len(out), len(out) + len(lap))
        out += lap * parts.count

    out += _part_waypoints(shaped.last, shaped.crossings[2])
    goal = out.pop() if len(out) > 1 and out[-1].kind == "turn" else None
    end = shaped.last[-1] if goal is None else (goal.x, goal.y)
    out.append(Waypoint(float(end[0]), float(end[1]), kind="goal"))
    return out, block


def _part_waypoints(xy: np.ndarray, cross) -> list[Waypoint]:
    """``xy``'s simplified vertices after its first, with the crossings as ``cross``."""
    if len(xy) < 2:
        return []
    marks = {i: g for i, g in cross}
    cuts = sorted({0, len(xy) - 1, *marks})
    out: list[Waypoint] = []
    for a, b in itertools.pairwise(cuts):
        line = shapely.simplify(shapely.LineString(xy[a : b + 1]), WAYPOINT_TOLERANCE_M)
        for x, y in list(line.coords)[1:-1]:
            out.append(Waypoint(float(x), float(y)))
        x, y = xy[b]
        gate = marks.get(b)
        out.append(Waypoint(float(x), float(y), "cross" if gate else "turn", gate))
    return out
