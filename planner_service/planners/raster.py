"""Rasterise a configuration space into a conservative boolean occupancy grid for the grid A*.

Cell ``(row, col)`` is the closed square ``[x0 + col h, x0 + (col + 1) h] x [y0 + row h,
y0 + (row + 1) h]`` (``h`` the resolution, ``(x0, y0)`` the origin; rows grow with y). It is
free only if the whole square lies inside the bounds and clear of the obstacles, tested as: the
disk of radius ``h / sqrt(2) + margin`` around its centre (which contains the square) touches
neither the obstacles nor the outside of the bounds. The obstacles and the outside are grown by
that radius with :func:`~balancebot.geometry.cspace.conservative_buffer`, whose polygon contains
the exact grown shape, so the test errs only towards "blocked".

Consequence: the straight segment between the centres of two 8-adjacent free cells lies in the
union of their two squares, so every grid move between free cells is free in the geometry given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.geometry.cspace import conservative_buffer
from balancebot.planner_service.planners.grid_astar import MAX_GRID_CELLS

DEFAULT_MARGIN = 1e-6
"""Metres added to the half cell diagonal, so floating-point rounding cannot free a cell that
touches an obstacle."""


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """A conservative occupancy grid: ``free[row, col]`` is True where the whole cell is free.

    origin: world (x, y) of the lower-left corner of cell (0, 0), metres.
    resolution: cell side, metres.
    """

    free: np.ndarray
    origin: tuple[float, float]
    resolution: float

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.free.shape[0]), int(self.free.shape[1]))

    def world_to_cell(self, x: float, y: float) -> tuple[int, int]:
        """The (row, col) of the cell holding the point; may lie off the grid."""
        h = self.resolution
        return (
            math.floor((y - self.origin[1]) / h),
            math.floor((x - self.origin[0]) / h),
        )

    def cell_to_world(self, row: int, col: int) -> tuple[float, float]:
        """The world (x, y) of the cell's centre, metres."""
        h = self.resolution
        return (self.origin[0] + (col + 0.5) * h, self.origin[1] + (row + 0.5) * h)

    def cell_centres(self, cells: np.ndarray) -> np.ndarray:
        """World (x, y) centres, ``(K, 2)``, of ``(K, 2)`` (row, col) cells."""
        cells = np.asarray(cells)
        h = self.resolution
        x = self.origin[0] + (cells[:, 1] + 0.5) * h
        y = self.origin[1] + (cells[:, 0] + 0.5) * h
        return np.column_stack([x, y])

    def contains_cell(self, row: int, col: int) -> bool:
        rows, cols = self.shape
        return 0 <= row < rows and 0 <= col < cols


def grid_shape(bounds: BaseGeometry, resolution: float) -> tuple[int, int]:
    """(rows, cols) of the grid covering the bounds' bounding box; checks the cell limit."""
    if not (isinstance(resolution, int | float) and math.isfinite(resolution) and resolution > 0):
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            f"resolution must be a positive number of metres, got {resolution!r}",
            "resolution",
        )
    xmin, ymin, xmax, ymax = bounds.bounds
    rows = max(1, math.ceil((ymax - ymin) / resolution))
    cols = max(1, math.ceil((xmax - xmin) / resolution))
    if rows * cols > MAX_GRID_CELLS:
        raise BalanceBotError.of(
            ErrorCode.LIMIT_EXCEEDED,
            f"a {resolution:g} m grid of the arena has {rows} x {cols} = {rows * cols} cells, "
            f"over the limit of {MAX_GRID_CELLS}; choose a coarser resolution",
            "resolution",
        )
    return rows, cols


def rasterize(
    obstacles: BaseGeometry,
    bounds: BaseGeometry,
    resolution: float,
    margin: float = DEFAULT_MARGIN,
) -> OccupancyGrid:
    """The conservative grid of ``bounds`` minus ``obstacles`` at ``resolution`` metres.

    ``obstacles`` is where the robot's reference point may not be (the inflated obstacles of a
    configuration space), ``bounds`` where it may be (the shrunken arena), both shapely
    geometries in metres; ``margin`` (metres, >= 0) widens the blocked band. Raises
    LIMIT_EXCEEDED (field ``resolution``) for a grid over MAX_GRID_CELLS cells.
    """
    if bounds.is_empty:
        raise BalanceBotError.of(
            ErrorCode.NO_VALID_PATH, "the arena leaves no room for the footprint", "arena"
        )
    rows, cols = grid_shape(bounds, resolution)
    xmin, ymin, _, _ = bounds.bounds
    grid = OccupancyGrid(np.zeros((rows, cols), np.bool_), (float(xmin), float(ymin)), resolution)
    reach = _reach(resolution, margin)
    # Points of the bounds farther than ``reach`` from their edge (the grown edge contains every
    # point within ``reach`` of it).
    inner = shapely.difference(bounds, conservative_buffer(bounds.boundary, reach))
    shapely.prepare(inner)
    r, c = np.indices((rows, cols))
    centres = grid.cell_centres(np.column_stack([r.ravel(), c.ravel()]))
    grid.free[...] = shapely.intersects_xy(inner, centres[:, 0], centres[:, 1]).reshape(rows, cols)
    _block(grid, obstacles, reach)
    grid.free.flags.writeable = False
    return grid


def with_blocked(
    grid: OccupancyGrid, obstacles: BaseGeometry, margin: float = DEFAULT_MARGIN
) -> OccupancyGrid:
    """A copy of ``grid`` with the cells that touch ``obstacles`` also blocked (same rule as
    :func:`rasterize`); cheap for small obstacles, since only cells near them are tested."""
    out = OccupancyGrid(grid.free.copy(), grid.origin, grid.resolution)
    _block(out, obstacles, _reach(grid.resolution, margin))
    out.free.flags.writeable = False
    return out


def _reach(resolution: float, margin: float) -> float:
    if not (math.isfinite(margin) and margin >= 0.0):
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"margin must be >= 0 metres, got {margin!r}", "margin"
        )
    return resolution / math.sqrt(2.0) + margin


def _block(grid: OccupancyGrid, obstacles: BaseGeometry, reach: float) -> None:
    """Clear, in place, every cell whose centre lies within ``reach`` of ``obstacles``.

    Each part of the grown obstacles is tested only against the cells of its bounding box.
    """
    if obstacles.is_empty:
        return
    h, (x0, y0) = grid.resolution, grid.origin
    rows, cols = grid.shape
    for part in shapely.get_parts(conservative_buffer(obstacles, reach)):
        pxmin, pymin, pxmax, pymax = part.bounds
        c0, c1 = max(0, math.floor((pxmin - x0) / h)), min(cols, math.ceil((pxmax - x0) / h))
        r0, r1 = max(0, math.floor((pymin - y0) / h)), min(rows, math.ceil((pymax - y0) / h))
        if c0 >= c1 or r0 >= r1:
            continue
        xs = x0 + (np.arange(c0, c1) + 0.5) * h
        ys = y0 + (np.arange(r0, r1) + 0.5) * h
        shapely.prepare(part)
        hit = shapely.intersects_xy(part, xs[None, :], ys[:, None])
        grid.free[r0:r1, c0:c1] &= ~hit


def _expanded(box: tuple[float, float, float, float], pad: float) -> tuple[float, ...]:
    xmin, ymin, xmax, ymax = box
    return (xmin - pad, ymin - pad, xmax + pad, ymax + pad)
