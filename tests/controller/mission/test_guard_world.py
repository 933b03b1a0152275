"""The guard follows arena updates (MissionGuard.update_world): the collision monitor sees an
obstacle put down, and a moved gate is scored where it is now."""

from __future__ import annotations

from dataclasses import replace

from balancebot.controller.mission.guard import MissionGuard
from balancebot.scenario.model import Arena, CircleObstacle, GateSpec, Pose, RobotSpec, Scenario

SCENARIO = Scenario(
    name="one-gate",
    arena=Arena(-2.0, 2.0, -2.0, 2.0),
    robot=RobotSpec(0.245),
    start=Pose(-1.0, 0.0),
    goal=Pose(1.5, 0.0),
    gates=(GateSpec("g1", left=(0.0, 0.4), right=(0.0, -0.4)),),
)


def test_an_obstacle_put_down_ahead_stops_the_plan():
    guard = MissionGuard(SCENARIO)
    pose = (-1.0, 0.0, 0.0)
    assert guard.filter(0.01, pose, 0.8, 0.0, manual=False) == (0.8, 0.0)
    box = CircleObstacle((-0.75, 0.0), 0.05)  # 10 cm in front of the footprint
    guard.update_world(replace(SCENARIO, obstacles=(box,)))
    v, _ = guard.filter(0.01, pose, 0.8, 0.0, manual=False)
    assert v < 0.8
    assert guard.verdict.obstacle == "obstacles[0]"


def test_a_moved_gate_is_passed_where_it_is_now():
    guard = MissionGuard(SCENARIO)
    moved = (GateSpec("g1", left=(0.2, 0.6), right=(0.2, -0.2)),)
    guard.observe(0.0, (-1.0, 0.1, 0.0), 0.5)
    guard.update_world(replace(SCENARIO, gates=moved))
    for k, x in enumerate((-0.5, 0.1, 0.15, 0.25, 0.4)):  # crosses x = 0.2 at y = 0.5
        guard.observe(0.1 * (k + 1), (x, 0.5, 0.0), 0.5)
    assert guard.scorer.gates_passed == 1
    assert guard.scorer.crossings[-1].gate == "g1"


def test_a_path_that_no_longer_passes_a_moved_gate_is_told():
    """g1 moved 0.3 m up: the old path along y = -0.3 crosses its line beside the posts now
    (no pass), and one along y = 0.2 still passes it; a path that ends before the line is no
    judgement of anything."""
    import numpy as np

    guard = MissionGuard(SCENARIO)
    guard.observe(0.0, (-1.0, 0.0, 0.0), 0.5)
    guard.update_world(
        replace(SCENARIO, gates=(GateSpec("g1", left=(0.0, 0.7), right=(0.0, -0.1)),))
    )
    xs = np.linspace(-0.9, 1.0, 40)
    assert guard.path_keeps_order(np.column_stack([xs, np.full(40, 0.2)]))
    assert not guard.path_keeps_order(np.column_stack([xs, np.full(40, -0.3)]))  # beside it
    assert guard.path_keeps_order(np.column_stack([xs[:10], np.full(10, -0.3)]))  # before it
    two = replace(
        SCENARIO,
        gates=(
            GateSpec("g1", left=(0.5, 0.4), right=(0.5, -0.4)),  # moved past g2's place
            GateSpec("g2", left=(0.2, 0.4), right=(0.2, -0.4)),
        ),
    )
    guard = MissionGuard(two)
    guard.observe(0.0, (-1.0, 0.0, 0.0), 0.5)
    assert not guard.path_keeps_order(np.column_stack([xs, np.zeros(40)]))  # g2's line first
    assert guard.scorer.gates_passed == 0  # the copy scored, not the guard
