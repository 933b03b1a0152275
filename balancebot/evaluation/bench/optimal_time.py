"""An independent minimum-time reference for a gate mission (laptop only: CasADi + IPOPT).

The unicycle ``x, y, θ, v, ω`` with the controls ``dv/dt`` and ``dω/dt`` held over each
interval, integrated by one RK4 step per interval (multiple shooting). The mission is cut into
phases at its gate crossings, each phase with its own free duration and a fixed number of
intervals; at each phase boundary the robot is on the gate's line, inside its clear width
(shrunk by the footprint), heading within 60° of the gate's normal. The same limits as the
planner's timing (each rim's speed, forward and braking acceleration, lateral acceleration, yaw
rate and yaw acceleration) hold at every node; posts and circle obstacles are distance
constraints (with :data:`CHORD_M` for the chords between nodes), the walls bounds, and every
gate not being crossed at the boundary is kept out of: its bar (post centre to post centre) a
footprint's radius away from every node of the phases that do not end or begin at it, so the
optimum never crosses a gate back. Rest at the start (the scenario's heading) and at the goal.

The solve is warm-started from a trajectory (our own time plan) and checked by re-integrating
its controls at 0.5 ms: a solution IPOPT does not call optimal, or whose re-integration comes
nearer an obstacle than the footprint, gives None. Polygon obstacles are not modelled (None).
Runtime is bounded by IPOPT's ``max_cpu_time`` (:data:`MAX_CPU_S`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from balancebot.geometry.gates import make_gate
from balancebot.model.limits import DriveLimits
from balancebot.scenario.model import CircleObstacle, Scenario

STEP_S = 0.04
"""Interval of the warm start per shooting node, s (each phase gets its share)."""
CHORD_M = 0.003
"""Extra clearance at the nodes for the chords between them, m."""
MAX_CPU_S = 60.0
"""IPOPT's time bound for one solve, s."""
CHECK_DT_S = 0.0005
"""Re-integration step of the check, s."""


@dataclass(frozen=True)
class OptimalResult:
    """The reference: ``duration_s`` (None when there is none) and IPOPT's ``status``."""

    duration_s: float | None
    status: str
    solve_s: float


def _crossing_indices(scenario: Scenario, rows: np.ndarray) -> list[tuple[int, int]]:
    """``(sample, gate index)`` of each forward crossing of the warm start, in order."""
    gates = [make_gate(g, scenario.robot.radius) for g in scenario.gates]
    order = list(range(len(gates))) * scenario.laps
    found, k, xy = [], 0, rows[:, 1:3]
    for g_index in order:
        gate = gates[g_index]
        s = (xy - gate.right) @ np.asarray(gate.normal)
        hits = np.flatnonzero((s[k:-1] < 0.0) & (s[k + 1 :] >= 0.0)) + k
        if len(hits) == 0:
            raise ValueError(f"the warm start does not cross gate {gate.name}")
        k = int(hits[0]) + 1
        found.append((k, g_index))
    return found


