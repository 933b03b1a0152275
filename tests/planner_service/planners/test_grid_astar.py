"""Grid A* against an independent Dijkstra (scipy.sparse.csgraph) on the same move graph."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.planner_service.planners import grid_astar
from balancebot.planner_service.planners.grid_astar import MAX_GRID_CELLS, GridAStar, astar


def move_graph(free: np.ndarray) -> coo_matrix:
    """8-connected moves between free cells, cost 1 / sqrt(2), no corner cutting."""
    rows, cols = free.shape
    index = np.arange(free.size).reshape(rows, cols)
    # Pad with blocked cells so that every shifted view stays on the grid.
    pad = np.zeros((rows + 2, cols + 2), bool)
    pad[1:-1, 1:-1] = free

    def shifted(dr: int, dc: int) -> np.ndarray:
        return pad[1 + dr : 1 + dr + rows, 1 + dc : 1 + dc + cols]

    src, dst, cost = [], [], []
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if (dr, dc) == (0, 0):
                continue
            legal = free & shifted(dr, dc)
            if dr and dc:
                legal &= shifted(dr, 0) & shifted(0, dc)
            r, c = np.nonzero(legal)
            src.append(index[r, c])
            dst.append(index[r + dr, c + dc])
            cost.append(np.full(len(r), math.sqrt(2.0) if dr and dc else 1.0))
    edges = (np.concatenate(cost), (np.concatenate(src), np.concatenate(dst)))
    return coo_matrix(edges, shape=(free.size, free.size))


def check_path(free: np.ndarray, cells: np.ndarray, start, goal) -> float:
    """Assert the path is a legal walk from start to goal; return its length from its steps."""
    assert cells.ndim == 2 and cells.shape[1] == 2
    assert tuple(cells[0]) == tuple(start) and tuple(cells[-1]) == tuple(goal)
    assert all(free[r, c] for r, c in cells)
    length = 0.0
    for (r0, c0), (r1, c1) in itertools.pairwise(cells):
        dr, dc = int(r1 - r0), int(c1 - c0)
        assert max(abs(dr), abs(dc)) == 1, "consecutive cells must be adjacent"
        if dr and dc:
            assert free[r0 + dr, c0] and free[r0, c0 + dc], "corner cut"
            length += math.sqrt(2.0)
        else:
            length += 1.0
    return length


@st.composite
def grid_queries(draw):
    rows = draw(st.integers(1, 24))
    cols = draw(st.integers(1, 24))
    density = draw(st.floats(0.0, 0.45))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    free = rng.random((rows, cols)) >= density
    free_cells = np.argwhere(free)
    if len(free_cells) == 0:
        free[0, 0] = True
        free_cells = np.argwhere(free)
    i = draw(st.integers(0, len(free_cells) - 1))
    j = draw(st.integers(0, len(free_cells) - 1))
    return free, tuple(map(int, free_cells[i])), tuple(map(int, free_cells[j]))


@settings(max_examples=300, deadline=None)
@given(grid_queries())
def test_matches_dijkstra_on_random_grids(query):
    free, start, goal = query
    cols = free.shape[1]
    expected = dijkstra(move_graph(free), indices=start[0] * cols + start[1])[
        goal[0] * cols + goal[1]
    ]
    if math.isinf(expected):
        with pytest.raises(BalanceBotError) as info:
            astar(free, start, goal)
        assert info.value.code == ErrorCode.NO_VALID_PATH
        return
    cells, cost = astar(free, start, goal)
    assert cost == pytest.approx(expected, abs=1e-9)
    assert check_path(free, cells, start, goal) == pytest.approx(cost, abs=1e-9)


def test_open_grid_costs_the_octile_distance():
    free = np.ones((30, 40), bool)
    for goal in [(0, 0), (29, 39), (5, 30), (29, 0), (12, 12)]:
        dr, dc = abs(goal[0] - 7), abs(goal[1] - 11)
        cells, cost = astar(free, (7, 11), goal)
        assert cost == pytest.approx(max(dr, dc) + (math.sqrt(2.0) - 1.0) * min(dr, dc))
        assert check_path(free, cells, (7, 11), goal) == pytest.approx(cost)


def test_diagonal_through_a_corner_is_not_a_path():
    free = np.array([[True, False], [False, True]])
    with pytest.raises(BalanceBotError) as info:
        astar(free, (0, 0), (1, 1))
    assert info.value.code == ErrorCode.NO_VALID_PATH


def test_corner_forces_the_detour_around_the_block():
    free = np.ones((3, 3), bool)
    free[1, 1] = False
    cells, cost = astar(free, (0, 0), (2, 2))
    assert cost == pytest.approx(4.0)  # no diagonal is legal next to the block
    assert check_path(free, cells, (0, 0), (2, 2)) == pytest.approx(4.0)


def test_start_equals_goal():
    cells, cost = astar(np.ones((3, 3), bool), (1, 2), (1, 2))
    assert cells.tolist() == [[1, 2]] and cost == 0.0


def test_reused_solver_matches_fresh_ones_and_survives_generation_wrap():
    rng = np.random.default_rng(7)
    free = rng.random((40, 50)) > 0.3
    cells = np.argwhere(free)
    pairs = [tuple(map(tuple, cells[rng.integers(len(cells), size=2)])) for _ in range(30)]
    solver = GridAStar(free)
    solver._generation = grid_astar._MAX_GENERATION - 10  # force the wrap-around mid-run
    for start, goal in pairs:
        try:
            fresh = astar(free, start, goal)
        except BalanceBotError as exc:
            with pytest.raises(BalanceBotError) as again:
                solver.solve(start, goal)
            assert again.value.code == exc.code == ErrorCode.NO_VALID_PATH
            continue
        reused = solver.solve(start, goal)
        assert np.array_equal(reused.cells, fresh.cells)
        assert reused.cost == fresh.cost


@pytest.mark.parametrize(
    ("start", "goal", "code", "field"),
    [
        ((-1, 0), (0, 0), ErrorCode.START_OUT_OF_BOUNDS, "start"),
        ((0, 0), (0, 5), ErrorCode.GOAL_OUT_OF_BOUNDS, "goal"),
        ((1, 1), (0, 0), ErrorCode.START_OCCUPIED, "start"),
        ((0, 0), (1, 1), ErrorCode.GOAL_OCCUPIED, "goal"),
        ((0.5, 0), (0, 0), ErrorCode.INVALID_REQUEST, "start"),
    ],
)
def test_bad_endpoints(start, goal, code, field):
    free = np.ones((3, 5), bool)
    free[1, 1] = False
    with pytest.raises(BalanceBotError) as info:
        astar(free, start, goal)
    assert info.value.code == code and info.value.field == field


def test_grid_over_the_limit_and_wrong_type():
    with pytest.raises(BalanceBotError) as info:
        GridAStar(np.ones((MAX_GRID_CELLS // 1000 + 1, 1000), bool))
    assert info.value.code == ErrorCode.LIMIT_EXCEEDED
    with pytest.raises(BalanceBotError) as info:
        GridAStar(np.ones((4, 4), np.uint8))
    assert info.value.code == ErrorCode.INVALID_REQUEST
