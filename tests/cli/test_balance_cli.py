"""The balance commands end to end in-process: task hold, experiment push, their errors."""

from __future__ import annotations

import json

import pytest

from balancebot.cli.main import main


def _run(capsys, *argv: str) -> tuple[int, dict]:
    code = main(list(argv))
    return code, json.loads(capsys.readouterr().out)


def test_task_hold_reports_the_hold_test(capsys):
    code, obj = _run(
        capsys,
        "task",
        "hold",
        "--controller",
        "lqr",
        "--seconds",
        "4",
        "--pushes",
        "1",
        "--seed",
        "2",
        "--json",
    )
    assert obj["task"] == "hold" and obj["controller"] == "lqr" and obj["hold"] == "zero"
    assert len(obj["pushes"]) >= 1
    assert all(0.2 <= p["impulse_ns"] <= 0.4 for p in obj["pushes"])
    assert obj["ok"] == (not obj["fell"] and obj["max_distance_m"] <= 0.1)
    assert code == (0 if obj["ok"] else 3)
    assert obj["max_distance_m"] > 0.0  # the pushes moved it


def test_the_hold_tests_pushes_follow_the_seed(capsys):
    args = ("task", "hold", "--seconds", "6", "--json")
    _, a = _run(capsys, *args, "--seed", "1")
    _, b = _run(capsys, *args, "--seed", "1")
    _, c = _run(capsys, *args, "--seed", "2")
    assert a["pushes"] == b["pushes"] != c["pushes"]


def test_experiment_push_bisects_to_the_tolerance(capsys):
    code, obj = _run(
        capsys, "experiment", "push", "--controller", "lqr", "--tolerance", "0.2", "--json"
    )
    assert code == 0 and obj["push"]["survived"]
    assert 0.0 < obj["smallest_fall_ns"] - obj["largest_push_ns"] <= 0.2
    assert obj["push"]["position_recovery_s"] is not None


@pytest.mark.parametrize(
    ("argv", "field"),
    [
        (["task", "hold", "--push-min", "0.5", "--push-max", "0.3"], "push_min"),
        (["task", "hold", "--plant", "kinematic"], "plant"),
        (
            ["experiment", "impulse", "pitch", "--plant", "kinematic", "--controller", "lqr"],
            "controller",
        ),
    ],
)
def test_bad_balance_options_name_their_field(argv, field, capsys):
    assert main([*argv, "--json"]) == 2
    err = json.loads(capsys.readouterr().out)
    assert err["error"]["field"] == field
