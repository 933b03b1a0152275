"""What the mission drives with, and the robot it believes in: the options, the trackers, the
nominal odometry. Pure and light (no simulator, no geometry library): the controller on the robot
imports this, while the simulated tasks (``tasks.py``) build on it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from balancebot.controller.control.gains import DEFAULT, GainProfile
from balancebot.controller.control.odometry import HeadingSource, OdometryParams
from balancebot.controller.sim.mocap import MocapFaults
from balancebot.controller.tracking.pursuit import PurePursuitTracker, PursuitParams
from balancebot.controller.tracking.rtr import RtrParams, RtrTracker
from balancebot.controller.tracking.trajectory import (
    TrajectoryParams,
    TrajectoryTracker,
    prepare_track,
)
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.model.params import RobotParams, default_robot
from balancebot.scenario.world import World

TRACKERS: tuple[str, ...] = ("rtr", "pursuit", "trajectory")


def task_robot(diameter_mismatch: float = 0.005, turn_slip: float = 0.01) -> RobotParams:
    """The default robot with the imperfections that make odometry drift as on the real robot
    (``tasks.py``): a wheel-diameter mismatch and wheels that over-read turns."""
    robot = default_robot()
    sim = replace(robot.sim, diameter_mismatch=diameter_mismatch, turn_slip=turn_slip)
    return replace(robot, sim=sim)


@dataclass(frozen=True)
class TaskOptions:
    """What to drive with.

    plant: "dynamic" or "kinematic". tracker: "rtr" or "pursuit". heading: odometry heading
    source. seed: simulator seed. speed: cruise speed, m/s. timeout_s: give up after this
    (simulated seconds); None = a budget from the path length. mocap: the simulator's motion
    capture (fused with odometry), or None for odometry alone. world: the world file whose
    events the simulated missions apply (its robot and battery are already in ``robot``:
    ``controller/sim/world.py``'s ``world_robot``), or None. controller: the balance
    controller, ``cascade`` (the report's) or ``lqr`` (``control/lqr.py``).
    """

    plant: str = "dynamic"
    tracker: str = "rtr"
    heading: HeadingSource = "gyrodometry"
    seed: int = 0
    speed: float = 0.6
    timeout_s: float | None = None
    profile: GainProfile = DEFAULT
    robot: RobotParams = field(default_factory=task_robot)
    mocap: MocapFaults | None = None
    world: World | None = None
    controller: str = "cascade"


def make_tracker(
    options: TaskOptions,
    waypoints,
    start,
    final_heading: float | None = None,
    max_accel: float = 1.0,
    trajectory: np.ndarray | None = None,
):
    """An RTR, pursuit or trajectory tracker over ``waypoints`` (the pursuit path starts at
    ``start``; the trajectory tracker follows ``trajectory``'s rows t, x, y, theta, v, omega and
    reports the waypoints passed on it)."""
    if options.tracker == "trajectory":
        if trajectory is None:
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST,
                "the trajectory tracker needs a plan with a trajectory (objective time, or any "
                "plan of a current service)",
                "tracker",
            )
        return TrajectoryTracker(prepare_track(trajectory, waypoints), TrajectoryParams())
    if options.tracker == "rtr":
        params = RtrParams(
            max_speed=options.speed, final_heading=final_heading, max_accel=max_accel
        )
        return RtrTracker(waypoints, params, options.profile)
    if options.tracker == "pursuit":
        params = PursuitParams(
            desired_speed=options.speed, max_accel=max_accel, approach_decel=0.75 * max_accel
        )
        return PurePursuitTracker([start[:2], *waypoints], params)
    raise BalanceBotError.of(
        ErrorCode.INVALID_REQUEST,
        f"unknown tracker {options.tracker!r}: use one of {TRACKERS}",
        "tracker",
    )


def nominal_odometry(robot: RobotParams, heading: HeadingSource = "encoders") -> OdometryParams:
    """What the robot believes: the nominal (Table 3) wheels of ``robot``, no mismatch."""
    d = 2.0 * robot.body.wheel_radius
    return OdometryParams(
        d, d, robot.body.wheel_base, robot.encoder.counts_per_wheel_rev, heading_source=heading
    )
