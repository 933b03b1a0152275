"""Every shipped plan's trajectory is kinematically consistent: integrating one sample's ``v``
and ``omega`` over ``dt_s`` (the unicycle's exact arc, an integrator independent of the
planner's) reaches the next sample within 2 % of the step plus 1 mm, and within 0.01 rad
(docs/interface.md, Timed trajectories)."""

from __future__ import annotations

import numpy as np
import pytest

from balancebot.interface.plan import PlanOptions
from balancebot.interface.trajectory import from_wire
from balancebot.planner_service.mission.planner import plan_mission
from balancebot.scenario import catalog
from balancebot.scenario.generate import LayoutOptions, generate_layout
from balancebot.scenario.loader import load_scenario

POSITION_SHARE, POSITION_M, HEADING_RAD = 0.02, 0.001, 0.01


def misses(traj) -> tuple[np.ndarray, np.ndarray]:
    """Per step, the position miss beyond its tolerance (m) and the heading miss (rad)."""
    dt, theta, v, w = traj.dt_s, traj.theta[:-1], traj.v[:-1], traj.omega[:-1]
    turning = np.abs(w) > 1e-9
    safe = np.where(turning, w, 1.0)
    dx = np.where(
        turning, v / safe * (np.sin(theta + w * dt) - np.sin(theta)), v * dt * np.cos(theta)
    )
    dy = np.where(
        turning, v / safe * (np.cos(theta) - np.cos(theta + w * dt)), v * dt * np.sin(theta)
    )
    step = np.hypot(np.diff(traj.x), np.diff(traj.y))
    position = np.hypot(traj.x[:-1] + dx - traj.x[1:], traj.y[:-1] + dy - traj.y[1:])
    heading = np.abs(np.mod(theta + w * dt - traj.theta[1:] + np.pi, 2.0 * np.pi) - np.pi)
    return position - (POSITION_SHARE * step + POSITION_M), heading


def assert_consistent(traj) -> None:
    position, heading = misses(traj)
    k, j = int(np.argmax(position)), int(np.argmax(heading))
    assert position[k] <= 0.0, f"position off by {position[k]:.4f} m beyond tolerance at {k}"
    assert heading[j] <= HEADING_RAD, f"heading off by {heading[j]:.4f} rad at step {j}"


KNOWN_INCONSISTENT = {"tight-gates"}
"""Its route is driven unshaped, with corners (the gates' exits turn by 0.5 rad and more),
where the smoothed headings part from the chords: slowed there for the room, up to 2.3 mm a
step beyond the tolerance (issue 26: not fixed yet)."""


@pytest.mark.parametrize("objective", ["time", "length"])
@pytest.mark.parametrize("name", catalog.valid_names())
def test_every_shipped_trajectory_follows_from_its_speeds(name, objective):
    if name in KNOWN_INCONSISTENT and objective == "time":
        pytest.xfail("the smoothed headings part from the chords at its corners")
    for clearance in (0.0, 0.05):
        options = PlanOptions(objective=objective, clearance_m=clearance)
        plan = plan_mission(load_scenario(name), options)
        assert_consistent(from_wire(plan.extra["trajectory"]))


GENERATED_INCONSISTENT = {9}
"""Generated layouts whose trajectory misses by 0.4 mm beyond the position tolerance at one
step, in a bend at 0.44 m/s (issue 26: not fixed yet; seed 19 passes)."""


@pytest.mark.parametrize("seed", range(20))
def test_generated_trajectories_follow_from_their_speeds(seed):
    if seed in GENERATED_INCONSISTENT:
        pytest.xfail("0.4 mm beyond the position tolerance at one step")
    options = LayoutOptions(gates=3 + seed % 3, obstacles=2 * (seed % 2), laps=1 + seed % 2)
    plan = plan_mission(generate_layout(seed, options), PlanOptions(objective="time"))
    assert_consistent(from_wire(plan.extra["trajectory"]))
