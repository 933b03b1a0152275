"""The ``astar`` leg planner: the report's grid A* on a conservative raster of the C-space.

Per set of closed gates it keeps one
:class:`~balancebot.planner_service.planners.raster.OccupancyGrid` (the gate-free raster, with that
set's inflated obstacles blocked on top), its A* solver and its
connected components. A leg runs from the world start point to the centre of a nearby free cell
it can reach by an exact free segment, along the grid path, and on to the goal point the same
way. Cells whose move graph (8-connected without corner cutting, which links the same cells as
4-connectivity) does not join start and goal are skipped when choosing those cells, so a point
whose nearest cell sits in a pocket cut off by the raster's conservativeness still connects.

Rasters are kept between missions in a process-wide cache bounded by total cells
(:data:`RASTER_CACHE_CELLS`), keyed by the scenario's value, the resolution and the closed
gates: a service worker that answers many queries about one arena rasterises it once, as Nav2
keeps its costmap. Cached entries are immutable apart from each solver's scratch arrays, which
its own lock guards, so sharing them between planners and threads is safe.

The polyline is the cell-centre path with collinear runs merged (the same curve, fewer vertices)
plus the two real endpoints; shortcutting and the exact check of the whole polyline happen in
the mission planner. Grid moves between free cells are free by the raster's construction.
A* always runs to completion: its time is bounded by the grid limit, not by ``time_limit_s``.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.geometry.cspace import ConfigurationSpace
from balancebot.interface.plan import PlanOptions
from balancebot.planner_service.planners.grid_astar import GridAStar
from balancebot.planner_service.planners.legs import LegPath, Point
from balancebot.planner_service.planners.raster import OccupancyGrid, rasterize, with_blocked
from balancebot.scenario.model import Scenario

MAX_CONNECTOR_CELLS = 256
"""Most candidate cells tried (each with an exact segment check) to connect one endpoint."""

RASTER_CACHE_CELLS = 16_000_000
"""Total grid cells the process-wide raster cache may hold (about 1 GB at most with the A*
solvers' scratch arrays); the least recently used gate sets are dropped first."""

_SLACK_CELLS = 4
"""Candidates up to this many cells farther than the nearest connectable one are also kept, so
that one in the other endpoint's component can be chosen."""


@dataclass(frozen=True, eq=False)
class _GateSetGrid:
    space: ConfigurationSpace
    grid: OccupancyGrid
    solver: GridAStar
    labels: np.ndarray


class _GridCache:
    """A least-recently-used map of gate-set grids, bounded by their total cell count."""

    def __init__(self, max_cells: int) -> None:
        self._max_cells = max_cells
        self._entries: OrderedDict[tuple, _GateSetGrid] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: tuple, build) -> _GateSetGrid:
        with self._lock:
            entry = self._entries.get(key)
            if entry is not None:
                self._entries.move_to_end(key)
                return entry
            entry = build()
            self._entries[key] = entry
            while len(self._entries) > 1 and self._cells() > self._max_cells:
                self._entries.popitem(last=False)
            return entry

    def _cells(self) -> int:
        return sum(e.grid.free.size for e in self._entries.values())

    def clear(self) -> None:
        with self._lock:
            self._entries.clear()


_RASTERS = _GridCache(RASTER_CACHE_CELLS)


class GridLegPlanner:
    """Grid A* legs for one scenario at ``options.resolution_m`` metres per cell.

    Safe to share between threads: rasters come from the process-wide cache, built under its
    lock, and each solver serialises its own queries.
    """

    def __init__(self, scenario: Scenario, options: PlanOptions) -> None:
        self._scenario = scenario
        self._resolution = options.resolution_m
        self._open = ConfigurationSpace(scenario, frozenset())

    def plan_leg(
        self,
        start: Point,
        goal: Point,
        closed_gates: frozenset[str],
        time_limit_s: float,
    ) -> LegPath:
        """Grid path from ``start`` to ``goal`` (metres) with ``closed_gates`` closed.

        Raises START_OCCUPIED / GOAL_OCCUPIED for an endpoint whose footprint collides, and
        NO_VALID_PATH when the grid joins no cell reachable from the start with one reachable
        from the goal.
        """
        entry = self._gate_set(frozenset(closed_gates))
        for name, p, code in (
            ("start", start, ErrorCode.START_OCCUPIED),
            ("goal", goal, ErrorCode.GOAL_OCCUPIED),
        ):
            if not entry.space.point_free(*p):
                raise BalanceBotError.of(code, f"{name} {p} is not free for the footprint", name)
        s_cell, g_cell = _linked_cells(entry, start, goal)
        cells = entry.solver.solve(s_cell, g_cell).cells
        centres = entry.grid.cell_centres(_merge_collinear(cells))
        points = [tuple(map(float, start)), *map(tuple, centres.tolist()), tuple(map(float, goal))]
        return LegPath(tuple(_drop_repeats(points)))

    def grid(self, closed_gates: frozenset[str]) -> OccupancyGrid:
        """The occupancy grid used with these gates closed (for plots and tests)."""
        return self._gate_set(frozenset(closed_gates)).grid

    def _gate_set(self, closed: frozenset[str]) -> _GateSetGrid:
        # The base (every gate open) is fetched first: builds run under the cache's lock.
        base = self._gate_set(frozenset()) if closed else None
        return _RASTERS.get(
            (self._scenario, self._resolution, closed), lambda: self._build(closed, base)
        )

    def _build(self, closed: frozenset[str], base: _GateSetGrid | None) -> _GateSetGrid:
        space = self._open.with_closed_gates(closed)
        if base is not None:
            grid = with_blocked(base.grid, space.inflated_obstacles)
        else:
            grid = rasterize(
                self._open.inflated_obstacles, self._open.bounds_shrunk, self._resolution
            )
        grid.free.setflags(write=False)
        labels, _ = ndimage.label(grid.free)  # default structure: 4-connectivity
        return _GateSetGrid(space, grid, GridAStar(grid.free), labels)


