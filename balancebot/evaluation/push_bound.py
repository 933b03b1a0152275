"""How near its mark any controller could keep the robot after shoves: a linear programme.

On the LQR's design model (``lqr_design.reduced_model``: the simulator's linearisation at
upright rest, discretised at the control rate with a zero-order hold), with the forward
pushes given as (time from now, impulse at the centre of mass) and the robot at rest on its
mark before the first, :func:`least_excursion` finds the common duties in [-1, 1] (pitch
within ``max_pitch_rad``, the robot back at rest after ``horizon_s``) that minimise the
largest distance from the mark, by ``scipy.optimize.linprog``. It knows every push in advance,
which no controller does, so it is a lower bound on what the hold test (``pushes.run_hold``)
can score (on the linear model: no noise, no battery sag). The velocity jump of a push is the
simulator's (``dynamic_plant.push_velocity_change``).

Laptop only (scipy, python-control).
"""

from __future__ import annotations

import numpy as np

from balancebot.controller.sim.dynamic_plant import push_velocity_change
from balancebot.model.params import RobotParams, default_robot

_LONGITUDINAL = (0, 1, 2, 3)
"""Position, pitch, speed, pitch rate in the design model's states."""


def least_excursion(
    pushes: list[tuple[float, float]],
    robot: RobotParams | None = None,
    horizon_s: float = 2.0,
    max_pitch_rad: float = 0.6,
    rate_hz: float = 100.0,
) -> float:
    """The least largest distance from the mark, m, over ``horizon_s`` (see the module
    docstring); ``pushes``: (time s, forward impulse N s at the CoM), times within the
    horizon. Infinite when no duties in the bounds keep the pitch within ``max_pitch_rad``."""
    import control
    from scipy.optimize import linprog

    from balancebot.controller.control.lqr_design import reduced_model

    robot = robot if robot is not None else default_robot()
    dt = 1.0 / rate_hz
    a, b = reduced_model(robot)
    n = a.shape[0]
    discrete = control.c2d(control.ss(a, b, np.eye(n), np.zeros((n, 2))), dt, "zoh")
    idx = list(_LONGITUDINAL)
    ad = np.asarray(discrete.A)[np.ix_(idx, idx)]
    bd = np.asarray(discrete.B)[idx, 0]
    steps = round(horizon_s / dt)
    kicks = np.zeros((steps + 1, 4))
    height = robot.body.com_height
    for t, impulse in pushes:
        if not 0.0 <= t < horizon_s:
            raise ValueError(f"push time {t} s is outside the horizon [0, {horizon_s})")
        dv, dw = push_velocity_change(robot, impulse, height)
        kicks[round(t / dt), 2:] += (dv, dw)
    # State k = free[k] + forced[k] @ u, u the duties of periods 0 .. steps - 1.
    free = np.zeros((steps + 1, 4))
    forced = np.zeros((steps + 1, 4, steps))
    free[0] = kicks[0]
    for k in range(steps):
        free[k + 1] = ad @ free[k] + kicks[k + 1]
        forced[k + 1] = ad @ forced[k]
        forced[k + 1][:, k] += bd
    # Unknowns: the duties, then the largest distance d. Minimise d.
    cost = np.zeros(steps + 1)
    cost[-1] = 1.0
    rows, bounds_ub = [], []
    for k in range(1, steps + 1):
        for sign in (1.0, -1.0):
            rows.append(np.append(sign * forced[k, 0], -1.0))
            bounds_ub.append(-sign * free[k, 0])
            rows.append(np.append(sign * forced[k, 1], 0.0))
            bounds_ub.append(max_pitch_rad - sign * free[k, 1])
    at_rest = [np.append(forced[steps, s], 0.0) for s in (1, 2, 3)]
    result = linprog(
        cost,
        A_ub=np.array(rows),
        b_ub=np.array(bounds_ub),
        A_eq=np.array(at_rest),
        b_eq=-free[steps, 1:],
        bounds=[(-1.0, 1.0)] * steps + [(0.0, None)],
        method="highs",
    )
    return float(result.fun) if result.success else float("inf")
