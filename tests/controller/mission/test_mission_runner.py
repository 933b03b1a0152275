"""The mission state machine on the simulated rigs, with a fake clock: no Zenoh, no sleeping."""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from repo_paths import FAKE_RCPY

from balancebot.controller.control.cascade import ZERO_DUTY, ControllerState
from balancebot.controller.mission.options import nominal_odometry
from balancebot.controller.mission.report import MissionMetrics, telemetry_message
from balancebot.controller.mission.runner import (
    Deadman,
    MissionParams,
    MissionRunner,
    MissionState,
)
from balancebot.controller.sim.rig import SimRig
from balancebot.evaluation.tasks import TaskOptions, min_clearance
from balancebot.interface.plan import Waypoint
from balancebot.interface.plan_check import decode_plan
from balancebot.interface.telemetry import TELEMETRY_SCHEMA, encode_message
from balancebot.model.limits import MANUAL
from balancebot.scenario.model import Arena, GateSpec, Pose, RobotSpec, Scenario

GATE = GateSpec("g1", left=(0.6, 0.3), right=(0.6, -0.3), post_radius=0.02)
SCENARIO = Scenario(
    name="one-gate",
    arena=Arena(-1.5, 1.5, -1.5, 1.5),
    robot=RobotSpec(0.245),
    start=Pose(0.0, 0.0, 0.0),
    goal=Pose(0.0, 0.0),
    gates=(GATE,),
)


def lap_waypoints() -> list[Waypoint]:
    """Through g1 (along +x) and back round above it: one lap of SCENARIO."""
    return [
        Waypoint(0.4, 0.0, "enter", "g1"),
        Waypoint(0.8, 0.0, "exit", "g1"),
        Waypoint(1.0, 0.6, "turn"),
        Waypoint(0.0, 0.6, "turn"),
        Waypoint(0.0, 0.0, "turn"),
    ]


def two_laps() -> list[Waypoint]:
    return [
        Waypoint(0.0, 0.0, "start"),
        *lap_waypoints(),
        *lap_waypoints()[:-1],
        Waypoint(0.0, 0.0, "goal"),
    ]


def make_rig(plant: str = "kinematic") -> SimRig:
    options = TaskOptions(plant=plant)
    rig = SimRig(
        plant, robot=options.robot, odometry=nominal_odometry(options.robot, "gyro"), record=False
    )
    rig.start()
    return rig


def run_until(runner: MissionRunner, condition, limit_s: float, clock=None) -> None:
    """Step until ``condition()`` or ``limit_s`` of rig time; the wall clock is the rig's."""
    end = runner.rig.t + limit_s
    while not condition() and runner.rig.t < end:
        runner.step(runner.rig.t if clock is None else clock())
    assert condition(), f"not reached within {limit_s} s (state {runner.state})"


def test_the_plan_is_driven_to_done_counting_gates_and_laps():
    runner = MissionRunner(make_rig(), TaskOptions(plant="kinematic"))
    runner.step(0.0)
    assert runner.state == MissionState.WAITING_FOR_PLAN
    runner.set_plan(two_laps())
    run_until(runner, lambda: runner.finished, 120.0)
    assert runner.state == MissionState.DONE
    assert (runner.gates_passed, runner.laps) == (2, 2)
    assert runner.started_at <= runner.lap_times[0] < runner.lap_times[1] <= runner.finished_at
    assert math.dist(runner.rig.pose[:2], (0.0, 0.0)) < 0.05
    assert runner.reached == len(two_laps())


def test_a_gate_counts_when_its_exit_is_reached_not_before():
    runner = MissionRunner(make_rig(), TaskOptions(plant="kinematic"))
    runner.set_plan(two_laps())
    run_until(runner, lambda: runner.reached > 2, 30.0)  # start, enter, exit
    exit_x = two_laps()[2].x
    assert runner.gates_passed == 1
    assert runner.rig.pose[0] > exit_x - 0.05


def test_losing_the_service_holds_in_place_and_driving_resumes():
    runner = MissionRunner(make_rig(), TaskOptions(plant="kinematic"))
    runner.set_plan(two_laps())
    run_until(runner, lambda: runner.rig.truth.v > 0.4, 30.0)
    runner.service(False)
    assert runner.state == MissionState.HOLDING
    assert "lost" in runner.message
    held = runner.rig.pose
    for _ in range(300):
        runner.step(runner.rig.t)
        assert math.dist(runner.rig.pose[:2], held[:2]) < 0.25  # braking from 0.4 m/s at 1 m/s²
    assert abs(runner.rig.truth.v) < 0.02
    # It holds where it came to rest, past the point it was told at: no driving back to it.
    stopped = runner.rig.pose
    for _ in range(100):
        runner.step(runner.rig.t)
    assert (
        math.dist(stopped[:2], held[:2]) > 0.05
        and math.dist(runner.rig.pose[:2], stopped[:2]) < 0.005
    )
    gates = runner.gates_passed
    runner.service(True)
    assert runner.state == MissionState.DRIVING
    run_until(runner, lambda: runner.finished, 120.0)
    assert runner.state == MissionState.DONE
    assert gates <= 1 and (runner.gates_passed, runner.laps) == (2, 2)


