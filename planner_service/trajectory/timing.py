"""The time-optimal speed along a given path under the drive limits (docs/interface.md, "Timed
trajectories").

Along a path parameterised by arc length ``s`` with curvature ``κ(s)``, the unicycle's speeds are
``v = ṡ`` and ``ω = κ v``, so the limits read

- each wheel: ``v (1 + (b/2)|κ|) ≤ v_w``;
- lateral: ``v² |κ| ≤ a_lat``; yaw rate: ``v |κ| ≤ ω_max``;
- tangential: ``dv/dt = s̈ ∈ [-a_dec, a_acc]``;
- yaw acceleration: ``|dω/dt| = |κ' v² + κ s̈| ≤ α``.

The yaw acceleration is bounded by a sufficient split that keeps the problem one-dimensional:
``|s̈| ≤ α / (2|κ|)`` (the tangential bound tightened where the path curves hard) and
``v² |κ'| ≤ α - |κ| a_max`` (a speed cap where the curvature changes: entering a hairpin the
turn rate must build up, so the speed drops). The first four cap the speed at each point (the
velocity-limit curve), the tangential bounds limit ``d(v²)/ds`` by ``2 a_acc`` and ``-2 a_dec``
per interval. For such a one-dimensional problem the classic
forward-backward pass is exact (Bobrow et al. 1985; Shiller & Lu 1992): the fastest profile is
the lower of the fastest forward-accelerating one from the start and the fastest braking one
into the end. With ``w = v²`` and ``C = 2 a s`` the forward pass
``w_{i+1} = min(L_{i+1}, w_i + 2 a Δs_i)`` unrolls to ``w = C + cummin(L - C)``: a vectorised
numpy expression, no Python loop. TOPP-RA (Pham & Pham 2018, ``toppra``) solves the same
problem by reachability analysis; :func:`speeds_toppra` runs it with these constraints (its
built-in joint boxes would act on x and y separately, which is wrong for a differential drive)
as an independent check. Curvature is taken per interval (``path.py``) and each node's speed cap
is the lower of its two intervals', so with ``v²`` linear in ``s`` between nodes the limits hold
between samples too.

If the robot's heading differs from the path's initial tangent, the trajectory begins with a
rotation in place; likewise at the end when a final heading is asked.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from balancebot.interface.trajectory import Trajectory, wrap
from balancebot.model.limits import DriveLimits
from balancebot.planner_service.trajectory.path import PathGeometry, densify, path_geometry
from balancebot.planner_service.trajectory.pieces import PathPiece, Piece, Rotation, sample_pieces

METHODS: tuple[str, ...] = ("forward-backward", "toppra")
DEFAULT_DT_S = 0.02
MAX_SPACING_M = 0.03
HEADING_SMOOTHING_M = 0.03
"""Default arc length over which node headings are smoothed (``path.smooth_headings``), m."""
"""Longer path segments are split before timing: a profile needs nodes to speed up between."""


def tangential_bounds(geometry: PathGeometry, limits: DriveLimits) -> tuple[np.ndarray, ...]:
    """Per interval, the forward and braking accelerations, m/s²: the limits', tightened to
    ``α / (2|κ|)`` where the path curves hard (the yaw acceleration's ``κ s̈`` share)."""
    share = 0.5 * limits.yaw_accel_rps2 / np.maximum(np.abs(geometry.kappa), 1e-12)
    return np.minimum(limits.accel_mps2, share), np.minimum(limits.decel_mps2, share)


SpeedCap = Callable[[np.ndarray], np.ndarray]
"""A speed cap by place: ``(n, 2)`` positions (m) to their highest speeds (m/s)."""


def speed_caps(
    geometry: PathGeometry, limits: DriveLimits, yaw: bool = True, cap: SpeedCap | None = None
) -> np.ndarray:
    """The velocity-limit curve at the nodes, m/s (module docstring); ``yaw``: with the yaw
    acceleration's cap (TOPP-RA takes that bound as a constraint of its own instead); ``cap``:
    a further cap by place (the room there, ``model/margins.py``)."""
    k = np.abs(geometry.kappa)
    with np.errstate(divide="ignore"):
        bound = np.minimum.reduce(
            [
                limits.wheel_speed_mps / (1.0 + 0.5 * limits.wheel_base_m * k),
                np.sqrt(limits.lateral_accel_mps2 / k),
                limits.yaw_rate_rps / k,
            ]
        )
    nodes = np.empty(len(geometry.s))
    nodes[0], nodes[-1] = bound[0], bound[-1]
    nodes[1:-1] = np.minimum(bound[:-1], bound[1:])
    if yaw and len(k) > 1:
        # The curvature's rate at the inner nodes, and the yaw acceleration it leaves for v².
        ds = np.diff(geometry.s)
        rate = np.abs(np.diff(geometry.kappa)) / (0.5 * (ds[:-1] + ds[1:]))
        accel, decel = tangential_bounds(geometry, limits)
        most = k * np.maximum(accel, decel)
        turning = np.maximum(most[:-1], most[1:])
        left = limits.yaw_accel_rps2 - turning
        with np.errstate(divide="ignore"):
            nodes[1:-1] = np.minimum(nodes[1:-1], np.sqrt(left / rate))
    if cap is not None:
        nodes = np.minimum(nodes, cap(geometry.xy))
    return nodes


def _bounded(caps: np.ndarray, v_start: float, v_end: float) -> np.ndarray:
    if v_start > caps[0] + 1e-9 or v_end > caps[-1] + 1e-9 or min(v_start, v_end) < 0.0:
        raise ValueError(f"boundary speeds {v_start}, {v_end} m/s exceed the path's caps")
    w = caps**2
    w[0], w[-1] = v_start**2, v_end**2
    return w


def speeds_forward_backward(
    geometry: PathGeometry,
    limits: DriveLimits,
    v_start: float = 0.0,
    v_end: float = 0.0,
    cap: SpeedCap | None = None,
) -> np.ndarray:
    """The time-optimal node speeds, m/s, by the vectorised forward-backward pass."""
    w = _bounded(speed_caps(geometry, limits, cap=cap), v_start, v_end)
    accel, decel = tangential_bounds(geometry, limits)
    ds = np.diff(geometry.s)
    up = np.concatenate([[0.0], np.cumsum(2.0 * accel * ds)])
    down = np.concatenate([np.cumsum((2.0 * decel * ds)[::-1])[::-1], [0.0]])
    forward = up + np.minimum.accumulate(w - up)
    backward = down + np.minimum.accumulate((w - down)[::-1])[::-1]
    best = np.minimum(forward, backward)
    if best[0] < v_start**2 - 1e-9:
        raise ValueError(f"cannot brake from {v_start} m/s in time on this path")
    return np.sqrt(np.maximum(best, 0.0))


def speeds_toppra(
    geometry: PathGeometry, limits: DriveLimits, v_start: float = 0.0, v_end: float = 0.0
) -> np.ndarray:
    """The same node speeds by TOPP-RA (``toppra``, imported here: it imports matplotlib)."""
    import toppra
    from toppra.constraint import DiscretizationType, LinearConstraint

    caps = np.sqrt(_bounded(speed_caps(geometry, limits, yaw=False), v_start, v_end))
    # Curvature at the nodes (the intervals' mean) and its rate along the path.
    kappa = np.interp(geometry.s, 0.5 * (geometry.s[:-1] + geometry.s[1:]), geometry.kappa)
    rate = np.gradient(kappa, geometry.s) if len(kappa) > 2 else np.zeros_like(kappa)

    class UnicycleConstraint(LinearConstraint):
        """``[s̈, dω/dt] = [1, κ] s̈ + [0, κ'] ṡ²`` (arc-length path: |p'| = 1), the first within
        [-a_dec, a_acc], the second within ±α; and ``ṡ² ≤ cap²``."""

        def __init__(self) -> None:
            super().__init__()
            self.identical = False
            self.discretization_type = DiscretizationType.Collocation

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            n = len(gridpoints)
            at = np.interp(gridpoints, geometry.s, kappa)
            a = np.column_stack([np.ones(n), at])
            b = np.column_stack([np.zeros(n), np.interp(gridpoints, geometry.s, rate)])
            c = np.zeros((n, 2))
            f = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
            alpha = limits.yaw_accel_rps2
            g = np.array([limits.accel_mps2, limits.decel_mps2, alpha, alpha])
            f, g = np.repeat(f[None], n, axis=0), np.repeat(g[None], n, axis=0)
            xbound = np.column_stack([np.zeros(n), np.interp(gridpoints, geometry.s, caps) ** 2])
            return a, b, c, f, g, None, xbound

    path = toppra.SplineInterpolator(geometry.s, geometry.xy)
    solver = toppra.algorithm.TOPPRA(
        [UnicycleConstraint()], path, gridpoints=geometry.s, solver_wrapper="seidel"
    )
    _, sd, _ = solver.compute_parameterization(v_start, v_end)
    if sd is None or not np.all(np.isfinite(sd)):
        raise ValueError("TOPP-RA found no parameterisation of the path")
    return np.minimum(np.maximum(sd, 0.0), caps)


def max_start_speed(
    xy: np.ndarray, limits: DriveLimits, smoothing_m: float = HEADING_SMOOTHING_M
) -> float:
    """The highest speed, m/s, at which the path ``xy`` may be entered and still be driven
    within the limits, braking to rest at its end (the backward pass alone)."""
    geometry = path_geometry(densify(xy, MAX_SPACING_M), smoothing_m)
    w = speed_caps(geometry, limits) ** 2
    w[-1] = 0.0
    s = geometry.s
    down = 2.0 * limits.decel_mps2 * (s[-1] - s)
    backward = down + np.minimum.accumulate((w - down)[::-1])[::-1]
    return float(np.sqrt(max(backward[0], 0.0)))


def path_piece(
    geometry: PathGeometry,
    limits: DriveLimits,
    v_start: float = 0.0,
    v_end: float = 0.0,
    method: str = "forward-backward",
    cap: SpeedCap | None = None,
) -> PathPiece:
    """The path driven at its time-optimal speeds, found by ``method`` (one of :data:`METHODS`),
    under ``cap`` too (forward-backward only)."""
    if method == "forward-backward":
        v = speeds_forward_backward(geometry, limits, v_start, v_end, cap)
    elif method == "toppra":
        v = speeds_toppra(geometry, limits, v_start, v_end)
    else:
        raise ValueError(f"unknown timing method {method!r}: use one of {METHODS}")
    return PathPiece.of(geometry, v)


def turn_to(x: float, y: float, heading: float, target: float, limits: DriveLimits) -> Rotation:
    """The rotation in place from ``heading`` to ``target`` the short way round."""
    return Rotation(x, y, heading, float(wrap(target - heading)), limits)


def drive_pieces(
    geometry: PathGeometry,
    limits: DriveLimits,
    start_heading: float | None = None,
    end_heading: float | None = None,
    method: str = "forward-backward",
    drive: PathPiece | None = None,
    v_start: float = 0.0,
    cap: SpeedCap | None = None,
) -> list[Piece]:
    """Rotation to the path's tangent (if needed), the path, and the final rotation (if asked);
    the path entered at ``v_start`` m/s (then no rotation may come first)."""
    if drive is None:
        drive = path_piece(geometry, limits, v_start, method=method, cap=cap)
    (x0, y0), (x1, y1) = geometry.xy[0], geometry.xy[-1]
    pieces: list[Piece] = []
    if start_heading is not None:
        pieces.append(turn_to(x0, y0, start_heading, geometry.theta[0], limits))
    pieces.append(drive)
    if end_heading is not None:
        pieces.append(turn_to(x1, y1, geometry.theta[-1], end_heading, limits))
    return pieces


def time_path(
    xy: np.ndarray,
    limits: DriveLimits,
    start_heading: float | None = None,
    end_heading: float | None = None,
    dt_s: float = DEFAULT_DT_S,
    method: str = "forward-backward",
    smoothing_m: float = HEADING_SMOOTHING_M,
    v_start: float = 0.0,
    cap: SpeedCap | None = None,
) -> Trajectory:
    """The fastest trajectory along the path ``xy`` (N x 2, m), from ``v_start`` m/s to rest.

    The path should be dense and curvature-continuous (a corner is turned at nearly a stop);
    segments longer than :data:`MAX_SPACING_M` are split.

    ``start_heading`` (rad): the robot's heading at the start; if it is not the path's initial
    tangent the trajectory starts with a rotation in place. ``end_heading``: a heading to turn to
    at the end, or None. ``method``: "forward-backward" (the default, exact and fast) or
    "toppra". ``smoothing_m``: the headings' smoothing (against resampling noise, which would
    make ``omega`` jitter), m. ``v_start``: the speed at the first point (a robot already
    moving along the path's first tangent), m/s. ``cap``: a speed cap by place. Raises
    ValueError for a path of fewer than two distinct points, or a ``v_start`` above the path's
    first speed cap or too fast to brake.
    """
    if not 0.0 < dt_s <= 0.05:
        raise ValueError(f"dt_s must be in (0, 0.05] s, got {dt_s}")
    geometry = path_geometry(densify(xy, MAX_SPACING_M), smoothing_m)
    pieces = drive_pieces(
        geometry, limits, start_heading, end_heading, method, v_start=v_start, cap=cap
    )
    return sample_pieces(pieces, dt_s, limits)


def turn_in_place(
    x: float, y: float, heading: float, target: float, limits: DriveLimits, dt_s: float
) -> Trajectory:
    """A trajectory that only turns from ``heading`` to ``target`` at ``(x, y)``."""
    return sample_pieces([turn_to(x, y, heading, target, limits)], dt_s, limits)


def lower_bound_s(length_m: float, limits: DriveLimits) -> float:
    """Floor of any rest-to-rest time over ``length_m``: a straight line's trapezoid, s."""
    v, a, d = limits.wheel_speed_mps, limits.accel_mps2, limits.decel_mps2
    if length_m * 2.0 * a * d / (a + d) <= v * v:
        return math.sqrt(2.0 * length_m * (a + d) / (a * d))
    return length_m / v + v / (2.0 * a) + v / (2.0 * d)
