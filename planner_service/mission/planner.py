"""Plan a whole mission: every waypoint, every gate in order, every lap, then the goal.

``plan_mission(scenario, options)`` validates the request against the configuration space,
splits the mission into legs (:mod:`.sequencing`), plans each leg with the chosen planner under
that leg's closed gates, post-processes it (:mod:`.postprocess`), verifies it exactly
(:meth:`ConfigurationSpace.path_free`) and joins the legs into one labelled polyline.

- A gate's own pass (enter -> exit) is the straight segment, verified with that gate open.
- A leg that repeats an earlier one exactly (same ends, same closed gates: laps 2, 3, ... of a
  course) reuses its path, so every lap drives the same line and is planned once; its
  ``planning_time_s`` is the time the reuse took.
- ``astar`` and OMPL paths are shortcut, then pruned by the report's rule. ``exact`` paths are
  taut already: each vertex is needed to keep the footprint off an obstacle, so neither step
  could remove one (the tests check this) and they are only verified.

Re-entrant: all state lives in the call (a planner object per call, its caches inside it).
"""

from __future__ import annotations

import importlib
import itertools
import math
import time
from dataclasses import dataclass, replace

from balancebot.errors import BalanceBotError, ErrorCode, Problem
from balancebot.geometry.cspace import ConfigurationSpace
from balancebot.interface.plan import (
    MAX_CLEARANCE_M,
    PLANNER_IDS,
    LapBlock,
    LegResult,
    Plan,
    PlanOptions,
    Waypoint,
)
from balancebot.planner_service.mission import postprocess
from balancebot.planner_service.mission.clearance import (
    TRACKING_MARGIN_M,
    usable_clearance,
    widened,
)
from balancebot.planner_service.mission.sequencing import LegSpec, mission_legs
from balancebot.planner_service.planners.legs import LegPath, LegPlanner, Point
from balancebot.scenario.model import Arena, CircleObstacle, Pose, RobotSpec, Scenario

_PLANNER_CLASSES = {
    "astar": ("balancebot.planner_service.planners.astar_planner", "GridLegPlanner"),
    "exact": ("balancebot.planner_service.planners.exact.planner", "ExactLegPlanner"),
}
_OMPL_CLASS = ("balancebot.planner_service.planners.ompl_planners", "OmplLegPlanner")


def make_leg_planner(scenario: Scenario, options: PlanOptions) -> LegPlanner:
    """The leg planner for ``options.planner``; ``UNKNOWN_PLANNER`` for an id we do not have."""
    if options.planner not in PLANNER_IDS:
        raise BalanceBotError.of(
            ErrorCode.UNKNOWN_PLANNER,
            f"unknown planner {options.planner!r}; choose one of {', '.join(PLANNER_IDS)}",
            "planner",
        )
    module_name, class_name = _PLANNER_CLASSES.get(options.planner, _OMPL_CLASS)
    # Imported on demand: OMPL's bindings take a while to load and only its planners need them.
    cls = getattr(importlib.import_module(module_name), class_name)
    return cls(scenario, options)


_CLEARANCE_FALLBACK = frozenset(
    {
        ErrorCode.START_OCCUPIED,
        ErrorCode.GOAL_OCCUPIED,
        ErrorCode.START_OUT_OF_BOUNDS,
        ErrorCode.GOAL_OUT_OF_BOUNDS,
        ErrorCode.NO_VALID_PATH,
    }
)
"""Failures of the widened footprint after which the true footprint is tried."""


def plan_mission(
    scenario: Scenario, options: PlanOptions, *, leg_planner: LegPlanner | None = None
) -> Plan:
    """Plan every leg of the mission; raises :class:`BalanceBotError` with a contract code.

    ``leg_planner`` replaces the planner ``options.planner`` names (for experiments); the plan
    still reports ``options.planner``. ``planning_time_s`` starts once the planner's module is
    imported: loading code is start-up, not planning (see :func:`warm_up` for compiled kernels).
    With ``options.clearance_m`` the mission is planned for a wider footprint where that works
    (the plan reports the ``clearance_m`` it kept), else for the true one; the time objective
    keeps at least the planner's tracking margin (``clearance.TRACKING_MARGIN_M``).
    """
    return _timed(plan_route(scenario, options, leg_planner=leg_planner), options)


