"""The tangent visibility graph of a :class:`World` and A* over it.

Nodes are points on the carrier circles (:meth:`World.carrier_disks`). The static part, built
once per world, holds the free outer and inner tangents between every pair of circles (one node
at each end) and the free arcs between angularly consecutive nodes of each circle. A query adds
the start, the goal, their tangents to every circle and the arcs that join the new nodes to their
neighbours, then runs A* with the Euclidean distance to the goal as heuristic (admissible: no
path is shorter than the straight line).

Every taut path among disks is a chain of tangent segments and arcs between tangent points, so
the graph holds the shortest path; chains of consecutive arcs represent any longer arc. The
search never writes into the static graph, so one graph serves concurrent queries.
"""

from __future__ import annotations

import heapq
import itertools
import math
import threading
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.planner_service.planners.exact.pieces import Arc, Piece, Segment
from balancebot.planner_service.planners.exact.tangents import (
    TWO_PI,
    on_circle,
    pair_tangents,
    point_tangents,
)
from balancebot.planner_service.planners.exact.world import CircleFreeSet, World

Point = tuple[float, float]
Edge = tuple[int, int, int]
"""``(from node, to node, kind)``: kind 0 is a segment, +1 / -1 an arc turning CCW / CW."""


@dataclass(frozen=True)
class Route:
    """A path found in the graph.

    pieces: its segments and arcs; length: their total (m).
    edges: for each piece, the graph edges it uses as ``(edge, lo, hi)``, ``lo..hi`` the part of
        an arc (radians from its start) that the edge covers (0..length for a segment), so that
        a part that cannot be driven can be banned (:meth:`TangentGraph.route`).
    start, goal: where the route begins and ends: the query's end points, moved out of the
        nudge band when they touch an obstacle (:meth:`World.escape`).
    """

    pieces: tuple[Piece, ...]
    length: float
    edges: tuple[tuple[tuple[Edge, float, float], ...], ...]
    start: Point
    goal: Point


class _Nodes:
    """Growing node storage: coordinates, carrier circle (-1: none) and angle on it."""

    def __init__(self, xy: np.ndarray, carrier: np.ndarray, angle: np.ndarray) -> None:
        self.xs, self.ys = xy[:, 0].tolist(), xy[:, 1].tolist()
        self.carrier, self.angle = carrier.tolist(), angle.tolist()

    def add(self, xy: np.ndarray, carrier: np.ndarray, angle: np.ndarray) -> list[int]:
        first = len(self.xs)
        self.xs += xy[:, 0].tolist()
        self.ys += xy[:, 1].tolist()
        self.carrier += carrier.tolist()
        self.angle += angle.tolist()
        return list(range(first, len(self.xs)))

    def copy(self) -> _Nodes:
        out = _Nodes.__new__(_Nodes)
        out.xs, out.ys = list(self.xs), list(self.ys)
        out.carrier, out.angle = list(self.carrier), list(self.angle)
        return out


class _Static:
    """The part of the graph that does not depend on the query: circles, tangents, arcs."""

    def __init__(self, world: World) -> None:
        centers, radii = world.carrier_disks()
        free = [world.circle_free_set(c, r) for c, r in zip(centers, radii, strict=True)]
        keep = [k for k, f in enumerate(free) if not f.fully_blocked]
        self.centers, self.radii = centers[keep], radii[keep]
        self.free_sets: list[CircleFreeSet] = [free[k] for k in keep]
        self.nodes, self.adj = _tangent_nodes(world, self.centers, self.radii)
        by_carrier: dict[int, list[int]] = {}
        for node, k in enumerate(self.nodes.carrier):
            by_carrier.setdefault(k, []).append(node)
        self.on_carrier: dict[int, list[tuple[float, int]]] = {}
        for k, ids in by_carrier.items():
            ordered = sorted((self.nodes.angle[i], i) for i in ids)
            self.on_carrier[k] = ordered
            self.link_arcs(k, [a for a, _ in ordered], [i for _, i in ordered], self.adj, None)

    def link_arcs(
        self,
        k: int,
        angles: list[float],
        ids: list[int],
        adj: list[list[tuple[int, float, int]]] | dict[int, list[tuple[int, float, int]]],
        fresh: set[int] | None,
    ) -> None:
        """Join angularly consecutive nodes of circle ``k`` (sorted) by their free arcs, both
        ways. With ``fresh`` given, only pairs that include one of those nodes are joined (the
        others are already in the static graph)."""
        if len(ids) < 2:
            return
        free, radius = self.free_sets[k], float(self.radii[k])
        if fresh is None:
            firsts: Iterable[int] = range(len(ids))
        else:
            at = [a for a, node in enumerate(ids) if node in fresh]
            firsts = sorted({a % len(ids) for p in at for a in (p - 1, p)})
        for a in firsts:
            b = (a + 1) % len(ids)
            sweep = (angles[b] - angles[a]) % TWO_PI
            if free.arc_free(angles[a], sweep):
                w = radius * sweep
                _adj_list(adj, ids[a]).append((ids[b], w, 1))
                _adj_list(adj, ids[b]).append((ids[a], w, -1))


