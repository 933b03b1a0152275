"""Consistency and limits of a trajectory: what any producer of one must satisfy
(docs/interface.md, "Timed trajectories")."""

from __future__ import annotations

import numpy as np

from balancebot.interface.trajectory import Trajectory, wrap


def _worst(name: str, excess: np.ndarray, values: np.ndarray, unit: str, bound: float) -> str:
    k = int(np.argmax(excess))
    count = int(np.count_nonzero(excess > 0.0))
    return f"{name} {values[k]:.4g} {unit} exceeds {bound:.4g} at sample {k} ({count} samples)"


def _kinematics(traj: Trajectory, tol: float) -> list[str]:
    """Positions and headings follow from v and omega, as far as samples can show it.

    Over a step the heading must change by between ``dt`` times the smaller and the larger
    of the two yaw rates (true of any yaw rate monotone in between), and the position by the
    midpoint rule's step, give or take what a speed or heading changing within the step can
    move it. Slack: ``tol`` plus ``a dt²/4`` for a kink at the limits' accelerations.
    """
    problems = []
    dt, th, lim = traj.dt_s, traj.theta, traj.limits
    slack_xy = tol + max(lim.accel_mps2, lim.decel_mps2) * dt * dt / 4.0
    slack_th = tol + lim.yaw_accel_rps2 * dt * dt / 4.0
    dth = wrap(np.diff(th))
    w0, w1 = traj.omega[:-1], traj.omega[1:]
    low = dt * np.minimum(w0, w1) - slack_th
    high = dt * np.maximum(w0, w1) + slack_th
    turn = np.maximum(low - dth, dth - high)
    if np.any(turn > 0.0):
        k = int(np.argmax(turn))
        problems.append(f"theta does not follow omega: {turn[k]:.3g} rad off at step {k}")
    v_mid = 0.5 * (traj.v[1:] + traj.v[:-1])
    mid = th[:-1] + 0.5 * dth
    step = np.column_stack([np.diff(traj.x), np.diff(traj.y)])
    rule = dt * v_mid[:, None] * np.column_stack([np.cos(mid), np.sin(mid)])
    miss = np.hypot(*(step - rule).T)
    allowed = slack_xy + 0.5 * dt * (np.abs(np.diff(traj.v)) + np.abs(v_mid * dth))
    if np.any(miss > allowed):
        k = int(np.argmax(miss - allowed))
        problems.append(f"position does not follow v and theta: {miss[k]:.3g} m at step {k}")
    return problems


def _limits(traj: Trajectory, tol: float) -> list[str]:
    lim, problems = traj.limits, []
    half = 0.5 * lim.wheel_base_m
    wheel = np.abs(traj.v) + half * np.abs(traj.omega)
    checks = [
        ("wheel speed", wheel, "m/s", lim.wheel_speed_mps, tol),
        ("yaw rate", np.abs(traj.omega), "rad/s", lim.yaw_rate_rps, tol),
    ]
    lateral = np.abs(traj.v * traj.omega)
    slack = tol * (1.0 + np.abs(traj.v) + np.abs(traj.omega))
    checks.append(("lateral acceleration", lateral, "m/s²", lim.lateral_accel_mps2, slack))
    if len(traj) > 1:
        dv = np.diff(traj.v) / traj.dt_s
        # Each speed may be off by tol (e.g. rounded on the wire), a difference by twice that.
        diff_slack = 2.0 * tol / traj.dt_s
        checks.append(("acceleration", dv, "m/s²", lim.accel_mps2, diff_slack))
        checks.append(("braking", -dv, "m/s²", lim.decel_mps2, diff_slack))
    for name, values, unit, bound, allowed in checks:
        excess = values - bound - allowed
        if np.any(excess > 0.0):
            problems.append(_worst(name, excess, values, unit, bound))
    return problems


def check(traj: Trajectory, tol: float = 1e-3, *, from_rest: bool = True) -> list[str]:
    """Every way ``traj`` is inconsistent or exceeds its limits; empty when it is sound.

    ``tol`` is the slack in SI units on each sample (m, rad, m/s, rad/s); speed differences get
    ``2 tol / dt_s``, the integration of speeds to poses what the midpoint rule misses at the
    limits' accelerations. Checked: ``t = k dt_s``; rest at both ends; positions and headings follow
    from ``v``, ``theta`` and ``omega``; each wheel's rim speed, the yaw rate, the lateral
    acceleration and ``dv/dt`` within the trajectory's limits. ``from_rest=False``: a replan's
    trajectory, which starts at the robot's speed (only the end must be at rest).
    """
    problems = []
    k = np.arange(len(traj))
    if np.max(np.abs(traj.t - k * traj.dt_s)) > 1e-9 * max(1.0, traj.duration_s):
        problems.append("t is not k * dt_s")
    for name, i in (("start", 0), ("end", -1))[0 if from_rest else 1 :]:
        if abs(traj.v[i]) > tol or abs(traj.omega[i]) > tol:
            problems.append(
                f"not at rest at the {name}: v {traj.v[i]:.4g}, omega {traj.omega[i]:.4g}"
            )
    return problems + _kinematics(traj, tol) + _limits(traj, tol)
