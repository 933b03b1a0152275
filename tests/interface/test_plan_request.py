"""The wire format: request checking, scenario resolution and reply payloads, without Zenoh."""

from __future__ import annotations

import dataclasses
import json

import pytest
from hypothesis import given
from hypothesis import strategies as st

from balancebot.errors import BalanceBotError, ErrorCode, Problem
from balancebot.interface import plan_reply, plan_request
from balancebot.interface.plan import PLANNER_IDS
from balancebot.planner_service.service import intake
from balancebot.scenario.loader import load_scenario


def encode(obj) -> bytes:
    return json.dumps(obj).encode()


def request(**fields) -> bytes:
    return encode({"version": 1, "scenario_name": "seed-gates-x10", **fields})


def error_of(payload: bytes | None) -> tuple[str, str | None]:
    with pytest.raises(BalanceBotError) as caught:
        plan_request.decode_request(payload)
    return str(caught.value.code), caught.value.field


# --- valid requests ----------------------------------------------------------------------------


@given(
    planner=st.sampled_from(PLANNER_IDS),
    time_limit_s=st.floats(min_value=1e-3, max_value=plan_request.MAX_TIME_LIMIT_S),
    seed=st.integers(0, plan_request.MAX_SEED),
    resolution_m=st.none() | st.floats(min_value=1e-3, max_value=1.0),
)
def test_a_built_request_decodes_to_its_fields(planner, time_limit_s, seed, resolution_m):
    built = plan_request.build_request(
        "seed-gates-x10",
        planner=planner,
        time_limit_s=time_limit_s,
        seed=seed,
        resolution_m=resolution_m,
    )
    decoded = plan_request.decode_request(encode(built))
    assert (decoded.planner, decoded.time_limit_s, decoded.seed) == (planner, time_limit_s, seed)
    assert decoded.scenario_name == "seed-gates-x10" and decoded.scenario is None
    if resolution_m is not None:
        assert decoded.resolution_m == resolution_m


def test_defaults_fill_what_a_request_leaves_out():
    decoded = plan_request.decode_request(request())
    assert decoded == plan_request.PlanRequest(scenario_name="seed-gates-x10")


def test_a_name_resolves_to_the_shipped_scenario():
    scenario, options = intake.resolve(
        plan_request.decode_request(request(planner="exact", seed=7))
    )
    assert scenario.to_mapping() == load_scenario("seed-gates-x10").to_mapping()
    assert (options.planner, options.seed) == ("exact", 7)


def test_a_mapping_resolves_like_the_file_it_came_from():
    mapping = load_scenario("seed-gates-x10").to_mapping()
    scenario, _ = intake.parse_request(encode({"version": 1, "scenario": mapping}))
    assert scenario == load_scenario("seed-gates-x10")


def test_the_budget_is_shared_by_the_distinct_free_legs():
    # seed-gates-x10 has four gates: start -> g1, g1 -> g2, g2 -> g3, g3 -> g4, g4 -> goal.
    # Later laps add only g4.exit -> g1.enter; the straight gate passes are not planned.
    scenario = load_scenario("seed-gates-x10")
    assert intake.leg_time_limit(scenario, 1.0) == pytest.approx(intake.LEG_SHARE / 5)
    three_laps = dataclasses.replace(scenario, laps=3)
    assert intake.leg_time_limit(three_laps, 1.0) == pytest.approx(intake.LEG_SHARE / 6)


def test_a_grid_too_fine_for_the_arena_is_refused_for_astar_only():
    fine = request(planner="astar", options={"resolution_m": 0.001})
    with pytest.raises(BalanceBotError) as caught:
        intake.parse_request(fine)
    assert (caught.value.code, caught.value.field) == (
        ErrorCode.LIMIT_EXCEEDED,
        "options.resolution_m",
    )
    _, options = intake.parse_request(request(planner="exact", options={"resolution_m": 0.001}))
    assert options.resolution_m == 0.001


# --- invalid requests --------------------------------------------------------------------------

