"""``balancebot bench grid MAP SCEN``: the grid A* on a MovingAI benchmark, against pyastar2d.

Every scen row (or the first ``--limit``) is solved; a row is a mismatch when the path's cost
differs from the scen's optimal length by more than ``1e-5 L + 1e-4`` (the files print about 6
significant digits). Time per query is wall time of one public call (validation, search and the
path array) on a solver that keeps its buffers between queries.

The peer, pyastar2d (a C++ A*; imported only here, absent -> ``"peer": null``), gets the same
queries in the same run, interleaved with ours (alternating which goes first) so that load on
the machine hits both alike. It is called in its closest mode, ``allow_diagonal=True`` with
weights 1 (free) and inf (blocked): its diagonal steps cost 1 and it cuts corners, so its
lengths differ and only its time is compared. Both get a warm-up call first (numba's compile
or cache load, first-touch of buffers), and the garbage collector is paused while timing.
"""

from __future__ import annotations

import argparse
import gc
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from balancebot.cli.common import add_json_flag, bounded_int, emit_json, formatter, info
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.evaluation.bench.movingai import GridMap, ScenRow, read_map, read_scen
from balancebot.planner_service.planners.grid_astar import GridAStar

PEER_NAME = "pyastar2d"
Query = Callable[[tuple[int, int], tuple[int, int]], object]


def register(sub) -> None:
    parser = sub.add_parser(
        "grid",
        help="grid A* on a MovingAI map: optimality and time per query vs pyastar2d",
        description="Run the grid A* on every row of a MovingAI scen file, count rows whose "
        "cost misses the optimal length (tolerance 1e-5 L + 1e-4) and time each query, with "
        "pyastar2d timed on the same queries as the peer.",
        formatter_class=formatter,
    )
    parser.add_argument("map", metavar="MAP", help="MovingAI .map file")
    parser.add_argument("scen", metavar="SCEN", help="its .map.scen file")
    parser.add_argument(
        "--limit",
        type=bounded_int(1, 10_000_000),
        default=None,
        metavar="N",
        help="only the first N rows (None: all)",
    )
    parser.add_argument("--no-peer", action="store_true", help=f"do not run the peer ({PEER_NAME})")
    add_json_flag(parser)
    parser.set_defaults(func=run)


@dataclass(frozen=True)
class GridBench:
    """Outcome of a run: errors in cells, times in milliseconds (one per query)."""

    map_name: str
    mismatches: tuple[dict, ...]
    max_abs_error: float
    times_ms: np.ndarray
    peer_times_ms: np.ndarray | None

    def to_json(self) -> dict:
        obj = {
            "map": self.map_name,
            "queries": len(self.times_ms),
            "mismatches": len(self.mismatches),
            "max_abs_error": self.max_abs_error,
            "time_per_query_ms": _stats(self.times_ms),
            "peer": None,
            "mismatch_examples": list(self.mismatches[:5]),
        }
        if self.peer_times_ms is not None:
            obj["peer"] = {"name": PEER_NAME, "time_per_query_ms": _stats(self.peer_times_ms)}
            obj["median_time_ratio"] = float(
                np.median(self.times_ms) / np.median(self.peer_times_ms)
            )
        return obj


def run(args: argparse.Namespace) -> int:
    grid = read_map(args.map)
    rows = read_scen(args.scen)
    if args.limit is not None:
        if args.limit < 1:
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST, f"--limit must be >= 1, got {args.limit}", "limit"
            )
        rows = rows[: args.limit]
    _check_sizes(grid, rows, args.scen)
    peer = None if args.no_peer else _peer(grid)
    result = bench(grid, rows, peer)
    if args.json:
        emit_json({"ok": True, **result.to_json()})
    else:
        _print_table(result)
    return 0


