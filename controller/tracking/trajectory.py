"""Trajectory tracking: drive a timed trajectory (docs/interface.md, "Timed trajectories") at the
speed it was planned.

The reference comes from the trajectory at a reference time ``tau``, not from the clock: each
period ``tau`` advances by ``dt * rate``, and ``rate`` drops below 1 when the robot falls
behind its reference (along-track error over ``slack_m``), so a robot that cannot keep up slows
the whole reference down instead of cutting across to catch it. ``rate`` changes no faster than
``rate_accel``, which keeps the reference's own acceleration within the robot's (a resumed
trajectory starts at ``rate`` 0 and ramps up: it may resume anywhere, even mid-bend).

On the reference ``(x_r, y_r, theta_r, v_r, omega_r)`` the commands are Kanayama's tracking law
(Kanayama et al., ICRA 1990) on the errors in the robot's frame::

    v     = v_r cos(e_theta) + k_x e_x
    omega = omega_r + v_r (k_y e_y + k_theta sin(e_theta))

plus the feed-forward a balancing robot needs: it accelerates by leaning, and it must lean
*before* the speed changes (the wheels first roll back: non-minimum phase), so the pitch
set-point gets ``atan(a_r / g)`` of the acceleration planned ``lean_lead_s`` ahead.

Pure: numpy only (it runs on the robot).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from balancebot.geometry.angles import wrap_angle
from balancebot.model.params import GRAVITY

AHEAD_S = 2.0
"""Seconds of the trajectory ahead handed to the collision monitor: more than any braking
takes from the robot's top speed (1.3 m/s at 1.45 m/s^2, after 0.3 s of reaction: 1.2 s)."""
PoseTuple = tuple[float, float, float]


@dataclass(frozen=True)
class TrajectoryParams:
    """Trajectory-tracker settings.

    k_x: along-track gain, 1/s.
    k_y: cross-track gain, 1/m^2 (times v_r: rad/s per metre of cross-track error at 1 m/s).
    k_theta: heading gain, 1/m (times v_r).
    slack_m: along-track lag tolerated before the reference slows down, metres.
    slow_gain: rate lost per metre of lag beyond ``slack_m``, 1/m.
    rate_accel: how fast the reference's time rate may change, 1/s^2 (from 0 to full speed in
        1 / rate_accel seconds).
    lean_lead_s: the lean feed-forward uses the acceleration planned this far ahead, seconds.
    lean_gain: fraction of ``atan(a / g)`` fed forward (1: the steady-state lean).
    max_lean_rad: bound on the lean feed-forward, radians.
    goal_tolerance_m: the trajectory is done when its time has run out and the robot is this
        close to its end, metres (or ``overtime_s`` after its end, wherever it is).
    overtime_s: seconds after the trajectory's end at which it is done regardless.
    """

    k_x: float = 2.0
    k_y: float = 30.0
    k_theta: float = 6.0
    slack_m: float = 0.05
    slow_gain: float = 8.0
    rate_accel: float = 2.0
    lean_lead_s: float = 0.15
    lean_gain: float = 1.0
    max_lean_rad: float = 0.3
    goal_tolerance_m: float = 0.03
    overtime_s: float = 3.0


