"""The conservative raster: every free cell's whole square is free, and it is not too timid."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.geometry.cspace import INFLATION_TOLERANCE
from balancebot.planner_service.planners.raster import DEFAULT_MARGIN, rasterize, with_blocked


def random_obstacles(rng: np.random.Generator, count: int):
    shapes = []
    for _ in range(count):
        x, y = rng.uniform(-1.0, 1.0, 2)
        if rng.random() < 0.5:
            shapes.append(shapely.Point(x, y).buffer(rng.uniform(0.02, 0.3), quad_segs=16))
        else:
            pts = rng.uniform(-0.3, 0.3, (6, 2)) + np.array([x, y])
            shapes.append(shapely.convex_hull(shapely.multipoints(pts)))
    return shapely.union_all(shapes)


def cell_squares(grid, cells: np.ndarray) -> np.ndarray:
    h, (x0, y0) = grid.resolution, grid.origin
    return shapely.box(
        x0 + cells[:, 1] * h, y0 + cells[:, 0] * h, x0 + (cells[:, 1] + 1) * h,
        y0 + (cells[:, 0] + 1) * h,
    )  # fmt: skip


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    count=st.integers(0, 6),
    resolution=st.floats(0.02, 0.15),
    origin=st.tuples(st.floats(-1.3, -0.9), st.floats(-1.3, -0.9)),
)
def test_free_cells_are_wholly_free_and_blocked_cells_are_near_something(
    seed, count, resolution, origin
):
    rng = np.random.default_rng(seed)
    obstacles = random_obstacles(rng, count)
    bounds = shapely.box(origin[0], origin[1], 1.1, 1.2)
    grid = rasterize(obstacles, bounds, resolution)
    rows, cols = grid.shape
    assert rows * resolution >= 1.1 - origin[1] and cols * resolution >= 1.1 - origin[0]
    free = np.argwhere(grid.free)
    squares = cell_squares(grid, free)
    assert shapely.contains(bounds, squares).all()
    assert not shapely.intersects(obstacles, squares).any()
    # Not over-cautious: a blocked cell's centre is within the band the rule blocks.
    blocked = np.argwhere(~grid.free)
    centres = shapely.points(grid.cell_centres(blocked))
    near = np.minimum(
        shapely.distance(obstacles, centres) if count else np.inf,
        shapely.distance(bounds.exterior, centres),
    )
    outside = ~shapely.contains(bounds, centres)
    band = resolution / math.sqrt(2.0) + DEFAULT_MARGIN + INFLATION_TOLERANCE + 1e-9
    assert ((near <= band) | outside).all()


def test_cell_and_world_coordinates_round_trip():
    grid = rasterize(shapely.Polygon(), shapely.box(-1.0, 0.5, 2.0, 2.0), 0.1)
    assert grid.shape == (15, 30)
    x, y = grid.cell_to_world(3, 7)
    assert (x, y) == pytest.approx((-1.0 + 0.75, 0.5 + 0.35))
    assert grid.world_to_cell(x, y) == (3, 7)
    assert grid.world_to_cell(-1.0 + 1e-12, 0.5 + 1e-12) == (0, 0)
    assert grid.contains_cell(14, 29) and not grid.contains_cell(15, 0)
    # Only the outer ring of cells touches the boundary here.
    assert grid.free[1:-1, 1:-1].all() and not grid.free[0].any() and not grid.free[:, -1].any()


def test_with_blocked_equals_rasterising_everything():
    rng = np.random.default_rng(3)
    base = random_obstacles(rng, 4)
    extra = random_obstacles(rng, 3)
    bounds = shapely.box(-1.2, -1.2, 1.2, 1.2)
    layered = with_blocked(rasterize(base, bounds, 0.03), extra)
    whole = rasterize(shapely.union(base, extra), bounds, 0.03)
    assert np.array_equal(layered.free, whole.free)
    assert not layered.free.flags.writeable


def test_limit_and_bad_resolution():
    bounds = shapely.box(0.0, 0.0, 3.0, 3.0)
    with pytest.raises(BalanceBotError) as info:
        rasterize(shapely.Polygon(), bounds, 0.001)
    assert info.value.code == ErrorCode.LIMIT_EXCEEDED and info.value.field == "resolution"
    for bad in (0.0, -0.1, math.nan):
        with pytest.raises(BalanceBotError) as info:
            rasterize(shapely.Polygon(), bounds, bad)
        assert info.value.code == ErrorCode.INVALID_REQUEST
