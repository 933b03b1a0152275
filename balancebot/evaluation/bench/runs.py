"""The planner benchmark's runner: cases x planners x seeds, one :class:`RunRecord` per run.

Each run plans the whole mission once (``plan_mission`` locally, or any ``PlanFn`` such as the
Zenoh client) and measures the plan independently of the planner that made it:

- ``length_ratio``: the driven length over the exact optimum of the same case, the ``exact``
  planner's ``optimal_length_m`` (its arcs, not its drivable polyline), computed once per case;
- ``min_clearance_m``: the smallest exact clearance of the footprint swept along the driven
  polyline to any post, obstacle or wall, every gate open (gate bars are not physical);
- ``waypoints``: the plan's waypoint count after pruning;
- ``lap_time_s`` (optional): the time the kinematic plant under pure pursuit takes to drive the
  plan, divided by the number of laps;
- ``planned_time_s``: the duration of the plan's trajectory (objective ``length``: its polyline
  with a stop at every corner, as RTR drives it), and ``time_planned_time_s`` the duration of
  the same planner's ``time`` plan of the case (its route shaped and timed for speed);
- ``driven_time_s``, ``driven_contact`` (with ``drive``): the ``time`` plan driven by the
  trajectory tracker on that simulator (``kinematic`` or ``dynamic``): the mission's time and
  whether the true footprint touched anything;
- ``optimal_time_s``, ``time_ratio`` (with ``optimal``): the case's independent minimum-time
  reference (:mod:`.optimal_time`, solved once per case, warm-started from the first time plan)
  and ``time_planned_time_s`` over it; ``floor_time_s``, the floor ``L / v_max + v_max / a_max``
  of the exact optimum ``L``; ``driven_min_clearance_m`` (with ``drive``): the driven true
  footprint's least clearance.

A failed run is a record too (``solved`` false, its error code, the time it took).
"""

from __future__ import annotations

import itertools
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import asdict, dataclass, fields, replace

from balancebot.errors import BalanceBotError
from balancebot.evaluation.bench.sets import BenchCase, warm_up_case
from balancebot.evaluation.bench.store import RunKey
from balancebot.geometry.cspace import ConfigurationSpace
from balancebot.interface.plan import Plan, PlanOptions

PlanFn = Callable[[BenchCase, PlanOptions], Plan]

OPTIMUM_PLANNER = "exact"
DRIVE_MARGIN_M = 0.05
"""The ``time`` plans keep this tracking margin from the posts where it fits (as ``task gates``
does), so that the driven ones can be driven without contact."""
WARM_UP_TIME_LIMIT_S = 2.0


class BenchAbort(BalanceBotError):
    """A failure of the bench itself, not of a run (the service vanished): it stops the bench;
    the runs finished so far stay saved."""


@dataclass(frozen=True)
class BenchConfig:
    """What to run: planner ids, seeds ``0 .. runs - 1``, the time limit of each leg in
    seconds, and whether to drive each plan in the kinematic simulator."""

    planners: tuple[str, ...]
    runs: int = 3
    time_limit_s: float = 0.5
    kinematic_lap: bool = False
    timed: bool = False
    drive: str | None = None
    optimal: bool = False
    """Also solve each case's minimum-time reference (``optimal_time``, CasADi + IPOPT)."""

    @property
    def seeds(self) -> range:
        return range(self.runs)


@dataclass(frozen=True)
class RunRecord:
    """One finished run. Lengths in metres, times in seconds; None where a run has no value."""

    scenario: str
    planner: str
    seed: int
    solved: bool
    planning_time_s: float
    length_m: float | None
    length_ratio: float | None
    min_clearance_m: float | None
    waypoints: int | None
    optimal_length_m: float | None
    time_limit_s: float
    error: str | None = None
    message: str | None = None
    lap_time_s: float | None = None
    planned_time_s: float | None = None
    time_planned_time_s: float | None = None
    driven_time_s: float | None = None
    driven_contact: bool | None = None
    optimal_time_s: float | None = None
    time_ratio: float | None = None
    floor_time_s: float | None = None
    driven_min_clearance_m: float | None = None

    @property
    def key(self) -> RunKey:
        return (self.scenario, self.planner, self.seed)

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, obj: dict) -> RunRecord:
        return cls(**{f.name: obj[f.name] for f in fields(cls) if f.name in obj})


def local_plan(case: BenchCase, options: PlanOptions) -> Plan:
    """Plan in this process."""
    from balancebot.planner_service.mission.planner import plan_mission

    return plan_mission(case.scenario, options)


def run_keys(cases: Iterable[BenchCase], config: BenchConfig) -> list[RunKey]:
    """Every run of the bench: per case, per seed, every planner (so a partial bench still
    compares all planners)."""
    return [
        (case.name, planner, seed)
        for case, seed, planner in itertools.product(cases, config.seeds, config.planners)
    ]


