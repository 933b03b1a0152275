"""The ``astar`` leg planner: endpoints off the grid's free cells, components, errors, missions."""

from __future__ import annotations

import itertools
import math

import pytest
from plan_checks import assert_plan_ok

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.geometry.cspace import ConfigurationSpace
from balancebot.interface.plan import PlanOptions
from balancebot.planner_service.mission.planner import plan_mission
from balancebot.planner_service.planners.astar_planner import GridLegPlanner
from balancebot.scenario.loader import load_scenario, parse_scenario

OPTIONS = PlanOptions(resolution_m=0.01)


def scenario(obstacles: list[dict], start=(-0.5, 0.0), goal=(0.5, 0.0), width=0.0):
    return parse_scenario(
        {
            "version": 1,
            "name": "t",
            "arena": {"xmin": -1.0, "xmax": 1.0, "ymin": -1.0, "ymax": 1.0},
            "robot": {"max_width": width},
            "start": {"x": start[0], "y": start[1], "theta": 0.0},
            "goal": {"x": goal[0], "y": goal[1]},
            "obstacles": obstacles,
        }
    )


def box(x0, y0, x1, y1) -> dict:
    return {"polygon": [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]}


def assert_leg_ok(sc, path, start, goal, closed=frozenset()):
    space = ConfigurationSpace(sc, closed)
    assert path.points[0] == start and path.points[-1] == goal
    assert all(space.segment_free(p, q) for p, q in itertools.pairwise(path.points))
    assert all(p != q for p, q in itertools.pairwise(path.points))


def test_leg_around_a_disk_is_free_and_near_the_detour_length():
    sc = scenario([{"circle": {"center": [0.0, 0.0], "radius": 0.3}}], width=0.1)
    path = GridLegPlanner(sc, OPTIONS).plan_leg((-0.6, 0.0), (0.6, 0.0), frozenset(), 1.0)
    assert_leg_ok(sc, path, (-0.6, 0.0), (0.6, 0.0))
    # Tangent + arc + tangent around the inflated disk (R = 0.35) from distance 0.6 each side.
    d, big_r = 0.6, 0.35
    tangent = math.sqrt(d * d - big_r * big_r)
    arc = big_r * (math.pi - 2.0 * math.acos(big_r / d))
    length = sum(math.dist(p, q) for p, q in itertools.pairwise(path.points))
    # An octile path is at most 1 / cos(pi / 8) ~ 8.2 % longer than the curve it follows.
    assert 2 * tangent + arc <= length <= 1.09 * (2 * tangent + arc) + 0.05


def test_start_in_a_blocked_cell_connects_by_an_exact_segment():
    # A point robot 3 mm from a disk: the raster blocks the cell holding it.
    sc = scenario([{"circle": {"center": [0.0, 0.0], "radius": 0.5}}], start=(0.503, 0.0005))
    planner = GridLegPlanner(sc, OPTIONS)
    grid = planner.grid(frozenset())
    assert not grid.free[grid.world_to_cell(0.503, 0.0005)]
    path = planner.plan_leg((0.503, 0.0005), (-0.9, 0.0), frozenset(), 1.0)
    assert_leg_ok(sc, path, (0.503, 0.0005), (-0.9, 0.0))


def test_endpoint_in_a_slit_the_raster_closes_picks_the_goals_side():
    # A wall across the arena with a 12 mm slit, which the 1 cm raster cannot pass. The start in
    # the slit is nearer the left side, but only the right side reaches the goal.
    wall = [box(-0.025, 0.006, 0.025, 1.0), box(-0.025, -1.0, 0.025, -0.006)]
    start, goal = (-0.006, 0.0), (0.5, 0.3)
    sc = scenario(wall, start=start, goal=goal)
    path = GridLegPlanner(sc, OPTIONS).plan_leg(start, goal, frozenset(), 1.0)
    assert_leg_ok(sc, path, start, goal)
    assert path.points[1][0] > 0.025


def test_no_path_into_a_walled_pocket():
    walls = [box(0.3, -0.3, 0.7, -0.2), box(0.3, 0.2, 0.7, 0.3), box(0.3, -0.3, 0.4, 0.3)]
    walls.append(box(0.6, -0.3, 0.7, 0.3))
    sc = scenario(walls, goal=(0.5, 0.0))
    with pytest.raises(BalanceBotError) as info:
        GridLegPlanner(sc, OPTIONS).plan_leg((-0.5, 0.0), (0.5, 0.0), frozenset(), 1.0)
    assert info.value.code == ErrorCode.NO_VALID_PATH


def test_occupied_endpoints():
    sc = scenario([{"circle": {"center": [0.0, 0.0], "radius": 0.2}}], width=0.1)
    planner = GridLegPlanner(sc, OPTIONS)
    for start, goal, code in [
        ((0.0, 0.22), (0.5, 0.0), ErrorCode.START_OCCUPIED),
        ((0.5, 0.0), (0.1, 0.1), ErrorCode.GOAL_OCCUPIED),
    ]:
        with pytest.raises(BalanceBotError) as info:
            planner.plan_leg(start, goal, frozenset(), 1.0)
        assert info.value.code == code


def test_one_raster_per_closed_gate_set():
    sc = load_scenario("task4-gates-3laps")
    planner = GridLegPlanner(sc, OPTIONS)
    closed = frozenset({"g1"})
    assert planner.grid(closed) is planner.grid(frozenset({"g1"}))
    assert planner.grid(closed).free.sum() < planner.grid(frozenset()).free.sum()


def test_mission_with_astar_passes_the_independent_checks():
    sc = load_scenario("task4-gates-3laps")
    plan = plan_mission(sc, OPTIONS)
    assert plan.planner == "astar"
    assert_plan_ok(sc, plan)


def test_rasters_are_shared_between_planners_of_equal_scenarios():
    from balancebot.interface.plan import PlanOptions
    from balancebot.planner_service.planners import astar_planner
    from balancebot.scenario.loader import load_scenario

    astar_planner._RASTERS.clear()
    options = PlanOptions(resolution_m=0.02)
    first = astar_planner.GridLegPlanner(load_scenario("seed-gates-x10"), options)
    second = astar_planner.GridLegPlanner(load_scenario("seed-gates-x10"), options)
    closed = frozenset({"g1", "g2"})
    assert first.grid(closed) is second.grid(closed)
    assert not first.grid(closed).free.flags.writeable
    leg = ((0.0, 0.0), (0.78, -0.325))
    assert first.plan_leg(*leg, closed, 1.0) == second.plan_leg(*leg, closed, 1.0)


def test_raster_cache_evicts_to_its_cell_budget():
    from balancebot.interface.plan import PlanOptions
    from balancebot.planner_service.planners import astar_planner
    from balancebot.scenario.loader import load_scenario

    planner = astar_planner.GridLegPlanner(
        load_scenario("seed-gates-x10"), PlanOptions(resolution_m=0.05)
    )
    cells = planner.grid(frozenset()).free.size
    cache = astar_planner._GridCache(max_cells=2 * cells)
    for i in range(5):
        cache.get(("key", i), lambda: planner._gate_set(frozenset()))
    assert cache._cells() <= 2 * cells
    assert len(cache._entries) == 2