def plan_route(
    scenario: Scenario, options: PlanOptions, *, leg_planner: LegPlanner | None = None
) -> Route:
    """The mission's route before timing, under :func:`plan_mission`'s clearance rule (its
    plan's ``extra`` says the ``clearance_m`` kept when one was asked); raises
    :class:`BalanceBotError`. Replans (:mod:`.replan`) shape this route once per world."""
    _check_options(options)
    wanted = options.clearance_m
    if options.objective == "time":
        # The tracking margin is the planner's: the fastest plan is the one that can be driven.
        wanted = max(wanted, TRACKING_MARGIN_M)
    if wanted == 0.0:
        return _plan(scenario, options, leg_planner)
    kept = usable_clearance(scenario, wanted)
    if kept > 0.0:
        try:
            return _with_clearance(_plan(widened(scenario, kept), options, leg_planner), kept)
        except BalanceBotError as exc:
            if exc.code not in _CLEARANCE_FALLBACK:
                raise
    return _with_clearance(_plan(scenario, options, leg_planner), 0.0)


def _with_clearance(route: Route, kept: float) -> Route:
    plan = route.plan
    return replace(route, plan=replace(plan, extra={**plan.extra, "clearance_m": kept}))


def _timed(route: Route, options: PlanOptions) -> Plan:
    """The plan of ``route`` under the options' objective, with its trajectory."""
    from balancebot.planner_service.mission import timed

    return timed.with_trajectory(route, options)


@dataclass(frozen=True)
class Route:
    """A planned mission before timing: the plan, each leg with its path, and the spaces the
    legs were verified in (one per set of closed gates)."""

    scenario: Scenario
    plan: Plan
    legs: tuple[tuple[LegSpec, tuple[Point, ...]], ...]
    spaces: Spaces


def _plan(scenario: Scenario, options: PlanOptions, leg_planner: LegPlanner | None) -> Route:
    planner = leg_planner if leg_planner is not None else make_leg_planner(scenario, options)
    began = time.perf_counter()
    spaces = Spaces(scenario)
    legs = mission_legs(scenario)
    _check_endpoints(scenario, legs, spaces)
    taut = options.planner == "exact"
    waypoints = [Waypoint(*scenario.start.xy, kind="start")]
    results: list[LegResult] = []
    routed: list[tuple[LegSpec, tuple[Point, ...]]] = []
    reused: dict[tuple, LegPath] = {}
    for leg in legs:
        leg_began = time.perf_counter()
        path = _leg_path(scenario, leg, planner, spaces, reused, options.time_limit_s, taut)
        points = path.points
        routed.append((leg, tuple(points)))
        waypoints += [Waypoint(float(x), float(y)) for x, y in points[1:-1]]
        waypoints.append(Waypoint(*leg.goal, kind=leg.goal_kind, gate=leg.goal_gate))
        results.append(
            LegResult(
                leg.start_label,
                leg.goal_label,
                postprocess.polyline_length(points),
                time.perf_counter() - leg_began,
                path.optimal_length_m,
                lap=leg.lap,
            )
        )
    drive = [(w.x, w.y) for w in waypoints]
    plan = Plan(
        lap_block=_lap_block(legs, routed),
        planner=options.planner,
        scenario=scenario.name,
        length_m=postprocess.polyline_length(drive),
        planning_time_s=time.perf_counter() - began,
        waypoints=tuple(waypoints),
        legs=tuple(results),
        optimal_length_m=_optimal_length(results),
    )
    return Route(scenario, plan, tuple(routed), spaces)


WARM_UP_SCENARIO = Scenario(
    name="warm-up",
    arena=Arena(0.0, 1.0, 0.0, 1.0),
    robot=RobotSpec(0.1),
    start=Pose(0.2, 0.5),
    goal=Pose(0.8, 0.5),
    obstacles=(CircleObstacle((0.5, 0.5), 0.1),),
)
"""A one-leg mission round one disk: small, but it runs every kernel a planner has."""


