"""The ``exact`` planner: the true shortest path of a disk robot among the mission's obstacles.

The configuration space of a footprint of radius ``r`` is the arena shrunk by ``r`` minus the
obstacles grown by ``r``:

- posts and circle obstacles become disks of radius ``radius + r``;
- a polygon grows into its Minkowski sum with the footprint: edges offset by ``r`` joined by arcs
  of radius ``r`` around the convex vertices. A shortest path is taut, so it only ever winds
  around convex boundary: each convex vertex becomes a disk of radius ``r`` (a point when
  ``r = 0``), concave vertices and the arena's corners (concave seen from inside) never carry it;
- a closed gate is the stadium described below.

The shortest path is then a chain of tangent segments and arcs of those disks, found exactly in
the tangent visibility graph (:mod:`.exact_graph`); its arcs are turned into a drivable polyline
outside the disks (:mod:`.exact_pieces`).

**A closed gate as a stadium.** Let the posts be disks of radius ``p`` at ``L`` and ``R`` and the
bar the rectangle of half-thickness ``h`` (``BAR_HALF_THICKNESS``) whose mid-line is the segment
``LR``. Every point of the bar lies within ``h`` of ``LR``, so the grown posts and grown bar lie
in the stadium ``S = {x : dist(x, LR) <= max(p, h) + r}``, which is convex and, for ``p >= h``,
exactly the convex hull of the two grown posts. ``S`` exceeds the grown gate only by two thin
pockets, one each side of the bar, each closed off by a straight side of ``S`` (a common outer
tangent of the grown posts). A path that enters a pocket must leave it across that same straight
side, and the straight piece between its entry and exit is no longer and free; so, unless an end
point or another obstacle lies inside a pocket (the gate's enter and exit points lie
``r + p + STANDOFF_MARGIN`` from the gate line), a shortest path around the grown gate never
enters ``S``. Planning around ``S`` is therefore safe (``S`` contains the gate) and optimal, and
``S`` needs no corner disks: its boundary is the two post arcs and their outer tangents.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass, field

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.geometry.gates import BAR_HALF_THICKNESS
from balancebot.interface.plan import PlanOptions
from balancebot.planner_service.planners.exact.graph import Route, TangentGraph
from balancebot.planner_service.planners.exact.pieces import (
    Arc,
    Piece,
    PolylineFailure,
    Segment,
    drivable_polyline,
)
from balancebot.planner_service.planners.exact.world import Scene, World
from balancebot.planner_service.planners.legs import LegPath
from balancebot.scenario.model import CircleObstacle, Scenario

__all__ = ["Arc", "ExactLegPlanner", "ExactPath", "Segment", "exact_shortest_path"]

Point = tuple[float, float]

DEFAULT_MAX_RATIO = 0.005
"""The drivable polyline is at most this fraction longer than the optimum."""

MAX_CACHED_PATHS = 1024
"""Most leg answers an :class:`ExactLegPlanner` keeps (the oldest go first)."""

MAX_REPAIRS = 25
"""Most times a route is re-planned after a part of it proved not drivable."""


@dataclass(frozen=True)
class ExactPath:
    """A shortest path: ``length`` in metres (arcs included) and its ``pieces``.

    ``drivable`` is the verified polyline for :data:`DEFAULT_MAX_RATIO`; :meth:`polyline` makes
    others. ``route`` is the graph's part of the path: the same, unless an end point touched an
    obstacle and the path first steps out of the nudge band.
    """

    start: Point
    goal: Point
    length: float
    pieces: tuple[Piece, ...]
    drivable: tuple[Point, ...]
    route: Route = field(repr=False, compare=False)
    world: World = field(repr=False, compare=False)

    def polyline(self, max_ratio: float = DEFAULT_MAX_RATIO) -> tuple[Point, ...]:
        """Vertices (m) of a collision-free polyline from start to goal at most ``1 +
        max_ratio`` times :attr:`length`; each arc becomes pieces tangent to it from outside.

        Raises BalanceBotError NO_VALID_PATH if no such polyline is found near the arcs.
        """
        if max_ratio == DEFAULT_MAX_RATIO or len(self.route.pieces) <= 1:
            return self.drivable
        points, failure = drivable_polyline(self.route.pieces, self.world, max_ratio)
        if failure is not None:
            raise BalanceBotError.of(
                ErrorCode.NO_VALID_PATH, f"no drivable polyline near piece {failure.index}"
            )
        return _with_ends(self.start, self.goal, points)


def _with_ends(start: Point, goal: Point, points: tuple[Point, ...]) -> tuple[Point, ...]:
    """``points`` from ``start`` to ``goal``: the route's escaped end points are joined up."""
    head = () if points[0] == start else (start,)
    tail = () if points[-1] == goal else (goal,)
    return (*head, *points, *tail)


def _exact_path(start: Point, goal: Point, route: Route, points, world: World) -> ExactPath:
    lead_in = (Segment(start, route.start),) if route.start != start else ()
    lead_out = (Segment(route.goal, goal),) if route.goal != goal else ()
    pieces = (*lead_in, *route.pieces, *lead_out)
    return ExactPath(
        start,
        goal,
        sum(p.length for p in pieces),
        pieces,
        _with_ends(start, goal, points),
        route,
        world,
    )


def _banned_edges(route: Route, failure: PolylineFailure) -> set[tuple[int, int, int]]:
    """The graph edges (both ways) of the part of the route that could not be driven."""
    out = set()
    for (u, v, kind), lo, hi in route.edges[failure.index]:
        if failure.lo is None or (lo <= failure.hi and hi >= failure.lo):
            out |= {(u, v, kind), (v, u, -kind)}
    return out


