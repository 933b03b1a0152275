"""Whole missions: every planner on every shipped scenario passes the independent checks;
lengths relate as they must; seeds reproduce; bad requests get their contract codes."""

from __future__ import annotations

import math
import threading
from dataclasses import replace

import pytest
from plan_checks import assert_plan_ok, plan_points, plan_problems, polyline_length

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.geometry.cspace import ConfigurationSpace
from balancebot.interface.plan import PLANNER_IDS, PlanOptions
from balancebot.planner_service.mission.planner import plan_mission
from balancebot.planner_service.mission.postprocess import line_of_sight, prune
from balancebot.planner_service.mission.sequencing import mission_legs
from balancebot.planner_service.planners.exact.planner import ExactLegPlanner
from balancebot.planner_service.planners.legs import LegPath
from balancebot.planner_service.planners.ompl_planners import THREADED_TERMINATION, OmplLegPlanner
from balancebot.scenario import catalog
from balancebot.scenario.loader import load_scenario
from balancebot.scenario.model import (
    Arena,
    CircleObstacle,
    GateSpec,
    PolygonObstacle,
    Pose,
    RobotSpec,
    Scenario,
)

WORK_BUDGET = 1200
"""Collision checks per leg for the anytime OMPL planners here: a budget, unlike a time limit,
gives the same plan however loaded the machine is."""


def _valid_scenarios() -> list[str]:
    names = []
    for name in catalog.names():
        try:
            load_scenario(name)
        except BalanceBotError:
            continue  # seed-table5 is shipped to be rejected (GATE_TOO_NARROW)
        names.append(name)
    return names


SCENARIOS = _valid_scenarios()


def _plan(scenario: Scenario, planner: str, seed: int = 0):
    """Plan with settings that keep CI fast and deterministic."""
    if planner in ("astar", "exact"):
        return plan_mission(scenario, PlanOptions(planner=planner))
    if planner in THREADED_TERMINATION or planner == "fmt":
        # PRM* stops on time only; FMT* sizes its one batch of samples from the time limit.
        return plan_mission(scenario, PlanOptions(planner=planner, time_limit_s=0.1, seed=seed))
    options = PlanOptions(planner=planner, time_limit_s=5.0, seed=seed)
    leg = OmplLegPlanner(scenario, options, work_budget=WORK_BUDGET)
    return plan_mission(scenario, options, leg_planner=leg)


_EXACT: dict[str, object] = {}


def _exact(name: str):
    if name not in _EXACT:
        _EXACT[name] = plan_mission(load_scenario(name), PlanOptions(planner="exact"))
    return _EXACT[name]


def test_shipped_scenarios_are_covered() -> None:
    assert "task4-gates-3laps" in SCENARIOS and len(SCENARIOS) >= 5


@pytest.mark.parametrize("planner", PLANNER_IDS)
@pytest.mark.parametrize("name", SCENARIOS)
def test_every_planner_on_every_scenario_passes_the_checks(name: str, planner: str) -> None:
    scenario = load_scenario(name)
    plan = _plan(scenario, planner)
    assert_plan_ok(scenario, plan)
    assert plan.planner == planner and plan.scenario == scenario.name
    assert math.isclose(plan.length_m, sum(leg.length_m for leg in plan.legs), rel_tol=1e-9)
    # Nothing drives a free path shorter than the true optimum.
    optimum = _exact(name).optimal_length_m
    assert plan.length_m >= optimum - 1e-9


def test_exact_reports_its_optimum_and_stays_within_half_a_percent() -> None:
    for name in SCENARIOS:
        plan = _exact(name)
        assert plan.optimal_length_m is not None
        assert plan.optimal_length_m <= plan.length_m + 1e-9
        assert plan.length_m <= 1.005 * plan.optimal_length_m
        assert all(leg.optimal_length_m is not None for leg in plan.legs)


@pytest.mark.parametrize("name", SCENARIOS)
def test_exact_paths_are_taut_so_post_processing_would_remove_nothing(name: str) -> None:
    scenario = load_scenario(name)
    exact = ExactLegPlanner(scenario)
    base = ConfigurationSpace(scenario)
    for leg in mission_legs(scenario):
        if leg.gate_pass or leg.start == leg.goal:
            continue
        points = list(exact.plan_leg(leg.start, leg.goal, leg.closed_gates, 1.0).points)
        free = base.with_closed_gates(leg.closed_gates).segment_free
        assert prune(points, free) == points
        assert line_of_sight(points, free) == points


def test_pruned_astar_is_within_one_percent_of_the_optimum_on_task4() -> None:
    plan = plan_mission(load_scenario("task4-gates-3laps"), PlanOptions(planner="astar"))
    optimum = _exact("task4-gates-3laps").optimal_length_m
    assert plan.length_m <= 1.01 * optimum


