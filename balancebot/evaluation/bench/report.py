"""What a planner benchmark reports: a summary per planner, a CSV of the runs, box plots, and
OMPL's benchmark log with the SQLite database ``ompl_benchmark_statistics`` builds from it.

Medians are taken over the solved runs only; the success rate counts every run.
"""

from __future__ import annotations

import csv
import re
import shutil
import statistics
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import fields
from pathlib import Path

from balancebot.evaluation.bench.ompl_log import (
    STATUS_CRASH,
    STATUS_ENUM,
    STATUS_EXACT,
    STATUS_INVALID_GOAL,
    STATUS_INVALID_START,
    STATUS_TIMEOUT,
    Experiment,
    PlannerLog,
    log_paths,
    write_log,
)
from balancebot.evaluation.bench.runs import BenchConfig, RunRecord
from balancebot.evaluation.bench.sets import BenchCase

OMPL_NAMES = {
    "astar": "balancebot_astar",
    "exact": "balancebot_exact",
    "rrtconnect": "geometric_RRTConnect",
    "rrtstar": "geometric_RRTstar",
    "informedrrtstar": "geometric_InformedRRTstar",
    "bitstar": "geometric_BITstar",
    "prmstar": "geometric_PRMstar",
    "fmt": "geometric_FMT",
    "aorrtc": "geometric_AORRTC",
}
"""Planner names in the log: OMPL's own for its planners, as ``tools.Benchmark`` writes them."""

LOG_COLUMNS = (
    ("time", "REAL"),
    ("solved", "BOOLEAN"),
    ("solution length", "REAL"),
    ("status", "ENUM"),
    ("solution clearance", "REAL"),
    ("solution segments", "INTEGER"),
    ("length ratio", "REAL"),
    ("lap time", "REAL"),
)

STATUS_INFEASIBLE = STATUS_ENUM.index("Infeasible") - 1
STATUS_UNKNOWN = STATUS_ENUM.index("Unknown status") - 1
_STATUS_OF_ERROR = {
    "TIMEOUT": STATUS_TIMEOUT,
    "START_OUT_OF_BOUNDS": STATUS_INVALID_START,
    "START_OCCUPIED": STATUS_INVALID_START,
    "GOAL_OUT_OF_BOUNDS": STATUS_INVALID_GOAL,
    "GOAL_OCCUPIED": STATUS_INVALID_GOAL,
    "NO_VALID_PATH": STATUS_INFEASIBLE,
    "GATE_TOO_NARROW": STATUS_INFEASIBLE,
    "INTERNAL": STATUS_CRASH,
}

SUMMARY_HEADERS = (
    ("planner", "planner"),
    ("runs", "runs"),
    ("success_rate", "success"),
    ("median_time_s", "time s"),
    ("median_length_ratio", "length ratio"),
    ("max_length_ratio", "worst ratio"),
    ("median_min_clearance_m", "clearance m"),
    ("median_waypoints", "waypoints"),
    ("median_lap_time_s", "lap time s"),
    ("median_planned_time_s", "length plan s"),
    ("median_time_planned_time_s", "time plan s"),
    ("median_driven_time_s", "driven s"),
    ("median_optimal_time_s", "optimal s"),
    ("median_time_ratio", "time ratio"),
    ("contacts", "contacts"),
)
"""Summary keys and their short table headings (the table's caption says they are medians)."""


def _median(values: list) -> float | None:
    present = [v for v in values if v is not None]
    return statistics.median(present) if present else None


def summarize(records: Sequence[RunRecord], planners: Sequence[str]) -> list[dict]:
    """One row per planner, in the order given."""
    rows = []
    for planner in planners:
        mine = [r for r in records if r.planner == planner]
        solved = [r for r in mine if r.solved]
        ratios = [r.length_ratio for r in solved if r.length_ratio is not None]
        rows.append(
            {
                "planner": planner,
                "runs": len(mine),
                "solved": len(solved),
                "success_rate": len(solved) / len(mine) if mine else None,
                "median_time_s": _median([r.planning_time_s for r in solved]),
                "median_length_ratio": _median(ratios),
                "max_length_ratio": max(ratios) if ratios else None,
                "median_min_clearance_m": _median([r.min_clearance_m for r in solved]),
                "median_waypoints": _median([r.waypoints for r in solved]),
                "median_lap_time_s": _median([r.lap_time_s for r in solved]),
                "median_planned_time_s": _median([r.planned_time_s for r in solved]),
                "median_time_planned_time_s": _median([r.time_planned_time_s for r in solved]),
                "median_driven_time_s": _median([r.driven_time_s for r in solved]),
                "median_optimal_time_s": _median([r.optimal_time_s for r in solved]),
                "median_time_ratio": _median([r.time_ratio for r in solved]),
                "contacts": sum(bool(r.driven_contact) for r in solved)
                if any(r.driven_contact is not None for r in solved)
                else None,
            }
        )
    return rows


