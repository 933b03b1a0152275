"""World events placed by where the robot is (controller/sim/world.py): an obstacle put down on
the path ahead, the next gate moved."""

from __future__ import annotations

import types

import numpy as np

from balancebot.controller.sim.world import WorldEvents
from balancebot.scenario.loader import load_scenario
from balancebot.scenario.world import parse_world


def _rig(x: float, y: float, theta: float):
    truth = types.SimpleNamespace(x=x, y=y, theta=theta)
    return types.SimpleNamespace(truth=truth, t=0.0)


def test_an_obstacle_ahead_is_put_down_on_the_path_at_its_distance():
    world = parse_world(
        {"events": [{"at": {"time_s": 1.0}, "obstacle_ahead": {"distance_m": 1.0, "radius": 0.05}}]}
    )
    scenario = load_scenario("task4-gates-3laps")
    events = WorldEvents(world, scenario)
    # the path bends: 0.5 m along +x, then along +y
    path = np.array([[0.1 * k, 0.0] for k in range(6)] + [[0.5, 0.1 * k] for k in range(1, 10)])
    events.update(_rig(0.0, 0.0, 0.0), 0.5, lambda: path)
    assert len(events.scenario.obstacles) == len(scenario.obstacles)  # not yet
    events.update(_rig(0.0, 0.0, 0.0), 1.0, lambda: path)
    added = events.scenario.obstacles[-1]
    assert np.allclose(added.center, (0.5, 0.5)) and added.radius == 0.05
    assert events.applied[0]["kind"] == "obstacle_ahead"


def test_the_next_gate_moves_where_the_robot_drives_toward():
    world = parse_world(
        {"events": [{"at": {"time_s": 0.0}, "gate_moves": {"gate": "next", "offset": [0.0, 0.2]}}]}
    )
    scenario = load_scenario("task4-gates-3laps")
    events = WorldEvents(world, scenario)
    start = scenario.start
    events.update(_rig(start.x, start.y, start.theta), 0.0)
    pairs = zip(events.scenario.gates, scenario.gates, strict=True)
    moved = [g.name for g, old in pairs if g != old]
    assert moved == [scenario.gates[0].name] == [events.applied[0]["gate"]]
    assert np.allclose(np.subtract(events.scenario.gates[0].left, scenario.gates[0].left), (0, 0.2))


def test_an_event_after_so_many_gates_comes_on_the_pass_that_makes_them():
    world = parse_world(
        {"events": [{"at": {"passed": 1}, "gate_moves": {"gate": "next", "offset": [0.0, 0.2]}}]}
    )
    scenario = load_scenario("task4-gates-3laps")
    events = WorldEvents(world, scenario)
    g1 = scenario.gates[0]  # x = 0.62, driven through towards -x
    events.update(_rig(0.8, -0.3, np.pi), 0.0)
    assert not events.applied
    events.update(_rig(0.4, -0.3, np.pi), 0.5)  # through g1: one gate passed
    assert events.applied[0]["gate"] == scenario.gates[1].name != g1.name


def test_an_event_after_a_pass_can_wait_for_the_robot_to_be_between_gates():
    world = parse_world(
        {
            "events": [
                {
                    "at": {"passed": 1, "after_s": 0.5},
                    "obstacle_ahead": {"distance_m": 1.0, "radius": 0.05},
                }
            ]
        }
    )
    events = WorldEvents(world, load_scenario("task4-gates-3laps"))
    events.update(_rig(0.8, -0.3, np.pi), 0.0)
    events.update(_rig(0.4, -0.3, np.pi), 1.0)  # through g1
    events.update(_rig(0.3, -0.3, np.pi), 1.4)
    assert not events.applied
    events.update(_rig(0.2, -0.3, np.pi), 1.5)
    assert events.applied[0]["t"] == 1.5
