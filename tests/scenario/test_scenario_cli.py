"""``balancebot scenario ...`` as a user runs it: exit codes, JSON shapes, one-line errors."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest
import yaml

from balancebot.cli.main import main
from balancebot.scenario.generate import LayoutOptions, generate_layout
from balancebot.scenario.loader import load_scenario


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_list_names_every_shipped_scenario(capsys):
    code, out, _ = run(capsys, "scenario", "list", "--json")
    names = {row["name"] for row in json.loads(out)["scenarios"]}
    assert code == 0
    assert {
        "seed-table5",
        "seed-gates-x10",
        "task1-square",
        "task2-line",
        "task3-manual-gates",
        "task4-gates-3laps",
    } <= names
    assert len(names) >= 10


def test_validate_seed_table5_names_gate_and_code(capsys):
    code, _out, err = run(capsys, "scenario", "validate", "seed-table5")
    assert code == 2
    assert "gates[0]" in err and "GATE_TOO_NARROW" in err
    assert "Traceback" not in err


def test_validate_json_lists_every_problem(capsys):
    code, out, _ = run(capsys, "scenario", "validate", "seed-table5", "--json")
    obj = json.loads(out)
    assert code == 2 and obj["ok"] is False
    assert obj["error"]["code"] == "GATE_TOO_NARROW" and obj["error"]["field"] == "gates[0]"
    assert [p["field"] for p in obj["problems"]] == [f"gates[{i}]" for i in range(4)]


def test_show_json_has_the_contract_fields(capsys):
    code, out, _ = run(capsys, "scenario", "show", "seed-gates-x10", "--json")
    scenario = json.loads(out)["scenario"]
    assert code == 0
    assert scenario["robot"] == {"max_width": 0.245, "radius": 0.1225}
    gate = scenario["gates"][0]
    for key in (
        "name",
        "left",
        "right",
        "post_radius",
        "center",
        "normal",
        "width",
        "enter",
        "exit",
    ):
        assert key in gate
    assert math.hypot(*gate["normal"]) == pytest.approx(1.0)


BAD_FILES = {
    "syntax.yaml": ("arena: {xmin: 0\n", "line"),
    "empty.yaml": ("", "empty"),
    "list.yaml": ("- 1\n", "mapping"),
    "types.yaml": (
        "arena: {xmin: -1, xmax: 1, ymin: -1, ymax: 1}\nstart: {x: 0, y: 0}\n"
        "gates: [{name: g1, left: abc, right: [0.5, 0.5]}]\n",
        "gates[0].left: expected [x, y] numbers, got 'abc'",
    ),
}


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_bad_files_give_one_line_errors(tmp_path, capsys, name):
    text, expected = BAD_FILES[name]
    path = tmp_path / name
    path.write_text(text)
    code, _out, err = run(capsys, "scenario", "validate", str(path))
    assert code == 2
    assert expected in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def test_plot_writes_a_png(tmp_path, capsys):
    out_file = tmp_path / "x.png"
    code, _, _ = run(capsys, "scenario", "plot", "seed-gates-x10", "-o", str(out_file))
    assert code == 0
    assert out_file.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_generate_writes_a_valid_reproducible_file(tmp_path, capsys):
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    assert run(capsys, "scenario", "generate", "--seed", "7", "--gates", "5", "-o", str(a))[0] == 0
    assert run(capsys, "scenario", "generate", "--seed", "7", "--gates", "5", "-o", str(b))[0] == 0
    assert a.read_text() == b.read_text()
    assert len(load_scenario(a).gates) == 5
    run(capsys, "scenario", "generate", "--seed", "8", "--gates", "5", "-o", str(b))
    assert a.read_text() != b.read_text()


@pytest.mark.parametrize("seed", range(25))
def test_generated_layouts_are_feasible(seed):
    scenario = generate_layout(seed, LayoutOptions(gates=6, obstacles=4))
    assert len(scenario.gates) == 6 and len(scenario.obstacles) == 4
    assert yaml.safe_load(yaml.safe_dump(scenario.to_mapping()))["name"] == scenario.name


def test_bad_command_line_is_a_usage_error(capsys):
    code, out, _err = run(capsys, "scenario", "generate", "--seed", "x", "--gates", "2", "--json")
    assert code == 2
    assert json.loads(out)["error"]["code"] == "INVALID_REQUEST"


def test_console_script_help_shows_defaults():
    result = subprocess.run(
        [sys.executable, "-m", "balancebot.cli.main", "scenario", "generate", "--help"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "default: 0" in result.stdout
