"""Shape a planned route for speed: smooth it inside its free corridor, gates crossed anywhere
between their posts, and verify the result exactly (the time objective, docs/interface.md, "Timed
trajectories").

The route's parts (:class:`~.timed.RouteParts`) are smoothed by the elastic band of
:mod:`balancebot.planner_service.trajectory.smoothing` against the posts, the obstacles and the
walls, and the bar of every gate but the one passed (near its pass, :data:`APPROACH_M`), so the
shape sweeps round a post rather than back through a gate passed before; each gate's pass gets a
middle vertex that may slide along the gate's clear width. The lap is smoothed as a closed loop;
the first part is smoothed into the lap's first centimetres and the last part out of its last
ones, held fixed, so the path is smooth at the junctions too. Smoothing strengths are tried in
turn (:data:`TURN_RADII_M`).

Every segment of the shaped path is then checked with the exact swept-disk test of the
configuration space (FCL, as every planned leg is) with the same gates closed at each point as
the smoother saw, and the path must cross each gate's segment only at its own crossing and never
against a gate's direction (a wrong-way pass): a shape that folds back through a gate, or cuts
through one not yet due, is rejected. If no strength passes, the route itself is used (verified
when it was planned).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from balancebot.geometry.gates import make_gate, wrong_way_passes
from balancebot.geometry.shapes import obstacle_shapes
from balancebot.model.limits import DriveLimits
from balancebot.planner_service.trajectory.obstacles import Obstacles
from balancebot.planner_service.trajectory.path import densify
from balancebot.planner_service.trajectory.racing_line import RacingOptions, racing_line
from balancebot.planner_service.trajectory.smoothing import (
    SmoothingOptions,
    gate_crossing,
    smooth_route,
)
from balancebot.planner_service.trajectory.timing import time_path
from balancebot.scenario.model import Scenario

TURN_RADII_M = (0.15, 0.3, 0.5)
"""Smoothing strengths tried in turn (the radius free turns settle at), m: the first whose
shape passes the checks is kept. 0.15 m gave the fastest lap on every shipped scenario, by up
to 6 % over 0.5 m (the corridors between the posts are narrow); the others are fallbacks."""
SPACING_M = 0.01
"""Spacing of the smoother's refined points, m."""
APPROACH_M = 0.09
"""Metres of the route before a gate's enter point and after its exit point over which the
smoother leaves that gate's bar out: a path that comes in or leaves obliquely is near the gate's
line there (the exact check verifies against the same bars)."""
JOIN_POINTS = 25
"""Shaped-lap points (1 cm apart) held fixed on each side of a junction: a smooth join."""


@dataclass(frozen=True)
class Shaped:
    """The shaped parts (dense (n, 2) paths, m) and the gate crossings on each part: lists of
    ``(index in the part, gate name)``."""

    first: np.ndarray
    lap: np.ndarray | None
    last: np.ndarray
    crossings: tuple[tuple[tuple[int, str], ...], ...]


