"""The scenario loader: every shipped file, and every kind of problem with its code and field."""

from __future__ import annotations

import copy
import math

import pytest
import yaml

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.scenario import catalog
from balancebot.scenario.loader import (
    MAX_FILE_BYTES,
    MAX_GATES,
    MAX_OBSTACLES,
    MAX_WAYPOINTS,
    MAX_YAML_NODES,
    load_scenario,
    load_scenario_file,
    load_scenario_text,
    parse_scenario,
)

BASE = {
    "version": 1,
    "name": "t",
    "arena": {"xmin": -1.5, "xmax": 1.5, "ymin": -1.5, "ymax": 1.5},
    "robot": {"max_width": 0.245},
    "start": {"x": 0.0, "y": 0.0, "theta": 0.0},
    "gates": [{"name": "g1", "left": [0.62, -0.64], "right": [0.62, -0.01], "post_radius": 0.02}],
    "laps": 1,
}


def problems(data) -> list[tuple[str, str | None]]:
    with pytest.raises(BalanceBotError) as info:
        parse_scenario(data)
    return [(str(p.code), p.field) for p in info.value.problems]


def with_(path: str, value):
    data = copy.deepcopy(BASE)
    *parents, last = path.split(".")
    node = data
    for key in parents:
        node = node[int(key)] if isinstance(node, list) else node[key]
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value
    return data


@pytest.mark.parametrize("name", catalog.valid_names())
def test_every_shipped_scenario_validates(name):
    scenario = load_scenario(name)
    assert scenario.name == name
    assert scenario.laps >= 1


def test_seed_table5_is_rejected_for_every_gate():
    with pytest.raises(BalanceBotError) as info:
        load_scenario("seed-table5")
    found = [(p.code, p.field) for p in info.value.problems]
    assert found == [(ErrorCode.GATE_TOO_NARROW, f"gates[{i}]") for i in range(4)]
    assert "0.245" in info.value.problems[0].message  # the width it needs


def test_base_is_valid_and_round_trips():
    scenario = parse_scenario(BASE)
    assert parse_scenario(scenario.to_mapping()) == scenario
    assert scenario.goal == scenario.start  # goal defaults to the start


@pytest.mark.parametrize(
    ("path", "value", "code", "field"),
    [
        ("gates.0.left", "abc", "INVALID_SCENARIO", "gates[0].left"),
        ("gates.0.left", [1.0], "INVALID_SCENARIO", "gates[0].left"),
        ("gates.0.post_radius", -0.1, "INVALID_SCENARIO", "gates[0].post_radius"),
        ("arena.xmin", float("nan"), "INVALID_SCENARIO", "arena.xmin"),
        ("arena.xmax", float("inf"), "INVALID_SCENARIO", "arena.xmax"),
        ("arena.xmax", -2.0, "INVALID_SCENARIO", "arena.xmax"),
        ("robot.max_width", -0.2, "INVALID_SCENARIO", "robot.max_width"),
        ("robot.max_width", True, "INVALID_SCENARIO", "robot.max_width"),
        ("laps", 0, "INVALID_SCENARIO", "laps"),
        ("laps", 1.5, "INVALID_SCENARIO", "laps"),
        ("version", 2, "INVALID_SCENARIO", "version"),
        ("start", {"x": 9.0, "y": 0.0}, "START_OUT_OF_BOUNDS", "start"),
        ("start", {"x": 1.45, "y": 0.0}, "START_OUT_OF_BOUNDS", "start"),
        ("start", {"x": 0.62, "y": -0.3}, "START_OCCUPIED", "start"),
        ("start", {"x": 0.62, "y": -0.66}, "START_OCCUPIED", "start"),
        ("goal", {"x": 0.0, "y": 9.0}, "GOAL_OUT_OF_BOUNDS", "goal"),
        ("goal", {"x": 0.62, "y": -0.01}, "GOAL_OCCUPIED", "goal"),
        ("gates.0.right", [0.62, -0.40], "GATE_TOO_NARROW", "gates[0]"),
        ("gates.0.left", [0.62, 2.0], "INVALID_SCENARIO", "gates[0].left"),
        ("waypoints", [[0.5, 0.5], [5.0, 5.0]], "INVALID_SCENARIO", "waypoints[1]"),
        (
            "obstacles",
            [{"circle": {"center": [0, 1], "radius": 0}}],
            "INVALID_SCENARIO",
            "obstacles[0].circle.radius",
        ),
        ("obstacles", [{"polygon": [[0, 1], [1, 1]]}], "INVALID_SCENARIO", "obstacles[0].polygon"),
        (
            "obstacles",
            [{"polygon": [[0, 1], [1, 2], [1, 1], [0, 2]]}],
            "INVALID_SCENARIO",
            "obstacles[0].polygon",
        ),
        ("obstacles", [{"square": 1}], "INVALID_SCENARIO", "obstacles[0].square"),
        ("obstacles", [{"circle": {"center": [0, 0], "radius": 0.3}}], "START_OCCUPIED", "start"),
    ],
)
def test_each_problem_has_its_code_and_field(path, value, code, field):
    assert (code, field) in problems(with_(path, value))


