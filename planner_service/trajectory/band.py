"""The elastic band's state and its numerics (``smoothing.py`` describes the method).

Points are interleaved ``(x0, y0, x1, y1, ...)`` so that the stiffness (pentadiagonal per
coordinate) and the per-point 2x2 constraint blocks form one symmetric positive-definite band
matrix of half-bandwidth 4, solved by banded Cholesky in O(n); a closed band's wrap-around
entries break the band, so it is solved as a sparse system instead.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.interpolate import CubicSpline
from scipy.linalg import solveh_banded
from scipy.sparse.linalg import spsolve

from balancebot.planner_service.trajectory.obstacles import distance

HALF_BAND = 4
TANGENT_WEIGHT = 1.0
"""Weight, relative to the stiffness scale, holding each point's tangential position."""


def stiffness(n: int, h: float, lam: float, closed: bool) -> sp.csr_matrix:
    """``2 (D2ᵀD2 / h⁴ + λ D1ᵀD1 / h²)`` for interleaved x, y of ``n`` points ``h`` apart."""
    if closed:
        eye = sp.identity(n, format="csr")
        shift = sp.csr_matrix((np.ones(n), (np.arange(n), (np.arange(n) + 1) % n)), (n, n))
        d1 = shift - eye
        d2 = shift.T - 2.0 * eye + shift
    else:
        d1 = sp.diags([-np.ones(n - 1), np.ones(n - 1)], [0, 1], (n - 1, n))
        ones = np.ones(n - 2)
        d2 = sp.diags([ones, -2.0 * ones, ones], [0, 1, 2], (n - 2, n))
    one = 2.0 * (d2.T @ d2 / h**4 + lam * (d1.T @ d1) / h**2)
    return sp.kron(one, sp.identity(2), format="csr")


