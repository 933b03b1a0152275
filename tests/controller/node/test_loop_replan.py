"""A simulated robot keeps to the wall clock while a replan is out (controller/node/loop.py,
ControlLoop._lockstep): at --rate 0 the simulator would otherwise live seconds of robot time
in the wall time the service takes to answer, which no robot does."""

from __future__ import annotations

import time
import types

from balancebot.controller.node.loop import ControlLoop


class _Stop:
    def __init__(self) -> None:
        self.waited: list[float] = []

    def wait(self, seconds: float) -> bool:
        self.waited.append(seconds)
        return False

    def is_set(self) -> bool:
        return False


def _loop(simulated: bool) -> tuple[ControlLoop, _Stop]:
    stop = _Stop()
    rig = types.SimpleNamespace(t=0.0, dt=0.01)
    loop = ControlLoop(rig=rig, runner=None, metrics=None, rate=0.0, stop=stop, simulated=simulated)
    return loop, stop


def test_a_fast_simulator_waits_for_an_outstanding_replan_in_wall_time():
    loop, stop = _loop(simulated=True)
    asked_wall = time.monotonic()
    loop.replanner = types.SimpleNamespace(out_since=(1.0, asked_wall))
    loop.rig.t = 1.5  # half a robot second since the ask, far less wall time
    loop._lockstep()
    assert len(stop.waited) == 1
    assert 0.4 < stop.waited[0] <= 0.5  # until as much wall time has passed
    loop.replanner = types.SimpleNamespace(out_since=None)  # answered: as fast as it can
    loop._lockstep()
    assert len(stop.waited) == 1


def test_the_robot_never_waits_on_a_replan():
    loop, stop = _loop(simulated=False)
    loop.replanner = types.SimpleNamespace(out_since=(1.0, time.monotonic()))
    loop.rig.t = 1.5
    loop._lockstep()
    assert stop.waited == []


def test_a_replan_is_prepared_on_the_fetch_thread_and_swapped_in_without_preparing(monkeypatch):
    """The node's replan fetch prepares the answer as the first plan's is (decoded, checked
    against the drive limits, the track's lookups built: all of it grows with the plan), and
    the runner's swap then prepares nothing on the loop."""
    import json

    from balancebot.controller.mission import runner as runner_module
    from balancebot.controller.mission.options import TaskOptions, task_robot
    from balancebot.controller.mission.plan_intake import PreparedPlan
    from balancebot.controller.mission.runner import MissionRunner
    from balancebot.controller.node.loop import make_replanner
    from balancebot.controller.node.process import make_rig
    from balancebot.interface import plan_request as wire
    from balancebot.planner_service.mission.planner import plan_mission
    from balancebot.planner_service.service import intake
    from balancebot.scenario.loader import load_scenario

    scenario = load_scenario("seed-gates-x10")
    request = wire.build_request("seed-gates-x10", objective="time")
    plan = plan_mission(*intake.resolve(wire.decode_request(json.dumps(request).encode())))
    options = TaskOptions(plant="kinematic", tracker="trajectory", robot=task_robot())
    runner = MissionRunner(make_rig("kinematic", scenario, options), options)
    runner.set_plan(list(plan.waypoints), _rows(plan))
    loop = types.SimpleNamespace(scenario=scenario, _request=request, runner=runner)
    link = types.SimpleNamespace(planner=lambda: None)
    replanner = make_replanner(loop, link)
    fetch = replanner.ask({**request, "state": {"x": 0, "y": 0, "theta": 0}}, 0.0)
    answer = fetch.prepare(plan.to_json())  # what the fetch's reading thread runs
    assert isinstance(answer, PreparedPlan) and answer.track is not None

    def on_the_loop(*args, **kwargs):
        raise AssertionError("a replan's track was prepared on the loop")

    monkeypatch.setattr(runner_module, "prepare_track", on_the_loop)
    runner.adopt_plan(answer.waypoints, answer.track, tau=0.5)
    assert runner.track is answer.track


def _rows(plan):
    from balancebot.interface.plan_check import decode_plan

    return decode_plan(plan.to_json())[1].rows()


def test_a_swap_keeps_the_references_continuous():
    """A plan swapped in at a period boundary whose reference is far from the old one (here the
    same plan from its start again, 2 s back): the references the cascade gets still change
    by no more than the trajectory tracker's slew rates allow in a period."""
    import json

    import numpy as np

    from balancebot.controller.mission.command_bound import plan_rates
    from balancebot.controller.mission.options import TaskOptions, task_robot
    from balancebot.controller.mission.plan_intake import prepare_plan
    from balancebot.controller.mission.runner import MissionRunner
    from balancebot.controller.node.process import make_rig
    from balancebot.interface import plan_request as wire
    from balancebot.planner_service.mission.planner import plan_mission
    from balancebot.planner_service.service import intake
    from balancebot.scenario.loader import load_scenario

    scenario = load_scenario("seed-gates-x10")
    request = wire.build_request("seed-gates-x10", objective="time")
    plan = plan_mission(*intake.resolve(wire.decode_request(json.dumps(request).encode())))
    options = TaskOptions(plant="kinematic", tracker="trajectory", robot=task_robot())
    rig = make_rig("kinematic", scenario, options)
    runner = MissionRunner(rig, options)
    prepared = prepare_plan(plan.to_json(), runner.limits)
    runner.set_plan(list(prepared.waypoints), prepared.track)
    rig.start()
    refs = [runner.step(k * rig.dt) for k in range(200)]
    runner.adopt_plan(prepared.waypoints, prepared.track, tau=0.0)
    refs += [runner.step((200 + k) * rig.dt) for k in range(50)]
    rates = plan_rates(runner.limits)
    steps = np.abs(np.diff(np.array(refs), axis=0))
    assert steps[195:, 0].max() <= rates.linear * rig.dt + 1e-9
    assert steps[195:, 1].max() <= rates.angular * rig.dt + 1e-9
