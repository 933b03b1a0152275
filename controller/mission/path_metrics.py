"""The clearance of a driven path, kept up as it is driven.

:class:`ClearanceField` builds the scenario's obstacle geometry once (an STRtree over the
posts and circles, as centre points with their radii, and the polygons) and gives the exact
clearance of the footprint disk at many points at once, looking only at the geometry near each
point: the nearest geometry by distance bounds the answer, and only geometry within that bound
plus the largest radius can beat it. Kept up along a path, only the geometry that could beat
the least clearance so far is looked at (:meth:`ClearanceField.min_over`).
Laps are counted point by point by :mod:`.gate_scoring`.
Pure (numpy and shapely); :func:`min_clearance` is the least clearance over a whole path.
"""

from __future__ import annotations

import math

import numpy as np
import shapely

from balancebot.geometry.shapes import obstacle_shapes
from balancebot.scenario.model import Scenario

_EPS = 1e-9


def post_disks(scenario: Scenario) -> np.ndarray:
    """(cx, cy, r) of every post and circle obstacle."""
    return obstacle_shapes(scenario).disks


class ClearanceField:
    """The clearance, m, from the footprint disk to the nearest post or obstacle of
    ``scenario`` (negative: overlapping it), at any points; geometry built once."""

    def __init__(self, scenario: Scenario) -> None:
        self.robot_radius = scenario.robot.radius
        disks = post_disks(scenario)
        polygons = [shapely.Polygon(v) for v in obstacle_shapes(scenario).polygons]
        self._geoms = np.array([*shapely.points(disks[:, :2]), *polygons], dtype=object)
        self._radii = np.concatenate([disks[:, 2], np.zeros(len(polygons))])
        self._r_max = float(self._radii.max()) if len(self._radii) else 0.0
        self._tree = shapely.STRtree(self._geoms) if len(self._geoms) else None

    def at(self, xy: np.ndarray) -> np.ndarray:
        """Clearance at each row of ``xy`` (n x 2); +inf where there is nothing at all."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if self._tree is None or not len(xy):
            return np.full(len(xy), math.inf)
        points = shapely.points(xy)
        (_, nearest), gap = self._tree.query_nearest(
            points, return_distance=True, all_matches=False
        )
        best = gap - self._radii[nearest]  # a bound: the nearest geometry's surface distance
        reach = np.maximum(best, 0.0) + self._r_max + _EPS
        near_point, near_geom = self._tree.query(points, predicate="dwithin", distance=reach)
        surface = shapely.distance(points[near_point], self._geoms[near_geom])
        np.minimum.at(best, near_point, surface - self._radii[near_geom])
        return best - self.robot_radius

    def min_over(self, xy: np.ndarray, below: float = math.inf) -> float:
        """``min(below, least clearance over the points)``.

        With a finite ``below`` (the least clearance so far) only the geometry that could beat
        it is looked at: within ``below`` + the robot's radius + the largest post radius.
        """
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if not math.isfinite(below) or self._tree is None:
            values = self.at(xy)
            return min(below, float(values.min())) if len(values) else below
        points = shapely.points(xy)
        reach = max(below, 0.0) + self.robot_radius + self._r_max + _EPS
        near_point, near_geom = self._tree.query(points, predicate="dwithin", distance=reach)
        if not len(near_point):
            return below
        surface = shapely.distance(points[near_point], self._geoms[near_geom])
        return min(below, float(np.min(surface - self._radii[near_geom])) - self.robot_radius)


def min_clearance(xy: np.ndarray, scenario: Scenario) -> float:
    """Least distance, m, from the footprint disk at any of ``xy`` to a post or an obstacle."""
    return ClearanceField(scenario).min_over(xy)
