"""Arena updates (docs/interface.md, "Arena updates"): the payload checked field by field, and
the world the updates heard so far make."""

from __future__ import annotations

import json

import pytest

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.scenario.arena_update import Arenas, ArenaState, decode_update, encode_update
from balancebot.scenario.loader import load_scenario
from balancebot.scenario.model import CircleObstacle, PolygonObstacle


def _update(**fields) -> dict:
    return {"version": 1, "scenario": "task4-gates-3laps", "seq": 1, **fields}


def _decoded(**fields):
    return decode_update(json.dumps(_update(**fields)).encode())


def test_an_update_puts_down_takes_away_and_moves():
    scenario = load_scenario("task4-gates-3laps")
    state = ArenaState()
    box = [[0.1, 0.1], [0.3, 0.1], [0.3, 0.3]]
    first = _decoded(
        add=[
            {"id": "a", "circle": {"center": [0.5, 0.2], "radius": 0.1}},
            {"id": "b", "polygon": box},
        ],
        gates=[{"name": "g2", "left": [-0.61, 0.85], "right": [0.02, 0.82]}],
    )
    assert state.apply(first)
    world = state.world(scenario)
    assert world.obstacles[-2:] == (
        CircleObstacle((0.5, 0.2), 0.1),
        PolygonObstacle(tuple(map(tuple, box))),
    )
    g2 = next(g for g in world.gates if g.name == "g2")
    assert (g2.left, g2.right, g2.post_radius) == ((-0.61, 0.85), (0.02, 0.82), 0.02)
    assert state.apply(_decoded(seq=2, remove=["a", "never-there"]))
    assert state.world(scenario).obstacles[-1:] == (PolygonObstacle(tuple(map(tuple, box))),)
    assert not state.apply(
        _decoded(seq=2, add=[{"id": "c", "circle": first.raw["add"][0]["circle"]}])
    )
    assert state.seq == 2 and list(state.obstacles) == ["b"]


def test_a_gate_the_scenario_has_not_is_refused_when_applied():
    state = ArenaState()
    state.apply(_decoded(gates=[{"name": "g9", "left": [0, 0], "right": [0, 1]}]))
    with pytest.raises(BalanceBotError) as caught:
        state.world(load_scenario("task4-gates-3laps"))
    assert caught.value.problems[0].field == "gates"


def test_arenas_keep_one_state_per_scenario():
    arenas = Arenas()
    arenas.apply(_decoded(remove=["x"]))
    assert arenas.get("task4-gates-3laps").seq == 1
    assert arenas.get("slalom") is None


@pytest.mark.parametrize(
    ("fields", "field"),
    [
        ({"version": 2}, "version"),
        ({"seq": -1}, "seq"),
        ({"seq": True}, "seq"),
        ({"scenario": ""}, "scenario"),
        ({"extra": 1}, "extra"),
        ({"add": {}}, "add"),
        ({"add": [{"circle": {"center": [0, 0], "radius": 1}}]}, "add[0].id"),
        (
            {"add": [{"id": "a", "circle": {"center": [0, 0], "radius": -1}}]},
            "add[0].circle.radius",
        ),
        ({"remove": [3]}, "remove[0]"),
        ({"gates": [{"name": "g1", "left": [0, "x"], "right": [0, 1]}]}, "gates[0].left"),
        ({"gates": [{"name": "g1", "left": [0, 1], "right": [0, 1]}]}, "gates[0].right"),
        ({"gates": [{"name": "g1", "left": [0, 0], "right": [0, 1], "post": 1}]}, "gates[0].post"),
    ],
)
def test_a_bad_update_names_its_field(fields, field):
    with pytest.raises(BalanceBotError) as caught:
        _decoded(**fields)
    assert caught.value.problems[0].field == field


@pytest.mark.parametrize("payload", [None, b"", b"[]", b"{", b'{"seq": NaN}', b"\xff"])
def test_a_payload_that_is_not_an_update_is_refused(payload):
    with pytest.raises(BalanceBotError) as caught:
        decode_update(payload)
    assert caught.value.code == ErrorCode.INVALID_REQUEST


def test_too_many_items_is_a_limit():
    with pytest.raises(BalanceBotError) as caught:
        _decoded(remove=[f"o{i}" for i in range(101)])
    assert caught.value.code == ErrorCode.LIMIT_EXCEEDED


def test_encode_checks_what_it_writes():
    assert decode_update(encode_update(_update(remove=["a"]))).remove == ("a",)
    with pytest.raises(BalanceBotError):
        encode_update(_update(seq="one"))


def test_a_snapshot_is_the_whole_arena_and_replaces_an_older_one():
    from balancebot.scenario.arena_update import decode_state

    scenario = load_scenario("task4-gates-3laps")
    heard = ArenaState()
    circle = {"center": [0.5, 0.2], "radius": 0.1}
    heard.apply(_decoded(add=[{"id": "a", "circle": circle}, {"id": "b", "circle": circle}]))
    heard.apply(
        _decoded(
            seq=4,
            remove=["a"],
            gates=[{"name": "g2", "left": [-0.61, 0.85], "right": [0.02, 0.82]}],
        )
    )
    snapshot = heard.snapshot("task4-gates-3laps")
    assert (snapshot["seq"], [o["id"] for o in snapshot["add"]]) == (4, ["b"])
    # A late joiner that heard an older update ("c", seq 2) takes the snapshot whole.
    late = ArenaState()
    late.apply(_decoded(seq=2, add=[{"id": "c", "circle": circle}]))
    assert late.apply(decode_state(encode_update(snapshot)))
    assert late.world(scenario) == heard.world(scenario)
    assert list(late.obstacles) == ["b"] and late.seq == 4
    # An older snapshot is not taken; a newer update still applies on top.
    assert not late.apply(decode_state(encode_update({**snapshot, "seq": 3, "add": []})))
    assert late.apply(_decoded(seq=5, remove=["b"])) and late.obstacles == {}


def test_arenas_answer_a_snapshot_per_scenario():
    arenas = Arenas()
    arenas.apply(_decoded(add=[{"id": "a", "circle": {"center": [0, 0], "radius": 0.1}}]))
    arenas.apply(decode_update(json.dumps({"version": 1, "scenario": "slalom", "seq": 9}).encode()))
    assert sorted(s["scenario"] for s in arenas.snapshots()) == ["slalom", "task4-gates-3laps"]
    (only,) = arenas.snapshots("slalom")
    assert (only["seq"], only["add"], only["gates"]) == (9, [], [])
