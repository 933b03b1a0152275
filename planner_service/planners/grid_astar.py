"""Grid A* (the report's Algorithm 1) on boolean occupancy grids, compiled with numba.

Move model (MovingAI's "octile" model): 8-connected, an orthogonal step costs 1 and a diagonal
step sqrt(2) (cell units), and no corner cutting: a diagonal move is legal only if both
orthogonal cells it passes are free. The octile distance ``max + (sqrt2 - 1) * min`` is the exact
cost on an empty grid and every move removed by obstacles or the corner rule only makes paths
longer, so it is admissible; it is consistent because it is a metric of the same move model.

Tie-breaking is deterministic: lower f first, then smaller h in whole cells (on equal f, the
deeper node, which finishes searches on open ground sooner), then insertion order (every push
or decrease-key takes a new sequence number). The open list is an indexed binary heap on
preallocated arrays with decrease-key, so each cell sits in it at most once and the heap never
outgrows the grid; a heap row is two int64 words, (f << 20 | h in cells, sequence << 32 | cell).

A search that finds no path raises :class:`BalanceBotError` ``NO_VALID_PATH``; a success is a
:class:`GridPath` (never None).
"""

from __future__ import annotations

import math
import operator
import threading
from typing import NamedTuple

import numpy as np
from numba import njit

from balancebot.errors import BalanceBotError, ErrorCode

MAX_GRID_CELLS = 4_000_000
"""Largest grid (rows x columns) a solver accepts; beyond it, LIMIT_EXCEEDED."""

SQRT2 = math.sqrt(2.0)

# Costs are integers in units of 1 / _STRAIGHT cell: sums are then exact, so nodes of equal f
# really tie (with floats, rounding noise breaks ties at random and A* expands the whole band of
# optimal paths). _DIAGONAL / _STRAIGHT is a convergent of sqrt(2), 1.6e-12 above it. Two paths
# of different real cost, with at most d diagonal steps, differ by more than 1 / (3 d) cells, and
# their integer costs by at most 1.6e-12 d, so the integer optimum is the real one up to
# d ~ 300 000 diagonal steps, and within 1e-5 cells of it beyond. f stays below 2**43 on a grid of
# MAX_GRID_CELLS, leaving 20 bits of the heap key for the tie-break.
_STRAIGHT = 470_832
_DIAGONAL = 665_857
_TIE_BITS = 20
_TIE_MAX = (1 << _TIE_BITS) - 1
_MAX_GENERATION = np.iinfo(np.uint32).max


class GridPath(NamedTuple):
    """A shortest grid path: ``cells`` (K, 2) int64 (row, col) from start to goal inclusive, and
    its ``cost`` in cell units (1 per orthogonal step, sqrt(2) per diagonal step)."""

    cells: np.ndarray
    cost: float


# The sequence number in a heap row's second word is unique and below 2**31 (a cell is pushed or
# improved at most once per neighbour), so it decides before the cell index is ever compared.
_CELL_BITS = 32
_CELL_MASK = (1 << _CELL_BITS) - 1
# Moves 0-3 are orthogonal (up, down, left, right); 4-7 diagonal, each legal only if the two
# orthogonal moves _VERT[k - 4] and _HORZ[k - 4] lead to free cells (no corner cutting).
_DROW = (-1, 1, 0, 0, -1, -1, 1, 1)
_DCOL = (0, 0, -1, 1, -1, 1, -1, 1)
_VERT = (0, 0, 1, 1)
_HORZ = (2, 3, 2, 3)


@njit(cache=True, nogil=True)
def _less(key_a, seq_a, key_b, seq_b):
    return key_a < key_b or (key_a == key_b and seq_a < seq_b)


@njit(cache=True, nogil=True)
def _octile(r, c, gr, gc):
    dr = abs(r - gr)
    dc = abs(c - gc)
    if dr < dc:
        return _STRAIGHT * (dc - dr) + _DIAGONAL * dr
    return _STRAIGHT * (dr - dc) + _DIAGONAL * dc


