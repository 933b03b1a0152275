"""A plan as the controller drives it: read, checked and prepared once, off the control loop.

:func:`prepare_plan` turns the plan object of a reply (docs/interface.md, "Replies") into a
:class:`PreparedPlan`: its waypoints, and its ``trajectory`` decoded by the one decoder
(``from_wire``: unknown keys, bad rows, a bad repeat block refused with the field at fault),
checked against the controller's own drive limits (:func:`check_within`: a trajectory planned
for a faster robot is refused, not driven), and prepared for the trajectory tracker
(:func:`~balancebot.controller.tracking.trajectory.prepare_track`: the waypoints' times, searched
a lap of the repeat block at a time). All of it grows with the plan, so the controller does it
on the plan fetch's thread (``controller/node/link.py``); the loop only takes the result.

Pure: numpy only (it runs on the robot).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from balancebot.controller.limits import WIRE_KEYS, DriveLimits
from balancebot.controller.tracking.trajectory import TimedTrack, prepare_track
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.planner_service.api import Waypoint
from balancebot.planner_service.trajectory.model import Trajectory, from_wire

SAMPLE_TOLERANCE = 1e-3
"""Slack on a sample's speeds against the limits (the wire rounds speeds to 1e-4), m/s, rad/s."""


@dataclass(frozen=True, eq=False)
class PreparedPlan:
    """A plan ready to drive: ``plan`` (the object as the service sent it), its ``waypoints``
    and its ``track`` (None when it has no trajectory: an older service)."""

    plan: dict
    waypoints: tuple[Waypoint, ...]
    track: TimedTrack | None


def plan_waypoints(plan: dict) -> list[Waypoint]:
    """The waypoints of a plan object (``{"waypoints": [{"x", "y", "kind", "gate"}]}``)."""
    return [
        Waypoint(float(w["x"]), float(w["y"]), str(w.get("kind", "turn")), w.get("gate"))
        for w in plan["waypoints"]
    ]


def distinct_targets(
    waypoints: Sequence[Waypoint], first: int, pose
) -> tuple[list[int], list[tuple[float, float]]]:
    """The waypoints from index ``first`` on that a waypoint tracker at ``pose`` drives to: their
    indices and points, each repeated point once (its index the last copy's)."""
    targets, points, last = [], [], pose[:2]
    for i in range(first, len(waypoints)):
        xy = (waypoints[i].x, waypoints[i].y)
        if math.dist(xy, last) <= 1e-9:
            if targets:
                targets[-1] = i  # a repeated point stands for every copy of it
            continue
        targets.append(i)
        points.append(xy)
        last = xy
    return targets, points


def plan_trajectory(plan: dict) -> np.ndarray | None:
    """The rows (t, x, y, theta, v, omega) of a plan's ``trajectory``, expanded; None when the
    plan has none."""
    return from_wire(plan["trajectory"]).rows() if "trajectory" in plan else None


def prepare_plan(plan: dict, limits: DriveLimits) -> PreparedPlan:
    """``plan`` (already read by ``check_plan``) decoded and prepared for ``limits``, the
    controller's own. Raises BalanceBotError naming the field at fault (``trajectory...``)."""
    waypoints = plan_waypoints(plan)
    track = None
    if "trajectory" in plan:
        trajectory = from_wire(plan["trajectory"], limits.wheel_base_m)
        check_within(trajectory, limits)
        lap = trajectory.repeat.rows if trajectory.repeat is not None else None
        ahead = [(w.x, w.y) for w in waypoints[1:]]
        track = prepare_track(trajectory.rows(), ahead, lap_rows=lap)
    return PreparedPlan(plan, tuple(waypoints), track)


def check_within(trajectory: Trajectory, limits: DriveLimits) -> None:
    """Refuse a trajectory whose declared limits exceed ``limits`` or whose samples exceed its
    speed bounds (``|v|``, ``|omega|``, each wheel's ``|v +- omega b / 2|``)."""
    own = trajectory.limits
    for key in WIRE_KEYS:
        if getattr(own, key) > getattr(limits, key) * (1.0 + 1e-9):
            raise _beyond(
                f"{getattr(own, key):g} is beyond this robot's {getattr(limits, key):.4g}",
                f"limits.{key}",
            )
    rim = np.abs(trajectory.v) + np.abs(trajectory.omega) * 0.5 * limits.wheel_base_m
    for column, values, bound in (
        (4, np.abs(trajectory.v), own.wheel_speed_mps),
        (5, np.abs(trajectory.omega), own.yaw_rate_rps),
        (4, rim, own.wheel_speed_mps),
    ):
        over = values > bound + SAMPLE_TOLERANCE
        if over.any():
            k = int(np.argmax(over))
            raise _beyond(
                f"{values[k]:g} is beyond the limit {bound:.4g}", f"samples[{k}][{column}]"
            )


def _beyond(message: str, where: str) -> BalanceBotError:
    return BalanceBotError.of(ErrorCode.LIMIT_EXCEEDED, message, f"trajectory.{where}")
