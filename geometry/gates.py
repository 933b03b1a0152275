"""Gate geometry: the report's eq. 15, corrected.

The report computes ``v = (left.y - right.y, right.x - left.x)`` and places the enter and exit
points at ``centre -/+ w_max * v / 2``. Two misprints: ``v`` is not normalised (so the standoff
scales with the gate's width), and ``y_exit`` uses ``v_x``. Here ``n = v / |v|``, and the standoff
``s`` is chosen so that the whole footprint is clear of the gate: a disk of radius ``r`` at
``centre - s n`` is clear of the gate line when ``s > r`` and of both posts when
``s >= r + post_radius`` (the post centres lie on the gate line), so

    s = r + post_radius + STANDOFF_MARGIN.

The report's ``w_max / 2`` equals ``r``: its footprint would touch the gate line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from balancebot.scenario.model import GateSpec, Point

STANDOFF_MARGIN = 0.02
"""Metres between the footprint at an enter/exit point and the nearest post or the gate line."""

BAR_HALF_THICKNESS = 0.001
"""Half the thickness, in metres, of a closed gate's bar (the segment between its post centres)."""


@dataclass(frozen=True)
class Gate:
    """A gate resolved for a footprint of radius ``robot_radius`` (all lengths in metres).

    ``width`` is the distance between post centres; ``clear_width`` the gap between the posts'
    surfaces; ``normal`` the unit direction of travel; ``tangent`` points from right to left.
    """

    name: str
    left: Point
    right: Point
    post_radius: float
    robot_radius: float
    center: Point
    normal: Point
    tangent: Point
    width: float
    clear_width: float
    standoff: float
    enter: Point
    exit: Point

    @property
    def required_clear_width(self) -> float:
        return required_clear_width(self.robot_radius)

    @property
    def passable(self) -> bool:
        return self.clear_width >= self.required_clear_width

    def to_json(self) -> dict:
        return {
            "name": self.name,
            "left": list(self.left),
            "right": list(self.right),
            "post_radius": self.post_radius,
            "center": list(self.center),
            "normal": list(self.normal),
            "width": self.width,
            "clear_width": self.clear_width,
            "standoff": self.standoff,
            "enter": list(self.enter),
            "exit": list(self.exit),
        }


def required_clear_width(robot_radius: float) -> float:
    """The gap between post surfaces a footprint of this radius needs: its diameter, in metres."""
    return 2.0 * robot_radius


def standoff(robot_radius: float, post_radius: float) -> float:
    """Distance in metres from the gate centre to its enter and exit points."""
    return robot_radius + post_radius + STANDOFF_MARGIN


def make_gate(spec: GateSpec, robot_radius: float) -> Gate:
    """Resolve a gate: centre, unit normal, widths, enter and exit points (eq. 15, corrected)."""
    (lx, ly), (rx, ry) = spec.left, spec.right
    cx, cy = (lx + rx) / 2.0, (ly + ry) / 2.0
    vx, vy = ly - ry, rx - lx
    width = math.hypot(vx, vy)
    if width == 0.0:
        raise ValueError(f"gate {spec.name!r}: its posts coincide")
    nx, ny = vx / width, vy / width
    s = standoff(robot_radius, spec.post_radius)
    return Gate(
        name=spec.name,
        left=(float(lx), float(ly)),
        right=(float(rx), float(ry)),
        post_radius=spec.post_radius,
        robot_radius=robot_radius,
        center=(cx, cy),
        normal=(nx, ny),
        tangent=(-ny, nx),
        width=width,
        clear_width=width - 2.0 * spec.post_radius,
        standoff=s,
        enter=(cx - s * nx, cy - s * ny),
        exit=(cx + s * nx, cy + s * ny),
    )


def line_crossings(xy, gate: Gate) -> list[tuple[int, int]]:
    """Where the polyline ``xy`` ((n, 2), m) crosses ``gate``'s line between its post centres:
    ``(step, direction)`` per crossing, ``step`` the segment ``xy[step] -> xy[step + 1]`` and
    ``direction`` +1 along the gate's normal, -1 against it (a wrong-way pass).

    Judged as the gate scorer judges a pose sequence (docs/interface.md, Gate scoring): a point
    exactly on the line keeps the side it had, and a change of side beyond a post is driving
    round the gate, not through it.
    """
    import numpy as np

    p = np.asarray(xy, dtype=float).reshape(-1, 2)
    if len(p) < 2:
        return []
    s = (p - gate.right) @ np.asarray(gate.normal)
    off = np.flatnonzero(s != 0.0)
    if len(off) < 2:
        return []
    a, b = off[:-1], off[1:]
    flips = np.flatnonzero(np.sign(s[a]) != np.sign(s[b]))
    out: list[tuple[int, int]] = []
    right, tangent = np.asarray(gate.right), np.subtract(gate.left, gate.right)
    for k in flips:
        i, j = int(a[k]), int(b[k])
        f = s[i] / (s[i] - s[j])
        point = p[i] + f * (p[j] - p[i])
        along = float((point - right) @ tangent) / gate.width**2
        if 0.0 <= along <= 1.0:
            out.append((j - 1, 1 if s[j] > 0.0 else -1))
    return out


def wrong_way_passes(xy, gates) -> list[tuple[str, int]]:
    """``(gate name, step)`` of every pass of the polyline ``xy`` against a gate's direction
    between its posts (:func:`line_crossings`), whether or not the gate was passed before:
    the gate rule forbids each one (docs/interface.md, Gate scoring)."""
    return [
        (gate.name, step)
        for gate in gates
        for step, direction in line_crossings(xy, gate)
        if direction < 0
    ]
