"""The battery model and a world applied to the simulator."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from balancebot.controller.sim.battery import (
    Battery,
    open_circuit_voltage,
    soc_for_voltage,
)
from balancebot.controller.sim.dynamic_plant import DynamicPlant
from balancebot.controller.sim.world import world_robot
from balancebot.model.params import BatteryParams, default_robot
from balancebot.scenario.world import load_world, parse_world

DT = 0.01


def test_open_circuit_curve_is_the_lipo_one_and_inverts() -> None:
    assert open_circuit_voltage(1.0) == pytest.approx(12.6)
    assert open_circuit_voltage(0.0) == pytest.approx(9.0)
    for volts in (9.9, 11.1, 12.0):
        assert open_circuit_voltage(soc_for_voltage(volts)) == pytest.approx(volts)


def test_terminal_voltage_solves_the_bridge_and_the_sag() -> None:
    """Oracle: iterate V = E - R_int (I_0 + sum d (d V - K w)/R) to its fixed point."""
    params = BatteryParams(initial_voltage=10.5, internal_resistance=0.3, idle_current_a=0.4)
    left, right = default_robot().left, default_robot().right
    battery = Battery(params)
    e = battery.open_circuit
    duties, speeds = (0.8, -0.3), (12.0, -20.0)
    volts = battery.step(duties, speeds, (left, right), DT)
    v = e
    for _ in range(200):
        current = params.idle_current_a + sum(
            d * (d * v - m.torque_constant * w) / m.resistance
            for d, w, m in zip(duties, speeds, (left, right), strict=True)
        )
        v = e - params.internal_resistance * current
    assert volts == pytest.approx(v, rel=1e-12)
    assert battery.current == pytest.approx((e - volts) / params.internal_resistance)


def test_the_charge_drawn_lowers_the_voltage_over_the_run() -> None:
    params = BatteryParams(initial_voltage=11.1, capacity_ah=0.01)
    battery = Battery(params)
    motors = (default_robot().left, default_robot().right)
    first = battery.step((1.0, 1.0), (0.0, 0.0), motors, DT)  # stalled: the largest draw
    stall_current = battery.current
    for _ in range(2000):
        last = battery.step((1.0, 1.0), (0.0, 0.0), motors, DT)
    assert stall_current > 3.0
    assert first < 11.1 - 0.3  # the sag under current
    assert last < first - 0.05  # and the charge gone: 20 s at > 3 A empties 10 mAh
    disarmed = battery.step((1.0, 1.0), (0.0, 0.0), motors, DT, armed=False)
    assert disarmed > last  # no motor current: only the idle load sags it


def test_the_dynamic_plant_drives_from_the_sagging_battery_and_reports_it() -> None:
    robot = replace(default_robot(), battery=BatteryParams(initial_voltage=10.0))
    plant = DynamicPlant(robot, seed=1)
    rest = plant.step(0.0, 0.0, DT).battery_v
    loaded = plant.step(1.0, 1.0, DT).battery_v
    assert rest == pytest.approx(10.0 - 0.15 * 0.35, abs=1e-6)
    assert loaded < rest - 0.2
    # Without a battery model the ideal source reads its voltage.
    assert DynamicPlant(seed=1).step(1.0, 1.0, DT).battery_v == 11.1


def test_sensor_latency_delays_the_samples_by_whole_periods() -> None:
    robot = default_robot()
    slow = replace(robot, sim=replace(robot.sim, sensor_latency_s=0.02))
    fast_plant, slow_plant = DynamicPlant(robot, seed=3), DynamicPlant(slow, seed=3)
    fast = [fast_plant.step(0.5, 0.5, DT) for _ in range(10)]
    late = [slow_plant.step(0.5, 0.5, DT) for _ in range(10)]
    assert late[5].enc_left == fast[3].enc_left and late[5].t == fast[3].t
    assert late[5].enc_left != fast[5].enc_left


def test_world_robot_applies_every_deviation() -> None:
    world = parse_world(
        {
            "robot": {
                "body_mass_scale": 1.3,
                "com_height_scale": 1.25,
                "pitch_inertia_scale": 1.1,
                "roll_inertia_scale": 0.9,
                "yaw_inertia_scale": 1.2,
                "left_motor": {"resistance_scale": 1.2, "torque_constant_scale": 0.85},
                "right_motor": {"torque_constant_scale": 0.9},
                "gearbox_friction_scale": 2.0,
                "wheel_diameter_mismatch": 0.02,
                "turn_slip": 0.04,
                "gyro_bias_yaw": 0.01,
                "imu_mount_offset": -0.05,
                "sensor_latency_s": 0.01,
            },
            "battery": {"initial_voltage": 9.9, "internal_resistance": 0.2},
        }
    )
    base = default_robot()
    robot = world_robot(base, world)
    assert robot.body.body_mass == pytest.approx(1.3 * base.body.body_mass)
    assert robot.body.com_height == pytest.approx(1.25 * base.body.com_height)
    assert robot.body.yaw_inertia == pytest.approx(1.2 * base.body.yaw_inertia)
    assert robot.left.resistance == pytest.approx(1.2 * base.left.resistance)
    assert robot.left.torque_constant == pytest.approx(0.85 * base.left.torque_constant)
    assert robot.right.resistance == base.right.resistance
    assert robot.right.viscous_friction == pytest.approx(2.0 * base.right.viscous_friction)
    assert (robot.sim.diameter_mismatch, robot.sim.turn_slip) == (0.02, 0.04)
    assert robot.sim.slip_noise_std == base.sim.slip_noise_std  # not given: kept
    assert (robot.imu.gyro_bias_yaw, robot.imu.mount_offset) == (0.01, -0.05)
    assert robot.battery == BatteryParams(initial_voltage=9.9, internal_resistance=0.2)
    assert world_robot(base, load_world("nominal")) == base
    assert math.isclose(world_robot(base, None).body.body_mass, base.body.body_mass)
