"""OMPL's geometric planners on one leg: RRT-Connect, RRT*, Informed RRT*, BIT*, PRM*, FMT*,
AORRTC (OMPL 2.x nanobind bindings).

Set-up per leg: a 2-D real vector space bounded by the arena shrunk by the footprint radius (so
every state keeps the footprint inside the walls), a state validity checker asking
:meth:`FclWorld.disk_collides` and a motion validator asking the exact capsule test
:meth:`FclWorld.segment_collides` with the leg's closed gates. An exact motion validator makes
OMPL's usual discretisation resolution moot: no edge can slip between two checked states, and no
obstacle is too thin to be seen. The simplified path is still verified exactly
(:meth:`FclWorld.path_collides`) and rejected if it fails.

Every planner optimises path length. RRT-Connect returns its first solution; the optimising
planners (RRT*, Informed RRT*, BIT*, PRM*, AORRTC) use the whole time limit; FMT* searches one
batch of samples sized to the time limit (:data:`FMT_SAMPLES_PER_SECOND`). Then OMPL's path
simplifier runs once. Only an exact solution counts: an approximate one is a failure
(``TIMEOUT`` when the time ran out, ``NO_VALID_PATH`` when start and goal lie in different parts
of the free space or the planner gave up early).

Reproducibility: OMPL seeds each new random generator from one process-wide seed generator. Each
leg re-seeds it (``seed + leg index``, the index counted per planner object) before building
anything, so the same seed gives the same samples. Planners that stop on time still differ run to
run by how far they got; pass ``work_budget`` to stop them after a fixed number of collision
checks instead, which makes them reproducible too (not PRM*: see
:data:`THREADED_TERMINATION`). The seed generator is global, so legs of
concurrent missions take turns through :data:`_OMPL_LOCK` (``solve`` holds the GIL anyway).

Output hygiene: OMPL's log is silenced (``LOG_NONE``) unless a level is asked for. The bindings
report "nanobind: leaked ..." at interpreter exit for any OMPL object still alive then, and
nanobind's switch for that (``set_leak_warnings``) is not exposed by the ``ompl`` module. So no
OMPL object outlives a leg: they are locals of :func:`_solve`, nothing returned holds one, and
the callbacks close over the world only, never over the space information (a cycle through
nanobind's ``std::function`` caster would be invisible to the garbage collector and leak).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import shapely
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.geometry.cspace import ConfigurationSpace
from balancebot.geometry.world import FclWorld
from balancebot.interface.plan import PlanOptions
from balancebot.planner_service.planners.legs import LegPath, Point
from balancebot.scenario.model import Scenario

PLANNERS: dict[str, Callable[[ob.SpaceInformation], ob.Planner]] = {
    "rrtconnect": og.RRTConnect,
    "rrtstar": og.RRTstar,
    "informedrrtstar": og.InformedRRTstar,
    "bitstar": og.BITstar,
    "prmstar": og.PRMstar,
    "fmt": og.FMT,
    "aorrtc": og.AORRTC,
}
"""OMPL planner ids of docs/interface.md and the OMPL class each one runs."""

THREADED_TERMINATION = frozenset({"prmstar"})
"""Planners that evaluate their termination condition on a thread of their own (PRM* grows its
roadmap while a second thread looks for a solution). A condition written in Python would need
the GIL there while ``solve`` holds it: a deadlock. They only take OMPL's own timed condition."""

FMT_SAMPLES_PER_SECOND = 4000
"""FMT* samples per second of time limit (it is not anytime: it searches one fixed batch)."""

FMT_MIN_SAMPLES = 200
"""Fewest samples FMT* gets, however short the time limit."""

BOUNDS_MARGIN_M = 1e-9
"""Extra metres the state bounds stay off the walls, so no sample sits exactly on a wall."""

_OMPL_LOCK = threading.Lock()


@dataclass(frozen=True)
class _Outcome:
    points: tuple[Point, ...] | None
    status: str
    elapsed_s: float

    @property
    def reason(self) -> str:
        return self.status.lower().replace("_", " ")


