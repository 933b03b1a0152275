"""The shaped course a replan rejoins (:mod:`.replan`), built once per world and kept.

The time objective's shaped path (:mod:`.shaping`: the smoothed lap, its way in from the start
and its way out to the goal) depends on the arena, the obstacles, the options and the drive
limits, never on where the robot is. :func:`shaped_course` builds it for a world and keeps the
last :data:`CACHE_SIZE` in the process (each service worker keeps its own), as one dense path
with its gate crossings and lap junctions.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.geometry.gates import make_gate
from balancebot.interface.plan import PlanOptions
from balancebot.model.limits import DriveLimits
from balancebot.planner_service.mission import shaping
from balancebot.scenario.model import Scenario

CURVE_SPACING_M = 0.01
"""Spacing of a rejoin curve's samples, m."""
CACHE_SIZE = 16
"""Shaped courses kept per process (one per world, options and limits)."""


@dataclass(frozen=True, eq=False)
class Course:
    """A shaped course as one dense path: its points, each gate crossing as
    ``(point index, gate index, lap)``, the indices where each lap's part ends (the first
    part's end, then each lap copy's: none for a one-lap course) and the configuration spaces
    of the true world, one per set of closed gates."""

    shaped: shaping.Shaped
    xy: np.ndarray
    crossings: tuple[tuple[int, int, int], ...]
    junctions: tuple[int, ...]
    spaces: object
    clearance_m: float = 0.0
    """The planning clearance the course keeps (the plan's ``clearance_m``), m: the room the
    tracker needs, which a replan's connector keeps from the obstacles added to the world."""
    memo: dict = field(default_factory=dict, repr=False)
    """What replans of this course derive from it alone and reuse (keyed by what it is of:
    :mod:`.replan`'s waypoints of each stretch between two crossings)."""

    @cached_property
    def s(self) -> np.ndarray:
        """Arc length at each point of :attr:`xy` from its first, m (a stretch's length is
        the difference of its ends')."""
        return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(self.xy, axis=0).T))])


_CACHE: OrderedDict[tuple, Course] = OrderedDict()


def shaped_course(world: Scenario, options: PlanOptions, limits: DriveLimits) -> Course:
    """The time objective's shaped course of ``world`` (cached per world, options and limits)."""
    key = (world, replace(options, time_limit_s=0.0), limits)
    hit = _CACHE.get(key)
    if hit is not None:
        _CACHE.move_to_end(key)
        return hit
    from balancebot.planner_service.mission.planner import Spaces, plan_route
    from balancebot.planner_service.mission.timed import route_parts

    route = plan_route(world, options)
    parts = route_parts(route.legs)
    kept = route.plan.extra.get("clearance_m", 0.0)
    shaped = shaping.shape_route(route.scenario, parts, route.spaces, limits, kept)
    course = replace(_course(world, shaped, parts.count, Spaces(world)), clearance_m=kept)
    _CACHE[key] = course
    while len(_CACHE) > CACHE_SIZE:
        _CACHE.popitem(last=False)
    return course


def _course(world: Scenario, shaped: shaping.Shaped, count: int, spaces) -> Course:
    index = {g.name: i for i, g in enumerate(world.gates)}
    pieces: list[np.ndarray] = [shaped.first]
    crossings = [(i, index[g], 1) for i, g in shaped.crossings[0]]
    offset = len(shaped.first) - 1
    junctions = []
    if shaped.lap is not None:
        junctions.append(offset)
        for k in range(count):
            pieces.append(shaped.lap[1:])
            crossings += [(offset + i, index[g], k + 2) for i, g in shaped.crossings[1]]
            offset += len(shaped.lap) - 1
            junctions.append(offset)
    pieces.append(shaped.last[1:])
    return Course(shaped, np.vstack(pieces), tuple(crossings), tuple(junctions), spaces)


def tangent_at(xy: np.ndarray, j: int) -> np.ndarray:
    """The unit tangent of the dense path ``xy`` at point ``j``."""
    a, b = xy[max(0, j - 2)], xy[min(len(xy) - 1, j + 2)]
    t = b - a
    return t / max(np.hypot(*t), 1e-12)


