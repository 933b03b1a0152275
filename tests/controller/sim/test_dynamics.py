"""Oracles for the balancing-robot model: linearisation, energy, power balance, motor data."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from balancebot.controller.sim.dynamics import (
    N_STATES,
    PITCH,
    PITCH_RATE,
    YAW,
    YAW_RATE,
    V,
    derivatives,
    energy,
    linearize_numeric,
    pack_params,
    rk4_steps,
)
from balancebot.controller.sim.linear import linearize_analytic
from balancebot.model.motor import motor_torque, no_load_speed, stall_torque
from balancebot.model.params import NOMINAL_BATTERY_V, RobotParams, SimParams, default_robot


def frictionless(params: RobotParams) -> RobotParams:
    return replace(
        params,
        left=replace(params.left, viscous_friction=0.0),
        right=replace(params.right, viscous_friction=0.0),
    )


def integrate(params: RobotParams, state: np.ndarray, seconds: float, armed: bool) -> np.ndarray:
    """RK4 at 1 kHz with no floor and no tip-over, inputs zero."""
    out = state.copy()
    n = round(seconds * 1000)
    rk4_steps(out, np.zeros(2), pack_params(params), armed, 1e-3, n, math.inf, math.inf)
    return out


@pytest.mark.parametrize(
    "params",
    [
        default_robot(),
        replace(default_robot(), sim=SimParams(diameter_mismatch=0.01)),
    ],
    ids=["report", "mismatched-wheels"],
)
def test_numeric_linearisation_matches_analytic_within_one_percent(params: RobotParams) -> None:
    a, b = linearize_analytic(params)
    a_num, b_num = linearize_numeric(params)
    scale_a = np.abs(a).max()
    assert np.abs(a).max() > 0.0
    nonzero = np.abs(a) > 1e-9 * scale_a
    assert np.all(np.abs(a_num - a)[nonzero] <= 0.01 * np.abs(a)[nonzero])
    assert np.all(np.abs(a_num[~nonzero]) <= 1e-6 * scale_a)
    assert np.allclose(b_num, b, rtol=0.01, atol=1e-9 * np.abs(b).max())


def test_upright_open_loop_has_one_unstable_pole_of_the_research_magnitude() -> None:
    a, _ = linearize_analytic(default_robot())
    eig = np.linalg.eigvals(a)
    unstable = eig[eig.real > 1e-9]
    assert unstable.size == 1
    # Research §1 derives +6.58 (LQR.m) and +7.69 s⁻¹ (Team 5 motors) for the same robot class.
    assert 5.0 < unstable[0].real < 9.0
    assert abs(unstable[0].imag) < 1e-9


def test_upright_rest_is_an_equilibrium() -> None:
    d = derivatives(np.zeros(N_STATES), np.zeros(2), default_robot())
    assert np.all(d == 0.0)


def test_energy_conserved_for_a_hanging_swinging_spinning_body() -> None:
    # Body below the axle (pitch near π) keeps the swing bounded for seconds; yaw and forward
    # motion exercise the nonholonomic couplings.
    params = frictionless(default_robot())
    state = np.zeros(N_STATES)
    state[[PITCH, V, PITCH_RATE, YAW_RATE]] = math.pi - 0.6, 0.3, 1.0, 2.0
    e0 = energy(state, params)
    end = integrate(params, state, 3.0, armed=False)
    assert abs(end[PITCH] - math.pi) < 1.0
    assert abs(end[YAW] - state[YAW]) > 1.0
    assert abs(energy(end, params) - e0) < 1e-3 * abs(e0)


def test_energy_conserved_while_falling_with_free_wheels() -> None:
    params = frictionless(default_robot())
    state = np.zeros(N_STATES)
    state[[PITCH, YAW_RATE]] = 0.3, 1.0
    e0 = energy(state, params)
    end = integrate(params, state, 0.3, armed=False)
    assert end[PITCH] > 0.6
    assert abs(energy(end, params) - e0) < 1e-3 * abs(e0)


def test_friction_dissipates_energy() -> None:
    params = default_robot()
    state = np.zeros(N_STATES)
    state[[PITCH, V, PITCH_RATE]] = math.pi - 0.6, 0.3, 1.0
    e0 = energy(state, params)
    assert energy(integrate(params, state, 1.0, armed=False), params) < e0 - 1e-4


def _energy_gradient(state: np.ndarray, params: RobotParams) -> np.ndarray:
    grad = np.zeros(N_STATES)
    for j in range(N_STATES):
        dx = np.zeros(N_STATES)
        dx[j] = 1e-6
        grad[j] = (energy(state + dx, params) - energy(state - dx, params)) / 2e-6
    return grad


@settings(max_examples=40, deadline=None)
@given(
    pitch=st.floats(-1.2, 1.2),
    v=st.floats(-1.5, 1.5),
    pitch_rate=st.floats(-5.0, 5.0),
    yaw_rate=st.floats(-5.0, 5.0),
    volts=st.tuples(st.floats(-12.0, 12.0), st.floats(-12.0, 12.0)),
)
def test_energy_rate_equals_motor_power(pitch, v, pitch_rate, yaw_rate, volts) -> None:
    params = default_robot()
    state = np.zeros(N_STATES)
    state[[PITCH, V, PITCH_RATE, YAW_RATE]] = pitch, v, pitch_rate, yaw_rate
    rate = _energy_gradient(state, params) @ derivatives(state, np.array(volts), params)
    rad, half = params.body.wheel_radius, 0.5 * params.body.wheel_base
    power = 0.0
    for motor, volt, sign in ((params.left, volts[0], -1.0), (params.right, volts[1], 1.0)):
        w_rel = (v + sign * half * yaw_rate) / rad - pitch_rate
        power += motor_torque(volt, w_rel, motor) * w_rel
    assert rate == pytest.approx(power, rel=1e-4, abs=1e-6)


def test_mirrored_voltages_on_matched_motors_give_mirrored_yaw() -> None:
    params = default_robot()
    params = replace(params, right=params.left)
    state = np.zeros(N_STATES)
    state[[PITCH, V]] = 0.1, 0.2
    d = derivatives(state, np.array([3.0, -3.0]), params)
    d_mirror = derivatives(state, np.array([-3.0, 3.0]), params)
    assert d[YAW_RATE] == pytest.approx(-d_mirror[YAW_RATE])
    assert d[V] == pytest.approx(d_mirror[V])
    assert abs(d[YAW_RATE]) > 1.0


def test_table1_derived_columns_follow_from_r_and_k_at_nominal_voltage() -> None:
    for motor in (default_robot().left, default_robot().right):
        assert stall_torque(motor, NOMINAL_BATTERY_V) == pytest.approx(
            motor.stall_torque_table, rel=0.025
        )
        ideal = replace(motor, viscous_friction=0.0)
        assert no_load_speed(ideal, NOMINAL_BATTERY_V) == pytest.approx(
            motor.no_load_speed_table, rel=0.025
        )
        # The gearbox friction costs a few per cent of top speed, not more.
        ratio = no_load_speed(motor, NOMINAL_BATTERY_V) / no_load_speed(ideal, NOMINAL_BATTERY_V)
        assert 0.95 < ratio < 1.0


def test_no_load_speed_zeroes_the_torque() -> None:
    motor = default_robot().left
    speed = no_load_speed(motor, NOMINAL_BATTERY_V)
    assert motor_torque(NOMINAL_BATTERY_V, speed, motor) == pytest.approx(0.0, abs=1e-12)
    assert motor_torque(NOMINAL_BATTERY_V, 0.0, motor) > 0.5


# An independent oracle: the same robot in full coordinates q = (x, y, yaw, pitch, θ_l, θ_r),
# every rigid body's kinetic energy from its world position and rotation matrix, and the rolling
# constraints enforced with Lagrange multipliers. Nothing below uses the reduced equations.


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _bodies(q: np.ndarray, params: RobotParams):
    """(mass, centre, rotation, inertia in own frame) of the body and both wheels."""
    b = params.body
    x, y, yaw, pitch, th_l, th_r = q
    axle = np.array([x, y, b.wheel_radius])
    lateral = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    body_rot = _rot_z(yaw) @ _rot_y(pitch)
    body = (
        b.body_mass,
        axle + body_rot @ np.array([0.0, 0.0, b.com_height]),
        body_rot,
        np.diag([b.roll_inertia, b.pitch_inertia, b.yaw_inertia]),
    )
    wheel_inertia = np.diag(
        [b.wheel_diametral_inertia, b.wheel_spin_inertia, b.wheel_diametral_inertia]
    )
    wheels = [
        (
            b.wheel_mass,
            axle + side * 0.5 * b.wheel_base * lateral,
            _rot_z(yaw) @ _rot_y(th),
            wheel_inertia,
        )
        for side, th in ((1.0, th_l), (-1.0, th_r))
    ]
    return [body, *wheels]


def _full_mass_matrix(q: np.ndarray, params: RobotParams) -> np.ndarray:
    h = 1e-6
    mass = np.zeros((6, 6))
    plus = [_bodies(q + h * e, params) for e in np.eye(6)]
    minus = [_bodies(q - h * e, params) for e in np.eye(6)]
    for i, (m, _, rot, inertia) in enumerate(_bodies(q, params)):
        jac_p = np.column_stack([(plus[k][i][1] - minus[k][i][1]) / (2 * h) for k in range(6)])
        cols = []
        for k in range(6):
            skew = (plus[k][i][2] - minus[k][i][2]) / (2 * h) @ rot.T
            cols.append([skew[2, 1], skew[0, 2], skew[1, 0]])
        jac_w = np.array(cols).T
        mass += m * jac_p.T @ jac_p + jac_w.T @ (rot @ inertia @ rot.T) @ jac_w
    rel = np.array([[0, 0, 0, -1.0, 1.0, 0.0], [0, 0, 0, -1.0, 0.0, 1.0]])
    return mass + params.body.gear_inertia * rel.T @ rel


def _full_accelerations(q, qd, volts, params: RobotParams) -> np.ndarray:
    b = params.body
    rad, track = b.wheel_radius, b.wheel_base
    h = 1e-4
    mass = _full_mass_matrix(q, params)
    mass_dot = (_full_mass_matrix(q + h * qd, params) - _full_mass_matrix(q - h * qd, params)) / (
        2 * h
    )
    grad_t = np.array(
        [
            qd
            @ (_full_mass_matrix(q + h * e, params) - _full_mass_matrix(q - h * e, params))
            @ qd
            / (4 * h)
            for e in np.eye(6)
        ]
    )
    potential = np.zeros(6)
    potential[3] = -b.body_mass * 9.81 * b.com_height * math.sin(q[3])
    w_rel = qd[4:] - qd[3]
    torques = [
        motor_torque(volts[0], w_rel[0], params.left),
        motor_torque(volts[1], w_rel[1], params.right),
    ]
    forces = np.array([0.0, 0.0, 0.0, -sum(torques), torques[0], torques[1]])

    def constraints(qq):
        yaw = qq[2]
        return np.array(
            [
                [1, 0, 0, 0, -0.5 * rad * math.cos(yaw), -0.5 * rad * math.cos(yaw)],
                [0, 1, 0, 0, -0.5 * rad * math.sin(yaw), -0.5 * rad * math.sin(yaw)],
                [0, 0, 1, 0, rad / track, -rad / track],
            ]
        )

    a = constraints(q)
    a_dot = (constraints(q + h * qd) - constraints(q - h * qd)) / (2 * h)
    kkt = np.block([[mass, a.T], [a, np.zeros((3, 3))]])
    rhs = np.concatenate([forces - potential - mass_dot @ qd + grad_t, -a_dot @ qd])
    return np.linalg.solve(kkt, rhs)[:6]


@settings(max_examples=15, deadline=None)
@given(
    yaw=st.floats(-3.0, 3.0),
    pitch=st.floats(-1.2, 1.2),
    v=st.floats(-1.5, 1.5),
    pitch_rate=st.floats(-5.0, 5.0),
    yaw_rate=st.floats(-5.0, 5.0),
    volts=st.tuples(st.floats(-12.0, 12.0), st.floats(-12.0, 12.0)),
)
def test_reduced_model_matches_constrained_full_model(yaw, pitch, v, pitch_rate, yaw_rate, volts):
    params = default_robot()
    rad, half = params.body.wheel_radius, 0.5 * params.body.wheel_base
    wheel_l, wheel_r = (v - half * yaw_rate) / rad, (v + half * yaw_rate) / rad
    q = np.array([0.3, -0.2, yaw, pitch, 0.7, -0.4])
    qd = np.array([v * math.cos(yaw), v * math.sin(yaw), yaw_rate, pitch_rate, wheel_l, wheel_r])
    qdd = _full_accelerations(q, qd, volts, params)
    state = np.zeros(N_STATES)
    state[[YAW, PITCH, V, PITCH_RATE, YAW_RATE]] = yaw, pitch, v, pitch_rate, yaw_rate
    d = derivatives(state, np.array(volts), params)
    expected = [0.5 * rad * (qdd[4] + qdd[5]), qdd[3], qdd[2]]
    got = [d[V], d[PITCH_RATE], d[YAW_RATE]]
    assert got == pytest.approx(expected, rel=1e-4, abs=1e-4)
