"""The cascade on the dynamic plant, its IMU calibration, and its safety rules."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from balancebot.controller.control.cascade import (
    BalanceController,
    CascadeConfig,
    ControllerState,
    ImuCalibration,
)
from balancebot.controller.control.gains import DEFAULT, PROFILES, REPORT_TABLE2, load_profile
from balancebot.controller.sim.dynamic_plant import DynamicPlant
from balancebot.controller.sim.sensors import calibrate_pitch
from balancebot.errors import BalanceBotError

DT = 0.01


@dataclass
class FakeSensors:
    enc_left: float = 0.0
    enc_right: float = 0.0
    pitch_raw: float = -math.pi + 0.02
    gyro_pitch: float = 0.0
    gyro_yaw: float = 0.0


def calibrated(controller: BalanceController, raw: float = -math.pi + 0.02) -> None:
    while controller.state == ControllerState.CALIBRATING:
        controller.step(FakeSensors(pitch_raw=raw))


def run_balance(plant: DynamicPlant, controller: BalanceController, seconds: float):
    sensors = plant.step(0.0, 0.0, DT)
    pitches = []
    for _ in range(round(seconds / DT)):
        duty = controller.step(sensors)
        if not controller.active:
            plant.disarm()
        sensors = plant.step(duty.left, duty.right, DT)
        pitches.append(plant.truth.pitch)
    return pitches


def test_cascade_balances_the_dynamic_plant_for_10_s_from_a_small_tilt():
    plant = DynamicPlant(seed=3)
    controller = BalanceController(DEFAULT)
    sensors = plant.reset()
    # Calibrate held upright (as the report's 15 s wait), then let go at a 0.1 rad tilt.
    for _ in range(5):
        controller.step(sensors)
        sensors = plant.step(0.0, 0.0, DT)
    assert controller.state == ControllerState.ARMED
    plant.reset(pitch=0.1)
    pitches = run_balance(plant, controller, 10.0)
    assert not plant.fallen
    assert controller.state == ControllerState.ARMED
    assert max(abs(p) for p in pitches[-200:]) < 0.01
    truth = plant.truth
    assert abs(truth.v) < 0.05
    assert abs(truth.x) < 0.5


def test_report_table2_turn_gains_are_not_si():
    # Its pitch gains balance the SI plant, but the printed turning gain (7.0e3 duty per rad/s)
    # bangs the differential duty between the limits even at rest.
    plant = DynamicPlant(seed=0)
    controller = BalanceController(REPORT_TABLE2)
    plant.reset()
    sensors = plant.step(0.0, 0.0, DT)
    differential = []
    for _ in range(300):
        duty = controller.step(sensors)
        sensors = plant.step(duty.left, duty.right, DT)
        differential.append(duty.right - duty.left)
    assert not plant.fallen
    assert max(differential) > 1.0
    assert min(differential) < -1.0


def test_tip_over_disarms_and_latches():
    plant = DynamicPlant(seed=1)
    controller = BalanceController(DEFAULT)
    plant.reset(pitch=0.6)  # too far to catch with the duty available
    run_balance(plant, controller, 2.0)
    assert controller.state == ControllerState.FALLEN
    assert plant.fallen
    # Latched: upright-looking data later gives zero duty until reset.
    duty = controller.step(FakeSensors())
    assert (duty.left, duty.right) == (0.0, 0.0)
    controller.reset()
    assert controller.state == ControllerState.CALIBRATING


def test_pitch_beyond_tip_angle_is_fallen():
    controller = BalanceController(DEFAULT)
    calibrated(controller, raw=-math.pi + 0.02)
    duty = controller.step(FakeSensors(pitch_raw=-math.pi + 0.02 + 0.9))
    assert controller.state == ControllerState.FALLEN
    assert (duty.left, duty.right) == (0.0, 0.0)


@pytest.mark.parametrize("field", ["enc_left", "pitch_raw", "gyro_pitch", "gyro_yaw"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_sensor_data_disarms(field, bad):
    controller = BalanceController(DEFAULT)
    calibrated(controller)
    controller.step(FakeSensors())
    duty = controller.step(FakeSensors(**{field: bad}))
    assert controller.state == ControllerState.DISARMED
    assert (duty.left, duty.right) == (0.0, 0.0)
    assert controller.step(FakeSensors()) == duty


def test_non_finite_data_during_calibration_disarms():
    controller = BalanceController(DEFAULT)
    controller.step(FakeSensors(pitch_raw=math.nan))
    assert controller.state == ControllerState.DISARMED


def test_estop_disarms():
    controller = BalanceController(DEFAULT)
    calibrated(controller)
    controller.estop()
    assert controller.state == ControllerState.DISARMED
    duty = controller.step(FakeSensors(pitch_raw=-math.pi + 0.3))
    assert (duty.left, duty.right) == (0.0, 0.0)


finite = st.floats(-1e6, 1e6, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(
    profile=st.sampled_from(sorted(PROFILES)),
    samples=st.lists(
        st.tuples(finite, finite, st.floats(-4.0, 4.0), finite, finite), min_size=1, max_size=30
    ),
    v_ref=st.floats(-10.0, 10.0),
    omega_ref=st.floats(-50.0, 50.0),
)
def test_duty_never_exceeds_one(profile, samples, v_ref, omega_ref):
    controller = BalanceController(PROFILES[profile])
    calibrated(controller)
    for enc_l, enc_r, raw, gyro_p, gyro_y in samples:
        duty = controller.step(FakeSensors(enc_l, enc_r, raw, gyro_p, gyro_y), v_ref, omega_ref)
        assert abs(duty.left) <= 1.0
        assert abs(duty.right) <= 1.0


@pytest.mark.parametrize("first", [-math.pi + 0.03, math.pi - 0.01, 0.03])
def test_imu_calibration_unwraps_and_removes_the_offset(first):
    cal = ImuCalibration(3)
    wrap = lambda a: (a + math.pi) % (2 * math.pi) - math.pi  # noqa: E731
    readings = [wrap(first + d) for d in (0.0, 0.004, -0.004)]
    for r in readings:
        cal.add(r, 0.0, 0.0)
    assert cal.done
    for tilt in (-0.3, -0.05, 0.0, 0.05, 0.3):
        raw = wrap(first + tilt)
        assert cal.pitch(raw) == pytest.approx(tilt, abs=1e-9)
    if first < 0.0:
        # The report's own decoding (subtract 2 pi when > 0) agrees for a sensor near -pi.
        offset = sum(calibrate_pitch(r, 0.0) for r in readings) / 3
        for tilt in (-0.2, 0.2):
            raw = wrap(first + tilt)
            assert cal.pitch(raw) == pytest.approx(calibrate_pitch(raw, offset), abs=1e-9)


def test_gyro_biases_average_more_samples_than_the_pitch_offset():
    cal = ImuCalibration(3, gyro_samples=10)
    for k in range(12):
        cal.add(0.01 * (k < 3), 0.1, 0.2 + 0.01 * k)
    assert cal.pitch_offset == pytest.approx(0.01)
    assert cal.gyro_pitch_bias == pytest.approx(0.1)
    assert cal.gyro_yaw_bias == pytest.approx(0.2 + 0.01 * 4.5)


def test_turn_reference_turns_left_and_duties_differ_by_sign():
    controller = BalanceController(DEFAULT, config=CascadeConfig())
    calibrated(controller)
    duty = controller.step(FakeSensors(), 0.0, 1.0)
    assert duty.right > duty.left


def test_profiles_round_trip_through_json(tmp_path):
    path = tmp_path / "gains.json"
    import json

    path.write_text(json.dumps(DEFAULT.to_json()))
    assert load_profile(str(path)) == DEFAULT
    with pytest.raises(BalanceBotError):
        load_profile("no-such-profile")
    path.write_text(json.dumps({**DEFAULT.to_json(), "pitch": {"kp": 1.0, "bogus": 2.0}}))
    with pytest.raises(BalanceBotError):
        load_profile(str(path))