class TangentGraph:
    """The tangent graph of ``world``; :meth:`route` answers start-goal queries.

    The static part is built on the first query that the straight line does not answer, once,
    under a lock; queries never modify it, so one graph serves concurrent callers.
    """

    def __init__(self, world: World) -> None:
        self.world = world
        self._static: _Static | None = None
        self._lock = threading.Lock()

    @property
    def static(self) -> _Static:
        with self._lock:
            if self._static is None:
                self._static = _Static(self.world)
            return self._static

    def route(self, start: Point, goal: Point, banned: Iterable[Edge] = ()) -> Route:
        """The shortest route from ``start`` to ``goal`` avoiding the ``banned`` edges.

        Raises BalanceBotError START_OCCUPIED / GOAL_OCCUPIED for an end point inside a grown
        obstacle or outside the shrunken arena, NO_VALID_PATH when the goal is unreachable.
        """
        w = self.world
        ends = np.array([start, goal], dtype=float)
        true = w.true_clearance(ends)
        if true[0] < -w.tol:
            raise BalanceBotError.of(
                ErrorCode.START_OCCUPIED, f"start {tuple(start)} is inside an obstacle or the wall"
            )
        if true[1] < -w.tol:
            raise BalanceBotError.of(
                ErrorCode.GOAL_OCCUPIED, f"goal {tuple(goal)} is inside an obstacle or the wall"
            )
        start, goal = (
            self._escape(start, ErrorCode.START_OCCUPIED),
            self._escape(goal, ErrorCode.GOAL_OCCUPIED),
        )
        ends = np.array([start, goal], dtype=float)
        if math.dist(start, goal) <= w.tol:
            return Route((), 0.0, (), start, goal)
        if w.segments_ok(ends[:1], ends[1:])[0]:
            seg = Segment(start, goal)
            return Route((seg,), seg.length, ((((-1, -1, 0), 0.0, seg.length),),), start, goal)
        query = _Query(self.static, w)
        s_id, g_id = query.nodes.add(ends, np.array([-1, -1]), np.zeros(2))
        fresh = query.add_end(s_id, ends[0]) | query.add_end(g_id, ends[1])
        query.link_fresh(fresh)
        path = query.astar(s_id, g_id, set(banned))
        if path is None:
            raise BalanceBotError.of(
                ErrorCode.NO_VALID_PATH, f"no collision-free path from {start} to {goal}"
            )
        return query.to_route(path, start, goal)

    def _escape(self, point: Point, code: ErrorCode) -> Point:
        moved = self.world.escape(point)
        if moved is None:
            raise BalanceBotError.of(code, f"{tuple(point)} is wedged between obstacles")
        return moved


