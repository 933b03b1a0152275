"""Driving by cmd_vel straight at a post, a wall and a closed gate bar on the dynamic simulator,
in process (faster than real time), with the collision monitor between the commands and the
cascade: the true footprint never touches, and turning away then works."""

from __future__ import annotations

import math

import pytest

from balancebot.controller.mission.guard import GuardModes, MissionGuard
from balancebot.controller.mission.options import nominal_odometry
from balancebot.controller.mission.runner import MissionParams, MissionRunner
from balancebot.controller.sim.rig import SimRig
from balancebot.controller.tracking.collision_monitor import CollisionMonitor
from balancebot.controller.tracking.monitor_obstacles import monitor_obstacles
from balancebot.evaluation.tasks import TaskOptions
from balancebot.scenario.model import Arena, GateSpec, Pose, RobotSpec, Scenario

RANGE = Scenario(
    name="guard-range",
    arena=Arena(-2.0, 2.0, -2.0, 2.0),
    robot=RobotSpec(0.245),
    start=Pose(-1.7, 0.0),
    goal=Pose(-1.7, 0.0),
    gates=(
        GateSpec("g1", left=(1.5, 1.0), right=(1.5, 0.4)),
        GateSpec("g2", left=(1.5, 0.1), right=(1.5, -0.5)),
    ),
)
"""Three lanes along +x from x = -1.7: into g1's left post (y = 1), into the bar of g2 (not the
next gate, so closed; y = -0.2), into the wall at x = 2 (y = -1.2)."""
LANES = {"post": (1.0, "g1 left post"), "bar": (-0.2, "g2 bar"), "wall": (-1.2, "wall xmax")}
COMMAND_PERIOD_S = 0.1
"""teleop's 10 Hz."""


class Driver:
    """A runner in manual mode on the dynamic rig, fed cmd_vel at 10 Hz of robot time, and the
    true footprint's least clearance from every obstacle (closed bars and walls included)."""

    def __init__(self, lane: str, guard: str = "on") -> None:
        options = TaskOptions()
        y = LANES[lane][0]
        self.rig = SimRig(
            "dynamic",
            robot=options.robot,
            odometry=nominal_odometry(options.robot, "gyro"),
            start_pose=(-1.7, y, 0.0),
            record=False,
        )
        self.rig.start()
        self.guard = MissionGuard(RANGE, GuardModes.parse([guard]))
        self.runner = MissionRunner(
            self.rig, options, MissionParams(max_linear=1.0), manual=True, guard=self.guard
        )
        self.truth_monitor = CollisionMonitor(monitor_obstacles(RANGE))
        self.least = math.inf
        self.actions: set[tuple[str, str | None]] = set()

    def drive(self, linear: float, angular: float, seconds: float, until=None) -> None:
        rig = self.rig
        end, next_command = rig.t + seconds, rig.t
        while rig.t < end and not (until is not None and until()):
            if rig.t >= next_command:
                self.runner.command(linear, angular, rig.t)
                next_command += COMMAND_PERIOD_S
            self.runner.step(rig.t)
            truth = rig.truth
            closed = self.guard.bars_closed(*rig.pose[:2])
            self.least = min(
                self.least, float(self.truth_monitor.clearances(truth.x, truth.y, closed).min())
            )
            verdict = self.guard.verdict
            self.actions.add((verdict.state, verdict.obstacle))
            assert not rig.fallen


@pytest.mark.parametrize("lane", sorted(LANES))
@pytest.mark.parametrize("speed", [0.2, 0.5, 1.0])
def test_driving_at_an_obstacle_stops_short_and_turning_away_then_works(lane, speed):
    driver = Driver(lane)
    rig = driver.rig
    driver.drive(speed, 0.0, 3.3 / speed + 3.0)  # far enough to reach it and then some
    assert driver.least >= 0.0, f"the footprint touched ({driver.least:.4f} m)"
    assert ("stop", LANES[lane][1]) in driver.actions
    assert abs(rig.truth.v) < 0.02  # stopped, though still commanded ahead
    stopped_x = rig.truth.x
    # Turn round on the spot (never blocked), then drive away at 0.5 m/s.
    driver.drive(0.0, 2.0, 4.0, until=lambda: math.cos(rig.truth.theta) < -0.98)
    assert math.cos(rig.truth.theta) < -0.98
    driver.drive(0.0, 0.0, 0.5)
    driver.drive(0.5, 0.0, 1.5)
    assert rig.truth.x < stopped_x - 0.4
    assert driver.guard.verdict.state == "clear"
    assert driver.least >= 0.0


def test_without_the_guard_the_same_drive_hits_the_post():
    driver = Driver("post", guard="off")
    driver.drive(0.5, 0.0, 3.3 / 0.5 + 1.0, until=lambda: driver.least < 0.0)
    assert driver.least < 0.0
