"""Our OMPL benchmark logs load into ompl_benchmark_statistics' SQLite database."""

from __future__ import annotations

import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from balancebot.evaluation.bench.ompl_log import Experiment, PlannerLog, log_paths, write_log

COLUMNS = (
    ("time", "REAL"),
    ("solved", "BOOLEAN"),
    ("solution length", "REAL"),
    ("status", "ENUM"),
    ("waypoints", "INTEGER"),
)


def statistics_command() -> list[str]:
    script = shutil.which("ompl_benchmark_statistics", path=str(Path(sys.executable).parent))
    if script:
        return [script]
    return [sys.executable, "-m", "ompl.ompl_benchmark_statistics"]


def experiment(name: str) -> Experiment:
    rows_a = ((0.01, True, 9.87, 6, 12), (0.02, False, None, 4, None))
    rows_b = ((0.5, True, 9.5, 6, 10), (0.5, True, float("nan"), 6, 11))
    return Experiment(
        name=name,
        seed=3,
        time_limit_s=0.5,
        memory_limit_mb=1024,
        run_count=2,
        total_time_s=1.03,
        setup="scenario seed-gates-x10\nrobot 0.245 m",
        planners=(
            PlannerLog("balancebot_astar", COLUMNS, rows_a, (("resolution", 0.01),)),
            PlannerLog("geometric_RRTstar", COLUMNS, rows_b),
        ),
    )


def test_round_trip_through_ompl_benchmark_statistics(tmp_path):
    logs = [
        write_log(p, experiment(n))
        for p, n in zip(log_paths(tmp_path / "b.log", ["one", "two"]), ["one", "two"], strict=True)
    ]
    db = tmp_path / "b.db"
    result = subprocess.run(
        [*statistics_command(), *map(str, logs), "-d", str(db)], capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr
    con = sqlite3.connect(db)
    assert [r[0] for r in con.execute("SELECT name FROM experiments ORDER BY id")] == ["one", "two"]
    names = {r[0] for r in con.execute("SELECT name FROM plannerConfigs")}
    assert names == {"balancebot_astar", "geometric_RRTstar"}
    rows = con.execute(
        "SELECT p.name, r.time, r.solved, r.solution_length, r.waypoints "
        "FROM runs r JOIN plannerConfigs p ON r.plannerid = p.id "
        "WHERE r.experimentid = 1 ORDER BY r.id"
    ).fetchall()
    assert rows == [
        ("balancebot_astar", 0.01, 1, 9.87, 12),
        ("balancebot_astar", 0.02, 0, None, None),
        ("geometric_RRTstar", 0.5, 1, 9.5, 10),
        ("geometric_RRTstar", 0.5, 1, None, 11),
    ]


def test_rows_must_match_columns():
    with pytest.raises(ValueError, match="2 values for 5 columns"):
        PlannerLog("x", COLUMNS, ((1.0, True),))
    with pytest.raises(ValueError, match="type"):
        PlannerLog("x", (("time", "FLOAT"),), ())


def test_log_paths():
    assert log_paths(Path("out/b.log"), ["a"]) == [Path("out/b.log")]
    assert log_paths(Path("out/b.log"), ["a", "c"]) == [Path("out/b.a.log"), Path("out/b.c.log")]