def test_legs_gates_and_laps_are_reported_in_order() -> None:
    scenario = load_scenario("task4-gates-3laps")
    plan = plan_mission(scenario, PlanOptions(planner="astar"))
    assert len(plan.legs) == 3 * 8 + 1
    assert (plan.legs[0].start, plan.legs[0].goal) == ("start", "g1.enter")
    assert (plan.legs[-1].start, plan.legs[-1].goal) == ("g4.exit", "goal")
    marks = [(w.kind, w.gate) for w in plan.waypoints if w.kind in ("enter", "exit")]
    assert marks == [(k, f"g{i}") for i in range(1, 5) for k in ("enter", "exit")] * 3
    # Laps 2 and 3 drive lap 2's line again.
    lap2 = [(leg.start, leg.goal, leg.length_m) for leg in plan.legs[8:16]]
    lap3 = [(leg.start, leg.goal, leg.length_m) for leg in plan.legs[16:24]]
    assert lap2 == lap3 and lap2[0][:2] == ("g4.exit", "g1.enter")
    assert all(leg.planning_time_s >= 0.0 for leg in plan.legs)
    assert plan.planning_time_s >= sum(leg.planning_time_s for leg in plan.legs)


@pytest.mark.parametrize("planner", ["astar", "exact"])
def test_deterministic_planners_give_the_same_plan_twice(planner: str) -> None:
    scenario = load_scenario("cluttered-field")
    first = plan_mission(scenario, PlanOptions(planner=planner))
    second = plan_mission(scenario, PlanOptions(planner=planner))
    assert first.waypoints == second.waypoints and first.legs[0].length_m == second.legs[0].length_m


@pytest.mark.parametrize("planner", ["rrtconnect", "bitstar"])
def test_ompl_plans_reproduce_with_the_same_seed(planner: str) -> None:
    scenario = load_scenario("seed-gates-x10")
    assert _plan(scenario, planner, seed=4).waypoints == _plan(scenario, planner, seed=4).waypoints


def test_concurrent_missions_match_sequential_ones() -> None:
    names = ["seed-gates-x10", "u-turns", "cluttered-field", "slalom"]
    expected = {n: plan_mission(load_scenario(n), PlanOptions()).waypoints for n in names}
    got: dict[str, object] = {}

    def work(name: str) -> None:
        got[name] = plan_mission(load_scenario(name), PlanOptions()).waypoints

    threads = [threading.Thread(target=work, args=(n,)) for n in names]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert got == expected


# ----- errors ---------------------------------------------------------------------------------

ARENA = Arena(-1.0, 1.0, -1.0, 1.0)
ROBOT = RobotSpec(0.2)


def _scenario(**fields) -> Scenario:
    base = {
        "name": "t",
        "arena": ARENA,
        "robot": ROBOT,
        "start": Pose(-0.6, 0.0),
        "goal": Pose(0.6, 0.0),
        "obstacles": (CircleObstacle((0.0, 0.0), 0.2),),
    }
    base.update(fields)
    return Scenario(**base)


@pytest.mark.parametrize(
    ("fields", "code", "field"),
    [
        ({"start": Pose(0.0, 0.05)}, ErrorCode.START_OCCUPIED, "start"),
        ({"start": Pose(-1.2, 0.0)}, ErrorCode.START_OUT_OF_BOUNDS, "start"),
        ({"start": Pose(-0.95, 0.0)}, ErrorCode.START_OUT_OF_BOUNDS, "start"),
        ({"goal": Pose(0.25, 0.0)}, ErrorCode.GOAL_OCCUPIED, "goal"),
        ({"goal": Pose(0.6, 1.5)}, ErrorCode.GOAL_OUT_OF_BOUNDS, "goal"),
        ({"waypoints": ((0.1, 0.1),)}, ErrorCode.GOAL_OCCUPIED, "waypoints[0]"),
        # Its enter point (centre - standoff * normal) falls in the disk.
        (
            {"gates": (GateSpec("g", (0.4, 0.3), (0.4, -0.3)),)},
            ErrorCode.GOAL_OCCUPIED,
            "gates[0].enter",
        ),
    ],
)
def test_bad_end_points_get_their_codes(fields, code, field) -> None:
    with pytest.raises(BalanceBotError) as err:
        plan_mission(_scenario(**fields), PlanOptions(planner="astar"))
    assert (err.value.code, err.value.field) == (code, field)


def test_every_bad_end_point_is_reported_at_once() -> None:
    with pytest.raises(BalanceBotError) as err:
        plan_mission(_scenario(start=Pose(0.0, 0.0), goal=Pose(2.0, 0.0)), PlanOptions())
    assert [p.code for p in err.value.problems] == [
        ErrorCode.START_OCCUPIED,
        ErrorCode.GOAL_OUT_OF_BOUNDS,
    ]