INVALID = {
    "no payload": (None, "INVALID_REQUEST", None),
    "empty": (b"", "INVALID_REQUEST", None),
    "not JSON": (b"{version: 1}", "INVALID_REQUEST", None),
    "not UTF-8": (b'{"version": 1, "planner": "\xe9"}', "INVALID_REQUEST", None),
    "an array": (b"[]", "INVALID_REQUEST", None),
    "no version": (encode({"scenario_name": "seed-gates-x10"}), "INVALID_REQUEST", "version"),
    "version 2": (request(version=2), "INVALID_REQUEST", "version"),
    "version true": (request(version=True), "INVALID_REQUEST", "version"),
    "unknown key": (request(speed=3), "INVALID_REQUEST", "speed"),
    "both scenarios": (request(scenario={}), "INVALID_REQUEST", "scenario"),
    "no scenario": (encode({"version": 1}), "INVALID_REQUEST", "scenario"),
    "scenario not an object": (
        encode({"version": 1, "scenario": [1]}),
        "INVALID_REQUEST",
        "scenario",
    ),
    "name not a string": (
        encode({"version": 1, "scenario_name": 5}),
        "INVALID_REQUEST",
        "scenario_name",
    ),
    "unknown scenario": (request(scenario_name="atlantis"), "INVALID_SCENARIO", "scenario_name"),
    "a path, not a name": (
        request(scenario_name="/etc/passwd"),
        "INVALID_SCENARIO",
        "scenario_name",
    ),
    "planner not a string": (request(planner=["astar"]), "INVALID_REQUEST", "planner"),
    "unknown planner": (request(planner="dijkstra"), "UNKNOWN_PLANNER", "planner"),
    "time limit a string": (request(time_limit_s="1"), "INVALID_REQUEST", "time_limit_s"),
    "time limit zero": (request(time_limit_s=0), "INVALID_REQUEST", "time_limit_s"),
    "time limit negative": (request(time_limit_s=-1.0), "INVALID_REQUEST", "time_limit_s"),
    "time limit over the limit": (request(time_limit_s=30.5), "LIMIT_EXCEEDED", "time_limit_s"),
    "seed a float": (request(seed=1.5), "INVALID_REQUEST", "seed"),
    "seed a boolean": (request(seed=False), "INVALID_REQUEST", "seed"),
    "seed negative": (request(seed=-1), "INVALID_REQUEST", "seed"),
    "seed too large": (request(seed=2**32), "INVALID_REQUEST", "seed"),
    "options an array": (request(options=[]), "INVALID_REQUEST", "options"),
    "unknown option": (request(options={"turbo": True}), "INVALID_REQUEST", "options.turbo"),
    "resolution zero": (
        request(options={"resolution_m": 0}),
        "INVALID_REQUEST",
        "options.resolution_m",
    ),
    "NaN": (
        b'{"version": 1, "scenario_name": "seed-gates-x10", "time_limit_s": NaN}',
        "INVALID_REQUEST",
        None,
    ),
    "Infinity": (
        b'{"version": 1, "scenario_name": "seed-gates-x10", "seed": Infinity}',
        "INVALID_REQUEST",
        None,
    ),
    "-Infinity": (b'{"version": 1, "time_limit_s": -Infinity}', "INVALID_REQUEST", None),
    "overflowing float": (b'{"version": 1, "time_limit_s": 1e999}', "INVALID_REQUEST", None),
    "a 5000-digit integer": (
        b'{"version": 1, "seed": ' + b"7" * 5000 + b"}",
        "INVALID_REQUEST",
        None,
    ),
    "over 1 MiB": (b" " * plan_request.MAX_PAYLOAD_BYTES + b"{}", "LIMIT_EXCEEDED", None),
    "nested past the recursion limit": (b"[" * 100_000 + b"]" * 100_000, "LIMIT_EXCEEDED", None),
    "nested one level too deep": (
        b'{"a": ' + b"[" * plan_request.MAX_DEPTH + b"]" * plan_request.MAX_DEPTH + b"}",
        "LIMIT_EXCEEDED",
        None,
    ),
}


@pytest.mark.parametrize("payload, code, field", INVALID.values(), ids=INVALID.keys())
def test_an_invalid_request_names_its_code_and_field(payload, code, field):
    assert error_of(payload) == (code, field)


def test_the_deepest_allowed_nesting_passes_the_depth_check():
    depth = plan_request.MAX_DEPTH - 1
    payload = b'{"version": 1, "a": ' + b"[" * depth + b"]" * depth + b"}"
    assert error_of(payload) == ("INVALID_REQUEST", "a")  # the depth is fine, the key is not


def test_a_payload_of_exactly_the_limit_passes_the_size_check():
    body = request()
    payload = body + b" " * (plan_request.MAX_PAYLOAD_BYTES - len(body))
    assert plan_request.decode_request(payload).scenario_name == "seed-gates-x10"


