"""The effort watch: a trajectory slowed when the wheels' duty stays saturated."""

from __future__ import annotations

import math

import pytest

from balancebot.controller.control.effort_watch import EffortWatch, EffortWatchParams

DT = 0.01


def _drive(watch: EffortWatch, pattern: list[tuple[float, float]], t0: float = 0.0) -> float:
    """Feed ``(seconds, duty)`` stretches (both wheels at ``duty``); the mission time after."""
    t = t0
    for seconds, duty in pattern:
        for _ in range(round(seconds / DT)):
            t += DT
            watch.update(t, duty, 0.3, DT)
    return t


def test_short_saturations_like_the_nominal_robots_leave_the_trajectory_alone() -> None:
    """The nominal robot on task4: stretches of up to 0.17 s at full duty, seconds apart."""
    watch = EffortWatch()
    _drive(watch, [(0.17, 1.0), (0.5, 0.6), (0.12, -0.97), (1.0, 0.5)] * 10)
    assert watch.scale == 1.0 and watch.changes == []
    assert 0.0 < watch.summary()["saturated_share"] < 0.2


def test_a_sustained_saturation_slows_it_step_by_step_down_to_the_floor() -> None:
    p = EffortWatchParams()
    watch = EffortWatch()
    t = _drive(watch, [(p.trigger_s + 0.01, 1.0)])
    assert watch.scale == pytest.approx(p.step)
    assert watch.changes[0]["t"] == pytest.approx(p.trigger_s, abs=DT)
    _drive(watch, [(p.cooldown_s - 0.05, 1.0)], t)  # the slower reference gets its time
    assert watch.scale == pytest.approx(p.step)
    _drive(watch, [(30.0, 1.0)], t + p.cooldown_s)
    assert watch.scale == pytest.approx(p.min_scale)
    summary = watch.summary()
    assert summary["min_effort_scale"] == pytest.approx(p.min_scale)
    assert summary["effort_scale_changes"] == len(watch.changes) >= 3


def test_it_never_speeds_up_again_and_ignores_missing_duties() -> None:
    watch = EffortWatch()
    t = _drive(watch, [(0.3, -1.0)])
    slowed = watch.scale
    assert slowed < 1.0
    _drive(watch, [(20.0, 0.2)], t)
    assert watch.scale == slowed
    assert watch.update(t + 30.0, math.nan, 1.0, DT) == slowed