def solve(graph: TangentGraph, start: Point, goal: Point) -> ExactPath:
    """The shortest drivable path in ``graph``; parts of a route whose polyline cannot be made
    free within the tolerance are banned and the route planned again."""
    start = (float(start[0]), float(start[1]))
    goal = (float(goal[0]), float(goal[1]))
    banned: set[tuple[int, int, int]] = set()
    for _ in range(MAX_REPAIRS):
        route = graph.route(start, goal, banned)
        if len(route.pieces) <= 1:
            # Nothing to drive, or the straight line, which the route has checked already.
            return _exact_path(start, goal, route, (route.start, route.goal), graph.world)
        points, failure = drivable_polyline(route.pieces, graph.world, DEFAULT_MAX_RATIO)
        if failure is None:
            return _exact_path(start, goal, route, points, graph.world)
        banned |= _banned_edges(route, failure)
    raise BalanceBotError.of(
        ErrorCode.NO_VALID_PATH, f"no drivable path from {start} to {goal} was found"
    )


def exact_shortest_path(
    start: Point,
    goal: Point,
    disks: Sequence[tuple[Point, float]],
    polygons: Sequence[Sequence[Point]],
    bounds: tuple[float, float, float, float],
    robot_radius: float,
    *,
    capsules: Sequence[tuple[Point, Point, float]] = (),
) -> ExactPath:
    """The shortest path of a disk of ``robot_radius`` (m) from ``start`` to ``goal``.

    disks: raw ``((cx, cy), radius)`` obstacles; polygons: raw vertex lists; bounds: the arena's
    ``(xmin, ymin, xmax, ymax)``; capsules: raw ``(a, b, radius)`` stadiums (closed gates).
    Raises BalanceBotError START_OCCUPIED, GOAL_OCCUPIED or NO_VALID_PATH.
    """
    scene = Scene(
        disks=tuple((tuple(c), float(rad)) for c, rad in disks),
        capsules=tuple((tuple(a), tuple(b), float(rad)) for a, b, rad in capsules),
        polygons=tuple(tuple(tuple(v) for v in poly) for poly in polygons),
        bounds=tuple(float(v) for v in bounds),
        robot_radius=float(robot_radius),
    )
    return solve(TangentGraph(World(scene)), start, goal)


def scenario_scene(scenario: Scenario, closed_gates: frozenset[str]) -> Scene:
    """The scene of ``scenario`` with ``closed_gates`` closed (stadiums), the others open."""
    disks: list[tuple[Point, float]] = []
    capsules: list[tuple[Point, Point, float]] = []
    polygons: list[tuple[Point, ...]] = []
    for gate in scenario.gates:
        if gate.name in closed_gates:
            capsules.append((gate.left, gate.right, max(gate.post_radius, BAR_HALF_THICKNESS)))
        else:
            disks += [(gate.left, gate.post_radius), (gate.right, gate.post_radius)]
    for ob in scenario.obstacles:
        if isinstance(ob, CircleObstacle):
            disks.append((ob.center, ob.radius))
        else:
            polygons.append(ob.vertices)
    a = scenario.arena
    return Scene(
        disks=tuple(disks),
        capsules=tuple(capsules),
        polygons=tuple(polygons),
        bounds=(a.xmin, a.ymin, a.xmax, a.ymax),
        robot_radius=scenario.robot.radius,
    )


class ExactLegPlanner:
    """The :class:`~balancebot.planner_service.planners.legs.LegPlanner` of the ``exact`` planner.

    The static graph of each set of closed gates is built once and kept, so a mission's legs only
    pay for their own end points, and each leg's answer is kept for the next lap.
    ``time_limit_s`` is not needed: the search is exhaustive and finishes in milliseconds. Safe
    to share between threads.
    """

    def __init__(self, scenario: Scenario, options: PlanOptions | None = None) -> None:
        self.scenario = scenario
        self.options = options or PlanOptions(planner="exact")
        self._gate_names = frozenset(g.name for g in scenario.gates)
        self._graphs: dict[frozenset[str], TangentGraph] = {}
        self._paths: dict[tuple[Point, Point, frozenset[str]], ExactPath] = {}
        self._lock = threading.Lock()

    def graph(self, closed_gates: frozenset[str]) -> TangentGraph:
        """The (cached) tangent graph with ``closed_gates`` closed."""
        unknown = closed_gates - self._gate_names
        if unknown:
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST, f"unknown gate(s): {', '.join(sorted(unknown))}"
            )
        with self._lock:
            graph = self._graphs.get(closed_gates)
            if graph is None:
                graph = TangentGraph(World(scenario_scene(self.scenario, closed_gates)))
                self._graphs[closed_gates] = graph
        return graph

    def shortest_path(self, start: Point, goal: Point, closed_gates: frozenset[str]) -> ExactPath:
        """The exact shortest path of one leg, arcs and all (laps repeat their legs, so the
        answers are kept)."""
        key = (tuple(map(float, start)), tuple(map(float, goal)), frozenset(closed_gates))
        with self._lock:
            path = self._paths.get(key)
        if path is None:
            path = solve(self.graph(key[2]), key[0], key[1])
            with self._lock:
                if len(self._paths) >= MAX_CACHED_PATHS:
                    self._paths.pop(next(iter(self._paths)))
                self._paths[key] = path
        return path

    def plan_leg(
        self,
        start: Point,
        goal: Point,
        closed_gates: frozenset[str],
        time_limit_s: float,
    ) -> LegPath:
        """The leg's drivable polyline and its optimum (m); see :class:`ExactPath`."""
        path = self.shortest_path(start, goal, closed_gates)
        return LegPath(points=path.drivable, optimal_length_m=path.length)
