"""Limits that follow the battery: the cascade's voltage compensation and the time scaling."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from balancebot.controller.control.battery_watch import BatteryWatch
from balancebot.controller.control.cascade import BalanceController
from balancebot.controller.control.gains import DEFAULT
from balancebot.controller.sensors import Sensors
from balancebot.model.limits import derive_limits


def test_time_scale_keeps_speeds_within_s_and_accelerations_within_s_squared() -> None:
    planned = derive_limits()
    halved = replace(planned, wheel_speed_mps=planned.wheel_speed_mps / 2)
    assert planned.time_scale_to(halved) == pytest.approx(0.5)
    quarter = replace(planned, accel_mps2=planned.accel_mps2 / 4)
    assert planned.time_scale_to(quarter) == pytest.approx(0.5)
    assert planned.time_scale_to(planned) == 1.0
    assert planned.time_scale_to(derive_limits(voltage=12.6)) == 1.0  # never faster than planned


def test_the_watch_slows_to_the_limits_of_the_voltage_read_with_hysteresis() -> None:
    watch = BatteryWatch(derive_limits(voltage=11.1))
    assert watch.update(0.0, 11.1) == 1.0
    assert watch.update(0.1, 9.9) == 1.0  # not due yet: every period_s
    expected = derive_limits(voltage=11.1).time_scale_to(derive_limits(voltage=9.9))
    assert watch.update(0.2, 9.9) == pytest.approx(expected)
    assert expected < 0.9
    assert watch.update(0.4, 9.95) == pytest.approx(expected)  # inside the hysteresis
    assert watch.update(0.6, 11.1) == 1.0
    assert watch.update(0.8, math.nan) == 1.0  # no reading: keep the scale
    assert [c["battery_v"] for c in watch.changes] == [9.9, 11.1]
    summary = watch.summary()
    assert summary["min_time_scale"] == pytest.approx(expected)
    assert summary["min_battery_v"] == 9.9 and summary["plan_battery_v"] == 11.1


def _sample(battery_v: float) -> Sensors:
    return Sensors(0.0, 0, 0, math.pi - 0.05, 0.1, 0.0, 0.0, 0.0, 9.81, battery_v=battery_v)


@pytest.mark.parametrize("volts", [9.9, 12.6])
def test_the_cascade_gives_the_same_volts_at_any_battery_voltage(volts: float) -> None:
    """rc_balance's gain x V_NOMINAL / vBatt: duty x volts is what the nominal would apply."""
    nominal, other = BalanceController(DEFAULT), BalanceController(DEFAULT)
    for _ in range(5):
        a = nominal.step(_sample(11.1), 0.3, 0.5)
        b = other.step(_sample(volts), 0.3, 0.5)
    assert abs(a.left) > 0.01 and abs(a.left) < 0.8
    assert b.left * volts == pytest.approx(a.left * 11.1)
    assert b.right * volts == pytest.approx(a.right * 11.1)
    unknown = BalanceController(DEFAULT)
    for _ in range(5):
        c = unknown.step(_sample(math.nan), 0.3, 0.5)
    assert c == a  # no reading: the nominal is assumed


def test_plans_are_asked_for_the_reading_but_never_above_the_nominal() -> None:
    from balancebot.controller.control.battery_watch import planning_voltage

    assert planning_voltage(9.9) == 9.9
    assert planning_voltage(12.6) == 11.1
