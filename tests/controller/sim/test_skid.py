"""A sideways push skids the robot (DynamicPlant.apply_push): the body slides v^2 / (2 mu g)
sideways and no wheel turns, so the encoders read what they read without the push."""

from __future__ import annotations

import math

import pytest

from balancebot.controller.sim.dynamic_plant import SKID_FRICTION, DynamicPlant
from balancebot.model.params import GRAVITY


def _pushed(direction: float, impulse: float):
    plant = DynamicPlant(seed=0)
    plant.reset((0.0, 0.0, 0.0))
    plant.apply_push(impulse, 0.1, direction)
    sensors = [plant.step(0.0, 0.0, 0.01) for _ in range(100)]
    return plant, sensors[-1]


def test_a_push_from_the_right_skids_the_robot_left_unseen_by_the_encoders():
    b = DynamicPlant().params.body
    mass = b.body_mass + 2.0 * b.wheel_mass
    impulse = math.sqrt(2.0 * SKID_FRICTION * GRAVITY * 0.3) * mass
    pushed, seen = _pushed(math.pi / 2, impulse)
    _, unseen = _pushed(0.0, 0.0)
    assert pushed.truth.y == pytest.approx(0.3, abs=1e-6)
    assert abs(pushed.truth.x) < 1e-9
    assert (seen.enc_left, seen.enc_right) == (unseen.enc_left, unseen.enc_right)
    left, _ = _pushed(-math.pi / 2, impulse)
    assert left.truth.y == pytest.approx(-0.3, abs=1e-6)
