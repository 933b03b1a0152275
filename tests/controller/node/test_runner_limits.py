"""The controller process's runner bounds commands and checks plans with the controller's own
model's drive limits, never a world file's robot (the simulator's truth)."""

from __future__ import annotations

from balancebot.controller.mission.options import TaskOptions, task_robot
from balancebot.controller.node.process import NodeSetup, make_rig, make_runner
from balancebot.controller.sim.world import world_robot
from balancebot.model.limits import derive_limits
from balancebot.scenario.loader import load_scenario
from balancebot.scenario.world import load_world


def test_a_world_robot_does_not_set_the_controllers_limits():
    scenario = load_scenario("seed-gates-x10")
    world = load_world("tall-stiff-laggy")
    truth = world_robot(task_robot(), world)
    assert derive_limits(truth) != derive_limits()  # the world's robot is another robot
    options = TaskOptions(plant="dynamic", robot=truth, world=world)
    setup = NodeSetup("dynamic", 0.0, None, False, (), "test", 5.0, None)
    runner = make_runner(make_rig("dynamic", scenario, options), scenario, options, setup)
    assert runner.limits == derive_limits()