def warm_up(planner: str) -> None:
    """Load ``planner``'s code before a mission that is timed; the service's workers do the same
    before they report ready. Planners with compiled (numba) kernels, ``astar`` and ``exact``,
    plan :data:`WARM_UP_SCENARIO` once so their kernels load too; OMPL's planners are compiled
    ahead and only need importing. ``UNKNOWN_PLANNER`` for an id we do not have."""
    options = PlanOptions(planner=planner)
    if planner in _PLANNER_CLASSES:
        plan_mission(WARM_UP_SCENARIO, options)
    else:
        make_leg_planner(WARM_UP_SCENARIO, options)


class Spaces:
    """One configuration space per set of closed gates, sharing the scenario's static part."""

    def __init__(self, scenario: Scenario) -> None:
        self._base = ConfigurationSpace(scenario)
        self._by_closed: dict[frozenset[str], ConfigurationSpace] = {}

    def __call__(self, closed: frozenset[str]) -> ConfigurationSpace:
        if closed not in self._by_closed:
            self._by_closed[closed] = self._base.with_closed_gates(closed)
        return self._by_closed[closed]


def _check_options(options: PlanOptions) -> None:
    c = options.clearance_m
    if not (isinstance(c, int | float) and math.isfinite(c) and 0.0 <= c <= MAX_CLEARANCE_M):
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            f"clearance_m must be between 0 and {MAX_CLEARANCE_M:g} metres, got {c!r}",
            "clearance_m",
        )
    for name in ("time_limit_s", "resolution_m"):
        value = getattr(options, name)
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST,
                f"{name} must be a positive number of "
                f"{'seconds' if name == 'time_limit_s' else 'metres'}, "
                f"got {value!r}",
                name,
            )


@dataclass(frozen=True)
class _EndpointCodes:
    out_of_bounds: ErrorCode
    occupied: ErrorCode


_START = _EndpointCodes(ErrorCode.START_OUT_OF_BOUNDS, ErrorCode.START_OCCUPIED)
_GOAL = _EndpointCodes(ErrorCode.GOAL_OUT_OF_BOUNDS, ErrorCode.GOAL_OCCUPIED)


def _check_endpoints(scenario: Scenario, legs: tuple[LegSpec, ...], spaces: Spaces) -> None:
    """Start, waypoints, enter and exit points and goal must hold the whole footprint, each
    under the gates closed when the robot is there; every problem is reported at once."""
    problems = _endpoint_problems(
        scenario, "start", scenario.start.xy, spaces(legs[0].closed_gates), _START
    )
    seen: set[tuple] = set()
    for leg in legs:
        key = (leg.goal, leg.closed_gates)
        if key in seen:
            continue
        seen.add(key)
        problems += _endpoint_problems(
            scenario, leg.goal_field, leg.goal, spaces(leg.closed_gates), _GOAL
        )
    if problems:
        raise BalanceBotError(problems)


def _endpoint_problems(
    scenario: Scenario, field: str, p: Point, space: ConfigurationSpace, codes: _EndpointCodes
) -> list[Problem]:
    a, r = scenario.arena, scenario.robot.radius
    wall = min(p[0] - a.xmin, a.xmax - p[0], p[1] - a.ymin, a.ymax - p[1])
    if wall <= r:
        where = "outside the arena" if wall < 0.0 else "too close to the arena's edge"
        return [
            Problem(
                codes.out_of_bounds,
                f"{field} {p} is {where}: the footprint (radius {r:g} m) must fit inside",
                field,
            )
        ]
    if not space.point_free(*p):
        return [
            Problem(
                codes.occupied,
                f"{field} {p} is occupied: the footprint (radius {r:g} m) touches an "
                "obstacle, a post or a closed gate",
                field,
            )
        ]
    return []


