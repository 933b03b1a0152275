"""The rcpy adapter against a fake of rcpy (tests/fake_rcpy): duties, encoders, IMU, safety."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap
from dataclasses import dataclass, replace

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from repo_paths import FAKE_RCPY

from balancebot.controller.control.cascade import ImuCalibration
from balancebot.controller.robot.params import ArmingRule, ImuMounting, RobotPlantParams, Wiring
from balancebot.controller.robot.plant import Phase, RcpyUnavailable, RobotPlant
from balancebot.geometry.angles import wrap_angle

DT = 0.01


def purge_rcpy() -> None:
    for name in [n for n in sys.modules if n == "rcpy" or n.startswith("rcpy.")]:
        del sys.modules[name]


@pytest.fixture
def rcpy(monkeypatch: pytest.MonkeyPatch):
    """A freshly imported fake rcpy (new board, new IMU singleton) for each test."""
    purge_rcpy()
    monkeypatch.syspath_prepend(str(FAKE_RCPY))
    import rcpy

    yield rcpy
    purge_rcpy()


@dataclass
class Scene:
    """What the test makes the IMU see: body pitch (rad) and board-frame rates and forces."""

    pitch: float = 0.0
    gyro_dps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    accel: tuple[float, float, float] = (0.0, 0.0, 9.81)

    def sample(self, t: float):
        from rcpy._board import ImuSample

        # The report's board: upright reads near ±π, leaning forward increases the reading.
        tb = (wrap_angle(math.pi + self.pitch), 0.0, 0.0)
        return ImuSample(accel=self.accel, gyro=self.gyro_dps, tb=tb)


@pytest.fixture
def scene(rcpy) -> Scene:
    scene = Scene()
    rcpy._board.BOARD.imu_script = scene.sample
    return scene


def board(rcpy):
    return rcpy._board.BOARD


def run(plant: RobotPlant, steps: int, duty: tuple[float, float] = (0.0, 0.0)):
    sensors = None
    for _ in range(steps):
        sensors = plant.step(*duty, DT)
    return sensors


def arm(plant: RobotPlant, scene: Scene) -> None:
    """rc_balance's gesture: lying tipped over 0.4 s, then held upright 0.4 s."""
    scene.pitch = 1.4
    run(plant, 40)
    scene.pitch = 0.0
    run(plant, 40)
    assert plant.armed


# --- import and set-up --------------------------------------------------------------------


def test_rcpy_is_imported_only_when_a_plant_is_created() -> None:
    script = textwrap.dedent(
        """
        import sys
        import balancebot.controller.robot.plant as robot_plant
        assert not any(n.split(".")[0] == "rcpy" for n in sys.modules), "imported too early"
        robot_plant.RobotPlant()
        assert "rcpy.mpu9250" in sys.modules
        print("ok")
        """
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(FAKE_RCPY), *sys.path]))
    result = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"


def test_without_rcpy_the_plant_says_how_to_get_it(monkeypatch: pytest.MonkeyPatch) -> None:
    purge_rcpy()
    monkeypatch.setitem(sys.modules, "rcpy", None)  # makes ``import rcpy`` fail
    with pytest.raises(RcpyUnavailable, match=r"docs/robot\.md"):
        RobotPlant()


def test_plant_starts_the_dmp_and_runs_disarmed(rcpy, scene: Scene) -> None:
    assert rcpy.get_state() == rcpy.PAUSED  # as rcpy leaves it after import
    plant = RobotPlant()
    config = board(rcpy).imu_config
    assert config["enable_dmp"] and config["dmp_sample_rate"] == 100
    assert config["orientation"] == 396 and not config["enable_magnetometer"]
    assert rcpy.get_state() == rcpy.RUNNING
    assert not plant.armed and plant.phase == Phase.WAITING_TIP
    assert all(mode == "free" for mode in board(rcpy).mode.values())
    assert plant.truth is None


def test_dt_must_be_the_dmp_period(rcpy, scene: Scene) -> None:
    plant = RobotPlant()
    with pytest.raises(ValueError, match="DMP period"):
        plant.step(0.0, 0.0, 0.02)
    assert RobotPlant(RobotPlantParams(dmp_rate_hz=50)).step(0.0, 0.0, 0.02).t == 0.02


@pytest.mark.parametrize(
    "bad",
    [
        {"left_motor": 5},
        {"right_motor": 1},
        {"left_encoder": 0},
        {"right_motor_sign": 0},
        {"left_encoder_sign": 2},
    ],
)
def test_wiring_rejects_impossible_channels(bad: dict) -> None:
    with pytest.raises(ValueError):
        Wiring(**bad)


