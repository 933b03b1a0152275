"""World files: every shipped one loads, and every mistake is refused with its code and path."""

from __future__ import annotations

import pytest
import yaml

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.scenario.loader import load_scenario
from balancebot.scenario.world import (
    GateMoves,
    MocapDropout,
    ObstacleAppears,
    Push,
    load_world,
    parse_world,
    world_names,
)


def problems(data) -> dict[str, str]:
    with pytest.raises(BalanceBotError) as info:
        parse_world(data)
    return {p.field: f"{p.code}: {p.message}" for p in info.value.problems}


@pytest.mark.parametrize("name", world_names())
def test_every_shipped_world_loads_and_fits_task4(name: str) -> None:
    world = load_world(name)
    assert world.name == name
    world.check_scenario(load_scenario("task4-gates-3laps"))


def test_the_example_worlds_hold_every_section_and_event_kind() -> None:
    assert {"nominal", "battery-9v9", "heavy-low-battery", "worn-robot"} <= set(world_names())
    worn = load_world("worn-robot")
    assert worn.robot.left_motor.resistance_scale == 1.1
    assert worn.robot.sensor_latency_s == 0.01
    assert load_world("battery-9v9").battery.initial_voltage == 9.9
    events = load_world("pushes-and-changes").events
    kinds = {type(e.what) for e in events}
    assert kinds == {Push, ObstacleAppears, GateMoves, MocapDropout}
    at_gate = [e for e in events if e.gate is not None]
    assert at_gate and all(e.time_s is None for e in at_gate)


def test_a_file_path_loads_like_a_name(tmp_path) -> None:
    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump({"robot": {"body_mass_scale": 1.2}}))
    assert load_world(str(path)).robot.body_mass_scale == 1.2
    assert load_world(str(path)).name == "mine"


def test_every_problem_is_reported_at_once_with_its_path() -> None:
    found = problems(
        {
            "robot": {
                "body_mass_scale": float("nan"),
                "com_height_scale": 7.0,
                "colour": "red",
                "left_motor": {"resistance_scale": "high"},
            },
            "battery": {"initial_voltage": 14.0, "internal_resistance": -1},
            "events": [
                {"at": {"time_s": 1.0, "gate": "g1"}, "push": {"impulse_ns": 1, "height_m": 0.1}},
                {"at": {"time_s": 2.0}, "push": {"impulse_ns": 9.0, "height_m": 0.1}},
                {"at": {"time_s": 2.0}},
                {"at": {"gate": "g2", "lap": 0}, "mocap_dropout": {"duration_s": 0}},
                {"at": {"time_s": 3.0}, "gate_moves": {"gate": "g1", "offset": [5.0, 0.0]}},
                {"at": {"time_s": 3.0}, "obstacle": {"circle": {"center": [0, 0]}}},
            ],
            "extra": 1,
        }
    )
    assert "finite" in found["robot.body_mass_scale"]
    assert "[0.5, 2]" in found["robot.com_height_scale"]
    assert "unknown key 'colour'" in found["robot.colour"]
    assert "expected a number" in found["robot.left_motor.resistance_scale"]
    assert "[9, 12.6]" in found["battery.initial_voltage"]
    assert "battery.internal_resistance" in found
    assert "exactly one of time_s, gate and passed" in found["events[0].at"]
    assert "[0, 5]" in found["events[1].push.impulse_ns"]
    assert "exactly one of push" in found["events[2]"]
    assert "events[3].at.lap" in found and "events[3].mocap_dropout.duration_s" in found
    assert "more than 2 m" in found["events[4].gate_moves.offset"]
    assert "required" in found["events[5].obstacle.circle.radius"]
    assert "unknown key 'extra'" in found["extra"]
    assert all(text.startswith("INVALID_WORLD") for text in found.values())


def test_yaml_mistakes_are_world_errors_not_tracebacks(tmp_path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot: {body_mass_scale: 1.2\n")
    with pytest.raises(BalanceBotError) as info:
        load_world(str(bad))
    assert info.value.code == ErrorCode.INVALID_WORLD
    assert "line" in info.value.problems[0].message
    with pytest.raises(BalanceBotError, match="unknown world 'nope'"):
        load_world("nope")
    assert problems([1, 2]) == {
        None: "INVALID_WORLD: a world must be a mapping of keys to values, got [1, 2]"
    }


def test_events_must_name_gates_the_scenario_has() -> None:
    world = parse_world(
        {
            "events": [
                {"at": {"gate": "g9"}, "push": {"impulse_ns": 0.1, "height_m": 0.1}},
                {"at": {"time_s": 1}, "gate_moves": {"gate": "g8", "offset": [0.1, 0]}},
            ]
        }
    )
    with pytest.raises(BalanceBotError) as info:
        world.check_scenario(load_scenario("task4-gates-3laps"))
    fields = [p.field for p in info.value.problems]
    assert fields == ["events[0].at.gate", "events[1].gate_moves.gate"]


def test_an_obstacle_ahead_and_the_next_gate_need_no_scenario_of_their_own() -> None:
    from balancebot.scenario.world import NEXT_GATE, ObstacleAhead

    world = parse_world(
        {
            "events": [
                {"at": {"time_s": 3.0}, "obstacle_ahead": {"distance_m": 1.0, "radius": 0.05}},
                {"at": {"time_s": 4.0}, "gate_moves": {"gate": "next", "offset": [0.0, 0.2]}},
            ]
        }
    )
    assert world.events[0].what == ObstacleAhead(1.0, 0.05)
    assert world.events[0].kind == "obstacle_ahead"
    assert world.events[1].what.gate == NEXT_GATE
    for name in ("task4-gates-3laps", "slalom", "u-turns"):
        world.check_scenario(load_scenario(name))  # "next" is every scenario's
    found = problems(
        {"events": [{"at": {"time_s": 1.0}, "obstacle_ahead": {"distance_m": 9.0, "radius": 0}}]}
    )
    assert "events[0].obstacle_ahead.distance_m" in found
    assert "events[0].obstacle_ahead.radius" in found