def test_every_problem_of_a_request_is_reported():
    with pytest.raises(BalanceBotError) as caught:
        plan_request.decode_request(request(planner="x", seed="y", colour="z"))
    fields = {p.field for p in caught.value.problems}
    assert fields == {"planner", "seed", "colour"}


def test_scenario_problems_are_the_loaders():
    mapping = load_scenario("seed-gates-x10").to_mapping()
    mapping["gates"][0]["right"] = [0.62, -0.5]  # 14 cm between posts for a 24.5 cm robot
    with pytest.raises(BalanceBotError) as caught:
        intake.parse_request(encode({"version": 1, "scenario": mapping}))
    assert caught.value.code == ErrorCode.GATE_TOO_NARROW
    assert caught.value.field.startswith("gates[0]")


@given(st.binary(max_size=200))
def test_any_bytes_give_a_request_or_a_contract_error(payload):
    try:
        plan_request.decode_request(payload)
    except BalanceBotError as exc:
        assert exc.code in ErrorCode


JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8), inner, max_size=3)
    ),
    max_leaves=8,
)
LIKELY = {
    "scenario_name": st.just("seed-gates-x10"),
    "planner": st.sampled_from(PLANNER_IDS),
    "time_limit_s": st.floats(0.0, 40.0),
    "seed": st.integers(-5, 2**33),
    "options": st.just({}),
    "scenario": st.just({}),
    "objective": st.sampled_from(["length", "time", "fast"]),
    "state": st.fixed_dictionaries(
        {"x": st.floats(-2, 2), "y": st.floats(-2, 2), "theta": st.floats(-4, 4)},
        optional={"v": st.floats(-1, 2), "omega": st.floats(-3, 3)},
    ),
    "progress": st.fixed_dictionaries({}, optional={"next_gate": st.integers(-1, 5)}),
    "obstacles": st.just([{"circle": {"center": [0, 0], "radius": 0.1}}]),
    "gates": st.just([{"name": "g1", "left": [0, 0], "right": [0, 1]}]),
}
TOP = st.fixed_dictionaries(
    {"version": st.just(1)},
    optional={key: LIKELY[key] | JSON for key in plan_request.REQUEST_KEYS if key != "version"},
)


@given(TOP)
def test_any_json_object_gives_a_request_or_a_contract_error(obj):
    try:
        decoded = plan_request.decode_request(encode(obj))
    except BalanceBotError as exc:
        assert all(p.code in ErrorCode for p in exc.problems)
    else:
        assert decoded.planner in PLANNER_IDS
        assert 0 < decoded.time_limit_s <= plan_request.MAX_TIME_LIMIT_S


# --- replies -----------------------------------------------------------------------------------

PLAN = {
    "planner": "astar",
    "scenario": "s",
    "length_m": 1.5,
    "planning_time_s": 0.01,
    "waypoints": [
        {"x": 0.0, "y": 0.0, "kind": "start", "gate": None},
        {"x": 0.5, "y": 0.0, "kind": "enter", "gate": "g1"},
        {"x": 1.5, "y": 0.0, "kind": "goal", "gate": None},
    ],
    "legs": [{"from": "start", "to": "g1.enter", "length_m": 0.5, "planning_time_s": 0.01}],
}


def test_a_plan_reply_round_trips():
    reply = plan_reply.decode_reply(plan_reply.ok_reply(PLAN, "i1"), is_error=False)
    assert reply == {"version": 1, "ok": True, "plan": PLAN, "instance": "i1"}


def test_an_error_reply_raises_every_problem():
    error = BalanceBotError(
        [
            Problem(ErrorCode.START_OCCUPIED, "in a post", "start"),
            Problem(ErrorCode.GOAL_OCCUPIED, "in a post", "goal"),
        ]
    )
    with pytest.raises(BalanceBotError) as caught:
        plan_reply.decode_reply(plan_reply.error_reply(error), is_error=True)
    assert caught.value.problems == error.problems


def test_a_plan_with_a_non_finite_number_cannot_be_sent():
    with pytest.raises(ValueError):
        plan_reply.ok_reply({**PLAN, "length_m": float("inf")})


