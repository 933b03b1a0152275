"""A sideways push skids the robot (DynamicPlant.apply_push): the body slides sideways and no
wheel turns, so the encoders read what they read without the push (what the fusion's
capture_disagrees then tells, docs/interface.md "Telemetry")."""

from __future__ import annotations

import math

from balancebot.controller.sim.dynamic_plant import DynamicPlant


def _pushed(direction: float, impulse: float):
    plant = DynamicPlant(seed=0)
    plant.reset((0.0, 0.0, 0.0))
    plant.apply_push(impulse, 0.1, direction)
    sensors = [plant.step(0.0, 0.0, 0.01) for _ in range(150)]
    return plant, sensors[-1]


def test_a_push_from_the_right_skids_the_robot_left_unseen_by_the_encoders():
    pushed, seen = _pushed(math.pi / 2, 3.0)
    _, unseen = _pushed(0.0, 0.0)
    assert pushed.truth.y > 0.1
    assert abs(pushed.truth.x) < 1e-6
    assert (seen.enc_left, seen.enc_right) == (unseen.enc_left, unseen.enc_right)
