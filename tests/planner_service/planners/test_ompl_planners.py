"""OMPL leg planners: free paths for every planner, seeds that reproduce, honest failures."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest
import shapely
from shapely.geometry import LineString, Point

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface.plan import PlanOptions
from balancebot.planner_service.planners.ompl_planners import PLANNERS, OmplLegPlanner
from balancebot.scenario.model import (
    Arena,
    CircleObstacle,
    GateSpec,
    PolygonObstacle,
    Pose,
    RobotSpec,
    Scenario,
)

R = 0.1
DISK = CircleObstacle((0.0, 0.0), 0.3)
GATE = GateSpec("door", (0.6, 0.4), (0.6, -0.4))
ONE_DISK = Scenario(
    name="one-disk",
    arena=Arena(-1.5, 1.5, -1.5, 1.5),
    robot=RobotSpec(2 * R),
    start=Pose(-1.0, 0.0),
    goal=Pose(1.0, 0.0),
    obstacles=(DISK,),
    gates=(GATE,),
)
# A wall from edge to edge cuts the arena in two.
SPLIT = Scenario(
    name="split",
    arena=Arena(-1.5, 1.5, -1.5, 1.5),
    robot=RobotSpec(2 * R),
    start=Pose(-1.0, 0.0),
    goal=Pose(1.0, 0.0),
    obstacles=(PolygonObstacle(((-0.1, -1.6), (0.1, -1.6), (0.1, 1.6), (-0.1, 1.6))),),
)


def _assert_leg_free(points, scenario: Scenario, closed: set[str]) -> None:
    """Independent check with shapely on the raw shapes: clearance >= r everywhere."""
    line = LineString(points)
    for ob in scenario.obstacles:
        assert shapely.distance(Point(ob.center), line) - ob.radius >= R - 1e-9
    for g in scenario.gates:
        for post in (g.left, g.right):
            assert shapely.distance(Point(post), line) - g.post_radius >= R - 1e-9
        if g.name in closed:
            assert shapely.distance(LineString([g.left, g.right]), line) >= R
    a = scenario.arena
    for x, y in points:
        assert a.xmin + R <= x <= a.xmax - R and a.ymin + R <= y <= a.ymax - R


@pytest.mark.parametrize("planner", sorted(PLANNERS))
def test_every_planner_finds_a_free_leg(planner: str) -> None:
    leg = OmplLegPlanner(ONE_DISK, PlanOptions(planner=planner, seed=3))
    path = leg.plan_leg((-1.0, 0.0), (1.0, 0.0), frozenset({"door"}), 0.05)
    assert path.points[0] == (-1.0, 0.0) and path.points[-1] == (1.0, 0.0)
    _assert_leg_free(path.points, ONE_DISK, {"door"})
    # The closed door at x = 0.6 lies across the goal's way in: the path must go round it.
    assert len(path.points) >= 3 and path.optimal_length_m is None


def test_rrtconnect_reproduces_with_the_same_seed() -> None:
    def run(seed: int):
        leg = OmplLegPlanner(ONE_DISK, PlanOptions(planner="rrtconnect", seed=seed))
        return [leg.plan_leg((-1.0, 0.0), (1.0, 0.0), frozenset(), 1.0).points for _ in range(2)]

    first, again, other = run(5), run(5), run(6)
    assert first == again
    assert first != other
    # Each leg gets its own seed (seed + leg index): two identical legs differ.
    assert first[0] != first[1]


@pytest.mark.parametrize("planner", ["rrtstar", "informedrrtstar", "bitstar", "aorrtc"])
def test_anytime_planners_reproduce_with_a_work_budget(planner: str) -> None:
    def run(seed: int):
        leg = OmplLegPlanner(ONE_DISK, PlanOptions(planner=planner, seed=seed), work_budget=1500)
        return leg.plan_leg((-1.0, 0.0), (1.0, 0.0), frozenset(), 10.0).points

    assert run(11) == run(11)


def test_prmstar_refuses_a_work_budget() -> None:
    with pytest.raises(ValueError, match="second thread"):
        OmplLegPlanner(ONE_DISK, PlanOptions(planner="prmstar"), work_budget=100)


def test_unknown_planner() -> None:
    with pytest.raises(BalanceBotError) as err:
        OmplLegPlanner(ONE_DISK, PlanOptions(planner="rrt-sharp"))
    assert err.value.code == ErrorCode.UNKNOWN_PLANNER and err.value.field == "planner"


def test_separated_start_and_goal_is_no_valid_path() -> None:
    leg = OmplLegPlanner(SPLIT, PlanOptions(planner="rrtconnect"))
    with pytest.raises(BalanceBotError) as err:
        leg.plan_leg((-1.0, 0.0), (1.0, 0.0), frozenset(), 0.05)
    assert err.value.code == ErrorCode.NO_VALID_PATH


def test_no_time_to_find_a_path_is_timeout() -> None:
    leg = OmplLegPlanner(ONE_DISK, PlanOptions(planner="rrtstar"))
    with pytest.raises(BalanceBotError) as err:
        leg.plan_leg((-1.0, 0.0), (1.0, 0.0), frozenset({"door"}), 1e-6)
    assert err.value.code == ErrorCode.TIMEOUT


@pytest.mark.parametrize("planner", ["rrtconnect", "bitstar"])
def test_occupied_ends_are_reported(planner: str) -> None:
    leg = OmplLegPlanner(ONE_DISK, PlanOptions(planner=planner))
    with pytest.raises(BalanceBotError) as err:
        leg.plan_leg((0.0, 0.0), (1.0, 0.0), frozenset(), 0.05)
    assert err.value.code == ErrorCode.START_OCCUPIED
    with pytest.raises(BalanceBotError) as err:
        # The goal's footprint would touch the closed door's bar.
        leg.plan_leg((-1.0, 0.0), (0.65, 0.0), frozenset({"door"}), 0.05)
    assert err.value.code == ErrorCode.GOAL_OCCUPIED


def test_a_path_failing_the_exact_check_is_rejected(monkeypatch) -> None:
    from balancebot.geometry import world

    monkeypatch.setattr(world.FclWorld, "path_collides", lambda self, points: 0)
    leg = OmplLegPlanner(ONE_DISK, PlanOptions(planner="rrtconnect"))
    with pytest.raises(BalanceBotError) as err:
        leg.plan_leg((-1.0, 0.0), (1.0, 0.0), frozenset(), 0.05)
    assert err.value.code == ErrorCode.NO_VALID_PATH


def test_process_exit_prints_no_nanobind_leaks() -> None:
    code = (
        "from balancebot.planner_service.planners.ompl_planners import OmplLegPlanner\n"
        "from balancebot.interface.plan import PlanOptions\n"
        "from balancebot.scenario.model import *\n"
        "sc = Scenario(name='d', arena=Arena(-1.5, 1.5, -1.5, 1.5), robot=RobotSpec(0.2),\n"
        "              start=Pose(-1, 0), goal=Pose(1, 0),\n"
        "              obstacles=(CircleObstacle((0.0, 0.0), 0.3),))\n"
        "for p in ('rrtconnect', 'bitstar', 'fmt'):\n"
        "    leg = OmplLegPlanner(sc, PlanOptions(planner=p))\n"
        "    print(len(leg.plan_leg((-1.0, 0.0), (1.0, 0.0), frozenset(), 0.02).points))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert done.returncode == 0, done.stderr
    assert "nanobind" not in done.stderr and "leaked" not in done.stderr
    assert len(done.stdout.split()) == 3 and math.prod(map(int, done.stdout.split())) > 0
