"""The detour of a replan when no curve leads back onto the course (:mod:`.replan`).

A robot still moving first brakes to rest straight along its heading (that stretch checked
like any other; none free: ``NO_VALID_PATH``, the controller's collision monitor stops it). A
robot standing where no short curve rejoins the course (shoved round a post, boxed in by an
obstacle put down) is led by the leg planner (``options.planner``, with the gates still closed)
to the next gate's enter point, stopping at each corner as RTR drives a length plan, and from
there, at rest, rejoins the course through the gate as any replan does. With no gate left the
detour leads to the goal. The detour is verified with the exact swept-disk check; one that fails
is never returned (``NO_VALID_PATH``).
"""

from __future__ import annotations

import numpy as np

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.geometry.cspace import ConfigurationSpace
from balancebot.geometry.gates import make_gate
from balancebot.interface.plan import Waypoint
from balancebot.planner_service.mission import postprocess
from balancebot.planner_service.mission.course import check_start
from balancebot.planner_service.mission.tracking_room import NO_ROOM


def detour(world, options, course, state, progress, limits, from_state, room=NO_ROOM):
    """``(trajectory, waypoints, what it did)`` of the detour from ``state`` (at rest);
    ``from_state`` is the replan's rejoin (:func:`.replan.from_state`); the detour and that
    rejoin keep ``room`` from the added obstacles (:mod:`.tracking_room`)."""
    from balancebot.interface.trajectory import concat
    from balancebot.planner_service.mission.replan import (
        REST_SPEED_MPS,
        RobotState,
        _closed,
    )
    from balancebot.planner_service.trajectory.stops import time_polyline_with_stops

    closed = _closed(world, progress)
    space = course.spaces(closed)
    check_start(world, space, state)
    brake = None
    if state.v > REST_SPEED_MPS:
        brake, state = _braking(space, state, limits)
    n = len(world.gates)
    if progress.next_gate < n:
        spec = world.gates[progress.next_gate]
        target, kind, gate = make_gate(spec, world.robot.radius).enter, "enter", spec.name
    else:
        target, kind, gate = world.goal.xy, "goal", None
    start = (float(state.x), float(state.y))
    points = _led(world, options, closed, space, start, tuple(target), room)
    if not space.path_free(points) or not room.keeps(_dense(points)):
        raise BalanceBotError.of(
            ErrorCode.NO_VALID_PATH,
            f"no detour from ({state.x:.3f}, {state.y:.3f}) passes the exact collision check",
            "state",
        )
    lead = time_polyline_with_stops(np.asarray(points), limits, state.theta)
    if brake is not None:
        lead = concat([brake, lead])
        start = (float(brake.rows()[0, 1]), float(brake.rows()[0, 2]))
    waypoints = [Waypoint(*start, kind="start")]
    waypoints += [Waypoint(float(x), float(y)) for x, y in points[1:-1]]
    waypoints.append(Waypoint(float(target[0]), float(target[1]), kind, gate))
    if gate is None:
        return lead, waypoints, {"kind": "detour", "detour_m": _length(points)}
    heading = float(lead.rows()[-1, 3])
    at_gate = RobotState(float(target[0]), float(target[1]), heading, 0.0)
    rest, more, how = from_state(world, course, at_gate, progress, limits, room)
    traj = concat([lead, rest])
    return traj, waypoints + list(more[1:]), {**how, "kind": "detour", "detour_m": _length(points)}


ROOM_SLACK_M = 1e-3
"""How much less than the robot has where it stands a detour's widened footprint takes, m (so
its start is free in the widened world)."""


def _led(world, options, closed, space, start, target, room) -> list:
    """The leg planner's polyline from ``start`` to ``target``, planned (and shortcut) for the
    footprint widened by the room the detour keeps (``room.margin_m``, or as little as the
    robot has where it stands); for the true footprint when the widened one finds no way."""
    from balancebot.planner_service.mission.clearance import widened
    from balancebot.planner_service.mission.planner import make_leg_planner

    wide = min(room.needed(start), space.clearance(*start) - ROOM_SLACK_M)
    worlds = [widened(world, wide), world] if wide > 0.0 else [world]
    for k, each in enumerate(worlds):
        free = space if each is world else ConfigurationSpace(each).with_closed_gates(closed)
        try:
            planner = make_leg_planner(each, options)
            raw = planner.plan_leg(start, target, closed, options.time_limit_s).points
        except BalanceBotError as exc:
            if k + 1 < len(worlds) and exc.code in _WIDE_REFUSALS:
                continue
            raise
        return postprocess.postprocess([start, *raw[1:-1], target], free.segment_free)
    raise AssertionError("unreachable")


_WIDE_REFUSALS = frozenset(
    {ErrorCode.NO_VALID_PATH, ErrorCode.START_OCCUPIED, ErrorCode.GOAL_OCCUPIED}
)
"""Refusals of the widened footprint after which the true one is tried."""


def _dense(points) -> np.ndarray:
    """``points`` with a point about every centimetre (for the room's check)."""
    from balancebot.planner_service.trajectory.path import densify

    return densify(np.asarray(points, dtype=float), 0.01)


def _length(points) -> float:
    return postprocess.polyline_length(points)


def _braking(space, state, limits):
    """The straight stop from the robot's speed along its heading: ``(trajectory, the state
    at rest)``; NO_VALID_PATH when that stretch is not free."""
    import math

    from balancebot.planner_service.mission.replan import RobotState
    from balancebot.planner_service.trajectory.timing import time_path

    v = min(state.v, limits.wheel_speed_mps)
    reach = v * v / (2.0 * limits.decel_mps2) + 0.01
    p0 = np.array([state.x, state.y])
    p1 = p0 + reach * np.array([math.cos(state.theta), math.sin(state.theta)])
    if not space.segment_free(tuple(p0), tuple(p1)):
        raise BalanceBotError.of(
            ErrorCode.NO_VALID_PATH,
            f"the robot at ({state.x:.3f}, {state.y:.3f}) cannot stop straight ahead within "
            f"{reach:.2f} m: no detour",
            "state",
        )
    brake = time_path(np.vstack([p0, p1]), limits, v_start=v, smoothing_m=0.0)
    end = brake.rows()[-1]
    return brake, RobotState(float(end[1]), float(end[2]), float(end[3]), 0.0)
