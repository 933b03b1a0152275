"""``balancebot plan``: JSON per docs/interface.md for every planner, plots, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from plan_checks import plan_problems

from balancebot.cli.main import main
from balancebot.interface.plan import PLANNER_IDS
from balancebot.scenario.loader import load_scenario

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


@pytest.mark.parametrize("planner", PLANNER_IDS)
def test_plan_json_for_every_planner(capsys, planner: str) -> None:
    status, out, err = _run(
        capsys, "plan", "task4-gates-3laps", "--planner", planner, "--time-limit", "0.1", "--json"
    )
    assert status == 0, err
    assert out.count("\n") == 1
    reply = json.loads(out)
    assert reply["ok"] is True
    plan = reply["plan"]
    assert plan["planner"] == planner and plan["scenario"] == "task4-gates-3laps"
    assert plan["length_m"] > 0 and plan["planning_time_s"] > 0
    waypoints = plan["waypoints"]
    assert set(waypoints[0]) == {"x", "y", "kind", "gate"}
    assert waypoints[0]["kind"] == "start" and waypoints[-1]["kind"] == "goal"
    assert {w["kind"] for w in waypoints} <= {"start", "enter", "exit", "turn", "goal"}
    assert all((w["gate"] is not None) == (w["kind"] in ("enter", "exit")) for w in waypoints)
    assert {"from", "to", "length_m", "planning_time_s"} <= set(plan["legs"][0])
    assert ("optimal_length_m" in plan) == (planner == "exact")
    points = [(w["x"], w["y"]) for w in waypoints]
    assert plan_problems(load_scenario("task4-gates-3laps"), points) == []


def test_plan_text_summary(capsys) -> None:
    status, out, _ = _run(capsys, "plan", "seed-gates-x10")
    assert status == 0
    first, *legs = out.splitlines()
    assert first.startswith("astar on seed-gates-x10:") and " m in 9 legs" in first
    assert legs[0].split()[:3] == ["start", "->", "g1.enter"]
    assert legs[-1].split()[:3] == ["g4.exit", "->", "goal"]


def test_plan_help_shows_the_defaults(capsys) -> None:
    with pytest.raises(SystemExit) as done:
        main(["plan", "--help"])
    assert done.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    for default in ("(default: astar)", "(default: 1.0)", "(default: 0)", "(default: 0.01)"):
        assert default in text
    for option in ("--planner", "--time-limit", "--seed", "--resolution", "--json", "--plot"):
        assert option in text


@pytest.mark.parametrize(
    ("argv", "code", "field"),
    [
        (["seed-gates-x10", "--planner", "rrt-sharp"], "UNKNOWN_PLANNER", "planner"),
        (["no-such-scenario"], "INVALID_SCENARIO", None),
        (["seed-table5"], "GATE_TOO_NARROW", "gates[0]"),
        (["seed-gates-x10", "--time-limit", "-1"], "INVALID_REQUEST", "--time-limit"),
        (["seed-gates-x10", "--seed", "one"], "INVALID_REQUEST", "--seed"),
    ],
)
def test_plan_errors_are_one_line_and_contract_json(capsys, argv, code, field) -> None:
    status, out, err = _run(capsys, "plan", *argv, "--json")
    assert status == 2
    reply = json.loads(out)
    assert reply["ok"] is False and reply["error"]["code"] == code
    if field is not None:
        assert reply["error"]["field"] == field
    # One line per problem (a scenario may have several), never a traceback.
    lines = err.strip().splitlines()
    assert lines and all(line.startswith("balancebot: error:") for line in lines)


def test_an_occupied_start_file_is_start_occupied(capsys, tmp_path) -> None:
    scenario = load_scenario("seed-gates-x10")
    data = scenario.to_mapping()
    post = scenario.gates[0].left
    data["start"] = {"x": post[0], "y": post[1] + 0.05, "theta": 0.0}
    path = tmp_path / "bad.yaml"
    path.write_text(json.dumps(data), encoding="utf-8")  # JSON is YAML
    status, out, _ = _run(capsys, "plan", str(path), "--json")
    assert status == 2 and json.loads(out)["error"]["code"] == "START_OCCUPIED"


def test_plot_writes_a_png(capsys, tmp_path) -> None:
    out_file = tmp_path / "figs" / "plan.png"
    status, _, err = _run(capsys, "plan", "u-turns", "--plot", str(out_file))
    assert status == 0, err
    assert out_file.read_bytes()[:8] == PNG_MAGIC and out_file.stat().st_size > 20_000


def test_unwritable_plot_is_a_user_error(capsys, tmp_path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x", encoding="utf-8")
    status, out, err = _run(
        capsys, "plan", "task2-line", "--plot", str(blocker / "p.png"), "--json"
    )
    assert status == 2 and json.loads(out)["error"]["code"] == "INVALID_REQUEST"
    assert "Traceback" not in err


def test_console_output_has_one_json_object_and_no_leak_reports(tmp_path) -> None:
    plot = tmp_path / "p.png"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "balancebot.cli.main",
            "plan",
            "seed-gates-x10",
            "--planner",
            "bitstar",
            "--time-limit",
            "0.05",
            "--json",
            "--plot",
            str(plot),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["ok"] is True and done.stdout.count("\n") == 1
    assert "nanobind" not in done.stderr and "leak" not in done.stderr
    assert done.stderr.strip() == f"wrote {plot}"
