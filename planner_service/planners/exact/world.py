"""The exact planner's configuration space: raw obstacles grown by the robot's radius, checked
exactly by the compiled kernels of :mod:`.exact_kernels`.

Every obstacle is grown by ``r + nudge``, where ``nudge`` is :data:`NUDGE` times the arena's
extent, and every check accepts a clearance down to ``-tol`` (:data:`TOLERANCE` of the extent):
tangent segments and arcs then touch their own grown obstacles without being rejected for
round-off, yet keep a true clearance of at least ``nudge - tol > 0`` from the real ones, so a
checker that counts touching as a collision (``geometry.cspace``) accepts them too.
The planner's optimum is the one among the grown obstacles: it exceeds the true optimum by at most
``nudge`` times the path's total turning angle. Lengths in metres, angles in radians.
"""

from __future__ import annotations

import bisect
import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from balancebot.planner_service.planners.exact import kernels
from balancebot.planner_service.planners.exact.tangents import TWO_PI, on_circle, wrap_angle

Point = tuple[float, float]

TOLERANCE = 1e-10
"""Slack of every clearance check, as a fraction of the arena's larger side."""

NUDGE = 1e-9
"""Extra growth of every obstacle, as a fraction of the arena's larger side (> TOLERANCE)."""


@dataclass(frozen=True)
class Scene:
    """The raw obstacles of a planning problem, in metres, before growing by the robot's radius.

    disks: ``((cx, cy), radius)`` of posts and circle obstacles.
    capsules: ``((ax, ay), (bx, by), radius)``: every point within ``radius`` of the segment
        ``a-b``, the convex hull of two equal disks (a closed gate, see :mod:`.exact`).
    polygons: vertices of simple polygon obstacles, either orientation.
    bounds: ``(xmin, ymin, xmax, ymax)`` of the arena; the whole footprint must stay inside.
    robot_radius: ``r``, the footprint's radius; 0 is a point robot.
    """

    disks: tuple[tuple[Point, float], ...] = ()
    capsules: tuple[tuple[Point, Point, float], ...] = ()
    polygons: tuple[tuple[Point, ...], ...] = ()
    bounds: tuple[float, float, float, float] = (0.0, 0.0, 1.0, 1.0)
    robot_radius: float = 0.0


def _turns(v: np.ndarray) -> np.ndarray:
    """Cross product of the edges into and out of each vertex of a closed polygon."""
    prev, nxt = np.roll(v, 1, axis=0), np.roll(v, -1, axis=0)
    return (v[:, 0] - prev[:, 0]) * (nxt[:, 1] - v[:, 1]) - (v[:, 1] - prev[:, 1]) * (
        nxt[:, 0] - v[:, 0]
    )


class CircleFreeSet:
    """Which parts of a circle of the graph are free: sub-arcs between sorted ``cuts``.

    Sub-arc ``k`` runs counter-clockwise from ``cuts[k]`` to ``cuts[k + 1]`` (the last one wraps
    to ``cuts[0] + 2 pi``) and is free or blocked as a whole. ``angle_tol`` (radians) is the
    check's tolerance at the arc's ends, so that a tangent point on a cut is not rejected.
    """

    def __init__(self, cuts: np.ndarray, blocked: np.ndarray, angle_tol: float) -> None:
        self.cuts = cuts.tolist()
        self.blocked = blocked.tolist()
        self.angle_tol = angle_tol
        self.fully_blocked = bool(blocked.all())
        self._any_blocked = bool(blocked.any())
        self._cuts2 = self.cuts + [c + TWO_PI for c in self.cuts]
        self._cum = [0, *itertools.accumulate(self.blocked + self.blocked)]

    def arc_free(self, start: float, sweep: float) -> bool:
        """Whether the counter-clockwise arc from ``start`` by ``sweep`` (< 2 pi) is free."""
        span = sweep - 2.0 * self.angle_tol
        if span <= 0.0 or not self._any_blocked:
            return True
        lo = (start + self.angle_tol) % TWO_PI
        first = (bisect.bisect_right(self.cuts, lo) - 1) % len(self.cuts)
        crossed = bisect.bisect_right(self._cuts2, lo + span) - bisect.bisect_right(self._cuts2, lo)
        return self._cum[first + crossed + 1] == self._cum[first]


