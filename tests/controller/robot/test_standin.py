"""The stand-in cape of ``bench control``: its discretisation, its IMU axes, its closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from balancebot.controller.mission.options import nominal_odometry
from balancebot.controller.robot.params import ArmingRule, ImuMounting, RobotPlantParams
from balancebot.controller.robot.plant import RobotPlant
from balancebot.controller.robot.rig import RobotRig
from balancebot.controller.robot.standin import StandInCape, _to_board, zero_order_hold
from balancebot.controller.sim.linear import PITCH
from balancebot.model.params import default_robot


@given(st.floats(-50.0, 5.0).filter(lambda a: abs(a) > 1e-3), st.floats(-3.0, 3.0))
def test_zero_order_hold_of_a_scalar_system_is_exact(a, b):
    ad, bd = zero_order_hold(np.array([[a]]), np.array([[b]]), 0.01)
    assert ad[0, 0] == pytest.approx(math.exp(a * 0.01), rel=1e-9)
    assert bd[0, 0] == pytest.approx((math.exp(a * 0.01) - 1.0) / a * b, rel=1e-9, abs=1e-15)


def test_zero_order_hold_of_a_double_integrator():
    ad, bd = zero_order_hold(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), 0.5)
    np.testing.assert_allclose(ad, [[1.0, 0.5], [0.0, 1.0]], atol=1e-12)
    np.testing.assert_allclose(bd, [[0.125], [0.5]], atol=1e-12)


def test_the_board_axes_invert_the_mounting():
    mounting = ImuMounting()
    body = (0.1, -2.0, 9.8)
    assert mounting.to_body(_to_board(body, mounting.body_axes, mounting.body_signs)) == body


def test_the_cascade_balances_the_stand_in_through_the_rcpy_plant():
    robot = default_robot()
    params = RobotPlantParams(arming=ArmingRule(tip_first=False))
    cape = StandInCape(robot, params)
    plant = RobotPlant(params, rcpy=cape.modules())
    rig = RobotRig(plant, nominal_odometry(robot, "gyro"))
    try:
        rig.start()
        for _ in range(60):  # 0.4 s upright arms it
            rig.step(0.0, 0.0)
        assert plant.armed
        for _ in range(300):  # 3 s at 0.3 m/s: the cascade leans, drives and stays up
            rig.step(0.3, 0.0)
        assert not rig.fallen and abs(cape.state[PITCH]) < 0.2
        assert rig.pose[0] > 0.3  # the odometry saw it drive forward
        assert cape.model_cpu_s > 0.0
    finally:
        plant.close()
