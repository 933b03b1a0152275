"""Plans from a state: the rest of a mission from where the robot is, at the speed it has.

A replan (docs/interface.md, "Plan request": ``state``, ``progress``, ``obstacles``) asks for
the trajectory from the robot's pose, speed and heading through the gates still due (the rest
of the current lap from ``progress.next_gate``, the laps after it) and on to the goal.

What a replan does not change is reused. The course's shaped path (the time objective's
smoothed lap, its way in and its way to the goal, :mod:`.shaping`) depends only on the arena,
the extra obstacles and the options, not on the robot: it is built once per such world and kept
(:func:`shaped_course`, a small LRU cache in the process, so each service worker keeps its
own). A replan then only finds a way back onto it: a cubic curve that leaves the robot along its
heading (so the reference starts at the robot's speed: no stop to rejoin) and joins the course
tangentially a little ahead, before the next gate's crossing, checked with the exact swept-disk
test against the gates still closed. Candidates are tried from the nearest join outwards;
the first whose trajectory can be driven from the robot's speed (within :data:`ENTRY_SLACK`)
wins, else the fastest entry found. A robot at rest (after a hold, a take-over, a re-arm) may
turn in place first, toward the join.

Per course the process also keeps (``Course.memo``) what every replan of it would otherwise
recompute: the course's arc length, its braking speed at each point (the timing's backward
pass to the goal, from which a candidate's entry speed is bounded by a backward pass over the
connector alone) and the simplified waypoints of each stretch between two crossings. A
candidate's entry speed is bounded before its exact collision check, which only runs for a
candidate that would be faster than the best so far.

The whole remaining path is then timed at the drive limits from the robot's speed
(:func:`~balancebot.planner_service.trajectory.mission.time_mission`), and the plan's waypoints
are the course's, with a ``cross`` waypoint at each crossing still due.

Refused, with a code: a robot outside the arena (``START_OUT_OF_BOUNDS``) or whose footprint
touches an obstacle, a post or a gate still closed (``START_OCCUPIED``); a progress that names
no gate or lap of the mission (``INVALID_REQUEST``); no way back onto the course from here
(``NO_VALID_PATH``: the robot holds, and a replan from rest may find one).
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.geometry.cspace import ConfigurationSpace
from balancebot.interface.plan import Plan, PlanOptions, Waypoint
from balancebot.interface.replan_request import Progress, RobotState
from balancebot.model.limits import DriveLimits, derive_limits
from balancebot.planner_service.mission import shaping
from balancebot.planner_service.mission.course import (
    NOT_CLEAR,
    Course,
    bezier,
    check_start,
    gate_passage,
    offset_rejoin,
    shaped_course,
    tangent_at,
)
from balancebot.planner_service.mission.postprocess import polyline_length
from balancebot.planner_service.mission.tracking_room import NO_ROOM, TrackingRoom
from balancebot.scenario.model import Obstacle, Scenario

REST_SPEED_MPS = 0.05
"""Below this speed the robot counts as at rest: its trajectory may begin by turning in place."""
JOIN_DISTANCES_M = (0.25, 0.35, 0.5, 0.7, 0.9, 1.2, 1.6, 2.0)
"""Arc lengths along the course ahead of the robot's nearest point where a rejoin is tried, m
(the first that works wins: the shortest way back)."""
SPEED_REACH_S = 0.4
"""A join is at least this many seconds of the robot's speed ahead (room to bend), s."""
TANGENT_FACTORS = (0.4, 0.6, 0.25)
"""Bezier handle lengths tried, as fractions of the chord to the join."""
ENTRY_RETRIES = (1.0 - 1e-6, 0.97, 0.9, 0.8)
"""Fractions of the bounded entry speed tried in turn when timing the whole path."""
PASSAGE_RADII = 2.0
"""A robot within this many footprint radii (plus the shaping's approach) of a gate's crossing
along the course is in its passage: the gate's bar is open to it, as the gate rule says."""
SEAM_POINTS = 20
"""Course points (about 1 cm apart) after a join timed with the connector when its entry speed
is bounded: past the heading smoothing and the curvature's change at the seam, where the
course's own braking speeds take over."""
ENTRY_SLACK = 0.01
"""A join whose entry speed is within this fraction of the robot's takes it whole: the search
stops there (farther joins that might gain the last percent cost a replan its tail)."""
AWAY_TURNS_RAD = (0.5, -0.5, 1.0, -1.0)
"""Headings off the chord, rad, a robot at rest before an added obstacle may also leave along
(the connector bows round the obstacle, keeping the tracker's room)."""
HEADING_SLACK_RAD = 0.15
"""A robot heading this close to the course's tangent may start along the tangent, rad (the
tracker takes the difference out)."""


