"""``balancebot bench planners``: its cases, runner, report, OMPL database, resume and service.

The end-to-end tests plan for real, on one-leg problems with 0.05 s per leg.
"""

from __future__ import annotations

import csv
import json
import math
import signal
import sqlite3
import subprocess
import sys

import pytest
from zenoh_fixtures import start_service

from balancebot.cli.main import main
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.evaluation.bench import sets as bench_sets
from balancebot.evaluation.bench.report import (
    STATUS_ENUM,
    box_plot_data,
    status_of,
    summarize,
    write_box_plots,
)
from balancebot.evaluation.bench.runs import (
    BenchAbort,
    BenchConfig,
    BenchRunner,
    RunRecord,
    execute,
    kinematic_lap_time,
    run_keys,
)
from balancebot.evaluation.bench.sets import BenchCase, resolve_case
from balancebot.evaluation.bench.store import ResultsStore
from balancebot.interface.plan import Plan, PlanOptions, Waypoint
from balancebot.planner_service.service.workers import DEFAULT_PLAN_FUNCTION
from balancebot.scenario import catalog
from balancebot.scenario.generate import LayoutOptions, generate_layout
from balancebot.scenario.loader import parse_scenario

CIRCLES = bench_sets.bench_data_dir() / bench_sets.CIRCLES_DIR
FAST = ["--time-limit", "0.05", "--runs", "2"]
DOCUMENTED_RUN_KEYS = {"scenario", "planner", "seed", "solved", "planning_time_s", "length_m",
                     "length_ratio", "min_clearance_m", "waypoints"}  # fmt: skip


def bench(capsys, *args: str) -> tuple[int, dict]:
    status = main(["bench", "planners", *args, "--json"])
    return status, json.loads(capsys.readouterr().out)


# --- the cases ---------------------------------------------------------------------------------


def test_circles_cases_are_ompls_disk_environment():
    disks = [
        tuple(map(float, line.split()[1:]))
        for line in (CIRCLES / "circle_obstacles.txt").read_text().splitlines()[2:]
        if line.strip()
    ]
    ends = {}
    for line in (CIRCLES / "circle_queries.txt").read_text().splitlines():
        if line.strip():
            q, which, x, y = line.split()
            ends[(int(q), which)] = (float(x), float(y))
    assert len(bench_sets.circles_set()) == len(ends) // 2
    case = resolve_case("ompl-circles:7")
    s = case.scenario
    assert s.name == "ompl-circles:7" and s.robot.max_width == 0.0 and not s.gates
    assert (s.start.x, s.start.y) == ends[(7, "start:")]
    assert (s.goal.x, s.goal.y) == ends[(7, "goal:")]
    assert [(*o.center, o.radius) for o in s.obstacles] == disks
    assert s.arena.xmin == min(x - r for x, _, r in disks)
    assert s.arena.ymax == max(y + r for _, y, r in disks)
    assert case.resolution_m > bench_sets.SMALL_ARENA_RESOLUTION_M  # a 64 m field, not 1 cm


def test_the_data_folder_comes_from_the_environment(tmp_path, monkeypatch):
    folder = tmp_path / bench_sets.CIRCLES_DIR
    folder.mkdir(parents=True)
    (folder / "circle_obstacles.txt").write_text("units: meter\n\tx\ty\tr\n1\t5\t5\t1\n")
    (folder / "circle_queries.txt").write_text("0\tstart:\t4.2\t4.2\n0\tgoal:\t5.8\t5.8\n")
    monkeypatch.setenv("BALANCEBOT_BENCH_DATA", str(tmp_path))
    bench_sets._circles.cache_clear()
    try:
        assert bench_sets.circles_set() == ("ompl-circles:0",)
        scenario = resolve_case("ompl-circles:0").scenario
        a = scenario.arena
        assert (a.xmin, a.xmax, a.ymin, a.ymax) == (4.0, 6.0, 4.0, 6.0)
        assert scenario.goal.xy == (5.8, 5.8)
    finally:
        bench_sets._circles.cache_clear()


def test_a_generated_case_is_the_generated_layout():
    case = resolve_case("gen:7:3:2")
    layout = generate_layout(7, LayoutOptions(gates=3, obstacles=2))
    assert case.name == case.scenario.name == "gen:7:3:2"
    assert case.scenario.gates == layout.gates and case.scenario.obstacles == layout.obstacles


