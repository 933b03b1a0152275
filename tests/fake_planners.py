"""A planning function for service tests: behaves as the scenario's name says.

Served with ``balancebot serve --plan-function fake_planners:plan`` (the tests directory on
PYTHONPATH). Scenarios named ``fake-*`` take their arguments from their description, a JSON
object; any other scenario is planned by the real planner, so one service answers both.

- ``fake-echo``: the straight line from start to goal, at once.
- ``fake-rendezvous``: {"dir", "party"}: mark arrival in ``dir``, wait until ``party`` plans are
  running at the same time, then answer; NO_VALID_PATH if they never meet within the time limit.
  Only overlapping plans can all succeed.
- ``fake-hold``: {"dir"}: mark arrival in ``dir`` and wait for a file ``release`` there.
- ``fake-sleep``: sleep far past any time limit (the service must kill the worker).
- ``fake-crash``: the worker process exits at once.
- ``fake-hang-up``: the worker closes its connection to the service and lives on (an hour).
- ``fake-raise``: a planner bug (RuntimeError).
"""

from __future__ import annotations

import json
import os
import sys
import time
import uuid
from pathlib import Path

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface.plan import Plan, PlanOptions, Waypoint
from balancebot.scenario.model import Scenario

POLL_S = 0.005


def plan(scenario: Scenario, options: PlanOptions) -> Plan:
    if not scenario.name.startswith("fake-"):
        from balancebot.planner_service.mission.planner import plan_mission

        return plan_mission(scenario, options)
    args = json.loads(scenario.description or "{}")
    behaviour = scenario.name.removeprefix("fake-")
    if behaviour == "rendezvous":
        _rendezvous(Path(args["dir"]), args["party"], options.time_limit_s)
    elif behaviour == "hold":
        _hold(Path(args["dir"]))
    elif behaviour == "sleep":
        time.sleep(3600)
    elif behaviour == "crash":
        os._exit(3)
    elif behaviour == "hang-up":
        os.close(int(sys.argv[sys.argv.index("--fd") + 1]))
        time.sleep(3600)
    elif behaviour == "raise":
        raise RuntimeError("a fake planner bug")
    return _line(scenario, options)


def _arrive(folder: Path) -> None:
    (folder / f"arrived-{os.getpid()}-{uuid.uuid4().hex}").touch()


def _rendezvous(folder: Path, party: int, limit_s: float) -> None:
    _arrive(folder)
    give_up = time.monotonic() + limit_s
    while len(list(folder.glob("arrived-*"))) < party:
        if time.monotonic() > give_up:
            raise BalanceBotError.of(ErrorCode.NO_VALID_PATH, "the party never met")
        time.sleep(POLL_S)


def _hold(folder: Path) -> None:
    _arrive(folder)
    while not (folder / "release").exists():
        time.sleep(POLL_S)


def _line(scenario: Scenario, options: PlanOptions) -> Plan:
    start, goal = scenario.start, scenario.goal
    length = ((goal.x - start.x) ** 2 + (goal.y - start.y) ** 2) ** 0.5
    return Plan(
        planner=options.planner,
        scenario=scenario.name,
        length_m=length,
        planning_time_s=0.0,
        waypoints=(Waypoint(start.x, start.y, "start"), Waypoint(goal.x, goal.y, "goal")),
    )