def plan_from_state(
    scenario: Scenario,
    options: PlanOptions,
    state: RobotState,
    progress: Progress,
    obstacles: tuple[Obstacle, ...] = (),
    limits: DriveLimits | None = None,
) -> Plan:
    """The rest of the mission from ``state`` (module docstring); BalanceBotError when refused."""
    began = time.perf_counter()
    # The plan's own limits: those of the battery voltage it was asked for (as time plans).
    limits = limits if limits is not None else derive_limits(voltage=options.battery_v)
    if scenario.waypoints:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            "a plan from a state needs a gate course: this scenario has waypoints",
            "state",
        )
    if options.objective != "time":
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            "a plan from a state is a timed one: send objective time",
            "objective",
        )
    world = replace(scenario, obstacles=scenario.obstacles + tuple(obstacles))
    progress = _normalised(world, progress)
    course = shaped_course(world, options, limits)
    # The added obstacles were not there when the robot's plan was made: a connector keeps the
    # course's clearance from them (the tracker's room), as the course itself does.
    room = TrackingRoom(tuple(obstacles), world.robot.radius, course.clearance_m)
    try:
        traj, waypoints, how = from_state(world, course, state, progress, limits, room)
    except BalanceBotError as exc:
        if exc.code != ErrorCode.NO_VALID_PATH:
            raise
        from balancebot.planner_service.mission.detour import detour

        traj, waypoints, how = detour(
            world, options, course, state, progress, limits, from_state, room
        )
    plan = Plan(
        planner=options.planner,
        scenario=scenario.name,
        length_m=polyline_length([(w.x, w.y) for w in waypoints]),
        planning_time_s=time.perf_counter() - began,
        waypoints=tuple(waypoints),
        extra={
            "objective": "time",
            "trajectory": traj.to_wire(),
            "replan": {
                "from": {"x": state.x, "y": state.y, "theta": state.theta, "v": state.v},
                "next_gate": progress.next_gate,
                "lap": progress.lap,
                **how,
            },
        },
    )
    return replace(plan, planning_time_s=time.perf_counter() - began)


def from_state(
    world: Scenario,
    course: Course,
    state: RobotState,
    progress: Progress,
    limits,
    room: TrackingRoom = NO_ROOM,
):
    """The rejoin from ``state``: ``(trajectory, waypoints, what it did)``, its connector
    keeping ``room`` from the added obstacles; BalanceBotError (``START_*``,
    ``NO_VALID_PATH``) when refused."""
    lo, hi = _window(course, world, progress)
    space = _space(course, world, progress, state, lo, hi)
    check_start(world, space, state)
    traj, _, start = _rejoin(course, world, progress, space, state, lo, hi, limits, room)
    how = {
        "kind": "rejoin",
        "rejoin_m": float(start["rejoin_m"]),
        "turned_in_place": bool(start["turned"]),
        "entry_v": float(start["entry_v"]),
    }
    return traj, _waypoints(world, course, state, start), how


def _normalised(world: Scenario, progress: Progress) -> Progress:
    n, laps = len(world.gates), world.laps
    if not 1 <= progress.lap <= laps:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            f"progress.lap must be between 1 and {laps}, got {progress.lap}",
            "progress.lap",
        )
    if not 0 <= progress.next_gate <= n:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            f"progress.next_gate must be between 0 and {n}, got {progress.next_gate}",
            "progress.next_gate",
        )
    if progress.next_gate == n and progress.lap < laps:
        return Progress(0, progress.lap + 1)
    return progress


def _crossing(course: Course, gate: int, lap: int) -> int:
    return next(i for i, g, k in course.crossings if g == gate and k == lap)


def _window(course: Course, world: Scenario, progress: Progress) -> tuple[int, int]:
    """The course's points between the last crossing passed and the next one due."""
    n, gate, lap = len(world.gates), progress.next_gate, progress.lap
    if gate > 0:
        lo = _crossing(course, gate - 1, lap)
    elif lap > 1:
        lo = _crossing(course, n - 1, lap - 1)
    else:
        lo = 0
    hi = _crossing(course, gate, lap) if gate < n else len(course.xy) - 1
    return lo, hi


def _closed(world: Scenario, progress: Progress) -> frozenset[str]:
    """The gates closed now: those of this lap not passed yet (after the last lap: none)."""
    if progress.next_gate >= len(world.gates):
        return frozenset()
    return frozenset(g.name for g in world.gates[progress.next_gate :])


