"""The runner on a timed plan across holds and re-arms: every command bounded by the drive
limits and slewed, and the gates counted where the robot passes them, never on a resume.

The rig is an exact unicycle (no cascade, no noise) whose pose a test may move, as an
operator or a push would: what is checked is what the runner hands the cascade."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from balancebot.controller.mission.command_bound import plan_rates
from balancebot.controller.mission.guard import MissionGuard
from balancebot.controller.mission.options import TaskOptions
from balancebot.controller.mission.pose_score import PoseScore
from balancebot.controller.mission.runner import MissionRunner, MissionState
from balancebot.controller.node.process import NodeSetup, summary
from balancebot.controller.node.timing import LoopTiming
from balancebot.controller.robot.metrics import RobotMetrics
from balancebot.interface.plan import Waypoint
from balancebot.model.limits import default_limits
from balancebot.planner_service.trajectory.timing import time_path
from balancebot.scenario.model import Arena, GateSpec, Pose, RobotSpec, Scenario

LIMITS = default_limits()
DT = 0.01
RADIUS = 0.6
GATES = {"g1": (1.0 + RADIUS, RADIUS), "g2": (1.0, 2.0 * RADIUS)}
"""Passed in this order each lap (counter-clockwise from (1, 0))."""


class UnicycleRig:
    """Drives exactly the commanded ``(v, omega)``; ``ready`` and ``pose`` may be set."""

    kind = "kinematic"

    def __init__(self, pose=(0.0, 0.0, 0.0)) -> None:
        self.truth = SimpleNamespace(v=0.0)
        self.pose = tuple(pose)
        self.t = 0.0
        self.dt = DT
        self.fallen = False
        self.ready = True
        self.commands: list[tuple[float, float]] = []

    def step(self, v: float, omega: float, pitch_offset: float = 0.0) -> None:
        self.commands.append((v, omega))
        self.truth.v = v
        x, y, theta = self.pose
        self.pose = (x + v * math.cos(theta) * DT, y + v * math.sin(theta) * DT, theta + omega * DT)
        self.t += DT


def laps_path(laps: int) -> np.ndarray:
    """A lead-in along +x to (1, 0), then ``laps`` counter-clockwise circles, then on to the
    goal a quarter turn further."""
    a = np.linspace(0.0, 2.0 * math.pi * (laps + 0.25), 200 * laps + 50)
    arc = np.column_stack([1.0 + RADIUS * np.sin(a), RADIUS * (1.0 - np.cos(a))])
    lead = np.column_stack([np.linspace(0.0, 1.0, 50, endpoint=False), np.zeros(50)])
    return np.vstack([lead, arc])


def timed_plan(laps: int) -> tuple[list[Waypoint], np.ndarray]:
    rows = time_path(laps_path(laps), LIMITS, start_heading=0.0).rows()
    waypoints = [Waypoint(0.0, 0.0, "start", None)]
    for _ in range(laps):
        waypoints += [Waypoint(*GATES[g], "cross", g) for g in ("g1", "g2")]
    waypoints.append(Waypoint(float(rows[-1, 1]), float(rows[-1, 2]), "goal", None))
    return waypoints, rows


def runner_on(laps: int) -> tuple[MissionRunner, UnicycleRig]:
    rig = UnicycleRig()
    runner = MissionRunner(rig, TaskOptions(tracker="trajectory"))
    runner.set_plan(*timed_plan(laps))
    return runner, rig


def run(runner: MissionRunner, rig: UnicycleRig, until, limit_s: float, passes=None) -> None:
    """Step until ``until()`` or ``limit_s`` more seconds; ``passes`` collects the pose at each
    new gate count."""
    end = rig.t + limit_s
    while not until() and rig.t < end:
        before = runner.gates_passed
        runner.step(rig.t)
        if passes is not None and runner.gates_passed != before:
            passes.append((runner.gates_passed, rig.pose))
    assert until(), f"not reached within {limit_s} s"


def assert_bounded(commands) -> None:
    """Within the drive limits, and no reference changing faster than the slew rates."""
    rates = plan_rates(LIMITS)
    cmd = np.asarray([(0.0, 0.0), *commands])
    half = 0.5 * LIMITS.wheel_base_m
    rim = np.abs(cmd[:, 0]) + np.abs(cmd[:, 1]) * half
    assert rim.max() <= LIMITS.wheel_speed_mps + 1e-9
    assert np.abs(cmd[:, 1]).max() <= LIMITS.yaw_rate_rps + 1e-9
    steps = np.abs(np.diff(cmd, axis=0)) / DT
    assert steps[:, 0].max() <= rates.linear + 1e-6
    assert steps[:, 1].max() <= rates.angular + 1e-6


def test_a_resume_half_a_metre_off_the_path_ramps_up_from_rest():
    """Held mid-lap, then pushed 0.5 m off the path facing it (a take-over, a push): the
    resumed tracker is asked 1 m/s at once (k_x e_x); the cascade must get a ramp."""
    runner, rig = runner_on(laps=1)
    run(runner, rig, lambda: rig.t > 3.0, 5.0)
    runner.service(False)
    run(runner, rig, lambda: runner.state == MissionState.HOLDING and rig.t > 5.0, 3.0)
    x, y, theta = rig.pose
    rig.pose = (x - 0.5 * math.sin(theta), y + 0.5 * math.cos(theta), theta - math.pi / 2)
    resumed = len(rig.commands)
    runner.service(True)
    run(runner, rig, lambda: len(rig.commands) >= resumed + 300, 5.0)
    held_v, first_v = rig.commands[resumed - 1][0], rig.commands[resumed][0]
    assert abs(held_v) < 0.1  # it stood still (main stepped 0.065 m/s in one period)
    assert abs(first_v - held_v) <= plan_rates(LIMITS).linear * DT + 1e-9
    assert_bounded(rig.commands)


def test_a_trajectory_beyond_the_limits_is_still_driven_within_them():
    """Whatever the tracker asks (here a trajectory timed for a robot three times as fast,
    handed to the runner directly), the cascade gets commands within the drive limits."""
    waypoints, rows = timed_plan(laps=1)
    fast = rows.copy()
    fast[:, 0] /= 3.0
    fast[:, 4:6] *= 3.0
    rig = UnicycleRig()
    runner = MissionRunner(rig, TaskOptions(tracker="trajectory"))
    runner.set_plan(waypoints, fast)
    run(runner, rig, lambda: rig.t > 6.0, 7.0)
    assert np.abs(fast[:, 4]).max() > 3.0
    assert_bounded(rig.commands)


def test_a_hold_at_one_and_a_quarter_laps_counts_no_gate_on_resuming():
    """Held after lap 1 and a quarter, resumed: no gate is counted while the robot stands or
    before it gets to one, and each count comes as it passes that gate."""
    runner, rig = runner_on(laps=3)
    passes = []
    run(runner, rig, lambda: runner.gates_passed == 3, 30.0, passes)
    assert runner.laps == 1
    runner.service(False)
    run(runner, rig, lambda: runner.state == MissionState.HOLDING, 1.0)
    held_until = rig.t + 1.5
    run(runner, rig, lambda: rig.t >= held_until, 2.0)
    assert (runner.gates_passed, runner.laps) == (3, 1)
    runner.service(True)
    runner.step(rig.t)
    assert (runner.gates_passed, runner.laps) == (3, 1)  # main counted 5 gates and 2 laps here
    run(runner, rig, lambda: runner.state == MissionState.DONE, 60.0, passes)
    assert (runner.gates_passed, runner.laps) == (6, 3)
    order = ["g1", "g2"] * 3
    for count, pose in passes:
        gate = GATES[order[count - 1]]
        assert math.dist(pose[:2], gate) < 0.1, (count, pose)


def test_a_re_arm_mid_mission_starts_the_plan_over_from_the_start_pose():
    """On the robot a pause and re-arm restarts the odometry at the start pose: the runner's
    old tracker would steer from there toward its mid-lap reference; it starts over."""
    runner, rig = runner_on(laps=2)
    run(runner, rig, lambda: runner.gates_passed == 2, 30.0)
    rig.ready = False  # paused: the robot is carried back to the start
    runner.step(rig.t)
    rig.pose, rig.ready = (0.0, 0.0, 0.0), True
    rig.commands.clear()
    runner.step(rig.t)
    assert runner.state == MissionState.DRIVING
    assert (runner.gates_passed, runner.laps, runner.reached) == (0, 0, 1)
    assert "starts over" in runner.message
    run(runner, rig, lambda: runner.state == MissionState.DONE, 60.0)
    assert (runner.gates_passed, runner.laps) == (4, 2)
    assert_bounded(rig.commands)


def test_a_re_arm_during_a_take_over_holds_at_the_start_until_resumed():
    """Re-armed while the operator had it: the plan starts over, but only once told to resume
    (a take-over ends in a hold until then, re-armed or not)."""
    runner, rig = runner_on(laps=1)
    run(runner, rig, lambda: rig.t > 2.0, 3.0)
    runner.command(0.2, 0.0, rig.t)
    runner.step(rig.t)
    rig.ready = False
    runner.step(rig.t)
    rig.pose, rig.ready = (0.0, 0.0, 0.0), True
    held_from = len(rig.commands)
    run(runner, rig, lambda: rig.t > 6.0, 5.0)
    assert runner.state == MissionState.RELEASED and runner.gates_passed == 0
    assert math.dist(rig.pose[:2], (0.0, 0.0)) < 0.02  # held where it was re-armed
    assert max(abs(v) for v, _ in rig.commands[held_from:]) < 0.05
    runner.resume()
    run(runner, rig, lambda: runner.state == MissionState.DONE, 30.0)
    assert (runner.gates_passed, runner.laps) == (2, 1)
    assert_bounded(rig.commands[held_from:])  # from rest: the re-arm zeroed the references


# ----- success is what the robot observes --------------------------------------------------


class BlockedRig(UnicycleRig):
    """Stops dead 5 cm short of ``goal`` once ``after`` s have passed (a chair leg there at
    the end): the trajectory's time runs out."""

    realtime_factor = 1.0

    def __init__(self, goal, after: float) -> None:
        super().__init__()
        self.goal, self.after = goal, after

    def step(self, v: float, omega: float, pitch_offset: float = 0.0) -> None:
        if self.t > self.after and math.dist(self.pose[:2], self.goal) < 0.05:
            v = 0.0
        super().step(v, omega, pitch_offset)


