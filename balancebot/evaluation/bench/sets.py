"""The benchmark's problems: named cases and the standard sets of them.

A case name is one of

- a shipped scenario's name or a scenario file's path (``seed-gates-x10``, ``my.yaml``);
- ``gen:SEED:K`` or ``gen:SEED:K:M``: the layout ``scenario generate`` makes from that seed with
  ``K`` gates (and ``M`` circle obstacles);
- ``ompl-circles:Q``: query ``Q`` (0-99) of OMPL's own 2-D disk environment (the OMPL repository's
  ``tests/resources/circle_obstacles.txt`` and ``circle_queries.txt``), a point robot among the
  disks, bounded by their bounding box, start to goal with no gates.

The disk files ship with the package (``data/ompl-circles``, with their source and checksums);
``$BALANCEBOT_BENCH_DATA`` names another folder that holds an ``ompl-circles`` folder.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass
from pathlib import Path

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.scenario import catalog
from balancebot.scenario.generate import LayoutOptions, generate_layout
from balancebot.scenario.loader import load_scenario, parse_scenario
from balancebot.scenario.model import Scenario

GENERATED_PREFIX = "gen:"
CIRCLES_PREFIX = "ompl-circles:"
CIRCLES_DIR = Path("ompl-circles")

EXCLUDED_SHIPPED = frozenset({"seed-table5"})
"""Shipped scenarios left out of the standard set: the report's Table 5 at its printed scale
has gates far narrower than the robot, so it is rejected on loading (GATE_TOO_NARROW)."""

GENERATED_SET = ("gen:1:3", "gen:2:4", "gen:3:5", "gen:4:6", "gen:5:4:3", "gen:6:6:4")
"""Generated layouts of the ``generated`` set: 3 to 6 gates, two with circle obstacles."""

SMALL_ARENA_RESOLUTION_M = 0.01
GRID_CELLS_ACROSS = 1280
"""Grid A* resolution is the arena's larger side over this, but at least 1 cm: the shipped
arenas (up to 12.5 m) get 1 cm cells, OMPL's 64 x 66.6 m disk field 5.2 cm ones (1.6 M cells).
At 10 cm, gaps between its disks close on the grid and A* detours (up to 1.9 x the optimum)."""


@dataclass(frozen=True)
class BenchCase:
    """One benchmark problem: its name, the scenario and the grid A* resolution in metres."""

    name: str
    scenario: Scenario
    resolution_m: float


def bench_data_dir() -> Path:
    """The benchmark data folder: ``$BALANCEBOT_BENCH_DATA``, else the package's own."""
    env = os.environ.get("BALANCEBOT_BENCH_DATA")
    return Path(env) if env else Path(__file__).resolve().parent / "data"


def grid_resolution(scenario: Scenario) -> float:
    """Grid A* cell size in metres for the scenario's arena (see :data:`GRID_CELLS_ACROSS`)."""
    side = max(scenario.arena.width, scenario.arena.height)
    return max(SMALL_ARENA_RESOLUTION_M, round(side / GRID_CELLS_ACROSS, 3))


def standard_set() -> tuple[str, ...]:
    """Every shipped scenario but :data:`EXCLUDED_SHIPPED`."""
    return tuple(n for n in catalog.names() if n not in EXCLUDED_SHIPPED)


def circles_set() -> tuple[str, ...]:
    """All of OMPL's disk-environment queries."""
    return tuple(f"{CIRCLES_PREFIX}{q}" for q in sorted(_circles().queries))


def generated_set() -> tuple[str, ...]:
    return GENERATED_SET


SETS = {"standard": standard_set, "circles": circles_set, "generated": generated_set}


def case_names(
    set_names: list[str] | tuple[str, ...],
    scenarios: list[str] | tuple[str, ...],
    every: int = 1,
) -> tuple[str, ...]:
    """The named sets' cases (every ``every``-th of each set, from its first) then the single
    scenarios, each once, in that order."""
    if every < 1:
        raise BalanceBotError.of(ErrorCode.INVALID_REQUEST, "--every must be at least 1", "every")
    names: list[str] = []
    for set_name in set_names:
        if set_name not in SETS:
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST,
                f"unknown set {set_name!r}; choose one of {', '.join(SETS)}",
                "set",
            )
        names += SETS[set_name]()[::every]
    names += scenarios
    return tuple(dict.fromkeys(names))


