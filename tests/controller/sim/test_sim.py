"""The plants as the controller sees them: safety, saturation, sensors and the kinematic lag."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from balancebot.controller.sensors import Sensors
from balancebot.controller.sim.dynamic_plant import DynamicPlant
from balancebot.controller.sim.dynamics import N_STATES, PITCH, WHEEL_L, WHEEL_R
from balancebot.controller.sim.kinematic_plant import KinematicPlant
from balancebot.controller.sim.sensors import EncoderModel, calibrate_pitch
from balancebot.geometry.angles import wrap_angle
from balancebot.model.params import EncoderParams, ImuParams, SimParams, default_robot
from balancebot.scenario.model import Pose

DT = 0.01


def run_open_loop(plant: DynamicPlant, duty: float, steps: int) -> list[Sensors]:
    return [plant.step(duty, duty, DT) for _ in range(steps)]


def test_tip_over_disarms_zeroes_drive_and_stays_fallen() -> None:
    plant = DynamicPlant(seed=1, start_pitch=0.2)
    for _ in range(200):
        plant.step(0.0, 0.0, DT)
        if plant.fallen:
            break
    assert plant.fallen
    assert not plant.armed
    assert abs(plant.truth.pitch) > plant.params.sim.tip_angle
    # Full duty after the fall must not produce torque, nor revive the robot.
    plant.step(1.0, 1.0, DT)
    assert plant.drive_torques() == (0.0, 0.0)
    run_open_loop(plant, 1.0, 100)
    truth = plant.truth
    assert truth.fallen
    assert abs(truth.pitch) == pytest.approx(math.pi / 2)
    assert truth.v == 0.0


def test_upright_at_rest_stays_upright_and_armed() -> None:
    plant = DynamicPlant(seed=1)
    run_open_loop(plant, 0.0, 100)
    assert not plant.fallen
    assert plant.armed
    assert plant.truth.pitch == 0.0


def test_disarm_frees_the_motors_without_a_fall() -> None:
    plant = DynamicPlant(seed=1)
    plant.step(0.5, 0.5, DT)
    assert min(plant.drive_torques()) > 0.1
    plant.disarm()
    plant.step(0.5, 0.5, DT)
    assert not plant.armed
    assert not plant.fallen
    assert plant.drive_torques() == (0.0, 0.0)


@settings(max_examples=10, deadline=None)
@given(duty=st.floats(1.0, 50.0), sign=st.sampled_from([-1.0, 1.0]))
def test_duty_is_saturated_to_one(duty: float, sign: float) -> None:
    clipped, wild = DynamicPlant(seed=2), DynamicPlant(seed=2)
    for _ in range(5):
        a = clipped.step(sign, sign, DT)
        b = wild.step(sign * duty, sign * duty, DT)
    assert a == b
    assert clipped.truth == wild.truth


def test_non_finite_duty_is_rejected() -> None:
    plant = DynamicPlant(seed=2)
    with pytest.raises(ValueError):
        plant.step(math.nan, 0.0, DT)


def test_encoder_counts_979_point_2_per_wheel_revolution() -> None:
    params = default_robot()
    assert EncoderParams().counts_per_wheel_rev == pytest.approx(979.2)
    encoders = EncoderModel(params, np.random.default_rng(0))
    state = np.zeros(N_STATES)
    encoders.reset(state)
    for revs, expected in ((1, 979), (5, 4896), (10, 9792), (-10, -9792)):
        state[[WHEEL_L, WHEEL_R]] = 2.0 * math.pi * revs
        assert encoders.read(state) == (expected, expected)


def test_encoders_measure_wheel_rotation_relative_to_the_body() -> None:
    encoders = EncoderModel(default_robot(), np.random.default_rng(0))
    state = np.zeros(N_STATES)
    encoders.reset(state)
    state[[PITCH, WHEEL_L, WHEEL_R]] = 0.3, 0.3, 0.3
    assert encoders.read(state) == (0, 0)


def sample_run(seed: int) -> list[Sensors]:
    plant = DynamicPlant(seed=seed, start_pitch=0.02)
    return run_open_loop(plant, 0.1, 20)


def test_sensor_noise_is_reproducible_with_a_seed() -> None:
    first, again, other = sample_run(7), sample_run(7), sample_run(8)
    assert first == again
    assert [s.gyro_pitch for s in first] != [s.gyro_pitch for s in other]


def test_imu_noise_has_the_configured_spread() -> None:
    plant = DynamicPlant(seed=3)
    samples = run_open_loop(plant, 0.0, 400)
    gyro = np.array([s.gyro_pitch for s in samples])
    assert np.std(gyro) == pytest.approx(plant.params.imu.gyro_noise_std, rel=0.2)
    accel_z = np.array([s.accel_z for s in samples])
    assert np.mean(accel_z) == pytest.approx(9.81, abs=0.02)


def test_report_calibration_recovers_pitch_across_the_raw_wrap() -> None:
    params = replace(default_robot(), imu=ImuParams(mount_offset=0.04, pitch_noise_std=1e-4))
    plant = DynamicPlant(params, seed=4)
    first = [plant.step(0.0, 0.0, DT) for _ in range(3)]
    offset = float(np.mean([calibrate_pitch(s.pitch_raw, 0.0) for s in first]))
    # Rock forward through the point where the raw reading wraps (pitch = −mount_offset).
    plant.reset(pitch=-0.06)
    plant.push(dpitch_rate=0.6)
    raws, errors = [], []
    for _ in range(40):
        sample = plant.step(0.0, 0.0, DT)
        raws.append(sample.pitch_raw)
        errors.append(calibrate_pitch(sample.pitch_raw, offset) - plant.truth.pitch)
    assert (min(raws) < -3.0 and max(raws) > 3.0) or all(r < -3.0 for r in raws)
    assert max(abs(e) for e in errors) < 1e-3


def test_raw_pitch_jumps_across_plus_minus_pi_when_rocking() -> None:
    plant = DynamicPlant(replace(default_robot(), imu=ImuParams(mount_offset=0.0)), seed=5)
    raws = [plant.reset(pitch=p).pitch_raw for p in (-0.05, 0.05)]
    assert raws[0] > 3.0
    assert raws[1] < -3.0
    assert wrap_angle(math.pi) == pytest.approx(-math.pi)


def test_imu_balanced_pd_loop_at_100_hz_holds_the_robot_up() -> None:
    """The plant is balanceable at 100 Hz from the calibrated sensors alone."""
    plant = DynamicPlant(seed=6)
    first = [plant.step(0.0, 0.0, DT) for _ in range(3)]
    offset = float(np.mean([calibrate_pitch(s.pitch_raw, 0.0) for s in first]))
    plant.push(dpitch_rate=1.0)
    sample, x_prev = first[-1], 0.0
    rad_per_count, radius = EncoderParams().rad_per_count, plant.params.body.wheel_radius
    for _ in range(500):
        pitch = calibrate_pitch(sample.pitch_raw, offset)
        x = 0.5 * (sample.enc_left + sample.enc_right) * rad_per_count * radius + radius * pitch
        v, x_prev = (x - x_prev) / DT, x
        duty = 0.8 * x + 3.7 * pitch + 1.6 * v + 0.4 * sample.gyro_pitch
        sample = plant.step(duty, duty, DT)
    assert not plant.fallen
    assert abs(plant.truth.pitch) < 0.05
    assert abs(plant.truth.x) < 0.2


def test_diameter_mismatch_splits_the_encoders_on_a_straight_run() -> None:
    def counts(mismatch: float) -> tuple[int, int]:
        params = replace(default_robot(), sim=SimParams(diameter_mismatch=mismatch))
        plant = KinematicPlant(params, seed=0)
        for _ in range(200):
            sample = plant.step_velocity(0.5, 0.0, DT)
        assert plant.truth.theta == 0.0
        return sample.enc_left, sample.enc_right

    left, right = counts(0.0)
    assert left == right > 3000
    left, right = counts(0.01)
    # The bigger right wheel turns less for the same ground distance.
    assert right / left == pytest.approx(1 / 1.01, rel=1e-3)


def test_turn_slip_over_reads_the_turn() -> None:
    def differential(slip: float) -> int:
        params = replace(default_robot(), sim=SimParams(turn_slip=slip))
        plant = KinematicPlant(params, seed=0)
        for _ in range(200):
            sample = plant.step_velocity(0.0, 1.0, DT)
        return sample.enc_right - sample.enc_left

    assert differential(0.05) / differential(0.0) == pytest.approx(1.05, rel=2e-3)


def test_kinematic_plant_follows_commands_with_a_first_order_lag() -> None:
    plant = KinematicPlant(seed=0, time_constant=0.1)
    for _ in range(10):
        plant.step_velocity(0.4, 0.8, DT)
    assert plant.truth.v == pytest.approx(0.4 * (1 - math.exp(-1.0)), rel=1e-6)
    assert plant.truth.omega == pytest.approx(0.8 * (1 - math.exp(-1.0)), rel=1e-6)
    for _ in range(90):
        plant.step_velocity(0.4, 0.8, DT)
    assert plant.truth.v == pytest.approx(0.4, rel=1e-4)
    assert plant.truth.theta == pytest.approx(0.8 * (1.0 - 0.1 * (1 - math.exp(-10.0))), rel=1e-6)


def test_kinematic_plant_is_limited_by_the_motors_no_load_speed() -> None:
    plant = KinematicPlant(seed=0)
    for _ in range(200):
        plant.step_velocity(5.0, 0.0, DT)
    assert plant.truth.v == pytest.approx(plant.max_wheel_speed, rel=1e-6)
    assert 1.4 < plant.max_wheel_speed < 1.65


def test_reset_returns_to_the_start_pose_with_zeroed_encoders() -> None:
    plant = DynamicPlant(seed=0, start_pose=Pose(1.0, 2.0, 0.5))
    run_open_loop(plant, 0.3, 30)
    assert plant.truth.x != 1.0
    first = plant.reset((1.0, 2.0, 0.5))
    truth = plant.truth
    assert (truth.x, truth.y, truth.theta, truth.t) == (1.0, 2.0, 0.5, 0.0)
    assert (first.enc_left, first.enc_right) == (0, 0)
    assert plant.armed and not plant.fallen


@pytest.mark.parametrize(
    "field, value",
    [("physics_rate_hz", 500.0), ("tip_angle", 2.0), ("battery_voltage", 0.0)],
)
def test_sim_params_reject_out_of_range_values(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        SimParams(**{field: value})


@pytest.mark.parametrize("height", [0.0, 0.0844, 0.25])
def test_apply_push_obeys_the_impulse_work_energy_theorem(height: float) -> None:
    """An impulse J at a point whose forward speed goes from u0 to u1 does work J (u0 + u1)/2
    (the floor's impulsive reactions do none): checked against ``dynamics.energy``."""
    from balancebot.controller.sim.dynamics import PITCH_RATE, V, energy

    plant = DynamicPlant(seed=7, start_pitch=0.1)
    plant._state[[V, PITCH_RATE]] = 0.3, -0.4

    def point_speed() -> float:
        s = plant.state()
        return float(s[V] + height * math.cos(s[PITCH]) * s[PITCH_RATE])

    e0, u0 = energy(plant.state(), plant.params), point_speed()
    plant.apply_push(0.4, height, 0.0)
    e1, u1 = energy(plant.state(), plant.params), point_speed()
    assert e1 - e0 == pytest.approx(0.4 * (u0 + u1) / 2.0, rel=1e-9)
    assert u1 > u0


def test_apply_push_sideways_does_nothing_and_backward_mirrors_forward() -> None:
    plant = DynamicPlant(seed=8)
    before = plant.state()
    plant.apply_push(0.5, 0.1, math.pi / 2)
    np.testing.assert_allclose(plant.state(), before, atol=1e-12)
    plant.apply_push(0.5, 0.1, 0.0)
    forward = plant.state() - before
    plant.reset()
    plant.apply_push(0.5, 0.1, math.pi)
    np.testing.assert_allclose(plant.state() - before, -forward, atol=1e-12)
    with pytest.raises(ValueError, match="impulse_ns"):
        plant.apply_push(-1.0, 0.1, 0.0)
