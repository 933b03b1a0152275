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
    # The file's mechanics, whatever the outcomes (exit 3 when a target is missed: since the
    # bench drives as `control` does, seed 5's run 0 on this course grazes a post by 3 mm).
    assert main([*base, "--runs", "1", "--results", str(results), "--json"]) in (0, 3)
    first = json.loads(capsys.readouterr().out)
    assert first["runs"] == 1 and first["nominal_time_s"] > 0
    lines = results.read_text().splitlines()
    assert len(lines) == 2  # the nominal and run 0
    status = main(
        [*base, "--runs", "2", "--results", str(results), "--resume", "--plot", str(plot), "--json"]
    )
    second = json.loads(capsys.readouterr().out)
    assert status in (0, 3) and second["runs"] == 2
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
        assert main([*argv, "--scheduler", cluster.scheduler_address, "--json"]) in (0, 3)
    out = json.loads(capsys.readouterr().out)
    assert out["scheduler"] == cluster.scheduler_address and out["runs"] == 1
    local_argv = [*argv, "--workers", "1", "--json"]
    assert main(local_argv) in (0, 3)
    local = json.loads(capsys.readouterr().out)
    # The same world, the same run.
    assert local["least_clearance_m"] == out["least_clearance_m"]
    assert local["outcomes"] == out["outcomes"] and local["time_p50_s"] == out["time_p50_s"]
    assert main([*argv, "--scheduler", "tcp://127.0.0.1:9"]) == 2


def test_events_are_drawn_reproducibly_within_their_documented_ranges() -> None:
    """--events: two shoves and an obstacle put down on the plan's path, clear of the posts."""
    import numpy as np

    from balancebot.scenario.loader import load_scenario
    from balancebot.scenario.world import ObstacleAppears, Push

    scenario = load_scenario("task4-gates-3laps")
    t = np.arange(0.0, 24.0, 0.02)
    rows = np.column_stack([t, np.cos(t / 4), np.sin(t / 4), t / 4, 0.25 + 0 * t, 0.25 + 0 * t])
    events, drawn = robust.draw_events(0, 3, scenario, rows)
    assert robust.draw_events(0, 3, scenario, rows) == (events, drawn)
    assert robust.draw_events(0, 4, scenario, rows)[1] != drawn
    pushes = [e for e in events if isinstance(e.what, Push)]
    obstacles = [e for e in events if isinstance(e.what, ObstacleAppears)]
    assert len(pushes) == robust.SHOVES and len(obstacles) == 1
    for key, spread in robust.EVENTS.items():
        kind, _, name = key.partition(".")
        values = [v for k, v in drawn.items() if k.startswith(kind) and k.endswith(name)]
        assert values and spread.why, key
        for value in values:
            if name == "direction_rad":  # from behind or from the front
                value = (value + np.pi / 2) % np.pi - np.pi / 2
            assert spread.lo <= value <= spread.hi, key
    centre = np.array(obstacles[0].what.obstacle.center)
    posts = np.array([p for g in scenario.gates for p in (g.left, g.right)])
    assert np.min(np.hypot(*(posts - centre).T)) >= robust.OBSTACLE_CLEAR_M
    assert np.min(np.hypot(*(rows[:, 1:3] - centre).T)) < 1e-9  # on the path


def test_with_events_a_run_reports_its_replans_and_the_time_it_lost(capsys) -> None:
    argv = ["bench", "robust", "--scenario", "task4-gates-3laps", "--seed", "0", "--runs", "1"]
    assert main([*argv, "--workers", "1", "--events", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["events"] and out["event_distribution"].keys() == robust.EVENTS.keys()
    assert out["events_applied"] == robust.SHOVES + 1 and out["falls"] == out["contacts"] == 0
    assert out["replans"] >= 1 and out["replans_used"] >= 1  # the obstacle at least
    assert out["replan_took_s"]["max"] > 0.0 and out["replan_compute_s"]["max"] > 0.0
    lost = out["time_lost_per_event_s"]
    assert lost is not None and -1.0 < lost["p50"] < 2.0


def test_the_replan_figures_over_the_runs() -> None:
    runs = [
        {
            **_record(0),
            "replans": 2,
            "replans_used": 1,
            "replan_took_s": [0.1, 0.3],
            "replan_compute_s": [0.02, 0.04],
            "events": [{}, {}],
            "time_lost_per_event_s": 0.5,
        },
        {
            **_record(1),
            "replans": 0,
            "replans_used": 0,
            "replan_took_s": [],
            "replan_compute_s": [],
            "events": [],
            "time_lost_per_event_s": None,
        },
    ]
    figures = robust.replan_figures(runs)
    assert figures["replans"] == 2 and figures["replans_used"] == 1
    assert figures["runs_replanned"] == 1 and figures["events_applied"] == 2
    assert figures["replan_took_s"]["max"] == pytest.approx(0.3)
    assert figures["time_lost_per_event_s"]["p50"] == pytest.approx(0.5)
    assert robust.replan_figures(runs[1:])["time_lost_per_event_s"] is None


def test_a_world_that_fell_on_main_is_slowed_for_its_effort_and_finishes() -> None:
    # Seed 0's run 38 (9.95 V, centre of mass +16 %, pitch inertia +21 %, gearbox friction
    # x1.95, 10 ms latency): on main both wheels sat at full duty in every bend, for 1.8 s on
    # lap 2, and it fell on lap 3. The effort watch slows the trajectory as the duty saturates.
    record = robust.run_job(robust.RobustJob("task4-gates-3laps", 0, 38))
    assert record["outcome"] == "finished", record
    assert record["min_effort_scale"] < 1.0 and record["min_clearance_m"] > 0.0


@pytest.mark.parametrize("run", [7, 9])
def test_the_worlds_that_touched_a_post_at_the_full_planned_acceleration_keep_clear(run):
    # Seed 0's runs 7 (10.0 V, gearbox friction x1.75) and 9 (friction x2, centre of mass
    # +13 %, pitch inertia +22 %): planned at the full derived acceleration the body over-leant
    # leaving an S-bend, both duties saturated, the turn was lost and the footprint touched a
    # post (-0.8 and -1.0 cm). The plan's acceleration share (model/margins.py) keeps them clear.
    record = robust.run_job(robust.RobustJob("task4-gates-3laps", 0, run))
    assert record["outcome"] == "finished", record
    assert record["laps"] == 3 and record["min_clearance_m"] > 0.0
