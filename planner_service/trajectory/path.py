"""A dense planar path as the timing sees it: arc length, heading and curvature at its nodes.

The path is a polyline dense enough (1-3 cm) to stand for a curvature-continuous curve. Node
headings are the means of the two adjoining chord headings, and each interval's curvature is
the heading's change over it divided by its length, so heading and curvature agree exactly
(integrating the curvature gives the node headings back). A polyline corner becomes a turn
spread over the two intervals beside it: the timing then slows to nearly a stop there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class PathGeometry:
    """Arc length, heading and curvature of a dense path of ``n`` nodes."""

    xy: np.ndarray
    """(n, 2) node positions, m."""
    s: np.ndarray
    """(n,) arc length at the nodes, m, from 0."""
    theta: np.ndarray
    """(n,) tangent heading at the nodes, unwrapped, rad."""
    kappa: np.ndarray
    """(n - 1,) signed curvature of each interval, 1/m (+ turns left)."""

    @property
    def length(self) -> float:
        """Arc length of the whole path, m."""
        return float(self.s[-1])


def drop_repeats(xy: np.ndarray, eps: float = 1e-9) -> np.ndarray:
    """``xy`` without consecutive points closer than ``eps`` metres."""
    xy = np.asarray(xy, dtype=float)
    if xy.ndim != 2 or xy.shape[1] != 2 or not np.all(np.isfinite(xy)):
        raise ValueError("a path must be an (n, 2) array of finite numbers")
    keep = np.ones(len(xy), dtype=bool)
    keep[1:] = np.hypot(*np.diff(xy, axis=0).T) > eps
    return xy[keep]


def smooth_headings(theta: np.ndarray, s: np.ndarray, sigma_m: float) -> np.ndarray:
    """``theta`` Gaussian-smoothed over ``sigma_m`` metres of arc (index units, mean spacing).

    The ends are padded by odd reflection, which keeps the end headings and any linear run (a
    circular arc) unchanged.
    """
    if sigma_m <= 0.0 or len(theta) < 3:
        return theta
    sigma = sigma_m / (s[-1] / (len(s) - 1))
    half = min(math.ceil(3.0 * sigma), len(theta) - 1)
    kernel = np.exp(-0.5 * (np.arange(-half, half + 1) / sigma) ** 2)
    kernel /= kernel.sum()
    head = 2.0 * theta[0] - theta[half:0:-1]
    tail = 2.0 * theta[-1] - theta[-2 : -half - 2 : -1]
    return np.convolve(np.concatenate([head, theta, tail]), kernel, mode="valid")


def path_geometry(xy: np.ndarray, smoothing_m: float = 0.0) -> PathGeometry:
    """The geometry of the polyline ``xy`` (module docstring); needs two distinct points.

    ``smoothing_m`` > 0 smooths the headings over that arc length (:func:`smooth_headings`)
    before the curvature is taken, against the noise of a resampled or digitised path.
    """
    xy = drop_repeats(xy)
    if len(xy) < 2:
        raise ValueError("a path needs at least two distinct points")
    d = np.diff(xy, axis=0)
    ds = np.hypot(d[:, 0], d[:, 1])
    chord = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    theta = np.empty(len(xy))
    theta[0], theta[-1] = chord[0], chord[-1]
    theta[1:-1] = 0.5 * (chord[:-1] + chord[1:])
    s = np.concatenate([[0.0], np.cumsum(ds)])
    theta = smooth_headings(theta, s, smoothing_m)
    return PathGeometry(xy, s, theta, np.diff(theta) / ds)


def resample(xy: np.ndarray, spacing: float) -> np.ndarray:
    """``xy`` resampled at equal arc-length steps of at most ``spacing`` metres (ends kept)."""
    xy = drop_repeats(xy)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    n = max(1, math.ceil(s[-1] / spacing - 1e-9))
    si = np.linspace(0.0, s[-1], n + 1)
    return np.column_stack([np.interp(si, s, xy[:, 0]), np.interp(si, s, xy[:, 1])])


def densify(xy: np.ndarray, max_spacing: float) -> np.ndarray:
    """``xy`` with every segment longer than ``max_spacing`` metres split evenly (vertices kept)."""
    xy = drop_repeats(xy)
    d = np.diff(xy, axis=0)
    splits = np.maximum(1, np.ceil(np.hypot(d[:, 0], d[:, 1]) / max_spacing - 1e-9)).astype(int)
    seg = np.repeat(np.arange(len(d)), splits)
    first = np.cumsum(splits) - splits
    u = (np.arange(len(seg)) - first[seg]) / splits[seg]
    return np.vstack([xy[seg] + u[:, None] * d[seg], xy[-1:]])


def joined(*parts: np.ndarray) -> np.ndarray:
    """Polylines joined end to start, each junction point kept once."""
    out = [np.asarray(parts[0], dtype=float)]
    for i, part in enumerate(parts[1:], start=1):
        part = np.asarray(part, dtype=float)
        if np.hypot(*(part[0] - out[-1][-1])) > 1e-6:
            raise ValueError(f"part {i} does not start where part {i - 1} ends")
        out.append(part[1:])
    return np.vstack(out)