def test_a_plan_that_arrives_while_the_service_is_lost_waits_in_place():
    runner = MissionRunner(make_rig(), TaskOptions(plant="kinematic"))
    runner.service(False)
    runner.set_plan(two_laps())
    for _ in range(100):
        runner.step(runner.rig.t)
    assert runner.state == MissionState.HOLDING
    assert math.dist(runner.rig.pose[:2], (0.0, 0.0)) < 0.01


def _operator_turns(runner: MissionRunner, seconds: float) -> None:
    """Set-points at 10 Hz, turning on the spot, for ``seconds``; the wall clock is the rig's."""
    for _ in range(round(10 * seconds)):
        runner.command(0.0, 1.0, runner.rig.t)
        for _ in range(10):
            runner.step(runner.rig.t)


def test_cmd_vel_takes_over_and_the_plan_resumes_only_when_told():
    runner = MissionRunner(make_rig(), TaskOptions(plant="kinematic"))
    runner.set_plan(two_laps())
    run_until(runner, lambda: runner.state == MissionState.DRIVING, 1.0)
    assert runner.progress()["control"] == "plan"
    runner.resume()  # not released: ignored, and not remembered for later
    _operator_turns(runner, 2.0)
    assert runner.state == MissionState.MANUAL and runner.progress()["control"] == "operator"
    assert runner.rig.truth.omega == pytest.approx(1.0, abs=0.05)
    reached = runner.reached
    # No zero command: the deadman ends the take-over and the robot stops - and stays stopped
    # (issue 23: it drove the plan on 1.5 s later by itself) until it is told to resume.
    run_until(runner, lambda: runner.state == MissionState.RELEASED, 1.0)
    assert runner.progress()["control"] == "hold" and "until resumed" in runner.message
    released, held_at = runner.rig.t, runner.rig.pose[:2]
    for _ in range(round(10.0 / runner.rig.dt)):
        runner.step(runner.rig.t)
        assert runner.state == MissionState.RELEASED
    assert math.dist(runner.rig.pose[:2], held_at) < 0.05
    runner.resume()
    run_until(runner, lambda: runner.state == MissionState.DRIVING, 5.0)
    assert runner.rig.t - released >= 10.0 and "resumed" in runner.message
    assert runner._hold.held >= runner.params.release_hold_s
    assert runner.reached == reached  # nothing was skipped while the operator drove
    run_until(runner, lambda: runner.state == MissionState.DONE, 120.0)
    assert runner.laps == 2 and runner.reached == len(two_laps())


def test_a_plan_that_arrives_during_a_take_over_is_driven_after_it():
    runner = MissionRunner(make_rig(), TaskOptions(plant="kinematic"))
    _operator_turns(runner, 0.5)
    runner.set_plan(two_laps())
    assert runner.state == MissionState.MANUAL
    run_until(runner, lambda: runner.state == MissionState.RELEASED, 5.0)
    runner.resume()
    run_until(runner, lambda: runner.state == MissionState.DRIVING, 5.0)
    assert runner.started_at is not None


def test_manual_mode_stays_manual_when_the_set_points_stop():
    runner = MissionRunner(make_rig(), manual=True)
    _operator_turns(runner, 1.0)
    run_until(runner, lambda: abs(runner.rig.truth.omega) < 1e-3, 3.0)
    assert runner.state == MissionState.MANUAL and runner.progress()["control"] == "operator"


def test_manual_set_points_are_clamped_and_non_finite_ones_ignored():
    runner = MissionRunner(make_rig(), manual=True)
    runner.command(5.0, -9.0, 0.0)
    assert runner.deadman.setpoint(0.0) == (MANUAL.linear, -MANUAL.angular)
    runner.command(math.nan, 0.0, 0.1)
    assert runner.deadman.setpoint(0.1) == (MANUAL.linear, -MANUAL.angular)


