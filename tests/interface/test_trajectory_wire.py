"""The trajectory's wire form (round trip, repeat blocks, strict validation), concat and check."""

from __future__ import annotations

import copy
import json
import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface.trajectory import (
    COLUMNS,
    Repeat,
    Trajectory,
    concat,
    from_rows,
    from_wire,
    wrap,
)
from balancebot.model.limits import default_limits
from balancebot.planner_service.trajectory.checks import check
from balancebot.planner_service.trajectory.mission import time_mission
from balancebot.planner_service.trajectory.timing import time_path, turn_in_place

LIMITS = default_limits()


def arc(radius: float = 0.8, turn: float = 2.0, n: int = 200) -> np.ndarray:
    a = np.linspace(0.0, turn, n)
    return np.column_stack([radius * np.sin(a), radius * (1.0 - np.cos(a))])


def ellipse_lap(n: int = 400) -> np.ndarray:
    t = np.linspace(-math.pi / 2, 3 * math.pi / 2, n + 1)
    return np.column_stack([1.5 * np.cos(t), 0.7 * np.sin(t)])


def same_rows(a: Trajectory, b: Trajectory) -> float:
    d = a.rows() - b.rows()
    d[:, 3] = wrap(d[:, 3])
    return float(np.abs(d).max())


def wire_copy(obj: dict) -> dict:
    return json.loads(json.dumps(obj))


def test_round_trip_keeps_every_sample_to_its_rounding():
    traj = time_path(arc(), LIMITS, start_heading=1.0)
    obj = wire_copy(traj.to_wire())
    assert obj["columns"] == list(COLUMNS)
    assert obj["limits"] == LIMITS.as_dict()
    assert obj["duration_s"] == pytest.approx(traj.duration_s)
    assert "repeat" not in obj
    back = from_wire(obj)
    assert len(back) == len(traj)
    assert same_rows(back, traj) <= 0.5e-4 + 1e-12
    assert back.limits == LIMITS


@given(
    st.integers(1, 60),
    st.floats(0.005, 0.05),
    st.integers(0, 2**32 - 1),
)
def test_round_trip_of_arbitrary_samples(n, dt, seed):
    rng = np.random.default_rng(seed)
    rows = np.column_stack([np.zeros(n), rng.uniform(-50.0, 50.0, (n, 5))])
    traj = from_rows(rows, dt, LIMITS)
    back = from_wire(wire_copy(traj.to_wire()))
    assert back.dt_s == dt
    assert np.allclose(back.t, np.arange(n) * dt)
    assert same_rows(back, traj) <= 0.5e-4 + 1e-9


def test_a_long_mission_is_sent_compact_and_expands_exactly():
    traj = time_mission(
        np.array([[-1.0, -0.7], [0.0, -0.7]]), ellipse_lap(), 40, [[0, -0.7], [1, -0.7]], LIMITS
    )
    r = traj.repeat
    assert r is not None and r.count == 40 - 4
    obj = wire_copy(traj.to_wire(max_rows=3000))
    assert obj["repeat"] == {"start": r.start, "stop": r.stop, "count": r.count}
    assert len(obj["samples"]) == len(traj) - r.count * r.rows < 3000
    assert obj["duration_s"] == pytest.approx(traj.duration_s)
    back = from_wire(obj)
    assert len(back) == len(traj)
    assert same_rows(back, traj) <= 0.5e-4 + 1e-12
    block = back.rows()[r.start : r.stop, 1:]
    for k in range(1, r.count + 1):
        copy_k = back.rows()[r.start + k * r.rows : r.stop + k * r.rows, 1:]
        assert np.array_equal(copy_k, block)
    assert check(back, tol=2e-4) == []


def test_a_hand_written_repeat_block_expands_by_its_rule():
    rows = [[0.02 * k, float(k % 3 == 1), 0.0, 0.0, 0.0, 0.0] for k in range(7)]
    rows[4][1] = rows[1][1]  # the row after the block [1, 4) repeats its first row
    obj = {
        "dt_s": 0.02,
        "duration_s": 0.02 * (7 - 1 + 2 * 3),
        "columns": list(COLUMNS),
        "samples": rows,
        "limits": LIMITS.as_dict(),
        "repeat": {"start": 1, "stop": 4, "count": 2},
    }
    traj = from_wire(obj)
    assert len(traj) == 7 + 2 * 3
    assert traj.x.tolist() == [0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0]
    assert traj.t[-1] == pytest.approx(0.24)


def test_to_wire_refuses_an_oversized_reply_without_a_block():
    traj = time_path(arc(), LIMITS)
    with pytest.raises(BalanceBotError) as err:
        traj.to_wire(max_rows=10)
    assert err.value.code is ErrorCode.LIMIT_EXCEEDED
    assert err.value.field == "trajectory.samples"


def good_wire() -> dict:
    return wire_copy(time_path(arc(n=40), LIMITS).to_wire())


def _set(path, value):
    def mutate(obj):
        target = obj
        for key in path[:-1]:
            target = target[key]
        if value is KeyError:
            del target[path[-1]]
        else:
            target[path[-1]] = value

    return mutate


