"""Tangent lines to disks, vectorised: point-to-disk and disk-to-disk (outer and inner).

A tangent is returned as the angle of its touching point on each disk, measured at the disk's
centre counter-clockwise from +x, in radians in ``[0, 2 pi)``. Lengths in metres.

For disks ``i`` and ``j`` with centres ``d`` apart and ``psi`` the direction from ``i`` to ``j``:

- the two outer tangents (both disks on the same side) touch both disks at ``psi +- beta`` with
  ``cos beta = (R_i - R_j) / d``; they exist when ``d > |R_i - R_j|``;
- the two inner tangents (the line separates the disks) touch ``i`` at ``psi +- gamma`` and ``j``
  at ``psi +- gamma + pi`` with ``cos gamma = (R_i + R_j) / d``; they exist when ``d > R_i + R_j``.

From a point ``p`` at distance ``d > R`` from a centre, the two tangents touch at
``phi +- acos(R / d)``, ``phi`` the direction from the centre to ``p``.
"""

from __future__ import annotations

import numpy as np

TWO_PI = 2.0 * np.pi


def wrap_angle(theta: np.ndarray) -> np.ndarray:
    """Angles in radians reduced to ``[0, 2 pi)``."""
    out = np.mod(theta, TWO_PI)
    return np.where(out >= TWO_PI, 0.0, out)


def on_circle(centers: np.ndarray, radii: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Points ``(N, 2)`` at ``angles`` on circles of ``centers`` ``(N, 2)`` and ``radii`` (N,)."""
    return centers + radii[:, None] * np.stack([np.cos(angles), np.sin(angles)], axis=1)


def point_tangents(
    point: np.ndarray, centers: np.ndarray, radii: np.ndarray, touch_tol: float
) -> tuple[np.ndarray, np.ndarray]:
    """Tangent points from ``point`` to each disk: ``(disk index, angle)`` arrays.

    A point within ``touch_tol`` metres of a disk's circle, or inside it, counts as lying on the
    circle: its one "tangent point" is the circle point in its own direction (callers reject
    points truly inside an obstacle before asking).
    """
    offset = point[None, :] - centers
    dist = np.hypot(offset[:, 0], offset[:, 1])
    phi = np.arctan2(offset[:, 1], offset[:, 0])
    touching = dist <= radii + touch_tol
    outside = ~touching
    half = np.arccos(np.clip(radii[outside] / dist[outside], -1.0, 1.0))
    idx_out = np.flatnonzero(outside)
    idx_touch = np.flatnonzero(touching)
    index = np.concatenate([idx_out, idx_out, idx_touch])
    angle = np.concatenate([phi[outside] + half, phi[outside] - half, phi[touching]])
    return index, wrap_angle(angle)


def pair_tangents(
    ci: np.ndarray, ri: np.ndarray, cj: np.ndarray, rj: np.ndarray, sep_tol: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every outer and inner tangent of the disk pairs ``(ci, ri)``-``(cj, rj)`` (P pairs).

    Returns ``(pair index, angle on i, angle on j)``, up to four rows per pair. A pair whose
    circles are nested or touch internally (``d <= |R_i - R_j| + sep_tol``) has no tangents;
    one whose disks overlap or touch (``d <= R_i + R_j + sep_tol``) has only the outer two.
    """
    v = cj - ci
    d = np.hypot(v[:, 0], v[:, 1])
    psi = np.arctan2(v[:, 1], v[:, 0])
    safe_d = np.where(d > 0.0, d, 1.0)
    outer = d > np.abs(ri - rj) + sep_tol
    inner = d > ri + rj + sep_tol
    beta = np.arccos(np.clip((ri - rj) / safe_d, -1.0, 1.0))
    gamma = np.arccos(np.clip((ri + rj) / safe_d, -1.0, 1.0))
    o, n = np.flatnonzero(outer), np.flatnonzero(inner)
    index = np.concatenate([o, o, n, n])
    on_i = np.concatenate(
        [psi[o] + beta[o], psi[o] - beta[o], psi[n] + gamma[n], psi[n] - gamma[n]]
    )
    on_j = np.concatenate(
        [
            psi[o] + beta[o],
            psi[o] - beta[o],
            psi[n] + gamma[n] + np.pi,
            psi[n] - gamma[n] + np.pi,
        ]
    )
    return index, wrap_angle(on_i), wrap_angle(on_j)