@pytest.mark.parametrize(
    "name",
    [
        "gen:x:3",
        "gen:1",
        "gen:1:2:3:4",
        "gen:1:-2",
        "ompl-circles:100",
        "ompl-circles:a",
        "no-such-scenario",
    ],
)
def test_a_bad_case_name_is_an_invalid_scenario(name):
    with pytest.raises(BalanceBotError) as err:
        resolve_case(name)
    assert err.value.code == ErrorCode.INVALID_SCENARIO


def test_the_standard_set_is_the_shipped_scenarios_that_can_be_solved():
    assert set(bench_sets.standard_set()) == set(catalog.names()) - {"seed-table5"}
    names = bench_sets.case_names(["generated", "generated"], ["task2-line", "gen:1:3"])
    assert names == (*bench_sets.GENERATED_SET, "task2-line")
    with pytest.raises(BalanceBotError) as err:
        bench_sets.case_names(["nope"], [])
    assert err.value.code == ErrorCode.INVALID_REQUEST


def test_every_n_th_case_of_a_set_is_kept_and_single_scenarios_all():
    every_4th = bench_sets.case_names(["circles"], ["task2-line"], every=4)
    circles = bench_sets.circles_set()
    assert every_4th == (*circles[::4], "task2-line")
    assert len(every_4th) == len(circles) // 4 + 1
    with pytest.raises(BalanceBotError) as err:
        bench_sets.case_names(["circles"], [], every=0)
    assert (err.value.code, err.value.field) == (ErrorCode.INVALID_REQUEST, "every")


# --- the runner, with a stand-in planner -------------------------------------------------------


def corridor_case() -> BenchCase:
    """A 4 x 2 m arena, a 0.2 m robot, one disk of radius 0.1 whose centre is 0.5 m off y = 0."""
    scenario = parse_scenario(
        {
            "name": "corridor",
            "arena": {"xmin": -2, "xmax": 2, "ymin": -1, "ymax": 1},
            "robot": {"max_width": 0.2},
            "start": {"x": -1, "y": 0},
            "goal": {"x": 1, "y": 0},
            "obstacles": [{"circle": {"center": [0.0, 0.5], "radius": 0.1}}],
        }
    )
    return BenchCase("corridor", scenario, 0.01)


class StandIn:
    """Plans the straight line (``exact`` reports 2 m as its optimum); counts its calls."""

    def __init__(self, fail: dict | None = None):
        self.calls: list[tuple[str, int]] = []
        self.fail = fail or {}

    def __call__(self, case: BenchCase, options) -> Plan:
        self.calls.append((options.planner, options.seed))
        if options.planner in self.fail:
            raise self.fail[options.planner]
        detour = 0.0 if options.planner == "exact" else 0.1 * (options.seed + 1)
        points = [(-1.0, 0.0), (0.0, -detour), (1.0, 0.0)]
        return Plan(
            options.planner,
            case.name,
            sum(map(math.dist, points, points[1:])),
            0.01,
            tuple(Waypoint(x, y) for x, y in points),
            optimal_length_m=2.0 if options.planner == "exact" else None,
        )


def test_the_optimum_is_planned_once_per_case_and_divides_the_length():
    case = corridor_case()
    plan = StandIn()
    runner = BenchRunner(BenchConfig(("rrtstar",), runs=3, time_limit_s=0.1), plan)
    records = list(execute(runner, {case.name: case}, run_keys([case], runner.config)))
    assert plan.calls.count(("exact", 0)) == 1 and len(plan.calls) == 4
    for r in records:
        assert r.solved and r.optimal_length_m == 2.0
        assert r.length_ratio == pytest.approx(r.length_m / 2.0)
        assert r.waypoints == 3


def test_the_exact_planners_own_run_gives_the_optimum():
    case = corridor_case()
    plan = StandIn()
    runner = BenchRunner(BenchConfig(("exact", "astar"), runs=2), plan)
    list(execute(runner, {case.name: case}, run_keys([case], runner.config)))
    assert sorted(plan.calls) == [("astar", 0), ("astar", 1), ("exact", 0), ("exact", 1)]


