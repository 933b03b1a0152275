"""Both rigs implement the one Rig Protocol the runner, guard and loop are written against."""

from __future__ import annotations

import inspect

import pytest

from balancebot.controller.mission.options import nominal_odometry
from balancebot.controller.rig import Rig
from balancebot.controller.robot.params import ArmingRule, RobotPlantParams
from balancebot.controller.robot.plant import RobotPlant
from balancebot.controller.robot.rig import RobotRig
from balancebot.controller.robot.standin import StandInCape
from balancebot.controller.sim.rig import SimRig
from balancebot.model.params import default_robot

MEMBERS = sorted(name for name in {*Rig.__annotations__, *vars(Rig)} if not name.startswith("_"))


def robot_rig() -> RobotRig:
    robot = default_robot()
    params = RobotPlantParams(arming=ArmingRule(tip_first=False))
    plant = RobotPlant(params, rcpy=StandInCape(robot, params).modules())
    return RobotRig(plant, nominal_odometry(robot, "gyro"))


@pytest.mark.parametrize(
    "make", [lambda: SimRig("dynamic"), lambda: SimRig("kinematic"), robot_rig]
)
def test_every_rig_has_every_member_of_the_protocol(make):
    rig = make()
    missing = [name for name in MEMBERS if not hasattr(rig, name)]
    assert not missing
    assert isinstance(rig, Rig)
    assert list(inspect.signature(rig.step).parameters) == ["v_ref", "omega_ref", "pitch_offset"]


def test_an_object_missing_a_member_is_not_a_rig():
    class NoStep:
        kind = "dynamic"
        dt = 0.01
        plant = controller = odometry = estimator = truth = None
        t = 0.0
        pose = (0.0, 0.0, 0.0)
        fallen = False
        realtime_factor = 1.0

        def start(self) -> None: ...

    assert not isinstance(NoStep(), Rig)
    assert "step" in MEMBERS and "pose" in MEMBERS and "plant" in MEMBERS
