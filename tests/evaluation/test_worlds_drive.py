"""Worlds that differ from the model, driven: a sagging battery, a heavier robot, events."""

from __future__ import annotations

import json
from functools import cache

import numpy as np
import pytest

from balancebot.cli.main import main
from balancebot.controller.mission.options import TaskOptions, task_robot
from balancebot.controller.sim.world import world_robot
from balancebot.evaluation.gates_task import plan_gates, plan_voltage, run_gates
from balancebot.evaluation.tasks import run_line
from balancebot.scenario.loader import load_scenario
from balancebot.scenario.world import load_world


@cache
def drive_world(world_name: str | None, scenario: str = "task4-gates-3laps"):
    world = None if world_name is None else load_world(world_name)
    options = TaskOptions(tracker="trajectory", robot=world_robot(task_robot(), world), world=world)
    sc = load_scenario(scenario)
    plan, margin = plan_gates(sc, battery_v=plan_voltage(options))
    return run_gates(options, sc, plan, margin), plan


@pytest.mark.parametrize("world", ["battery-9v9", "heavy-low-battery"])
def test_a_low_battery_finishes_task4_slower_instead_of_falling(world: str) -> None:
    """Issue 24: on main the nominal plan fell after 5.0 s at 9.9 V and 4.8 s on the heavy,
    weak robot at 10 V. Now the plan is timed for the voltage read and the cascade compensates."""
    low, plan = drive_world(world)
    nominal, _ = drive_world(None)
    assert low.ok, low.to_json()
    assert not low.fell and not low.contact and low.laps_completed == 3
    assert plan.extra["trajectory"]["limits"]["battery_v"] < 10.0
    assert nominal.duration_s < low.duration_s < 1.15 * nominal.duration_s
    assert low.battery["min_battery_v"] < plan.extra["trajectory"]["limits"]["battery_v"]


def test_a_robot_weaker_than_its_model_in_ways_it_cannot_see_slows_down_and_keeps_clear() -> None:
    """bench robust's seed 0 lost three worlds (a centre of mass 15-25 % higher, gearboxes
    1.3-2x as stiff, 10 ms latency, 9.9-10.6 V); tall-stiff-laggy is them in one. On main it
    touched a post (-4.0 cm) with every lap done. The effort watch sees the wheels' duty stay
    saturated and slows the trajectory: no contact, slower."""
    weak, _ = drive_world("tall-stiff-laggy")
    low, _ = drive_world("battery-9v9")
    assert weak.ok, weak.to_json()
    assert weak.min_clearance_m > 0.01
    assert weak.effort["min_effort_scale"] < 1.0 and weak.effort["effort_scale_changes"] >= 1
    assert weak.duration_s > low.duration_s


def test_the_hardest_shipped_course_at_9v9_keeps_clear_of_everything() -> None:
    result, _ = drive_world("battery-9v9", "cluttered-field")
    assert result.ok and result.min_clearance_m > 0.0


def test_the_drag_race_at_9v9_slows_its_cruise_instead_of_falling() -> None:
    world = load_world("battery-9v9")
    options = TaskOptions(
        tracker="pursuit", speed=1.35, robot=world_robot(task_robot(), world), world=world
    )
    result = run_line(options)
    assert result.completed and not result.fell
    assert result.distance_m == pytest.approx(11.0, abs=0.3)


def test_events_are_applied_and_recorded() -> None:
    result, _ = drive_world("pushes-and-changes")
    kinds = [e["kind"] for e in result.events]
    assert sorted(kinds) == ["gate_moves", "mocap_dropout", "obstacle", "push", "push"]
    by_kind = {e["kind"]: e for e in result.events}
    assert by_kind["obstacle"]["t"] == pytest.approx(10.0, abs=0.011)
    # No motion capture in this mission: the dropout is recorded as not applicable.
    assert by_kind["mocap_dropout"]["applied"] is False
    pushes = [e for e in result.events if e["kind"] == "push"]
    assert all(e["applied"] for e in pushes)
    assert pushes[0]["t"] == pytest.approx(3.0, abs=0.011)
    # The push is felt: the same run without events is the same until 3 s, then not.
    nominal, _ = drive_world(None)
    t, pushed = _pitch(result)
    _, calm = _pitch(nominal)
    n = min(len(pushed), len(calm))
    gap = np.abs(pushed[:n] - calm[:n])
    assert gap[t[:n] < 2.99].max() == 0.0
    assert gap[(t[:n] > 3.0) & (t[:n] < 3.3)].max() > 0.02
    assert not result.fell


def _pitch(result) -> tuple[np.ndarray, np.ndarray]:
    rig = result.drive.rig
    return np.asarray(rig.trace.t) - rig.started_at, rig.trace.array("truth")[:, 3]


def test_task_gates_world_option_reports_battery_and_events(capsys) -> None:
    status = main(["task", "gates", "--world", "battery-9v9", "--laps", "1", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert status == 0 and out["ok"]
    assert out["battery"]["plan_battery_v"] == pytest.approx(9.8475)
    assert out["events"] == []


def test_a_bad_world_file_is_a_usage_error_naming_the_field(tmp_path, capsys) -> None:
    bad = tmp_path / "w.yaml"
    bad.write_text("robot: {body_mass_scale: .nan}\nbattery: {initial_voltage: 20}\n")
    status = main(["task", "gates", "--world", str(bad), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert status == 2
    fields = {p["field"] for p in out["error"]["problems"]}
    assert fields == {"robot.body_mass_scale", "battery.initial_voltage"}
    assert main(["task", "square", "--world", "pushes-and-changes"]) == 2
    assert "square has no gates" in capsys.readouterr().err


def test_clearance_is_measured_against_the_world_as_it_was_at_each_moment() -> None:
    from dataclasses import replace

    from balancebot.evaluation.gates_task import clearance_in_changing_world
    from balancebot.scenario.model import CircleObstacle

    sc = load_scenario("task4-gates-3laps")
    t = np.array([0.0, 1.0, 2.0])
    xy = np.array([[0.0, 0.0], [-1.0, 1.0], [-1.0, 1.2]])
    rock = replace(sc, obstacles=(CircleObstacle((0.0, 0.0), 0.05),))
    # The rock appears where the robot was at t = 0, after it left: no contact.
    assert clearance_in_changing_world(t, xy, sc, [(0.5, rock)]) > 0.0
    # Had it been there from the start, it would have been hit.
    assert clearance_in_changing_world(t, xy, sc, [(0.0, rock)]) < 0.0


def test_a_mocap_dropout_hides_the_robot_from_the_simulated_capture_system() -> None:
    from balancebot.controller.sim.mocap import MocapFaults

    world = load_world("pushes-and-changes")
    faults = MocapFaults(dropout_every_s=0.0, outlier_probability=0.0)
    options = TaskOptions(tracker="trajectory", world=world, mocap=faults)
    sc = load_scenario("seed-gates-x10")
    plan, margin = plan_gates(sc)
    result = run_gates(options, sc, plan, margin)
    dropout = next(e for e in result.events if e["kind"] == "mocap_dropout")
    assert dropout["applied"] and dropout["t"] == pytest.approx(6.0, abs=0.011)
    stats = result.pose["mocap"]
    assert stats["dropped"] == pytest.approx(2.0 * faults.rate_hz, abs=2)  # the 2 s, no other