def test_earlier_runs_give_the_optimum_to_a_resumed_bench():
    case = corridor_case()
    plan = StandIn()
    runner = BenchRunner(BenchConfig(("astar",), runs=1), plan)
    runner.remember([RunRecord("corridor", "astar", 9, True, 0.1, 2.2, 0.73, 0.1, 3, 3.0, 0.5)])
    record = runner.run(case, "astar", 0)
    assert plan.calls == [("astar", 0)]
    assert record.length_ratio == pytest.approx(record.length_m / 3.0)


def test_the_clearance_is_the_exact_distance_to_the_nearest_obstacle():
    case = corridor_case()
    straight = BenchRunner(BenchConfig(("exact",)), StandIn()).run(case, "exact", 0)
    # Centre path y = 0; the disk's edge is 0.5 - 0.1 away, the footprint's edge 0.1 closer.
    assert straight.min_clearance_m == pytest.approx(0.3, abs=1e-12)


def test_a_failed_run_is_a_record_and_a_lost_service_stops_the_bench():
    case = corridor_case()
    timeout = BalanceBotError.of(ErrorCode.TIMEOUT, "out of time")
    runner = BenchRunner(BenchConfig(("rrtstar",)), StandIn(fail={"rrtstar": timeout}))
    record = runner.run(case, "rrtstar", 0)
    assert not record.solved and record.error == "TIMEOUT" and record.length_ratio is None
    assert record.optimal_length_m == 2.0 and STATUS_ENUM[status_of(record) + 1] == "Timeout"
    gone = BenchAbort.of(ErrorCode.TIMEOUT, "no reply")
    runner = BenchRunner(BenchConfig(("astar",)), StandIn(fail={"astar": gone}))
    with pytest.raises(BenchAbort):
        runner.run(case, "astar", 0)


def test_runs_in_flight_at_once_each_finish_once():
    case = corridor_case()
    config = BenchConfig(("astar", "rrtstar", "fmt"), runs=4)
    keys = run_keys([case], config)
    runner = BenchRunner(config, StandIn())
    assert sorted(r.key for r in execute(runner, {case.name: case}, keys, in_flight=3)) == sorted(
        keys
    )
    assert keys[:3] == [("corridor", p, 0) for p in config.planners]


def test_the_kinematic_lap_is_no_faster_than_cruising_speed():
    from balancebot.controller.tracking.pursuit import PursuitParams

    case = corridor_case()
    plan = StandIn()(case, PlanOptions("rrtstar"))
    lap = kinematic_lap_time(case, plan)
    assert lap is not None and lap >= plan.length_m / PursuitParams().desired_speed


# --- the report --------------------------------------------------------------------------------


def test_the_summary_takes_medians_over_solved_runs():
    def rec(seed, solved, time_s, ratio):
        return RunRecord(
            "c",
            "astar",
            seed,
            solved,
            time_s,
            ratio and 2 * ratio,
            ratio,
            0.1,
            4,
            2.0,
            0.5,
            None if solved else "TIMEOUT",
        )

    records = [
        rec(0, True, 0.3, 1.2),
        rec(1, True, 0.1, 1.0),
        rec(2, False, 9.0, None),
        rec(3, True, 0.2, 1.1),
    ]
    (row,) = summarize(records, ["astar"])
    assert row["success_rate"] == 0.75 and row["solved"] == 3 and row["runs"] == 4
    assert row["median_time_s"] == 0.2 and row["median_length_ratio"] == 1.1
    assert row["max_length_ratio"] == 1.2
    (none,) = summarize(records, ["fmt"])
    assert none["runs"] == 0 and none["success_rate"] is None


def test_the_boxes_hold_the_solved_runs_only():
    solved = RunRecord("c", "astar", 0, True, 0.5, 2.02, 1.01, 0.1, 3, 2.0, 0.5)
    failed = RunRecord("c", "astar", 1, False, 9.0, None, None, None, None, 2.0, 0.5, "TIMEOUT")
    data = box_plot_data([solved, failed], ["astar", "fmt"])
    assert data["planning_time.png"] == [[0.5], []]
    assert data["length_ratio.png"][0] == [pytest.approx(1.0)] and data["length_ratio.png"][1] == []


def test_box_plots_are_drawn_for_every_planner(tmp_path):
    import matplotlib.image

    records = [
        RunRecord("c", p, s, True, 0.1 * (s + 1), 2.0, 1.0 + s / 10, 0.1, 3, 2.0, 0.5)
        for p in ("astar", "exact")
        for s in range(3)
    ]
    paths = write_box_plots(tmp_path, records, ["astar", "exact", "fmt"])
    assert [p.name for p in paths] == ["planning_time.png", "length_ratio.png"]
    for path in paths:
        height, width, _ = matplotlib.image.imread(path).shape
        assert height > 200 and width > 200


