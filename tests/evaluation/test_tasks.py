"""The report's tasks in short variants, their scoring helpers, UMBmark on a plant, the CLI."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from balancebot.cli.main import main
from balancebot.controller.mission.options import task_robot
from balancebot.evaluation.gates_task import (
    PLAN_MARGIN,
    GatesResult,
    laps_completed,
    plan_gates,
    run_gates,
    true_path_score,
)
from balancebot.evaluation.tasks import (
    TaskOptions,
    min_clearance,
    run_line,
    run_square,
    run_umbmark,
)
from balancebot.scenario.model import (
    Arena,
    CircleObstacle,
    GateSpec,
    PolygonObstacle,
    Pose,
    RobotSpec,
    Scenario,
)

ONE_GATE = Scenario(
    name="one-gate",
    arena=Arena(-2.0, 2.0, -2.0, 2.0),
    robot=RobotSpec(0.2),
    start=Pose(-1.0, 0.0),
    goal=Pose(-1.0, 0.0),
    # Driving along +x the left post is at +y.
    gates=(GateSpec("g", left=(0.0, 0.5), right=(0.0, -0.5), post_radius=0.05),),
    obstacles=(
        CircleObstacle((1.0, 1.0), 0.2),
        PolygonObstacle(((1.5, -1.5), (1.8, -1.5), (1.8, -1.0))),
    ),
)


def test_laps_count_crossings_between_the_posts_in_the_gate_direction():
    through = np.array([[-1.0, 0.0], [1.0, 0.0]])
    assert laps_completed(through, ONE_GATE) == 1
    assert laps_completed(through[::-1], ONE_GATE) == 0
    outside = np.array([[-1.0, 0.8], [1.0, 0.8]])
    assert laps_completed(outside, ONE_GATE) == 0
    loop = np.array([[-1.0, 0.0], [1.0, 0.0], [1.0, 1.2], [-1.0, 1.2], [-1.0, 0.1], [1.0, 0.1]])
    assert laps_completed(loop, ONE_GATE) == 2


def test_a_wrong_way_pass_fails_the_gates_task_whether_or_not_the_gate_was_open():
    # Through the gate, then straight back through it (open: it was passed), then round.
    back = np.array([[-1.0, 0.0], [1.0, 0.0], [-1.0, 0.1], [-1.0, 1.2], [1.0, 1.2]])
    assert true_path_score(back, ONE_GATE) == (1, 1)
    result = GatesResult(
        scenario="one-gate",
        planner="astar",
        objective="time",
        tracker="trajectory",
        laps_requested=1,
        laps_completed=1,
        fell=False,
        min_clearance_m=0.05,
        duration_s=10.0,
        planned_time_s=10.0,
        realtime_factor=10.0,
        plan_length_m=2.0,
        plan_margin_m=0.05,
        drive=None,
        guard={"wrong_way": 0},
    )
    assert result.ok
    true_path = replace(result, true_wrong_way=1)
    assert not true_path.ok and true_path.to_json()["wrong_way"] == 1
    assert true_path.to_json()["ok"] is False
    assert not replace(result, guard={"wrong_way": 2}).ok


def test_clearance_is_from_the_footprint_to_posts_and_obstacles():
    r = ONE_GATE.robot.radius
    # 0.3 m from the left post's centre: 0.3 - 0.05 - r.
    assert min_clearance(np.array([[0.0, 0.2]]), ONE_GATE) == pytest.approx(0.25 - r)
    assert min_clearance(np.array([[1.0, 0.5]]), ONE_GATE) == pytest.approx(0.3 - r)
    # Below the polygon's bottom edge y = -1.5.
    assert min_clearance(np.array([[1.6, -1.8]]), ONE_GATE) == pytest.approx(0.3 - r)
    assert min_clearance(np.array([[0.0, 0.45]]), ONE_GATE) < 0.0


@pytest.mark.parametrize("plant", ["dynamic", "kinematic"])
def test_square_lap_with_gyro_heading(plant):
    result = run_square(TaskOptions(plant=plant, heading="gyro"), laps=1)
    assert result.laps == 1
    assert not result.fell
    assert abs(result.mean_diff[2]) < 0.02
    assert math.hypot(*result.final_error[:2]) < 0.05
    obj = result.to_json()
    assert set(obj) >= {
        "ok",
        "task",
        "laps",
        "fell",
        "duration_s",
        "realtime_factor",
        "mean_diff",
        "final_error",
    }
    assert set(obj["mean_diff"]) == {"x", "y", "theta"}


@pytest.mark.parametrize("heading", ["gyro", "gyrodometry"])
def test_turn_slip_spoils_encoder_heading_and_the_gyro_fixes_it(heading):
    encoders = run_square(TaskOptions(plant="kinematic", heading="encoders"), laps=1)
    aided = run_square(TaskOptions(plant="kinematic", heading=heading), laps=1)
    assert abs(encoders.final_error[2]) > 3 * abs(aided.final_error[2])
    assert abs(encoders.final_error[2]) > 0.02


def test_umbmark_on_the_plant_recovers_the_injected_errors():
    robot = task_robot(diameter_mismatch=0.006, turn_slip=0.01)
    history = run_umbmark(TaskOptions(plant="kinematic", robot=robot), passes=2)
    params = history[-1].params
    assert params.wheel_diameter_right / params.wheel_diameter_left == pytest.approx(
        1.006, abs=5e-4
    )
    # Over-reading turns by 1 % looks to odometry like a base 1 % too short.
    assert params.wheel_base / robot.body.wheel_base == pytest.approx(1.01, abs=2e-3)
    # RTR stops within 3 cm of each corner, so the runs themselves differ by centimetres.
    assert history[-1].e_max_syst < history[0].e_max_syst / 5


def test_short_line_is_straight_and_stops_at_the_end():
    result = run_line(TaskOptions(tracker="pursuit", speed=1.0, heading="gyro"), length=3.0)
    assert result.completed and not result.fell
    assert result.lateral_error_m < 0.05
    assert result.distance_m == pytest.approx(3.0, abs=0.3)
    assert result.duration_s < 3.0 / 1.0 + 2.0


def test_odometry_does_not_take_the_lean_for_motion():
    # Speeding up to 1 m/s and braking the body leans by a quarter radian: the encoders, which
    # count the wheels against the body, read r x pitch less than was rolled (11 mm here) until
    # the odometry adds the lean back (odometry.py). What is left is the 0.5 % wheel mismatch.
    result = run_line(TaskOptions(tracker="pursuit", speed=1.0), length=1.5)
    trace = result.drive.rig.trace
    assert np.max(np.abs(trace.array("truth")[:, 3])) > 0.2
    error = np.hypot(*(trace.array("truth")[:, :2] - trace.array("odometry")[:, :2]).T)
    assert np.max(error) < 0.004


def test_one_lap_of_the_gates_without_contact():
    from balancebot.scenario.loader import load_scenario

    scenario = replace(load_scenario("task4-gates-3laps"), laps=1)
    plan, margin = plan_gates(scenario, "exact")
    assert margin == PLAN_MARGIN
    result = run_gates(TaskOptions(plant="dynamic", heading="gyro"), scenario, plan, margin)
    assert result.laps_completed == 1
    assert not result.fell
    assert result.min_clearance_m > 0.0
    obj = result.to_json()
    assert set(obj) >= {
        "ok",
        "task",
        "scenario",
        "planner",
        "laps_completed",
        "fell",
        "min_clearance_m",
        "duration_s",
        "realtime_factor",
    }


def test_a_lap_of_tight_gates_without_contact():
    # 7.5 mm a side: the plan slows where the room is small, the tracker steers its error out
    # at low speed too, and the odometry no longer takes the lean for motion. It touched by
    # 9 cm (the monitor cut the speed under the tracker, which cut the bends into the posts).
    from balancebot.scenario.loader import load_scenario

    scenario = replace(load_scenario("tight-gates"), laps=1)
    plan, margin = plan_gates(scenario)
    result = run_gates(TaskOptions(tracker="trajectory"), scenario, plan, margin)
    assert result.laps_completed == 1 and not result.fell
    assert result.min_clearance_m > 0.0
    assert result.ok
    assert result.duration_s <= 1.05 * result.planned_time_s


def cli_json(capsys, argv) -> dict:
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_task_cli_square_and_line(capsys, tmp_path):
    obj = cli_json(
        capsys,
        [
            "task",
            "square",
            "--laps",
            "1",
            "--plant",
            "kinematic",
            "--json",
            "--plot-dir",
            str(tmp_path),
        ],
    )
    assert obj["task"] == "square" and obj["laps"] == 1
    assert (tmp_path / "square.png").stat().st_size > 0
    obj = cli_json(capsys, ["task", "line", "--length", "2", "--json"])
    assert obj["task"] == "line" and obj["ok"] is True


def test_task_cli_rejects_bad_numbers(capsys):
    assert main(["task", "square", "--laps", "0", "--json"]) == 2
    obj = json.loads(capsys.readouterr().out)
    assert obj["ok"] is False and obj["error"]["field"] == "--laps"  # refused at parse time