@given(
    st.lists(st.tuples(st.floats(0.0, 10.0), st.floats(-1.0, 1.0)), min_size=1, max_size=20),
    st.floats(0.0, 12.0),
    st.floats(0.05, 2.0),
)
def test_the_deadman_gives_the_last_set_point_only_within_its_timeout(commands, now, timeout):
    deadman = Deadman(timeout)
    commands = sorted(commands)
    for t, linear in commands:
        deadman.command(linear, -linear, t)
    last_t, last = commands[-1]
    expected = (last, -last) if now - last_t <= timeout else (0.0, 0.0)
    assert deadman.setpoint(now) == expected


def test_estop_disarms_at_once_and_is_final():
    runner = MissionRunner(make_rig("dynamic"), TaskOptions(plant="dynamic"))
    runner.set_plan(two_laps())
    run_until(runner, lambda: runner.rig.controller.v > 0.3, 20.0)
    assert runner.rig.controller.duty != ZERO_DUTY
    runner.estop("test")
    assert runner.state == MissionState.ESTOPPED and runner.finished
    assert runner.rig.controller.state == ControllerState.DISARMED
    assert not runner.rig.plant.armed
    runner.step(runner.rig.t)
    assert runner.rig.controller.duty == ZERO_DUTY
    runner.command(0.5, 0.0, runner.rig.t)
    runner.service(False)
    assert runner.state == MissionState.ESTOPPED


def test_a_fall_is_final():
    runner = MissionRunner(make_rig("dynamic"), TaskOptions(plant="dynamic"), manual=True)
    runner.rig.plant.push(dpitch_rate=20.0)
    run_until(runner, lambda: runner.finished, 3.0)
    assert runner.state == MissionState.FALLEN
    runner.command(0.2, 0.0, runner.rig.t)
    assert runner.state == MissionState.FALLEN


def test_a_plan_needs_a_start_and_a_waypoint_and_is_set_once():
    runner = MissionRunner(make_rig())
    runner.set_plan([Waypoint(0.0, 0.0, "start")])
    assert runner.waypoints == []
    plan = {
        "planner": "exact",
        "scenario": "two-laps",
        "length_m": 1.0,
        "planning_time_s": 0.0,
        "waypoints": [w.to_json() for w in two_laps()],
        "legs": [],
    }
    runner.set_plan(list(decode_plan(plan)[0].waypoints))
    runner.set_plan([Waypoint(0.0, 0.0, "start"), Waypoint(1.0, 1.0, "goal")])
    assert runner.waypoints == two_laps()


@pytest.mark.parametrize("plant", ["kinematic", "dynamic"])
def test_telemetry_has_the_contract_fields(plant):
    runner = MissionRunner(make_rig(plant), TaskOptions(plant=plant), manual=True)
    runner.step(0.0)
    message = json.loads(encode_message(telemetry_message(runner.rig, runner)))
    assert set(TELEMETRY_SCHEMA["required"]) <= set(message)
    assert message["version"] == 1 and message["state"] == "manual"
    assert set(message["pose_odom"]) == set(message["pose_true"]) == {"x", "y", "theta"}
    for key in ("t", "pitch", "v", "omega"):
        assert isinstance(message[key], float)
    duty_type = type(None) if plant == "kinematic" else float
    assert isinstance(message["duty_left"], duty_type)


class _PathRig:
    """Moves along a given true path with a fixed odometry offset."""

    def __init__(self, offset: float):
        self.t, self.offset, self.pitch = 0.0, offset, 0.0
        self.truth = None
        self.pose = (0.0, 0.0, 0.0)

        class _Controller:
            pitch = 0.0

        self.controller = _Controller()

    def move(self, x: float, y: float, pitch: float) -> None:
        from balancebot.controller.sim.dynamic_plant import TruthState

        self.t += 0.01
        self.truth = TruthState(self.t, x, y, 0.0, pitch, 0.0, 0.0, 0.0, False)
        self.pose = (x + self.offset, y, 0.0)


def test_metrics_measure_the_true_path():
    rig = _PathRig(offset=0.03)
    metrics = MissionMetrics(SCENARIO, batch=7)
    xs = np.linspace(0.0, 1.0, 201)
    for x in xs:
        rig.move(float(x), 0.0, pitch=0.1 * math.sin(6.0 * x))
        metrics.add(rig)
    summary = metrics.summary()
    assert summary["driven_length_m"] == pytest.approx(1.0)
    assert summary["odometry_drift_m"] == pytest.approx(0.03)
    assert summary["max_abs_pitch"] == pytest.approx(0.1 * max(abs(np.sin(6.0 * xs))))
    expected = min_clearance(np.column_stack([xs, np.zeros_like(xs)]), SCENARIO)
    assert summary["min_clearance_m"] == pytest.approx(expected)
    assert summary["laps_completed"] == 1


