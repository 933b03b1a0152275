"""Compiled inner loops of the exact planner's clearance checks (numba).

Exact distances from points and segments to disks, capsules (segments with a radius), polygons
grown by a radius (their edges as capsules, plus a crossing-number test for the inside) and the
shrunken arena, and the angles where a circle meets such boundaries. Each segment stops at its
first failing obstacle, which numpy's whole-array passes cannot do. Lengths in metres.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _point_segment(px, py, ax, ay, bx, by):
    abx, aby = bx - ax, by - ay
    length2 = abx * abx + aby * aby
    t = 0.0
    if length2 > 0.0:
        t = min(1.0, max(0.0, ((px - ax) * abx + (py - ay) * aby) / length2))
    return math.hypot(px - ax - t * abx, py - ay - t * aby)


@njit(cache=True, inline="always")
def _cross(ox, oy, ax, ay, bx, by):
    return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)


@njit(cache=True, inline="always")
def _segment_segment(px, py, qx, qy, ax, ay, bx, by):
    if (
        _cross(ax, ay, bx, by, px, py) * _cross(ax, ay, bx, by, qx, qy) < 0.0
        and _cross(px, py, qx, qy, ax, ay) * _cross(px, py, qx, qy, bx, by) < 0.0
    ):
        return 0.0
    return min(
        _point_segment(px, py, ax, ay, bx, by),
        _point_segment(qx, qy, ax, ay, bx, by),
        _point_segment(ax, ay, px, py, qx, qy),
        _point_segment(bx, by, px, py, qx, qy),
    )


@njit(cache=True, inline="always")
def _inside(px, py, v, first, last):
    """Crossing-number test: is the point inside the polygon ``v[first:last]``?"""
    inside = False
    j = last - 1
    for i in range(first, last):
        xi, yi, xj, yj = v[i, 0], v[i, 1], v[j, 0], v[j, 1]
        if (yi > py) != (yj > py) and px < xj + (py - yj) * (xi - xj) / (yi - yj):
            inside = not inside
        j = i
    return inside


@njit(cache=True)
def segments_ok(
    p0: np.ndarray,
    p1: np.ndarray,
    limit: float,
    box: np.ndarray,
    disk_c: np.ndarray,
    disk_r: np.ndarray,
    cap_a: np.ndarray,
    cap_b: np.ndarray,
    cap_r: np.ndarray,
    poly_v: np.ndarray,
    poly_first: np.ndarray,
    poly_box: np.ndarray,
    grow: float,
) -> np.ndarray:
    """Whether each segment keeps clearance >= ``limit`` (< 0, > -grow) from the shrunken wall,
    the disks, the capsules and the polygons grown by ``grow``.

    Against a polygon a segment must stay ``grow + limit`` (> 0) from every edge; then it
    crosses none, so it is inside exactly when its first end is.
    """
    n = p0.shape[0]
    ok = np.ones(n, dtype=np.bool_)
    for k in range(n):
        px, py, qx, qy = p0[k, 0], p0[k, 1], p1[k, 0], p1[k, 1]
        lo_x, hi_x, lo_y, hi_y = min(px, qx), max(px, qx), min(py, qy), max(py, qy)
        if min(lo_x - box[0], box[2] - hi_x, lo_y - box[1], box[3] - hi_y) < limit:
            ok[k] = False
            continue
        for j in range(disk_r.shape[0]):
            if _point_segment(disk_c[j, 0], disk_c[j, 1], px, py, qx, qy) - disk_r[j] < limit:
                ok[k] = False
                break
        if not ok[k]:
            continue
        for j in range(cap_r.shape[0]):
            d = _segment_segment(px, py, qx, qy, cap_a[j, 0], cap_a[j, 1], cap_b[j, 0], cap_b[j, 1])
            if d - cap_r[j] < limit:
                ok[k] = False
                break
        for j in range(poly_box.shape[0]):
            if not ok[k]:
                break
            if hi_x < poly_box[j, 0] or lo_x > poly_box[j, 2]:
                continue
            if hi_y < poly_box[j, 1] or lo_y > poly_box[j, 3]:
                continue
            first, last = poly_first[j], poly_first[j + 1]
            prev = last - 1
            for i in range(first, last):
                ax, ay, bx, by = poly_v[prev, 0], poly_v[prev, 1], poly_v[i, 0], poly_v[i, 1]
                if _segment_segment(px, py, qx, qy, ax, ay, bx, by) - grow < limit:
                    ok[k] = False
                    break
                prev = i
            if ok[k] and _inside(px, py, poly_v, first, last):
                ok[k] = False
    return ok


@njit(cache=True)
def point_clearance(
    pts: np.ndarray,
    box: np.ndarray,
    disk_c: np.ndarray,
    disk_r: np.ndarray,
    cap_a: np.ndarray,
    cap_b: np.ndarray,
    cap_r: np.ndarray,
    poly_v: np.ndarray,
    poly_first: np.ndarray,
    poly_box: np.ndarray,
    grow: float,
) -> np.ndarray:
    """Signed clearance of each point from the shrunken wall, the disks, the capsules and the
    polygons grown by ``grow`` (negative inside)."""
    n = pts.shape[0]
    out = np.empty(n)
    for k in range(n):
        x, y = pts[k, 0], pts[k, 1]
        best = min(x - box[0], box[2] - x, y - box[1], box[3] - y)
        for j in range(disk_r.shape[0]):
            best = min(best, math.hypot(x - disk_c[j, 0], y - disk_c[j, 1]) - disk_r[j])
        for j in range(cap_r.shape[0]):
            d = _point_segment(x, y, cap_a[j, 0], cap_a[j, 1], cap_b[j, 0], cap_b[j, 1])
            best = min(best, d - cap_r[j])
        for j in range(poly_box.shape[0]):
            first, last = poly_first[j], poly_first[j + 1]
            d = math.inf
            prev = last - 1
            for i in range(first, last):
                ax, ay, bx, by = poly_v[prev, 0], poly_v[prev, 1], poly_v[i, 0], poly_v[i, 1]
                d = min(d, _point_segment(x, y, ax, ay, bx, by))
                prev = i
            if _inside(x, y, poly_v, first, last):
                d = -d
            best = min(best, d - grow)
        out[k] = best
    return out


@njit(cache=True)
def circle_cuts(
    cx: float,
    cy: float,
    radius: float,
    circ_c: np.ndarray,
    circ_r: np.ndarray,
    normals: np.ndarray,
    offsets: np.ndarray,
    near: float,
) -> np.ndarray:
    """Angles (unwrapped) where the circle ``(cx, cy, radius)`` meets the circles
    ``(circ_c, circ_r)`` and the lines ``normals . x = offsets``, with the angles of closest
    approach; a circle or line within ``near`` of touching counts as meeting."""
    out = np.empty(3 * (circ_r.shape[0] + offsets.shape[0]))
    n = 0
    for j in range(circ_r.shape[0]):
        dx, dy = circ_c[j, 0] - cx, circ_c[j, 1] - cy
        d, rj = math.hypot(dx, dy), circ_r[j]
        if d > 0.0 and abs(radius - rj) - near <= d <= radius + rj + near:
            psi = math.atan2(dy, dx)
            cos_half = (radius * radius + d * d - rj * rj) / (2.0 * radius * d)
            half = math.acos(min(1.0, max(-1.0, cos_half)))
            out[n], out[n + 1], out[n + 2] = psi - half, psi, psi + half
            n += 3
    for j in range(offsets.shape[0]):
        nx, ny = normals[j, 0], normals[j, 1]
        s = offsets[j] - (nx * cx + ny * cy)
        if abs(s) <= radius + near:
            theta = math.atan2(ny, nx)
            half = math.acos(min(1.0, max(-1.0, s / radius)))
            foot = theta if s >= 0.0 else theta + math.pi
            out[n], out[n + 1], out[n + 2] = theta - half, theta + half, foot
            n += 3
    return out[:n]