def summary_cells(row: dict) -> list[str]:
    """A summary row's values as table text, in :data:`SUMMARY_HEADERS` order."""
    cells = []
    for key, _ in SUMMARY_HEADERS:
        value = row[key]
        if value is None:
            cells.append("-")
        elif key == "success_rate":
            cells.append(f"{value:.0%} ({row['solved']}/{row['runs']})")
        elif key.endswith("ratio"):
            cells.append(f"{value:.4f}")
        elif isinstance(value, float):
            cells.append(f"{value:.4g}")
        else:
            cells.append(str(value))
    return cells


def summary_table(summary: Sequence[dict], config: BenchConfig):
    """The summary as a rich Table (lap times only when they were measured)."""
    from rich.table import Table

    title = f"planners, {config.runs} runs each, {config.time_limit_s:g} s per leg"
    caption = "medians over solved runs; length ratio = driven length / exact optimum"
    table = Table(title=title, caption=caption)
    optional = {
        "median_lap_time_s": config.kinematic_lap,
        "median_time_planned_time_s": config.timed,
        "median_driven_time_s": config.drive is not None,
        "median_optimal_time_s": config.optimal,
        "median_time_ratio": config.optimal,
        "contacts": config.drive is not None,
    }
    keep = [i for i, (key, _) in enumerate(SUMMARY_HEADERS) if optional.get(key, True)]
    for i in keep:
        table.add_column(
            SUMMARY_HEADERS[i][1], justify="left" if i == 0 else "right", no_wrap=i == 0
        )
    for row in summary:
        cells = summary_cells(row)
        table.add_row(*(cells[i] for i in keep))
    return table


def describe_run(record: RunRecord) -> str:
    """One line for a finished run."""
    what = f"{record.scenario} {record.planner} seed {record.seed}: "
    if not record.solved:
        return what + f"{record.error} after {record.planning_time_s:.3f} s"
    ratio = f" (x{record.length_ratio:.4f})" if record.length_ratio is not None else ""
    return what + f"{record.length_m:.3f} m{ratio} in {record.planning_time_s:.3f} s"


def write_csv(path: Path, records: Sequence[RunRecord]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = [f.name for f in fields(RunRecord)]
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=names)
        writer.writeheader()
        for record in records:
            writer.writerow(record.to_json())
    return path


def write_summary_csv(path: Path, summary: Sequence[dict]) -> Path:
    """The per-planner summary (:func:`summarize`), one row per planner."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(summary[0]) if summary else ["planner"])
        writer.writeheader()
        writer.writerows(summary)
    return path


def summary_csv_path(runs_csv: Path) -> Path:
    """Where the summary goes beside the runs' CSV: ``runs.csv`` -> ``runs-summary.csv``."""
    runs_csv = Path(runs_csv)
    return runs_csv.with_name(f"{runs_csv.stem}-summary{runs_csv.suffix or '.csv'}")


PLOTS = (
    ("planning_time.png", "planning time of the mission (s)"),
    ("length_ratio.png", "length over the exact optimum (%)"),
)


def box_plot_data(records: Sequence[RunRecord], planners: Sequence[str]) -> dict[str, list]:
    """Per plot file, per planner, the values of its solved runs: planning times in seconds,
    and the excess length over the exact optimum in percent."""
    data = {}
    for (filename, _), value in zip(PLOTS, (_solved_time, _excess_percent), strict=True):
        data[filename] = [
            [v for r in records if r.planner == p and (v := value(r)) is not None] for p in planners
        ]
    return data