def bezier(p0, h0, p3, t3, handle: float) -> np.ndarray:
    """The cubic from ``p0`` along unit ``h0`` to ``p3`` along unit ``t3``, handles ``handle``
    m long, sampled about every :data:`CURVE_SPACING_M`."""
    p1, p2 = p0 + handle * h0, p3 - handle * t3
    chord = float(np.hypot(*(p3 - p0)))
    n = max(8, math.ceil(1.5 * chord / CURVE_SPACING_M))
    u = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - u) ** 3 * p0 + 3 * (1 - u) ** 2 * u * p1 + 3 * (1 - u) * u**2 * p2 + u**3 * p3


def offset_rejoin(xy: np.ndarray, near: int, j: int, p0, h0) -> np.ndarray:
    """The course from point ``near`` to ``j`` shifted by an offset that starts at ``p0``
    along unit ``h0`` and fades out smoothly (a cubic Hermite in arc length): a robot on the
    course, heading along it, gets the course itself."""
    part = np.array(xy[near : j + 1], dtype=float)
    if near + 1 < len(xy):  # the foot of p0 on the course, not the nearest vertex
        d = xy[near + 1] - xy[near]
        f = float(np.clip(np.dot(np.asarray(p0) - xy[near], d) / max(np.dot(d, d), 1e-18), 0, 1))
        part[0] = xy[near] + min(f, 0.5) * d
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(part, axis=0).T))])
    length = max(float(s[-1]), 1e-9)
    u = (s / length)[:, None]
    e0 = np.asarray(p0, dtype=float) - part[0]
    slope = np.asarray(h0, dtype=float) - tangent_at(xy, near)
    return part + (2 * u**3 - 3 * u**2 + 1) * e0 + (u**3 - 2 * u**2 + u) * length * slope


NOT_CLEAR = "not clear"
COUNT_LAG_M = 0.05
"""How far across a gate's line, m, a robot whose count does not have it yet passes it where it
stands (the controller counts from the pose every period, and from where a stop on the path
ends: a few periods at speed at most)."""


def gate_passage(curve: np.ndarray, world: Scenario, spec):
    """How ``curve`` meets the gate: the point where it crosses the gate's line between the
    posts in the gate's direction (once, never back), None if it stays before the line, or
    :data:`NOT_CLEAR` for anything else. A robot just across the line, in the passage (within
    :data:`COUNT_LAG_M`: its count lagged a period), passes it where it stands; one further
    across has not passed it (a gate moved past the robot is still to be driven through)."""

    gate = make_gate(spec, world.robot.radius)
    a, b, normal = np.asarray(gate.right), np.asarray(gate.left), np.asarray(gate.normal)
    side = (curve - a) @ normal
    span = np.dot(b - a, b - a)

    def between(p) -> bool:
        return 0.0 <= float(np.dot(p - a, b - a) / span) <= 1.0

    def where(h: int) -> np.ndarray:
        f = side[h] / (side[h] - side[h + 1])
        return curve[h] + f * (curve[h + 1] - curve[h])

    # Only crossings between the posts count: beyond them the line is no gate.
    rising = np.flatnonzero((side[:-1] < 0.0) & (side[1:] >= 0.0))
    ups = [p for h in rising if between(p := where(h))]
    falling = np.flatnonzero((side[:-1] >= 0.0) & (side[1:] < 0.0))
    downs = [h for h in falling if between(where(h))]
    if downs or len(ups) > 1:
        return NOT_CLEAR
    if ups:
        return (float(ups[0][0]), float(ups[0][1]))
    if 0.0 <= side[0] <= COUNT_LAG_M and between(curve[0]):
        return (float(curve[0][0]), float(curve[0][1]))
    return None


def check_start(world: Scenario, space, state) -> None:
    """START_OUT_OF_BOUNDS or START_OCCUPIED (field ``state``) for a robot whose footprint is
    not inside the arena or touches what ``space`` holds."""
    a, r = world.arena, world.robot.radius
    wall = min(state.x - a.xmin, a.xmax - state.x, state.y - a.ymin, a.ymax - state.y)
    if wall <= r:
        where = "outside the arena" if wall < 0.0 else "too close to the arena's edge"
        raise BalanceBotError.of(
            ErrorCode.START_OUT_OF_BOUNDS,
            f"the robot at ({state.x:.3f}, {state.y:.3f}) is {where}: the footprint "
            f"(radius {r:g} m) must fit inside",
            "state",
        )
    if not space.point_free(state.x, state.y):
        raise BalanceBotError.of(
            ErrorCode.START_OCCUPIED,
            f"the robot at ({state.x:.3f}, {state.y:.3f}) is occupied: its footprint touches "
            "an obstacle, a post or a gate still closed",
            "state",
        )
