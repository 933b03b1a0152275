"""A plan as the controller drives it: read, checked and prepared once, off the control loop.

:func:`prepare_plan` turns the plan object of a reply (docs/interface.md, "Replies") into a
:class:`PreparedPlan`: its waypoints, and its ``trajectory`` decoded by the one decoder
(``interface.plan_check.decode_plan``: unknown trajectory keys, bad rows, a bad repeat block
refused as a malformed reply naming the field),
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

from balancebot.controller.tracking.trajectory import TimedTrack, prepare_track
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface.plan import Waypoint
from balancebot.interface.plan_check import decode_plan
from balancebot.interface.trajectory import Trajectory
from balancebot.model.limits import WIRE_KEYS, DriveLimits

SAMPLE_TOLERANCE = 1e-3
"""Slack on a sample's speeds against the limits (the wire rounds speeds to 1e-4), m/s, rad/s."""


@dataclass(frozen=True, eq=False)
class PreparedPlan:
    """A plan ready to drive: ``plan`` (the object as the service sent it), its ``waypoints``,
    its ``track`` and the ``limits`` its trajectory was timed for (None without one)."""

    plan: dict
    waypoints: tuple[Waypoint, ...]
    track: TimedTrack | None
    limits: DriveLimits | None = None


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


def prepare_plan(plan: dict, limits: DriveLimits) -> PreparedPlan:
    """``plan`` decoded by the one decoder (``interface.plan_check.decode_plan``) and prepared
    for ``limits``, the controller's own. Raises MalformedReply or BalanceBotError naming the
    field at fault (``plan.trajectory...``)."""
    decoded, trajectory = decode_plan(plan, limits.wheel_base_m)
    waypoints = decoded.waypoints
    track = None
    if trajectory is not None:
        check_within(trajectory, limits)
        lap = trajectory.repeat.rows if trajectory.repeat is not None else None
        ahead = [(w.x, w.y) for w in waypoints[1:]]
        track = prepare_track(trajectory.rows(), ahead, lap_rows=lap)
    limits_used = None if trajectory is None else trajectory.limits
    return PreparedPlan(plan, tuple(waypoints), track, limits_used)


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
    return BalanceBotError.of(ErrorCode.LIMIT_EXCEEDED, message, f"plan.trajectory.{where}")
