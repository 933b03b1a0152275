"""Regulated pure pursuit (Nav2; Macenski et al. 2023), the smooth alternative to RTR.

The robot chases a lookahead point on the polyline, at arc length ``s + l`` past its projection
``s``; the curvature to it is ``kappa = 2 y / d^2`` (``y`` its lateral offset in the robot frame,
``d`` its distance), and ``omega = v kappa``. As in Nav2:

- the lookahead scales with speed: ``l = clamp(v lookahead_time, min_lookahead, max_lookahead)``;
- the linear speed is regulated by curvature: below ``regulated_min_radius`` it scales with the
  turning radius, ``v *= (1 / |kappa|) / regulated_min_radius``;
- approaching a stop it slows down, never below ``min_approach_speed``; Nav2 scales linearly
  with the remaining distance, here the speed is capped at ``sqrt(2 approach_decel d)``, the
  speed from which a constant deceleration stops in the distance ``d`` left before the stop's
  tolerance circle (a linear ramp would make the final approach exponential, and slow). The
  same braking law anticipates bends: each vertex gets the curvature-regulated speed of its
  turning radius (turn angle over the adjacent segments), and the speed allowed at ``s`` is
  ``sqrt(v_i^2 + 2 approach_decel (s_i - s))`` for the vertices ``i`` ahead. A balancer must
  lean back to brake, so slowing only once the lookahead sees the bend comes too late;
- when the lookahead point is more than ``rotate_threshold`` off the robot's heading it rotates
  on the spot first (Nav2's rotate-to-heading).

Two additions for gate paths, which run close to the posts:

- the lookahead never passes a vertex where the path turns by more than ``corner_angle`` (the
  report's 0.5 rad turning threshold): the robot drives to it and turns there. The projection
  is bounded by that vertex too, which keeps it on the right lap where a path crosses itself;
- the lookahead point is pulled back until every path vertex between the robot and it lies
  within ``max_cut`` of the straight chord to it, so a bend made of many gentle vertices (an arc
  around a post) is followed to within about ``max_cut`` instead of being cut.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from balancebot.controller.control.pid import SlewLimiter
from balancebot.geometry.angles import wrap_angle

Point = tuple[float, float]
PoseTuple = tuple[float, float, float]


@dataclass(frozen=True)
class PursuitParams:
    """Regulated-pure-pursuit settings (Nav2's defaults where they apply).

    desired_speed: cruise speed, m/s.
    lookahead_time: lookahead = speed x this, seconds (Nav2: 1.5).
    min_lookahead, max_lookahead: lookahead clamp, metres (Nav2: 0.3, 0.9).
    regulated_min_radius: below this turning radius the speed is scaled down, metres (Nav2 0.9).
    approach_decel: deceleration the approach to a stop is planned with, m/s^2.
    min_approach_speed: floor of the approach speed, m/s (Nav2: 0.05).
    rotate_threshold: heading error beyond which it rotates on the spot, radians.
    rotate_gain: turning rate per radian of heading error while rotating, 1/s.
    max_turn_rate: turning-velocity limit, rad/s (Nav2's rotate_to_heading speed is 1.8).
    max_accel: slew limit of the linear-velocity reference, m/s^2.
    max_turn_accel: slew limit of the turning-velocity reference, rad/s^2.
    corner_angle: path vertices turning more than this are driven to and turned at, radians.
    goal_tolerance: a stop (the goal or a sharp corner) is reached within this distance, metres.
    max_cut: largest distance a path vertex may lie off the chord to the lookahead point, m.
    arrive_speed: with a measured speed given, rotation on the spot waits until the robot is
        slower than this, m/s.
    """

    desired_speed: float = 0.6
    lookahead_time: float = 1.5
    min_lookahead: float = 0.3
    max_lookahead: float = 0.9
    regulated_min_radius: float = 0.9
    approach_decel: float = 0.8
    min_approach_speed: float = 0.05
    rotate_threshold: float = 0.6
    rotate_gain: float = 6.0
    max_turn_rate: float = 3.0
    max_accel: float = 1.0
    max_turn_accel: float = 10.0
    corner_angle: float = 0.5
    goal_tolerance: float = 0.03
    max_cut: float = 0.01
    arrive_speed: float = 0.1


def _vertex_speeds(points: np.ndarray, stops: list[int], params: PursuitParams) -> np.ndarray:
    """Speed allowed at each vertex: 0 at stops, curvature-regulated at bends, then braking."""
    n = len(points)
    speeds = np.full(n, params.desired_speed)
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    for i in range(1, n - 1):
        a, b = points[i] - points[i - 1], points[i + 1] - points[i]
        turn = abs(wrap_angle(math.atan2(b[1], b[0]) - math.atan2(a[1], a[0])))
        if turn > 1e-6:
            radius = 0.5 * (seg[i - 1] + seg[i]) / turn
            speeds[i] = params.desired_speed * min(1.0, radius / params.regulated_min_radius)
    speeds[stops] = 0.0
    for i in range(n - 2, -1, -1):
        reachable = math.sqrt(speeds[i + 1] ** 2 + 2.0 * params.approach_decel * seg[i])
        speeds[i] = min(speeds[i], reachable)
    return speeds


def _stops(points: np.ndarray, corner_angle: float) -> list[int]:
    """Indices of the vertices the robot must stop at: sharp corners and the end."""
    stops = []
    for i in range(1, len(points) - 1):
        a = points[i] - points[i - 1]
        b = points[i + 1] - points[i]
        turn = abs(wrap_angle(math.atan2(b[1], b[0]) - math.atan2(a[1], a[0])))
        if turn > corner_angle:
            stops.append(i)
    stops.append(len(points) - 1)
    return stops


class PurePursuitTracker:
    """Follows a polyline. ``step(dt, pose)`` returns ``(v_ref, omega_ref)``."""

    def __init__(self, path: Sequence[Point], params: PursuitParams):
        pts = np.asarray(path, dtype=float)
        keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9])
        pts = pts[keep]
        if len(pts) < 2:
            raise ValueError("pure pursuit needs a path of at least two distinct points")
        self.points = pts
        self.params = params
        self._s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        self._stops = _stops(pts, params.corner_angle)
        self._vertex_speed = _vertex_speeds(pts, self._stops, params)
        self._stop = 0
        self.progress = 0.0
        self._v = SlewLimiter(params.max_accel)
        self._omega = SlewLimiter(params.max_turn_accel)
        self.done = False

    @property
    def length(self) -> float:
        """Path length, metres."""
        return float(self._s[-1])

    @property
    def reached(self) -> int:
        """How many path vertices (after the first) the projection has passed."""
        return int(np.searchsorted(self._s, self.progress + 1e-9, side="right")) - 1

    def _point_at(self, s: float) -> np.ndarray:
        i = int(np.clip(np.searchsorted(self._s, s, side="right") - 1, 0, len(self._s) - 2))
        seg = self._s[i + 1] - self._s[i]
        f = 0.0 if seg <= 0.0 else (s - self._s[i]) / seg
        return self.points[i] + f * (self.points[i + 1] - self.points[i])

    def _bounded_target(self, xy: np.ndarray, s_target: float) -> np.ndarray:
        """The lookahead point at ``s_target``, pulled back to keep the chord near the path."""
        target = self._point_at(s_target)
        first = int(np.searchsorted(self._s, self.progress, side="right"))
        for _ in range(len(self.points)):
            last = int(np.searchsorted(self._s, s_target, side="left"))
            inner = self.points[first:last]
            if len(inner) == 0:
                break
            chord = target - xy
            length_sq = float(np.dot(chord, chord))
            if length_sq < 1e-12:
                break
            f = np.clip((inner - xy) @ chord / length_sq, 0.0, 1.0)
            off = np.linalg.norm(inner - (xy + f[:, None] * chord), axis=1)
            worst = int(np.argmax(off))
            if off[worst] <= self.params.max_cut:
                break
            s_target = float(self._s[first + worst])
            target = self.points[first + worst]
        return target

    def _project(self, xy: np.ndarray, s_limit: float) -> float:
        """Arc length of the closest point, searched from the current progress up to s_limit."""
        first = max(0, int(np.searchsorted(self._s, self.progress, side="right")) - 1)
        last = int(np.searchsorted(self._s, s_limit, side="left"))
        best_s, best_d = self.progress, math.inf
        for i in range(first, min(last, len(self.points) - 1)):
            a, b = self.points[i], self.points[i + 1]
            ab = b - a
            f = float(np.clip(np.dot(xy - a, ab) / np.dot(ab, ab), 0.0, 1.0))
            d = float(np.linalg.norm(a + f * ab - xy))
            if d < best_d:
                best_d, best_s = d, self._s[i] + f * float(np.linalg.norm(ab))
        return max(self.progress, min(best_s, s_limit))

    def _speed_limit(self, s_stop: float) -> float:
        """The braking-law speed at the current progress (next vertex and the stop)."""
        p = self.params
        to_stop = max(s_stop - self.progress - p.goal_tolerance, 0.0)
        limit = math.sqrt(2.0 * p.approach_decel * to_stop)
        i = int(np.searchsorted(self._s, self.progress, side="right"))
        if i < len(self._s):
            to_vertex = self._s[i] - self.progress
            limit = min(
                limit, math.sqrt(self._vertex_speed[i] ** 2 + 2.0 * p.approach_decel * to_vertex)
            )
        return limit

    def _stop_reached(self, xy: np.ndarray, index: int) -> bool:
        """Within the tolerance of the stop, or just past it (an overshoot counts as arrival).

        Only once the progress along the path is near the stop: a closed course ends where it
        starts, and the robot standing on its end point at the start has not driven it.
        """
        if self._s[index] - self.progress > self.params.min_lookahead:
            return False
        tol = self.params.goal_tolerance
        offset = xy - self.points[index]
        distance = float(np.linalg.norm(offset))
        if distance < tol:
            return True
        incoming = self.points[index] - self.points[index - 1]
        return distance < 1.5 * tol and float(np.dot(offset, incoming)) > 0.0

    def _commands(self, pose: PoseTuple) -> tuple[float, float | None, float]:
        """(target speed, curvature to follow or None, turning rate when rotating on the spot)."""
        p = self.params
        x, y, theta = pose
        xy = np.array([x, y])
        stop_index = self._stops[self._stop]
        s_stop = float(self._s[stop_index])
        # Search a window ahead only: on a closed course the start is also the end.
        window = self.progress + 2.0 * p.max_lookahead
        self.progress = self._project(xy, min(s_stop, window))
        if self._stop_reached(xy, stop_index):
            if self._stop == len(self._stops) - 1:
                self.done = True
                self.progress = self.length
                return 0.0, None, 0.0
            self._stop += 1
            self.progress = s_stop
            return self._commands(pose)
        speed = max(self._v.value, 0.0)
        lookahead = min(max(speed * p.lookahead_time, p.min_lookahead), p.max_lookahead)
        target = self._bounded_target(xy, min(self.progress + lookahead, s_stop))
        dx, dy = target[0] - x, target[1] - y
        heading_error = wrap_angle(math.atan2(dy, dx) - theta)
        if abs(heading_error) > p.rotate_threshold:
            return 0.0, None, p.rotate_gain * heading_error
        lateral = -math.sin(theta) * dx + math.cos(theta) * dy
        curvature = 2.0 * lateral / max(dx * dx + dy * dy, 1e-12)
        v = p.desired_speed
        if abs(curvature) * p.regulated_min_radius > 1.0:
            v /= abs(curvature) * p.regulated_min_radius
        v = max(min(v, self._speed_limit(s_stop)), p.min_approach_speed)
        return v, curvature, 0.0

    def step(self, dt: float, pose: PoseTuple, speed: float | None = None) -> tuple[float, float]:
        """One period: the slew-limited, clamped ``(v_ref, omega_ref)`` for ``pose``.

        The turning rate is the curvature times the robot's measured forward ``speed`` (m/s)
        if given, else times the slew-limited speed reference: a balancer's speed lags its
        reference, and turning at the reference's rate would curve tighter than the path.
        """
        v_target, curvature, rotate = (0.0, None, 0.0) if self.done else self._commands(pose)
        v = self._v.step(dt, v_target)
        moving = v if speed is None else min(v, speed)
        if curvature is not None:
            omega = max(moving, 0.0) * curvature
        elif speed is not None and abs(speed) > self.params.arrive_speed:
            omega = 0.0  # still coasting: turning now would sweep an arc, so stop first
        else:
            omega = rotate
        limit = self.params.max_turn_rate
        omega = max(-limit, min(limit, omega))
        return v, self._omega.step(dt, omega)
