"""Vectorised signed distance and its gradient for many points at once (pure numpy).

An :class:`Obstacles` set holds discs (posts, circle obstacles), capsules (a segment with a
radius: a closed gate's bar between its posts), polygons (convex or not: the distance to their
edges, negative inside by the even-odd rule) and the arena box (the distance to the nearest
wall, positive inside). :meth:`Obstacles.distance` gives, for each of N points, the signed
distance to the nearest obstacle surface (m, negative inside one) and the unit gradient of that
distance (the direction that clears it fastest). A footprint disk of radius ``R`` centred at a
point is clear when the distance is at least ``R``.

Different parts of a path may see different sets (a gate's bar is an obstacle only until the
gate is passed): :func:`distance` takes a list of sets and each point's index into it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


def _to_segments(px: np.ndarray, py: np.ndarray, seg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, M) offsets (dx, dy) from the closest points of M segments ``(ax, ay, bx, by)``."""
    ax, ay = seg[None, :, 0], seg[None, :, 1]
    ex, ey = seg[None, :, 2] - ax, seg[None, :, 3] - ay
    length2 = np.maximum(ex * ex + ey * ey, 1e-300)
    dx, dy = px[:, None] - ax, py[:, None] - ay
    u = np.clip((dx * ex + dy * ey) / length2, 0.0, 1.0)
    return dx - u * ex, dy - u * ey


def _unit(dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """(N, 2) unit vectors; a zero vector (a point on a centre line) gets +x."""
    norm = np.hypot(dx, dy)
    safe = norm > 1e-12
    scale = np.where(safe, 1.0 / np.where(safe, norm, 1.0), 0.0)
    return np.column_stack([np.where(safe, dx * scale, 1.0), dy * scale])


@dataclass(frozen=True, eq=False)
class Obstacles:
    """One set of obstacles (module docstring); build with :meth:`build`."""

    circles: np.ndarray
    """(n, 3) discs ``(cx, cy, r)``, m."""
    capsules: np.ndarray
    """(n, 5) segments ``(ax, ay, bx, by, r)`` with a radius, m."""
    polygons: tuple[np.ndarray, ...]
    """Each polygon's (k, 4) edges ``(ax, ay, bx, by)``, m."""
    box: tuple[float, float, float, float] | None
    """Arena ``(xmin, xmax, ymin, ymax)``, m, or None."""

    @classmethod
    def build(
        cls,
        circles: Sequence[tuple[float, float, float]] = (),
        capsules: Sequence[tuple[float, float, float, float, float]] = (),
        polygons: Sequence[Sequence[tuple[float, float]]] = (),
        box: tuple[float, float, float, float] | None = None,
    ) -> Obstacles:
        """A set from discs, capsules, polygons (vertex lists, either orientation) and a box."""
        edges = []
        for poly in polygons:
            v = np.asarray(poly, dtype=float)
            if v.ndim != 2 or v.shape[1] != 2 or len(v) < 3:
                raise ValueError("a polygon needs at least three (x, y) vertices")
            edges.append(np.hstack([v, np.roll(v, -1, axis=0)]))
        return cls(
            np.asarray(circles, dtype=float).reshape(-1, 3),
            np.asarray(capsules, dtype=float).reshape(-1, 5),
            tuple(edges),
            None if box is None else tuple(float(b) for b in box),
        )

    def distance(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(d, grad) for (N, 2) ``points``: signed distance (m) and its (N, 2) unit gradient."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        best = np.full(len(p), np.inf)
        grad = np.tile([1.0, 0.0], (len(p), 1))
        for d, g in self._candidates(p):
            closer = d < best
            best = np.where(closer, d, best)
            grad[closer] = g[closer]
        return best, grad

    def _candidates(self, p: np.ndarray):
        rows = np.arange(len(p))
        px, py = p[:, 0], p[:, 1]
        if len(self.circles):
            dx = px[:, None] - self.circles[None, :, 0]
            dy = py[:, None] - self.circles[None, :, 1]
            dist = np.sqrt(dx * dx + dy * dy) - self.circles[None, :, 2]
            j = np.argmin(dist, axis=1)
            yield dist[rows, j], _unit(dx[rows, j], dy[rows, j])
        if len(self.capsules):
            dx, dy = _to_segments(px, py, self.capsules)
            dist = np.sqrt(dx * dx + dy * dy) - self.capsules[None, :, 4]
            j = np.argmin(dist, axis=1)
            yield dist[rows, j], _unit(dx[rows, j], dy[rows, j])
        for edges in self.polygons:
            yield _polygon(px, py, rows, edges)
        if self.box is not None:
            yield self._walls(p)

    def _walls(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xmin, xmax, ymin, ymax = self.box
        walls = np.column_stack([p[:, 0] - xmin, xmax - p[:, 0], p[:, 1] - ymin, ymax - p[:, 1]])
        normals = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
        j = np.argmin(walls, axis=1)
        return walls[np.arange(len(p)), j], normals[j]


def _polygon(
    px: np.ndarray, py: np.ndarray, rows: np.ndarray, e: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance (negative inside, by the even-odd rule) to one polygon's edges ``e``."""
    dx, dy = _to_segments(px, py, e)
    dist = np.sqrt(dx * dx + dy * dy)
    j = np.argmin(dist, axis=1)
    # Even-odd rule: count the edges a ray from the point towards +x crosses.
    ay, by = e[None, :, 1], e[None, :, 3]
    straddles = (ay > py[:, None]) != (by > py[:, None])
    with np.errstate(divide="ignore", invalid="ignore"):
        cross_x = e[None, :, 0] + (py[:, None] - ay) * (e[None, :, 2] - e[None, :, 0]) / (by - ay)
    inside = np.count_nonzero(straddles & (px[:, None] < cross_x), axis=1) % 2 == 1
    sign = np.where(inside, -1.0, 1.0)
    return sign * dist[rows, j], sign[:, None] * _unit(dx[rows, j], dy[rows, j])


def distance(
    points: np.ndarray,
    sets: Sequence[Obstacles],
    which: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(d, grad) of each point against its own set ``sets[which[i]]`` (all set 0 if None)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if which is None or len(sets) == 1:
        return sets[0].distance(p)
    d, grad = np.empty(len(p)), np.empty((len(p), 2))
    for k, obstacles in enumerate(sets):
        mask = which == k
        if mask.any():
            d[mask], grad[mask] = obstacles.distance(p[mask])
    return d, grad