class World:
    """A :class:`Scene` grown by ``r + nudge``, with exact point, segment and arc checks."""

    def __init__(self, scene: Scene) -> None:
        xmin, ymin, xmax, ymax = (float(v) for v in scene.bounds)
        extent = max(xmax - xmin, ymax - ymin, 1e-9)
        self.scene = scene
        self.tol = TOLERANCE * extent
        self.nudge = NUDGE * extent
        self.grow = float(scene.robot_radius) + self.nudge
        g = self.grow
        self.box = (xmin + g, ymin + g, xmax - g, ymax - g)
        self.disk_c = np.array([c for c, _ in scene.disks], dtype=float).reshape(-1, 2)
        self.disk_r = np.array([rad for _, rad in scene.disks], dtype=float) + g
        self.cap_a = np.array([a for a, _, _ in scene.capsules], dtype=float).reshape(-1, 2)
        self.cap_b = np.array([b for _, b, _ in scene.capsules], dtype=float).reshape(-1, 2)
        self.cap_r = np.array([rad for _, _, rad in scene.capsules], dtype=float) + g
        self.poly_vertices = [_counter_clockwise(v) for v in scene.polygons]
        self._lines = self._boundary_lines()
        self._circles = self._boundary_circles()
        verts = self.poly_vertices
        poly_first = np.cumsum([0] + [len(v) for v in verts]).astype(np.int64)
        poly_box = np.array(
            [[*v.min(axis=0) - g, *v.max(axis=0) + g] for v in verts], dtype=float
        ).reshape(-1, 4)
        self._analytic = (
            np.array(self.box),
            self.disk_c,
            self.disk_r,
            self.cap_a,
            self.cap_b,
            self.cap_r,
            np.concatenate([np.zeros((0, 2)), *verts]),
            poly_first,
            poly_box,
            g,
        )

    # ----- points -------------------------------------------------------------------------

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Distance ``(M,)`` from each point to the nearest grown obstacle or the shrunken wall
        (negative inside one)."""
        pts = np.ascontiguousarray(points, dtype=float).reshape(-1, 2)
        return kernels.point_clearance(pts, *self._analytic)

    def true_clearance(self, points: np.ndarray) -> np.ndarray:
        """:meth:`clearance` from the obstacles grown by ``r`` alone (without the nudge)."""
        return self.clearance(points) + self.nudge

    # ----- segments -----------------------------------------------------------------------

    def segments_ok(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        """Whether each segment ``p0[k] -> p1[k]`` keeps a clearance of at least ``-tol``."""
        p0 = np.ascontiguousarray(p0, dtype=float).reshape(-1, 2)
        p1 = np.ascontiguousarray(p1, dtype=float).reshape(-1, 2)
        return kernels.segments_ok(p0, p1, -self.tol, *self._analytic)

    def escape(self, point: Sequence[float]) -> tuple[float, float] | None:
        """``point`` moved out of the nudge band: a point of true clearance >= ``-tol`` that lies
        closer than ``nudge`` to an obstacle is pushed up the clearance's gradient until its
        clearance is >= 0 (at most ``nudge + tol`` away). None when that fails (the point is
        wedged between obstacles)."""
        p = np.asarray(point, dtype=float)
        h = 0.25 * self.nudge
        steps = np.array([[h, 0.0], [-h, 0.0], [0.0, h], [0.0, -h]])
        for _ in range(4):
            c = float(self.clearance(p)[0])
            if c >= 0.0:
                return (float(p[0]), float(p[1]))
            around = self.clearance(p + steps)
            grad = np.array([around[0] - around[1], around[2] - around[3]])
            norm = float(np.hypot(*grad))
            if norm == 0.0:
                return None
            p = p + (self.tol - c) * grad / norm
        return (float(p[0]), float(p[1])) if float(self.clearance(p)[0]) >= -self.tol else None

    # ----- circles ------------------------------------------------------------------------

    def circle_free_set(self, center: Sequence[float], radius: float) -> CircleFreeSet:
        """The free and blocked sub-arcs of the circle ``(center, radius)``, radius > 0.

        The cuts are every angle where the circle meets the boundary of a grown obstacle or of
        the shrunken arena (and the closest-approach angles, so that tangencies are cuts too);
        between two cuts the status is constant, so one clearance test at the middle decides it.
        """
        c = np.asarray(center, dtype=float)
        normals, offsets = self._lines
        raw = kernels.circle_cuts(
            c[0], c[1], radius, *self._circles, normals, offsets, 10.0 * self.tol
        )
        cuts = np.unique(wrap_angle(raw))
        if len(cuts) == 0:
            cuts = np.array([0.0])
        gaps = np.diff(np.concatenate([cuts, [cuts[0] + TWO_PI]]))
        mids = on_circle(
            np.broadcast_to(c, (len(cuts), 2)), np.full(len(cuts), radius), cuts + gaps / 2.0
        )
        blocked = self.clearance(mids) < -self.tol
        return CircleFreeSet(cuts, blocked, min(self.tol / radius, 1e-2))

    def _boundary_circles(self) -> tuple[np.ndarray, np.ndarray]:
        centers = [self.disk_c, self.cap_a, self.cap_b, *self.poly_vertices]
        radii = [self.disk_r, self.cap_r, self.cap_r]
        radii += [np.full(len(v), self.grow) for v in self.poly_vertices]
        return np.concatenate(centers).reshape(-1, 2), np.concatenate(radii)

    def _boundary_lines(self) -> tuple[np.ndarray, np.ndarray]:
        """Unit normals and offsets ``n . x = offset`` of every straight piece of boundary."""
        x0, y0, x1, y1 = self.box
        normals = [np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 1.0]])]
        offsets = [np.array([x0, x1, y0, y1])]
        ends = [(self.cap_a, self.cap_b, self.cap_r)]
        for v in self.poly_vertices:
            ends.append((v, np.roll(v, -1, axis=0), np.full(len(v), self.grow)))
        for a, b, rad in ends:
            t = b - a
            length = np.hypot(t[:, 0], t[:, 1])
            keep = length > 0.0
            n = np.stack([-t[keep, 1], t[keep, 0]], axis=1) / length[keep, None]
            base = np.sum(n * a[keep], axis=1)
            normals += [n, n]
            offsets += [base + rad[keep], base - rad[keep]]
        return np.concatenate(normals), np.concatenate(offsets)

    # ----- carriers -----------------------------------------------------------------------

    def carrier_disks(self) -> tuple[np.ndarray, np.ndarray]:
        """Centres ``(K, 2)`` and radii of the disks a shortest path may wind around: grown
        disks, capsule ends and the convex vertices of polygons, duplicates merged."""
        centers = [self.disk_c, self.cap_a, self.cap_b]
        radii = [self.disk_r, self.cap_r, self.cap_r]
        for v in self.poly_vertices:
            convex = v[_turns(v) > 0.0]
            centers.append(convex)
            radii.append(np.full(len(convex), self.grow))
        c = np.concatenate(centers).reshape(-1, 2)
        r = np.concatenate(radii)
        if len(r) == 0:
            return c, r
        key = np.round(np.column_stack([c, r]) / self.tol)
        _, first = np.unique(key, axis=0, return_index=True)
        first.sort()
        return c[first], r[first]


def _counter_clockwise(vertices: Sequence[Point]) -> np.ndarray:
    """The polygon's vertices ``(n, 2)``, counter-clockwise, without a repeated closing point."""
    v = np.asarray(vertices, dtype=float).reshape(-1, 2)
    if len(v) > 1 and np.array_equal(v[0], v[-1]):
        v = v[:-1]
    area2 = np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1])
    return v[::-1].copy() if area2 < 0.0 else v
