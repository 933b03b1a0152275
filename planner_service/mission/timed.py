"""Every plan's timing (docs/interface.md, "Timed trajectories"): the objective shapes and times
the planned route.

- ``length``: the route as planned (the shortest path) timed as RTR drives it: a stop and a
  rotation in place at every corner, a trapezoidal speed profile on every segment.
- ``time``: the route, whatever planner found it, reshaped inside its free corridor so it can be
  driven without stopping (:mod:`.shaping`), then timed at the robot's limits (TOPP-RA's
  problem, solved exactly by a forward-backward pass along the path). The enter and exit points
  are no stops: the path crosses each gate's line anywhere between its posts. The result is
  verified with the same exact swept-disk check as every leg, against the gates closed at each
  point of it; a shape that fails is never used (the route itself, timed along its own corners,
  is the fallback that always holds).

A mission of many laps is shaped and timed once per distinct part: the first lap (from the
start), one lap (identical from the second lap on), and the way to the goal; the trajectory of
the middle laps is declared as a repeated block, so a reply stays small (``model.Repeat``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.geometry.gates import make_gate, wrong_way_passes
from balancebot.interface.plan import Plan, PlanOptions
from balancebot.interface.trajectory import Repeat, Trajectory, concat, from_rows
from balancebot.model.limits import DriveLimits, derive_limits
from balancebot.model.margins import planned_limits
from balancebot.planner_service.mission import shaped_waypoints, shaping
from balancebot.planner_service.mission.postprocess import polyline_length
from balancebot.planner_service.mission.room import room_cap
from balancebot.planner_service.mission.sequencing import LegSpec
from balancebot.planner_service.trajectory.mission import time_mission
from balancebot.planner_service.trajectory.stops import time_polyline_with_stops
from balancebot.planner_service.trajectory.timing import time_path

Point = tuple[float, float]


@dataclass(frozen=True)
class Part:
    """A stretch of the route: its polyline and, per vertex, the closed gates of the leg that
    ends there (the first vertex: of the leg that starts there) and the gate whose own pass
    ends there (None elsewhere)."""

    points: tuple[Point, ...]
    closed: tuple[frozenset[str], ...]
    gates: tuple[str | None, ...]
    visits: tuple[bool, ...]
    """Per vertex: a scenario waypoint, which the shaped path must still pass through."""


@dataclass(frozen=True)
class RouteParts:
    """The route as ``first``, ``lap`` x ``count`` and ``last`` (``lap`` empty, ``count`` 0 for a
    one-lap mission: then ``first`` runs to the last gate and ``last`` on to the goal)."""

    first: Part
    lap: Part | None
    count: int
    last: Part


def with_trajectory(route, options: PlanOptions, limits: DriveLimits | None = None) -> Plan:
    """``route.plan`` with its ``objective`` and ``trajectory`` (and, for ``time``, the shaped
    path's waypoints, lengths and crossings)."""
    if limits is None:
        limits = planned_limits(derive_limits(voltage=options.battery_v))
    began = time.perf_counter()
    if options.objective == "time":
        plan, traj = _fastest(route, limits)
    else:
        plan, traj = route.plan, _with_stops(route, limits)
    check_gate_rule(route.scenario, traj)
    extra = {**plan.extra, "objective": options.objective, "trajectory": traj.to_wire()}
    spent = time.perf_counter() - began
    return replace(plan, planning_time_s=plan.planning_time_s + spent, extra=extra)


def check_gate_rule(scenario, traj: Trajectory) -> None:
    """Never a plan that crosses a gate against its direction between its posts: its
    trajectory is checked sample to sample as the gate scorer judges poses (docs/interface.md,
    Gate scoring). The legs keep every other gate closed and the shaping rejects such a shape,
    so this failing is a planner fault (``INTERNAL``), never a plan handed out."""
    gates = [make_gate(g, scenario.robot.radius) for g in scenario.gates]
    passes = wrong_way_passes(np.column_stack([traj.x, traj.y]), gates)
    if passes:
        gate, step = passes[0]
        raise BalanceBotError.of(
            ErrorCode.INTERNAL,
            f"the planned trajectory crosses gate {gate} against its direction at "
            f"t = {step * traj.dt_s:.2f} s ({len(passes)} wrong-way passes): not returned",
        )


def route_parts(legs: tuple[tuple[LegSpec, tuple[Point, ...]], ...]) -> RouteParts:
    """Split the mission's legs into the first lap, a repeated lap and the way to the goal."""
    last_lap = max(leg.lap for leg, _ in legs)
    goal = [(leg, pts) for leg, pts in legs if leg.goal_kind == "goal"]
    laps = [(leg, pts) for leg, pts in legs if leg.goal_kind != "goal"]
    first = [(leg, pts) for leg, pts in laps if leg.lap == 1]
    if not first:  # start to goal, nothing between: the goal leg is the mission
        whole = _part(goal)
        end = Part(whole.points[-1:], whole.closed[-1:], (None,), (False,))
        return RouteParts(whole, None, 0, end)
    if last_lap == 1:
        return RouteParts(_part(first), None, 0, _part(goal))
    second = [(leg, pts) for leg, pts in laps if leg.lap == 2]
    return RouteParts(_part(first), _part(second), last_lap - 1, _part(goal))


def _part(legs: list[tuple[LegSpec, tuple[Point, ...]]]) -> Part:
    points: list[Point] = []
    closed: list[frozenset[str]] = []
    gates: list[str | None] = []
    visits: list[bool] = []
    for leg, pts in legs:
        if not points:
            points.append(tuple(pts[0]))
            closed.append(leg.closed_gates)
            gates.append(None)
            visits.append(False)
        for k, p in enumerate(pts[1:], start=2):
            points.append(tuple(p))
            closed.append(leg.closed_gates)
            gates.append(leg.goal_gate if leg.gate_pass else None)
            visits.append(k == len(pts) and leg.goal_kind == "turn")
    return Part(tuple(points), tuple(closed), tuple(gates), tuple(visits))


def _with_stops(route, limits: DriveLimits) -> Trajectory:
    """The length plan's trajectory: its polyline as RTR drives it, stopping at every corner.
    Every lap from the second starts and ends at rest at the same point, so one is timed and
    the others are declared as its repeats (a long mission's reply stays small)."""
    theta = route.scenario.start.theta
    points = np.asarray([(w.x, w.y) for w in route.plan.waypoints], dtype=float)
    block = route.plan.lap_block
    if block is None or block.count < 1:
        return time_polyline_with_stops(points, limits, theta)
    (wa, wb), count = block.waypoints, block.count
    head = time_polyline_with_stops(points[:wb], limits, theta)
    heading = float(head.theta[-1])
    junction = points[wb - 1 : wb]
    lap = time_polyline_with_stops(np.vstack([junction, points[wa:wb]]), limits, heading)
    parts = [head, *[lap] * count]
    rest = points[wb + count * (wb - wa) :]
    if len(rest):
        parts.append(time_polyline_with_stops(np.vstack([junction, rest]), limits, heading))
    whole = concat(parts)
    # The first timed lap after ``head`` is the block; the copies after it repeat it (one
    # sample at least must follow the copies).
    start, size = len(head), len(lap) - 1
    copies = count - 1 if start + count * size < len(whole) else count - 2
    if copies < 1:
        return whole
    return from_rows(whole.rows(), whole.dt_s, limits, Repeat(start, start + size, copies))


def _fastest(route, limits: DriveLimits) -> tuple[Plan, Trajectory]:
    """The time objective: shape the route's parts, time them, describe the path driven."""
    parts = route_parts(route.legs)
    kept = route.plan.extra.get("clearance_m", 0.0)
    shaped = shaping.shape_route(route.scenario, parts, route.spaces, limits, kept)
    theta = route.scenario.start.theta
    cap = room_cap(route.scenario, route.plan.extra.get("clearance_m", 0.0))
    if parts.lap is None:
        xy = np.vstack([shaped.first, shaped.last[1:]])
        traj = time_path(xy, limits, start_heading=theta, cap=cap)
    else:
        traj = time_mission(
            shaped.first,
            shaped.lap,
            parts.count,
            shaped.last,
            limits,
            start_heading=theta,
            cap=cap,
        )
    waypoints, lap = shaped_waypoints.waypoints_of(route.scenario, shaped, parts)
    route_block = route.plan.lap_block
    # The legs are the route's: from lap 2 on they repeat as the shaped laps do.
    block = None if lap is None or route_block is None else replace(route_block, waypoints=lap)
    plan = replace(
        route.plan,
        lap_block=block,
        waypoints=tuple(waypoints),
        length_m=polyline_length([(w.x, w.y) for w in waypoints]),
        extra={**route.plan.extra, "route_length_m": route.plan.length_m},
    )
    return plan, traj