def resolve_case(name: str) -> BenchCase:
    """The case a name stands for (see the module's docstring); ``INVALID_SCENARIO`` if none."""
    if name.startswith(GENERATED_PREFIX):
        scenario = _generated(name)
    elif name.startswith(CIRCLES_PREFIX):
        scenario = _circles_query(name)
    else:
        scenario = load_scenario(name)
    return BenchCase(name, scenario, grid_resolution(scenario))


def warm_up_case() -> BenchCase:
    """A tiny problem (one gate, one disk) that runs each planner's whole code path once."""
    scenario = parse_scenario(
        {
            "version": 1,
            "name": "warm-up",
            "arena": {"xmin": -1.0, "xmax": 1.0, "ymin": -1.0, "ymax": 1.0},
            "robot": {"max_width": 0.2},
            "start": {"x": -0.7, "y": -0.7, "theta": 0.0},
            "gates": [{"name": "g", "left": [0.2, 0.25], "right": [0.2, -0.25]}],
            "obstacles": [{"circle": {"center": [-0.3, 0.0], "radius": 0.15}}],
        }
    )
    return BenchCase("warm-up", scenario, SMALL_ARENA_RESOLUTION_M)


def _generated(name: str) -> Scenario:
    parts = name[len(GENERATED_PREFIX) :].split(":")
    try:
        numbers = [int(p) for p in parts]
    except ValueError:
        numbers = []
    if len(numbers) not in (2, 3) or min(numbers) < 0:
        raise BalanceBotError.of(
            ErrorCode.INVALID_SCENARIO,
            f"{name!r}: a generated case is gen:SEED:GATES or gen:SEED:GATES:OBSTACLES "
            "with non-negative integers",
            "scenario",
        )
    seed, gates, *rest = numbers
    layout = generate_layout(seed, LayoutOptions(gates=gates, obstacles=rest[0] if rest else 0))
    return parse_scenario({**layout.to_mapping(), "name": name})


@dataclass(frozen=True)
class _Circles:
    disks: tuple[tuple[float, float, float], ...]
    queries: dict[int, tuple[tuple[float, float], tuple[float, float]]]


def _circles_query(name: str) -> Scenario:
    text = name[len(CIRCLES_PREFIX) :]
    circles = _circles()
    if not text.isdigit() or int(text) not in circles.queries:
        raise BalanceBotError.of(
            ErrorCode.INVALID_SCENARIO,
            f"{name!r}: OMPL's disk environment has queries "
            f"{min(circles.queries)}..{max(circles.queries)}",
            "scenario",
        )
    start, goal = circles.queries[int(text)]
    xs = [x + s * r for x, _, r in circles.disks for s in (-1, 1)]
    ys = [y + s * r for _, y, r in circles.disks for s in (-1, 1)]
    return parse_scenario(
        {
            "version": 1,
            "name": name,
            "description": f"OMPL's 2-D disk environment, query {text}, point robot",
            "arena": {"xmin": min(xs), "xmax": max(xs), "ymin": min(ys), "ymax": max(ys)},
            "robot": {"max_width": 0.0},
            "start": {"x": start[0], "y": start[1], "theta": 0.0},
            "goal": {"x": goal[0], "y": goal[1]},
            "obstacles": [{"circle": {"center": [x, y], "radius": r}} for x, y, r in circles.disks],
        }
    )


@functools.cache
def _circles() -> _Circles:
    folder = bench_data_dir() / CIRCLES_DIR
    try:
        obstacle_lines = (folder / "circle_obstacles.txt").read_text().splitlines()
        query_lines = (folder / "circle_queries.txt").read_text().splitlines()
    except OSError as exc:
        raise BalanceBotError.of(
            ErrorCode.INVALID_SCENARIO,
            f"OMPL's disk environment is not readable ({exc}); set BALANCEBOT_BENCH_DATA to "
            "the folder that holds ompl-circles",
            "scenario",
        ) from None
    # Two header lines ("units: meter", column names), then "id x y r".
    disks = tuple(
        (float(x), float(y), float(r))
        for _, x, y, r in (line.split() for line in obstacle_lines[2:] if line.strip())
    )
    ends: dict[int, dict[str, tuple[float, float]]] = {}
    for line in query_lines:
        if line.strip():
            qid, which, x, y = line.split()
            ends.setdefault(int(qid), {})[which.rstrip(":")] = (float(x), float(y))
    queries = {q: (e["start"], e["goal"]) for q, e in ends.items()}
    return _Circles(disks, queries)
