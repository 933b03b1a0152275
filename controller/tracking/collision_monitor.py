"""A collision monitor between the velocity commands and the cascade (Nav2's collision_monitor).

Nav2 checks the footprint, projected forward at the commanded velocity, against stop and
slow-down zones. Here the footprint is the scenario's disk of radius ``r``, and the projection
is exact: the unicycle's arc at the commanded ``(v, omega)``, out to the distance the robot
needs to stop from ``|v|`` (:meth:`MonitorParams.braking_distance`). The command is passed on
when that sweep keeps ``stop_margin_m`` from every obstacle; otherwise its speed is cut to the
largest one that can still stop before the first chord that does not (curvature kept, so the
path checked is the path driven), and to zero ("stop") when that is below ``min_speed_mps``.

Obstacles (:class:`MonitorObstacles`, built once from the scenario, numpy only): the posts and
circle obstacles as circles, the polygon obstacles' edges and the gates' bars as segments
(bars only while the caller says they are closed), and the arena's four walls.

Exactness. The arc is cut into chords of at most ``chord_m`` and ``chord_turn_rad`` of turn;
each chord's distance to each obstacle is exact (point-segment and segment-segment distances,
linear for walls), and the arc lies within the chord's sagitta of it, which is subtracted. So
when the monitor lets a speed through, no point of the swept footprint out to that speed's
braking distance comes closer than ``stop_margin_m`` (less two sagittas, < 0.2 mm) to an
obstacle it started farther from.

Moving away is never blocked: an obstacle already nearer than ``stop_margin_m`` (the robot
was pushed or overshot) only blocks a sweep that would bring the footprint nearer still; and a
turn on the spot sweeps nothing (the footprint is a disk), so ``v = 0`` always passes.

:class:`VelocityGuard` applies the verdicts with a mode (``on``, ``slow-only``: never below a
creep speed, ``off``) and lets a cut speed come back at a bounded acceleration, so releasing
the guard never steps the cascade's reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from balancebot.controller.tracking.monitor_obstacles import (
    MonitorObstacles,
)
from balancebot.model import margins

GUARD_MODES: tuple[str, ...] = ("on", "off", "slow-only")
STATES: tuple[str, ...] = ("clear", "slow", "stop")
OFF_PATH_M = 0.1
"""A robot farther than this from the path ahead is not following it: its arc is swept too."""
ROUNDING_M = 1e-9
"""Metres of rounding allowed when a sweep must not come nearer than the robot is now."""


@dataclass(frozen=True)
class MonitorParams:
    """How the monitor predicts and brakes.

    decel_mps2: braking deceleration the robot can hold, m/s²: the report robot's
        lean-limited braking, ``DriveLimits.decel_mps2`` of ``balancebot/model/limits.py`` (1.46),
        rounded down (a test keeps them together; that module is not imported here, so the
        per-period path stays free of the simulator's compiled motor model).
    reaction_s: seconds of travel at the commanded speed before the braking takes hold: a
        balancing robot must first roll forward to lean back (measured on the dynamic
        simulator: 0.24-0.28 s from 0.2 to 1.3 m/s).
    stop_margin_m: clearance the footprint keeps from every obstacle, m (at speed, when
        ``margin_per_speed_s`` is set).
    margin_floor_m, margin_per_speed_s: a margin that grows with the speed checked,
        ``min(stop_margin_m, margin_floor_m + margin_per_speed_s |v|)`` (m, and m per m/s):
        a robot creeping through a gate narrower than the margin at speed is let through
        (``balancebot/model/margins.py``); ``margin_per_speed_s`` 0 keeps ``stop_margin_m``.
    min_speed_mps: an allowed speed below this is a stop, m/s.
    chord_m: longest chord of the predicted arc, m.
    chord_turn_rad: most heading change along one chord, rad.
    max_chords: most chords per check (longer chords past it; their sagitta is accounted).
    """

    decel_mps2: float = margins.MONITOR_DECEL_MPS2
    reaction_s: float = margins.MONITOR_REACTION_S
    stop_margin_m: float = 0.03
    min_speed_mps: float = 0.02
    chord_m: float = 0.05
    chord_turn_rad: float = 0.1
    max_chords: int = 64
    margin_floor_m: float = 0.0
    margin_per_speed_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("decel_mps2", "chord_m", "chord_turn_rad"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be positive")
        for name in ("reaction_s", "stop_margin_m", "min_speed_mps", "margin_floor_m"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"{name} must be >= 0")
        if self.max_chords < 1:
            raise ValueError("max_chords must be at least 1")
        if not self.margin_per_speed_s >= 0.0:
            raise ValueError("margin_per_speed_s must be >= 0")

    def margin_at(self, speed: float) -> float:
        """The clearance kept when checking a command of ``speed`` (m/s), m."""
        if self.margin_per_speed_s == 0.0:
            return self.stop_margin_m
        grown = self.margin_floor_m + self.margin_per_speed_s * abs(speed)
        return min(self.stop_margin_m, grown)

    def braking_distance(self, speed: float) -> float:
        """Metres travelled from ``speed`` (m/s) until stopped: reaction, then braking."""
        return speed * self.reaction_s + speed * speed / (2.0 * self.decel_mps2)

    def allowed_speed(self, distance: float) -> float:
        """The largest speed, m/s, whose braking distance is ``distance`` (m) or less."""
        if distance <= 0.0:
            return 0.0
        a, t = self.decel_mps2, self.reaction_s
        return a * (math.sqrt(t * t + 2.0 * distance / a) - t)


@dataclass(frozen=True)
class Verdict:
    """What the monitor made of one command.

    state: ``clear`` (passed on), ``slow`` (speed cut), ``stop`` (translation stopped).
    scale: factor on the command, in [0, 1]. obstacle: the name of the obstacle that made it
    act (None when clear). clearance_m: the footprint's clearance now, m. free_m: how far
    along the predicted arc the sweep stays clear, m (the braking distance when clear).
    """

    state: str
    scale: float
    obstacle: str | None
    clearance_m: float
    free_m: float

    def to_json(self) -> dict:
        return {
            "state": self.state,
            "obstacle": self.obstacle,
            "clearance_m": _finite_or_none(self.clearance_m),
        }


def _finite_or_none(value: float) -> float | None:
    return value if math.isfinite(value) else None


def point_segment_distance(px, py, ax, ay, bx, by) -> np.ndarray:
    """Distance from points ``p`` to segments ``a b`` (numpy broadcasting), m."""
    dx, dy = bx - ax, by - ay
    length2 = np.maximum(dx * dx + dy * dy, 1e-300)  # a point segment: t is then clipped to 0
    t = np.clip(((px - ax) * dx + (py - ay) * dy) / length2, 0.0, 1.0)
    return np.hypot(px - ax - t * dx, py - ay - t * dy)


def arc_points(pose, direction: float, curvature: float, s: np.ndarray) -> np.ndarray:
    """Positions ``(len(s), 2)`` after driving arc lengths ``s`` (m) from ``pose`` with signed
    ``curvature`` (rad/m of signed travel), forward (``direction`` +1) or backward (-1)."""
    x, y, theta = pose
    out = np.empty((len(s), 2))
    sigma = direction * s
    if abs(curvature) < 1e-9:
        out[:, 0] = x + sigma * math.cos(theta)
        out[:, 1] = y + sigma * math.sin(theta)
        return out
    heading = theta + curvature * sigma
    out[:, 0] = x + (np.sin(heading) - math.sin(theta)) / curvature
    out[:, 1] = y - (np.cos(heading) - math.cos(theta)) / curvature
    return out


class CollisionMonitor:
    """Checks commands against ``obstacles``; see the module docstring. Stateless per call.

    The per-call work is a few dozen numpy operations on arrays of (chords x obstacles), with
    no culling (at these sizes numpy's cost is per operation, not per element), in squared
    distances (no square roots).
    """

    def __init__(self, obstacles: MonitorObstacles, params: MonitorParams | None = None) -> None:
        self.obstacles = obstacles
        self.params = params if params is not None else MonitorParams()
        ob = obstacles
        self._nc, self._ns = len(ob.circles), len(ob.segments)
        self._cx, self._cy = ob.circles[:, 0].copy(), ob.circles[:, 1].copy()
        self._ax, self._ay = ob.segments[:, 0].copy(), ob.segments[:, 1].copy()
        self._bx, self._by = ob.segments[:, 2].copy(), ob.segments[:, 3].copy()
        self._sdx, self._sdy = self._bx - self._ax, self._by - self._ay
        self._inv_len2 = 1.0 / np.maximum(self._sdx**2 + self._sdy**2, 1e-300)
        # Every point-like thing measured against a chord: circle centres, segment ends.
        self._qx = np.concatenate((self._cx, self._ax, self._bx))
        self._qy = np.concatenate((self._cy, self._ay, self._by))
        self._reach = np.concatenate((ob.circles[:, 2], ob.segments[:, 4])) + ob.radius
        self._stations = np.arange(self.params.max_chords + 1, dtype=float)
        self._masks: dict[bytes, np.ndarray] = {}
        self._all_closed = np.ones(ob.bar_count, dtype=bool)
        # A chord crossing a segment has an end within half its length of it: the end-point
        # distances then block it already, unless the footprint is thinner than that.
        self._needs_crossing_test = bool(len(self._reach)) and (
            0.5 * self.params.chord_m >= float(self._reach[self._nc :].min(initial=np.inf))
        )

    @property
    def names(self) -> tuple[str, ...]:
        return self.obstacles.names

    def _open_mask(self, bars_closed: np.ndarray | None) -> np.ndarray:
        """+inf for every open bar, 0 elsewhere (added to clearances), cached per pattern."""
        bars = self.obstacles.bar_count
        if bars_closed is None:
            bars_closed = self._all_closed
        key = bars_closed.tobytes() if isinstance(bars_closed, np.ndarray) else bytes(bars_closed)
        mask = self._masks.get(key)
        if mask is None:
            closed = np.asarray(bars_closed, dtype=bool).reshape(bars)
            mask = np.zeros(len(self._reach))
            mask[self._nc : self._nc + bars][~closed] = np.inf
            self._masks[key] = mask
        return mask

    def clearances(self, x: float, y: float, bars_closed: np.ndarray | None = None) -> np.ndarray:
        """The footprint's clearance at ``(x, y)`` from each obstacle (``names`` order), m;
        +inf for an open bar."""
        return self._clearances(x, y, self._open_mask(bars_closed))

    def path_clearances(self, points, bars_closed: np.ndarray | None = None) -> np.ndarray:
        """The footprint's least clearance at each of ``points`` ((n, 2) m) from every
        obstacle, m (one array operation: a path checked whole)."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        if not len(self._reach):
            return np.full(len(pts), np.inf)
        found = self._clearances(pts[:, :1], pts[:, 1:], self._open_mask(bars_closed))
        return found.min(axis=1)

    def _clearances(self, x, y, mask: np.ndarray) -> np.ndarray:
        circles = np.hypot(x - self._cx, y - self._cy)
        segments = point_segment_distance(x, y, self._ax, self._ay, self._bx, self._by)
        return np.concatenate((circles, segments), axis=-1) - self._reach + mask

    def check(
        self,
        pose,
        v: float,
        omega: float,
        bars_closed: np.ndarray | None = None,
        ahead: np.ndarray | None = None,
    ) -> Verdict:
        """The verdict on the command ``(v, omega)`` (m/s, rad/s) at ``pose`` (x, y, theta).

        ``bars_closed``: one flag per gate, True where its bar is an obstacle (None: all).
        ``ahead``: the path the robot is about to drive, ``(n, 2)`` m, when it follows one (a
        timed trajectory): swept instead of the commanded arc while the command follows it (the
        arc on a bend heads straight at what the path turns away from); a command that leaves
        it (reversing, or from farther than :data:`OFF_PATH_M`) has its arc swept as well, and
        the stricter verdict is kept.
        """
        verdict = self._check(pose, v, omega, bars_closed, ahead)
        p = self.params
        if verdict.state == "clear" or p.margin_per_speed_s == 0.0:
            return verdict
        # A margin that shrinks with speed: slower speeds, whose own margins are smaller, are
        # checked too (halving from where the margin stops growing), and the first that is
        # clear is passed (a creep through a gate narrower than the margin at speed).
        speed = abs(v)
        top = (p.stop_margin_m - p.margin_floor_m) / p.margin_per_speed_s
        slow = min(speed, top)
        while slow >= p.min_speed_mps and slow > speed * verdict.scale:
            k = slow / speed
            again = self._check(pose, v * k, omega * k, bars_closed, ahead)
            if again.state == "clear":
                return Verdict("slow", k, verdict.obstacle, verdict.clearance_m, again.free_m)
            slow *= 0.5
        return verdict

    def _check(self, pose, v, omega, bars_closed, ahead) -> Verdict:
        p = self.params
        mask = self._open_mask(bars_closed)
        c0 = self._clearances(pose[0], pose[1], mask)
        now = float(c0.min())
        speed = abs(v)
        if speed == 0.0 or not (math.isfinite(v) and math.isfinite(omega)):
            return Verdict("clear", 1.0, None, now, 0.0)
        reach = p.braking_distance(speed)
        margin = p.margin_at(speed)
        if now >= reach + margin:
            return Verdict("clear", 1.0, None, now, reach)
        verdict = None
        if ahead is not None and len(ahead):
            s, points = _along(pose, ahead, reach)
            verdict = self._sweep(speed, reach, margin, c0, mask, s, points, 0.0)
            if _follows(pose, v, ahead):
                return verdict
        curvature = omega / v
        s, sag = self._arc_stations(reach, curvature)
        points = arc_points(pose, math.copysign(1.0, v), curvature, s)
        arc = self._sweep(speed, reach, margin, c0, mask, s, points, sag)
        return arc if verdict is None else min(verdict, arc, key=_leniency)

    def _sweep(self, speed, reach, margin, c0, mask, s, points, sag) -> Verdict:
        """The verdict on driving ``points`` (arc lengths ``s``, chords within ``sag`` of the
        path) at ``speed`` (braking within ``reach``, keeping ``margin``) from clearances
        ``c0``."""
        p = self.params
        now = float(c0.min())
        floor = np.minimum(margin, c0 - sag - ROUNDING_M)
        blocked = self._blocked(points, floor + sag + self._reach - mask)
        rows = blocked.any(axis=1)
        if not rows.any():
            return Verdict("clear", 1.0, None, now, reach)
        k = int(rows.argmax())
        # Clearance changes at most as fast as the footprint moves: from the blocked chord's
        # start, the margin left there can still be driven.
        slack = self._clearances(points[k, 0], points[k, 1], mask) - floor
        free = float(s[k]) + min(float(s[k + 1] - s[k]), max(0.0, float(slack.min())))
        allowed = p.allowed_speed(free)
        if allowed >= speed:
            return Verdict("clear", 1.0, None, now, free)
        name = self.names[int(np.where(blocked[k], slack, np.inf).argmin())]
        if allowed < p.min_speed_mps:
            return Verdict("stop", 0.0, name, now, free)
        return Verdict("slow", allowed / speed, name, now, free)

    def _arc_stations(self, reach: float, curvature: float) -> tuple[np.ndarray, float]:
        """Arc lengths of the chords' ends, m, and the sagitta of one chord, m."""
        p = self.params
        length = reach
        step = p.chord_m
        k = abs(curvature)
        if k > 0.0:
            length = min(length, 2.0 * math.pi / k)  # past a full circle the sweep repeats
            step = min(step, p.chord_turn_rad / k)
        n = min(p.max_chords, max(1, math.ceil(length / step)))
        step = length / n
        sag = (1.0 - math.cos(0.5 * step * k)) / k if k > 0.0 else 0.0
        return self._stations[: n + 1] * step, sag

    def _blocked(self, points: np.ndarray, limit: np.ndarray) -> np.ndarray:
        """``(chords, obstacles)``: whether the centre's path along each chord of ``points``
        comes within ``limit`` (m, per obstacle) of the obstacle's circle centre or segment."""
        nc, ns = self._nc, self._ns
        sx, sy = points[:, 0:1], points[:, 1:2]
        px, py = sx[:-1], sy[:-1]
        dx, dy = sx[1:] - px, sy[1:] - py
        # Circle centres and segment ends to each chord.
        rx, ry = self._qx - px, self._qy - py
        t = (rx * dx + ry * dy) / np.maximum(dx * dx + dy * dy, 1e-300)
        np.clip(t, 0.0, 1.0, out=t)
        ex, ey = rx - t * dx, ry - t * dy
        to_chord = ex * ex + ey * ey
        # Chord ends to each segment, and whether a chord crosses a segment.
        ux, uy = sx - self._ax, sy - self._ay
        u = (ux * self._sdx + uy * self._sdy) * self._inv_len2
        np.clip(u, 0.0, 1.0, out=u)
        ex, ey = ux - u * self._sdx, uy - u * self._sdy
        to_segment = ex * ex + ey * ey
        segments = np.minimum(
            np.minimum(to_segment[:-1], to_segment[1:]),
            np.minimum(to_chord[:, nc : nc + ns], to_chord[:, nc + ns :]),
        )
        if self._needs_crossing_test:
            side = self._sdx * uy - self._sdy * ux
            o3 = dy * ux[:-1] - dx * uy[:-1]
            o4 = o3 + dx * self._sdy - dy * self._sdx
            segments[(side[:-1] * side[1:] < 0.0) & (o3 * o4 < 0.0)] = 0.0
        squared = np.concatenate((to_chord[:, :nc], segments), axis=1)
        # A limit at or below zero (or -inf: an open bar) blocks nothing.
        return squared < np.where(limit > 0.0, limit * limit, -1.0)


def _follows(pose, v: float, ahead: np.ndarray) -> bool:
    """Whether the command drives along ``ahead``: moving toward its next points, from within
    :data:`OFF_PATH_M` of it."""
    x, y, theta = pose
    first = np.asarray(ahead[0], dtype=float)
    if math.hypot(first[0] - x, first[1] - y) > OFF_PATH_M:
        return False
    far = np.asarray(ahead[min(len(ahead) - 1, 5)], dtype=float)
    direction = math.copysign(1.0, v) * np.array([math.cos(theta), math.sin(theta)])
    return float(np.dot(far - (x, y), direction)) > 0.0


def _leniency(verdict: Verdict) -> tuple[float, float]:
    """Orders verdicts from the strictest: the smaller scale, then the shorter free run."""
    return verdict.scale, verdict.free_m


def _along(pose, ahead: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """Arc lengths and points of the path from ``pose`` through ``ahead``, cut at ``reach``
    (extended straight on from its end if it is shorter)."""
    pts = np.vstack([np.asarray(pose[:2], dtype=float), np.asarray(ahead, dtype=float)])
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    if s[-1] < reach:
        end, before = pts[-1], pts[-2] if len(pts) > 1 else pts[-1] - (1.0, 0.0)
        step = end - before
        norm = float(np.hypot(*step)) or 1.0
        pts = np.vstack([pts, end + step / norm * (reach - s[-1])])
        s = np.append(s, reach)
    k = int(np.searchsorted(s, reach)) + 1
    return s[:k], pts[:k]


class VelocityGuard:
    """A :class:`CollisionMonitor` applied to a stream of commands, one per control period.

    mode: ``on`` (slow and stop), ``slow-only`` (slow, but never below ``creep_mps``) or
    ``off`` (commands pass untouched and unchecked). recovery_mps2: once the guard has cut a
    command, the speed it lets through grows by at most this, m/s², until it is the command's
    again (the cascade then sees a ramp, not a step).
    """

    def __init__(
        self,
        monitor: CollisionMonitor,
        mode: str = "on",
        recovery_mps2: float = 1.0,
        creep_mps: float = 0.1,
    ) -> None:
        if mode not in GUARD_MODES:
            raise ValueError(f"guard mode must be one of {GUARD_MODES}, got {mode!r}")
        self.monitor = monitor
        self.mode = mode
        self.recovery_mps2 = recovery_mps2
        self.creep_mps = creep_mps
        self.verdict = Verdict("clear", 1.0, None, math.inf, 0.0)
        self._out_speed = 0.0
        self._cut = False

    def step(
        self,
        dt: float,
        pose,
        v: float,
        omega: float,
        bars_closed: np.ndarray | None = None,
        ahead: np.ndarray | None = None,
    ) -> tuple[float, float]:
        """The command to pass on for ``(v, omega)`` at ``pose``; ``verdict`` says why."""
        if self.mode == "off":
            return v, omega
        verdict = self.monitor.check(pose, v, omega, bars_closed, ahead)
        speed = abs(v)
        limit = verdict.scale * speed
        if self.mode == "slow-only" and verdict.state != "clear":
            limit = max(limit, min(speed, self.creep_mps))
            verdict = Verdict(
                "slow", limit / speed, verdict.obstacle, verdict.clearance_m, verdict.free_m
            )
        if self._cut:
            limit = min(limit, self._out_speed + self.recovery_mps2 * dt)
        out = min(speed, limit)
        self._cut = out < speed
        self._out_speed = out
        if self._cut and verdict.state == "clear":
            # Released, still ramping back: the last obstacle is still the reason.
            verdict = Verdict(
                "slow", out / speed, self.verdict.obstacle, verdict.clearance_m, verdict.free_m
            )
        self.verdict = verdict
        if speed == 0.0:
            return v, omega
        ratio = out / speed
        return v * ratio, omega * ratio