class _Query:
    """One search: the static graph plus the query's own nodes and edges (``extra``)."""

    def __init__(self, static: _Static, world: World) -> None:
        self.static, self.world = static, world
        self.nodes = static.nodes.copy()
        self.extra: dict[int, list[tuple[int, float, int]]] = {}

    def add_end(self, end_id: int, p: np.ndarray) -> set[int]:
        """Tangents from an end point to every circle; returns the new nodes."""
        st = self.static
        if len(st.radii) == 0:
            return set()
        k, ang = point_tangents(p, st.centers, st.radii, self.world.tol)
        q = on_circle(st.centers[k], st.radii[k], ang)
        ok = self.world.segments_ok(np.broadcast_to(p, q.shape), q)
        ids = self.nodes.add(q[ok], k[ok], ang[ok])
        lengths = np.hypot(*(q[ok] - p).T).tolist()
        for node, length in zip(ids, lengths, strict=True):
            _adj_list(self.extra, end_id).append((node, length, 0))
            _adj_list(self.extra, node).append((end_id, length, 0))
        return set(ids)

    def link_fresh(self, fresh: set[int]) -> None:
        """Arcs from the new nodes to their neighbours on each circle."""
        touched: dict[int, list[int]] = {}
        for node in fresh:
            touched.setdefault(self.nodes.carrier[node], []).append(node)
        for k, new_ids in touched.items():
            new = [(self.nodes.angle[i], i) for i in new_ids]
            ordered = sorted([*self.static.on_carrier.get(k, ()), *new])
            self.static.link_arcs(
                k, [a for a, _ in ordered], [i for _, i in ordered], self.extra, fresh
            )

    def astar(self, source: int, target: int, banned: set[Edge]) -> list[tuple[int, int]] | None:
        """A* from ``source`` to ``target``: the path as ``(node, kind of edge into it)``."""
        xs, ys, extra = self.nodes.xs, self.nodes.ys, self.extra
        gx, gy = xs[target], ys[target]
        static, n_static = self.static.adj, len(self.static.adj)
        best = {source: 0.0}
        parent: dict[int, tuple[int, int]] = {}
        heap = [(math.hypot(xs[source] - gx, ys[source] - gy), 0.0, source)]
        done: set[int] = set()
        while heap:
            _, g, u = heapq.heappop(heap)
            if u == target:
                break
            if u in done:
                continue
            done.add(u)
            edges = static[u] if u < n_static else ()
            for v, w, kind in (*edges, *extra.get(u, ())):
                if v in done or (banned and (u, v, kind) in banned):
                    continue
                cost = g + w
                if cost < best.get(v, math.inf):
                    best[v] = cost
                    parent[v] = (u, kind)
                    heapq.heappush(heap, (cost + math.hypot(xs[v] - gx, ys[v] - gy), cost, v))
        else:
            return None
        path = []
        v = target
        while v != source:
            u, kind = parent[v]
            path.append((v, kind))
            v = u
        path.append((source, 0))
        return path[::-1]

    def to_route(self, path: list[tuple[int, int]], start: Point, goal: Point) -> Route:
        """Pieces of an A* path: segments, and each run of arcs on one circle as one arc."""
        xs, ys, angle = self.nodes.xs, self.nodes.ys, self.nodes.angle
        pieces: list[Piece] = []
        edges: list[list[tuple[Edge, float, float]]] = []
        for (u, _), (v, kind) in itertools.pairwise(path):
            edge = (u, v, kind)
            if kind == 0:
                seg = Segment((xs[u], ys[u]), (xs[v], ys[v]))
                pieces.append(seg)
                edges.append([(edge, 0.0, seg.length)])
                continue
            k = self.nodes.carrier[u]
            step = kind * ((kind * (angle[v] - angle[u])) % TWO_PI)
            last = pieces[-1] if pieces else None
            if isinstance(last, Arc) and edges[-1][-1][0][2] == kind:
                pieces[-1] = Arc(last.center, last.radius, last.start_angle, last.sweep + step)
                edges[-1].append((edge, abs(last.sweep), abs(last.sweep + step)))
            else:
                center = (float(self.static.centers[k, 0]), float(self.static.centers[k, 1]))
                pieces.append(Arc(center, float(self.static.radii[k]), angle[u], step))
                edges.append([(edge, 0.0, abs(step))])
        length = sum(p.length for p in pieces)
        return Route(tuple(pieces), length, tuple(tuple(e) for e in edges), start, goal)


def _tangent_nodes(
    world: World, c: np.ndarray, r: np.ndarray
) -> tuple[_Nodes, list[list[tuple[int, float, int]]]]:
    """Nodes at both ends of every free tangent between two circles, joined by the tangent."""
    i, j = np.triu_indices(len(r), 1)
    pair, ang_i, ang_j = pair_tangents(c[i], r[i], c[j], r[j], world.tol)
    ki, kj = i[pair], j[pair]
    p0, p1 = on_circle(c[ki], r[ki], ang_i), on_circle(c[kj], r[kj], ang_j)
    ok = world.segments_ok(p0, p1)
    m = int(ok.sum())
    nodes = _Nodes(
        np.concatenate([p0[ok], p1[ok]]),
        np.concatenate([ki[ok], kj[ok]]),
        np.concatenate([ang_i[ok], ang_j[ok]]),
    )
    lengths = np.hypot(*(p1[ok] - p0[ok]).T).tolist()
    adj: list[list[tuple[int, float, int]]] = [[] for _ in range(2 * m)]
    for a, w in enumerate(lengths):
        adj[a].append((a + m, w, 0))
        adj[a + m].append((a, w, 0))
    return nodes, adj


def _adj_list(
    adj: list[list[tuple[int, float, int]]] | dict[int, list[tuple[int, float, int]]], node: int
) -> list[tuple[int, float, int]]:
    if isinstance(adj, dict):
        return adj.setdefault(node, [])
    return adj[node]