@njit(cache=True, nogil=True)
def _search(free, width, start, goal, gen, g, parent, stamp, pos, heap):
    """A* on the padded, flattened grid ``free`` (its border is blocked, so no bounds checks).

    Returns True when ``goal`` was expanded; its path is then in ``parent``. The heap moves a
    hole rather than swapping rows; its code is written out here, not called, because calls
    that pass arrays cost numba reference counting in the innermost loop.
    """
    gr, gc = goal // width, goal % width
    offsets = (-width, width, -1, 1, -width - 1, -width + 1, width - 1, width + 1)
    stamp[start] = gen
    g[start] = 0
    parent[start] = -1
    heap[0, 0], heap[0, 1] = 0, start
    pos[start] = 0
    size = 1
    seq = 1
    while size > 0:
        # Pop the root: the last row drops into the hole from the top.
        node = heap[0, 1] & _CELL_MASK
        pos[node] = -1
        size -= 1
        if size > 0:
            key, tag = heap[size, 0], heap[size, 1]
            i = 0
            while True:
                child = 2 * i + 1
                if child >= size:
                    break
                right = child + 1
                if right < size and _less(
                    heap[right, 0], heap[right, 1], heap[child, 0], heap[child, 1]
                ):
                    child = right
                if not _less(heap[child, 0], heap[child, 1], key, tag):
                    break
                heap[i, 0], heap[i, 1] = heap[child, 0], heap[child, 1]
                pos[heap[i, 1] & _CELL_MASK] = i
                i = child
            heap[i, 0], heap[i, 1] = key, tag
            pos[tag & _CELL_MASK] = i
        if node == goal:
            return True
        r, c = node // width, node % width
        for k in range(8):
            nbr = node + offsets[k]
            if not free[nbr]:
                continue
            if k < 4:
                new_g = g[node] + _STRAIGHT
            elif free[node + offsets[_VERT[k - 4]]] and free[node + offsets[_HORZ[k - 4]]]:
                new_g = g[node] + _DIAGONAL
            else:
                continue
            if stamp[nbr] != gen:
                stamp[nbr] = gen
                i = size
                size += 1
            else:
                i = pos[nbr]
                if i < 0 or new_g >= g[nbr]:
                    continue
            g[nbr] = new_g
            parent[nbr] = node
            # Push or decrease-key: the hole at ``i`` rises to the row's place.
            h = _octile(r + _DROW[k], c + _DCOL[k], gr, gc)
            key = ((new_g + h) << _TIE_BITS) | min(h // _STRAIGHT, _TIE_MAX)
            tag = (seq << _CELL_BITS) | nbr
            seq += 1
            while i > 0:
                up = (i - 1) >> 1
                if not _less(key, tag, heap[up, 0], heap[up, 1]):
                    break
                heap[i, 0], heap[i, 1] = heap[up, 0], heap[up, 1]
                pos[heap[i, 1] & _CELL_MASK] = i
                i = up
            heap[i, 0], heap[i, 1] = key, tag
            pos[nbr] = i
    return False


@njit(cache=True, nogil=True)
def _trace(parent, goal, width):
    """Cells (row, col) of the unpadded grid from the start to ``goal``, following ``parent``,
    and how many of the steps are diagonal."""
    count = 0
    node = goal
    while node >= 0:
        count += 1
        node = parent[node]
    cells = np.empty((count, 2), np.int64)
    node = goal
    diagonal = 0
    for k in range(count - 1, -1, -1):
        cells[k, 0] = node // width - 1
        cells[k, 1] = node % width - 1
        if k < count - 1 and cells[k, 0] != cells[k + 1, 0] and cells[k, 1] != cells[k + 1, 1]:
            diagonal += 1
        node = parent[node]
    return cells, diagonal


def check_grid(free: np.ndarray) -> np.ndarray:
    """Validate a boolean 2-D occupancy grid (True = free) against the size limit."""
    free = np.asarray(free)
    if free.ndim != 2 or free.dtype != np.bool_:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            f"the grid must be a 2-D boolean array, got {free.ndim}-D {free.dtype}",
            "free",
        )
    if free.size > MAX_GRID_CELLS:
        raise BalanceBotError.of(
            ErrorCode.LIMIT_EXCEEDED,
            f"grid of {free.shape[0]} x {free.shape[1]} = {free.size} cells exceeds the limit "
            f"of {MAX_GRID_CELLS} cells",
            "free",
        )
    return free


