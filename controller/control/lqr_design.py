"""The LQR's design, on the laptop with python-control: the numbers ``lqr_gains.json`` ships.

Model: the simulator's linearisation at upright rest (``sim.linear.linearize_analytic`` on
``default_robot()``), reduced to the states the law uses (axle position, pitch, speed, pitch
rate, yaw, yaw rate; the lateral position and wheel angles do not feed back), its inputs turned
into duties (x the nominal battery voltage) and into the cascade's basis: common duty
(``(d_l + d_r) / 2``) and differential duty (``(d_r - d_l) / 2``). Discretised with a
zero-order hold at the control rate (``control.c2d``), augmented with the position's integral
(``z[k+1] = z[k] + T position[k]``), then ``control.dlqr``.

Weights (``WEIGHTS``), by Bryson's rule: each state's and input's weight is 1 / (its largest
acceptable value)^2, those values being the ones written there (m, rad, m/s, rad/s, m s; duty
fractions). They were chosen on the dynamic simulator against the issue's targets: pitch
impulse settling, velocity step settling and overshoot, the largest push survived and the hold
test (``balancebot bench balance``).

That LQR is the *recovery* law (``recovery.gain``): gentle, it survives the largest pushes.
The law the robot holds its mark with (``gain``) keeps its differential row and the common
row's yaw terms, and places the common row's longitudinal poles (``HOLD_POLES``, s^-1, on
position, pitch, speed, pitch rate and the integral, ``control.acker`` on the discrete model):
fast balance and speed modes, so a pitch impulse settles within 0.4 s, and a slow position
return (0.6 s^-1), so coming back to the mark needs a lean too small to count. Those gains need
a speed without lag: the cascade's 10 Hz low-pass put a pole at z = -0.87 (the Nyquist
frequency) into the loop, and every fast design chattered at +-1. The speed comes from
``SPEED_OBSERVER`` instead: a steady-state Kalman filter of (position, speed) driven by the
model's acceleration (measured pitch, pitch rate, turn rate and the applied duties) and
corrected by the rolled position, with process noise ``SPEED_OBSERVER["acceleration_var"]``
and the encoder's quantisation (one count, uniform) as measurement noise. A shove that keeps
the common duty saturated ``RECOVERY["after_periods"]`` periods hands over to the recovery
law until the robot is calm, then the hold gains blend back (``lqr.py``, :class:`Recovery`).

Drive gains: the LQR without the position and its integral (``drive_state_max``), the
common row's (pitch, speed, pitch rate) poles then placed at ``DRIVE_POLES``; the controller
uses them while ``v_ref`` is not 0 (see ``lqr.py``).

Feed-forward: the steady duties and lean that hold a constant speed or turn rate, solved from
the continuous model's fast rows with zero accelerations.

Regenerate the shipped file after changing the model or weights (a test compares the two):
``python -m balancebot.controller.control.lqr_design`` (``--check`` only compares).
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import control
import numpy as np

from balancebot.controller.control.lqr import (
    LQR_GAINS_FILE,
    STATE,
    LqrProfile,
    Recovery,
    SpeedObserver,
)
from balancebot.controller.sim.linear import PITCH, PITCH_RATE, YAW, YAW_RATE, V, X
from balancebot.controller.sim.linear import linearize_analytic as linearize
from balancebot.model.params import RobotParams, default_robot

MODEL_STATES = (X, PITCH, V, PITCH_RATE, YAW, YAW_RATE)
"""The simulator's state indices of ``STATE``'s first six, in order."""

WEIGHTS: dict[str, dict[str, float]] = {
    "state_max": {
        "position": 0.05,
        "pitch": 0.05,
        "speed": 0.5,
        "pitch_rate": 1.0,
        "heading": 0.1,
        "turn_rate": 1.0,
        "position_integral": 0.5,
    },
    "input_max": {"common": 0.1, "differential": 0.1},
    "drive_state_max": {
        "pitch": 0.2,
        "speed": 0.05,
        "pitch_rate": 1.0,
        "heading": 0.1,
        "turn_rate": 1.0,
    },
}
"""Bryson's rule: Q = diag(1 / state_max^2), R = diag(1 / input_max^2)."""

