"""The plan monitor's margin policy (balancebot/model/margins.py)."""

from __future__ import annotations

import pytest

from balancebot.controller.mission.guard import PLAN_MONITOR
from balancebot.model.margins import (
    PLAN_STOP_MARGIN_M,
    STOP_MARGIN_FLOOR_M,
    stop_margin,
)


def test_the_margin_grows_with_speed_from_a_floor_that_fits_a_tight_gate_to_its_cap():
    speeds = [0.0, 0.05, 0.1, 0.2, 1.3]
    margins = [stop_margin(v) for v in speeds]
    assert margins == sorted(margins)
    assert margins[0] == STOP_MARGIN_FLOOR_M and margins[-1] == PLAN_STOP_MARGIN_M
    assert stop_margin(0.05) < 0.0075  # tight-gates leaves 7.5 mm a side
    assert stop_margin(-0.3) == stop_margin(0.3)


def test_the_plan_monitor_keeps_the_policys_margin_at_every_speed():
    for v in (0.0, 0.03, 0.1, 0.5, 1.3):
        assert PLAN_MONITOR.margin_at(v) == stop_margin(v)


def test_a_plan_asks_a_share_of_the_derived_acceleration_and_nothing_else_changes():
    from dataclasses import replace

    from balancebot.model.limits import derive_limits
    from balancebot.model.margins import PLANNED_ACCEL_SHARE, planned_limits

    derived = derive_limits(voltage=10.2)
    planned = planned_limits(derived)
    assert 0.0 < PLANNED_ACCEL_SHARE < 1.0
    assert planned.accel_mps2 == pytest.approx(PLANNED_ACCEL_SHARE * derived.accel_mps2)
    assert planned.decel_mps2 == pytest.approx(PLANNED_ACCEL_SHARE * derived.decel_mps2)
    same = replace(planned, accel_mps2=derived.accel_mps2, decel_mps2=derived.decel_mps2)
    assert same == derived