class TrajectoryTracker:
    """Follows samples ``t, x, y, theta, v, omega`` (rows, evenly timed) from reference time
    ``start_tau``; ``waypoint_times`` are the plan waypoints' times on it, for ``reached``."""

    def __init__(
        self,
        samples: np.ndarray,
        params: TrajectoryParams | None = None,
        *,
        waypoint_times: Sequence[float] = (),
        start_tau: float = 0.0,
        start_rate: float = 1.0,
    ) -> None:
        rows = np.asarray(samples, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != 6 or len(rows) < 2:
            raise ValueError("a trajectory needs at least two rows of t, x, y, theta, v, omega")
        self.params = params if params is not None else TrajectoryParams()
        self._t = rows[:, 0] - rows[0, 0]
        self._xy = rows[:, 1:3]
        self._theta = np.unwrap(rows[:, 3])
        self._v = rows[:, 4]
        self._omega = rows[:, 5]
        self._accel = np.gradient(self._v, self._t)
        self._waypoint_times = np.asarray(waypoint_times, dtype=float)
        self.duration = float(self._t[-1])
        self.tau = float(start_tau)
        self.rate = float(start_rate)
        self.pitch_offset = 0.0
        """Lean feed-forward of the last step, radians (forward positive)."""
        self.lag_m = 0.0
        """Along-track error of the last step: positive when the robot is behind, metres."""
        self.cross_track_m = 0.0
        self.rate_cap = 1.0
        """Upper bound on ``rate`` (1: as planned): a robot whose limits have fallen below the
        plan's (a sagging battery) drives the whole reference slower (time scaling)."""
        self._overtime = 0.0
        self.done = False

    @classmethod
    def resumed_at(
        cls,
        samples: np.ndarray,
        pose: PoseTuple,
        after_tau: float,
        params: TrajectoryParams | None = None,
        *,
        waypoint_times: Sequence[float] = (),
        window_s: float = 5.0,
    ) -> TrajectoryTracker:
        """A tracker that picks the trajectory up where ``pose`` is nearest to it (searched in
        ``window_s`` after ``after_tau``), starting at rest and ramping up (after a hold)."""
        rows = np.asarray(samples, dtype=float)
        t = rows[:, 0] - rows[0, 0]
        window = (t >= after_tau - 1e-9) & (t <= after_tau + window_s)
        candidates = np.flatnonzero(window) if window.any() else np.arange(len(rows))
        d = np.hypot(rows[candidates, 1] - pose[0], rows[candidates, 2] - pose[1])
        tau = float(t[candidates[int(np.argmin(d))]])
        return cls(rows, params, waypoint_times=waypoint_times, start_tau=tau, start_rate=0.0)

    @property
    def reached(self) -> int:
        """How many of the waypoints lie at or behind the reference time."""
        if self.done:
            return len(self._waypoint_times)
        return int(np.searchsorted(self._waypoint_times, self.tau + 1e-9, side="right"))

    def ahead(self, pose: PoseTuple, seconds: float = AHEAD_S) -> np.ndarray:
        """The path the robot at ``pose`` is about to drive, (n, 2) m: the trajectory's
        positions for ``seconds`` from the one nearest the robot (within a second of the
        reference time), so that a robot behind its reference is not swept across a bend."""
        lo = int(np.searchsorted(self._t, self.tau - 1.0))
        hi = int(np.searchsorted(self._t, self.tau + 1.0)) + 1
        d = np.hypot(self._xy[lo:hi, 0] - pose[0], self._xy[lo:hi, 1] - pose[1])
        i = lo + int(np.argmin(d)) if len(d) else lo
        j = int(np.searchsorted(self._t, self._t[min(i, len(self._t) - 1)] + seconds)) + 1
        return self._xy[i:j]

    def reference(self, tau: float) -> tuple[float, float, float, float, float]:
        """``x, y, theta, v, omega`` of the trajectory at time ``tau`` (linear between rows)."""
        t = self._t
        tau = min(max(tau, 0.0), self.duration)
        i = int(min(np.searchsorted(t, tau, side="right") - 1, len(t) - 2))
        f = (tau - t[i]) / (t[i + 1] - t[i])

        def lerp(a: np.ndarray) -> float:
            return float(a[i] + f * (a[i + 1] - a[i]))

        return (
            lerp(self._xy[:, 0]),
            lerp(self._xy[:, 1]),
            lerp(self._theta),
            lerp(self._v),
            lerp(self._omega),
        )

    def step(self, dt: float, pose: PoseTuple) -> tuple[float, float]:
        """One control period: ``(v_ref, omega_ref)``; also sets :attr:`pitch_offset`."""
        p = self.params
        x, y, theta = pose
        xr, yr, thr, vr, wr = self.reference(self.tau)
        c, s = math.cos(theta), math.sin(theta)
        ex = c * (xr - x) + s * (yr - y)
        ey = -s * (xr - x) + c * (yr - y)
        eth = wrap_angle(thr - theta)
        self.lag_m, self.cross_track_m = ex, ey
        self._advance(dt, ex, (x, y))
        vr, wr = vr * self.rate, wr * self.rate
        v = vr * math.cos(eth) + p.k_x * ex
        omega = wr + vr * (p.k_y * ey + p.k_theta * math.sin(eth))
        self.pitch_offset = self._lean(self.tau + p.lean_lead_s)
        if self.done:
            v, omega, self.pitch_offset = p.k_x * ex, p.k_theta * math.sin(eth), 0.0
        return v, omega

    def _advance(self, dt: float, lag: float, xy: tuple[float, float]) -> None:
        p = self.params
        wanted = 1.0 - p.slow_gain * max(0.0, lag - p.slack_m)
        wanted = min(self.rate_cap, 1.0, max(0.0, wanted))
        step = p.rate_accel * dt
        self.rate = min(self.rate + step, max(self.rate - step, wanted))
        self.tau = min(self.duration, self.tau + dt * self.rate)
        if self.tau >= self.duration - 1e-9:
            self._overtime += dt
            end = self._xy[-1]
            close = math.hypot(xy[0] - end[0], xy[1] - end[1]) <= p.goal_tolerance_m
            self.done = self.done or close or self._overtime >= p.overtime_s

    def _lean(self, tau: float) -> float:
        """The lean for the acceleration planned at ``tau``, scaled by the time rate."""
        p = self.params
        if tau >= self.duration:
            return 0.0
        accel = float(np.interp(tau, self._t, self._accel)) * self.rate**2
        lean = p.lean_gain * math.atan2(accel, GRAVITY)
        return max(-p.max_lean_rad, min(p.max_lean_rad, lean))


def waypoint_times(
    samples: np.ndarray, waypoints: Sequence[tuple[float, float]], after_s: float = 0.0
) -> list[float]:
    """Each waypoint's time on the trajectory, from ``after_s`` on: the nearest sample at or
    after the previous waypoint's (waypoints come in driving order, so a path that crosses
    itself, or a lap driven again, is no trouble)."""
    rows = np.asarray(samples, dtype=float)
    t, xy = rows[:, 0] - rows[0, 0], rows[:, 1:3]
    times, start = [], int(np.searchsorted(t, after_s - 1e-9))
    for wx, wy in waypoints:
        d = np.hypot(xy[start:, 0] - wx, xy[start:, 1] - wy)
        # The first approach, not the global nearest: a later lap passes the same point.
        near = np.flatnonzero(d <= d.min() + 0.02)
        i = int(near[0]) if len(near) else 0
        while i + 1 < len(d) and d[i + 1] <= d[i]:
            i += 1
        start += i
        times.append(float(t[start]))
    return times
