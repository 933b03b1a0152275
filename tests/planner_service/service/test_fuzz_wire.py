"""Fuzzing the planning service's payloads: any bytes give a request or a contract error.

The pure part drives :mod:`balancebot.interface.plan_request` (both steps: the envelope
check of the service's main process and the scenario check of a worker) with random bytes, mutated
JSON
text of real requests (truncations, bit flips, NaN and Infinity tokens, huge numbers, deep
nesting, lone surrogates) and generated request objects (wrong types, huge arrays, odd unicode
keys, mutated scenario mappings). Every error must carry contract codes and survive the trip
through an error reply. The end-to-end part sends a few dozen such payloads to a real
``balancebot serve`` over Zenoh: each query gets exactly one reply and the service stays up.
Case counts: see fuzz_settings.py (``BALANCEBOT_FUZZ=1`` for the long run).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from fuzz_settings import fuzz_settings, hard_deadline
from fuzz_strategies import JUNK, NUMERIC_JUNK, ODD_TEXT, mostly, mutated_mappings
from hypothesis import given
from hypothesis import strategies as st
from zenoh_fixtures import all_replies

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface import plan_reply, plan_request
from balancebot.interface.keys import plan_key
from balancebot.interface.plan import PLANNER_IDS, PlanOptions
from balancebot.planner_service.service import intake
from balancebot.scenario import catalog
from balancebot.scenario.loader import load_scenario
from balancebot.scenario.model import Scenario

VALID = [
    json.dumps(plan_request.build_request(name, planner="astar", time_limit_s=1.0)).encode()
    for name in ("seed-gates-x10", "slalom")
] + [
    json.dumps(
        plan_request.build_request(load_scenario(name).to_mapping(), resolution_m=0.05)
    ).encode()
    for name in ("seed-gates-x10", "cluttered-field", "task1-square")
]
TOKENS = [
    b"NaN",
    b"Infinity",
    b"-Infinity",
    b"1e999",
    b"-1e999",
    b"1e-999",
    b"9" * 400,
    b"7" * 5000,
    b"-0",
    b"0.0000000000000000000001",
    b"[" * 20,
    b"]" * 20,
    b"{" * 20,
    b'"\\ud800"',
    b'"\\udfff\\ud800"',
    b'"\\u0000"',
    '"é😀\u2028"'.encode(),
    b'"version": 1,',
    b'"scenario_name": "seed-gates-x10",',
    b'"planner": "rrtstar",',
    b'"time_limit_s": 30,',
    b'"options": {"resolution_m": 1e-9},',
    b"true",
    b"null",
    b",",
    b":",
    b"//",
    b"/*",
    b"\xff",
    b"\xc0\x80",
    b"\xed\xa0\x80",
    b"\x00",
]


def check_outcome(payload: bytes | None) -> tuple[Scenario, PlanOptions] | None:
    """Both wire steps on ``payload``: the result, or None after checking the error."""
    try:
        with hard_deadline():
            request = plan_request.decode_request(payload)
            result = intake.resolve(request)
    except BalanceBotError as exc:
        check_error(exc)
        return None
    scenario, options = result
    assert isinstance(scenario, Scenario)
    assert options.planner in PLANNER_IDS
    assert 0 < request.time_limit_s <= plan_request.MAX_TIME_LIMIT_S
    return result


def check_error(exc: BalanceBotError) -> None:
    """Contract codes and fields, and the same problems back from the error reply's bytes."""
    for problem in exc.problems:
        assert isinstance(problem.code, ErrorCode)
        assert problem.field is None or isinstance(problem.field, str)
        assert isinstance(problem.message, str) and problem.message
    with pytest.raises(BalanceBotError) as returned:
        plan_reply.decode_reply(plan_reply.error_reply(exc, "fuzz"), is_error=True)
    assert [p.code for p in returned.value.problems] == [p.code for p in exc.problems]


# --- bytes and text ----------------------------------------------------------------------------


@fuzz_settings("wire_bytes")
@given(
    st.binary(max_size=512)
    | st.tuples(st.sampled_from(VALID), st.integers(0, 4000)).map(lambda vi: vi[0][: vi[1]])
)
def test_any_bytes_give_a_request_or_a_contract_error(payload):
    check_outcome(payload)


