"""The tracking room a replan keeps from the obstacles put down after the plan (:mod:`.replan`).

The course a replan rejoins keeps the plan's clearance (the planning clearance, at least
:data:`~.clearance.TRACKING_MARGIN_M` where it fits) from every obstacle of the world it was
shaped for, the added ones too. The connector from the robot to the course and a detour's legs
are new: checked only against the bare footprint they run tangent to an obstacle the robot has
just stopped in front of, and the tracker's error (a few centimetres) then touches it. So they
keep the same room from the added obstacles, or, from a robot already nearer than that (a stop
a few centimetres short of the obstacle), come no nearer than the robot is.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from balancebot.planner_service.trajectory.obstacles import Obstacles
from balancebot.scenario.model import CircleObstacle

SLACK_M = 2e-3
"""Tolerance of the check, m: a path from a robot nearer than the margin may run level with
it (a detour planned for a footprint widened by a millimetre less than the robot has)."""


@dataclass(frozen=True, eq=False)
class TrackingRoom:
    """The room ``margin_m`` (m) the footprint of radius ``radius`` (m) keeps from
    ``obstacles`` (the added ones: circles and polygons, m)."""

    obstacles: tuple
    radius: float
    margin_m: float

    @cached_property
    def _bodies(self) -> Obstacles:
        """The added obstacles as one distance field, built once per replan."""
        circles = [(*o.center, o.radius) for o in self.obstacles if isinstance(o, CircleObstacle)]
        polygons = [o.vertices for o in self.obstacles if not isinstance(o, CircleObstacle)]
        return Obstacles.build(circles, (), polygons)

    def gaps(self, xy) -> np.ndarray:
        """Per point of ``xy`` ((n, 2) m), the footprint's distance to the nearest added
        obstacle, m (infinite with none; negative inside one)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if not self.obstacles or len(xy) == 0:
            return np.full(len(xy), np.inf)
        return self._bodies.distance(xy)[0] - self.radius

    def needed(self, start) -> float:
        """The room a path from ``start`` ((x, y) m) keeps: the margin, or as little as the
        robot has there when it is nearer, m."""
        return min(self.margin_m, float(self.gaps(np.asarray(start, dtype=float))[0]))

    def keeps(self, xy) -> bool:
        """``xy`` ((n, 2) m, from the robot) keeps :meth:`needed` all along."""
        if not self.obstacles:
            return True
        gaps = self.gaps(xy)
        return bool(gaps.min() >= min(self.margin_m, gaps[0]) - SLACK_M)


NO_ROOM = TrackingRoom((), 0.0, 0.0)
"""No obstacle added: nothing more to keep."""
