"""A wrong-way pass fails the mission in ``balancebot control`` and ``demo`` (docs/interface.md,
Gate scoring): the verdicts read the gate scorer's ``wrong_way``, open gate or not."""

from __future__ import annotations

from balancebot.controller.node.process import _succeeded
from balancebot.evaluation.demo_report import demo_summary

DONE = {
    "fell": False,
    "estopped": False,
    "contact": False,
    "laps_requested": 1,
    "laps_by_plan": 1,
    "odometry_drift_m": 0.01,
    "laps_completed": 1,
    "state": "done",
    "timed_out": False,
    "interrupted": False,
    "wrong_way": 0,
}


def test_a_wrong_way_pass_fails_a_planned_and_a_manual_mission():
    assert _succeeded(DONE, manual=False, gates=True)
    assert _succeeded(DONE, manual=True, gates=True)
    back = {**DONE, "wrong_way": 1}
    assert not _succeeded(back, manual=False, gates=True)
    assert not _succeeded(back, manual=True, gates=True)


def test_the_demo_fails_on_a_wrong_way_pass_even_if_the_controller_said_ok():
    control = {**DONE, "ok": True, "scenario": "seed-gates-x10"}
    assert demo_summary(control, laps=1, wall_time_s=1.0, rate=1.0, files={})["ok"]
    back = {**control, "wrong_way": 1}
    assert not demo_summary(back, laps=1, wall_time_s=1.0, rate=1.0, files={})["ok"]
