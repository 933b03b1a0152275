"""The mission's guard: --guard modes, which bars it treats as closed, and its scoring."""

from __future__ import annotations

import pytest

from balancebot.controller.mission.guard import GuardModes, MissionGuard
from balancebot.scenario.model import Arena, GateSpec, Pose, RobotSpec, Scenario

# Two gates passed along +x, one behind the other.
TWO_GATES = Scenario(
    name="two-gates",
    arena=Arena(-2.0, 2.0, -2.0, 2.0),
    robot=RobotSpec(0.245),
    start=Pose(-1.5, 0.0),
    goal=Pose(-1.5, 0.0),
    gates=(
        GateSpec("g1", left=(0.0, 0.4), right=(0.0, -0.4)),
        GateSpec("g2", left=(1.0, 0.4), right=(1.0, -0.4)),
    ),
)


@pytest.mark.parametrize(
    ("values", "manual", "plan"),
    [
        ([], "on", "on"),
        (["off"], "off", "off"),
        (["slow-only", "plan=on"], "slow-only", "on"),
        (["manual=off"], "off", "on"),
        (["plan=off", "on"], "on", "on"),  # later values win
    ],
)
def test_guard_modes_parse(values, manual, plan):
    assert GuardModes.parse(values) == GuardModes(manual=manual, plan=plan)


@pytest.mark.parametrize(
    ("value", "message"),
    [("sometimes", "unknown guard mode"), ("auto=on", "unknown kind"), ("plan=", "mode")],
)
def test_bad_guard_modes_are_refused_by_name(value, message):
    with pytest.raises(ValueError, match=message):
        GuardModes.parse([value])


def walk(guard: MissionGuard, points, t0: float = 0.0) -> None:
    for i, (x, y) in enumerate(points):
        guard.observe(t0 + 0.01 * i, (x, y, 0.0), speed=0.5)


def xs(a: float, b: float, n: int = 40, y: float = 0.0):
    return [(a + (b - a) * k / n, y) for k in range(n + 1)]


def test_the_next_gate_is_closed_only_from_its_exit_side_and_passed_ones_are_open():
    guard = MissionGuard(TWO_GATES)
    assert list(guard.bars_closed(-0.5, 0.0)) == [False, True]  # g1 may be passed, g2 not yet
    assert list(guard.bars_closed(0.5, 0.0)) == [True, True]  # beyond g1, never passed
    walk(guard, xs(-0.5, 0.5))
    assert guard.scorer.next_gate == "g2"
    assert list(guard.bars_closed(0.5, 0.0)) == [False, False]


def test_a_new_lap_keeps_the_last_gate_open_until_the_footprint_is_off_its_bar():
    guard = MissionGuard(TWO_GATES)
    walk(guard, xs(-0.5, 1.05))  # through both: the lap ends with the centre just past g2
    assert guard.scorer.laps == 1
    assert list(guard.bars_closed(1.05, 0.0)) == [True, False]  # on g2's bar: kept open
    assert list(guard.bars_closed(1.3, 0.0)) == [True, True]  # off it: closed for the new lap
    assert list(guard.bars_closed(1.05, 0.0)) == [True, True]  # and it stays closed


def test_filter_uses_the_mode_of_the_driving():
    guard = MissionGuard(TWO_GATES, GuardModes(manual="on", plan="off"))
    at_bar = (1.0 - 0.001 - 0.1225 - 0.035, 0.0, 0.0)  # 3.5 cm short of g2's closed bar
    assert guard.filter(0.01, at_bar, 0.5, 0.0, manual=False) == (0.5, 0.0)
    assert guard.progress(None)["guard"]["mode"] == "off"
    assert guard.filter(0.01, at_bar, 0.5, 0.0, manual=True) == (0.0, 0.0)
    progress = guard.progress(None)["guard"]
    assert (progress["state"], progress["obstacle"], progress["driving"]) == (
        "stop",
        "g2 bar",
        "manual",
    )
    assert guard.periods["stop"] == 1


def test_mission_time_runs_from_the_start_to_standing_still_after_the_last_gate():
    guard = MissionGuard(TWO_GATES)
    walk(guard, xs(-0.5, 1.5), t0=2.0)
    assert guard.scorer.complete and guard.mission_time(1.0) is None  # still moving
    guard.observe(5.0, (1.5, 0.0, 0.0), speed=0.01)
    guard.observe(6.0, (1.5, 0.0, 0.0), speed=0.0)
    assert guard.mission_time(1.0) == pytest.approx(4.0)
    summary = guard.summary(1.0, 0.01)
    assert summary["mission_time_s"] == pytest.approx(4.0)
    assert [c["result"] for c in summary["crossings"]] == ["counted", "counted"]
    assert summary["guard"]["modes"] == {"manual": "on", "plan": "on"}