def _space(course, world, progress, state, lo, hi) -> ConfigurationSpace:
    """The space a rejoin is checked in: the gates still closed, except the next one when the
    robot is already in its passage and the last one passed while the robot is still in its
    passage (where the gate rule opens them)."""
    closed = _closed(world, progress)
    n = len(world.gates)
    reach = PASSAGE_RADII * world.robot.radius + shaping.APPROACH_M
    near, s = _nearest(course.xy, state, lo, hi), course.s
    if progress.next_gate < n and s[hi] - s[near] <= reach:
        closed = closed - {world.gates[progress.next_gate].name}
    behind = n and (progress.next_gate > 0 or progress.lap > 1)
    if behind and s[near] - s[lo] <= reach:
        closed = closed - {world.gates[progress.next_gate - 1].name}
    return course.spaces(closed)


def _nearest(xy: np.ndarray, state: RobotState, lo: int, hi: int) -> int:
    d = np.hypot(xy[lo : hi + 1, 0] - state.x, xy[lo : hi + 1, 1] - state.y)
    return lo + int(np.argmin(d))


def _free(space: ConfigurationSpace, xy: np.ndarray) -> bool:
    """Every segment of ``xy`` passes the exact swept-disk check (as shaping verifies)."""
    clear = space.clearances(xy)
    if np.any(clear <= 0.0):
        return False
    half = 0.5 * np.hypot(*np.diff(xy, axis=0).T)
    near = np.flatnonzero(np.minimum(clear[:-1], clear[1:]) <= half)
    return all(space.segment_free(tuple(xy[i]), tuple(xy[i + 1])) for i in near)


def _rejoin(course, world, progress, space, state, lo, hi, limits, room=NO_ROOM):
    """The rejoin that can be driven fastest from the robot's speed (the nearest of those
    that take it whole) whose connector keeps ``room`` (:mod:`.tracking_room`):
    ``(trajectory, connector, info)``. A join comes before the next
    gate's crossing, or after it when the connector itself passes the gate (straight through
    its posts, in its direction: a robot close to the gate)."""
    xy = course.xy
    p0 = np.array([state.x, state.y])
    moving = state.v > REST_SPEED_MPS
    heading = np.array([math.cos(state.theta), math.sin(state.theta)])
    near = _nearest(xy, state, lo, hi)
    s = course.s[near:] - course.s[near]  # arc length ahead of the nearest point
    least = SPEED_REACH_S * max(state.v, 0.0)
    n = len(world.gates)
    gate = world.gates[progress.next_gate] if progress.next_gate < n else None
    # Beyond the gate after the next one no join is tried: the connector would skip a gate.
    after = _after_next(course, progress, n)
    through = course.spaces(space.closed_gates - {gate.name}) if gate is not None else space
    best = None  # (entry speed, curve, j, crossing): the fastest entry found
    whole = (1.0 - ENTRY_SLACK) * state.v - 1e-9  # an entry that takes the robot's speed
    tried: set[int] = set()
    for d in JOIN_DISTANCES_M:
        if d < least:
            continue
        j = min(near + int(np.searchsorted(s, d)), len(xy) - 2)
        if j >= after - 1 or j <= near:  # past the next crossing, or the course's end is nearer
            break
        if j in tried:  # a long straight segment of the course: the same join again
            continue
        tried.add(j)
        passes = gate is not None and j >= hi - 1
        pj, tj = xy[j], tangent_at(xy, j)
        chord = float(np.hypot(*(pj - p0)))
        if chord < 1e-6:
            continue
        h0 = heading if moving else (pj - p0) / chord
        curves = [offset_rejoin(xy, near, j, p0, h0)]
        along = tangent_at(xy, near)
        if moving and float(np.dot(along, h0)) >= math.cos(HEADING_SLACK_RAD):
            # Beside a post the course leaves no room to turn: start along the course itself.
            curves.append(offset_rejoin(xy, near, j, p0, along))
        curves += [bezier(p0, h0, pj, tj, f * chord) for f in TANGENT_FACTORS]
        if not moving and room.obstacles:
            # At rest before an added obstacle the robot may turn away from it first: the
            # curve bows round it instead of grazing it on the chord.
            curves += [
                bezier(p0, _turned(h0, a), pj, tj, TANGENT_FACTORS[0] * chord)
                for a in AWAY_TURNS_RAD
            ]
        for curve in curves:
            # The next gate's bar only forbids crossing its line early or the wrong way: with
            # the crossing checked, the connector is checked with that gate open.
            crossing = gate_passage(curve, world, gate) if gate is not None else None
            if gate is not None and (crossing is NOT_CLEAR or (crossing is None) == passes):
                continue
            entry = state.v
            if moving:
                entry = min(state.v, _entry_bound(course, curve, j, limits))
            # Only a faster entry can win: the exact collision check (the dearest) comes last.
            if best is not None and entry <= best[0] + 1e-9:
                continue
            if not room.keeps(curve) or not _free(through, curve):
                continue
            best = (entry, curve, j, crossing)
            if entry >= whole:
                break
        if best is not None and best[0] >= whole:
            break
    if best is None:
        raise BalanceBotError.of(
            ErrorCode.NO_VALID_PATH,
            f"no way back onto the course from ({state.x:.3f}, {state.y:.3f}) at "
            f"{state.v:.2f} m/s: hold, and ask again from rest",
            "state",
        )
    entry, curve, j, crossing = best
    traj = None
    for slower in ENTRY_RETRIES:  # the whole path's ends differ a little from the bound's
        try:
            traj = _timed(course, curve, j, replace(state, v=entry * slower), moving, limits)
            break
        except ValueError:
            continue
    if traj is None:
        raise BalanceBotError.of(
            ErrorCode.NO_VALID_PATH,
            f"the way back onto the course from ({state.x:.3f}, {state.y:.3f}) cannot be "
            f"driven from {state.v:.2f} m/s: hold, and ask again from rest",
            "state",
        )
    entry *= slower
    info = {
        "rejoin_m": polyline_length(curve),
        "turned": not moving,
        "join": j,
        "entry_v": entry,
        "crossing": None if crossing is None else (crossing, gate.name),
    }
    return traj, curve, info


