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

Drive gains: the same, without the position and its integral (``drive_state_max``); the
controller uses them while ``v_ref`` is not 0 (see ``lqr.py``).

Feed-forward: the steady duties and lean that hold a constant speed or turn rate, solved from
the continuous model's fast rows with zero accelerations.

Regenerate the shipped file after changing the model or weights (a test compares the two):
``python -m balancebot.controller.control.lqr_design`` (``--check`` only compares).
"""

from __future__ import annotations

import argparse
import json
import sys

import control
import numpy as np

from balancebot.controller.control.lqr import LQR_GAINS_FILE, STATE, LqrProfile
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
    drive = [1, 2, 3, 4, 5]  # no position, no integral: pitch, speed, pitch rate, yaw, yaw rate
    q_drive = np.diag([1.0 / weights["drive_state_max"][STATE[i]] ** 2 for i in drive])
    k_drive, _, _ = control.dlqr(ad[np.ix_(drive, drive)], bd[drive, :], q_drive, r)
    drive_gain = np.zeros((2, len(STATE)))
    drive_gain[:, drive] = np.asarray(k_drive)
    ff, lean = feedforward(a, b)
    return LqrProfile(
        name="lqr-default",
        description="Discrete LQR (python-control dlqr) on the simulator's linearisation of "
        "default_robot(), Bryson weights; see controller/control/lqr_design.py.",
        gain=tuple(tuple(float(x) for x in row) for row in np.asarray(gain)),  # type: ignore[arg-type]
        feedforward=tuple(tuple(float(x) for x in row) for row in ff),  # type: ignore[arg-type]
        drive_gain=tuple(tuple(float(x) for x in row) for row in drive_gain),  # type: ignore[arg-type]
        lean_per_speed=lean,
        rate_hz=RATE_HZ,
        weights=weights,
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