def solve(scenario: Scenario, rows: np.ndarray, limits: DriveLimits) -> OptimalResult:
    """The minimum-time reference of ``scenario`` warm-started from ``rows`` (t, x, y, θ, v, ω)."""
    import time

    import casadi as ca

    if any(not isinstance(o, CircleObstacle) for o in scenario.obstacles):
        return OptimalResult(None, "polygon obstacles are not modelled", 0.0)
    began = time.perf_counter()
    rows = np.asarray(rows, dtype=float)
    cuts = [0, *[k for k, _ in _crossing_indices(scenario, rows)], len(rows) - 1]
    gate_at = [None, *[g for _, g in _crossing_indices(scenario, rows)], None]
    gates = [make_gate(g, scenario.robot.radius) for g in scenario.gates]
    r = scenario.robot.radius
    opti = ca.Opti()
    states, controls, durations, counts = [], [], [], []
    for p in range(len(cuts) - 1):
        span = rows[cuts[p + 1], 0] - rows[cuts[p], 0]
        n = max(4, math.ceil(span / STEP_S))
        counts.append(n)
        states.append(opti.variable(5, n + 1))
        controls.append(opti.variable(2, n))
        durations.append(opti.variable())
    half = 0.5 * limits.wheel_base_m
    posts = [(*pt, g.post_radius) for g in scenario.gates for pt in (g.left, g.right)]
    circles = posts + [(*o.center, o.radius) for o in scenario.obstacles]

    def f(x, u):
        return ca.vertcat(x[3] * ca.cos(x[2]), x[3] * ca.sin(x[2]), x[4], u[0], u[1])

    a = scenario.arena
    for p, (xs, us, dur, n) in enumerate(zip(states, controls, durations, counts, strict=True)):
        h = dur / n
        opti.subject_to(dur >= 0.05)
        for k in range(n):
            x, u = xs[:, k], us[:, k]
            k1 = f(x, u)
            k2 = f(x + h / 2 * k1, u)
            k3 = f(x + h / 2 * k2, u)
            k4 = f(x + h * k3, u)
            opti.subject_to(xs[:, k + 1] == x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
        v, w = xs[3, :], xs[4, :]
        opti.subject_to(opti.bounded(-limits.wheel_speed_mps, v + half * w, limits.wheel_speed_mps))
        opti.subject_to(opti.bounded(-limits.wheel_speed_mps, v - half * w, limits.wheel_speed_mps))
        opti.subject_to(opti.bounded(-limits.lateral_accel_mps2, v * w, limits.lateral_accel_mps2))
        opti.subject_to(opti.bounded(-limits.yaw_rate_rps, w, limits.yaw_rate_rps))
        opti.subject_to(opti.bounded(-limits.decel_mps2, us[0, :], limits.accel_mps2))
        opti.subject_to(opti.bounded(-limits.yaw_accel_rps2, us[1, :], limits.yaw_accel_rps2))
        opti.subject_to(opti.bounded(a.xmin + r, xs[0, :], a.xmax - r))
        opti.subject_to(opti.bounded(a.ymin + r, xs[1, :], a.ymax - r))
        for cx, cy, cr in circles:
            d2 = (xs[0, :] - cx) ** 2 + (xs[1, :] - cy) ** 2
            opti.subject_to(d2 >= (cr + r + CHORD_M) ** 2)
        own = {gate_at[p], gate_at[p + 1]}
        for g_index, gate in enumerate(gates):
            if g_index in own:
                continue
            (rx, ry), (lx, ly) = gate.right, gate.left
            ex, ey = lx - rx, ly - ry
            t = ((xs[0, :] - rx) * ex + (xs[1, :] - ry) * ey) / (ex * ex + ey * ey)
            t = ca.fmin(ca.fmax(t, 0.0), 1.0)
            d2 = (xs[0, :] - rx - t * ex) ** 2 + (xs[1, :] - ry - t * ey) ** 2
            opti.subject_to(d2 >= (r + CHORD_M) ** 2)
        if p + 1 < len(states):
            opti.subject_to(states[p + 1][:, 0] == xs[:, n])
            gate = gates[gate_at[p + 1]]
            nx, ny = gate.normal
            (rx, ry), (lx, ly) = gate.right, gate.left
            end = xs[:, n]
            opti.subject_to((end[0] - rx) * nx + (end[1] - ry) * ny == 0.0)
            along = ((end[0] - rx) * (lx - rx) + (end[1] - ry) * (ly - ry)) / gate.width**2
            inset = (gate.post_radius + r) / gate.width
            opti.subject_to(opti.bounded(inset, along, 1.0 - inset))
            opti.subject_to(ca.cos(end[2]) * nx + ca.sin(end[2]) * ny >= 0.5)
    start, goal = scenario.start, scenario.goal
    opti.subject_to(states[0][:, 0] == ca.DM([start.x, start.y, start.theta, 0.0, 0.0]))
    last = states[-1][:, -1]
    opti.subject_to(last[0] == goal.x)
    opti.subject_to(last[1] == goal.y)
    opti.subject_to(last[3] == 0.0)
    opti.subject_to(last[4] == 0.0)
    opti.minimize(sum(durations))
    # Warm start: the trajectory resampled per phase.
    theta = np.unwrap(rows[:, 3])
    for p, (xs, us, dur, n) in enumerate(zip(states, controls, durations, counts, strict=True)):
        t0, t1 = rows[cuts[p], 0], rows[cuts[p + 1], 0]
        ts = np.linspace(t0, t1, n + 1)
        guess = np.vstack(
            [
                np.interp(ts, rows[:, 0], col)
                for col in (rows[:, 1], rows[:, 2], theta, rows[:, 4], rows[:, 5])
            ]
        )
        opti.set_initial(xs, guess)
        opti.set_initial(us, np.vstack([np.diff(guess[3]), np.diff(guess[4])]) / ((t1 - t0) / n))
        opti.set_initial(dur, t1 - t0)
    options = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"}
    options.update({"ipopt.max_cpu_time": MAX_CPU_S, "ipopt.max_iter": 3000})
    opti.solver("ipopt", options)
    try:
        sol = opti.solve()
    except RuntimeError:
        status = opti.stats().get("return_status", "failed")
        return OptimalResult(None, str(status), time.perf_counter() - began)
    status = str(sol.stats().get("return_status", ""))
    total = float(sum(sol.value(d) for d in durations))
    phases = [
        (sol.value(xs), sol.value(us), float(sol.value(d)))
        for xs, us, d in zip(states, controls, durations, strict=True)
    ]
    if not _reintegrated_clear(phases, circles, r):
        return OptimalResult(
            None, "re-integration touched an obstacle", time.perf_counter() - began
        )
    return OptimalResult(total, status, time.perf_counter() - began)


def _reintegrated_clear(phases, circles, r: float) -> bool:
    """Re-integrate each phase's controls at :data:`CHECK_DT_S` (RK4) from its first node: the
    footprint keeps off every post and circle (1 mm of integration slack)."""
    centres = np.array([(cx, cy) for cx, cy, _ in circles]).reshape(-1, 2)
    radii = np.array([cr for _, _, cr in circles])

    def rate(x, u):
        return np.array([x[3] * math.cos(x[2]), x[3] * math.sin(x[2]), x[4], u[0], u[1]])

    for xs, us, dur in phases:
        n = us.shape[1]
        x = np.array(xs[:, 0], dtype=float)
        steps = max(1, math.ceil(dur / n / CHECK_DT_S))
        h = dur / n / steps
        for k in range(n):
            u = us[:, k]
            for _ in range(steps):
                k1 = rate(x, u)
                k2 = rate(x + h / 2 * k1, u)
                k3 = rate(x + h / 2 * k2, u)
                k4 = rate(x + h * k3, u)
                x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
                if len(radii) and np.min(np.hypot(*(centres - x[:2]).T) - radii) < r - 0.001:
                    return False
    return True