def _turned(h: np.ndarray, a: float) -> np.ndarray:
    """Unit ``h`` turned by ``a`` rad."""
    c, s = math.cos(a), math.sin(a)
    return np.array([c * h[0] - s * h[1], s * h[0] + c * h[1]])


def _entry_bound(course: Course, curve: np.ndarray, j: int, limits: DriveLimits) -> float:
    """The highest speed, m/s, at which ``curve`` (ending at the course's point ``j``) may be
    entered and the robot still brake to rest along the course after it: the backward pass of
    the timing over the connector, from the course's own braking speed
    (:func:`_braking`, kept per course) :data:`SEAM_POINTS` after the join. The whole path's
    timing checks it (``ENTRY_RETRIES``)."""
    from balancebot.planner_service.trajectory.path import densify, path_geometry
    from balancebot.planner_service.trajectory.timing import (
        HEADING_SMOOTHING_M,
        MAX_SPACING_M,
        speed_caps,
    )

    end = min(j + 1 + SEAM_POINTS, len(course.xy) - 1)
    ahead = densify(np.vstack([curve, course.xy[j + 1 : end + 1]]), MAX_SPACING_M)
    # The timing smooths headings over a number of nodes set by the whole path's mean spacing:
    # the same here, or a connector sampled finer than the course would be smoothed more.
    length = float(np.sum(np.hypot(*np.diff(ahead, axis=0).T)))
    nodes = _dense_nodes(course)
    whole_length = length + float(course.s[-1] - course.s[end])
    whole_nodes = len(ahead) + int(nodes[-1] - nodes[end])
    spacing = (length / (len(ahead) - 1)) / (whole_length / (whole_nodes - 1))
    geometry = path_geometry(ahead, HEADING_SMOOTHING_M * spacing)
    w = speed_caps(geometry, limits) ** 2
    w[-1] = min(w[-1], _braking(course, limits)[end] ** 2)
    return float(_backward(geometry, w, limits)[0])


def _backward(geometry, w: np.ndarray, limits: DriveLimits) -> np.ndarray:
    """The timing's backward pass over squared speed caps ``w`` at the nodes of ``geometry``
    (braking as the timing does: less where the path curves hard, ``tangential_bounds``): the
    highest speed at each node, m/s."""
    from balancebot.planner_service.trajectory.timing import tangential_bounds

    _, decel = tangential_bounds(geometry, limits)
    step = 2.0 * decel * np.diff(geometry.s)
    down = np.concatenate([np.cumsum(step[::-1])[::-1], [0.0]])
    return np.sqrt(np.maximum(down + np.minimum.accumulate((w - down)[::-1])[::-1], 0.0))


