"""decode_plan: the one reader of plan objects (controller, viewer, demo report, bench client)."""

from __future__ import annotations

import numpy as np
import pytest

from balancebot.interface.plan import LapBlock, Plan, Waypoint
from balancebot.interface.plan_check import MalformedReply, decode_plan
from balancebot.interface.trajectory import from_rows
from balancebot.model.limits import default_limits


def straight(n: int = 11, dt: float = 0.02, v: float = 0.5):
    t = np.arange(n) * dt
    rows = np.column_stack([t, v * t, np.zeros(n), np.zeros(n), np.full(n, v), np.zeros(n)])
    return from_rows(rows, dt, default_limits())


def plan_object(**extra) -> dict:
    waypoints = (Waypoint(0.0, 0.0, "start"), Waypoint(0.1, 0.0, "goal"))
    plan = Plan("exact", "line", 0.1, 0.01, waypoints, extra=extra)
    return plan.to_json()


def test_a_plan_and_its_trajectory_decode_to_the_same_values():
    trajectory = straight()
    plan, decoded = decode_plan(plan_object(trajectory=trajectory.to_wire()))
    assert plan.waypoints == (Waypoint(0.0, 0.0, "start"), Waypoint(0.1, 0.0, "goal"))
    assert plan.planner == "exact" and plan.length_m == pytest.approx(0.1)
    np.testing.assert_allclose(decoded.rows(), trajectory.rows(), atol=1e-9)
    assert "trajectory" in plan.extra


def test_a_plan_without_a_trajectory_has_none():
    plan, trajectory = decode_plan(plan_object())
    assert trajectory is None and len(plan.waypoints) == 2


def test_keys_a_newer_service_adds_are_kept_not_refused():
    plan, _ = decode_plan(plan_object(frame="world", note={"a": 1}))
    assert plan.extra == {"frame": "world", "note": {"a": 1}}


def test_a_bad_trajectory_is_a_malformed_reply_naming_its_field():
    wire = straight().to_wire()
    wire["samples"][3][2] = "north"
    with pytest.raises(MalformedReply) as caught:
        decode_plan(plan_object(trajectory=wire))
    assert caught.value.problems[0].field.startswith("plan.trajectory.samples[3]")


def test_a_compact_plan_is_written_out():
    lap = [Waypoint(float(i), 0.0, "turn") for i in range(1, 4)]
    waypoints = (Waypoint(0.0, 0.0, "start"), *lap * 3000, Waypoint(0.0, 0.0, "goal"))
    block = LapBlock(waypoints=(1, 4), legs=(0, 0), count=2999)
    obj = Plan("exact", "loop", 1.0, 0.0, waypoints, lap_block=block).to_json()
    assert "repeat" in obj and len(obj["waypoints"]) == 5
    plan, _ = decode_plan(obj)
    assert plan.waypoints == waypoints


def test_a_plan_missing_its_waypoints_is_refused():
    obj = plan_object()
    del obj["waypoints"]
    with pytest.raises(MalformedReply):
        decode_plan(obj)