BAD = [
    (_set(["dt_s"], KeyError), "trajectory.dt_s"),
    (_set(["dt_s"], 0.1), "trajectory.dt_s"),
    (_set(["dt_s"], True), "trajectory.dt_s"),
    (_set(["extra"], 1), "trajectory.extra"),
    (_set(["columns"], ["t", "x", "y", "theta", "v", "w"]), "trajectory.columns"),
    (_set(["samples"], []), "trajectory.samples"),
    (_set(["samples", 3], [0.06, 0.0]), "trajectory.samples[3]"),
    (_set(["samples", 2, 1], "0.1"), "trajectory.samples[2][1]"),
    (_set(["samples", 2, 4], None), "trajectory.samples[2][4]"),
    (_set(["samples", 5, 2], math.nan), "trajectory.samples[5][2]"),
    (_set(["samples", 5, 0], 9.0), "trajectory.samples[5][0]"),
    (_set(["samples", 6, 3], 4.0), "trajectory.samples[6][3]"),
    (_set(["limits", "accel_mps2"], KeyError), "trajectory.limits.accel_mps2"),
    (_set(["limits", "accel_mps2"], -1.0), "trajectory.limits.accel_mps2"),
    (_set(["limits", "jerk"], 1.0), "trajectory.limits.jerk"),
    (_set(["duration_s"], 99.0), "trajectory.duration_s"),
    (_set(["repeat"], {"start": 2, "stop": 2, "count": 1}), "trajectory.repeat"),
    (_set(["repeat"], {"start": 1, "stop": 3, "count": -1}), "trajectory.repeat.count"),
    (_set(["repeat"], {"start": 1, "stop": 3, "count": 1.5}), "trajectory.repeat.count"),
    (_set(["repeat"], {"start": 1, "stop": 20}), "trajectory.repeat"),
]


@pytest.mark.parametrize(("mutate", "field"), BAD, ids=[f for _, f in BAD])
def test_bad_wire_input_names_the_field(mutate, field):
    obj = good_wire()
    mutate(obj)
    with pytest.raises(BalanceBotError) as err:
        from_wire(obj)
    assert err.value.field == field
    assert err.value.code is ErrorCode.INVALID_REQUEST


def test_a_repeat_of_an_open_block_is_refused():
    obj = good_wire()
    obj["repeat"] = {"start": 5, "stop": 15, "count": 1}  # the robot moves: not a closed lap
    obj["duration_s"] += 10 * obj["dt_s"]
    with pytest.raises(BalanceBotError, match="closed lap") as err:
        from_wire(obj)
    assert err.value.field == "trajectory.repeat"


def test_a_repeat_that_would_expand_too_far_is_a_limit():
    obj = good_wire()
    obj["samples"][4][1:] = copy.deepcopy(obj["samples"][1][1:])
    obj["repeat"] = {"start": 1, "stop": 4, "count": 10**9}
    with pytest.raises(BalanceBotError) as err:
        from_wire(obj)
    assert err.value.code is ErrorCode.LIMIT_EXCEEDED


def test_concat_joins_a_turn_and_a_drive():
    path = arc()
    turn = turn_in_place(0.0, 0.0, -1.2, 0.0, LIMITS, 0.02)
    drive = time_path(path, LIMITS, start_heading=0.0)
    both = concat([turn, drive])
    assert len(both) == len(turn) + len(drive) - 1
    assert both.duration_s == pytest.approx(turn.duration_s + drive.duration_s)
    assert check(both) == []
    with pytest.raises(ValueError, match="does not start where"):
        concat([drive, turn])


def test_concat_renumbers_a_repeat_block():
    lap = ellipse_lap()
    mission = time_mission(lap[:1], lap, 6, lap[:1], LIMITS, start_heading=0.0)
    turn = turn_in_place(float(lap[0, 0]), float(lap[0, 1]), 2.0, 0.0, LIMITS, 0.02)
    both = concat([turn, mission])
    r, m = both.repeat, mission.repeat
    assert (r.start, r.stop, r.count) == (m.start + len(turn) - 1, m.stop + len(turn) - 1, m.count)


def test_check_finds_each_kind_of_fault():
    traj = time_path(arc(), LIMITS)
    assert check(traj) == []
    rows = traj.rows()
    jolt = rows.copy()
    jolt[50, 4] += 0.3
    problems = check(from_rows(jolt, traj.dt_s, LIMITS))
    assert any("acceleration" in p for p in problems) and any("braking" in p for p in problems)
    shifted = rows.copy()
    shifted[60:, 1] += 0.01
    assert any("position" in p for p in check(from_rows(shifted, traj.dt_s, LIMITS)))
    twisted = rows.copy()
    twisted[70:, 3] += 0.05
    assert any("theta" in p for p in check(from_rows(twisted, traj.dt_s, LIMITS)))
    moving = rows[5:]
    assert any("rest at the start" in p for p in check(from_rows(moving, traj.dt_s, LIMITS)))
    slow = replace(LIMITS, wheel_speed_mps=0.5, lateral_accel_mps2=0.3, yaw_rate_rps=0.4)
    problems = check(from_rows(rows, traj.dt_s, slow))
    for name in ("wheel speed", "lateral", "yaw rate"):
        assert any(name in p for p in problems), name


def test_a_trajectory_refuses_a_block_that_is_not_copied():
    rows = np.zeros((10, 6))
    rows[2, 1] = 1.0
    with pytest.raises(ValueError, match="not copies"):
        from_rows(rows, 0.02, LIMITS, Repeat(1, 3, 2))
    with pytest.raises(ValueError, match="dt_s"):
        from_rows(rows, 0.2, LIMITS)