@pytest.mark.parametrize(
    ("options", "code", "field"),
    [
        (PlanOptions(planner="dijkstra"), ErrorCode.UNKNOWN_PLANNER, "planner"),
        (PlanOptions(time_limit_s=0.0), ErrorCode.INVALID_REQUEST, "time_limit_s"),
        (PlanOptions(time_limit_s=math.nan), ErrorCode.INVALID_REQUEST, "time_limit_s"),
        (PlanOptions(resolution_m=-0.01), ErrorCode.INVALID_REQUEST, "resolution_m"),
    ],
)
def test_bad_options_get_their_codes(options, code, field) -> None:
    with pytest.raises(BalanceBotError) as err:
        plan_mission(_scenario(), options)
    assert (err.value.code, err.value.field) == (code, field)


@pytest.mark.parametrize("planner", ["astar", "exact", "rrtconnect"])
def test_a_wall_across_the_arena_is_no_valid_path(planner: str) -> None:
    wall = PolygonObstacle(((-0.05, -1.1), (0.05, -1.1), (0.05, 1.1), (-0.05, 1.1)))
    with pytest.raises(BalanceBotError) as err:
        plan_mission(_scenario(obstacles=(wall,)), PlanOptions(planner=planner, time_limit_s=0.05))
    assert err.value.code == ErrorCode.NO_VALID_PATH


def test_a_gate_too_narrow_for_the_footprint() -> None:
    gate = GateSpec("slot", (0.5, 0.1), (0.5, -0.1), post_radius=0.02)
    with pytest.raises(BalanceBotError) as err:
        plan_mission(_scenario(obstacles=(), gates=(gate,)), PlanOptions())
    assert (err.value.code, err.value.field) == (ErrorCode.GATE_TOO_NARROW, "gates[0]")


class _StraightLine:
    """A leg planner that believes every straight line is free."""

    def plan_leg(self, start, goal, closed_gates, time_limit_s) -> LegPath:
        return LegPath((start, goal))


def test_a_colliding_leg_is_never_emitted() -> None:
    with pytest.raises(BalanceBotError) as err:
        plan_mission(_scenario(), PlanOptions(), leg_planner=_StraightLine())
    assert err.value.code == ErrorCode.NO_VALID_PATH


def test_a_trivial_mission_without_gates() -> None:
    plan = plan_mission(_scenario(obstacles=()), PlanOptions(planner="astar"))
    assert plan_points(plan) == [(-0.6, 0.0), (0.6, 0.0)]
    assert [w.kind for w in plan.waypoints] == ["start", "goal"]
    assert math.isclose(plan.length_m, 1.2) and polyline_length(plan_points(plan)) == plan.length_m


# ----- the independent checker itself must be able to fail ------------------------------------

DOOR = GateSpec("door", (0.0, 0.4), (0.0, -0.4))  # normal +x
ONE_GATE = Scenario(
    name="door",
    arena=Arena(-1.5, 1.5, -1.5, 1.5),
    robot=ROBOT,
    start=Pose(-1.0, 0.0),
    goal=Pose(1.0, 0.0),
    gates=(DOOR,),
)


@pytest.mark.parametrize(
    ("changes", "points", "complaint"),
    [
        ({}, [(-1.0, 0.0), (1.0, 0.0)], None),
        (
            {"start": Pose(1.0, 0.0), "goal": Pose(-1.0, 0.0)},
            [(1.0, 0.0), (-1.0, 0.0)],
            "crosses gate door the wrong way",
        ),
        # Through the door, then straight back through it: open, but a wrong-way pass.
        (
            {"goal": Pose(-1.0, 0.0)},
            [(-1.0, 0.0), (1.0, 0.0), (-1.0, 0.0)],
            "crosses gate door the wrong way",
        ),
        ({}, [(-1.0, 0.0), (0.0, 0.45), (1.0, 0.0)], "into gate door left post"),
        ({}, [(-1.0, 0.0), (-1.0, 1.45), (1.0, 0.0)], "outside the arena"),
        ({}, [(-1.0, 0.0), (0.5, 0.0)], "not at the goal"),
        ({"laps": 2}, [(-1.0, 0.0), (1.0, 0.0)], "only 1 of 2 laps"),
        (
            {"laps": 2},
            [(-1.0, 0.0), (1.0, 0.0), (1.0, 1.0), (-1.0, 1.0), (-1.0, 0.0), (1.0, 0.0)],
            None,
        ),
        # Back round the closed door, too close to its bar.
        (
            {"laps": 2},
            [(-1.0, 0.0), (1.0, 0.0), (0.05, 0.3), (-1.0, 0.0), (1.0, 0.0)],
            "closed bar of gate door",
        ),
        ({"waypoints": ((-1.0, 1.0),)}, [(-1.0, 0.0), (1.0, 0.0)], "is not on the path"),
    ],
)
def test_the_checker_catches_each_rule(changes, points, complaint) -> None:
    problems = plan_problems(replace(ONE_GATE, **changes), points)
    if complaint is None:
        assert problems == []
    else:
        assert any(complaint in p for p in problems), problems
