"""The simulator's state layout and its linearisation at upright rest: plain numpy, no compiled
kernels, so the robot's install can use the linear model (``balancebot bench control``'s
stand-in robot) while the nonlinear model (``dynamics.py``) stays with numba on the laptop.
"""

from __future__ import annotations

import numpy as np

from balancebot.model.params import GRAVITY, RobotParams

STATE_NAMES = (
    "x",
    "y",
    "yaw",
    "pitch",
    "wheel_left",
    "wheel_right",
    "v",
    "pitch_rate",
    "yaw_rate",
)
X, Y, YAW, PITCH, WHEEL_L, WHEEL_R, V, PITCH_RATE, YAW_RATE = range(9)
N_STATES = 9
INPUT_NAMES = ("voltage_left", "voltage_right")


def wheel_radii(params: RobotParams) -> tuple[float, float]:
    """True (left, right) wheel radii, m: mean Table 3's, ratio 1 + ``diameter_mismatch``."""
    delta = params.sim.diameter_mismatch
    r_left = 2.0 * params.body.wheel_radius / (2.0 + delta)
    return r_left, r_left * (1.0 + delta)


def linearize_analytic(params: RobotParams) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of ẋ = A x + B u at upright rest, from the equations in the module docstring.

    Linearised, the motor torques are τ = G u − C J z with z = (v, ψ̇, r), ω_rel = J z,
    G = diag(K/R), C = diag(K²/R + b), and the generalised forces are Jᵀ τ (power balance), so
    M₀ ż = Jᵀ G u − Jᵀ C J z + (0, M g L ψ, 0).
    """
    b = params.body
    r_left, r_right = wheel_radii(params)
    rad, track, ell, mb = b.wheel_radius, b.wheel_base, b.com_height, b.body_mass
    jw, jg = b.wheel_spin_inertia, b.gear_inertia
    m_vp = mb * ell - 2.0 * jg / rad
    i_yaw = 0.5 * b.wheel_mass * track**2 + 2.0 * b.wheel_diametral_inertia
    i_yaw += (jw + jg) * track**2 / (2.0 * rad**2) + b.yaw_inertia
    mass = np.array(
        [
            [mb + 2.0 * b.wheel_mass + 2.0 * (jw + jg) / rad**2, m_vp, 0.0],
            [m_vp, mb * ell**2 + b.pitch_inertia + 2.0 * jg, 0.0],
            [0.0, 0.0, i_yaw],
        ]
    )
    half = track / (2.0 * rad)
    jac = np.array([[1.0 / rad, -1.0, -half], [1.0 / rad, -1.0, half]])
    motors = (params.left, params.right)
    gain = np.diag([m.torque_constant / m.resistance for m in motors])
    damping = np.diag([m.torque_constant**2 / m.resistance + m.viscous_friction for m in motors])
    inv_mass = np.linalg.inv(mass)
    fast = [V, PITCH_RATE, YAW_RATE]
    a = np.zeros((N_STATES, N_STATES))
    a[np.ix_(fast, fast)] = -inv_mass @ jac.T @ damping @ jac
    a[fast, PITCH] = inv_mass @ np.array([0.0, mb * GRAVITY * ell, 0.0])
    a[X, V] = 1.0
    a[YAW, YAW_RATE] = 1.0
    a[PITCH, PITCH_RATE] = 1.0
    for row, sign, r_true in ((WHEEL_L, -1.0, r_left), (WHEEL_R, 1.0, r_right)):
        a[row, V] = 1.0 / r_true
        a[row, YAW_RATE] = sign * track / (2.0 * r_true)
    bmat = np.zeros((N_STATES, 2))
    bmat[fast, :] = inv_mass @ jac.T @ gain
    return a, bmat