class BenchRunner:
    """Runs single runs; thread-safe, so several may be in flight (through the service)."""

    def __init__(self, config: BenchConfig, plan_fn: PlanFn = local_plan) -> None:
        self.config = config
        self._plan = plan_fn
        self._optima: dict[str, float | None] = {}
        self._optimal_times: dict[str, float | None] = {}
        self._spaces: dict[str, ConfigurationSpace] = {}
        self._locks: dict[str, threading.Lock] = {}
        self._guard = threading.Lock()

    def remember(self, records: Iterable[RunRecord]) -> None:
        """Take the optima of earlier runs (a resumed bench) instead of planning them again."""
        for record in records:
            if record.optimal_length_m is not None:
                self._optima.setdefault(record.scenario, record.optimal_length_m)
            if record.optimal_time_s is not None:
                self._optimal_times.setdefault(record.scenario, record.optimal_time_s)

    def warm_up(self, copies: int = 1) -> None:
        """Plan a tiny case once with every planner (``copies`` at a time, to reach every
        worker of a service), unrecorded: imports and JIT compilation are start-up costs, not
        any run's planning time."""
        case = warm_up_case()
        jobs = [
            PlanOptions(p, WARM_UP_TIME_LIMIT_S, 0, case.resolution_m)
            for p in self.config.planners
            for _ in range(copies)
        ]

        def plan(options: PlanOptions) -> None:
            try:
                self._plan(case, options)
            except BenchAbort:
                raise
            except BalanceBotError:
                pass  # a planner that fails here fails the real runs too, where it is recorded

        with ThreadPoolExecutor(max_workers=copies) as pool:
            for _ in pool.map(plan, jobs):
                pass

    def run(self, case: BenchCase, planner: str, seed: int) -> RunRecord:
        options = PlanOptions(planner, self.config.time_limit_s, seed, case.resolution_m)
        began = time.perf_counter()
        try:
            plan = self._plan(case, options)
        except BenchAbort:
            raise
        except BalanceBotError as exc:
            return self._failure(case, planner, seed, time.perf_counter() - began, exc)
        if planner == OPTIMUM_PLANNER and plan.optimal_length_m is not None:
            with self._guard:
                self._optima.setdefault(case.name, plan.optimal_length_m)
        optimum = self.optimum(case)
        drive = [(w.x, w.y) for w in plan.waypoints]
        lap = kinematic_lap_time(case, plan) if self.config.kinematic_lap else None
        timing = self._timing(case, options) if self.config.timed else {}
        return RunRecord(
            planned_time_s=_duration(plan),
            **timing,
            scenario=case.name,
            planner=planner,
            seed=seed,
            solved=True,
            planning_time_s=plan.planning_time_s,
            length_m=plan.length_m,
            length_ratio=plan.length_m / optimum if optimum else None,
            min_clearance_m=min_clearance(self._space(case), drive),
            waypoints=len(plan.waypoints),
            optimal_length_m=optimum,
            time_limit_s=self.config.time_limit_s,
            lap_time_s=lap,
        )

    def _timing(self, case: BenchCase, options: PlanOptions) -> dict:
        """The ``time`` plan's duration, and what driving it took (``config.drive``)."""
        try:
            plan = self._plan(case, replace(options, objective="time", clearance_m=DRIVE_MARGIN_M))
        except BenchAbort:
            raise
        except BalanceBotError:
            return {}
        found = {"time_planned_time_s": _duration(plan)}
        if self.config.drive is not None:
            found.update(driven_time(case, plan, self.config.drive))
        if self.config.optimal:
            optimal = self.optimal_time(case, plan)
            found["optimal_time_s"] = optimal
            found["time_ratio"] = None if optimal is None else _duration(plan) / optimal
            found["floor_time_s"] = self.floor_time(case, plan)
        return found

    def floor_time(self, case: BenchCase, plan: Plan) -> float | None:
        """``L / v_max + v_max / a_max`` of the case's exact optimum ``L`` at the plan's limits."""
        length = self.optimum(case)
        limits = plan.extra["trajectory"]["limits"]
        if length is None:
            return None
        v, a = limits["wheel_speed_mps"], limits["accel_mps2"]
        return length / v + v / a

    def optimal_time(self, case: BenchCase, plan: Plan) -> float | None:
        """The case's minimum-time reference, solved once (from ``plan``'s trajectory)."""
        with self._guard:
            lock = self._locks.setdefault(("optimal", case.name), threading.Lock())
        with lock:
            if case.name not in self._optimal_times:
                from balancebot.evaluation.bench.optimal_time import solve
                from balancebot.interface.trajectory import from_wire

                traj = from_wire(plan.extra["trajectory"])
                value = None
                if case.scenario.gates:
                    value = solve(case.scenario, traj.rows(), traj.limits).duration_s
                with self._guard:
                    self._optimal_times[case.name] = value
            return self._optimal_times[case.name]

    def optimum(self, case: BenchCase) -> float | None:
        """The exact optimum of the case's whole mission, planned once; None if it has none."""
        with self._guard:
            lock = self._locks.setdefault(case.name, threading.Lock())
        with lock:
            if case.name not in self._optima:
                options = PlanOptions(
                    OPTIMUM_PLANNER, self.config.time_limit_s, 0, case.resolution_m
                )
                try:
                    value = self._plan(case, options).optimal_length_m
                except BalanceBotError:
                    value = None
                with self._guard:
                    self._optima[case.name] = value
            return self._optima[case.name]

    def _space(self, case: BenchCase) -> ConfigurationSpace:
        with self._guard:
            if case.name not in self._spaces:
                self._spaces[case.name] = ConfigurationSpace(case.scenario, closed_gates=())
            return self._spaces[case.name]

    def _failure(
        self, case: BenchCase, planner: str, seed: int, elapsed: float, exc: BalanceBotError
    ) -> RunRecord:
        problem = exc.problems[0]
        return RunRecord(
            scenario=case.name,
            planner=planner,
            seed=seed,
            solved=False,
            planning_time_s=elapsed,
            length_m=None,
            length_ratio=None,
            min_clearance_m=None,
            waypoints=None,
            optimal_length_m=self.optimum(case),
            time_limit_s=self.config.time_limit_s,
            error=str(problem.code),
            message=problem.message,
        )


