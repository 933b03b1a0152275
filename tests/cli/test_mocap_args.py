"""The simulator's motion-capture options: checked once, handed from demo to control intact."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from repo_paths import REPO

from balancebot.cli.main import build_parser
from balancebot.cli.mocap_args import mocap_argv, mocap_faults
from balancebot.controller.sim.mocap import MocapFaults
from balancebot.errors import BalanceBotError


def parse(*argv: str):
    return build_parser(list(argv)).parse_args(list(argv))


def test_no_mocap_is_none_and_passes_nothing_on():
    args = parse("task", "square")
    assert mocap_faults(args) is None and mocap_argv(args) == []


def test_demo_hands_control_the_same_faults():
    demo = parse(
        "demo", "--mocap", "240", "--mocap-latency", "0.02", "--mocap-dropout-every", "5",
        "--mocap-outliers", "0.01",
    )  # fmt: skip
    control = parse("control", "seed-gates-x10", *mocap_argv(demo))
    expected = MocapFaults(
        rate_hz=240.0, latency_s=0.02, dropout_every_s=5.0, outlier_probability=0.01
    )
    assert mocap_faults(demo) == mocap_faults(control) == expected


@pytest.mark.parametrize(
    ("argv", "field"),
    [
        (("--mocap", "0"), "--mocap"),
        (("--mocap", "nan"), "--mocap"),
        (("--mocap", "120", "--mocap-latency", "-0.1"), "--mocap-latency"),
        (("--mocap", "120", "--mocap-dropout-every", "0.5"), "--mocap-dropout-every"),
        (("--mocap", "120", "--mocap-outliers", "2"), "--mocap-outliers"),
    ],
)
def test_bad_values_name_their_option(argv, field):
    with pytest.raises(BalanceBotError) as caught:
        mocap_faults(parse("task", "square", *argv))
    assert caught.value.field == field


def test_control_on_the_robot_refuses_the_stand_in_and_demo_checks_before_starting():
    for argv, field in (
        (["control", "seed-gates-x10", "--plant", "robot", "--mocap", "120"], "--mocap"),
        (["demo", "--mocap", "-5"], "--mocap"),
    ):
        run = subprocess.run(
            [sys.executable, "-m", "balancebot.cli.main", *argv, "--json"],
            capture_output=True,
            text=True,
            timeout=60,
            cwd=REPO,
        )
        assert run.returncode == 2 and "Traceback" not in run.stderr
        assert json.loads(run.stdout)["error"]["field"] == field