HOLD_POLES: tuple[float, ...] = (-58.0, -30.0, -20.0, -0.6, -0.1)
"""s^-1: the hold law's longitudinal closed-loop poles (back-EMF, balance, speed, position,
integral), mapped to z = exp(s T)."""
DRIVE_POLES: tuple[float, ...] = (-58.0, -15.0, -8.0)
"""s^-1: the drive law's (pitch, speed, pitch rate) closed-loop poles."""
SPEED_OBSERVER = {"acceleration_var": 0.01}
"""(m/s^2)^2 per period: the speed observer's process noise (its poles near -32 +- 23j s^-1)."""
RECOVERY = {
    "after_periods": 7,
    "calm_pitch_rad": 0.05,
    "calm_rate_rad_s": 0.5,
    "calm_speed_mps": 0.1,
    "blend_periods": 30,
}
"""When the recovery law takes over and hands back (see ``lqr.Recovery``)."""
HOLD_STATES = (0, 1, 2, 3, 6)
"""The indices in ``STATE`` of the longitudinal states (all but heading and turn rate)."""

RATE_HZ = 100.0
LIMITS = {
    "integral_limit": 0.05,
    "position_leash_m": 0.3,
    "heading_leash_rad": 0.5,
    "speed_filter_hz": 10.0,
}
"""Anti-windup bounds and the speed filter (see ``lqr.py``), not part of the optimisation."""