class OmplLegPlanner:
    """A :class:`~balancebot.planner_service.planners.legs.LegPlanner` running one OMPL planner.

    ``work_budget``: when set, anytime planners stop after this many collision checks (state and
    motion checks together) or at the time limit, whichever comes first; runs with the same seed
    and budget then give the same path. ``log_level``: OMPL's log level (default: silent).
    Use one object per mission: it counts legs for the seeds and caches a world per gate state.
    """

    def __init__(
        self,
        scenario: Scenario,
        options: PlanOptions,
        *,
        work_budget: int | None = None,
        log_level: ou.LogLevel = ou.LogLevel.LOG_NONE,
    ) -> None:
        if options.planner not in PLANNERS:
            raise BalanceBotError.of(
                ErrorCode.UNKNOWN_PLANNER,
                f"unknown OMPL planner {options.planner!r}; known: {', '.join(PLANNERS)}",
                "planner",
            )
        if work_budget is not None and options.planner in THREADED_TERMINATION:
            raise ValueError(
                f"{options.planner} cannot stop on a work budget: it evaluates its "
                "termination condition on a second thread"
            )
        self._scenario = scenario
        self._planner = options.planner
        self._seed = options.seed
        self._work_budget = work_budget
        self._log_level = log_level
        self._legs = 0
        self._worlds: dict[frozenset[str], FclWorld] = {}

    def plan_leg(
        self, start: Point, goal: Point, closed_gates: frozenset[str], time_limit_s: float
    ) -> LegPath:
        world = self._world(closed_gates)
        for point, code, name in (
            (start, ErrorCode.START_OCCUPIED, "start"),
            (goal, ErrorCode.GOAL_OCCUPIED, "goal"),
        ):
            if world.disk_collides(*point):
                raise BalanceBotError.of(
                    code, f"{self._planner}: the leg's {name} {point} is not free"
                )
        seed = _ompl_seed(self._seed, self._legs)
        self._legs += 1
        with _OMPL_LOCK:
            ou.setLogLevel(self._log_level)
            ou.RNG.setSeed(seed)
            outcome = _solve(
                self._planner, self._bounds(), world, start, goal, time_limit_s, self._work_budget
            )
        if outcome.points is None:
            raise self._failure(outcome, start, goal, closed_gates, time_limit_s)
        bad = world.path_collides(outcome.points)
        if bad is not None:
            raise BalanceBotError.of(
                ErrorCode.NO_VALID_PATH,
                f"{self._planner}: segment {bad} of its path failed the exact collision check; "
                "the path was rejected",
            )
        return LegPath(outcome.points)

    def _world(self, closed_gates: frozenset[str]) -> FclWorld:
        if closed_gates not in self._worlds:
            self._worlds[closed_gates] = FclWorld(self._scenario, closed_gates)
        return self._worlds[closed_gates]

    def _bounds(self) -> tuple[float, float, float, float]:
        a, r = self._scenario.arena, self._scenario.robot.radius + BOUNDS_MARGIN_M
        return (a.xmin + r, a.xmax - r, a.ymin + r, a.ymax - r)

    def _failure(
        self,
        outcome: _Outcome,
        start: Point,
        goal: Point,
        closed_gates: frozenset[str],
        time_limit_s: float,
    ) -> BalanceBotError:
        cspace = ConfigurationSpace(self._scenario, closed_gates)
        if not same_free_component(cspace, start, goal):
            return BalanceBotError.of(
                ErrorCode.NO_VALID_PATH,
                f"no path from {start} to {goal}: they lie in different parts of the free space",
            )
        if outcome.elapsed_s >= 0.95 * time_limit_s:
            return BalanceBotError.of(
                ErrorCode.TIMEOUT,
                f"{self._planner} found no path from {start} to {goal} "
                f"within {time_limit_s:g} s ({outcome.reason})",
            )
        return BalanceBotError.of(
            ErrorCode.NO_VALID_PATH,
            f"{self._planner} found no path from {start} to {goal} ({outcome.reason})",
        )


