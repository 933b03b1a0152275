"""Gate passes scored from consecutive positions: direction, order, laps, grazing, open gates."""

from __future__ import annotations

import itertools

import pytest
from hypothesis import given
from hypothesis import strategies as st

from balancebot.controller.mission.gate_scoring import GateScorer
from balancebot.geometry.gates import make_gate
from balancebot.scenario.model import GateSpec

R = 0.1225
"""The report robot's footprint radius, m."""
# Driving along +x through A and B, along -y through C; the left post is on the robot's left.
A = make_gate(GateSpec("a", left=(0.0, 0.4), right=(0.0, -0.4)), R)
B = make_gate(GateSpec("b", left=(1.0, 0.4), right=(1.0, -0.4)), R)
C = make_gate(GateSpec("c", left=(2.0, -1.0), right=(1.4, -1.0)), R)


def drive(scorer: GateScorer, points, t0: float = 0.0) -> list:
    """Feed ``points`` one period (0.01 s) apart; every crossing seen."""
    seen = []
    for i, (x, y) in enumerate(points):
        seen += scorer.update(t0 + 0.01 * i, x, y)
    return seen


def line(p, q, n: int = 50):
    return [(p[0] + (q[0] - p[0]) * k / n, p[1] + (q[1] - p[1]) * k / n) for k in range(n + 1)]


def test_a_pass_along_the_normal_counts_and_opens_the_gate():
    scorer = GateScorer([A, B])
    (crossing,) = drive(scorer, line((-0.5, 0.1), (0.5, 0.1)))
    assert (crossing.gate, crossing.result, crossing.open, crossing.grazed) == (
        "a",
        "counted",
        False,
        False,
    )
    assert crossing.point == pytest.approx((0.0, 0.1))
    assert crossing.t == pytest.approx(0.26)  # the first period that ended past the line
    assert (scorer.gates_passed, scorer.next_gate) == (1, "b")
    assert scorer.passed_this_lap() == {"a"}


def test_a_wrong_way_pass_is_reported_not_counted():
    scorer = GateScorer([A, B])
    (crossing,) = drive(scorer, line((0.5, 0.0), (-0.5, 0.0)))
    assert (crossing.result, crossing.open) == ("wrong_way", False)
    assert (scorer.gates_passed, scorer.wrong_way, scorer.next_gate) == (0, 1, "a")


def test_driving_back_through_an_open_gate_breaks_no_rule_but_is_reported():
    scorer = GateScorer([A, B])
    path = line((-0.5, 0.0), (0.5, 0.0)) + line((0.5, 0.0), (-0.5, 0.0))
    path += line((-0.5, 0.0), (0.5, 0.0))
    results = [(c.result, c.open) for c in drive(scorer, path)]
    assert results == [("counted", False), ("wrong_way", True), ("out_of_order", True)]
    assert (scorer.gates_passed, scorer.wrong_way, scorer.out_of_order) == (1, 1, 1)


def test_a_gate_out_of_order_is_reported_not_counted():
    scorer = GateScorer([A, B])
    (crossing,) = drive(scorer, line((0.5, 0.8), (0.5, 0.0)) + line((0.5, 0.0), (1.5, 0.0))[1:])
    assert (crossing.gate, crossing.result) == ("b", "out_of_order")
    assert (scorer.gates_passed, scorer.out_of_order, scorer.next_gate) == (0, 1, "a")


def test_going_round_a_post_is_not_a_crossing():
    scorer = GateScorer([A])
    assert drive(scorer, line((-0.5, 0.6), (0.5, 0.6))) == []  # beyond the left post
    assert drive(scorer, line((0.5, -0.41), (-0.5, -0.41))) == []  # beyond the right post
    assert scorer.crossings == [] and scorer.gates_passed == 0


def test_a_pass_that_grazes_a_post_counts_and_says_so():
    scorer = GateScorer([A])
    near_left = 0.4 - 0.5 * (R + A.post_radius)  # the footprint overlaps the left post
    (crossing,) = drive(scorer, line((-0.5, near_left), (0.5, near_left)))
    assert (crossing.result, crossing.grazed) == ("counted", True)


def test_stopping_on_the_line_and_backing_off_is_no_crossing():
    scorer = GateScorer([A])
    path = line((-0.5, 0.0), (0.0, 0.0)) + [(0.0, 0.0)] * 5 + line((0.0, 0.0), (-0.5, 0.0))
    assert drive(scorer, path) == []
    (crossing,) = drive(scorer, line((-0.5, 0.0), (0.0, 0.0)) + line((0.0, 0.0), (0.5, 0.0)))
    assert crossing.result == "counted"


def test_laps_end_with_the_last_gate_and_time_each_lap():
    scorer = GateScorer([A, C], laps=2)
    corners = [(-0.5, 0.0), (1.7, 0.0), (1.7, -1.6), (-0.5, -1.6), (-0.5, 0.0)]
    lap = [p for a, b in itertools.pairwise(corners) for p in line(a, b)]
    drive(scorer, lap, t0=1.0)
    assert (scorer.laps, scorer.gates_passed, scorer.next_gate, scorer.complete) == (
        1,
        2,
        "a",
        False,
    )
    assert scorer.passed_this_lap() == frozenset()  # every gate closed again
    drive(scorer, lap, t0=10.0)
    assert (scorer.laps, scorer.complete, scorer.completed_at) == (2, True, scorer.lap_ends[1])
    first, second = scorer.lap_times(started_at=1.0)
    assert first == pytest.approx(scorer.lap_ends[0] - 1.0)
    assert second == pytest.approx(scorer.lap_ends[1] - scorer.lap_ends[0])
    progress = scorer.progress(started_at=1.0)
    assert progress["laps"] == 2 and progress["laps_requested"] == 2
    assert progress["last_crossing"]["gate"] == "c"
    drive(scorer, lap, t0=20.0)
    assert scorer.laps == 3  # scoring goes on past the laps asked for


def test_no_gates_no_crossings():
    scorer = GateScorer([])
    assert drive(scorer, line((-1.0, 0.0), (1.0, 0.0))) == []
    assert scorer.next_gate is None and scorer.progress(None)["next_gate"] is None


@given(
    st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)),
    st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)),
)
def test_one_step_crosses_exactly_when_it_meets_the_segment_between_the_posts(p, q):
    """Oracle: a step crosses gate A (x = 0, |y| <= 0.4) iff its ends are on strictly opposite
    sides of x = 0 and it meets the line within the posts; direction from the sign of x."""
    scorer = GateScorer([A])
    scorer.update(0.0, *p)
    found = scorer.update(0.01, *q)
    opposite = p[0] * q[0] < 0.0
    y_at = p[1] + (q[1] - p[1]) * p[0] / (p[0] - q[0]) if opposite else None
    # Away from the posts' centres by a hair, so rounding cannot decide the oracle.
    if opposite and abs(abs(y_at) - 0.4) < 1e-9:
        return
    expected = opposite and abs(y_at) <= 0.4
    assert bool(found) == expected
    if expected:
        assert found[0].result == ("counted" if p[0] < 0.0 else "wrong_way")
