"""The pieces of an exact shortest path (segments and arcs) and its drivable polyline.

A robot that follows segments only cannot hug an arc, and a chord of the arc would cut into the
disk. So each arc is replaced by a *circumscribed* polyline: the tangent lines of the circle at
the sub-arc boundaries ``t_0 < t_1 < ... < t_m``, which meet at the vertices

    angle (t_i + t_(i+1)) / 2,   radius R / cos((t_(i+1) - t_i) / 2),

so every piece touches the circle at one point and stays outside it. The tangent segments before
and after the arc lie on the tangent lines at ``t_0`` and ``t_m``, so they simply extend to the
first and last vertex. Replacing a sub-arc of angle ``d`` costs ``2 R tan(d / 2)`` instead of
``R d``; the sub-division is chosen so that the whole polyline is at most ``1 + max_ratio`` times
the optimum. Each piece is then checked exactly; a piece that clips another obstacle (it strays
up to ``R (1 / cos(d / 2) - 1)`` outside the arc) has its sub-arcs halved until it is free.
Lengths in metres, angles in radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from balancebot.planner_service.planners.exact.world import World

Point = tuple[float, float]

MAX_SUBARC_RAD = math.pi / 3.0
"""Widest sub-arc a circumscribed piece replaces (its vertex then lies within 2 R)."""

MIN_SUBARC_RAD = 1e-7
"""Narrowest sub-arc refinement will make; below it the arc is reported as not drivable."""

_SHARE_OF_BUDGET = 0.9
"""Fraction of the allowed excess length given to the arcs (the rest absorbs round-off)."""


@dataclass(frozen=True)
class Segment:
    """A straight piece from ``start`` to ``end`` (metres)."""

    start: Point
    end: Point

    @property
    def length(self) -> float:
        return math.dist(self.start, self.end)


@dataclass(frozen=True)
class Arc:
    """A piece along the circle ``(center, radius)`` (metres) from ``start_angle`` by ``sweep``
    radians (positive counter-clockwise)."""

    center: Point
    radius: float
    start_angle: float
    sweep: float

    @property
    def length(self) -> float:
        return self.radius * abs(self.sweep)

    def point(self, offset: float) -> Point:
        """The point ``offset`` radians along the arc from its start (0 <= offset <= |sweep|)."""
        a = self.start_angle + math.copysign(offset, self.sweep)
        return (
            self.center[0] + self.radius * math.cos(a),
            self.center[1] + self.radius * math.sin(a),
        )


Piece = Segment | Arc


@dataclass(frozen=True)
class PolylineFailure:
    """Where no drivable polyline could be made: piece ``index``; for an arc, the sub-arc from
    ``lo`` to ``hi`` radians along it (None for a segment)."""

    index: int
    lo: float | None = None
    hi: float | None = None


def max_half_angle(excess_ratio: float) -> float:
    """The largest ``x`` in ``(0, MAX_SUBARC_RAD / 2]`` with ``tan(x) / x <= 1 + excess_ratio``."""
    if math.tan(MAX_SUBARC_RAD / 2.0) / (MAX_SUBARC_RAD / 2.0) <= 1.0 + excess_ratio:
        return MAX_SUBARC_RAD / 2.0
    lo, hi = 0.0, MAX_SUBARC_RAD / 2.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if math.tan(mid) / mid <= 1.0 + excess_ratio:
            lo = mid
        else:
            hi = mid
    return lo


def _initial_cuts(pieces: tuple[Piece, ...], max_ratio: float) -> dict[int, np.ndarray]:
    """Equal sub-arcs per arc, fine enough that the arcs' excess stays within the budget."""
    arcs = {k: p for k, p in enumerate(pieces) if isinstance(p, Arc)}
    total = sum(p.length for p in pieces)
    arc_total = sum(a.length for a in arcs.values())
    # Sharing the budget by arc length gives every arc the same ratio, >= max_ratio.
    ratio = _SHARE_OF_BUDGET * max_ratio * total / arc_total if arc_total > 0.0 else math.inf
    half = max_half_angle(ratio)
    cuts = {}
    for k, arc in arcs.items():
        m = max(1, math.ceil(abs(arc.sweep) / (2.0 * half)))
        cuts[k] = np.arange(m + 1) * (abs(arc.sweep) / m)
    return cuts


def _vertices(
    pieces: tuple[Piece, ...], cuts: dict[int, np.ndarray]
) -> tuple[list[Point], list[tuple[int, int]]]:
    """Polyline vertices and, for each, ``(arc piece, sub-arc)``, or ``(piece, -1)`` for a point
    of the path itself that ends that piece (``-1`` for the start)."""
    points: list[Point] = [pieces[0].start] if isinstance(pieces[0], Segment) else []
    tags: list[tuple[int, int]] = [(-1, -1)] * len(points)
    for k, piece in enumerate(pieces):
        if isinstance(piece, Segment):
            if k == len(pieces) - 1 or isinstance(pieces[k + 1], Segment):
                points.append(piece.end)
                tags.append((k, -1))
            continue
        t = cuts[k]
        mid = 0.5 * (t[:-1] + t[1:])
        rad = piece.radius / np.cos(0.5 * np.diff(t))
        ang = piece.start_angle + np.sign(piece.sweep or 1.0) * mid
        xs = piece.center[0] + rad * np.cos(ang)
        ys = piece.center[1] + rad * np.sin(ang)
        points += list(zip(xs.tolist(), ys.tolist(), strict=True))
        tags += [(k, i) for i in range(len(mid))]
    return points, tags


def _split(cuts: np.ndarray, subs: set[int]) -> np.ndarray:
    extra = [0.5 * (cuts[i] + cuts[i + 1]) for i in subs]
    return np.sort(np.concatenate([cuts, extra]))


def drivable_polyline(
    pieces: tuple[Piece, ...],
    world: World,
    max_ratio: float,
) -> tuple[tuple[Point, ...], PolylineFailure | None]:
    """The circumscribed polyline of the path, checked exactly against ``world``.

    Returns the points and None, or the last attempt and where it could not be made free.
    """
    cuts = _initial_cuts(pieces, max_ratio)
    while True:
        points, tags = _vertices(pieces, cuts)
        xy = np.asarray(points, dtype=float)
        bad = np.flatnonzero(~world.segments_ok(xy[:-1], xy[1:]))
        if len(bad) == 0:
            return tuple(points), None
        splits: dict[int, set[int]] = {}
        for s in bad.tolist():
            ends = [tag for tag in (tags[s], tags[s + 1]) if tag[1] >= 0]
            if not ends:
                return tuple(points), PolylineFailure(tags[s + 1][0])
            for k, i in ends:
                if cuts[k][i + 1] - cuts[k][i] < MIN_SUBARC_RAD:
                    return tuple(points), PolylineFailure(k, cuts[k][i], cuts[k][i + 1])
                splits.setdefault(k, set()).add(i)
        for k, subs in splits.items():
            cuts[k] = _split(cuts[k], subs)
