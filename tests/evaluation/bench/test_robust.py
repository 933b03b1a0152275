"""``balancebot bench robust``: the distribution, the figures, resume, and a Dask cluster."""

from __future__ import annotations

import json

import pytest

from balancebot.cli.main import main
from balancebot.evaluation.bench import robust
from balancebot.scenario.world import BATTERY_FIELDS, ROBOT_FIELDS

FAST = "seed-gates-x10"  # one lap: a few seconds a run


def test_worlds_are_drawn_reproducibly_within_their_documented_ranges() -> None:
    first, drawn = robust.draw_world(7, 3)
    again, same = robust.draw_world(7, 3)
    assert first == again and drawn == same
    assert robust.draw_world(7, 4)[1] != drawn
    for key, spread in robust.DISTRIBUTION.items():
        assert spread.lo <= drawn[key] <= spread.hi and spread.why
    # Every range is one a world file accepts.
    for key, spread in robust.DISTRIBUTION.items():
        section, _, name = key.partition(".")
        if section == "battery":
            lo, hi = BATTERY_FIELDS[name]
        else:
            lo, hi = ROBOT_FIELDS.get(name, ((0.5, 2.0), None))[0]
        assert lo <= spread.lo and spread.hi <= hi, key
    volts = [robust.draw_world(0, i)[1]["battery.initial_voltage"] for i in range(100)]
    assert min(volts) < 10.0 and max(volts) > 12.4  # from full down to 9.9 V


def _record(run, outcome="finished", time_s=10.0, clearance=0.02) -> dict:
    return {
        "run": run,
        "outcome": outcome,
        "time_s": time_s,
        "fell": outcome == "fell",
        "contact": outcome == "contact",
        "min_clearance_m": clearance,
        "plan_battery_v": 11.0,
        "wall_s": 1.0,
        "cpu_s": 1.0,
    }


def test_the_figures_and_the_targets() -> None:
    records = [
        _record("nominal", time_s=10.0),
        *(_record(i, time_s=10.0 + i / 100) for i in range(99)),
    ]
    figures = robust.summary(records)
    assert figures["finish_rate"] == 1.0 and figures["targets_met"]
    assert figures["time_p95_s"] == pytest.approx(10.0 + 0.95 * 98 / 100)
    slow = [*records, _record(99, "fell", time_s=3.0)]
    figures = robust.summary(slow)
    assert figures["falls"] == 1 and figures["finish_rate"] == 0.99
    assert not figures["targets_met"]  # a fall misses the target whatever the rate
    late = [_record("nominal", time_s=10.0), *(_record(i, time_s=12.0) for i in range(10))]
    assert robust.summary(late)["p95_over_nominal"] == pytest.approx(1.2)
    assert not robust.summary(late)["targets_met"]


def test_runs_go_to_the_results_file_one_by_one_and_resume(tmp_path, capsys) -> None:
    results, plot = tmp_path / "r.jsonl", tmp_path / "p.png"
    base = ["bench", "robust", "--scenario", FAST, "--seed", "5", "--workers", "1"]
    assert main([*base, "--runs", "1", "--results", str(results), "--json"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert first["runs"] == 1 and first["finished"] == 1 and first["nominal_time_s"] > 0
    lines = results.read_text().splitlines()
    assert len(lines) == 2  # the nominal and run 0
    status = main(
        [*base, "--runs", "2", "--results", str(results), "--resume", "--plot", str(plot), "--json"]
    )
    second = json.loads(capsys.readouterr().out)
    assert status == 0 and second["runs"] == 2
    assert len(results.read_text().splitlines()) == 3  # only run 1 was added
    assert plot.stat().st_size > 10_000
    # Another seed cannot resume this file; --resume needs a file.
    other = ["bench", "robust", "--scenario", FAST, "--seed", "6", "--runs", "1"]
    assert main([*other, "--results", str(results), "--resume"]) == 2
    assert "seed 5" in capsys.readouterr().err
    assert main([*other, "--resume"]) == 2


def test_the_same_runs_on_a_dask_cluster(tmp_path, capsys) -> None:
    distributed = pytest.importorskip("distributed")  # the dev extra has it: CI runs this
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        argv = ["bench", "robust", "--scenario", FAST, "--seed", "5", "--runs", "1"]
        assert main([*argv, "--scheduler", cluster.scheduler_address, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["scheduler"] == cluster.scheduler_address and out["runs"] == 1
    local_argv = [*argv, "--workers", "1", "--json"]
    assert main(local_argv) == 0
    local = json.loads(capsys.readouterr().out)
    assert local["time_p50_s"] == out["time_p50_s"]  # the same world, the same run
    assert main([*argv, "--scheduler", "tcp://127.0.0.1:9"]) == 2
