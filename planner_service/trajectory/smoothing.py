"""Turn a polyline route into a smooth path that stays clear, so it can be driven fast.

The shortest route hugs the obstacles at the footprint's clearance and turns at its vertices,
where a timed trajectory must nearly stop. This is an elastic band (Quinlan & Khatib 1993) on
a dense resampling of the route, with implicit steps of the bending-plus-tension energy

    E(p) = ∫ |p''|² ds + λ ∫ |p'|² ds,    λ = 1 / r*²,

whose free turns settle at a radius of about ``r*`` (a circle of radius r minimises
2π/r + λ 2πr at r = 1/√λ): ``SmoothingOptions.turn_radius_m`` is the smoothing strength. Each
iteration solves one sparse linear system for all points (x and y together):

    (W + τ A) p_new = W q,    A = 2 (D2ᵀD2 / h⁴ + λ D1ᵀD1 / h²),  τ = step · r*⁴,

where ``q`` holds the constrained targets and ``W`` their weights: every point is pulled to
where it was (weight 1: the proximal step), a point closer than ``R`` to an obstacle to its
projection out along the distance gradient, a *crossing* point to the line of its gate (a
penalty on its normal offset only, so it slides along the gate: a gate may be crossed anywhere
in its clear width, the segment between its posts shrunk by their radius and ``R``), and a
fixed point to its place. Points move along the path's normals only (a stiff penalty holds their
tangential place: sliding, they would bunch where a sharp turn then looks cheap), each by at most
its free distance in one step (so that it cannot jump across an obstacle), and a contact is
released when the smoothing pulls it outward (an active set). Every few iterations each stretch
between anchors (fixed and crossing points) is resampled evenly. ``pass_m`` of arc before and
after each crossing the path must be ``pass_m / 2`` from the gate line, on the right side (a
real pass, in the gate's direction, at 30° or steeper).

The result is hard-projected once more, refined by a cubic-spline midpoint between each pair of
points (the timing takes headings from chords), and verified on a fine resampling (every
segment split in four): every sample at least ``R + step/2`` from every obstacle of its set, so
that the polyline between samples is clear by ``R`` (the distance is 1-Lipschitz). A path that
fails is reported, never returned.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from balancebot.planner_service.trajectory.band import (
    Band,
    Solver,
    polyline_margin,
    refine,
    stiffness,
)
from balancebot.planner_service.trajectory.obstacles import Obstacles, distance

WATCH_M = 0.05
"""Points farther than this beyond the clearance (less how far they moved since the last full
distance pass) are not measured: they cannot have come close."""


@dataclass(frozen=True)
class Crossing:
    """Route vertex ``vertex`` must stay on the segment ``a``-``b`` (m): a gate's clear width.

    ``a`` is the end on the robot's left as it passes, so the pass runs along ``rot90(b - a)``
    (README: the gate normal); the path must cross the line that way.
    """

    vertex: int
    a: tuple[float, float]
    b: tuple[float, float]

    @property
    def normal(self) -> np.ndarray:
        """Unit direction of the pass."""
        a, b = np.asarray(self.a, dtype=float), np.asarray(self.b, dtype=float)
        return np.array([a[1] - b[1], b[0] - a[0]]) / np.hypot(*(b - a))


def gate_crossing(
    vertex: int,
    left: tuple[float, float],
    right: tuple[float, float],
    post_radius: float,
    clearance: float,
) -> Crossing:
    """The crossing of a gate with posts at ``left``, ``right`` for a footprint ``clearance``."""
    lp, rp = np.asarray(left, dtype=float), np.asarray(right, dtype=float)
    width = float(np.hypot(*(rp - lp)))
    inset = post_radius + clearance
    if width < 2.0 * inset:
        raise ValueError(f"the gate's clear width {width - 2 * post_radius:.3f} m is too narrow")
    u = (rp - lp) / width
    a, b = lp + inset * u, rp - inset * u
    return Crossing(vertex, (float(a[0]), float(a[1])), (float(b[0]), float(b[1])))


@dataclass(frozen=True)
class SmoothingOptions:
    """How hard and how finely to smooth."""

    turn_radius_m: float = 0.4
    """r*, the radius free turns settle at: the smoothing strength, m."""
    spacing_m: float = 0.02
    """Spacing of the dense path, m."""
    iterations: int = 30
    """Elastic-band iterations."""
    step: float = 0.2
    """τ / r*⁴: how far each implicit step smooths (dimensionless)."""
    margin_m: float = 0.004
    """Clearance kept beyond ``R`` while smoothing, m (the final check needs ``spacing/16``:
    half the gap of its samples on the refined path)."""
    resample_every: int = 5
    """Iterations between the even resamplings of each stretch between anchors."""
    pass_m: float = 0.10
    """Arc length, m, before and after a crossing over which the path must get half of it
    clear of the gate line on the correct side: a real pass, at 30° to the line or steeper."""

    def __post_init__(self) -> None:
        for name in ("turn_radius_m", "spacing_m", "step", "pass_m"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if self.iterations < 0 or self.resample_every < 1 or self.margin_m < 0.0:
            raise ValueError("iterations >= 0, resample_every >= 1 and margin_m >= 0 please")


@dataclass(frozen=True, eq=False)
class SmoothResult:
    """A smoothed path, or why there is none."""

    ok: bool
    message: str
    xy: np.ndarray | None
    """(n, 2) smooth path at half ``spacing_m``, m (None when not ok); a closed path repeats
    its first point at the end."""
    anchors: dict[int, int] = field(default_factory=dict)
    """Route vertex -> index in ``xy`` of each fixed and crossing vertex."""
    min_clearance_m: float = -math.inf
    """Least (signed distance - R) over the fine resampling, m."""
    which: np.ndarray | None = None
    """(n,) obstacle-set index of each point of ``xy``."""


def _densify(route: np.ndarray, sets_of_segments: np.ndarray, spacing: float, closed: bool):
    d = np.diff(route, axis=0)
    n = np.maximum(1, np.ceil(np.hypot(d[:, 0], d[:, 1]) / spacing - 1e-9)).astype(int)
    seg = np.repeat(np.arange(len(d)), n)
    first = np.concatenate([[0], np.cumsum(n)])
    u = (np.arange(len(seg)) - first[seg]) / n[seg]
    p = route[seg] + u[:, None] * d[seg]
    which = sets_of_segments[seg]
    if not closed:
        p, which = np.vstack([p, route[-1:]]), np.append(which, sets_of_segments[-1])
    return p, which, first


def _band(route, sets, segment_sets, crossings, fixed, closed, spacing, pass_m) -> tuple:
    route = np.asarray(route, dtype=float)
    if route.ndim != 2 or route.shape[1] != 2 or len(route) < 2:
        raise ValueError("route must be an (n >= 2, 2) array")
    if closed and np.hypot(*(route[0] - route[-1])) > 1e-9:
        raise ValueError("a closed route must end where it starts")
    k = len(route)
    segs = np.zeros(k - 1, dtype=int) if segment_sets is None else np.asarray(segment_sets)
    if segs.shape != (k - 1,) or segs.min() < 0 or segs.max() >= len(sets):
        raise ValueError(f"segment_sets must hold {k - 1} indices into the {len(sets)} sets")
    p, which, first = _densify(route, segs, spacing, closed)
    n = len(p)
    index = {j: int(first[j]) % n for j in range(k)} if closed else dict(enumerate(first))
    if fixed is None:
        fixed = () if closed else (0, k - 1)
    is_fixed = np.zeros(n, dtype=bool)
    is_fixed[[int(index[j]) for j in fixed]] = True
    crossing = {int(index[c.vertex]): c for c in crossings}
    anchors = np.array(sorted({int(index[j]) for j in fixed} | set(crossing)), dtype=int)
    used = {j: int(index[j]) for j in (*fixed, *(c.vertex for c in crossings))}
    sides = _sides(crossing, n, closed, max(1, round(pass_m / spacing)), 0.5 * pass_m)
    return Band(p, which, is_fixed, crossing, anchors, closed, sides), used


def _sides(crossing: dict, n: int, closed: bool, k: int, offset: float) -> np.ndarray:
    """Half-planes: ``k`` points before each crossing behind its line by ``offset``, after it
    beyond."""
    rows = []
    for i, c in crossing.items():
        normal, a = c.normal, np.asarray(c.a, dtype=float)
        for j, sign in ((i - k, -1.0), (i + k, 1.0)):
            if not closed and not 0 <= j < n:
                continue
            rows.append((j % n, *(sign * normal), sign * float(normal @ a) + offset))
    return np.array(rows, dtype=float).reshape(-1, 4)


def _bubbled(p: np.ndarray, new_p: np.ndarray, free: np.ndarray, least: float) -> np.ndarray:
    """``new_p`` with each point's move cut to its free distance (at least ``least``): a big
    implicit step must not jump a point across an obstacle it has not touched yet."""
    move = new_p - p
    length = np.hypot(move[:, 0], move[:, 1])
    limit = np.maximum(free, least)
    scale = np.where(length > limit, limit / np.maximum(length, 1e-300), 1.0)
    return p + scale[:, None] * move


PUSH_SPREAD = 15
"""Refined points over which a push out of an obstacle tapers off on each side (a tent, so
the pushed path has no kink)."""


def _push_out(
    xy: np.ndarray, which: np.ndarray, sets, clear: float, held: np.ndarray, closed: bool
) -> None:
    """Refined points (the spline's midpoints may dip where the band bends hard) closer than
    ``clear`` to an obstacle pushed out along the distance gradient, in place, each push
    tapering off over :data:`PUSH_SPREAD` points on either side; ``held`` points (the fixed
    ones and the midpoints after them) stay."""
    tent = 1.0 - np.abs(np.arange(-PUSH_SPREAD, PUSH_SPREAD + 1)) / (PUSH_SPREAD + 1)
    for _ in range(3):
        d, g = distance(xy, sets, which)
        short = np.where(~held, np.maximum(clear - d, 0.0), 0.0)
        if not np.any(short > 1e-6):
            return
        need = np.zeros(len(xy))
        for i in np.flatnonzero(short > 1e-6):
            lo, hi = max(0, i - PUSH_SPREAD), min(len(xy), i + PUSH_SPREAD + 1)
            part = short[i] * tent[lo - i + PUSH_SPREAD : hi - i + PUSH_SPREAD]
            need[lo:hi] = np.maximum(need[lo:hi], part)
        need[held] = 0.0
        xy += (need + 1e-7 * (need > 0.0))[:, None] * g
        if closed:
            xy[-1] = xy[0]


def smooth_route(
    route: np.ndarray,
    obstacles: Obstacles | Sequence[Obstacles],
    clearance_m: float,
    segment_sets: np.ndarray | None = None,
    crossings: Sequence[Crossing] = (),
    fixed: Sequence[int] | None = None,
    closed: bool = False,
    options: SmoothingOptions | None = None,
) -> SmoothResult:
    """A smooth path near ``route`` (K x 2, m) keeping ``clearance_m`` (R) from the obstacles.

    ``obstacles``: one set, or a list of sets with ``segment_sets[j]`` the set route segment
    j is checked against (the route vertex j takes segment j's set; change sets at crossing or
    fixed vertices, and leave a gate's own bar out of the sets beside its crossing).
    ``crossings``: route vertices that must stay on a gate's clear segment (:func:`gate_crossing`).
    ``fixed``: route vertices held in place (default: the two ends of an open route).
    ``closed``: the route is a loop (first point = last), smoothed without ends.
    """
    options = options if options is not None else SmoothingOptions()
    sets = [obstacles] if isinstance(obstacles, Obstacles) else list(obstacles)
    band, used = _band(
        route, sets, segment_sets, crossings, fixed, closed, options.spacing_m, options.pass_m
    )
    r_star = options.turn_radius_m
    h = float(np.mean(np.hypot(*np.diff(band.p, axis=0).T)))
    matrix = options.step * r_star**4 * stiffness(len(band.p), h, 1.0 / r_star**2, closed)
    solver = Solver(matrix, closed)
    clear = clearance_m + options.margin_m
    for it in range(options.iterations):
        if it % options.resample_every == 0:
            full, _ = distance(band.p, sets, band.which)
            reference = band.p.copy()
        free = full - np.hypot(*(band.p - reference).T) - clear
        watched = free < WATCH_M
        band.touch(sets, clear, watched)
        new_p = _bubbled(band.p, solver.solve(*band.blocks(solver.scale)), free, 0.5 * h)
        band.release(new_p)
        band.p = new_p
        if (it + 1) % options.resample_every == 0:
            band.resample()
    band.project(sets, clear)
    xy, which = refine(*band.closed_xy(), closed)
    held = np.append(band.fixed, band.fixed[:1]) if closed else band.fixed
    _push_out(xy, which, sets, clear, np.repeat(held, 2)[: len(xy)], closed)
    used = {vertex: 2 * i for vertex, i in used.items()}
    margin = polyline_margin(xy, which, sets, clearance_m)
    if margin < 0.0:
        message = f"the smoothed path comes {-margin:.4f} m too close to an obstacle"
        return SmoothResult(False, message, None, used, margin, None)
    if band.side_violation() > 1e-6:
        message = "the smoothed path does not pass a gate in its direction"
        return SmoothResult(False, message, None, used, margin, None)
    return SmoothResult(True, "ok", xy, used, margin, which)