def write_box_plots(
    folder: Path, records: Sequence[RunRecord], planners: Sequence[str]
) -> list[Path]:
    """The :data:`PLOTS`, one box per planner over :func:`box_plot_data`, every case pooled:
    times on a log scale, the excess length on one that is log above 0.01 % (so near-optimal
    planners stay apart) and linear down to 0."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    title = f"{len({r.scenario for r in records})} cases, solved runs (count)"
    values = box_plot_data(records, planners)
    written = []
    for filename, label in PLOTS:
        data = values[filename]
        fig, ax = plt.subplots(figsize=(max(6.0, 0.9 * len(planners) + 2.0), 4.5))
        ax.boxplot([d if d else [float("nan")] for d in data], showfliers=True)
        ticks = [f"{p} ({len(d)})" for p, d in zip(planners, data, strict=True)]
        ax.set_xticks(range(1, len(planners) + 1), ticks, rotation=30, ha="right")
        if filename == "planning_time.png":
            ax.set_yscale("log")
        else:
            ax.set_yscale("symlog", linthresh=0.01)
            ax.set_ylim(0.0, 1.6 * max((v for d in data for v in d), default=1.0) + 0.01)
        ax.set_ylabel(label)
        ax.set_title(f"{label.split(' (')[0]}: {title}")
        ax.grid(axis="y", alpha=0.3)
        fig.tight_layout()
        path = folder / filename
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


def _solved_time(record: RunRecord) -> float | None:
    return record.planning_time_s if record.solved else None


def _excess_percent(record: RunRecord) -> float | None:
    if not record.solved or record.length_ratio is None:
        return None
    return max(0.0, 100.0 * (record.length_ratio - 1.0))


def status_of(record: RunRecord) -> int:
    if record.solved:
        return STATUS_EXACT
    return _STATUS_OF_ERROR.get(record.error or "", STATUS_UNKNOWN)


def _log_row(record: RunRecord) -> tuple:
    segments = record.waypoints - 1 if record.waypoints is not None else None
    return (
        record.planning_time_s,
        record.solved,
        record.length_m,
        status_of(record),
        record.min_clearance_m,
        segments,
        record.length_ratio,
        record.lap_time_s,
    )


def setup_text(case: BenchCase, time_limit_s: float) -> str:
    """The experiment's set-up notes: the problem, and what the time limit applies to."""
    s, a = case.scenario, case.scenario.arena
    return (
        f"scenario {case.name}: {s.description}\n"
        f"arena x {a.xmin:g}..{a.xmax:g} m, y {a.ymin:g}..{a.ymax:g} m; robot width "
        f"{s.robot.max_width:g} m; {len(s.gates)} gates, {len(s.obstacles)} obstacles, "
        f"{s.laps} laps\n"
        f"time limit {time_limit_s:g} s per planned leg (a run plans the whole mission); "
        f"grid A* resolution {case.resolution_m:g} m"
    )


def experiments(
    records: Sequence[RunRecord], cases: Sequence[BenchCase], config: BenchConfig
) -> list[Experiment]:
    """One OMPL experiment per case with every planner's runs, ordered by seed."""
    planners, time_limit_s = config.planners, config.time_limit_s
    result = []
    for case in cases:
        mine = sorted((r for r in records if r.scenario == case.name), key=lambda r: r.seed)
        if not mine:
            continue
        logs = tuple(
            PlannerLog(
                OMPL_NAMES.get(p, f"balancebot_{p}"),
                LOG_COLUMNS,
                tuple(_log_row(r) for r in mine if r.planner == p),
            )
            for p in planners
        )
        result.append(
            Experiment(
                name=case.name,
                planners=logs,
                seed=min(r.seed for r in mine),
                time_limit_s=time_limit_s,
                memory_limit_mb=0,
                run_count=max(len(log.rows) for log in logs),
                total_time_s=sum(r.planning_time_s for r in mine),
                setup=setup_text(case, time_limit_s),
            )
        )
    return result


def write_ompl_logs(base: Path, exps: Sequence[Experiment]) -> list[Path]:
    """The logs (``base`` for one experiment, ``base.<case>.log`` for several)."""
    names = [re.sub(r"[^A-Za-z0-9._-]+", "_", e.name) for e in exps]
    return [write_log(p, e) for p, e in zip(log_paths(base, names), exps, strict=True)]


def statistics_command() -> list[str] | None:
    """``ompl_benchmark_statistics`` next to this interpreter (the ompl wheel installs it)."""
    script = shutil.which("ompl_benchmark_statistics", path=str(Path(sys.executable).parent))
    return [script] if script else None


def build_database(logs: Sequence[Path], database: Path) -> Path | None:
    """Load the logs into a fresh SQLite database (Planner Arena's input); None when the
    script is not installed. Raises RuntimeError with its output if it fails."""
    command = statistics_command()
    if command is None:
        return None
    database = Path(database)
    # The script appends to an existing database; a bench's database holds that bench only.
    database.unlink(missing_ok=True)
    done = subprocess.run(
        [*command, *map(str, logs), "-d", str(database)], capture_output=True, text=True
    )
    if done.returncode != 0:
        raise RuntimeError(f"ompl_benchmark_statistics failed: {done.stderr.strip()}")
    return database
