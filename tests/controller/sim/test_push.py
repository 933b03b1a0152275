"""DynamicPlant.apply_push: the impulse against the energy's mass matrix, and the sideways skid."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from balancebot.controller.sim.dynamic_plant import DynamicPlant
from balancebot.controller.sim.dynamics import PITCH, PITCH_RATE, YAW, YAW_RATE, V, X, Y, energy
from balancebot.model.params import GRAVITY, default_robot


def kinetic_mass_matrix(state: np.ndarray, params) -> np.ndarray:
    """The mass matrix over (v, pitch rate, yaw rate) read off ``energy`` (quadratic in them)."""
    fast = (V, PITCH_RATE, YAW_RATE)
    rest = state.copy()
    rest[list(fast)] = 0.0
    base = energy(rest, params)

    def kinetic(z: np.ndarray) -> float:
        s = rest.copy()
        s[list(fast)] = z
        return energy(s, params) - base

    m = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            ei, ej = np.eye(3)[i], np.eye(3)[j]
            m[i, j] = kinetic(ei + ej) - kinetic(ei) - kinetic(ej)
    return m


@pytest.mark.parametrize("height", [0.0, 0.0844, 0.2])
@pytest.mark.parametrize("pitch", [0.0, 0.15])
def test_a_forward_push_is_the_impulse_on_the_energys_mass_matrix(height, pitch):
    params = default_robot()
    plant = DynamicPlant(params, start_pitch=pitch)
    before = plant.state()
    plant.apply_push(0.3, height, 0.0)
    after = plant.state()
    dz = (after - before)[[V, PITCH_RATE, YAW_RATE]]
    generalised = np.array([0.3, 0.3 * height * math.cos(pitch), 0.0])
    np.testing.assert_allclose(kinetic_mass_matrix(before, params) @ dz, generalised, atol=1e-9)
    assert dz[0] + height * math.cos(pitch) * dz[1] > 0.0  # the pushed point moves forward


def test_a_push_backwards_mirrors_a_push_forwards():
    ahead, behind = DynamicPlant(), DynamicPlant()
    ahead.apply_push(0.25, 0.15, 0.0)
    behind.apply_push(0.25, 0.15, math.pi)
    np.testing.assert_allclose(ahead.state(), -behind.state(), atol=1e-12)


def _twin_runs(impulse: float, direction: float, seconds: float = 0.3):
    """A pushed and an unpushed plant, motors armed at zero duty, stepped alike."""
    pushed, still = DynamicPlant(seed=3), DynamicPlant(seed=3)
    pushed.apply_push(impulse, 0.1, direction)
    for _ in range(round(seconds / 0.01)):
        a, b = pushed.step(0.0, 0.0, 0.01), still.step(0.0, 0.0, 0.01)
    return pushed, still, a, b


def test_a_sideways_push_within_friction_moves_nothing():
    params = default_robot()
    mass = params.body.body_mass + 2.0 * params.body.wheel_mass
    held = params.sim.tyre_friction * mass * GRAVITY * params.sim.push_duration_s
    pushed, still, _, _ = _twin_runs(0.9 * held, 0.5 * math.pi)
    np.testing.assert_allclose(pushed.state(), still.state(), atol=1e-12)
    assert pushed.slide_speed == 0.0


def test_a_sideways_push_beyond_friction_skids_the_robot_without_turning_its_wheels():
    params = default_robot()
    mass = params.body.body_mass + 2.0 * params.body.wheel_mass
    mu = params.sim.tyre_friction
    held = mu * mass * GRAVITY * params.sim.push_duration_s
    impulse = held + 0.4
    pushed, still, s_pushed, s_still = _twin_runs(impulse, 0.5 * math.pi)
    speed = 0.4 / mass
    slide = speed**2 / (2.0 * mu * GRAVITY)
    a, b = pushed.state(), still.state()
    assert a[Y] - b[Y] == pytest.approx(slide, rel=1e-9)  # heading 0: left is +y
    assert a[X] == pytest.approx(b[X], abs=1e-12)
    for index in (YAW, PITCH, V, PITCH_RATE, YAW_RATE):
        assert a[index] == pytest.approx(b[index], abs=1e-12)
    assert (s_pushed.enc_left, s_pushed.enc_right) == (s_still.enc_left, s_still.enc_right)
    assert pushed.slide_speed == 0.0  # stopped within 0.3 s


def test_a_skid_follows_the_heading_and_stops_under_friction():
    params = default_robot()
    plant = DynamicPlant(params, start_pose=(0.0, 0.0, 0.5 * math.pi))
    plant.apply_push(2.0, 0.0, -0.5 * math.pi)  # to the robot's right: world +x
    speeds = []
    for _ in range(5):
        plant.step(0.0, 0.0, 0.01)
        speeds.append(plant.slide_speed)
    assert plant.state()[X] > 0.0
    drop = params.sim.tyre_friction * GRAVITY * 0.01
    np.testing.assert_allclose(np.diff(speeds), -drop, rtol=1e-9)


def test_a_frictionless_floor_lets_every_sideways_push_slide():
    robot = default_robot()
    robot = replace(robot, sim=replace(robot.sim, tyre_friction=0.0))
    plant = DynamicPlant(robot)
    plant.apply_push(0.01, 0.0, 0.5 * math.pi)
    assert plant.slide_speed > 0.0


@pytest.mark.parametrize(
    ("args", "field"),
    [
        ((math.nan, 0.1, 0.0), "impulse_ns"),
        ((-0.1, 0.1, 0.0), "impulse_ns"),
        ((0.1, math.inf, 0.0), "height_m"),
        ((0.1, 0.1, math.nan), "direction_rad"),
    ],
)
def test_a_bad_push_names_its_argument(args, field):
    with pytest.raises(ValueError, match=field):
        DynamicPlant().apply_push(*args)
