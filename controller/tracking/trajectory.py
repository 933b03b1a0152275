"""Trajectory tracking: drive a timed trajectory (docs/interface.md, "Timed trajectories") at the
speed it was planned.

The reference comes from the trajectory at a reference time ``tau``, not from the clock: each
period ``tau`` advances by ``dt * rate``, and ``rate`` drops below 1 when the robot falls
behind its reference (along-track error over ``slack_m``), so a robot that cannot keep up slows
the whole reference down instead of cutting across to catch it. ``rate`` changes no faster than
``rate_accel``, which keeps the reference's own acceleration within the robot's (a resumed
trajectory starts at ``rate`` 0 and ramps up: it may resume anywhere, even mid-bend). A
command the collision monitor cuts slows ``rate`` by the same share (``guard_share``, set by the
loop), so that the reference waits for a robot held back in a narrow gate.

On the reference ``(x_r, y_r, theta_r, v_r, omega_r)`` the commands are Kanayama's tracking law
(Kanayama et al., ICRA 1990) on the errors in the robot's frame::

    v     = v_r cos(e_theta) + k_x e_x
    omega = omega_r + v_r (g² k_y e_y + g k_theta sin(e_theta))

The gains act per metre driven: the cross-track error decays as ``e'' + k_theta e' + k_y e = 0``
in arc length, so its natural frequency in time, ``v_r sqrt(k_y)``, falls with the speed, and a
slow robot steers out an error over the same 30 cm as a fast one: far too long for a gate that
leaves 7 mm a side after a hairpin. Below ``lateral_bandwidth_rps / sqrt(k_y)`` (0.9 m/s) both
lateral gains grow by ``g = lateral_bandwidth_rps / (v_r sqrt(k_y))`` (``k_y g²``,
``k_theta g``: the same damping, a time-domain frequency kept at ``lateral_bandwidth_rps``),
down to ``bandwidth_floor_mps``.

Plus the feed-forward a balancing robot needs: it accelerates by leaning, and it must lean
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

RESUME_WINDOW_S = 5.0
"""Seconds of a trajectory without a repeat block that a resume searches for the robot."""
WAYPOINT_NEAR_M = 0.05
"""A waypoint lies this close to its trajectory: nearer than any other lap's pass of it."""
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
    max_correction_mps: bound on the along-track feedback ``k_x e_x``, m/s (a robot resumed
        0.5 m off its path would otherwise be sent 1 m/s at once; the runner slews it too).
    lateral_bandwidth_rps: the least natural frequency of the cross-track error in time, rad/s
        (0: none, Kanayama's gains at every speed; module docstring). 5: at 6 the kinematic
        plant's 0.1 s lag made the loop ring (seed-gates-x10 driven in 11.4 s for 8.4 planned).
    bandwidth_floor_mps: reference speed below which the gains no longer grow, m/s (the
        cross-track error cannot be steered out without driving: at rest the gains vanish).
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
    max_correction_mps: float = 0.5
    lateral_bandwidth_rps: float = 5.0
    bandwidth_floor_mps: float = 0.05


@dataclass(frozen=True, eq=False)
class TimedTrack:
    """A trajectory prepared for tracking, once, off the control loop (its arrays are shared
    by every tracker built on it, so building one after a hold costs nothing that grows with
    the plan). Build it with :func:`prepare_track`.

    t: sample times from 0, s. xy: positions, m. theta: headings unwrapped, rad. v, omega:
    speeds, m/s and rad/s. accel: planned acceleration, m/s^2. waypoint_times: the plan
    waypoints' times on it in driving order, s. search_rows: how many rows a resume searches
    for the robot (one lap of the repeat block, else ``RESUME_WINDOW_S`` of samples).
    """

    t: np.ndarray
    xy: np.ndarray
    theta: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    accel: np.ndarray
    waypoint_times: np.ndarray
    search_rows: int
    rows: np.ndarray
    """The rows as given (t, x, y, theta wrapped, v, omega)."""

    @property
    def duration(self) -> float:
        return float(self.t[-1])


def prepare_track(
    samples: np.ndarray,
    waypoints: Sequence[tuple[float, float]] = (),
    *,
    lap_rows: int | None = None,
    times: Sequence[float] | None = None,
) -> TimedTrack:
    """The :class:`TimedTrack` of rows ``t, x, y, theta, v, omega`` (evenly timed): the times
    of ``waypoints`` on it (:func:`waypoint_times`, searched a lap of ``lap_rows`` at a time),
    or ``times`` as given. Work that grows with the plan: call it off the control loop."""
    rows = np.asarray(samples, dtype=float)
    if rows.ndim != 2 or rows.shape[1] != 6 or len(rows) < 2:
        raise ValueError("a trajectory needs at least two rows of t, x, y, theta, v, omega")
    t = rows[:, 0] - rows[0, 0]
    if times is None:
        times = waypoint_times(rows, waypoints, window_rows=lap_rows)
    dt = float(t[1] - t[0])
    window = lap_rows if lap_rows else math.ceil(RESUME_WINDOW_S / dt)
    return TimedTrack(
        t=t,
        xy=rows[:, 1:3].copy(),
        theta=np.unwrap(rows[:, 3]),
        v=rows[:, 4].copy(),
        omega=rows[:, 5].copy(),
        accel=np.gradient(rows[:, 4], t),
        waypoint_times=np.asarray(times, dtype=float),
        search_rows=int(min(len(t), window)),
        rows=rows,
    )


class TrajectoryTracker:
    """Follows a :class:`TimedTrack` (or samples ``t, x, y, theta, v, omega``, rows evenly
    timed, prepared here) from reference time ``start_tau``; the track's waypoint times give
    ``reached``."""

    def __init__(
        self,
        track: TimedTrack | np.ndarray,
        params: TrajectoryParams | None = None,
        *,
        waypoint_times: Sequence[float] = (),
        start_tau: float = 0.0,
        start_rate: float = 1.0,
    ) -> None:
        if not isinstance(track, TimedTrack):
            track = prepare_track(track, times=waypoint_times)
        self.track = track
        self.params = params if params is not None else TrajectoryParams()
        self._t, self._xy, self._theta = track.t, track.xy, track.theta
        self._v, self._omega, self._accel = track.v, track.omega, track.accel
        self._waypoint_times = track.waypoint_times
        self.duration = track.duration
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
        self.guard_share = 1.0
        """The share of the last command's speed the collision monitor let through (the loop
        sets it): the reference slows by it, so that a robot the monitor holds back in a narrow
        gate does not fall behind its reference, then cut the next bend to catch it up."""
        self._overtime = 0.0
        self.done = False
        self.at_goal = False
        """Done within ``goal_tolerance_m`` of the end (not merely by ``overtime_s``)."""

    @classmethod
    def resumed_at(
        cls,
        track: TimedTrack | np.ndarray,
        pose: PoseTuple,
        after_tau: float,
        params: TrajectoryParams | None = None,
        *,
        waypoint_times: Sequence[float] = (),
    ) -> TrajectoryTracker:
        """A tracker that picks the trajectory up where ``pose`` is nearest to it, searched in
        the track's ``search_rows`` from ``after_tau`` on (one lap: bounded however long the
        plan), starting at rest and ramping up (after a hold)."""
        if not isinstance(track, TimedTrack):
            track = prepare_track(track, times=waypoint_times)
        t, xy = track.t, track.xy
        lo = min(int(np.searchsorted(t, after_tau - 1e-9)), len(t) - 1)
        hi = min(len(t), lo + track.search_rows + 1)
        d = np.hypot(xy[lo:hi, 0] - pose[0], xy[lo:hi, 1] - pose[1])
        tau = float(t[lo + int(np.argmin(d))])
        return cls(track, params, start_tau=tau, start_rate=0.0)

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
        bound = p.max_correction_mps
        correction = max(-bound, min(bound, p.k_x * ex))
        v = vr * math.cos(eth) + correction
        g = self._lateral_gain(vr)
        omega = wr + vr * (g * g * p.k_y * ey + g * p.k_theta * math.sin(eth))
        self.pitch_offset = self._lean(self.tau + p.lean_lead_s)
        if self.done:
            v, omega, self.pitch_offset = correction, p.k_theta * math.sin(eth), 0.0
        return v, omega

    def _lateral_gain(self, vr: float) -> float:
        """The factor ``g`` on the lateral gains at reference speed ``vr`` (module docstring)."""
        p = self.params
        if p.lateral_bandwidth_rps <= 0.0:
            return 1.0
        speed = max(abs(vr), p.bandwidth_floor_mps)
        return max(1.0, p.lateral_bandwidth_rps / (speed * math.sqrt(p.k_y)))

    def _advance(self, dt: float, lag: float, xy: tuple[float, float]) -> None:
        p = self.params
        wanted = 1.0 - p.slow_gain * max(0.0, lag - p.slack_m)
        wanted = min(self.rate_cap, 1.0, max(0.0, wanted))
        if self.guard_share < 1.0:
            wanted = min(wanted, self.rate * self.guard_share)
        step = p.rate_accel * dt
        self.rate = min(self.rate + step, max(self.rate - step, wanted))
        self.tau = min(self.duration, self.tau + dt * self.rate)
        if self.tau >= self.duration - 1e-9:
            self._overtime += dt
            end = self._xy[-1]
            close = math.hypot(xy[0] - end[0], xy[1] - end[1]) <= p.goal_tolerance_m
            self.at_goal = self.at_goal or (close and not self.done)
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
    samples: np.ndarray,
    waypoints: Sequence[tuple[float, float]],
    after_s: float = 0.0,
    window_rows: int | None = None,
) -> list[float]:
    """Each waypoint's time on the trajectory, from ``after_s`` on: the first approach to it
    at or after the previous waypoint's (waypoints come in driving order, so a path that
    crosses itself, or a lap driven again, is no trouble). With ``window_rows`` (a lap) each
    waypoint is looked for in that many rows on from the previous one's, a monotone window
    (widened to the rest only when nothing in it comes within ``WAYPOINT_NEAR_M``)."""
    rows = np.asarray(samples, dtype=float)
    t, xy = rows[:, 0] - rows[0, 0], rows[:, 1:3]
    times, start = [], min(int(np.searchsorted(t, after_s - 1e-9)), len(t) - 1)
    previous = None
    for point in waypoints:
        if previous is not None and math.dist(point, previous) < WAYPOINT_NEAR_M:
            start = _leave(xy, start, point, window_rows)  # the same point again: a lap later
        start = _first_approach(xy, start, point, window_rows)
        times.append(float(t[start]))
        previous = point
    return times


