"""Shape a path for time, not only for length: the racing line inside its free corridor.

The time objective's elastic band (:mod:`.smoothing`) trades length for curvature at one fixed
turn radius and one fixed margin; what it does not see is the speed profile. Here, in the
manner of Kapania, Subosits & Gerdes (2016, "A sequential two-step algorithm for fast
generation of vehicle racing trajectories"), the path and its speed profile are alternated:

1. the path is timed (the forward-backward pass of :mod:`.timing`, the same the plan is timed
   with), which gives the speed ``v`` at every node;
2. each node may move along its normal within its *corridor*: as far as it stays
   :func:`margin` ``(v, κ)`` clear of every obstacle of its own set (posts, obstacles, walls
   and the bars of the gates it must not cross). The margin grows with speed and lateral
   acceleration (the tracker strays more there) and shrinks where the robot is slow, so a
   post turned slowly is hugged and a fast sweep keeps its room;
3. within the corridor, the lap time itself is minimised (L-BFGS-B) over the offsets, written
   as a cubic B-spline of :attr:`RacingOptions.knot_spacing_m` along the path (so the path
   stays smooth); the time's gradient is exact for the active set of the forward-backward
   pass (each node's speed is set by one speed cap and the accelerations between) and the
   caps' dependence on the offsets is taken by finite differences in groups of far-apart
   coefficients (each cap depends on the path only within a few centimetres);
4. steps 1-3 are repeated :attr:`RacingOptions.rounds` times (the corridor follows the new
   speeds); a round that does not lower the time ends the iteration.

The result is never slower than the path given (the caller keeps whichever is faster, and
verifies it exactly: this module only promises the nodes' clearance). A closed lap is timed
as a lap of a periodic mission (three copies timed, the middle one counted); an open path from
rest to rest, its ``fixed`` nodes held in place. Pure numpy and scipy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from balancebot.model.limits import DriveLimits
from balancebot.planner_service.trajectory.obstacles import Obstacles, distance
from balancebot.planner_service.trajectory.path import path_geometry
from balancebot.planner_service.trajectory.timing import (
    HEADING_SMOOTHING_M,
)


@dataclass(frozen=True)
class RacingOptions:
    """How the racing line is found (units in each field's docstring)."""

    margin_slow_m: float = 0.02
    """Clearance kept beyond the footprint where the robot is at rest, m."""
    margin_fast_m: float = 0.05
    """Clearance kept at the wheel-speed limit (or the lateral limit), m."""
    lateral_weight: float = 1.0
    """Weight of the lateral acceleration's share (``v² |κ|`` over the lateral limit) in the
    margin's growth beside the speed's (0: the speed alone)."""
    knot_spacing_m: tuple[float, ...] = (0.2, 0.1, 0.05)
    """Spacing of the offsets' B-spline knots along the path in each round, m: coarse first
    (a whole turn moves in or out), then finer (the curvature's detail)."""
    reach_m: float = 0.12
    """Farthest a node may move along its normal in one round, m."""
    iterations: int = 10
    """L-BFGS-B iterations per round."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.margin_slow_m <= self.margin_fast_m:
            raise ValueError("0 <= margin_slow_m <= margin_fast_m please")
        if not (self.reach_m > 0.0 and all(k > 0.0 for k in self.knot_spacing_m)):
            raise ValueError("reach_m and every knot_spacing_m must be positive")
        if self.iterations < 1:
            raise ValueError(f"iterations must be at least 1, got {self.iterations}")


PENALTY = 1e5
"""Weight of a corridor violation, s/m² (a 0.1 mm overshoot costs 1 ms)."""
STEP_M = 1e-4
"""Coefficient step of the finite differences, m."""
CORRIDOR_STEP_M = 0.01
"""Sampling of the normal rays the corridor is found on, m."""


def margin(v: np.ndarray, kappa: np.ndarray, limits: DriveLimits, options: RacingOptions):
    """The clearance beyond the footprint kept at speed ``v`` (m/s) on curvature ``kappa``
    (1/m), m: from :attr:`~RacingOptions.margin_slow_m` at rest to
    :attr:`~RacingOptions.margin_fast_m` at the wheel-speed limit or the lateral limit."""
    share = np.maximum(
        v / limits.wheel_speed_mps,
        options.lateral_weight * v * v * np.abs(kappa) / limits.lateral_accel_mps2,
    )
    grow = options.margin_fast_m - options.margin_slow_m
    return options.margin_slow_m + grow * np.clip(share, 0.0, 1.0)


@dataclass(frozen=True, eq=False)
class RacingLine:
    """The shaped path and what it was found with."""

    xy: np.ndarray
    """(n, 2) nodes, m, one for one with the path given (a closed path repeats its first)."""
    time_s: float
    """Its time: a lap's (closed) or rest to rest (open), s."""
    start_time_s: float
    """The same for the path given, s."""
    speeds: np.ndarray
    """(n,) node speeds of the timing, m/s."""
    margins: np.ndarray
    """(n,) the clearance beyond the footprint each node keeps at its speed, m."""
    rounds: int
    """Rounds that lowered the time."""


class _Caps:
    """The speed caps of a dense path as :func:`~.timing.speed_caps` takes them from
    :func:`~.path.path_geometry` (the same numbers), with their reverse-mode derivative with
    respect to the nodes (:meth:`back`). A closed path is given by its ``m`` distinct nodes and
    is periodic: its node ``i`` sits between its intervals ``i - 1`` and ``i``."""

    def __init__(self, p: np.ndarray, limits: DriveLimits, closed: bool) -> None:
        self.p, self.limits, self.closed = p, limits, closed
        d = (np.roll(p, -1, axis=0) - p) if closed else np.diff(p, axis=0)
        ds = np.hypot(d[:, 0], d[:, 1])
        phi = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
        if closed:
            wind = phi[-1] - phi[0] + _wrap(phi[0] - phi[-1])
            theta = 0.5 * (np.concatenate([[phi[-1] - wind], phi[:-1]]) + phi)
        else:
            wind = 0.0
            theta = np.concatenate([[phi[0]], 0.5 * (phi[:-1] + phi[1:]), [phi[-1]]])
        nodes = len(theta)
        sigma = HEADING_SMOOTHING_M / (ds.sum() / (len(ds) if closed else nodes - 1))
        half = min(math.ceil(3.0 * sigma), nodes - 1)
        kernel = np.exp(-0.5 * (np.arange(-half, half + 1) / sigma) ** 2)
        kernel /= kernel.sum()
        if closed:
            padded = np.concatenate([theta[nodes - half :] - wind, theta, theta[:half] + wind])
        else:
            head = 2.0 * theta[0] - theta[half:0:-1]
            tail = 2.0 * theta[-1] - theta[-2 : -half - 2 : -1]
            padded = np.concatenate([head, theta, tail])
        smooth = np.convolve(padded, kernel, mode="valid")
        ahead = np.append(smooth[1:], smooth[0] + wind) if closed else smooth[1:]
        kappa = (ahead - smooth[: len(ds)]) / ds
        k = np.maximum(np.abs(kappa), 1e-12)
        lim = limits
        hb = 0.5 * lim.wheel_base_m
        cand = np.vstack(
            [
                (lim.wheel_speed_mps / (1.0 + hb * k)) ** 2,
                lim.lateral_accel_mps2 / k,
                (lim.yaw_rate_rps / k) ** 2,
            ]
        )
        kind = np.argmin(cand, axis=0)
        cap2 = cand[kind, np.arange(len(k))]
        share = 0.5 * lim.yaw_accel_rps2 / k
        accel, decel = np.minimum(lim.accel_mps2, share), np.minimum(lim.decel_mps2, share)
        most = k * np.maximum(accel, decel)
        # Node caps: the lower of the two intervals' and the yaw acceleration's.
        if closed:
            before, after = np.roll(np.arange(len(ds)), 1), np.arange(len(ds))
        else:
            before, after = np.arange(0, nodes - 2), np.arange(1, nodes - 1)
        pick = np.where(cap2[before] <= cap2[after], before, after)
        span = 0.5 * (ds[before] + ds[after])
        jump = kappa[after] - kappa[before]
        rate = np.abs(jump) / span
        left = lim.yaw_accel_rps2 - np.maximum(most[before], most[after])
        with np.errstate(divide="ignore"):
            yaw2 = np.where(rate > 0.0, left / np.maximum(rate, 1e-300), np.inf)
        inner = np.minimum(cap2[pick], yaw2)
        self.cap2 = inner if closed else np.concatenate([[cap2[0]], inner, [cap2[-1]]])
        """Node caps squared, (m/s)²."""
        self.ds, self.kappa, self.accel, self.decel = ds, kappa, accel, decel
        # What the reverse pass needs.
        self._chords, self._half, self._kernel, self._k, self._kind = d, half, kernel, k, kind
        self._pick, self._before, self._after, self._span, self._jump = (
            pick,
            before,
            after,
            span,
            jump,
        )
        self._rate, self._yaw2, self._int2, self._most = rate, yaw2, cap2, most

    def back(self, g_cap2: np.ndarray, g_ds: np.ndarray) -> np.ndarray:
        """d(time)/d(nodes), (N, 2), from d(time)/d(cap²) at the nodes and d(time)/d(ds) per
        interval (the tangential bounds' own dependence on the curvature is left out)."""
        d, ds, half, kernel, k, kind = (
            self._chords,
            self.ds,
            self._half,
            self._kernel,
            self._k,
            self._kind,
        )
        pick, before, after, span, jump = (
            self._pick,
            self._before,
            self._after,
            self._span,
            self._jump,
        )
        rate, yaw2, cap2, most = self._rate, self._yaw2, self._int2, self._most
        accel, decel, nodes = self.accel, self.decel, len(self.cap2)
        lim, closed, kappa = self.limits, self.closed, self.kappa
        g_kappa = np.zeros(len(ds))
        g_ds = np.array(g_ds, dtype=float)
        g_int = np.zeros(len(ds))  # d/d(interval cap²)
        g_inner = g_cap2 if closed else g_cap2[1:-1]
        if not closed:
            g_int[0] += g_cap2[0]
            g_int[-1] += g_cap2[-1]
        by_yaw = yaw2 < cap2[pick]
        m = len(ds)
        g_int += np.bincount(pick, np.where(by_yaw, 0.0, g_inner), m)
        gy = np.where(by_yaw, g_inner, 0.0)
        # yaw2 = left / rate.
        safe = np.where(by_yaw & (rate > 0.0), rate, 1.0)
        g_left = np.where(by_yaw, gy / safe, 0.0)
        g_rate = np.where(by_yaw, -gy * np.where(by_yaw, yaw2, 0.0) / safe, 0.0)
        sgn = np.sign(jump)
        turn = g_rate * sgn / span
        stretch = -0.5 * g_rate * rate / span
        g_kappa += np.bincount(after, turn, m) - np.bincount(before, turn, m)
        g_ds += np.bincount(before, stretch, m) + np.bincount(after, stretch, m)
        # left = alpha - max(most_before, most_after); most = |kappa| a where a is a limit's.
        top = np.where(most[before] >= most[after], before, after)
        lin = np.maximum(accel, decel) < 0.5 * lim.yaw_accel_rps2 / k
        sk = np.sign(kappa)
        slope = np.where(lin, sk * np.maximum(accel, decel), 0.0)
        g_kappa -= np.bincount(top, g_left * slope[top], m)
        # Interval caps.
        hb = 0.5 * lim.wheel_base_m
        dcand = np.where(
            kind == 0,
            -2.0 * lim.wheel_speed_mps**2 * hb / (1.0 + hb * k) ** 3,
            np.where(kind == 1, -lim.lateral_accel_mps2 / k**2, -2.0 * lim.yaw_rate_rps**2 / k**3),
        )
        g_kappa += g_int * dcand * sk
        # kappa = (smooth_ahead - smooth) / ds.
        g_ds += -kappa / ds * g_kappa
        g_smooth = np.zeros(nodes)
        gk = g_kappa / ds
        if closed:
            g_smooth += -gk
            g_smooth += np.roll(gk, 1)
        else:
            g_smooth[:-1] -= gk
            g_smooth[1:] += gk
        g_pad = np.convolve(g_smooth, kernel, mode="full")
        g_theta = g_pad[half : half + nodes].copy()
        if closed:
            g_theta[nodes - half :] += g_pad[:half]
            g_theta[:half] += g_pad[half + nodes :]
        else:
            g_head, g_tail = g_pad[:half], g_pad[half + nodes :]
            g_theta[0] += 2.0 * g_head.sum()
            g_theta[half:0:-1] -= g_head
            g_theta[-1] += 2.0 * g_tail.sum()
            g_theta[-2 : -half - 2 : -1] -= g_tail
        # theta (nodes) from phi (chords).
        if closed:
            g_phi = 0.5 * g_theta + 0.5 * np.roll(g_theta, -1)
        else:
            g_phi = np.zeros(len(ds))
            g_phi[0] += g_theta[0]
            g_phi[-1] += g_theta[-1]
            g_phi[:-1] += 0.5 * g_theta[1:-1]
            g_phi[1:] += 0.5 * g_theta[1:-1]
        ds2 = ds * ds
        g_d = np.column_stack([-d[:, 1], d[:, 0]]) / ds2[:, None] * g_phi[:, None]
        g_d += d / ds[:, None] * g_ds[:, None]
        g_p = np.zeros_like(self.p)
        if closed:
            g_p += np.roll(g_d, 1, axis=0) - g_d
        else:
            g_p[1:] += g_d
            g_p[:-1] -= g_d
        return g_p


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class _Timing:
    """The time of a path, and its gradient with respect to the path's nodes for the
    forward-backward pass's active set (module docstring, step 3). ``xy``: (n, 2) nodes, a
    closed path's last its first."""

    def __init__(self, xy: np.ndarray, limits: DriveLimits, closed: bool) -> None:
        self.closed = closed
        self.caps = _Caps(xy[:-1] if closed else xy, limits, closed)
        c = self.caps
        m = len(c.ds)
        self.m = m
        copies = 3 if closed else 1
        ds, accel, decel = (np.tile(a, copies) for a in (c.ds, c.accel, c.decel))
        w = np.append(np.tile(c.cap2, copies), c.cap2[0]) if closed else c.cap2.copy()
        if not closed:
            w[0] = w[-1] = 0.0
        n = len(w)
        up = np.concatenate([[0.0], np.cumsum(2.0 * accel * ds)])
        down = np.concatenate([np.cumsum((2.0 * decel * ds)[::-1])[::-1], [0.0]])
        idx = np.arange(n)
        f_key = w - up
        f_run = np.minimum.accumulate(f_key)
        jf = np.maximum.accumulate(np.where(f_key <= f_run, idx, 0))
        b_key = (w - down)[::-1]
        b_run = np.minimum.accumulate(b_key)
        jb = (n - 1 - np.maximum.accumulate(np.where(b_key <= b_run, idx, 0)))[::-1]
        forward, backward = up + f_run, down + b_run[::-1]
        use_f = forward <= backward
        v = np.sqrt(np.maximum(np.minimum(forward, backward), 0.0))
        pair = np.maximum(v[:-1] + v[1:], 1e-9)
        counted = np.zeros(n - 1)
        lo = m if closed else 0
        counted[lo : lo + m] = 1.0
        self.time = float(np.sum(counted * 2.0 * ds / pair))
        self.v = v[lo : lo + m + 1]
        dv_pair = -counted * 2.0 * ds / pair**2
        dv = np.zeros(n)
        dv[:-1] += dv_pair
        dv[1:] += dv_pair
        g = np.where(v > 1e-6, dv / (2.0 * np.maximum(v, 1e-6)), 0.0)
        source = np.where(use_f, jf, jb)
        g_w = np.bincount(source, g, n)
        if not closed:
            g_w[0] = g_w[-1] = 0.0
        # Each node's w grows by 2 a ds over the intervals between it and its source.
        gf, gb = np.where(use_f, g, 0.0), np.where(use_f, 0.0, g)
        fwd = np.bincount(jf, gf, n + 1) - np.bincount(idx, gf, n + 1)
        bwd = np.bincount(idx, gb, n + 1) - np.bincount(jb, gb, n + 1)
        g_ds = counted * 2.0 / pair
        g_ds += 2.0 * accel * np.cumsum(fwd)[: n - 1] + 2.0 * decel * np.cumsum(bwd)[: n - 1]
        if closed:
            g_w = np.bincount(np.arange(n) % m, g_w, m)
            g_ds = np.bincount(np.arange(n - 1) % m, g_ds, m)
        self._g = (g_w, g_ds)

    def gradient(self) -> np.ndarray:
        """d(time)/d(nodes), (n, 2) (a closed path's last row zero: it is its first)."""
        g_p = self.caps.back(*self._g)
        return np.vstack([g_p, np.zeros((1, 2))]) if self.closed else g_p

    def lap_speeds(self) -> np.ndarray:
        """Node speeds of the path (a closed lap's middle copy, its first node repeated)."""
        return self.v


def path_time(xy: np.ndarray, limits: DriveLimits, closed: bool) -> float:
    """A lap's time (``closed``) or the rest-to-rest time of an open path, s."""
    return _Timing(np.asarray(xy, dtype=float), limits, closed).time


def _normals(xy: np.ndarray, closed: bool) -> np.ndarray:
    if closed:
        d = np.roll(xy[:-1], -1, axis=0) - np.roll(xy[:-1], 1, axis=0)
        d = np.vstack([d, d[:1]])
    else:
        d = np.gradient(xy, axis=0)
    d /= np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12)[:, None]
    return np.column_stack([-d[:, 1], d[:, 0]])


