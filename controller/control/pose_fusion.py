"""The pose the controller steers by: odometry fused with an external pose (motion capture).

An extended Kalman filter over (x, y, theta) whose process model is the odometry itself: each
control period the odometry's motion since the last period (its local increment: forward,
sideways, turn, from the encoders and the gyro as the odometry combines them) moves the
estimate, and the covariance grows with the distance rolled, the angle turned and the time
passed. A motion-capture sample is a direct measurement of the whole state.

Latency. A sample stamped ``t_s`` reports where the robot *was*. The filter keeps
:attr:`FusionParams.history_s` of its past states with the increments between them; the sample
corrects the state at ``t_s`` (an increment straddling ``t_s`` is split there, exactly on SE(2)),
and the increments since are replayed on the corrected state. A sample older than the history
is dropped (counted ``late``); one stamped after the newest odometry is applied to the newest
state.

Outliers. The innovation's squared Mahalanobis distance against its covariance is gated
(:attr:`FusionParams.gate`, chi-square with 3 degrees of freedom); a sample beyond it is
rejected. Odometry's covariance grows while no sample is accepted, so the gate widens on its
own after a dropout. Should the filter have drifted beyond any doubt (a sample run of
``reacquire_after`` rejections in a row: a single outlier never makes a run), it re-initialises
at the capture system's pose.

Dropout. Without samples the estimate goes on by odometry; :attr:`PoseFusion.source` is
``"fused"`` while a sample was accepted within ``timeout_s``, else ``"odometry"``.

Pure numpy (it runs on the robot). Angles: the estimate's theta is unwrapped like the
odometry's (laps accumulate); innovations are wrapped to [-pi, pi).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from balancebot.geometry.angles import wrap_angle
from balancebot.interface.mocap import MocapSample

ODOMETRY = "odometry"
FUSED = "fused"


@dataclass(frozen=True)
class FusionParams:
    """What the filter believes about odometry and the capture system.

    sigma_distance: odometry's distance and sideways error, m per sqrt(m) rolled.
    sigma_turn: odometry's heading error, rad per sqrt(rad) turned.
    sigma_drift_xy: position random walk while balancing, m per sqrt(s).
    sigma_drift_theta: heading random walk (gyro drift), rad per sqrt(s).
    sigma_xy: the capture system's position error, m.
    sigma_theta: the capture system's heading error, rad.
    gate: squared Mahalanobis distance beyond which a sample is an outlier (16.27: chi-square,
        3 degrees of freedom, p = 0.999).
    reacquire_after: rejected samples in a row after which the filter restarts at the capture
        system's pose.
    timeout_s: seconds after the last accepted sample when the source falls back to odometry.
    history_s: seconds of past states kept for late samples.
    initial_sigma_xy: start pose uncertainty, m.
    initial_sigma_theta: start heading uncertainty, rad.
    """

    sigma_distance: float = 0.01
    sigma_turn: float = 0.02
    sigma_drift_xy: float = 0.002
    sigma_drift_theta: float = 0.002
    sigma_xy: float = 0.002
    sigma_theta: float = 0.01
    gate: float = 16.27
    reacquire_after: int = 12
    timeout_s: float = 0.25
    history_s: float = 1.0
    initial_sigma_xy: float = 0.02
    initial_sigma_theta: float = 0.05

    def __post_init__(self) -> None:
        for name in ("sigma_xy", "sigma_theta", "gate", "timeout_s", "history_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be positive and finite, got {value!r}")
        if self.reacquire_after < 1:
            raise ValueError("reacquire_after must be at least 1")


@dataclass
class FusionStats:
    """What became of the samples: accepted, rejected (outliers), late, re-initialisations."""

    accepted: int = 0
    rejected: int = 0
    late: int = 0
    reacquired: int = 0

    def to_json(self) -> dict:
        return {
            "accepted": self.accepted,
            "rejected": self.rejected,
            "late": self.late,
            "reacquired": self.reacquired,
        }


Vector = tuple[float, float, float]
Matrix = tuple[Vector, Vector, Vector]
"""3 x 3, by rows. Plain floats: numpy's per-call overhead is larger than these products."""


def _diag(a: float, b: float, c: float) -> Matrix:
    return ((a, 0.0, 0.0), (0.0, b, 0.0), (0.0, 0.0, c))


def _add(A: Matrix, B: Matrix) -> Matrix:
    (a0, a1, a2), (a3, a4, a5), (a6, a7, a8) = A
    (b0, b1, b2), (b3, b4, b5), (b6, b7, b8) = B
    return ((a0 + b0, a1 + b1, a2 + b2), (a3 + b3, a4 + b4, a5 + b5), (a6 + b6, a7 + b7, a8 + b8))


def _matmul(A: Matrix, B: Matrix) -> Matrix:
    (b0, b1, b2), (b3, b4, b5), (b6, b7, b8) = B
    return tuple(
        (r0 * b0 + r1 * b3 + r2 * b6, r0 * b1 + r1 * b4 + r2 * b7, r0 * b2 + r1 * b5 + r2 * b8)
        for r0, r1, r2 in A
    )  # type: ignore[return-value]