def _leave(xy: np.ndarray, start: int, point, window: int | None) -> int:
    """The first index from ``start`` on where the path is ``WAYPOINT_NEAR_M`` from ``point``
    (``start`` if it never gets that far again)."""
    stop = len(xy) if window is None else min(len(xy), start + window + 1)
    d = np.hypot(xy[start:stop, 0] - point[0], xy[start:stop, 1] - point[1])
    away = np.flatnonzero(d > WAYPOINT_NEAR_M)
    if len(away):
        return start + int(away[0])
    return start if stop == len(xy) else _leave(xy, start, point, None)


def _first_approach(xy: np.ndarray, start: int, point, window: int | None) -> int:
    """Index, from ``start`` on, of the first approach to ``point``: the first local minimum
    of the distance within 2 cm of the least one (in ``window`` rows, if that finds it)."""
    n = len(xy)
    stop = n if window is None else min(n, start + window + 1)
    d = np.hypot(xy[start:stop, 0] - point[0], xy[start:stop, 1] - point[1])
    if stop < n and d.min() > WAYPOINT_NEAR_M:
        return _first_approach(xy, start, point, None)
    i = int(np.flatnonzero(d <= d.min() + 0.02)[0])
    while start + i + 1 < n:
        if i + 1 >= len(d):  # still closing in at the window's end: look on
            d = np.hypot(xy[start:, 0] - point[0], xy[start:, 1] - point[1])
        if d[i + 1] > d[i]:
            break
        i += 1
    return start + i
