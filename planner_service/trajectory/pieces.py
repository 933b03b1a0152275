"""Timed pieces of a trajectory and their sampling every ``dt``.

A piece knows its ``duration`` (s) and, for local times ``tau`` in [0, duration], the unicycle
state ``[x, y, theta, v, omega]`` (m, m, rad, m/s, rad/s). Three kinds: a rotation in place
and a straight segment, each with a trapezoidal (or triangular) speed profile, and a
:class:`PathPiece`, a dense path with a speed at each node and constant acceleration between
nodes (``v²`` linear in arc length, as the forward-backward pass and TOPP-RA produce it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from balancebot.interface.trajectory import Trajectory, from_rows
from balancebot.model.limits import DriveLimits
from balancebot.planner_service.trajectory.path import PathGeometry


class Piece(Protocol):
    @property
    def duration(self) -> float: ...

    def sample(self, tau: np.ndarray) -> np.ndarray:
        """(len(tau), 5) states ``[x, y, theta, v, omega]`` at local times ``tau``."""
        ...


@dataclass(frozen=True)
class Trapezoid:
    """Rest-to-rest motion over ``distance`` (≥ 0) with bounded speed, acceleration, braking."""

    distance: float
    top: float
    accel: float
    decel: float

    @property
    def peak(self) -> float:
        """Highest speed reached: ``top``, or less when the distance is too short (triangle)."""
        a, d = self.accel, self.decel
        return min(self.top, math.sqrt(2.0 * self.distance * a * d / (a + d)))

    @property
    def phases(self) -> tuple[float, float, float]:
        """Durations of the speeding-up, cruising and braking phases, s."""
        p = self.peak
        if p <= 0.0:
            return 0.0, 0.0, 0.0
        cruise = self.distance - p * p / (2.0 * self.accel) - p * p / (2.0 * self.decel)
        return p / self.accel, max(cruise, 0.0) / p, p / self.decel

    @property
    def duration(self) -> float:
        return sum(self.phases)

    def at(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(position, speed) at local times ``tau``."""
        t1, t2, t3 = self.phases
        p, a, d = self.peak, self.accel, self.decel
        tau = np.clip(np.asarray(tau, dtype=float), 0.0, t1 + t2 + t3)
        rest = np.maximum(t1 + t2 + t3 - tau, 0.0)
        pos = np.where(
            tau < t1,
            0.5 * a * tau**2,
            np.where(tau < t1 + t2, p * t1 / 2 + p * (tau - t1), self.distance - 0.5 * d * rest**2),
        )
        speed = np.where(tau < t1, a * tau, np.where(tau < t1 + t2, p, d * rest))
        return pos, speed


@dataclass(frozen=True)
class Rotation:
    """A turn in place by ``angle`` rad (signed) from heading ``theta0`` at ``(x, y)``."""

    x: float
    y: float
    theta0: float
    angle: float
    limits: DriveLimits

    @property
    def profile(self) -> Trapezoid:
        lim = self.limits
        # Each wheel's rim runs at omega b/2: the rim bound caps the yaw rate too.
        top = min(lim.yaw_rate_rps, lim.wheel_speed_mps / (0.5 * lim.wheel_base_m))
        return Trapezoid(abs(self.angle), top, lim.yaw_accel_rps2, lim.yaw_accel_rps2)

    @property
    def duration(self) -> float:
        return self.profile.duration

    def sample(self, tau: np.ndarray) -> np.ndarray:
        turned, rate = self.profile.at(tau)
        sign = math.copysign(1.0, self.angle)
        zeros = np.zeros_like(turned)
        return np.column_stack(
            [zeros + self.x, zeros + self.y, self.theta0 + sign * turned, zeros, sign * rate]
        )


@dataclass(frozen=True)
class Straight:
    """A straight drive of ``length`` m from ``(x, y)`` along ``heading``, rest to rest."""

    x: float
    y: float
    heading: float
    length: float
    limits: DriveLimits

    @property
    def profile(self) -> Trapezoid:
        lim = self.limits
        return Trapezoid(self.length, lim.wheel_speed_mps, lim.accel_mps2, lim.decel_mps2)

    @property
    def duration(self) -> float:
        return self.profile.duration

    def sample(self, tau: np.ndarray) -> np.ndarray:
        pos, speed = self.profile.at(tau)
        c, s = math.cos(self.heading), math.sin(self.heading)
        zeros = np.zeros_like(pos)
        return np.column_stack(
            [self.x + c * pos, self.y + s * pos, zeros + self.heading, speed, zeros]
        )


@dataclass(frozen=True, eq=False)
class PathPiece:
    """A dense path driven at node speeds ``v`` (m/s), constant acceleration between nodes."""

    geometry: PathGeometry
    v: np.ndarray
    t: np.ndarray
    """(n,) time at each node, s, from 0."""

    @classmethod
    def of(cls, geometry: PathGeometry, v: np.ndarray) -> PathPiece:
        """The piece of node speeds ``v``; no two adjacent nodes may both be at rest."""
        v = np.maximum(np.asarray(v, dtype=float), 0.0)
        pair = v[1:] + v[:-1]
        if np.any(pair <= 0.0):
            raise ValueError("two adjacent nodes at rest: the path would never be driven")
        dt = 2.0 * np.diff(geometry.s) / pair
        return cls(geometry, v, np.concatenate([[0.0], np.cumsum(dt)]))

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def scaled(self, factor: float) -> PathPiece:
        """The same path ``factor`` (≥ 1) times slower: every limit is still met."""
        return replace(self, v=self.v / factor, t=self.t * factor)

    def sample(self, tau: np.ndarray) -> np.ndarray:
        g, v, t = self.geometry, self.v, self.t
        i = np.clip(np.searchsorted(t, tau, side="right") - 1, 0, len(t) - 2)
        ds = np.diff(g.s)[i]
        accel = (v[i + 1] ** 2 - v[i] ** 2) / (2.0 * ds)
        local = np.clip(tau - t[i], 0.0, t[i + 1] - t[i])
        along = np.clip(v[i] * local + 0.5 * accel * local**2, 0.0, ds)
        speed = np.maximum(v[i] + accel * local, 0.0)
        u = along / ds
        xy = g.xy[i] + u[:, None] * (g.xy[i + 1] - g.xy[i])
        theta = g.theta[i] + u * (g.theta[i + 1] - g.theta[i])
        return np.column_stack([xy, theta, speed, g.kappa[i] * speed])


def sample_pieces(pieces: Sequence[Piece], dt: float, limits: DriveLimits) -> Trajectory:
    """The trajectory driving ``pieces`` in turn, sampled every ``dt`` seconds.

    The last sample is the first at or after the end, at rest where the last piece ends (so the
    duration is a whole number of ``dt``).
    """
    if not pieces:
        raise ValueError("nothing to sample: no pieces")
    ends = np.cumsum([p.duration for p in pieces])
    starts = ends - [p.duration for p in pieces]
    n = math.ceil(ends[-1] / dt - 1e-9) + 1
    times = np.arange(n) * dt
    which = np.minimum(np.searchsorted(ends, times, side="right"), len(pieces) - 1)
    states = np.empty((n, 5))
    for j, piece in enumerate(pieces):
        mask = which == j
        if mask.any():
            states[mask] = piece.sample(np.minimum(times[mask] - starts[j], piece.duration))
    states[times >= ends[-1] - 1e-12, 3:] = 0.0
    rows = np.column_stack([times, states])
    return from_rows(rows, dt, limits)