class _Sets:
    """The sets of closed gates the shaped points are checked against, each by its index."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.closed: list[frozenset[str]] = []

    def index(self, closed: frozenset[str]) -> int:
        if closed not in self.closed:
            self.closed.append(closed)
        return self.closed.index(closed)


def _obstacles(scenario: Scenario) -> dict[str | None, Obstacles]:
    """What the smoother keeps clear of, by the gate whose own pass a stretch is (None: no
    gate's): posts, obstacles, walls, and the bar of every other gate, so that a shape never
    slides back through a gate passed before (a wrong-way pass) nor through one not yet due;
    it sweeps round the post instead. The exact check verifies the result."""
    shapes = obstacle_shapes(scenario)
    names = [g.name for g in scenario.gates]
    return {
        own: Obstacles.build(
            shapes.disks, shapes.bars[[n != own for n in names]], shapes.polygons, shapes.box
        )
        for own in (None, *names)
    }


_SHAPED: dict = {}
"""The last few shapes, by scenario, route parts and limits: a time plan's shape is what a
replan of the same world rejoins (:mod:`.course`), so it is not computed twice."""
SHAPED_KEPT = 8


def shape_route(
    scenario: Scenario, parts, spaces, limits: DriveLimits, clearance_m: float = 0.0
) -> Shaped:
    """The first verified shape of ``parts`` over :data:`TURN_RADII_M` (the lap's, or the whole
    one-lap mission's), its lap (or the whole one-lap mission) reshaped for time
    (:mod:`.racing`), or the route itself when none passes or the route is faster (kept for
    the same scenario, parts, limits and clearance: :data:`SHAPED_KEPT` of them).
    ``clearance_m``: how much wider than the robot ``scenario``'s footprint is (the planning
    clearance kept), m: the racing line may give back the part of it a slow robot needs not."""
    key = (scenario, parts, limits, clearance_m)
    if key not in _SHAPED:
        _SHAPED[key] = _shape_route(scenario, parts, spaces, limits, clearance_m)
        while len(_SHAPED) > SHAPED_KEPT:
            del _SHAPED[next(iter(_SHAPED))]
    return _SHAPED[key]


def _shape_route(scenario: Scenario, parts, spaces, limits: DriveLimits, kept: float) -> Shaped:
    sets, obstacles = _Sets(scenario), _obstacles(scenario)
    closed = parts.lap is not None
    main = parts.lap if closed else _concat(parts.first, parts.last)
    unshaped = _unshaped(parts)
    for radius in TURN_RADII_M:
        band = _band(main)
        done = _run(scenario, sets, obstacles, band, radius, closed)
        if done is None or not _verified(done, sets, spaces):
            continue
        done = _raced(scenario, sets, obstacles, done, band.fixed, limits, kept, closed)
        shaped = _whole(scenario, sets, obstacles, parts, spaces, done, radius)
        if shaped is not None and _lap_time(shaped, limits) < _lap_time(unshaped, limits):
            return shaped
    return unshaped


RACING = RacingOptions()
"""How the racing line is found (its margins: the tracker's error grows with speed)."""
CROSSING_SEARCH = 40
"""Nodes either side of a crossing's old index searched for its new one on the racing line."""


def _raced(scenario, sets, obstacles, done, fixed, limits, kept, closed):
    """``done`` (as :func:`_run` gives it) reshaped for time (:mod:`..trajectory.racing_line`)
    against the true footprint (``scenario``'s is ``kept`` m wider), or ``done`` itself when
    the racing line is no faster or fails a check: its crossings forward through their gates,
    no wrong-way pass, and the exact swept-disk check at the footprint widened by the least
    margin (:attr:`RacingOptions.margin_slow_m`, or ``kept`` if that is less)."""
    xy, which, cross, anchors = done
    owners = [obstacles[_owner(sets, k)] for k in range(len(sets.closed))]
    radius = scenario.robot.radius - kept
    held = [anchors[j] for j in fixed if j in anchors]
    if closed:  # the first and last parts join the lap's first and last points as they are
        held += [*range(JOIN_POINTS + 1), *range(len(xy) - JOIN_POINTS - 1, len(xy))]
    line = racing_line(xy, owners, which, radius, limits, closed, held, RACING)
    if line.time_s >= line.start_time_s - 1e-3:
        return done
    moved = tuple((_crossing_near(scenario, line.xy, i, gate), gate) for i, gate in cross)
    if any(i is None for i, _ in moved):
        return done
    if not _crossings_ok(scenario, line.xy, moved) or _wrong_way(scenario, line.xy):
        return done
    from balancebot.planner_service.mission.clearance import widened
    from balancebot.planner_service.mission.planner import Spaces

    floor = min(kept, RACING.margin_slow_m)
    narrow = Spaces(widened(scenario, floor - kept))
    raced = (line.xy, which, moved, anchors)
    return raced if _verified(raced, sets, narrow) else done


def _crossing_near(scenario: Scenario, xy: np.ndarray, i: int, name: str) -> int | None:
    """The node at which ``xy`` crosses gate ``name``'s line forward, nearest to ``i``."""
    gate = next(make_gate(g, scenario.robot.radius) for g in scenario.gates if g.name == name)
    lo, hi = max(0, i - CROSSING_SEARCH), min(len(xy) - 1, i + CROSSING_SEARCH)
    s = (xy[lo : hi + 1] - np.asarray(gate.right)) @ np.asarray(gate.normal)
    steps = lo + np.flatnonzero((s[:-1] < 0.0) & (s[1:] >= 0.0))
    if len(steps) == 0:
        return None
    # _crossings_ok looks for the step within 3 nodes of the crossing's index.
    return int(steps[np.argmin(np.abs(steps - i))])


def _lap_time(shaped: Shaped, limits: DriveLimits) -> float:
    """A lap's time (the whole mission's for one lap): what the choice of shape minimises."""
    xy = shaped.lap if shaped.lap is not None else np.vstack([shaped.first, shaped.last[1:]])
    return time_path(xy, limits).duration_s


def _whole(scenario, sets, obstacles, parts, spaces, done, radius) -> Shaped | None:
    """The shaped mission around the shaped main part (the lap, or the one-lap mission)."""
    if parts.lap is None:
        return Shaped(done[0], None, done[0][-1:], (done[2], (), ()))
    first = _smooth_into(scenario, sets, obstacles, parts.first, done, radius)
    if _length(parts.last.points) == 0.0:  # the goal is the lap's junction: nothing to shape
        last = (done[0][-1:], done[1][-1:], ())
    else:
        last = _smooth_out_of(scenario, sets, obstacles, parts.last, done, radius)
    if first is None or last is None:
        return None
    if not (_verified(first, sets, spaces) and _verified(last, sets, spaces)):
        return None
    return Shaped(first[0], done[0], last[0], (first[2], done[2], last[2]))


def _length(points) -> float:
    return sum(math.dist(p, q) for p, q in itertools.pairwise(points))


@dataclass
class _Band:
    """A route to smooth: its vertices, the gate each segment passes (a gate's own pass) or
    None, and the vertices held fixed."""

    points: list[tuple[float, float]]
    gates: list[str | None]
    fixed: list[int]
    held: dict[int, str | None] = field(default_factory=dict)
    """Segments copied from a shaped part, each with the gate left open on it (None: none)."""


def _band(part) -> _Band:
    """The band of a route part: its scenario waypoints are held fixed (visited exactly)."""
    return _Band(
        list(part.points), list(part.gates[1:]), [i for i, v in enumerate(part.visits) if v]
    )


def _concat(a, b):
    """Two parts joined where one ends and the next begins."""
    from balancebot.planner_service.mission.timed import Part

    return Part(
        a.points + b.points[1:],
        a.closed + b.closed[1:],
        a.gates + b.gates[1:],
        a.visits + b.visits[1:],
    )


def _run(
    scenario: Scenario,
    sets: _Sets,
    obstacles: dict[str | None, Obstacles],
    band: _Band,
    radius: float,
    closed: bool,
):
    """Smooth ``band``: ``(xy, which, crossings, anchors)``: the dense points, each one's set
    of closed gates, ``(index, gate)`` of each crossing, route vertex -> dense index (for the
    fixed vertices); None if the smoother finds no clear path or the path it finds crosses a
    gate against its direction between its posts."""
    gates = {g.name: g for g in scenario.gates}
    r = scenario.robot.radius
    owners = list(obstacles)
    points, crossings, vertex_of, segment_sets = [band.points[0]], [], {0: 0}, []
    windows = _windows(band, closed)
    for j, (p, q) in enumerate(itertools.pairwise(band.points)):
        gate = band.gates[j]
        if j in band.held:
            segment_sets.append(owners.index(band.held[j]))
        elif gate is not None:
            # A gate's pass gets a middle vertex that may slide along the gate's clear width.
            points.append(((p[0] + q[0]) / 2.0, (p[1] + q[1]) / 2.0))
            g = gates[gate]
            crossing = gate_crossing(len(points) - 1, g.left, g.right, g.post_radius, r)
            crossings.append((crossing, g.name))
            segment_sets += [owners.index(gate)] * 2
        else:
            # The stretches next to a pass keep its gate open for APPROACH_M more: a path
            # coming in or leaving obliquely is near the gate's line there.
            (head, before), (tail, after) = windows[j]
            length = math.dist(p, q)
            pieces = [(head, before), (length - tail - head, None), (tail, after)]
            pieces = [(m, own) for m, own in pieces if m > 1e-9]
            along = 0.0
            for m, own in pieces[:-1]:
                along += m
                u = along / length
                points.append((p[0] + u * (q[0] - p[0]), p[1] + u * (q[1] - p[1])))
                segment_sets.append(owners.index(own))
            segment_sets.append(owners.index(pieces[-1][1] if pieces else None))
        points.append(q)
        vertex_of[j + 1] = len(points) - 1
    fixed = [vertex_of[j] for j in band.fixed]
    if not closed:
        fixed = sorted({0, len(points) - 1, *fixed})
    try:
        result = smooth_route(
            np.asarray(points),
            [obstacles[o] for o in owners],
            r,
            segment_sets=np.asarray(segment_sets, dtype=int),
            crossings=[c for c, _ in crossings],
            fixed=fixed,
            closed=closed,
            options=SmoothingOptions(turn_radius_m=radius),
        )
    except ValueError:
        return None
    if not result.ok:
        return None
    cross = tuple((result.anchors[c.vertex], gate) for c, gate in crossings)
    if not _crossings_ok(scenario, result.xy, cross) or _wrong_way(scenario, result.xy):
        return None
    every = frozenset(gates)
    which = np.array([sets.index(every - {owners[k]}) for k in result.which], dtype=int)
    anchors = {j: result.anchors[v] for j, v in vertex_of.items() if v in result.anchors}
    return result.xy, which, cross, anchors


def _windows(band: _Band, closed: bool) -> list[tuple[tuple[float, str | None], ...]]:
    """Per route segment, ``((head, gate), (tail, gate))``: the metres at its start that lie
    within :data:`APPROACH_M` of the end of the pass before it (along the route), and at its end
    within that of the start of the pass after it, with those gates (None: no pass near)."""
    n = len(band.gates)
    # A segment copied from a shaped part with a gate open on it opens it beyond, as a pass.
    gates = [band.held.get(j, g) for j, g in enumerate(band.gates)]
    lengths = [math.dist(p, q) for p, q in itertools.pairwise(band.points)]
    head: list[tuple[float, str | None]] = [(0.0, None)] * n
    tail: list[tuple[float, str | None]] = [(0.0, None)] * n
    for j, gate in enumerate(gates):
        if gate is None:
            continue
        for step, marks in ((1, head), (-1, tail)):
            left, k = APPROACH_M, j + step
            while left > 0.0:
                if not 0 <= k < n:
                    if not closed:
                        break
                    k %= n
                if gates[k] is not None or k in band.held:
                    break
                take = min(left, lengths[k])
                marks[k] = (take, gate)
                left -= take
                k += step
    out = []
    for k in range(n):
        (h, before), (t, after) = head[k], tail[k]
        if h + t > lengths[k]:  # both passes near: share the segment
            h, t = h * lengths[k] / (h + t), t * lengths[k] / (h + t)
        out.append(((h, before), (t, after)))
    return out


def _wrong_way(scenario: Scenario, xy: np.ndarray) -> bool:
    """Whether the path crosses a gate against its direction between its posts anywhere."""
    gates = [make_gate(g, scenario.robot.radius) for g in scenario.gates]
    return bool(wrong_way_passes(xy, gates))


def _crossings_ok(scenario: Scenario, xy: np.ndarray, crossings) -> bool:
    """At each gate's crossing the path goes through the gate's segment (between its posts) in
    the gate's direction. (Elsewhere :func:`_wrong_way` and the exact check keep it off every
    other gate's line between its posts.)"""
    gates = {g.name: make_gate(g, scenario.robot.radius) for g in scenario.gates}
    for i, name in crossings:
        gate = gates[name]
        a, b, n = np.asarray(gate.right), np.asarray(gate.left), np.asarray(gate.normal)
        lo, hi = max(0, i - 3), min(len(xy) - 1, i + 3)
        s = (xy[lo : hi + 1] - a) @ n
        steps = np.flatnonzero((s[:-1] < 0.0) & (s[1:] >= 0.0))
        if len(steps) == 0:
            return False
        h = lo + int(steps[0])
        p, q = xy[h], xy[h + 1]
        f = s[h - lo] / (s[h - lo] - s[h - lo + 1])
        along = float(np.dot(p + f * (q - p) - a, b - a) / np.dot(b - a, b - a))
        if not 0.0 <= along <= 1.0:
            return False
    return True


def _owner(sets: _Sets, index: int) -> str | None:
    """The gate left open in the set of closed gates ``index`` (None: every gate closed)."""
    left = frozenset(g.name for g in sets.scenario.gates) - sets.closed[int(index)]
    return next(iter(left), None)


def _smooth_into(scenario, sets, obstacles, part, lap, radius):
    """The first part smoothed into the shaped lap's first points (held fixed); cut where the
    lap begins."""
    xy = lap[0]
    band = _band(part)
    k = len(part.points) - 1
    band.points = band.points[:-1] + [tuple(p) for p in xy[: JOIN_POINTS + 1]]
    band.gates += [None] * JOIN_POINTS
    band.fixed = [0, *band.fixed, *range(k, k + JOIN_POINTS + 1)]
    band.held = {k + i: _owner(sets, lap[1][i + 1]) for i in range(JOIN_POINTS)}
    done = _run(scenario, sets, obstacles, band, radius, closed=False)
    if done is None or k not in done[3]:
        return None
    cut = done[3][k]
    cross = tuple(c for c in done[2] if c[0] <= cut)
    return done[0][: cut + 1], done[1][: cut + 1], cross


def _smooth_out_of(scenario, sets, obstacles, part, lap, radius):
    """The last part smoothed out of the shaped lap's last points (held fixed); cut where the
    lap ends."""
    xy = lap[0]
    band = _band(part)
    band.points = [tuple(p) for p in xy[-(JOIN_POINTS + 1) :]] + band.points[1:]
    band.gates = [None] * JOIN_POINTS + band.gates
    band.held = {i: _owner(sets, lap[1][i - JOIN_POINTS]) for i in range(JOIN_POINTS)}
    visits = [i + JOIN_POINTS for i in band.fixed if i > 0]
    band.fixed = [*range(JOIN_POINTS + 1), *visits, len(band.points) - 1]
    done = _run(scenario, sets, obstacles, band, radius, closed=False)
    if done is None or JOIN_POINTS not in done[3]:
        return None
    cut = done[3][JOIN_POINTS]
    cross = tuple((i - cut, g) for i, g in done[2] if i >= cut)
    return done[0][cut:], done[1][cut:], cross


def _verified(done, sets: _Sets, spaces) -> bool:
    """Every segment of the shaped path passes the exact swept-disk check of the space of its
    end point's closed gates. A segment whose ends both clear the obstacles by more than half
    its length is clear all along (the clearance is 1-Lipschitz); only the others, the ones
    close to a post, need the exact segment test."""
    xy, which = done[0], done[1]
    ends = which[1:]
    half = 0.5 * np.hypot(*np.diff(xy, axis=0).T)
    for k in np.unique(ends):
        space = spaces(sets.closed[int(k)])
        seg = np.flatnonzero(ends == k)
        clear = np.minimum(space.clearances(xy[seg]), space.clearances(xy[seg + 1]))
        for i in seg[clear <= half[seg]]:
            if not space.segment_free(tuple(xy[i]), tuple(xy[i + 1])):
                return False
    return True


def _unshaped(parts) -> Shaped:
    """The route as planned (verified when it was planned), its crossings at the gates' centres."""

    def dense(part):
        if part is None:
            return None, ()
        xy, cross = [np.asarray(part.points[:1], dtype=float)], []
        for j in range(1, len(part.points)):
            seg = densify(np.asarray(part.points[j - 1 : j + 1], dtype=float), 0.02)
            if part.gates[j] is not None:
                cross.append((sum(len(x) for x in xy) - 1 + len(seg) // 2, part.gates[j]))
            xy.append(seg[1:])
        return np.vstack(xy), tuple(cross)

    first, c1 = dense(parts.first)
    lap, c2 = dense(parts.lap)
    last, c3 = dense(parts.last)
    if lap is None:
        whole = np.vstack([first, last[1:]])
        shift = len(first) - 1
        return Shaped(whole, None, whole[-1:], (c1 + tuple((i + shift, g) for i, g in c3), (), ()))
    return Shaped(first, lap, last, (c1, c2, c3))