# --- end to end --------------------------------------------------------------------------------


def test_bench_writes_json_csv_plots_and_an_ompl_database(tmp_path, capsys):
    cases = ["--scenario", "task2-line", "--scenario", "ompl-circles:4"]
    planners = ["--planner", "astar", "--planner", "exact", "--planner", "rrtconnect"]
    files = ["--csv", str(tmp_path / "runs.csv"), "--plots", str(tmp_path),
             "--ompl-log", str(tmp_path / "b.log")]  # fmt: skip
    status, out = bench(capsys, *cases, *planners, *FAST, *files)
    assert status == 0 and out["ok"] is True
    runs = out["runs"]
    assert len(runs) == 2 * 3 * 2 and all(set(r) >= DOCUMENTED_RUN_KEYS for r in runs)
    assert [s["planner"] for s in out["summary"]] == ["astar", "exact", "rrtconnect"]
    for r in runs:
        assert r["solved"], r
        # No collision-free path is shorter than the true optimum, nor touches an obstacle.
        assert r["length_ratio"] >= 1.0 - 1e-9 and r["min_clearance_m"] > 0.0
    with open(tmp_path / "runs.csv", newline="") as handle:
        assert len(list(csv.DictReader(handle))) == len(runs)
    with open(tmp_path / "runs-summary.csv", newline="") as handle:
        assert [row["planner"] for row in csv.DictReader(handle)] == [
            "astar",
            "exact",
            "rrtconnect",
        ]
    assert (tmp_path / "planning_time.png").stat().st_size > 0
    con = sqlite3.connect(out["files"]["database"])
    rows = con.execute(
        "SELECT e.name, p.name, r.solution_length, r.length_ratio, r.solution_segments "
        "FROM runs r JOIN plannerConfigs p ON r.plannerid = p.id "
        "JOIN experiments e ON r.experimentid = e.id ORDER BY r.id"
    ).fetchall()
    names = {"astar": "balancebot_astar", "exact": "balancebot_exact",
             "rrtconnect": "geometric_RRTConnect"}  # fmt: skip
    logged = sorted(  # the log keeps nine significant digits
        (r["scenario"], names[r["planner"]], float(f"{r['length_m']:.9g}"),
         float(f"{r['length_ratio']:.9g}"), r["waypoints"] - 1)
        for r in runs
    )  # fmt: skip
    assert sorted(rows) == logged


def test_the_table_goes_to_stdout_and_progress_to_stderr(capsys):
    args = ["--scenario", "task2-line", "--planner", "exact", "--runs", "1", "--kinematic-lap"]
    assert main(["bench", "planners", *args]) == 0
    out, err = capsys.readouterr()
    assert "exact" in out and "success" in out and "lap" in out
    assert "[1/1] task2-line exact seed 0" in err


@pytest.mark.parametrize(
    ("args", "code"),
    [
        (["--planner", "dijkstra"], "UNKNOWN_PLANNER"),
        (["--runs", "0"], "INVALID_REQUEST"),
        (["--time-limit", "nan"], "INVALID_REQUEST"),
        (["--resume"], "INVALID_REQUEST"),
        (["--scenario", "gen:1"], "INVALID_SCENARIO"),
    ],
)
def test_bad_arguments_exit_2_with_the_contract_error(capsys, args, code):
    status, out = bench(capsys, "--scenario", "task2-line", *args)
    assert status == 2 and out["ok"] is False and out["error"]["code"] == code


def test_resume_refuses_a_results_file_of_another_time_limit(tmp_path, capsys):
    common = ["--scenario", "task2-line", "--planner", "exact", "--runs", "1",
              "--results", str(tmp_path / "r.jsonl")]  # fmt: skip
    assert bench(capsys, *common, "--time-limit", "0.1")[0] == 0
    status, out = bench(capsys, *common, "--time-limit", "0.2", "--resume")
    assert status == 2 and "time-limit" in out["error"]["message"]