def _basis(n: int, knot: float, closed: bool) -> sp.csr_matrix:
    """The (nodes, k) cubic B-spline basis of the offsets, one knot every ``knot`` nodes. A
    closed path's basis is periodic over its ``n - 1`` distinct nodes."""
    nodes = n - 1 if closed else n
    count = max(4, round((n - 1) / knot))
    u = np.arange(nodes) * count / (n - 1)
    first = np.minimum(np.floor(u).astype(int), count - 1) - 1
    cols = first[:, None] + np.arange(4)[None, :]
    a = np.abs(u[:, None] - cols)
    vals = np.where(a < 1.0, 2.0 / 3.0 - a * a + 0.5 * a**3, (2.0 - a) ** 3 / 6.0)
    vals = np.where(a < 2.0, vals, 0.0)
    if closed:
        cols, width = cols % count, count
    else:
        cols, width = cols + 1, count + 3
    rows = np.repeat(np.arange(nodes), 4)
    return sp.csr_matrix((vals.ravel(), (rows, cols.ravel())), (nodes, width))


class _Corridor:
    """The free room of each node along its normal: the obstacle distance sampled at offsets
    every :data:`CORRIDOR_STEP_M` out to ``reach`` on both sides (once), read for any
    clearance (:meth:`bounds`)."""

    def __init__(self, xy, normals, sets: Sequence[Obstacles], which, reach: float) -> None:
        steps = np.arange(CORRIDOR_STEP_M, reach + 1e-9, CORRIDOR_STEP_M)
        self.offsets = np.concatenate([-steps[::-1], [0.0], steps])
        n, k = len(xy), len(self.offsets)
        pts = (xy[:, None, :] + self.offsets[None, :, None] * normals[:, None, :]).reshape(-1, 2)
        d, _ = distance(pts, sets, np.repeat(which, k))
        self.d = d.reshape(n, k)

    def bounds(self, clear: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per node, the offsets ``[lo, hi]`` (an interval holding 0) within which it keeps
        ``clear`` from its set's obstacles; a node already closer keeps at least what it has.
        Between samples the distance is taken as linear."""
        d, k = self.d, len(self.offsets)
        c = k // 2
        need = np.minimum(clear, d[:, c])[:, None]
        out = []
        for side in (d[:, c:], d[:, c::-1]):
            ok = side >= need - 1e-12
            last = np.where(ok.all(axis=1), side.shape[1], np.argmin(ok, axis=1)) - 1
            rows = np.arange(len(d))
            inside = last < side.shape[1] - 1
            a = side[rows, last]
            b = side[rows, np.minimum(last + 1, side.shape[1] - 1)]
            frac = np.where(inside & (a > b), (a - need[:, 0]) / np.maximum(a - b, 1e-12), 0.0)
            out.append((last + np.clip(frac, 0.0, 1.0)) * CORRIDOR_STEP_M)
        return -out[1], out[0]


def racing_line(
    xy: np.ndarray,
    sets: Sequence[Obstacles],
    which: np.ndarray,
    radius: float,
    limits: DriveLimits,
    closed: bool = False,
    fixed: Sequence[int] = (),
    options: RacingOptions | None = None,
) -> RacingLine:
    """The path ``xy`` (n x 2, m, dense: about 1 cm) reshaped for time (module docstring).

    ``sets`` and ``which``: the obstacles each node must clear (``distance``'s convention);
    ``radius``: the footprint's, m; ``closed``: ``xy`` is a lap (its last node its first);
    ``fixed``: node indices held in place (an open path's ends always are).
    """
    options = options if options is not None else RacingOptions()
    xy = np.array(xy, dtype=float)
    which = np.asarray(which, dtype=int)
    n = len(xy)
    nodes = n - 1 if closed else n
    start = _Timing(xy, limits, closed)
    normals = _normals(xy, closed)[:nodes]
    corridor = _Corridor(xy[:nodes], normals, sets, which[:nodes], options.reach_m)
    spacing = float(np.mean(np.hypot(*np.diff(xy, axis=0).T)))
    held = np.zeros(nodes, dtype=bool)
    held[[int(i) % nodes for i in fixed]] = True
    if not closed:
        held[[0, -1]] = True
    base = xy[:nodes]

    def shaped(e):
        pts = base + e[:, None] * normals
        return np.vstack([pts, pts[:1]]) if closed else pts

    best_xy, best = xy, start
    offsets = np.zeros(nodes)
    done_rounds = 0
    for knot in options.knot_spacing_m:
        basis = _basis(n, knot / spacing, closed)
        # A coefficient is free unless its support covers a held node.
        free = np.asarray(basis[held].sum(axis=0)).ravel() == 0.0
        basis = basis[:, free].tocsr()
        v = best.lap_speeds()
        clear = radius + margin(v, _node_curvature(best_xy, closed), limits, options)
        lo, hi = corridor.bounds(clear[:nodes])

        def fun(c, lo=lo, hi=hi, basis=basis, e0=offsets):
            e = e0 + basis @ c
            over = np.maximum(e - hi, 0.0) - np.maximum(lo - e, 0.0)
            timed = _Timing(shaped(e), limits, closed)
            g_e = np.einsum("ij,ij->i", timed.gradient()[:nodes], normals)
            g_e += 2.0 * PENALTY * over
            return timed.time + PENALTY * float(over @ over), basis.T @ g_e

        c = _lbfgs(fun, np.zeros(basis.shape[1]), options.iterations)
        e = np.clip(offsets + basis @ c, lo, hi)
        e[held] = 0.0
        trial = _Timing(shaped(e), limits, closed)
        if trial.time >= best.time - 1e-4:
            continue
        best_xy, best, offsets = shaped(e), trial, e
        done_rounds += 1
    v = best.lap_speeds()
    kappa = _node_curvature(best_xy, closed)
    return RacingLine(
        best_xy, best.time, start.time, v, margin(v, kappa, limits, options), done_rounds
    )


def _lbfgs(fun, x: np.ndarray, iterations: int, memory: int = 8) -> np.ndarray:
    """A few iterations of L-BFGS (two-loop recursion, backtracking Armijo line search) on
    ``fun(x) -> (value, gradient)``; the best point seen."""
    f, g = fun(x)
    pairs: list[tuple[np.ndarray, np.ndarray, float]] = []
    for _ in range(iterations):
        q = g.copy()
        alphas = []
        for s_k, y_k, rho in reversed(pairs):
            a = rho * (s_k @ q)
            alphas.append(a)
            q -= a * y_k
        if pairs:
            s_k, y_k, _ = pairs[-1]
            q *= (s_k @ y_k) / (y_k @ y_k)
        else:
            q *= 1e-3 / max(float(np.max(np.abs(q))), 1e-12)
        for (s_k, y_k, rho), a in zip(pairs, reversed(alphas), strict=True):
            q += s_k * (a - rho * (y_k @ q))
        direction = -q
        slope = float(g @ direction)
        if slope >= 0.0:
            pairs.clear()
            continue
        step = 1.0
        for _ in range(8):
            x_new = x + step * direction
            f_new, g_new = fun(x_new)
            if f_new <= f + 1e-4 * step * slope:
                break
            step *= 0.3
        else:
            break
        s_k, y_k = x_new - x, g_new - g
        if s_k @ y_k > 1e-12:
            pairs.append((s_k, y_k, 1.0 / (s_k @ y_k)))
            pairs = pairs[-memory:]
        x, f, g = x_new, f_new, g_new
    return x


def _node_curvature(xy: np.ndarray, closed: bool) -> np.ndarray:
    g = path_geometry(xy, HEADING_SMOOTHING_M)
    k = np.abs(g.kappa)
    out = np.empty(len(xy))
    out[0], out[-1] = k[0], k[-1]
    out[1:-1] = np.maximum(k[:-1], k[1:])
    if closed:
        out[0] = out[-1] = max(k[0], k[-1])
    return out
