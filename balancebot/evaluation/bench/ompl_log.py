"""Write OMPL's benchmark log format, so ``ompl_benchmark_statistics`` loads our runs.

The format is the one ``ompl::tools::Benchmark::saveResultsToFile`` writes (OMPL's
doc/markdown/benchmark.md): a preamble, then per planner its common properties, typed run
properties and one ``;``-separated row per run, ending with ``.``. One file holds one
experiment (one problem); ``ompl_benchmark_statistics a.log b.log -d db`` merges files into one
SQLite database that Planner Arena reads. An empty field is read back as NULL.
"""

from __future__ import annotations

import math
import platform
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

PROPERTY_TYPES = ("BOOLEAN", "INTEGER", "REAL", "ENUM")

# OMPL's PlannerStatus enum, in its order, as Benchmark writes it.
STATUS_ENUM = (
    "status",
    "Unknown status",
    "Invalid start",
    "Invalid goal",
    "Unrecognized goal type",
    "Timeout",
    "Approximate solution",
    "Exact solution",
    "Crash",
    "Abort",
    "Infeasible",
)
STATUS_TIMEOUT = 4
STATUS_EXACT = 6
STATUS_INVALID_START = 1
STATUS_INVALID_GOAL = 2
STATUS_CRASH = 7


@dataclass(frozen=True)
class PlannerLog:
    """One planner's runs: ``columns`` are (name, type) pairs; each row has one value per column.

    Names follow OMPL's (``time``, ``solved``, ``solution length`` ...) so Planner Arena's
    standard plots pick them up.
    """

    name: str
    columns: tuple[tuple[str, str], ...]
    rows: tuple[tuple, ...]
    common: tuple[tuple[str, object], ...] = ()

    def __post_init__(self):
        for name, kind in self.columns:
            if kind not in PROPERTY_TYPES:
                raise ValueError(f"property {name!r}: type {kind!r} not in {PROPERTY_TYPES}")
        for row in self.rows:
            if len(row) != len(self.columns):
                raise ValueError(
                    f"{self.name}: a row has {len(row)} values for {len(self.columns)} columns"
                )


@dataclass(frozen=True)
class Experiment:
    """The preamble: limits in seconds and megabytes; ``setup`` is free text."""

    name: str
    planners: tuple[PlannerLog, ...]
    seed: int
    time_limit_s: float
    memory_limit_mb: float
    run_count: int
    total_time_s: float
    setup: str = ""
    started: datetime = field(default_factory=datetime.now)
    version: str = ""
    hostname: str = field(default_factory=platform.node)


def _value(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return "" if not math.isfinite(value) else f"{value:.9g}"
    return str(value)


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def render(experiment: Experiment) -> str:
    """The log file's text."""
    version = experiment.version or _ompl_version()
    lines = [
        f"OMPL version {version}",
        f"Experiment {_one_line(experiment.name)}",
        "0 experiment properties",
        f"Running on {_one_line(experiment.hostname) or 'unknown'}",
        f"Starting at {experiment.started:%Y-%m-%d %H:%M:%S}",
        "<<<|",
        *experiment.setup.replace("|>>>", "| >>>").splitlines(),
        "|>>>",
        "<<<|",
        _one_line(platform.processor() or platform.machine()),
        "|>>>",
        f"{experiment.seed} is the random seed",
        f"{experiment.time_limit_s:g} seconds per run",
        f"{experiment.memory_limit_mb:g} MB per run",
        f"{experiment.run_count} runs per planner",
        f"{experiment.total_time_s:.6g} seconds spent to collect the data",
        "1 enum type",
        "|".join(STATUS_ENUM),
        f"{len(experiment.planners)} planners",
    ]
    for planner in experiment.planners:
        lines.append(_one_line(planner.name))
        lines.append(f"{len(planner.common)} common properties")
        lines += [f"{k} = {_value(v)}" for k, v in planner.common]
        lines.append(f"{len(planner.columns)} properties for each run")
        lines += [f"{name} {kind}" for name, kind in planner.columns]
        lines.append(f"{len(planner.rows)} runs")
        lines += ["; ".join(_value(v) for v in row) + "; " for row in planner.rows]
        lines.append(".")
    return "\n".join(lines) + "\n"


def write_log(path: Path, experiment: Experiment) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render(experiment), encoding="utf-8")
    return path


def _ompl_version() -> str:
    try:
        from importlib.metadata import version

        return version("ompl")
    except Exception:  # ompl absent or unversioned: the header still needs a value
        return "unknown"


def log_paths(base: Path, names: Sequence[str]) -> list[Path]:
    """One log per experiment: ``base`` itself for one, ``base.<name>.log`` for several."""
    base = Path(base)
    if len(names) == 1:
        return [base]
    stem = base.name[: -len(base.suffix)] if base.suffix else base.name
    return [base.with_name(f"{stem}.{name}{base.suffix or '.log'}") for name in names]