def _ompl_seed(seed: int, leg: int) -> int:
    """OMPL's seed for a leg: in [1, 2**32 - 1] (OMPL ignores 0 and keeps 32 bits)."""
    return (seed + leg) % (2**32 - 1) + 1


class _ExactMotionValidator(ob.MotionValidator):
    """OMPL motion validator asking the world's exact swept-footprint (capsule) test."""

    def __init__(self, si: ob.SpaceInformation, world: FclWorld, counter: list[int]) -> None:
        super().__init__(si)
        self._world = world
        self._counter = counter

    def checkMotion(self, s1: ob.State, s2: ob.State) -> bool:
        self._counter[0] += 1
        return not self._world.segment_collides((s1[0], s1[1]), (s2[0], s2[1]))


def _solve(
    planner: str,
    bounds: tuple[float, float, float, float],
    world: FclWorld,
    start: Point,
    goal: Point,
    time_limit_s: float,
    work_budget: int | None,
) -> _Outcome:
    """Plan one leg; every OMPL object is local here and gone when this returns."""
    space = ob.RealVectorStateSpace(2)
    box = ob.RealVectorBounds(2)
    box.setLow(0, bounds[0])
    box.setHigh(0, bounds[1])
    box.setLow(1, bounds[2])
    box.setHigh(1, bounds[3])
    space.setBounds(box)
    ss = og.SimpleSetup(space)
    checks = [0]

    def is_valid(state: ob.State) -> bool:
        checks[0] += 1
        return not world.disk_collides(state[0], state[1])

    ss.setStateValidityChecker(is_valid)
    si = ss.getSpaceInformation()
    si.setMotionValidator(_ExactMotionValidator(si, world, checks))
    ss.setStartAndGoalStates(_state(space, start), _state(space, goal))
    ss.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    algorithm = PLANNERS[planner](si)
    if planner == "fmt":
        algorithm.setNumSamples(max(FMT_MIN_SAMPLES, int(FMT_SAMPLES_PER_SECOND * time_limit_s)))
    ss.setPlanner(algorithm)
    began = time.perf_counter()
    status = ss.solve(_termination(time_limit_s, work_budget, checks))
    elapsed = time.perf_counter() - began
    if not ss.haveExactSolutionPath():
        return _Outcome(None, status.getStatus().name, elapsed)
    ss.simplifySolution()
    path = ss.getSolutionPath()
    points = [
        (float(path.getState(i)[0]), float(path.getState(i)[1]))
        for i in range(path.getStateCount())
    ]
    # OMPL's path ends on the exact start and goal states; write them back bit for bit anyway
    # so the legs of a mission join exactly.
    points[0], points[-1] = start, goal
    return _Outcome(tuple(points), status.getStatus().name, elapsed)


def _state(space: ob.RealVectorStateSpace, p: Point) -> ob.State:
    state = space.allocState()
    state[0], state[1] = float(p[0]), float(p[1])
    return state


def _termination(
    time_limit_s: float, work_budget: int | None, checks: list[int]
) -> ob.PlannerTerminationCondition:
    """Stop at the time limit, or also once ``work_budget`` collision checks are spent."""
    timed = ob.timedPlannerTerminationCondition(time_limit_s)
    if work_budget is None:
        return timed
    spent = ob.PlannerTerminationCondition(lambda: checks[0] >= work_budget)
    return ob.plannerOrTerminationCondition(timed, spent)


def same_free_component(cspace: ConfigurationSpace, p: Point, q: Point) -> bool:
    """False only when ``p`` and ``q`` lie in different connected parts of the free space.

    :attr:`ConfigurationSpace.free` under-approximates the free space (by < 0.1 mm), so two
    parts it shows apart are apart unless joined by a sliver thinner than that; a point it
    leaves out counts as connected (no claim).
    """
    free = cspace.free
    parts = list(getattr(free, "geoms", [free]))

    def part_of(point: Point) -> int | None:
        hits = [i for i, part in enumerate(parts) if shapely.intersects(part, shapely.Point(point))]
        return hits[0] if hits else None

    a, b = part_of(p), part_of(q)
    return a is None or b is None or a == b