def test_params_reject_bad_rates_and_axes() -> None:
    with pytest.raises(ValueError, match="divide 200"):
        RobotPlantParams(dmp_rate_hz=30)
    with pytest.raises(ValueError, match="max_duty"):
        RobotPlantParams(max_duty=1.5)
    with pytest.raises(ValueError, match="permutation"):
        ImuMounting(body_axes=(0, 0, 2))


def test_fake_behaves_like_the_documented_rcpy(rcpy) -> None:
    """Keep the fake honest: the behaviours of rcpy's docs the adapter relies on."""
    import rcpy.encoder
    import rcpy.motor
    import rcpy.mpu9250

    imu = rcpy.mpu9250.IMU(enable_dmp=True, dmp_sample_rate=100)
    assert rcpy.mpu9250.IMU().__dict__ is imu.__dict__  # a singleton
    with pytest.raises(TypeError):
        rcpy.mpu9250.initialize(orientation=(136,))  # rcpy 0.5's tuple constants fail here
    with pytest.raises(rcpy.mpu9250.error):
        rcpy.mpu9250.initialize(enable_dmp=True, dmp_sample_rate=30)
    t0 = board(rcpy).t
    data = imu.read()
    assert set(data) == {"accel", "gyro", "quat", "tb"}
    assert all(isinstance(v, tuple) for v in data.values()) and len(data["quat"]) == 4
    assert board(rcpy).t - t0 == pytest.approx(0.01)  # read() waits one DMP period
    rcpy.encoder.encoder2.set(1024)
    assert rcpy.encoder.encoder2.get() == 1024
    rcpy.encoder.encoder2.reset()
    assert rcpy.encoder.encoder2.get() == 0
    rcpy.motor.motor1.set(1.5)
    assert board(rcpy).duty[1] == 1.0  # the cape library clamps
    rcpy.motor.motor1.brake()
    assert board(rcpy).mode[1] == "brake"
    rcpy.cleanup()
    assert rcpy.get_state() == rcpy.EXITING
    with pytest.raises(rcpy.motor.error):
        rcpy.motor.motor1.set(0.1)


# --- arming ---------------------------------------------------------------------------------


def test_arming_needs_the_tip_then_0_4_s_upright(rcpy, scene: Scene) -> None:
    plant = RobotPlant()
    run(plant, 300, duty=(0.5, 0.5))  # held upright from the start: rc_balance waits for a tip
    assert not plant.armed
    assert all(not duties for duties in board(rcpy).requested.values())
    scene.pitch = -1.4
    run(plant, 39)
    assert plant.phase == Phase.WAITING_TIP
    run(plant, 1)
    assert plant.phase == Phase.WAITING_UPRIGHT
    scene.pitch = 0.2
    run(plant, 39)
    assert not plant.armed
    run(plant, 1)
    assert plant.armed
    plant.step(0.3, 0.3, DT)
    assert board(rcpy).requested[1] == [0.3]


def test_arming_timer_restarts_when_the_robot_wobbles(rcpy, scene: Scene) -> None:
    plant = RobotPlant()
    scene.pitch = 1.4
    run(plant, 40)
    scene.pitch = 0.0
    run(plant, 30)
    scene.pitch = 0.35  # outside the start angle for one sample
    run(plant, 1)
    scene.pitch = 0.0
    run(plant, 39)
    assert not plant.armed
    run(plant, 1)
    assert plant.armed


def test_without_tip_first_holding_upright_arms(rcpy, scene: Scene) -> None:
    params = RobotPlantParams(arming=ArmingRule(tip_first=False))
    plant = RobotPlant(params)
    run(plant, 40)
    assert plant.armed


# --- duties and encoders --------------------------------------------------------------------


def test_duty_is_clamped_and_signed_by_the_wiring(rcpy, scene: Scene) -> None:
    plant = RobotPlant()
    arm(plant, scene)
    plant.step(1.7, -2.0, DT)
    requested = board(rcpy).requested
    assert requested[1][-1] == 1.0  # left motor, channel 1, sign +1
    assert requested[2][-1] == 1.0  # right motor, channel 2, sign -1: -(-1.0)