def test_resume_refuses_a_file_that_is_not_a_bench_results_file(tmp_path, capsys):
    other = tmp_path / "other.jsonl"
    other.write_text('{"scenario": "task2-line"}\n')
    status, out = bench(capsys, "--scenario", "task2-line", "--results", str(other), "--resume")
    assert status == 2 and out["error"]["code"] == "INVALID_REQUEST"
    assert other.read_text() == '{"scenario": "task2-line"}\n'


def test_an_interrupted_bench_resumes_without_losing_or_repeating_runs(tmp_path, capsys):
    results = tmp_path / "runs.jsonl"
    args = ["--scenario", "seed-gates-x10", "--planner", "astar", "--planner", "exact",
            "--planner", "rrtstar", *FAST, "--results", str(results)]  # fmt: skip
    proc = subprocess.Popen(
        [sys.executable, "-m", "balancebot.cli.main", "bench", "planners", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        # A progress line is printed only once its run is durable in the results file.
        for line in proc.stderr:
            if line.startswith("[1/6]"):
                break
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
        proc.stderr.close()
    before = results.read_text().splitlines()
    assert 1 <= len(before) < 6, "the bench was to be killed in the middle"
    status, out = bench(capsys, *args, "--resume")
    assert status == 0
    keys = [(r["scenario"], r["planner"], r["seed"]) for r in out["runs"]]
    planners = ("astar", "exact", "rrtstar")
    assert sorted(keys) == sorted(("seed-gates-x10", p, s) for p in planners for s in (0, 1))
    stored = ResultsStore(results).load()
    assert len(stored) == 6 and len({(r["planner"], r["seed"]) for r in stored}) == 6
    assert results.read_text().splitlines()[: len(before)] == before
    kept = {(r["planner"], r["seed"]): r for r in map(json.loads, before)}
    for run in out["runs"]:
        if (run["planner"], run["seed"]) in kept:
            earlier = kept[(run["planner"], run["seed"])]
            assert run == {k: v for k, v in earlier.items() if k != "lap_time_s"}


def test_via_the_service_deterministic_planners_match_a_local_run(
    router_endpoint, planner_client, capsys
):
    args = ["--scenario", "seed-gates-x10", "--scenario", "ompl-circles:4",
            "--planner", "astar", "--planner", "exact", *FAST]  # fmt: skip
    status, local = bench(capsys, *args)
    assert status == 0
    services = []
    try:
        for n in (1, 2):
            services.append(start_service(router_endpoint, planner_client.namespace,
                                          planner_client, workers=1, expect_instances=n,
                                          plan_function=DEFAULT_PLAN_FUNCTION))  # fmt: skip
        remote_args = ["--via-service", "--connect", router_endpoint,
                       "--namespace", planner_client.namespace, "--instances", "2"]  # fmt: skip
        status, remote = bench(capsys, *args, *remote_args)
    finally:
        for service in services:
            assert service.stop() == 0, service.stderr()
    assert status == 0, remote
    assert set(remote["service"]["requests_per_instance"]) == {s.instance for s in services}
    same = ("scenario", "planner", "seed", "solved", "length_m", "length_ratio",
            "min_clearance_m", "waypoints", "optimal_length_m")  # fmt: skip
    assert [{k: r[k] for k in same} for r in remote["runs"]] == [
        {k: r[k] for k in same} for r in local["runs"]
    ]


def test_the_results_file_is_the_runs_reported(tmp_path, capsys):
    results = tmp_path / "r.jsonl"
    args = ["--scenario", "task2-line", "--planner", "exact", "--runs", "2",
            "--results", str(results)]  # fmt: skip
    status, out = bench(capsys, *args)
    assert status == 0
    assert [RunRecord.from_json(r).to_json() for r in ResultsStore(results).load()] == [
        {**r, "lap_time_s": None} for r in out["runs"]
    ]
    assert results.read_text().count("\n") == 2


def test_a_timed_bench_records_both_objectives_and_the_driven_time():
    case = resolve_case("seed-gates-x10")
    config = BenchConfig(("astar",), runs=1, timed=True, drive="kinematic")
    record = BenchRunner(config).run(case, "astar", 0)
    assert record.solved
    # The length plan stops at every corner; the time plan drives through without stopping.
    assert record.planned_time_s > record.time_planned_time_s > 0.0
    assert record.driven_contact is False
    assert record.driven_time_s == pytest.approx(record.time_planned_time_s, rel=0.1)
