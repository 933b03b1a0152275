"""The benchmark's results file: append-only JSON Lines that survive a kill at any byte."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.evaluation.bench.store import ResultsStore

RECORDS = st.lists(
    st.fixed_dictionaries(
        {
            "scenario": st.text(min_size=1, max_size=12),
            "planner": st.sampled_from(["astar", "exact", "rrtstar"]),
            "seed": st.integers(0, 50),
            "length_m": st.none() | st.floats(0.0, 100.0),
            "solved": st.booleans(),
        }
    ),
    max_size=8,
)


def write(path, records, *, resume=False):
    with ResultsStore(path).open(resume=resume) as store:
        for record in records:
            store.append(record)


def test_records_come_back_in_order(tmp_path):
    records = [{"scenario": "s", "planner": "astar", "seed": i, "x": i / 3} for i in range(4)]
    write(tmp_path / "r.jsonl", records)
    assert ResultsStore(tmp_path / "r.jsonl").load() == records


def test_a_missing_file_holds_no_records(tmp_path):
    assert ResultsStore(tmp_path / "none.jsonl").load() == []


def test_without_resume_a_new_file_is_started(tmp_path):
    path = tmp_path / "r.jsonl"
    write(path, [{"a": 1}])
    write(path, [{"b": 2}])
    assert ResultsStore(path).load() == [{"b": 2}]


def test_resume_appends_after_the_records(tmp_path):
    path = tmp_path / "r.jsonl"
    write(path, [{"a": 1}])
    write(path, [{"b": 2}], resume=True)
    assert ResultsStore(path).load() == [{"a": 1}, {"b": 2}]


@settings(max_examples=60, deadline=None)
@given(records=RECORDS, extra=RECORDS, cut=st.floats(0.0, 1.0))
def test_a_kill_at_any_byte_loses_only_the_record_being_written(
    tmp_path_factory, records, extra, cut
):
    path = tmp_path_factory.mktemp("store") / "r.jsonl"
    write(path, records)
    data = path.read_bytes()
    at = round(cut * len(data))
    path.write_bytes(data[:at])  # what a kill in the middle of a write leaves behind
    survivors = data[:at].count(b"\n")
    assert ResultsStore(path).load() == records[:survivors]
    write(path, extra, resume=True)
    assert ResultsStore(path).load() == records[:survivors] + extra


def test_the_torn_tail_is_cut_before_appending(tmp_path):
    path = tmp_path / "r.jsonl"
    path.write_bytes(b'{"a": 1}\n{"b": 2, "c"')
    write(path, [{"d": 4}], resume=True)
    assert path.read_bytes().splitlines() == [
        b'{"a": 1}',
        json.dumps({"d": 4}).replace(" ", "").encode(),
    ]


def test_a_damaged_record_inside_the_file_is_an_error(tmp_path):
    path = tmp_path / "r.jsonl"
    path.write_bytes(b'{"a": 1}\nnot json\n{"b": 2}\n')
    with pytest.raises(BalanceBotError) as err:
        ResultsStore(path).load()
    assert err.value.code == ErrorCode.INVALID_REQUEST
    assert "r.jsonl:2" in err.value.problems[0].message


def test_append_needs_open(tmp_path):
    with pytest.raises(RuntimeError):
        ResultsStore(tmp_path / "r.jsonl").append({"a": 1})


def test_a_non_finite_figure_is_written_as_null(tmp_path):
    # A scenario with no post has an infinite least clearance: the record must still be JSON.
    store = ResultsStore(tmp_path / "runs.jsonl")
    with store.open(resume=False):
        store.append({"scenario": "task2-line", "driven_min_clearance_m": float("inf")})
        store.append({"scenario": "x", "nested": [1.0, float("nan")]})
    assert store.load() == [
        {"scenario": "task2-line", "driven_min_clearance_m": None},
        {"scenario": "x", "nested": [1.0, None]},
    ]
