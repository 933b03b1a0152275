"""The controller asks for a plan at the voltage it reads (``options.battery_v``)."""

from __future__ import annotations

import math

from balancebot.controller.node.process import battery_reading, with_battery
from balancebot.interface.plan_request import build_request, decode_request


def test_the_request_carries_the_reading_capped_at_the_nominal() -> None:
    request = build_request("task4-gates-3laps", objective="time")
    asked = with_battery(request, 9.85)
    assert asked["options"]["battery_v"] == 9.85
    assert decode_request(_bytes(asked)).battery_v == 9.85  # the service reads it
    assert with_battery(request, 12.6)["options"]["battery_v"] == 11.1
    assert "battery_v" not in with_battery(request, math.nan)["options"]  # no reading
    assert "battery_v" not in with_battery(request, 3.0)["options"]  # out of the wire's range
    kept = with_battery(asked, 10.5)
    assert kept["options"]["battery_v"] == 9.85
    assert with_battery(None, 10.0) is None


def test_the_simulated_rig_reads_its_battery_model() -> None:
    from types import SimpleNamespace

    from balancebot.controller.sim.dynamic_plant import DynamicPlant
    from balancebot.model.params import BatteryParams, default_robot

    robot = default_robot()
    low = DynamicPlant(robot.__class__(**{**robot.__dict__, "battery": BatteryParams(9.9)}))
    assert battery_reading(SimpleNamespace(plant=low)) < 9.9
    assert battery_reading(SimpleNamespace(plant=DynamicPlant())) == 11.1
    assert math.isnan(battery_reading(SimpleNamespace(plant=SimpleNamespace(battery_v=math.nan))))


def _bytes(obj: dict) -> bytes:
    import json

    return json.dumps(obj).encode()
