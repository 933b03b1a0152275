"""Post-processing of a leg's polyline: line-of-sight shortcutting, then the report's pruning.

Every change is accepted only when the new segment passes the exact segment check given by the
caller (``segment_free(p, q)``: the whole footprint stays clear along ``p -> q``), so a path that
was free stays free. Lengths in metres, angles in radians.

Shortcutting pulls the string over the whole leg: a greedy line-of-sight pass keeps only the
vertices that block the view, then rounds of corner cutting replace each corner by the longest
free chord across it (found by bisection) and the line-of-sight pass runs again. A grid path's
corners sit one cell off the obstacles; the cut chords end up touching them, so the polyline
converges on the taut path (tangent segments and arcs hugged from outside) within a fraction of
a percent.

Pruning is the report's rule: drop a vertex where the heading turns by less than 0.5 rad, here
only when the segment that replaces it is still free.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

Point = tuple[float, float]
SegmentFree = Callable[[Point, Point], bool]


@dataclass(frozen=True)
class PostprocessOptions:
    """How hard to pull the string.

    min_turn_rad: the report's pruning threshold: vertices turning less than this go (radians).
    max_rounds: most rounds of corner cutting.
    rel_tolerance: stop when a round shortens the polyline by less than this fraction.
    min_gain_m: leave a corner alone when even the deepest cut would save less (metres).
    bisection_steps: bisection steps when searching the longest free chord across a corner.
    """

    min_turn_rad: float = 0.5
    max_rounds: int = 4
    rel_tolerance: float = 5e-4
    min_gain_m: float = 1e-3
    bisection_steps: int = 5


DEFAULT_OPTIONS = PostprocessOptions()


def polyline_length(points: Sequence[Point]) -> float:
    """Total length in metres."""
    return sum(math.dist(points[i], points[i + 1]) for i in range(len(points) - 1))


def without_repeats(points: Sequence[Point], eps: float = 1e-12) -> list[Point]:
    """The polyline with consecutive coincident vertices merged (the last point is kept)."""
    out = [points[0]]
    for p in points[1:]:
        if math.dist(p, out[-1]) > eps:
            out.append(p)
        else:
            out[-1] = p
    return out


def without_straight_runs(points: Sequence[Point]) -> list[Point]:
    """Drop vertices in the middle of a straight run (a grid path's steps in one direction).

    The merged segment is the union of the two it replaces, so it is free when they were.
    """
    out = [points[0]]
    for i in range(1, len(points) - 1):
        a, v, b = out[-1], points[i], points[i + 1]
        ux, uy, wx, wy = v[0] - a[0], v[1] - a[1], b[0] - v[0], b[1] - v[1]
        cross, dot = ux * wy - uy * wx, ux * wx + uy * wy
        if dot > 0.0 and abs(cross) <= 1e-12 * math.hypot(ux, uy) * math.hypot(wx, wy):
            continue
        out.append(v)
    out.append(points[-1])
    return out


def line_of_sight(points: Sequence[Point], free: SegmentFree) -> list[Point]:
    """Greedy shortcut: from each kept vertex, go straight to the last one still in view."""
    out = [points[0]]
    i, n = 0, len(points)
    while i < n - 1:
        j = i + 1
        while j + 1 < n and free(points[i], points[j + 1]):
            j += 1
        out.append(points[j])
        i = j
    return out


def _cut(v: Point, toward: Point, t: float) -> Point:
    return (v[0] + t * (toward[0] - v[0]), v[1] + t * (toward[1] - v[1]))


def cut_corners(
    points: Sequence[Point], free: SegmentFree, steps: int, min_gain_m: float = 0.0
) -> list[Point]:
    """Replace each corner ``a, v, b`` by ``a, u, w, b`` with the longest free chord ``u w``.

    ``u`` and ``w`` lie on the old segments at the same fraction ``t <= 1/2`` of their length
    from ``v``, so ``a -> u`` and ``w -> b`` are parts of free segments; only the chord needs
    checking. Bisection on ``t`` finds the chord that just touches an obstacle. Corners where
    even ``t = 1/2`` would save less than ``min_gain_m`` metres are kept without a check.
    """
    out = [points[0]]
    for i in range(1, len(points) - 1):
        a, v, b = out[-1], points[i], points[i + 1]
        deepest = 0.5 * (math.dist(a, v) + math.dist(v, b)) - math.dist(
            _cut(v, a, 0.5), _cut(v, b, 0.5)
        )
        t = _longest_free_fraction(a, v, b, free, steps) if deepest >= min_gain_m else 0.0
        if t > 0.0:
            out += [_cut(v, a, t), _cut(v, b, t)]
        else:
            out.append(v)
    out.append(points[-1])
    return out


def _longest_free_fraction(a: Point, v: Point, b: Point, free: SegmentFree, steps: int) -> float:
    lo, hi = 0.0, 0.5
    if free(_cut(v, a, hi), _cut(v, b, hi)):
        return hi
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        if free(_cut(v, a, mid), _cut(v, b, mid)):
            lo = mid
        else:
            hi = mid
    return lo


def shortcut(
    points: Sequence[Point], free: SegmentFree, options: PostprocessOptions = DEFAULT_OPTIONS
) -> list[Point]:
    """Pull the string: line of sight, then corner cutting until it stops paying."""
    path = line_of_sight(without_straight_runs(without_repeats(points)), free)
    length = polyline_length(path)
    for _ in range(options.max_rounds):
        if len(path) < 3:
            break
        cut = cut_corners(path, free, options.bisection_steps, options.min_gain_m)
        candidate = line_of_sight(cut, free)
        new_length = polyline_length(candidate)
        if new_length > length:
            break
        gain = length - new_length
        path, length = candidate, new_length
        if gain <= options.rel_tolerance * length:
            break
    return path


def heading_change(a: Point, v: Point, b: Point) -> float:
    """Absolute turn in radians, in [0, pi], at ``v`` on the way ``a -> v -> b``."""
    h1 = math.atan2(v[1] - a[1], v[0] - a[0])
    h2 = math.atan2(b[1] - v[1], b[0] - v[0])
    return abs((h2 - h1 + math.pi) % (2.0 * math.pi) - math.pi)


def prune(
    points: Sequence[Point], free: SegmentFree, min_turn_rad: float = DEFAULT_OPTIONS.min_turn_rad
) -> list[Point]:
    """The report's pruning: drop a vertex that turns less than ``min_turn_rad`` when the
    segment joining its neighbours is free. One pass, first to last, as in the report."""
    out = [points[0]]
    for i in range(1, len(points) - 1):
        a, v, b = out[-1], points[i], points[i + 1]
        if heading_change(a, v, b) < min_turn_rad and free(a, b):
            continue
        out.append(v)
    out.append(points[-1])
    return out


def postprocess(
    points: Sequence[Point], free: SegmentFree, options: PostprocessOptions = DEFAULT_OPTIONS
) -> list[Point]:
    """Shortcut, then prune: the polyline the robot is asked to drive for one leg."""
    if len(points) < 3:
        return list(points)
    return prune(shortcut(points, free, options), free, options.min_turn_rad)