@pytest.fixture
def rcpy(monkeypatch: pytest.MonkeyPatch):
    for name in [n for n in sys.modules if n == "rcpy" or n.startswith("rcpy.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.syspath_prepend(str(FAKE_RCPY))
    import rcpy

    yield rcpy
    for name in [n for n in sys.modules if n == "rcpy" or n.startswith("rcpy.")]:
        del sys.modules[name]


def test_the_robot_rig_drives_only_once_armed_and_calibrated(rcpy):
    from rcpy._board import ImuSample

    from balancebot.controller.robot.plant import RobotPlant
    from balancebot.controller.robot.rig import RobotRig

    lean = {"pitch": 1.2}  # lying on its side: the first half of the arming gesture
    rcpy._board.BOARD.imu_script = lambda t: ImuSample(tb=(math.pi + lean["pitch"], 0.0, 0.0))
    options = TaskOptions()
    rig = RobotRig(RobotPlant(), nominal_odometry(options.robot, "gyro"))
    rig.start()
    runner = MissionRunner(rig, options, MissionParams())
    runner.set_plan(two_laps())
    for _ in range(60):
        runner.step(rig.t)
    assert rig.truth is None and not rig.armed
    assert runner.state == MissionState.WAITING_FOR_PLAN
    lean["pitch"] = 0.0  # held upright: arms after 0.4 s, then calibrates for 1 s
    run_until(runner, lambda: rig.armed, 1.0)
    assert not rig.ready and runner.state == MissionState.WAITING_FOR_PLAN
    assert rig.controller.state == ControllerState.CALIBRATING
    run_until(runner, lambda: runner.state == MissionState.DRIVING, 2.0)
    assert rig.ready and runner.started_at == pytest.approx(rig.t, abs=2 * rig.dt)
    lean["pitch"] = 1.2  # tipped over while driving: the plant frees the motors
    run_until(runner, lambda: runner.finished, 0.1)
    assert runner.state == MissionState.FALLEN and not rig.armed


def test_manual_set_points_wait_until_the_robot_balances(rcpy):
    from rcpy._board import ImuSample

    from balancebot.controller.robot.plant import RobotPlant
    from balancebot.controller.robot.rig import RobotRig

    rcpy._board.BOARD.imu_script = lambda t: ImuSample(tb=(math.pi, 0.0, 0.0))
    rig = RobotRig(RobotPlant(), nominal_odometry(TaskOptions().robot, "gyro"))
    rig.start()
    runner = MissionRunner(rig, manual=True)
    for _ in range(50):
        runner.command(0.5, 1.0, rig.t)
        assert runner.step(rig.t) == (0.0, 0.0)
    assert runner.state == MissionState.MANUAL and not rig.ready


def test_the_robot_rig_steers_by_its_estimator_restarted_on_arming(rcpy):
    from rcpy._board import ImuSample

    from balancebot.controller.mission.fused_pose import FusedPose
    from balancebot.controller.mission.pose_score import odometry_pose
    from balancebot.controller.robot.plant import RobotPlant
    from balancebot.controller.robot.rig import RobotRig
    from balancebot.interface.mocap import MocapSample

    lean = {"pitch": 1.2}  # the arming gesture: lying on its side, then held upright
    rcpy._board.BOARD.imu_script = lambda t: ImuSample(tb=(math.pi + lean["pitch"], 0.0, 0.0))
    start = (1.0, 2.0, 0.5)
    odometry = nominal_odometry(TaskOptions().robot, "gyro")
    rig = RobotRig(RobotPlant(), odometry, start_pose=start, estimator=FusedPose())
    rig.start()
    rig.estimator.add(MocapSample(rig.t, 1.4, 2.0, 0.5))  # before arming: forgotten on arming
    for _ in range(60):
        rig.step(0.0, 0.0)
    lean["pitch"] = 0.0
    for _ in range(100):
        rig.step(0.0, 0.0)
    assert rig.armed
    assert rig.pose == pytest.approx(start, abs=1e-6)
    assert rig.estimator.source == "odometry"
    for _ in range(40):  # the capture system sees it 3 mm further along x
        rig.step(0.0, 0.0)
        rig.estimator.add(MocapSample(rig.t, 1.003, 2.0, 0.5))
    assert rig.pose[0] == pytest.approx(1.003, abs=5e-4)
    assert odometry_pose(rig) == pytest.approx(start, abs=1e-6)
    assert rig.estimator.source == "fused"