def mutate(payload: bytes, ops: list[tuple[str, float, int]]) -> bytes:
    """Apply byte-level mutations ``(kind, where in [0, 1), argument)`` to ``payload``."""
    data = bytearray(payload)
    for kind, where, arg in ops:
        if not data:
            break
        i = int(where * len(data))
        if kind == "flip":
            data[i] ^= 1 << (arg % 8)
        elif kind == "truncate":
            del data[i:]
        elif kind == "delete":
            del data[i : i + 1 + arg % 30]
        elif kind == "token":
            data[i:i] = TOKENS[arg % len(TOKENS)]
        else:  # repeat a chunk: long arrays, repeated keys
            chunk = data[i : i + 1 + arg % 60]
            data[i:i] = chunk * (1 + arg % 3000)
    return bytes(data[: plan_request.MAX_PAYLOAD_BYTES + 16])


OPS = st.lists(
    st.tuples(
        st.sampled_from(["flip", "truncate", "delete", "token", "repeat"]),
        st.floats(0.0, 1.0, exclude_max=True),
        st.integers(0, 10_000),
    ),
    min_size=1,
    max_size=8,
)


@fuzz_settings("wire_text")
@given(st.sampled_from(VALID), OPS)
def test_mutated_json_gives_a_request_or_a_contract_error(payload, ops):
    check_outcome(mutate(payload, ops))


# --- generated request objects ------------------------------------------------------------------

FIELDS = {
    "version": mostly(st.just(1), JUNK),
    "scenario_name": mostly(st.sampled_from(catalog.names()), ODD_TEXT | JUNK),
    "scenario": mostly(mutated_mappings(), JUNK),
    "planner": mostly(st.sampled_from(PLANNER_IDS), ODD_TEXT | JUNK),
    "time_limit_s": st.booleans().flatmap(lambda odd: NUMERIC_JUNK if odd else st.floats(0, 40)),
    "seed": st.booleans().flatmap(lambda odd: NUMERIC_JUNK if odd else st.integers(-5, 2**33)),
    "options": mostly(
        st.fixed_dictionaries({}, optional={"resolution_m": st.floats(1e-6, 10.0) | NUMERIC_JUNK}),
        st.dictionaries(ODD_TEXT, JUNK, max_size=3) | JUNK,
    ),
}


def encode(obj: object) -> bytes | None:
    """JSON as an untrusted peer might write it: NaN and Infinity tokens, lone surrogates."""
    try:
        return json.dumps(obj, allow_nan=True, default=repr).encode("utf-8", "surrogatepass")
    except (TypeError, ValueError, RecursionError):  # a tuple key, say: no JSON for it
        return None


@fuzz_settings("wire_objects")
@given(
    st.fixed_dictionaries({}, optional=FIELDS),
    st.dictionaries(ODD_TEXT, JUNK, max_size=2),
)
def test_any_request_object_gives_a_request_or_a_contract_error(fields, extra):
    payload = encode({**fields, **extra})
    if payload is not None:
        check_outcome(payload)


# --- inputs found by fuzzing, kept as plain tests --------------------------------------------

NAMED = '{"version": 1, "scenario_name": "seed-gates-x10", '


@pytest.mark.parametrize(
    "payload, code, field",
    [
        pytest.param(
            (NAMED + '"time_limit_s": 1' + "0" * 400 + "}").encode(),
            ErrorCode.LIMIT_EXCEEDED,
            "time_limit_s",
            id="time-limit-beyond-float",
        ),
        pytest.param(
            (NAMED + '"options": {"resolution_m": 1' + "0" * 400 + "}}").encode(),
            None,
            None,
            id="resolution-beyond-float",
        ),
        pytest.param(
            json.dumps(
                {
                    "version": 1,
                    "scenario": {
                        "arena": {"xmin": -1e308, "xmax": 1e308, "ymin": 0, "ymax": 1},
                        "start": {"x": 0.5, "y": 0.5},
                    },
                }
            ).encode(),
            None,
            None,
            id="arena-wider-than-a-float",
        ),
    ],
)
def test_hostile_numbers_give_a_contract_error(payload, code, field):
    result = check_outcome(payload)
    if code is not None:
        assert result is None
        with pytest.raises(BalanceBotError) as caught:
            intake.parse_request(payload)
        assert (caught.value.code, caught.value.field) == (code, field)