@dataclass
class Solver:
    """Solves ``(K + blockdiag(B_i)) z = r`` for a fixed stiffness ``K``."""

    matrix: sp.csr_matrix
    closed: bool
    upper: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        m = self.matrix.shape[0]
        self.upper = np.zeros((HALF_BAND + 1, m))
        if not self.closed:
            for k in range(HALF_BAND + 1):
                self.upper[HALF_BAND - k, k:] = self.matrix.diagonal(k)

    @property
    def scale(self) -> float:
        """The largest stiffness on the diagonal: constraint weights are set against it."""
        return max(1.0, float(self.matrix.diagonal().max()))

    def solve(self, blocks: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """Points (n, 2) for per-point weights (n, 3) ``(b00, b01, b11)`` and sides (n, 2)."""
        if self.closed:
            n = len(blocks)
            base = 2 * np.arange(n)[:, None]
            rows = (base + np.array([0, 0, 1, 1])).ravel()
            cols = (base + np.array([0, 1, 0, 1])).ravel()
            data = blocks[:, [0, 1, 1, 2]].ravel()
            diag = sp.csr_matrix((data, (rows, cols)), self.matrix.shape)
            return spsolve((self.matrix + diag).tocsc(), rhs.ravel()).reshape(-1, 2)
        ab = self.upper.copy()
        ab[HALF_BAND, 0::2] += blocks[:, 0]
        ab[HALF_BAND, 1::2] += blocks[:, 2]
        ab[HALF_BAND - 1, 1::2] += blocks[:, 1]
        return solveh_banded(ab, rhs.ravel(), check_finite=False).reshape(-1, 2)


@dataclass
class Band:
    """Dense points, their constraints, and the obstacle contacts of the active set."""

    p: np.ndarray
    which: np.ndarray
    fixed: np.ndarray
    crossing: dict
    anchors: np.ndarray
    closed: bool
    sides: np.ndarray
    """(m, 4) half-planes ``(index, nx, ny, offset)``: point ``index`` keeps ``n·p >= offset``."""
    p0: np.ndarray = field(init=False)
    contact: np.ndarray = field(init=False)
    normal: np.ndarray = field(init=False)
    target: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.p0 = self.p.copy()
        self.contact = np.zeros(len(self.p), dtype=bool)
        self.normal = np.zeros_like(self.p)
        self.target = np.zeros_like(self.p)
        self.side_on = np.zeros(len(self.sides), dtype=bool)

    def _side_gaps(self, p: np.ndarray) -> np.ndarray:
        i = self.sides[:, 0].astype(int)
        return np.einsum("ij,ij->i", p[i], self.sides[:, 1:3]) - self.sides[:, 3]

    def side_violation(self) -> float:
        """How far (m) the worst gate-side half-plane is violated (0 when all hold)."""
        return float(max(0.0, -self._side_gaps(self.p).min())) if len(self.sides) else 0.0

    def touch(self, sets, clear: float, watched: np.ndarray) -> None:
        """Add the watched points closer than ``clear`` to the contacts; aim every contact at
        its projection (the normal and the point at ``clear`` along it)."""
        idx = np.flatnonzero((watched | self.contact) & ~self.fixed)
        if not len(idx):
            idx = np.zeros(0, dtype=int)
        if len(self.sides):
            self.side_on |= self._side_gaps(self.p) < 0.0
        d, g = distance(self.p[idx], sets, self.which[idx])
        self.contact[idx[d < clear]] = True
        keep = self.contact[idx]
        i = idx[keep]
        self.normal[i] = g[keep]
        self.target[i] = self.p[i] + (clear - d[keep])[:, None] * g[keep]

    def release(self, new_p: np.ndarray) -> None:
        """Drop the contacts the smoothing pulls outward (the constraint would hold them in)."""
        outward = np.einsum("ij,ij->i", new_p - self.target, self.normal) > 0.0
        self.contact &= ~outward
        if len(self.sides):
            self.side_on &= self._side_gaps(new_p) <= 0.0

    def blocks(self, scale: float) -> tuple[np.ndarray, np.ndarray]:
        """Per-point weights ``(n, 3)`` as ``(b00, b01, b11)`` and right-hand sides ``(n, 2)``:
        proximal, tangential hold, contacts, gates, fixed points."""
        n = len(self.p)
        blocks = np.zeros((n, 3))
        blocks[:, 0] = blocks[:, 2] = 1.0
        rhs = self.p.copy()
        # Points move along the path's normals only: sliding along it would bunch them where
        # that makes a sharp turn look cheap to the index-parameterised energy.
        _rank_one(blocks, rhs, slice(None), self.tangents(), TANGENT_WEIGHT * scale, self.p)
        # Normal-only penalties: a contact or a gate crossing slides along its surface.
        i = np.flatnonzero(self.contact)
        _rank_one(blocks, rhs, i, self.normal[i], 1e3 * scale, self.target[i])
        j, a, b = self.crossing_rows
        if len(j):
            u = np.einsum("ij,ij->i", self.p[j] - a, b - a) / np.einsum("ij,ij->i", b - a, b - a)
            inside = (u >= 0.0) & (u <= 1.0)
            normal = np.column_stack([a[:, 1] - b[:, 1], b[:, 0] - a[:, 0]])
            normal /= np.hypot(normal[:, 0], normal[:, 1])[:, None]
            _rank_one(blocks, rhs, j[inside], normal[inside], 1e4 * scale, a[inside])
            end = np.where((u < 0.0)[:, None], a, b)[~inside]
            _isotropic(blocks, rhs, j[~inside], 1e4 * scale, end)
        on = self.sides[self.side_on]
        k = on[:, 0].astype(int)
        _rank_one(blocks, rhs, k, on[:, 1:3], 1e3 * scale, on[:, 3:4] * on[:, 1:3], repeats=True)
        f = np.flatnonzero(self.fixed)
        _isotropic(blocks, rhs, f, 1e6 * scale, self.p0[f])
        return blocks, rhs

    @property
    def crossing_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Indices and segment ends ``(a, b)`` of the crossing points, as arrays."""
        j = np.array(list(self.crossing), dtype=int)
        a = np.array([c.a for c in self.crossing.values()], dtype=float).reshape(-1, 2)
        b = np.array([c.b for c in self.crossing.values()], dtype=float).reshape(-1, 2)
        return j, a, b

    def tangents(self) -> np.ndarray:
        """Unit tangents at the points (central differences; one-sided at open ends)."""
        p = self.p
        if self.closed:
            d = np.roll(p, -1, axis=0) - np.roll(p, 1, axis=0)
        else:
            d = np.gradient(p, axis=0)
        return d / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12)[:, None]

    def resample(self) -> None:
        """Even out the spacing of each stretch between consecutive anchors, in place."""
        n = len(self.p)
        loop = np.vstack([self.p, self.p[:1]]) if self.closed else self.p
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(loop, axis=0).T))])
        if self.closed:
            # Unroll the loop to start at its first anchor: stretches then run in order.
            start = int(self.anchors[0]) if len(self.anchors) else 0
            raw = start + np.arange(n + 1)
            wrapped = raw > n
            index = np.where(wrapped, raw - n, raw)
            s = np.where(wrapped, s[index] + s[-1], s[index]) - s[start]
            pts = loop[index]
            cuts = np.array([*(self.anchors - start), n] if len(self.anchors) else [0, n])
        else:
            index, pts = np.arange(n), loop
            cuts = np.array(sorted({0, n - 1, *self.anchors.tolist()}))
        rows = np.arange(len(s))
        seg = np.minimum(np.searchsorted(cuts, rows, side="right") - 1, len(cuts) - 2)
        a, b = cuts[seg], cuts[seg + 1]
        target = s[a] + (rows - a) / (b - a) * (s[b] - s[a])
        new = np.column_stack([np.interp(target, s, pts[:, 0]), np.interp(target, s, pts[:, 1])])
        keep = slice(0, n) if self.closed else slice(None)
        self.p[index[keep] % n] = new[keep]

    def project(self, sets, clear: float) -> None:
        """Hard constraints, in place: out of the obstacles, onto the gates, fixed points back."""
        free = ~self.fixed
        for _ in range(10):
            d, g = distance(self.p, sets, self.which)
            bad = (d < clear - 1e-6) & free
            if not bad.any():
                break
            self.p[bad] += (clear - d[bad])[:, None] * g[bad]
        for j, c in self.crossing.items():
            a, b = np.asarray(c.a), np.asarray(c.b)
            u = np.clip(np.dot(self.p[j] - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
            self.p[j] = a + u * (b - a)
        if len(self.sides):
            gaps = self._side_gaps(self.p)
            short = gaps < 0.0
            i = self.sides[short, 0].astype(int)
            self.p[i] -= gaps[short, None] * self.sides[short, 1:3]
        self.p[self.fixed] = self.p0[self.fixed]

    def closed_xy(self) -> tuple[np.ndarray, np.ndarray]:
        """Points and set indices, the first repeated at the end of a closed band."""
        if not self.closed:
            return self.p, self.which
        return np.vstack([self.p, self.p[:1]]), np.append(self.which, self.which[:1])


def refine(p: np.ndarray, which: np.ndarray, closed: bool) -> tuple[np.ndarray, np.ndarray]:
    """A point added midway between each pair, on the cubic spline through them.

    The timing takes headings from chords: where the band turns tightly (a hairpin after a
    gate) its 2 cm chords would jump in heading, the spline's 1 cm chords follow the curve.
    ``p`` and ``which`` as :meth:`Band.closed_xy` gives them; point ``i`` becomes ``2 i``.
    """
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
    spline = CubicSpline(s, p, bc_type="periodic" if closed else "not-a-knot")
    mid = spline(0.5 * (s[:-1] + s[1:]))
    out = np.empty((2 * len(p) - 1, 2))
    out[0::2], out[1::2] = p, mid
    sets = np.empty(len(out), dtype=which.dtype)
    sets[0::2], sets[1::2] = which, which[:-1]
    return out, sets


def polyline_margin(p: np.ndarray, which: np.ndarray, sets, radius: float) -> float:
    """Least clearance beyond ``radius`` of the polyline ``p``, from a fine resampling.

    Each segment is split in four; a sample at ``d`` proves the polyline clear by
    ``d - step/2`` around it (the distance is 1-Lipschitz), ``step`` the longest sample gap.
    A sample takes the set of the nearer end of its segment.
    """
    u = np.array([0.0, 0.25, 0.5, 0.75])
    seg = np.diff(p, axis=0)
    fine = (p[:-1, None, :] + u[None, :, None] * seg[:, None, :]).reshape(-1, 2)
    owner = np.where(u[None, :] < 0.5, which[:-1, None], which[1:, None]).ravel()
    fine, owner = np.vstack([fine, p[-1:]]), np.append(owner, which[-1])
    d, _ = distance(fine, sets, owner)
    step = float(np.max(np.hypot(*np.diff(fine, axis=0).T)))
    return float(np.min(d)) - radius - 0.5 * step


def _rank_one(blocks, rhs, idx, normal, weight: float, target, repeats: bool = False) -> None:
    """Add ``weight (n·(p - target))²`` for points ``idx`` (normals ``normal``), in place;
    ``repeats``: ``idx`` may name a point twice (then slower, unbuffered addition)."""
    if len(normal) == 0:
        return
    nx, ny = normal[:, 0], normal[:, 1]
    terms = weight * np.column_stack([nx * nx, nx * ny, ny * ny])
    along = (weight * np.einsum("ij,ij->i", normal, target))[:, None] * normal
    if repeats:
        np.add.at(blocks, idx, terms)
        np.add.at(rhs, idx, along)
    else:
        blocks[idx] += terms
        rhs[idx] += along


def _isotropic(blocks, rhs, idx, weight: float, target) -> None:
    """Add ``weight |p - target|²`` for distinct points ``idx``, in place."""
    blocks[idx, 0] += weight
    blocks[idx, 2] += weight
    rhs[idx] += weight * target
