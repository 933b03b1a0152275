"""What ``balancebot bench planners`` shows and writes: progress, the table, the files."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from balancebot.cli.common import info
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.evaluation.bench import racing, report
from balancebot.evaluation.bench.runs import BenchConfig, RunRecord
from balancebot.evaluation.bench.sets import BenchCase


@contextmanager
def progress(total: int) -> Iterator[Callable[[RunRecord], None]]:
    """A progress bar on a terminal; elsewhere (logs, pipes) one line per finished run."""
    if not sys.stderr.isatty():
        count = 0

        def line(record: RunRecord) -> None:
            nonlocal count
            count += 1
            info(f"[{count}/{total}] {report.describe_run(record)}")

        yield line
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task("bench", total=total)

        def step(record: RunRecord) -> None:
            bar.update(task, advance=1, description=f"{record.scenario} {record.planner}")

        yield step


def run_json(record: RunRecord) -> dict:
    obj = record.to_json()
    if obj["lap_time_s"] is None:
        del obj["lap_time_s"]
    return obj


def write_outputs(
    args: argparse.Namespace,
    records: list[RunRecord],
    summary: list[dict],
    cases: dict[str, BenchCase],
    config: BenchConfig,
) -> dict:
    files: dict = {}
    try:
        if args.csv:
            files["csv"] = str(report.write_csv(Path(args.csv), records))
            path = report.summary_csv_path(Path(args.csv))
            files["summary_csv"] = str(report.write_summary_csv(path, summary))
        if args.plots:
            paths = report.write_box_plots(Path(args.plots), records, config.planners)
            files["plots"] = [str(p) for p in paths]
        if args.ompl_log:
            exps = report.experiments(records, list(cases.values()), config)
            logs = report.write_ompl_logs(Path(args.ompl_log), exps)
            files["ompl_logs"] = [str(p) for p in logs]
            database = report.build_database(logs, Path(args.ompl_log).with_suffix(".db"))
            files["database"] = str(database) if database else None
            if database is None:
                info("ompl_benchmark_statistics not found next to Python: no database built")
    except OSError as exc:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"cannot write {exc.filename}: {exc.strerror}"
        ) from None
    for value in files.values():
        for path in value if isinstance(value, list) else [value]:
            if path:
                info(f"wrote {path}")
    return files


def print_table(
    summary: list[dict], config: BenchConfig, records: list[RunRecord] | None = None
) -> None:
    """The summary table; with ``config.optimal``, the per-scenario racing table of the first
    planner below it."""
    from rich.console import Console

    console = Console(file=sys.stdout, width=max(130, Console().width))
    console.print(report.summary_table(summary, config))
    if config.optimal and records:
        planner = config.planners[0]
        console.print(racing.table(racing.rows(records, planner), planner))
