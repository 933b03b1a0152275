"""Nonlinear two-wheeled inverted pendulum with yaw, as a pure derivative plus an RK4 integrator.

Model (research §1; NXTway-GS structure with the nonholonomic terms of Kim et al. 2005). The
body (mass M, CoM at height L above the axle, inertias J_ψ pitch, J_x roll, J_z about its long
axis) rides on two wheels (mass m, spin inertia J_w, diametral J_d) of mean radius R, track W,
each driven relative to the body through a gearbox with reflected inertia J_g. Quasi-velocities
v (axle forward speed), ψ̇ (pitch rate), r (yaw rate); with

    m_vv = M + 2m + 2(J_w + J_g)/R²,   m_vψ = M L cosψ − 2 J_g/R,   m_ψψ = M L² + J_ψ + 2 J_g,
    I(ψ) = ½ m W² + 2 J_d + (J_w + J_g) W²/(2R²) + J_z cos²ψ + (J_x + M L²) sin²ψ,
    ΔJ = M L² + J_x − J_z,

Lagrange–d'Alembert with rolling without slipping gives

    m_vv v̇ + m_vψ ψ̈ = (τ_l + τ_r)/R + M L sinψ (ψ̇² + r²)
    m_vψ v̇ + m_ψψ ψ̈ = −(τ_l + τ_r) + M g L sinψ + ΔJ sinψ cosψ r²
    I(ψ) ṙ = W (τ_r − τ_l)/(2R) − 2 ΔJ sinψ cosψ ψ̇ r − M L sinψ r v

The M L sinψ r² and −M L sinψ r v terms are the nonholonomic (centripetal) couplings that a
Lagrangian with the constraints substituted misses; they do no work, so with the motors off and
no friction T + V (:func:`energy`) is conserved. τ_side comes from ``motor.py`` on the wheel
speed relative to the body, ω_rel = (v ∓ W r/2)/R − ψ̇. The motors are ideal current sources of
that torque when armed; disarmed they free-spin (no current), leaving only gearbox friction.

State (``STATE_NAMES``): x, y (axle, world, m), yaw (rad, CCW), pitch (rad, + forward lean),
wheel_left, wheel_right (absolute wheel angles, rad, + rolling forward), v (m/s), pitch_rate,
yaw_rate (rad/s). The wheel angles use the *true* per-side radii (``SimParams.diameter_mismatch``)
and feed only the encoders: a ≤ 1 % mismatch does not change the mechanics noticeably.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from balancebot.controller.sim.linear import (
    N_STATES,
    PITCH,
    PITCH_RATE,
    WHEEL_L,
    WHEEL_R,
    YAW,
    YAW_RATE,
    V,
    X,
    Y,
    wheel_radii,
)
from balancebot.model import motor
from balancebot.model.params import GRAVITY, RobotParams

# Indices into the flat parameter vector the compiled kernels take.
_M, _MW, _R, _W, _L, _G, _JP, _JX, _JZ, _JW, _JD, _JG = range(12)
_KL, _RL, _BL, _KR, _RR, _BR, _RTL, _RTR = range(12, 20)


def pack_params(params: RobotParams) -> np.ndarray:
    """Flatten ``params`` into the float64 vector the compiled derivative reads."""
    b = params.body
    r_left, r_right = wheel_radii(params)
    return np.array(
        [
            b.body_mass,
            b.wheel_mass,
            b.wheel_radius,
            b.wheel_base,
            b.com_height,
            GRAVITY,
            b.pitch_inertia,
            b.roll_inertia,
            b.yaw_inertia,
            b.wheel_spin_inertia,
            b.wheel_diametral_inertia,
            b.gear_inertia,
            params.left.torque_constant,
            params.left.resistance,
            params.left.viscous_friction,
            params.right.torque_constant,
            params.right.resistance,
            params.right.viscous_friction,
            r_left,
            r_right,
        ]
    )


_motor_torque_raw = njit(cache=True)(motor.motor_torque_raw)


@njit(cache=True)
def derivatives_raw(state, inputs, p, armed, out):
    """Write d(state)/dt into ``out``; ``inputs`` are the terminal voltages (V_l, V_r)."""
    mb, mw, rad, track, ell, g = p[_M], p[_MW], p[_R], p[_W], p[_L], p[_G]
    jg = p[_JG]
    yaw, psi = state[YAW], state[PITCH]
    v, dpsi, r = state[V], state[PITCH_RATE], state[YAW_RATE]
    sp, cp = math.sin(psi), math.cos(psi)
    wrel_l = (v - 0.5 * track * r) / rad - dpsi
    wrel_r = (v + 0.5 * track * r) / rad - dpsi
    drive = 1.0 if armed else 0.0
    # Free spin: no current, so neither drive torque nor back-EMF braking; friction remains.
    tau_l = drive * _motor_torque_raw(inputs[0], wrel_l, p[_KL], p[_RL], 0.0) - p[_BL] * wrel_l
    tau_r = drive * _motor_torque_raw(inputs[1], wrel_r, p[_KR], p[_RR], 0.0) - p[_BR] * wrel_r
    m_vv = mb + 2.0 * mw + 2.0 * (p[_JW] + jg) / rad**2
    m_vp = mb * ell * cp - 2.0 * jg / rad
    m_pp = mb * ell**2 + p[_JP] + 2.0 * jg
    d_j = mb * ell**2 + p[_JX] - p[_JZ]
    i_yaw = (
        0.5 * mw * track**2
        + 2.0 * p[_JD]
        + (p[_JW] + jg) * track**2 / (2.0 * rad**2)
        + p[_JZ] * cp**2
        + (p[_JX] + mb * ell**2) * sp**2
    )
    f_v = (tau_l + tau_r) / rad + mb * ell * sp * (dpsi**2 + r**2)
    f_p = -(tau_l + tau_r) + mb * g * ell * sp + d_j * sp * cp * r**2
    det = m_vv * m_pp - m_vp**2
    out[X] = v * math.cos(yaw)
    out[Y] = v * math.sin(yaw)
    out[YAW] = r
    out[PITCH] = dpsi
    out[WHEEL_L] = (v - 0.5 * track * r) / p[_RTL]
    out[WHEEL_R] = (v + 0.5 * track * r) / p[_RTR]
    out[V] = (m_pp * f_v - m_vp * f_p) / det
    out[PITCH_RATE] = (m_vv * f_p - m_vp * f_v) / det
    q_yaw = track * (tau_r - tau_l) / (2.0 * rad)
    out[YAW_RATE] = (q_yaw - 2.0 * d_j * sp * cp * dpsi * r - mb * ell * sp * r * v) / i_yaw


def derivatives(
    state: np.ndarray, inputs: np.ndarray, params: RobotParams, armed: bool = True
) -> np.ndarray:
    """d(state)/dt for terminal voltages ``inputs`` = (V_left, V_right) in volts.

    ``armed=False`` models the H-bridge off (free spin). Pure: no state is kept between calls.
    """
    out = np.empty(N_STATES)
    derivatives_raw(
        np.asarray(state, dtype=float),
        np.asarray(inputs, dtype=float),
        pack_params(params),
        armed,
        out,
    )
    return out


def energy(state: np.ndarray, params: RobotParams) -> float:
    """Kinetic plus gravitational potential energy, J (potential zero with the CoM at the axle)."""
    b = params.body
    rad, track, ell = b.wheel_radius, b.wheel_base, b.com_height
    psi, v, dpsi, r = state[PITCH], state[V], state[PITCH_RATE], state[YAW_RATE]
    sp, cp = math.sin(psi), math.cos(psi)
    jw, jg = b.wheel_spin_inertia, b.gear_inertia
    body = 0.5 * b.body_mass * ((v + ell * cp * dpsi) ** 2 + (ell * sp * dpsi) ** 2)
    body += 0.5 * b.body_mass * (ell * sp * r) ** 2
    spin_about_vertical = b.roll_inertia * sp**2 + b.yaw_inertia * cp**2
    body += 0.5 * (b.pitch_inertia * dpsi**2 + spin_about_vertical * r**2)
    wl, wr = (v - 0.5 * track * r) / rad, (v + 0.5 * track * r) / rad
    wheels = 0.5 * b.wheel_mass * rad**2 * (wl**2 + wr**2) + 0.5 * jw * (wl**2 + wr**2)
    wheels += b.wheel_diametral_inertia * r**2
    gears = 0.5 * jg * ((wl - dpsi) ** 2 + (wr - dpsi) ** 2)
    return body + wheels + gears + b.body_mass * GRAVITY * ell * cp


STEP_OK, STEP_TIPPED, STEP_RESTING = 0, 1, 2
FLOOR_ANGLE = 0.5 * math.pi
"""|pitch| at which the body lies on the floor, rad."""


@njit(cache=True)
def rk4_steps(state, inputs, p, armed, h, n, tip_angle, floor_angle):
    """Advance ``state`` in place by ``n`` RK4 steps of ``h`` seconds at constant voltages.

    Returns ``(status, steps_done)``. STEP_TIPPED: |pitch| exceeded ``tip_angle`` while armed;
    the motors are free from that sub-step on. STEP_RESTING: the body reached the floor
    (|pitch| ≥ ``floor_angle``, π/2 for the real robot; ``inf`` for no floor) and was put to
    rest there; integration stops.
    """
    k1 = np.empty(N_STATES)
    k2 = np.empty(N_STATES)
    k3 = np.empty(N_STATES)
    k4 = np.empty(N_STATES)
    tmp = np.empty(N_STATES)
    status = STEP_OK
    for i in range(n):
        derivatives_raw(state, inputs, p, armed, k1)
        tmp[:] = state + 0.5 * h * k1
        derivatives_raw(tmp, inputs, p, armed, k2)
        tmp[:] = state + 0.5 * h * k2
        derivatives_raw(tmp, inputs, p, armed, k3)
        tmp[:] = state + h * k3
        derivatives_raw(tmp, inputs, p, armed, k4)
        state += (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        if armed and abs(state[PITCH]) > tip_angle:
            armed = False
            status = STEP_TIPPED
        if abs(state[PITCH]) >= floor_angle:
            state[PITCH] = math.copysign(floor_angle, state[PITCH])
            state[V] = 0.0
            state[PITCH_RATE] = 0.0
            state[YAW_RATE] = 0.0
            return STEP_RESTING, i + 1
    return status, n


def linearize_numeric(params: RobotParams, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) at upright rest by central finite differences of :func:`derivatives`."""
    x0, u0 = np.zeros(N_STATES), np.zeros(2)
    a = np.empty((N_STATES, N_STATES))
    bmat = np.empty((N_STATES, 2))
    for j in range(N_STATES):
        dx = np.zeros(N_STATES)
        dx[j] = eps
        diff = derivatives(x0 + dx, u0, params) - derivatives(x0 - dx, u0, params)
        a[:, j] = diff / (2.0 * eps)
    for j in range(2):
        du = np.zeros(2)
        du[j] = eps
        diff = derivatives(x0, u0 + du, params) - derivatives(x0, u0 - du, params)
        bmat[:, j] = diff / (2.0 * eps)
    return a, bmat