@pytest.mark.parametrize(
    "payload",
    [
        b"",
        b"nonsense",
        b"[]",
        encode({"version": 2, "ok": True, "plan": {}}),
        encode({"version": 1, "ok": True, "plan": [1]}),
        encode({"version": 1, "ok": False, "error": {"code": "NO_SUCH_CODE", "message": "?"}}),
        encode({"version": 1, "ok": False}),
    ],
)
def test_a_malformed_reply_is_an_internal_error(payload):
    with pytest.raises(BalanceBotError) as caught:
        plan_reply.decode_reply(payload, is_error=False)
    assert caught.value.code == ErrorCode.INTERNAL


def _without(obj: dict, path: tuple) -> dict:
    copy = json.loads(json.dumps(obj))
    *parents, last = path
    target = copy
    for key in parents:
        target = target[key]
    del target[last]
    return copy


def _with(obj: dict, path: tuple, value) -> dict:
    copy = json.loads(json.dumps(obj))
    *parents, last = path
    target = copy
    for key in parents:
        target = target[key]
    target[last] = value
    return copy


REQUIRED = [
    ("planner",),
    ("scenario",),
    ("length_m",),
    ("planning_time_s",),
    ("waypoints",),
    ("legs",),
    ("waypoints", 1, "x"),
    ("waypoints", 1, "y"),
    ("waypoints", 1, "kind"),
    ("waypoints", 1, "gate"),
    ("legs", 0, "from"),
    ("legs", 0, "to"),
    ("legs", 0, "length_m"),
    ("legs", 0, "planning_time_s"),
]


def _field(path: tuple) -> str:
    return "plan" + "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in path)


@pytest.mark.parametrize("path", REQUIRED, ids=_field)
def test_a_plan_without_a_field_the_controller_uses_is_malformed(path):
    reply = {"version": 1, "ok": True, "plan": _without(PLAN, path)}
    with pytest.raises(plan_reply.MalformedReply) as caught:
        plan_reply.decode_reply(encode(reply), is_error=False)
    assert caught.value.code == ErrorCode.INTERNAL and caught.value.field == _field(path)


@pytest.mark.parametrize(
    ("path", "value"),
    [
        (("planner",), 3),
        (("length_m",), -1.0),
        (("length_m",), True),
        (("planning_time_s",), "fast"),
        (("waypoints",), {"x": 0}),
        (("waypoints",), [{"x": 0.0, "y": 0.0, "kind": "start", "gate": None}]),
        (("waypoints", 1), [0.5, 0.0]),
        (("waypoints", 1, "x"), "0.5"),
        (("waypoints", 1, "y"), 10**400),
        (("waypoints", 1, "kind"), "teleport"),
        (("waypoints", 1, "gate"), 7),
        (("legs",), None),
        (("legs", 0), "start-g1"),
        (("legs", 0, "to"), None),
        (("legs", 0, "length_m"), -0.5),
        (("trajectory",), [1, 2]),
    ],
)
def test_a_plan_with_a_wrong_field_is_malformed_and_names_it(path, value):
    reply = {"version": 1, "ok": True, "plan": _with(PLAN, path, value)}
    with pytest.raises(plan_reply.MalformedReply) as caught:
        plan_reply.decode_reply(encode(reply), is_error=False)
    assert caught.value.field.startswith(_field(path[:2]))


def test_a_plan_with_fields_added_passes_them_through():
    plan = {
        **PLAN,
        "objective": "time",
        "trajectory": {"dt_s": 0.02, "samples": []},
        "optimal_length_m": 1.4,
        "waypoints": [*PLAN["waypoints"][:2], {**PLAN["waypoints"][2], "kind": "cross"}],
    }
    reply = plan_reply.decode_reply(
        encode({"version": 1, "ok": True, "plan": plan}), is_error=False
    )
    assert reply["plan"] == plan


def test_health_is_ok_only_with_a_worker_ready():
    def health(ready: int) -> dict:
        payload = plan_reply.health_reply(
            workers=2, instance="i", ready=ready, busy=0, queued=0, pid=10, worker_pids=[]
        )
        return plan_reply.decode_health(payload)

    assert health(0)["ok"] is False and health(1)["ok"] is True and health(2)["ok"] is True
    with pytest.raises(plan_reply.MalformedReply):
        plan_reply.decode_health(encode({"version": 1, "ok": "yes", "instance": "i"}))


def test_health_carries_the_contract_fields():
    health = json.loads(
        plan_reply.health_reply(
            workers=3, instance="i", ready=3, busy=1, queued=0, pid=10, worker_pids=[11, 12, 13]
        )
    )
    assert health["version"] == 1 and health["ok"] is True and health["workers"] == 3
    assert health["planners"] == list(PLANNER_IDS)