# The test re-imports a fresh fake rcpy for every example; the fixture only puts it on sys.path.
@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    left=st.floats(-5.0, 5.0),
    right=st.floats(-5.0, 5.0),
    max_duty=st.floats(0.1, 1.0),
)
def test_any_duty_reaches_the_cape_within_the_limit(
    rcpy, left: float, right: float, max_duty: float
) -> None:
    purge_rcpy()
    import rcpy as fresh

    scene = Scene()
    fresh._board.BOARD.imu_script = scene.sample
    wiring = Wiring(left_motor=3, right_motor=4, left_motor_sign=-1, right_motor_sign=1)
    params = RobotPlantParams(
        wiring=wiring,
        max_duty=max_duty,
        arming=ArmingRule(tip_first=False, saturation_time=math.inf),
    )
    plant = RobotPlant(params)
    run(plant, 40)
    plant.step(left, right, DT)
    sent = fresh._board.BOARD.requested
    assert sent[3][-1] == pytest.approx(-max(-max_duty, min(max_duty, left)))
    assert sent[4][-1] == pytest.approx(max(-max_duty, min(max_duty, right)))
    assert not sent[1] and not sent[2]


def test_forward_duty_counts_forward_on_both_wheels(rcpy, scene: Scene) -> None:
    plant = RobotPlant()
    arm(plant, scene)
    before = plant.step(0.0, 0.0, DT)
    after = run(plant, 10, duty=(0.5, 0.5))
    # The fake turns a shaft at duty x free_speed; the right motor and encoder are mirrored.
    expected = 0.5 * board(rcpy).free_speed * 10 * DT * 48 * 20.4 / (2 * math.pi)
    assert after.enc_left - before.enc_left == pytest.approx(expected, abs=1.0)
    assert after.enc_right - before.enc_right == pytest.approx(expected, abs=1.0)
    assert board(rcpy).shaft_angle[2] < 0.0 < board(rcpy).shaft_angle[1]


def test_encoder_counts_are_read_with_their_signs(rcpy, scene: Scene) -> None:
    params = RobotPlantParams(wiring=Wiring(left_encoder=3, right_encoder=2))
    plant = RobotPlant(params)
    rcpy.encoder.encoder3.set(120)
    rcpy.encoder.encoder2.set(-300)
    sensors = plant.step(0.0, 0.0, DT)
    assert (sensors.enc_left, sensors.enc_right) == (120, 300)
    sensors = plant.reset()
    assert (sensors.enc_left, sensors.enc_right) == (0, 0)


def test_imu_units_axes_and_time(rcpy, scene: Scene) -> None:
    plant = RobotPlant()
    scene.gyro_dps = (10.0, -20.0, 30.0)
    scene.accel = (1.0, 2.0, 9.0)
    first = plant.step(0.0, 0.0, DT)
    second = plant.step(0.0, 0.0, DT)
    # Default mounting: body x = -board y, body y = board x, body z = board z.
    assert first.gyro_pitch == pytest.approx(math.radians(10.0))
    assert first.gyro_yaw == pytest.approx(math.radians(30.0))
    assert (first.accel_x, first.accel_y, first.accel_z) == pytest.approx((-2.0, 1.0, 9.0))
    assert second.t - first.t == pytest.approx(DT)


@pytest.mark.parametrize("lean", [0.0, 0.1, -0.25])
def test_pitch_raw_decodes_like_the_simulator(rcpy, scene: Scene, lean: float) -> None:
    plant = RobotPlant()
    calibration = ImuCalibration(3)
    for _ in range(3):
        sample = plant.step(0.0, 0.0, DT)
        calibration.add(sample.pitch_raw, sample.gyro_pitch, sample.gyro_yaw)
    assert abs(abs(sample.pitch_raw) - math.pi) < 1e-9  # upright reads near ±π
    scene.pitch = lean
    sample = plant.step(0.0, 0.0, DT)
    assert calibration.pitch(sample.pitch_raw) == pytest.approx(lean)
    assert plant.pitch == pytest.approx(lean)


def test_mounting_sign_and_offset_are_applied(rcpy, scene: Scene) -> None:
    mounting = ImuMounting(upright_pitch=math.pi + 0.05, pitch_sign=-1.0)
    plant = RobotPlant(RobotPlantParams(imu=mounting))
    scene.pitch = 0.15
    plant.step(0.0, 0.0, DT)
    assert plant.pitch == pytest.approx(-0.10)


# --- disarming ------------------------------------------------------------------------------