def _linked_cells(entry: _GateSetGrid, start: Point, goal: Point) -> tuple[tuple, tuple]:
    """The nearest start and goal cells, in that order of preference, in one component.

    The nearest pair nearly always shares a component, so the other candidates (each costing an
    exact segment check) are only listed when it does not.
    """
    starts, goals = _connectors(entry, start), _connectors(entry, goal)
    s_first, g_first = next(starts, None), next(goals, None)
    if s_first is not None and g_first is not None:
        if entry.labels[s_first] == entry.labels[g_first]:
            return s_first, g_first
        goal_cells = [g_first, *goals]
        for s_cell in (s_first, *starts):
            label = entry.labels[s_cell]
            for g_cell in goal_cells:
                if entry.labels[g_cell] == label:
                    return s_cell, g_cell
    raise BalanceBotError.of(
        ErrorCode.NO_VALID_PATH,
        f"no grid path joins {start} and {goal} at {entry.grid.resolution:g} m resolution",
    )


def _connectors(entry: _GateSetGrid, p: Point) -> Iterator[tuple[int, int]]:
    """Free cells whose centre the point reaches by an exact free segment, nearest first, up to
    ``_SLACK_CELLS`` beyond the nearest such cell (and at most MAX_CONNECTOR_CELLS tried)."""
    grid = entry.grid
    h = grid.resolution
    row, col = grid.world_to_cell(*p)
    rows, cols = grid.shape
    tried, found_at, radius = 0, math.inf, 2
    done: set[tuple[int, int]] = set()
    while tried < MAX_CONNECTOR_CELLS and radius <= 2 * max(rows, cols):
        r0, r1 = max(0, row - radius), min(rows, row + radius + 1)
        c0, c1 = max(0, col - radius), min(cols, col + radius + 1)
        rr, cc = np.nonzero(grid.free[r0:r1, c0:c1])
        cand = np.column_stack([rr + r0, cc + c0])
        dist = np.hypot(*(grid.cell_centres(cand) - np.asarray(p, float)).T)
        # Only cells within ``radius`` cells are complete in this window.
        for k in np.lexsort((cand[:, 1], cand[:, 0], dist)):
            if dist[k] > radius * h or dist[k] > found_at + _SLACK_CELLS * h:
                break
            cell = (int(cand[k, 0]), int(cand[k, 1]))
            if cell in done:
                continue
            done.add(cell)
            tried += 1
            if entry.space.segment_free(p, grid.cell_to_world(*cell)):
                found_at = min(found_at, float(dist[k]))
                yield cell
            if tried >= MAX_CONNECTOR_CELLS:
                return
        if found_at + _SLACK_CELLS * h <= radius * h:
            return
        radius *= 2


def _merge_collinear(cells: np.ndarray) -> np.ndarray:
    """The cells where the path turns, plus its two ends."""
    if len(cells) <= 2:
        return cells
    steps = np.diff(cells, axis=0)
    turns = np.any(steps[1:] != steps[:-1], axis=1)
    keep = np.concatenate([[True], turns, [True]])
    return cells[keep]


def _drop_repeats(points: list[Point]) -> list[Point]:
    out = [points[0]]
    for p in points[1:]:
        if p != out[-1]:
            out.append(p)
    if len(out) == 1:
        out.append(points[-1])
    return out