def _apply(A: Matrix, v: Vector) -> Vector:
    v0, v1, v2 = v
    (a0, a1, a2), (a3, a4, a5), (a6, a7, a8) = A
    return (a0 * v0 + a1 * v1 + a2 * v2, a3 * v0 + a4 * v1 + a5 * v2, a6 * v0 + a7 * v1 + a8 * v2)


def _inverse(A: Matrix) -> Matrix:
    """The inverse of an invertible 3 x 3 matrix, by cofactors."""
    (a, b, c), (d, e, f), (g, h, i) = A
    co = (e * i - f * h, c * h - b * i, b * f - c * e)
    det = a * co[0] + d * co[1] + g * co[2]
    return (
        (co[0] / det, co[1] / det, co[2] / det),
        ((f * g - d * i) / det, (a * i - c * g) / det, (c * d - a * f) / det),
        ((d * h - e * g) / det, (b * g - a * h) / det, (a * e - b * d) / det),
    )


def _minus_symmetric(A: Matrix, B: Matrix) -> Matrix:
    """A - B, made exactly symmetric (its rounding would otherwise accumulate)."""
    (a0, a1, a2), (a3, a4, a5), (a6, a7, a8) = A
    (b0, b1, b2), (b3, b4, b5), (b6, b7, b8) = B
    xy = 0.5 * (a1 + a3 - b1 - b3)
    xt = 0.5 * (a2 + a6 - b2 - b6)
    yt = 0.5 * (a5 + a7 - b5 - b7)
    return ((a0 - b0, xy, xt), (xy, a4 - b4, yt), (xt, yt, a8 - b8))


class _Entry:
    """The state at ``t`` and the odometry increment (local dx, dy, dtheta) that led to it."""

    __slots__ = ("P", "dt", "inc", "t", "x")

    def __init__(self, t: float, dt: float, inc: Vector, x: Vector, P: Matrix):
        self.t, self.dt, self.inc, self.x, self.P = t, dt, inc, x, P


def local_increment(before: Vector, after: Vector) -> Vector:
    """The motion from pose ``before`` to ``after`` in ``before``'s frame: (dx, dy, dtheta)."""
    c, s = math.cos(before[2]), math.sin(before[2])
    dx, dy = after[0] - before[0], after[1] - before[1]
    return (c * dx + s * dy, -s * dx + c * dy, after[2] - before[2])


def split_increment(inc: Vector, f: float) -> tuple[Vector, Vector]:
    """``inc`` as two increments, the first a fraction ``f`` of it, composing back exactly."""
    first = (f * inc[0], f * inc[1], f * inc[2])
    c, s = math.cos(first[2]), math.sin(first[2])
    rx, ry = inc[0] - first[0], inc[1] - first[1]
    return first, (c * rx + s * ry, -s * rx + c * ry, inc[2] - first[2])