def test_tip_over_frees_both_motors_and_the_gesture_rearms(rcpy, scene: Scene) -> None:
    plant = RobotPlant()
    arm(plant, scene)
    run(plant, 5, duty=(0.4, 0.4))
    assert board(rcpy).mode[1] == board(rcpy).mode[2] == "duty"
    scene.pitch = 0.9
    plant.step(0.4, 0.4, DT)
    assert not plant.armed and plant.fallen and "pitch" in plant.reason
    assert board(rcpy).mode[1] == board(rcpy).mode[2] == "free"
    sent = len(board(rcpy).requested[1])
    run(plant, 20, duty=(0.4, 0.4))
    assert len(board(rcpy).requested[1]) == sent
    arm(plant, scene)  # lying on the floor, then picked up
    assert plant.fallen  # the fall is remembered until reset()


def test_non_finite_sensor_data_latches_a_disarm(rcpy, scene: Scene) -> None:
    plant = RobotPlant()
    arm(plant, scene)
    scene.gyro_dps = (math.nan, 0.0, 0.0)
    sample = plant.step(0.2, 0.2, DT)
    assert plant.phase == Phase.LATCHED and "non-finite" in plant.reason
    assert math.isnan(sample.pitch_raw)
    assert board(rcpy).mode[1] == board(rcpy).mode[2] == "free"
    scene.gyro_dps = (0.0, 0.0, 0.0)
    scene.pitch = 1.4
    run(plant, 50)
    scene.pitch = 0.0
    run(plant, 50)
    assert not plant.armed  # the gesture does not clear a sensor fault
    plant.reset()
    arm(plant, scene)


def test_non_finite_duty_disarms_instead_of_driving(rcpy, scene: Scene) -> None:
    plant = RobotPlant()
    arm(plant, scene)
    plant.step(math.inf, 0.1, DT)
    assert plant.phase == Phase.LATCHED
    assert not board(rcpy).requested[1] and not board(rcpy).requested[2]


def test_disarm_is_an_estop_until_reset(rcpy, scene: Scene) -> None:
    plant = RobotPlant()
    arm(plant, scene)
    plant.step(0.3, 0.3, DT)
    plant.disarm("estop")
    assert board(rcpy).mode[1] == board(rcpy).mode[2] == "free"
    assert plant.reason == "estop" and not plant.fallen
    scene.pitch = 1.4
    run(plant, 50)
    scene.pitch = 0.0
    run(plant, 50)
    assert not plant.armed


def test_saturated_duty_for_0_4_s_disarms(rcpy, scene: Scene) -> None:
    plant = RobotPlant()
    arm(plant, scene)
    run(plant, 40, duty=(1.0, -1.0))
    assert plant.armed
    run(plant, 1, duty=(1.0, -1.0))
    assert not plant.armed and plant.fallen and "saturated" in plant.reason


def test_rcpy_pause_disarms_and_exit_latches(rcpy, scene: Scene) -> None:
    plant = RobotPlant()
    arm(plant, scene)
    rcpy.set_state(rcpy.PAUSED)
    plant.step(0.3, 0.3, DT)
    assert not plant.armed and board(rcpy).mode[1] == "free"
    scene.pitch = 1.4
    run(plant, 50)
    scene.pitch = 0.0
    run(plant, 50)
    assert not plant.armed  # no arming while paused
    rcpy.set_state(rcpy.RUNNING)
    arm(plant, scene)
    rcpy.cleanup()  # what rcpy runs at exit: EXITING, motors off
    plant.step(0.3, 0.3, DT)  # must not raise although the motors are gone
    assert plant.phase == Phase.LATCHED
    plant.close()


def test_params_are_frozen() -> None:
    params = RobotPlantParams()
    with pytest.raises(AttributeError):
        params.max_duty = 0.5  # type: ignore[misc]
    assert replace(params, max_duty=0.5).max_duty == 0.5


def test_the_battery_is_read_through_rcpy_adc_at_5_hz(rcpy, scene) -> None:
    board(rcpy).battery_v = 10.4
    plant = RobotPlant()
    assert plant.step(0.0, 0.0, DT).battery_v == 10.4
    board(rcpy).battery_v = 9.8
    samples = [plant.step(0.0, 0.0, DT).battery_v for _ in range(25)]
    assert samples[0] == 10.4 and 9.8 in samples  # read again after 20 samples, not before
    assert samples.index(9.8) >= 18
    board(rcpy).battery_v = math.nan  # a broken reading: NaN, the controller keeps its own
    later = [plant.step(0.0, 0.0, DT).battery_v for _ in range(25)]
    assert math.isnan(later[-1])