def reduced_model(robot: RobotParams) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) over ``MODEL_STATES`` with inputs (common duty, differential duty)."""
    a, b = linearize(robot)
    idx = list(MODEL_STATES)
    to_sides = np.array([[1.0, -1.0], [1.0, 1.0]])  # (d_l, d_r) from (common, differential)
    volts = robot.sim.battery_voltage
    return a[np.ix_(idx, idx)], b[idx, :] @ to_sides * volts


def feedforward(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
    """Steady duties per (v_ref, omega_ref) and the steady lean per m/s.

    Rows speed, pitch rate and turn rate of A s + B u = 0 with s = (., lean, v, 0, ., omega):
    three equations for (u_common, u_diff, lean), once for v = 1 and once for omega = 1.
    """
    rows = [2, 3, 5]
    unknowns = np.column_stack([b[rows, 0], b[rows, 1], a[rows, 1]])
    out = np.zeros((3, 2))
    for col, state in ((0, 2), (1, 5)):
        out[:, col] = np.linalg.solve(unknowns, -a[rows, state])
    return out[:2, :], float(out[2, 0])


def _rows(m: np.ndarray) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(x) for x in row) for row in np.asarray(m))


def placed(a: np.ndarray, b: np.ndarray, poles, dt: float) -> np.ndarray:
    """The single-input gain row placing ``poles`` (s^-1) of the discrete (a, b)."""
    return np.asarray(control.acker(a, b, np.exp(np.asarray(poles) * dt))).ravel()


def speed_observer(a: np.ndarray, b: np.ndarray, robot: RobotParams, dt: float) -> SpeedObserver:
    """The steady-state Kalman filter of (position, speed) (module docstring)."""
    phi_c = np.array([[0.0, 1.0], [0.0, a[2, 2]]])
    gamma_c = np.zeros((2, 5))
    gamma_c[1, :3] = a[2, [1, 3, 5]]  # pitch, pitch rate, turn rate
    gamma_c[1, 3:] = b[2, :]  # common, differential duty
    d = control.c2d(control.ss(phi_c, gamma_c, np.eye(2), np.zeros((2, 5))), dt, "zoh")
    phi, gamma = np.asarray(d.A), np.asarray(d.B)
    count = math.pi * robot.body.wheel_radius * 2.0 / robot.encoder.counts_per_wheel_rev
    r = count**2 / 12.0
    c = np.array([[1.0, 0.0]])
    g = np.array([[0.5 * dt * dt], [dt]])
    prior, _, _ = control.dare(phi.T, c.T, g @ g.T * SPEED_OBSERVER["acceleration_var"], r)
    prior = np.asarray(prior)
    gain = (prior @ c.T / (c @ prior @ c.T + r)).ravel()
    return SpeedObserver(_rows(phi), _rows(gamma), (float(gain[0]), float(gain[1])))  # type: ignore[arg-type]


def design(robot: RobotParams | None = None, weights: dict | None = None) -> LqrProfile:
    """The LQR gain profile for ``robot`` (default: the nominal one) at ``RATE_HZ`` with
    ``weights`` (default ``WEIGHTS``)."""
    robot = robot if robot is not None else default_robot()
    weights = weights if weights is not None else WEIGHTS
    a, b = reduced_model(robot)
    dt = 1.0 / RATE_HZ
    n = a.shape[0]
    discrete = control.c2d(control.ss(a, b, np.eye(n), np.zeros((n, 2))), dt, "zoh")
    ad, bd = np.asarray(discrete.A), np.asarray(discrete.B)
    aug_a = np.zeros((n + 1, n + 1))
    aug_a[:n, :n] = ad
    aug_a[n, 0], aug_a[n, n] = dt, 1.0
    aug_b = np.vstack([bd, np.zeros((1, 2))])
    q = np.diag([1.0 / weights["state_max"][name] ** 2 for name in STATE])
    r = np.diag([1.0 / weights["input_max"][name] ** 2 for name in ("common", "differential")])
    gain, _, _ = control.dlqr(aug_a, aug_b, q, r)
    gain = np.asarray(gain)
    hold = gain.copy()
    lon = list(HOLD_STATES)
    hold[0, lon] = placed(aug_a[np.ix_(lon, lon)], aug_b[lon, :1], HOLD_POLES, dt)
    drive = [1, 2, 3, 4, 5]  # no position, no integral: pitch, speed, pitch rate, yaw, yaw rate
    q_drive = np.diag([1.0 / weights["drive_state_max"][STATE[i]] ** 2 for i in drive])
    k_drive, _, _ = control.dlqr(ad[np.ix_(drive, drive)], bd[drive, :], q_drive, r)
    drive_gain = np.zeros((2, len(STATE)))
    drive_gain[:, drive] = np.asarray(k_drive)
    along = [1, 2, 3]  # pitch, speed, pitch rate
    drive_gain[0, along] = placed(ad[np.ix_(along, along)], bd[along, :1], DRIVE_POLES, dt)
    ff, lean = feedforward(a, b)
    return LqrProfile(
        name="lqr-default",
        description="Placed hold and drive poles beside a discrete LQR (python-control) on the "
        "simulator's linearisation of default_robot(), with a speed observer and push "
        "recovery; see controller/control/lqr_design.py.",
        gain=_rows(hold),  # type: ignore[arg-type]
        feedforward=_rows(ff),  # type: ignore[arg-type]
        drive_gain=_rows(drive_gain),  # type: ignore[arg-type]
        lean_per_speed=lean,
        rate_hz=RATE_HZ,
        weights={
            **weights,
            "hold_poles": list(HOLD_POLES),
            "drive_poles": list(DRIVE_POLES),
            "speed_observer": dict(SPEED_OBSERVER),
        },
        speed_observer=speed_observer(a, b, robot, dt),
        recovery=Recovery(_rows(gain), **RECOVERY),  # type: ignore[arg-type]
        **LIMITS,
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare, do not write")
    args = parser.parse_args(argv)
    text = json.dumps(design().to_json(), indent=2) + "\n"
    if args.check:
        same = LQR_GAINS_FILE.read_text() == text
        print(f"{LQR_GAINS_FILE}: {'up to date' if same else 'STALE'}")
        return 0 if same else 1
    LQR_GAINS_FILE.write_text(text)
    print(f"wrote {LQR_GAINS_FILE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