def bench(grid: GridMap, rows: tuple[ScenRow, ...], peer: Query | None) -> GridBench:
    """Solve and time every row; ``peer`` (or None) is timed on the same queries."""
    solver = GridAStar(grid.free)
    if not rows:
        raise BalanceBotError.of(ErrorCode.INVALID_REQUEST, "the scen file has no rows", "scen")
    solver.solve(rows[0].start, rows[0].goal)
    if peer is not None:
        peer(rows[0].start, rows[0].goal)
    ours, theirs = np.empty(len(rows)), np.empty(len(rows))
    mismatches: list[dict] = []
    max_error = 0.0
    step = max(1, len(rows) // 10)
    gc.disable()
    try:
        for i, row in enumerate(rows):
            if peer is not None and i % 2:
                theirs[i] = _timed(peer, row)[1]
            cost, ours[i] = _timed(lambda s, g: _cost(solver, s, g), row)
            if peer is not None and not i % 2:
                theirs[i] = _timed(peer, row)[1]
            error = abs(cost - row.optimal_length)
            max_error = max(max_error, error)
            if not error <= 1e-5 * row.optimal_length + 1e-4:
                mismatches.append({"row": i, "expected": row.optimal_length, "got": cost})
            if (i + 1) % step == 0 or i + 1 == len(rows):
                info(f"{grid.name}: {i + 1}/{len(rows)} queries, {len(mismatches)} mismatches")
    finally:
        gc.enable()
    return GridBench(
        grid.name, tuple(mismatches), max_error, ours, theirs if peer is not None else None
    )


def _cost(solver: GridAStar, start: tuple[int, int], goal: tuple[int, int]) -> float:
    try:
        return solver.solve(start, goal).cost
    except BalanceBotError as exc:
        if exc.code != ErrorCode.NO_VALID_PATH:
            raise
        return float("inf")


def _timed(fn: Query, row: ScenRow) -> tuple[object, float]:
    began = time.perf_counter()
    out = fn(row.start, row.goal)
    return out, (time.perf_counter() - began) * 1e3


def _peer(grid: GridMap) -> Query | None:
    try:
        import pyastar2d
    except ImportError:
        info(f"{PEER_NAME} is not installed (pip install '.[dev]'): no peer timings")
        return None
    weights = np.where(grid.free, np.float32(1.0), np.float32(np.inf)).astype(np.float32)

    def query(start: tuple[int, int], goal: tuple[int, int]) -> object:
        return pyastar2d.astar_path(weights, start, goal, allow_diagonal=True)

    return query


def _check_sizes(grid: GridMap, rows: tuple[ScenRow, ...], scen: str) -> None:
    for i, row in enumerate(rows):
        if (row.width, row.height) != (grid.width, grid.height):
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST,
                f"{scen} row {i + 1} is for a {row.width} x {row.height} map, but {grid.name} "
                f"is {grid.width} x {grid.height}",
                "scen",
            )


def _stats(times_ms: np.ndarray) -> dict:
    return {"median": float(np.median(times_ms)), "p90": float(np.percentile(times_ms, 90))}


def _print_table(result: GridBench) -> None:
    from rich.console import Console
    from rich.table import Table

    obj = result.to_json()
    table = Table(title=f"grid A* on {result.map_name}, {obj['queries']} queries")
    for header in ("solver", "mismatches", "max abs error", "median ms", "p90 ms"):
        table.add_column(header, justify="left" if header == "solver" else "right")
    t = obj["time_per_query_ms"]
    table.add_row(
        "balancebot astar", str(obj["mismatches"]), f"{result.max_abs_error:.2e}",
        f"{t['median']:.3f}", f"{t['p90']:.3f}",
    )  # fmt: skip
    if obj["peer"] is not None:
        p = obj["peer"]["time_per_query_ms"]
        table.add_row(PEER_NAME, "-", "-", f"{p['median']:.3f}", f"{p['p90']:.3f}")
    console = Console()
    console.print(table)
    if obj["peer"] is not None:
        console.print(f"median time ratio (ours / {PEER_NAME}): {obj['median_time_ratio']:.2f}")
