"""Fuzzing the scenario loader: whatever it is fed, a Scenario or a contract error, nothing else.

Inputs are the shipped scenarios, mutated: as mappings (wrong types, NaN and infinities, huge
numbers, deep nesting, odd unicode keys, keys missing or extra) and as YAML text and bytes (bit
flips, truncations, insertions of YAML syntax, repeated chunks). Every outcome must be a
:class:`Scenario` or a :class:`BalanceBotError` whose problems carry a contract code and a field
path (a string or None); any other exception, or an example running past the hard deadline, is a
failure. The biggest inputs the loader accepts must also stay within a memory bound.
Case counts: see fuzz_settings.py (``BALANCEBOT_FUZZ=1`` for the long run).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import tracemalloc
from pathlib import Path

import pytest
import yaml
from fuzz_settings import fuzz_settings, hard_deadline
from fuzz_strategies import SHIPPED, mutated_mappings
from hypothesis import given
from hypothesis import strategies as st

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.scenario.loader import (
    MAX_FILE_BYTES,
    load_scenario,
    load_scenario_text,
    parse_scenario,
)
from balancebot.scenario.model import Scenario


def check_outcome(call) -> Scenario | None:
    """Run ``call``; a Scenario, or None after checking its error against docs/interface.md."""
    try:
        with hard_deadline():
            result = call()
    except BalanceBotError as exc:
        check_error(exc)
        return None
    assert isinstance(result, Scenario)
    return result


def check_error(exc: BalanceBotError) -> None:
    assert exc.problems
    for problem in exc.problems:
        assert isinstance(problem.code, ErrorCode)
        assert problem.code in ErrorCode
        assert problem.field is None or isinstance(problem.field, str)
        assert isinstance(problem.message, str) and problem.message
    # The error must be sendable as the interface's JSON error object.
    json.dumps(exc.to_json(), allow_nan=False)
    str(exc)


def check_valid_stays_valid(scenario: Scenario) -> None:
    """What the loader accepted, it accepts again from its own mapping, with the same geometry."""
    again = parse_scenario(scenario.to_mapping(), default_name=scenario.name)
    assert (again.arena, again.gates, again.obstacles, again.waypoints, again.laps) == (
        scenario.arena,
        scenario.gates,
        scenario.obstacles,
        scenario.waypoints,
        scenario.laps,
    )


@fuzz_settings("loader_mapping")
@given(mutated_mappings())
def test_a_mutated_mapping_gives_a_scenario_or_a_contract_error(data):
    scenario = check_outcome(lambda: parse_scenario(data))
    if scenario is not None:
        check_valid_stays_valid(scenario)


# --- YAML text, mutated ---------------------------------------------------------------------------

YAML_BITS = [
    b"&a ",
    b"*a",
    b"!!python/object/apply:os.system ['true'] ",
    b"!!binary aGVsbG8= ",
    b"!!set {a, b} ",
    b"!!timestamp 2001-12-14 ",
    b"!!omap [a: 1] ",
    b"!<tag:yaml.org,2002:int> ",
    b"? ",
    b"<<: ",
    b"{",
    b"}",
    b"[",
    b"]",
    b": ",
    b"- ",
    b"---\n",
    b"...\n",
    b"%YAML 1.1\n",
    b"%TAG ! tag:x,2000:\n",
    b"\t",
    b".nan",
    b".inf",
    b"-.inf",
    b"1e999",
    b"0x1F",
    b"0o17",
    b"0b101",
    b"1_000",
    b"~",
    b"yes",
    b"9" * 400,
    b"1" * 5000,
    b"'",
    b'"',
    b'"\\ud800"',
    b"\\",
    b"|",
    b">",
    b"#",
    b"\x00",
    b"\xef\xbb\xbf",
    b"\xe2\x80\xa8",
    b"\xff\xfe",
    "é😀".encode(),
    b"\n",
    b"\r\n",
    b"  ",
]


@st.composite
def mutated_yaml(draw) -> bytes:
    """A shipped scenario's file with one to eight byte-level mutations."""
    text = bytearray(SHIPPED[draw(st.sampled_from(sorted(SHIPPED)))])
    for _ in range(draw(st.integers(1, 8))):
        if not text:
            break
        op = draw(st.sampled_from(["flip", "truncate", "delete", "insert", "random", "repeat"]))
        i = draw(st.integers(0, len(text) - 1))
        if op == "flip":
            text[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "truncate":
            del text[i:]
        elif op == "delete":
            del text[i : i + draw(st.integers(1, 40))]
        elif op == "insert":
            text[i:i] = draw(st.sampled_from(YAML_BITS))
        elif op == "random":
            text[i:i] = draw(st.binary(min_size=1, max_size=16))
        else:  # a chunk repeated, up to about the size limit
            chunk = text[i : i + draw(st.integers(1, 80))]
            text[i:i] = chunk * draw(st.integers(1, min(2000, MAX_FILE_BYTES // len(chunk))))
    return bytes(text)


@fuzz_settings("loader_text")
@given(mutated_yaml())
def test_mutated_yaml_text_gives_a_scenario_or_a_contract_error(raw):
    text = raw.decode("utf-8", errors="replace")
    scenario = check_outcome(lambda: load_scenario_text(text, source="fuzz"))
    if scenario is not None:
        check_valid_stays_valid(scenario)


_FILES = Path(tempfile.mkdtemp(prefix="fuzz-loader-"))


@fuzz_settings("loader_file_bytes")
@given(mutated_yaml() | st.binary(max_size=64))
def test_a_mutated_file_gives_a_scenario_or_a_contract_error(raw):
    # Through a real file: bytes that are not UTF-8 reach the loader as they would from a user.
    path = _FILES / "fuzz.yaml"
    path.write_bytes(raw)
    check_outcome(lambda: load_scenario(path))


# --- inputs found by the fuzzer, kept as plain tests --------------------------------------------

ARENA = "arena: {xmin: -1.5, xmax: 1.5, ymin: -1.5, ymax: 1.5}\n"
START = "start: {x: 0.0, y: 0.0}\n"


@pytest.mark.parametrize(
    "text",
    [
        pytest.param(ARENA.replace("1.5}", "1" + "0" * 400 + "}") + START, id="int-beyond-float"),
        pytest.param(ARENA + START + "laps: 1" + "0" * 5000 + "\n", id="int-beyond-4300-digits"),
        pytest.param(ARENA + "start: {x: 0.0, y: 0.0, theta: 1e999}\n", id="float-overflow"),
        pytest.param(
            ARENA.replace("-1.5, xmax: 1.5", "-1e308, xmax: 1e308") + START, id="inf-width"
        ),
        pytest.param("[" * 100_000, id="deep-flow-nesting"),
        pytest.param("- " * 50_000 + "x\n", id="deep-block-nesting"),
        pytest.param(ARENA + START + "? [1, 2]\n: 3\n", id="unhashable-key"),
        pytest.param(ARENA + START + "name: !!binary aGVsbG8=\n", id="binary-name"),
        pytest.param(ARENA + START + "description: !!timestamp 2001-12-14\n", id="timestamp"),
        pytest.param(ARENA + START + "!!timestamp 2001-12-14 x: 1\n", id="timestamp-tag-on-text"),
        pytest.param(ARENA + START + "description: !!bool x\n", id="bool-tag-on-text"),
        pytest.param(ARENA + START + "laps: !!int x\n", id="int-tag-on-text"),
        pytest.param("!<tag:yaml.org,2002:int> #", id="int-tag-on-nothing"),  # found by make fuzz
        pytest.param(ARENA + START + "laps: !!float ''\n", id="float-tag-on-empty-text"),
        pytest.param(ARENA + START + "name: !!binary '%%'\n", id="binary-tag-on-bad-base64"),
    ],
)
def test_hostile_yaml_gives_a_scenario_or_a_contract_error(text):
    check_outcome(lambda: load_scenario_text(text, source="fuzz"))


def test_a_number_too_big_for_a_float_is_invalid_not_a_crash():
    data = yaml.safe_load(ARENA + START)
    data["arena"]["xmax"] = 10**400
    with pytest.raises(BalanceBotError) as caught:
        parse_scenario(data)
    assert caught.value.field == "arena.xmax"


def test_a_value_sharing_its_lists_is_described_briefly():
    """Found by ``make fuzz``: a point made of one list shared 2**60 times deep (small in
    memory, built from Python) hung the loader while it wrote the whole value's repr."""
    shared: object = [0.0]
    for _ in range(60):
        shared = [shared, shared]
    data = yaml.safe_load(ARENA + START)
    data["start"]["x"] = shared
    with hard_deadline(5.0), pytest.raises(BalanceBotError) as caught:
        parse_scenario(data)
    assert caught.value.field == "start.x"
    assert len(str(caught.value)) < 200


# --- memory ------------------------------------------------------------------------------------

PEAK_LIMIT_BYTES = 64 << 20
"""Most memory one load of an input up to MAX_FILE_BYTES may add to the process's peak: an
eighth of the robot's 512 MB, where ``balancebot control`` loads its scenario."""
INPUT_BYTES = MAX_FILE_BYTES
"""The biggest inputs fill the whole file limit: refused at MAX_YAML_NODES values, each loads in
about a second."""
MEASURE = """
import sys
from balancebot.errors import BalanceBotError
from balancebot.scenario.loader import load_scenario

def peak_bytes():
    # VmHWM is this address space's peak; ru_maxrss would start at the peak of the process
    # that spawned us (Linux keeps it across exec), hiding any growth below the test's own.
    with open("/proc/self/status") as status:
        line = next(line for line in status if line.startswith("VmHWM:"))
    return int(line.split()[1]) * 1024

before = peak_bytes()
try:
    load_scenario(sys.argv[1])
except BalanceBotError as exc:
    assert exc.problems
print(peak_bytes() - before)
"""


def filled(prefix: str, unit: str, suffix: str = "") -> str:
    """``prefix``, then ``unit`` as often as fits in INPUT_BYTES, then ``suffix``."""
    return prefix + unit * ((INPUT_BYTES - len(prefix) - len(suffix)) // len(unit)) + suffix


BIG_INPUTS = {
    "flow-list-of-numbers": filled(ARENA + START + "waypoints: [", "0,", "0]\n"),
    "block-list-of-points": filled(ARENA + START + "waypoints:\n", "- [1.0, 1.0]\n"),
    "obstacles": filled(
        ARENA + START + "obstacles:\n", "- circle: {center: [1, 1], radius: 0.01}\n"
    ),
    "deep-nesting": filled("", "["),
    "long-string": filled(ARENA + START + "description: '", "x", "'\n"),
    "comments": filled(ARENA + START, "# a comment line of some length\n"),
}


@pytest.mark.parametrize("name", BIG_INPUTS)
def test_the_biggest_inputs_stay_within_the_memory_bound(name, tmp_path):
    # In a child process, by its peak resident set: tracemalloc slows deep recursion 40-fold.
    path = tmp_path / f"{name}.yaml"
    path.write_text(BIG_INPUTS[name])
    assert path.stat().st_size <= MAX_FILE_BYTES
    child = subprocess.run(
        [sys.executable, "-c", MEASURE, str(path)], capture_output=True, text=True, timeout=600
    )
    assert child.returncode == 0, child.stderr
    grown = int(child.stdout)
    assert grown <= PEAK_LIMIT_BYTES, f"{name}: {path.stat().st_size} bytes took {grown >> 20} MiB"


def test_a_file_over_the_size_limit_is_refused_before_it_is_read(tmp_path):
    path = tmp_path / "huge.yaml"
    path.write_bytes(b"#" * (MAX_FILE_BYTES + 1))
    tracemalloc.start()
    try:
        with pytest.raises(BalanceBotError) as caught:
            load_scenario(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert caught.value.code == ErrorCode.LIMIT_EXCEEDED
    assert peak < MAX_FILE_BYTES
