"""The fastest plan whatever the client asks (issue 26): the tracking margin is the planner's,
so asking for less clearance never gives a slower time plan, and the wire's and the CLI's
default time plans are the one ``balancebot task gates`` drives."""

from __future__ import annotations

import json

import pytest

from balancebot.cli.main import main
from balancebot.evaluation.gates_task import PLAN_MARGIN, plan_gates
from balancebot.interface.plan import PlanOptions
from balancebot.planner_service.mission.clearance import TRACKING_MARGIN_M
from balancebot.planner_service.mission.planner import plan_mission
from balancebot.scenario import catalog
from balancebot.scenario.loader import load_scenario


def duration(plan) -> float:
    return plan.extra["trajectory"]["duration_s"]


@pytest.mark.parametrize("name", catalog.valid_names())
def test_less_clearance_never_gives_a_slower_time_plan(name):
    scenario = load_scenario(name)
    times = [
        duration(plan_mission(scenario, PlanOptions(objective="time", clearance_m=c)))
        for c in (0.0, 0.02, TRACKING_MARGIN_M)
    ]
    assert times[0] <= times[1] <= times[2]
    driven, _ = plan_gates(scenario, "astar", margin=PLAN_MARGIN, objective="time")
    assert times[0] == duration(driven)


def test_the_clis_default_time_plan_is_the_one_task_gates_drives(capsys):
    scenario = load_scenario("task4-gates-3laps")
    driven, _ = plan_gates(scenario, objective="time")
    assert main(["plan", "task4-gates-3laps", "--objective", "time", "--json"]) == 0
    reply = json.loads(capsys.readouterr().out)
    assert reply["plan"]["trajectory"]["duration_s"] == duration(driven)
    assert reply["plan"]["clearance_m"] == PLAN_MARGIN
