"""The drive limits: their derivation against the physics, and against the closed-loop simulator."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from balancebot.controller.sim.dynamics import N_STATES, PITCH, PITCH_RATE, V, derivatives
from balancebot.controller.sim.rig import SimRig
from balancebot.model.limits import (
    WIRE_KEYS,
    DriveLimits,
    LimitMargins,
    com_height_above_floor,
    default_limits,
    derive_limits,
    lean_acceleration,
    rim_no_load_speed,
    yaw_acceleration,
)
from balancebot.model.params import GRAVITY, default_robot

DOCUMENTED_RIM_SPEED = 1.62
"""m/s: the report's no-load rim speed (docs/interface.md, "Timed trajectories"), which no limit
may exceed."""


def test_limits_stay_inside_what_the_motors_and_a_balancer_can_do():
    robot, margins, lim = default_robot(), LimitMargins(), default_limits()
    assert lim.wheel_speed_mps < rim_no_load_speed(robot) < DOCUMENTED_RIM_SPEED
    assert lim.wheel_speed_mps == pytest.approx(0.85 * rim_no_load_speed(robot))
    lean = margins.lean_max_rad
    assert lim.accel_mps2 < lean_acceleration(robot, lean) < GRAVITY * math.tan(lean)
    assert lim.decel_mps2 <= lean_acceleration(robot, lean)
    tipping = GRAVITY * 0.5 * robot.body.wheel_base / com_height_above_floor(robot)
    assert lim.lateral_accel_mps2 < min(margins.friction * GRAVITY, tipping)
    assert lim.yaw_rate_rps * 0.5 * robot.body.wheel_base == pytest.approx(lim.wheel_speed_mps)
    assert lim.wheel_base_m == robot.body.wheel_base


def test_as_dict_has_the_contract_keys():
    obj = default_limits().as_dict()
    assert tuple(obj) == (*WIRE_KEYS, "battery_v")
    assert all(isinstance(v, float) and v > 0.0 for v in obj.values())


def test_limits_follow_the_battery_and_the_margins():
    robot = default_robot()
    low = replace(robot, sim=replace(robot.sim, battery_voltage=9.0))
    # The balancing reserve is 15 % of the nominal volts at any voltage: the rim speed bound
    # scales with the volts beyond it, and so does the turning bound below the nominal.
    reserve = 0.15 * robot.sim.battery_voltage
    ratio = (9.0 - reserve) / (robot.sim.battery_voltage - reserve)
    nominal = derive_limits(robot)
    at_nine = derive_limits(low)
    assert at_nine.wheel_speed_mps == pytest.approx(nominal.wheel_speed_mps * ratio)
    assert at_nine.lateral_accel_mps2 == pytest.approx(nominal.lateral_accel_mps2 * ratio)
    assert at_nine.accel_mps2 == nominal.accel_mps2  # the lean binds, at any voltage here
    # The voltage as an argument is the same derivation, and the limits say which they assumed.
    assert derive_limits(robot, voltage=9.0) == at_nine
    assert at_nine.battery_v == 9.0 and nominal.battery_v == robot.sim.battery_voltage
    full = derive_limits(robot, voltage=12.6)
    assert full.wheel_speed_mps > nominal.wheel_speed_mps
    assert full.lateral_accel_mps2 == nominal.lateral_accel_mps2  # measured at 11.1 V: kept
    cautious = derive_limits(robot, LimitMargins(voltage_headroom=0.3, lean_max_rad=0.1))
    assert cautious.wheel_speed_mps < default_limits().wheel_speed_mps
    assert cautious.accel_mps2 < default_limits().accel_mps2


def test_bad_limits_are_rejected_by_name():
    with pytest.raises(ValueError, match="accel_mps2"):
        replace(default_limits(), accel_mps2=-1.0)
    with pytest.raises(ValueError, match="yaw_rate_rps"):
        DriveLimits(1.0, 1.0, 1.0, 1.0, math.nan, 0.2, 10.0)


@pytest.mark.parametrize("lean_deg", [5.0, 15.0])
def test_lean_acceleration_is_the_simulators_steady_lean(lean_deg):
    # Oracle: at the lean, the equal motor voltages that hold the pitch still (pitch
    # acceleration 0; it is affine in the voltage) must give lean_acceleration's forward one.
    robot = default_robot()
    state = np.zeros(N_STATES)
    state[PITCH] = math.radians(lean_deg)

    def pitch_accel(volts: float) -> float:
        return derivatives(state, np.array([volts, volts]), robot)[PITCH_RATE]

    zero, one = pitch_accel(0.0), pitch_accel(1.0)
    hold = -zero / (one - zero)
    forward = derivatives(state, np.array([hold, hold]), robot)[V]
    assert forward == pytest.approx(lean_acceleration(robot, state[PITCH]), rel=1e-6)


def drive(reference, seconds: float, yaw: bool = False):
    """Run the closed-loop rig on ``reference(t)`` (speed, or yaw rate); return the trace."""
    rig = SimRig("dynamic", seed=0)
    rig.start()
    for k in range(round(seconds / rig.dt)):
        ref = reference(k * rig.dt)
        rig.step(0.0 if yaw else ref, ref if yaw else 0.0)
        if rig.fallen:
            break
    truth = rig.trace.array("truth")
    return rig.fallen, truth, np.abs(rig.trace.array("duty")).max()


def trapezoid(accel: float, top: float, hold_s: float = 1.5, t0: float = 0.3):
    """A speed reference: up at ``accel`` to ``top``, held, then down at ``accel``."""
    rise = top / accel

    def ref(t: float) -> float:
        t -= t0
        if t < 0.0:
            return 0.0
        return max(0.0, min(accel * t, top, top - accel * (t - rise - hold_s)))

    return ref


def test_a_speed_step_to_the_rim_bound_is_survived_with_duty_to_spare():
    lim = default_limits()
    fell, truth, duty = drive(lambda t: lim.wheel_speed_mps if t > 0.3 else 0.0, 5.0)
    assert not fell
    assert truth[-1, 4] == pytest.approx(lim.wheel_speed_mps, abs=0.03)
    assert duty < 0.97


def test_a_ramp_to_the_no_load_speed_saturates_and_falls():
    lim, robot = default_limits(), default_robot()
    fell, _, duty = drive(trapezoid(lim.accel_mps2, rim_no_load_speed(robot)), 6.0)
    assert fell and duty >= 0.999


def test_the_derived_acceleration_is_followed_and_three_times_it_saturates():
    lim = default_limits()
    fell, truth, duty = drive(trapezoid(lim.accel_mps2, lim.wheel_speed_mps), 5.0)
    assert not fell and duty < 0.97
    assert abs(truth[-1, 4]) < 0.03
    fell, _, duty = drive(trapezoid(3.0 * lim.accel_mps2, lim.wheel_speed_mps), 5.0)
    assert duty >= 0.999


def test_a_spin_at_the_yaw_bound_is_followed():
    lim = default_limits()
    fell, truth, duty = drive(
        lambda t: min(lim.yaw_rate_rps, lim.yaw_accel_rps2 * max(0.0, t - 0.3)), 3.0, yaw=True
    )
    assert not fell and duty < 0.97
    assert truth[-1, 5] == pytest.approx(lim.yaw_rate_rps, rel=0.02)


def test_the_yaw_acceleration_is_the_motors_and_the_turning_loop_follows_it_at_speed():
    robot, lim = default_robot(), default_limits()
    # What the motors give beyond the forward acceleration binds above what a trajectory asks.
    assert yaw_acceleration(robot, lim.accel_mps2, lim.wheel_speed_mps) > lim.yaw_accel_rps2
    assert lim.yaw_accel_rps2 == LimitMargins().turn_accel_rps2
    # Driving at 0.8 m/s, the yaw rate ramped at the bound to the lateral limit's and back.
    speed, top = 0.8, lim.lateral_accel_mps2 / 0.8
    rise = top / lim.yaw_accel_rps2

    def yaw(t: float) -> float:
        t -= 2.0
        return max(0.0, min(lim.yaw_accel_rps2 * t, top, top - lim.yaw_accel_rps2 * (t - 0.5)))

    rig = SimRig("dynamic", seed=0)
    rig.start()
    for k in range(round(3.5 / rig.dt)):
        t = k * rig.dt
        rig.step(min(speed, lim.accel_mps2 * t), yaw(t))
        assert not rig.fallen
    truth = rig.trace.array("truth")
    times = np.arange(len(truth)) * rig.dt
    reference = np.array([yaw(t) for t in times])
    # The turn rate follows within 15 % of its peak, and the heading turned within 5 %.
    lagged = np.abs(truth[:, 5] - reference)
    assert np.max(lagged[times > 2.0 + rise]) < 0.15 * top
    turned = np.sum(reference) * rig.dt
    assert abs((truth[-1, 2] - truth[round(2.0 / rig.dt), 2]) - turned) < 0.05 * turned


def test_a_steady_turn_at_the_largest_lateral_acceleration_the_wheels_allow_is_held():
    lim = default_limits()
    half = 0.5 * lim.wheel_base_m
    # |v omega| is largest at v = v_w / 2 with the outer rim at its bound: v_w^2 / (4 half).
    speed = 0.5 * lim.wheel_speed_mps
    yaw = min(lim.lateral_accel_mps2 / speed, (lim.wheel_speed_mps - speed) / half)
    assert speed * yaw == pytest.approx(lim.wheel_speed_mps**2 / (4.0 * half))
    assert speed * yaw <= lim.lateral_accel_mps2
    rig = SimRig("dynamic", seed=0)
    rig.start()
    for k in range(round(6.0 / rig.dt)):
        t = k * rig.dt
        rig.step(min(speed, lim.accel_mps2 * t), min(yaw, lim.yaw_accel_rps2 * max(0.0, t - 0.5)))
        assert not rig.fallen
    steady = rig.trace.array("truth")[round(3.0 / rig.dt) :]
    lateral = steady[:, 4] * steady[:, 5]
    assert np.mean(lateral) == pytest.approx(speed * yaw, rel=0.03)
    assert np.abs(rig.trace.array("duty")).max() < 0.97