def min_clearance(space: ConfigurationSpace, points: list[tuple[float, float]]) -> float:
    """Smallest clearance, in metres, of the footprint swept along the polyline."""
    if len(points) == 1:
        return space.clearance(*points[0])
    return min(space.segment_clearance(a, b) for a, b in itertools.pairwise(points))


def execute(
    runner: BenchRunner, cases: dict[str, BenchCase], keys: Iterable[RunKey], in_flight: int = 1
) -> Iterator[RunRecord]:
    """Run ``keys`` and yield each record as it finishes; ``in_flight`` > 1 keeps that many
    runs going at once (worth it only when they run elsewhere, as through the service)."""
    if in_flight <= 1:
        for name, planner, seed in keys:
            yield runner.run(cases[name], planner, seed)
        return
    pending: set[Future] = set()
    todo = iter(keys)
    with ThreadPoolExecutor(max_workers=in_flight) as pool:
        try:
            while True:
                for name, planner, seed in itertools.islice(todo, in_flight - len(pending)):
                    pending.add(pool.submit(runner.run, cases[name], planner, seed))
                if not pending:
                    return
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in finished:
                    yield future.result()
        finally:
            for future in pending:
                future.cancel()


def kinematic_lap_time(case: BenchCase, plan: Plan, dt: float = 0.02) -> float | None:
    """Seconds per lap for the kinematic plant, pure pursuit on the truth pose, to drive the
    plan from its start pose; None if it does not arrive within a generous time cap."""
    from balancebot.controller.sim.kinematic_plant import KinematicPlant
    from balancebot.controller.tracking.pursuit import PurePursuitTracker, PursuitParams

    points = [(w.x, w.y) for w in plan.waypoints]
    if len(points) < 2 or plan.length_m <= 0.0:
        return 0.0
    params = PursuitParams()
    start = case.scenario.start
    plant = KinematicPlant(start_pose=(start.x, start.y, start.theta))
    tracker = PurePursuitTracker(points, params)
    # Cruising speed, with room for every turn on the spot and the slowdowns before stops.
    cap = 3.0 * plan.length_m / params.desired_speed + 2.0 * len(points) + 10.0
    while not tracker.done and plant.t < cap:
        truth = plant.truth
        v, omega = tracker.step(dt, (truth.x, truth.y, truth.theta))
        plant.step_velocity(v, omega, dt)
    if not tracker.done:
        return None
    return plant.t / case.scenario.laps


def _duration(plan: Plan) -> float | None:
    traj = plan.extra.get("trajectory")
    return None if traj is None else float(traj["duration_s"])


def driven_time(case: BenchCase, plan: Plan, plant: str) -> dict:
    """The ``time`` plan of ``case`` driven by the trajectory tracker on the simulator ``plant``
    (the tasks' robot, odometry feedback): its mission time and whether it touched anything."""
    from balancebot.evaluation.gates_task import run_gates
    from balancebot.evaluation.tasks import TaskOptions

    options = TaskOptions(plant=plant, tracker="trajectory")
    result = run_gates(options, case.scenario, plan, plan.extra.get("clearance_m", 0.0))
    arrived = result.drive.completed
    return {
        "driven_time_s": result.duration_s if arrived else None,
        "driven_contact": result.contact,
        "driven_min_clearance_m": result.min_clearance_m,
    }