def _dense_nodes(course: Course) -> np.ndarray:
    """Per point of the course, how many nodes the timing's path has up to it (``densify``
    splits segments longer than its spacing and drops repeated points); kept per course."""
    if "nodes" not in course.memo:
        from balancebot.planner_service.trajectory.timing import MAX_SPACING_M

        ds = np.diff(course.s)
        split = np.where(ds > 1e-9, np.maximum(1, np.ceil(ds / MAX_SPACING_M - 1e-9)), 0)
        course.memo["nodes"] = np.concatenate([[0], np.cumsum(split)])
    return course.memo["nodes"]


def _braking(course: Course, limits: DriveLimits) -> np.ndarray:
    """Per point of the course, the highest speed, m/s, from which the robot can still brake
    along the rest of it to rest at the goal (the backward pass over the course's speed caps);
    computed once per course and limits."""
    key = ("braking", limits)
    if key not in course.memo:
        from balancebot.planner_service.trajectory.path import densify, path_geometry
        from balancebot.planner_service.trajectory.timing import (
            HEADING_SMOOTHING_M,
            MAX_SPACING_M,
            speed_caps,
        )

        geometry = path_geometry(densify(course.xy, MAX_SPACING_M), HEADING_SMOOTHING_M)
        w = speed_caps(geometry, limits) ** 2
        w[-1] = 0.0
        # The timing's nodes drop repeated points and split long segments: back by arc length.
        course.memo[key] = np.interp(course.s, geometry.s, _backward(geometry, w, limits))
    return course.memo[key]


def _after_next(course: Course, progress: Progress, n: int) -> int:
    """Course index of the crossing after the next one due (the course's end if none)."""
    if progress.next_gate >= n:
        return len(course.xy)
    gate, lap = progress.next_gate + 1, progress.lap
    if gate == n:
        gate, lap = 0, lap + 1
    found = [i for i, g, k in course.crossings if g == gate and k == lap]
    return found[0] if found else len(course.xy)


def _timed(course, curve, j, state, moving, limits):
    """The connector ``curve`` and the course after point ``j`` timed from the robot's speed
    (a rotation first when at rest); the laps still whole are timed as repeats."""
    from balancebot.planner_service.trajectory.mission import time_mission
    from balancebot.planner_service.trajectory.timing import time_path

    heading = None if moving else state.theta
    v0 = max(0.0, state.v) if moving else 0.0
    xy, shaped = course.xy, course.shaped
    ahead = [k for k in course.junctions if k > j]
    if not ahead:
        path = np.vstack([curve, xy[j + 1 :]])
        return time_path(path, limits, start_heading=heading, v_start=v0)
    first = np.vstack([curve, xy[j + 1 : ahead[0] + 1]])
    return time_mission(
        first, shaped.lap, len(ahead) - 1, shaped.last, limits, start_heading=heading, v_start=v0
    )


def _waypoints(world, course, state, start) -> list[Waypoint]:
    """Start at the robot, a ``cross`` waypoint at every crossing still due, the goal."""
    j = start["join"]
    names = [g.name for g in world.gates]
    out = [Waypoint(state.x, state.y, kind="start")]
    if start["crossing"] is not None:
        (cx, cy), gate = start["crossing"]
        out.append(Waypoint(cx, cy, "cross", gate))
    marks = [(i, names[g]) for i, g, _ in course.crossings if i > j]
    xy = course.xy
    prev = j
    for i, gate in marks:
        out += _stretch(course, prev, i + 1, prev != j)
        out.append(Waypoint(float(xy[i][0]), float(xy[i][1]), "cross", gate))
        prev = i
    out += _stretch(course, prev, len(xy), prev != j)
    end = world.goal.xy
    out.append(Waypoint(float(end[0]), float(end[1]), kind="goal"))
    return out


def _stretch(course: Course, a: int, b: int, fixed: bool) -> list[Waypoint]:
    """The simplified waypoints of the course's points ``a`` to ``b - 1``; a ``fixed`` stretch
    (from one crossing to the next, or to the goal) is the same for every replan of the course,
    so it is simplified once and kept in the course's memo."""
    if not fixed:
        return _simplified(course.xy[a:b])
    key = ("stretch", a, b)
    if key not in course.memo:
        course.memo[key] = tuple(_simplified(course.xy[a:b]))
    return list(course.memo[key])


def _simplified(xy: np.ndarray) -> list[Waypoint]:
    import shapely

    if len(xy) < 3:
        return []
    from balancebot.planner_service.mission.shaped_waypoints import WAYPOINT_TOLERANCE_M

    line = shapely.simplify(shapely.LineString(xy), WAYPOINT_TOLERANCE_M)
    return [Waypoint(float(x), float(y)) for x, y in list(line.coords)[1:-1]]