class GridAStar:
    """A reusable A* solver for one grid.

    It copies the grid once (with a blocked border) and keeps scratch arrays sized to it; a
    generation counter marks which entries belong to the current search, so a query touches only
    the cells it explores. Queries on one solver are serialised by a lock (the compiled search
    releases the GIL, so separate solvers run in parallel threads).
    """

    def __init__(self, free: np.ndarray) -> None:
        free = check_grid(free)
        self.shape: tuple[int, int] = (int(free.shape[0]), int(free.shape[1]))
        rows, cols = self.shape
        padded = np.zeros((rows + 2, cols + 2), np.bool_)
        padded[1:-1, 1:-1] = free
        self._width = cols + 2
        self._free = padded.ravel()
        n = self._free.size
        self._g = np.empty(n, np.int64)
        self._parent = np.empty(n, np.int32)
        self._stamp = np.zeros(n, np.uint32)
        self._pos = np.empty(n, np.int32)
        # Each cell is in the heap at most once; untouched rows cost no physical memory.
        self._heap = np.empty((n, 2), np.int64)
        self._generation = 0
        self._lock = threading.Lock()

    def is_free(self, cell: tuple[int, int]) -> bool:
        """True when ``cell`` (row, col) is on the grid and free."""
        r, c = cell
        rows, cols = self.shape
        return 0 <= r < rows and 0 <= c < cols and bool(self._free[(r + 1) * self._width + c + 1])

    def _index(self, cell: tuple[int, int], which: str) -> int:
        try:
            r, c = (operator.index(v) for v in cell)
        except (TypeError, ValueError) as exc:
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST, f"{which} must be a (row, col) pair of ints", which
            ) from exc
        rows, cols = self.shape
        if not (0 <= r < rows and 0 <= c < cols):
            code = (
                ErrorCode.START_OUT_OF_BOUNDS if which == "start" else ErrorCode.GOAL_OUT_OF_BOUNDS
            )
            raise BalanceBotError.of(
                code, f"{which} {(r, c)} is off the {rows} x {cols} grid", which
            )
        index = (r + 1) * self._width + c + 1
        if not self._free[index]:
            code = ErrorCode.START_OCCUPIED if which == "start" else ErrorCode.GOAL_OCCUPIED
            raise BalanceBotError.of(code, f"{which} cell {(r, c)} is blocked", which)
        return index

    def solve(self, start: tuple[int, int], goal: tuple[int, int]) -> GridPath:
        """Shortest path from ``start`` to ``goal`` (row, col); NO_VALID_PATH if there is none."""
        s = self._index(start, "start")
        t = self._index(goal, "goal")
        with self._lock:
            if self._generation == _MAX_GENERATION:
                self._stamp.fill(0)
                self._generation = 0
            self._generation += 1
            found = _search(
                self._free, self._width, s, t, np.uint32(self._generation), self._g,
                self._parent, self._stamp, self._pos, self._heap,
            )  # fmt: skip
            if not found:
                raise BalanceBotError.of(
                    ErrorCode.NO_VALID_PATH,
                    f"no path from {tuple(start)} to {tuple(goal)} on the grid",
                )
            cells, diagonal = _trace(self._parent, t, self._width)
        straight = len(cells) - 1 - diagonal
        return GridPath(cells, straight + SQRT2 * diagonal)


def astar(free: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> GridPath:
    """Shortest 8-connected path without corner cutting on the boolean grid ``free``.

    ``start`` and ``goal`` are (row, col). Returns ``GridPath(cells, cost)``, which unpacks as
    ``cells, cost``. Raises BalanceBotError: LIMIT_EXCEEDED for a grid over MAX_GRID_CELLS,
    START/GOAL_OUT_OF_BOUNDS, START/GOAL_OCCUPIED, NO_VALID_PATH. For many queries on one grid,
    keep a :class:`GridAStar`, which reuses its buffers.
    """
    return GridAStar(free).solve(start, goal)