def robot_summary(scenario: Scenario, runner: MissionRunner, rig) -> dict:
    """The summary ``balancebot control --plant robot`` prints for this run."""
    setup = NodeSetup("robot", 1.0, None, False, (), "test", 1.0, None)
    loop = SimpleNamespace(
        runner=runner,
        rig=rig,
        plan={"planner": "test", "length_m": 1.0},
        metrics=RobotMetrics(runner),
        interrupted=False,
        timed_out=False,
        pose_score=PoseScore(),
        mocap_stats={},
        published=0,
        timing=LoopTiming(DT, 1.0),
        replanner=None,
    )
    return summary(setup, scenario, loop, 1.0, "trajectory")


def scenario_with(gates=()) -> Scenario:
    return Scenario(
        name="laps",
        arena=Arena(-1.0, 3.0, -1.0, 3.0),
        robot=RobotSpec(0.245),
        start=Pose(0.0, 0.0),
        goal=Pose(1.6, 0.6),
        gates=tuple(gates),
    )


def test_a_trajectory_run_out_short_of_its_goal_is_a_failed_mission():
    waypoints, rows = timed_plan(laps=1)
    rig = BlockedRig(goal=tuple(rows[-1, 1:3]), after=rows[-1, 0] - 2.0)
    scenario = scenario_with()
    runner = MissionRunner(rig, TaskOptions(tracker="trajectory"), guard=MissionGuard(scenario))
    runner.set_plan(waypoints, rows)
    run(runner, rig, lambda: runner.finished, 40.0)
    assert runner.state == MissionState.DONE
    assert math.dist(rig.pose[:2], rows[-1, 1:3]) > 0.03
    result = robot_summary(scenario, runner, rig)
    assert result["laps_by_plan"] == 1  # the plan's progress says all is done
    assert result["ok"] is False  # main said ok
    assert not runner.at_goal and "short of its goal" in runner.message


def test_on_the_robot_ok_needs_the_laps_its_pose_drove_not_the_plan_s():
    """The plan's gates are not where the scenario's are (a stale plan, a bad map): the plan
    counts its lap, the pose scorer none; the robot's summary must not say ok."""
    waypoints, rows = timed_plan(laps=1)
    rig = UnicycleRig()
    rig.realtime_factor = 1.0
    far = GateSpec("g1", left=(2.6, 2.4), right=(2.6, 2.8), post_radius=0.02)
    scenario = scenario_with([far])
    runner = MissionRunner(rig, TaskOptions(tracker="trajectory"), guard=MissionGuard(scenario))
    runner.set_plan(waypoints, rows)
    run(runner, rig, lambda: runner.finished, 40.0)
    assert runner.state == MissionState.DONE
    result = robot_summary(scenario, runner, rig)
    assert result["laps_by_plan"] == 1 and result["laps"] == 0
    assert result["laps_completed"] == 0
    assert result["ok"] is False  # main said ok