def _leg_path(
    scenario: Scenario,
    leg: LegSpec,
    planner: LegPlanner,
    spaces: Spaces,
    reused: dict[tuple, LegPath],
    time_limit_s: float,
    taut: bool,
) -> LegPath:
    space = spaces(leg.closed_gates)
    if leg.gate_pass:
        return _gate_pass(scenario, leg, space, taut)
    if math.dist(leg.start, leg.goal) == 0.0:
        return LegPath((leg.start, leg.goal), optimal_length_m=0.0 if taut else None)
    key = (leg.start, leg.goal, leg.closed_gates)
    if key in reused:
        return reused[key]
    raw = planner.plan_leg(leg.start, leg.goal, leg.closed_gates, time_limit_s)
    free = _ExactSegments(space)
    points = _finished(raw.points, leg, free, taut)
    if not free.path_free(points):
        # Never emit a path the exact check rejects, whatever the planner believed.
        raise BalanceBotError.of(
            ErrorCode.NO_VALID_PATH,
            f"leg {leg.start_label} -> {leg.goal_label}: the planner's path "
            "failed the exact collision check",
        )
    path = LegPath(tuple(points), raw.optimal_length_m)
    reused[key] = path
    return path


class _ExactSegments:
    """The exact segment check of one leg's space, remembering its answers: post-processing
    checks every segment it creates, so the final verification only pays for the others."""

    def __init__(self, space: ConfigurationSpace) -> None:
        self._space = space
        self._known: dict[tuple[Point, Point], bool] = {}

    def __call__(self, p: Point, q: Point) -> bool:
        key = (p, q)
        if key not in self._known:
            self._known[key] = self._space.segment_free(p, q)
        return self._known[key]

    def path_free(self, points: list[Point]) -> bool:
        return len(points) >= 2 and all(self(p, q) for p, q in itertools.pairwise(points))


def _finished(
    raw: tuple[Point, ...], leg: LegSpec, free: _ExactSegments, taut: bool
) -> list[Point]:
    if math.dist(raw[0], leg.start) > 1e-9 or math.dist(raw[-1], leg.goal) > 1e-9:
        raise BalanceBotError.of(
            ErrorCode.INTERNAL,
            f"leg {leg.start_label} -> {leg.goal_label}: the planner's "
            f"path runs from {raw[0]} to {raw[-1]}",
        )
    points = [leg.start, *raw[1:-1], leg.goal]
    if taut:
        return points
    return postprocess.postprocess(points, free)


def _gate_pass(scenario: Scenario, leg: LegSpec, space: ConfigurationSpace, taut: bool) -> LegPath:
    index = next(i for i, g in enumerate(scenario.gates) if g.name == leg.goal_gate)
    gate = next(g for g in space.gates if g.name == leg.goal_gate)
    field = f"gates[{index}]"
    if not gate.passable:
        raise BalanceBotError.of(
            ErrorCode.GATE_TOO_NARROW,
            f"gate {gate.name} leaves {gate.clear_width:.3f} m between its "
            f"posts; the footprint needs {gate.required_clear_width:.3f} m",
            field,
        )
    if not space.segment_free(leg.start, leg.goal):
        raise BalanceBotError.of(
            ErrorCode.NO_VALID_PATH,
            f"gate {gate.name}: the straight pass from its enter to its exit point is blocked",
            field,
        )
    # The straight pass is the shortest way through; report it as optimal where optima are.
    optimum = math.dist(leg.start, leg.goal) if taut else None
    return LegPath((leg.start, leg.goal), optimal_length_m=optimum)


def _lap_block(legs: tuple[LegSpec, ...], routed) -> LapBlock | None:
    """Laps 2 to the last repeat exactly (their legs are reused): lap 2 once, then ``laps - 2``
    copies. Each leg adds its path's points after the first to the waypoints."""
    laps = max(leg.lap for leg in legs)
    if laps < 3:
        return None
    w, spans = 1, {}
    for k, (spec, points) in enumerate(routed):
        if spec.goal_kind != "goal":
            a, _, la, _ = spans.get(spec.lap, (w, w, k, k))
            spans[spec.lap] = (a, w + len(points) - 1, la, k + 1)
        w += len(points) - 1
    (wa, wb, la, lb) = spans[2]
    return LapBlock((wa, wb), (la, lb), laps - 2)


def _optimal_length(results: list[LegResult]) -> float | None:
    """The mission's optimum when every planned leg reports its own, else None."""
    values = [leg.optimal_length_m for leg in results]
    if any(v is None for v in values):
        return None
    return sum(values)