def test_unknown_and_missing_keys():
    data = copy.deepcopy(BASE)
    data["colour"] = "red"
    del data["arena"]
    data["gates"][0]["height"] = 1
    found = problems(data)
    assert ("INVALID_SCENARIO", "colour") in found
    assert ("INVALID_SCENARIO", "arena") in found
    assert ("INVALID_SCENARIO", "gates[0].height") in found


def test_every_problem_is_reported_at_once():
    data = with_("gates.0.left", "abc")
    data["laps"] = 0
    data["robot"] = {"max_width": "wide"}
    fields = {f for _, f in problems(data)}
    assert {"gates[0].left", "laps", "robot.max_width"} <= fields


def test_duplicate_gate_names():
    data = copy.deepcopy(BASE)
    data["gates"].append({"name": "g1", "left": [-0.61, 0.65], "right": [0.02, 0.62]})
    assert ("INVALID_SCENARIO", "gates[1].name") in problems(data)


def test_enter_point_blocked_by_an_obstacle():
    data = with_("obstacles", [{"circle": {"center": [0.85, -0.325], "radius": 0.05}}])
    assert ("INVALID_SCENARIO", "gates[0]") in problems(data)


def test_gate_pass_blocked_by_a_later_gate_bar():
    data = copy.deepcopy(BASE)
    data["gates"].append({"name": "g2", "left": [0.5, -0.2], "right": [0.8, -0.2]})
    assert ("INVALID_SCENARIO", "gates[0]") in problems(data)


def test_gate_count_limit():
    data = copy.deepcopy(BASE)
    data["gates"] = [copy.deepcopy(BASE["gates"][0]) for _ in range(MAX_GATES + 1)]
    assert ("LIMIT_EXCEEDED", "gates") in problems(data)


@pytest.mark.parametrize("text", ["", "   \n", "# only a comment\n"])
def test_empty_file(text):
    with pytest.raises(BalanceBotError, match="empty"):
        load_scenario_text(text)


@pytest.mark.parametrize("text", ["- 1\n- 2\n", "just text\n", "42\n"])
def test_non_mapping_document(text):
    with pytest.raises(BalanceBotError, match="mapping"):
        load_scenario_text(text)


def test_yaml_syntax_error_names_the_line():
    text = yaml.safe_dump(BASE) + "gates: [unclosed\n"
    with pytest.raises(BalanceBotError, match=r"line \d+") as info:
        load_scenario_text(text)
    assert info.value.code == ErrorCode.INVALID_SCENARIO


def test_duplicate_yaml_keys_and_aliases_are_rejected():
    with pytest.raises(BalanceBotError, match="duplicate key"):
        load_scenario_text("laps: 1\nlaps: 2\n")
    with pytest.raises(BalanceBotError, match="aliases"):
        load_scenario_text("a: &x [1, 2]\nb: *x\n")


def test_file_size_limit(tmp_path):
    big = tmp_path / "big.yaml"
    big.write_text("#" * (MAX_FILE_BYTES + 1))
    with pytest.raises(BalanceBotError) as info:
        load_scenario_file(big)
    assert info.value.code == ErrorCode.LIMIT_EXCEEDED


def yaml_values(text: str) -> int:
    """The number of nodes (scalars, lists, mappings) of a YAML document."""
    stack, count = [yaml.compose(text)], 0
    while stack:
        node = stack.pop()
        count += 1
        if isinstance(node, yaml.SequenceNode):
            stack += node.value
        elif isinstance(node, yaml.MappingNode):
            stack += [part for pair in node.value for part in pair]
    return count


def test_the_value_limit_leaves_room_for_every_count_limit_at_once():
    data = copy.deepcopy(BASE)
    data["gates"] = [copy.deepcopy(BASE["gates"][0]) for _ in range(MAX_GATES)]
    data["waypoints"] = [[0.5, 0.5]] * MAX_WAYPOINTS
    data["obstacles"] = [{"circle": {"center": [1.0, 1.0], "radius": 0.1}}] * MAX_OBSTACLES
    assert yaml_values(yaml.safe_dump(data)) <= MAX_YAML_NODES


def test_a_file_of_too_many_values_is_refused_at_the_limit():
    text = "waypoints: [" + "0, " * MAX_YAML_NODES + "0]\n"
    with pytest.raises(BalanceBotError, match=f"more than {MAX_YAML_NODES} values") as info:
        load_scenario_text(text)
    assert info.value.code == ErrorCode.LIMIT_EXCEEDED
    fits = "waypoints: [" + "0, " * (MAX_YAML_NODES - 4) + "0]\n"  # with the list, key, root
    assert yaml_values(fits) == MAX_YAML_NODES
    with pytest.raises(BalanceBotError) as info:  # read in full: no arena, too many waypoints
        load_scenario_text(fits)
    assert ("LIMIT_EXCEEDED", "waypoints") in [(str(p.code), p.field) for p in info.value.problems]
    assert "values" not in str(info.value)


def test_unknown_name_and_missing_file(tmp_path):
    with pytest.raises(BalanceBotError, match="unknown scenario"):
        load_scenario("no-such-scenario")
    with pytest.raises(BalanceBotError, match="no scenario file"):
        load_scenario(tmp_path / "absent.yaml")


def test_theta_is_wrapped_into_the_contract_range():
    scenario = parse_scenario(with_("start", {"x": 0.0, "y": 0.0, "theta": math.pi}))
    assert scenario.start.theta == pytest.approx(-math.pi)
