"""The arena and the plan as ``foxglove.SceneUpdate`` objects (JSON form), built from plain data.

Input is the ``NS/robot/plan`` message of docs/interface.md, "Live view": the resolved ``scenario``
(as
``balancebot scenario show --json`` prints it) and the ``plan`` (waypoints, and a
``trajectory`` with columns ``t, x, y, theta, v, omega`` when the planner timed it).
Foxglove's pitfalls are handled here once: every colour carries its alpha, every quaternion its
``w``; entity ids are stable (a new message replaces the entity) and lifetimes 0 (forever).
Units: metres, radians; times ``{"sec", "nsec"}``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence

from balancebot.interface.topics import ROBOT_FRAME, WORLD_FRAME

LINE_STRIP, LINE_LOOP, LINE_LIST = 0, 1, 2
POST_HEIGHT_M = 0.3
ROBOT_HEIGHT_M = 0.35
PLAN_Z_M = 0.005
MAX_PLAN_POINTS = 2000
"""A timed plan is drawn through at most this many of its samples."""

WALL = (0.55, 0.55, 0.6, 1.0)
POST = (0.15, 0.15, 0.2, 1.0)
CLOSED = (0.9, 0.2, 0.2, 1.0)
OPEN = (0.2, 0.75, 0.3, 1.0)
OBSTACLE = (0.6, 0.4, 0.25, 1.0)
TEXT = (1.0, 1.0, 1.0, 1.0)
PATH = (0.2, 0.5, 1.0, 1.0)
ROBOT = (1.0, 0.6, 0.1, 0.6)
SPEED_STOPS = ((0.0, (0.2, 0.3, 1.0)), (0.5, (0.2, 0.9, 0.3)), (1.0, (1.0, 0.2, 0.15)))
"""Speed colour map: slowest blue, middle green, fastest red (fractions of the top speed)."""


def stamp(ns: int) -> dict:
    """A Foxglove time from nanoseconds."""
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def color(rgba: Sequence[float]) -> dict:
    r, g, b, a = rgba
    return {"r": r, "g": g, "b": b, "a": a}


def yaw_quaternion(theta: float) -> dict:
    return {"x": 0.0, "y": 0.0, "z": math.sin(theta / 2.0), "w": math.cos(theta / 2.0)}


def pose(x: float = 0.0, y: float = 0.0, z: float = 0.0, theta: float = 0.0) -> dict:
    return {"position": {"x": x, "y": y, "z": z}, "orientation": yaw_quaternion(theta)}


def point(x: float, y: float, z: float = 0.0) -> dict:
    return {"x": x, "y": y, "z": z}


def entity(entity_id: str, ns: int, *, frame: str = WORLD_FRAME, **primitives) -> dict:
    """A scene entity that lives until replaced; ``primitives`` are lists by kind (lines ...)."""
    return {
        "timestamp": stamp(ns),
        "frame_id": frame,
        "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": frame != WORLD_FRAME,
        "metadata": [],
        **primitives,
    }


def line(kind: int, points: Iterable[dict], rgba, thickness: float, colors=None) -> dict:
    out = {
        "type": kind,
        "pose": pose(),
        "thickness": thickness,
        "scale_invariant": False,
        "points": list(points),
        "color": color(rgba),
        "colors": [] if colors is None else [color(c) for c in colors],
        "indices": [],
    }
    return out


def cylinder(x: float, y: float, diameter: float, height: float, rgba) -> dict:
    return {
        "pose": pose(x, y, height / 2.0),
        "size": {"x": diameter, "y": diameter, "z": height},
        "bottom_scale": 1.0,
        "top_scale": 1.0,
        "color": color(rgba),
    }


def arrow(x: float, y: float, theta: float, length: float, rgba, z: float = 0.02) -> dict:
    return {
        "pose": pose(x, y, z, theta),
        "shaft_length": 0.7 * length,
        "shaft_diameter": 0.02,
        "head_length": 0.3 * length,
        "head_diameter": 0.05,
        "color": color(rgba),
    }


def text(x: float, y: float, words: str, z: float = POST_HEIGHT_M + 0.05) -> dict:
    return {
        "pose": pose(x, y, z),
        "billboard": True,
        "font_size": 14.0,
        "scale_invariant": True,
        "color": color(TEXT),
        "text": words,
    }


def arena_scene(scenario: dict, open_gates: int, ns: int) -> dict:
    """The arena's walls, obstacles, posts and gates, and the robot's body in ``base_link``.

    The first ``open_gates`` gates are drawn open (green), the rest closed (red); each has its
    order and name over its centre and an arrow along its direction of passage.
    """
    a = scenario["arena"]
    corners = [(a["xmin"], a["ymin"]), (a["xmax"], a["ymin"]), (a["xmax"], a["ymax"])]
    corners.append((a["xmin"], a["ymax"]))
    entities = [
        entity("arena", ns, lines=[line(LINE_LOOP, (point(x, y) for x, y in corners), WALL, 0.02)])
    ]
    entities += [_obstacle(i, ob, ns) for i, ob in enumerate(scenario.get("obstacles", []))]
    entities += [
        _gate(i, gate, i < open_gates, ns) for i, gate in enumerate(scenario.get("gates", []))
    ]
    entities.append(robot_body(scenario["robot"]["max_width"], ns))
    return {"deletions": [], "entities": entities}


def _gate(index: int, gate: dict, is_open: bool, ns: int) -> dict:
    left, right, radius = gate["left"], gate["right"], gate["post_radius"]
    (cx, cy), (nx, ny) = gate["center"], gate["normal"]
    ends = [point(*left, 0.05), point(*right, 0.05)]
    bar = line(LINE_LIST, ends, OPEN if is_open else CLOSED, 0.02)
    return entity(
        f"gate/{gate['name']}",
        ns,
        cylinders=[cylinder(*p, 2.0 * radius, POST_HEIGHT_M, POST) for p in (left, right)],
        lines=[bar],
        arrows=[arrow(cx, cy, math.atan2(ny, nx), max(0.1, 0.5 * gate["width"]), TEXT)],
        texts=[text(cx, cy, f"{index + 1} {gate['name']}")],
        metadata=[{"key": "state", "value": "open" if is_open else "closed"}],
    )


def _obstacle(index: int, obstacle: dict, ns: int) -> dict:
    if "circle" in obstacle:
        c = obstacle["circle"]
        shape = {"cylinders": [cylinder(*c["center"], 2.0 * c["radius"], 0.1, OBSTACLE)]}
    else:
        ring = (point(x, y, 0.05) for x, y in obstacle["polygon"])
        shape = {"lines": [line(LINE_LOOP, ring, OBSTACLE, 0.02)]}
    return entity(f"obstacle/{index}", ns, **shape)


def robot_body(width_m: float, ns: int) -> dict:
    """The footprint (a disk of the robot's width) and its heading, fixed to ``base_link``."""
    diameter = max(width_m, 0.05)
    return entity(
        "robot",
        ns,
        frame=ROBOT_FRAME,
        cylinders=[cylinder(0.0, 0.0, diameter, ROBOT_HEIGHT_M, ROBOT)],
        arrows=[arrow(0.0, 0.0, 0.0, diameter, ROBOT, z=ROBOT_HEIGHT_M + 0.02)],
    )


def plan_scene(plan: dict | None, ns: int) -> dict:
    """The plan's path: the timed trajectory coloured by planned speed when it has one, else
    the waypoints' polyline in one colour; no plan (manual driving) deletes the path."""
    if plan is None:
        return {"deletions": [{"timestamp": stamp(ns), "type": 0, "id": "plan"}], "entities": []}
    samples = trajectory_xyv(plan)
    if samples:
        top = max(v for _, _, v in samples)
        colors = [speed_color(v, top) for _, _, v in samples]
        path = line(LINE_STRIP, (point(x, y, PLAN_Z_M) for x, y, _ in samples), PATH, 0.02, colors)
    else:
        points = (point(w["x"], w["y"], PLAN_Z_M) for w in plan.get("waypoints", []))
        path = line(LINE_STRIP, points, PATH, 0.02)
    return {"deletions": [], "entities": [entity("plan", ns, lines=[path])]}


def trajectory_xyv(plan: dict) -> list[tuple[float, float, float]]:
    """(x, y, |v|) of the plan's trajectory samples, thinned to :data:`MAX_PLAN_POINTS`;
    empty without a usable trajectory."""
    trajectory = plan.get("trajectory")
    if not isinstance(trajectory, dict):
        return []
    columns, samples = trajectory.get("columns"), trajectory.get("samples")
    if not isinstance(columns, list) or not isinstance(samples, list):
        return []
    try:
        ix, iy, iv = (columns.index(name) for name in ("x", "y", "v"))
        step = max(1, math.ceil(len(samples) / MAX_PLAN_POINTS))
        rows = samples[::step]
        if samples and rows[-1] is not samples[-1]:
            rows.append(samples[-1])
        return [(float(r[ix]), float(r[iy]), abs(float(r[iv]))) for r in rows]
    except (ValueError, TypeError, IndexError):
        return []


def speed_color(v: float, top: float) -> tuple[float, float, float, float]:
    """The colour map :data:`SPEED_STOPS` at ``v / top`` (clamped to [0, 1])."""
    f = 0.0 if top <= 0.0 else min(1.0, max(0.0, v / top))
    for (f0, c0), (f1, c1) in itertools.pairwise(SPEED_STOPS):
        if f <= f1:
            u = (f - f0) / (f1 - f0)
            return (*(a + u * (b - a) for a, b in zip(c0, c1, strict=True)), 1.0)
    return (*SPEED_STOPS[-1][1], 1.0)