class PoseFusion:
    """The EKF of the module docstring. Feed it :meth:`advance` every period with the odometry
    pose, and :meth:`add` with each capture sample; read :attr:`pose` and :attr:`source`."""

    def __init__(self, params: FusionParams | None = None, pose=(0.0, 0.0, 0.0), t: float = 0.0):
        self.params = params if params is not None else FusionParams()
        p = self.params
        self._R = _diag(p.sigma_xy**2, p.sigma_xy**2, p.sigma_theta**2)
        self.reset(pose, t)

    def reset(self, pose=(0.0, 0.0, 0.0), t: float = 0.0) -> None:
        """Start at ``pose`` at time ``t`` (s) with the initial uncertainty; no odometry yet."""
        p = self.params
        P = _diag(p.initial_sigma_xy**2, p.initial_sigma_xy**2, p.initial_sigma_theta**2)
        x = (float(pose[0]), float(pose[1]), float(pose[2]))
        self._history: list[_Entry] = [_Entry(float(t), 0.0, (0.0, 0.0, 0.0), x, P)]
        self._odometry: Vector | None = None
        self._last_fix = -math.inf
        self._rejected_run = 0
        self.stats = FusionStats()
        self.disagreement_m: float | None = None
        """How far the last sample was from the estimate (at its time), m; None before one."""
        self.disagrees = False
        """The last sample was rejected: the pose steered by disagrees with capture."""

    # ----- reading ------------------------------------------------------------------------------

    @property
    def t(self) -> float:
        return self._history[-1].t

    @property
    def pose(self) -> Vector:
        return self._history[-1].x

    @property
    def covariance(self) -> np.ndarray:
        return np.array(self._history[-1].P)

    @property
    def source(self) -> str:
        """``"fused"`` while samples are being accepted, else ``"odometry"``."""
        return FUSED if self.t - self._last_fix <= self.params.timeout_s else ODOMETRY

    # ----- odometry -----------------------------------------------------------------------------

    def advance(self, t: float, odometry: Vector) -> None:
        """The odometry's pose at time ``t`` (s): move the estimate by its motion since the last
        call (the first call only records it)."""
        odometry = (float(odometry[0]), float(odometry[1]), float(odometry[2]))
        history = self._history
        last = history[-1]
        if self._odometry is None or t <= last.t:
            self._odometry = odometry
            return
        inc = local_increment(self._odometry, odometry)
        self._odometry = odometry
        dt = t - last.t
        history.append(_Entry(float(t), dt, inc, *self._predict(last.x, last.P, inc, dt)))
        horizon = t - self.params.history_s
        if len(history) > 2 and history[1].t < horizon:
            keep = next(k for k in range(1, len(history)) if history[k].t >= horizon)
            del history[: keep - 1]

    def _predict(self, x: Vector, P: Matrix, inc: Vector, dt: float) -> tuple[Vector, Matrix]:
        """The state moved by ``inc`` over ``dt``: x' = x (+) inc, P' = F P F^T + Q."""
        p = self.params
        c, s = math.cos(x[2]), math.sin(x[2])
        dx, dy, dth = inc
        moved = (x[0] + c * dx - s * dy, x[1] + s * dx + c * dy, x[2] + dth)
        # F = [[1, 0, a], [0, 1, b], [0, 0, 1]]: the motion's lever arm on a heading error.
        a, b = -s * dx - c * dy, c * dx - s * dy
        q_xy = p.sigma_distance**2 * math.hypot(dx, dy) + p.sigma_drift_xy**2 * dt
        q_theta = p.sigma_turn**2 * abs(dth) + p.sigma_drift_theta**2 * dt
        # Q is isotropic in the plane, so rotating the local noise into the world changes nothing.
        (xx, xy, xt), (_, yy, yt), (_, _, tt) = P
        pxt, pyt = xt + a * tt, yt + b * tt
        pxy = xy + a * yt + b * pxt
        return moved, (
            (xx + a * xt + a * pxt + q_xy, pxy, pxt),
            (pxy, yy + b * yt + b * pyt + q_xy, pyt),
            (pxt, pyt, tt + q_theta),
        )

    # ----- capture samples ----------------------------------------------------------------------

    def add(self, sample: MocapSample) -> bool:
        """Fuse one capture sample; True when it was accepted (see the module docstring)."""
        values = (sample.t, sample.x, sample.y, sample.theta)
        if not all(math.isfinite(v) for v in values):
            self.stats.rejected += 1
            return False
        k = self._entry_at(sample.t)
        if k is None:
            self.stats.late += 1
            return False
        entry = self._history[k]
        x = entry.x
        nu = (sample.x - x[0], sample.y - x[1], wrap_angle(sample.theta - x[2]))
        S_inv = _inverse(_add(entry.P, self._R))
        w = _apply(S_inv, nu)
        d2 = nu[0] * w[0] + nu[1] * w[1] + nu[2] * w[2]
        self.disagreement_m = math.hypot(nu[0], nu[1])
        self.disagrees = d2 > self.params.gate
        if self.disagrees:
            self.stats.rejected += 1
            self._rejected_run += 1
            if self._rejected_run < self.params.reacquire_after:
                return False
            self.disagrees = False  # a real jump (a skid, a shove): capture is believed
            entry.x, entry.P = (x[0] + nu[0], x[1] + nu[1], x[2] + nu[2]), self._R
            self.stats.reacquired += 1
        else:
            K = _matmul(entry.P, S_inv)
            dx = _apply(K, nu)
            entry.x = (x[0] + dx[0], x[1] + dx[1], x[2] + dx[2])
            entry.P = _minus_symmetric(entry.P, _matmul(K, entry.P))
            self.stats.accepted += 1
        self._rejected_run = 0
        self._replay(k)
        self._last_fix = self.t
        return True

    def _entry_at(self, t: float) -> int | None:
        """Index of the entry at time ``t``, splitting the increment that straddles it; None when
        ``t`` is older than the history."""
        history = self._history
        if t >= history[-1].t:
            return len(history) - 1
        if t < history[0].t:
            return None
        k = len(history) - 1
        while history[k].t > t:
            k -= 1
        before = history[k]
        if t - before.t <= 1e-9:
            return k
        after = history[k + 1]
        first, rest = split_increment(after.inc, (t - before.t) / (after.t - before.t))
        x, P = self._predict(before.x, before.P, first, t - before.t)
        history.insert(k + 1, _Entry(t, t - before.t, first, x, P))
        after.inc, after.dt = rest, after.t - t
        return k + 1

    def _replay(self, k: int) -> None:
        """Recompute every state after entry ``k`` from it, with the same increments."""
        history = self._history
        for j in range(k + 1, len(history)):
            entry, before = history[j], history[j - 1]
            entry.x, entry.P = self._predict(before.x, before.P, entry.inc, entry.dt)