def test_a_megabyte_payload_of_hostile_shapes_stays_small_in_memory():
    import tracemalloc

    shapes = {
        "numbers": b'{"version":1,"scenario":{"waypoints":[' + b"0," * 500_000 + b"0]}}",
        "points": b'{"version":1,"scenario":{"waypoints":[' + b"[0.5,0.5]," * 100_000 + b"0]}}",
        "surrogates": b'{"version":1,"planner":"' + b"\\ud800" * 170_000 + b'"}',
    }
    for name, payload in shapes.items():
        assert len(payload) <= plan_request.MAX_PAYLOAD_BYTES, name
        tracemalloc.start()
        try:
            check_outcome(payload)
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        assert peak <= 64 << 20, f"{name}: {peak >> 20} MiB"


# --- end to end, over Zenoh ---------------------------------------------------------------------

E2E_PAYLOADS = 36
QUICK_LIMIT_S = 2.0
"""Payloads that decode to a plan request asking for more than this are left out: the fuzz is
of the payloads, not of the planners' running time."""


def e2e_corpus(seed: int = 8) -> list[bytes | None]:
    """Mutated real requests, random bytes and a few fixed nasties, from a seeded Generator."""
    rng = np.random.default_rng(seed)
    kinds = ["flip", "truncate", "delete", "token", "repeat"]
    corpus: list[bytes | None] = [
        None,
        b"",
        rng.bytes(64),
        b"[" * 200_000,
        b" " * plan_request.MAX_PAYLOAD_BYTES + b"{}",
        (NAMED + '"time_limit_s": 1' + "0" * 400 + "}").encode(),
        (NAMED + '"options": {"resolution_m": 0.00001}}').encode(),
        (NAMED + '"planner": "\\ud800"}').encode(),
    ]
    while len(corpus) < E2E_PAYLOADS:
        base = VALID[rng.integers(len(VALID))]
        ops = [
            (kinds[rng.integers(len(kinds))], float(rng.random()), int(rng.integers(10_000)))
            for _ in range(rng.integers(1, 5))
        ]
        payload = mutate(base, ops)
        try:
            if plan_request.decode_request(payload).time_limit_s > QUICK_LIMIT_S:
                continue
        except (BalanceBotError, OverflowError):
            pass
        corpus.append(payload)
    return corpus


def test_fuzzed_payloads_over_zenoh_each_get_one_reply(planning_service, planner_client):
    key = plan_key(planner_client.namespace)
    wrong = []  # every payload whose reply breaks docs/interface.md, to see them all at once
    for i, payload in enumerate(e2e_corpus()):
        replies = all_replies(planner_client.session, key, payload, QUICK_LIMIT_S + 5.0)
        shown = None if payload is None else payload[:60]
        if len(replies) != 1:
            wrong.append((i, shown, f"{len(replies)} replies"))
            continue
        is_error, body = replies[0]
        reply = json.loads(body)
        assert reply["version"] == 1 and reply["ok"] is (not is_error)
        if not is_error:
            assert math.isfinite(reply["plan"]["length_m"])
            continue
        problems = reply["error"].get("problems", [reply["error"]])
        assert all(p["code"] in ErrorCode.__members__ for p in problems), (i, problems)
        assert all(p["field"] is None or isinstance(p["field"], str) for p in problems)
        if reply["error"]["code"] == ErrorCode.INTERNAL:  # the service caught a bug of its own
            wrong.append((i, shown, reply["error"]["message"]))
    assert not wrong, wrong
    health = [h for h in planner_client.health() if h["pid"] == planning_service.proc.pid]
    assert health and health[0]["ready"] == health[0]["workers"] == 2
    assert planning_service.proc.poll() is None


def test_the_grid_limit_is_enforced_over_zenoh(planning_service, planner_client):
    payload = json.dumps(
        plan_request.build_request("seed-gates-x10", planner="astar", resolution_m=1e-5)
    ).encode()
    replies = all_replies(planner_client.session, plan_key(planner_client.namespace), payload, 5.0)
    assert len(replies) == 1 and replies[0][0]
    error = json.loads(replies[0][1])["error"]
    assert (error["code"], error["field"]) == ("LIMIT_EXCEEDED", "options.resolution_m")
