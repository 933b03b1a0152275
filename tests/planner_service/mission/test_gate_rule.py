"""No plan crosses a gate against its direction between its posts (docs/interface.md, Gate
scoring): not the route, not its shaped path, not its trajectory, whatever the planner or the
objective. The trajectories are checked by an independent segment-intersection test here."""

from __future__ import annotations

import numpy as np
import pytest

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface.plan import PlanOptions
from balancebot.interface.trajectory import from_rows, from_wire
from balancebot.model.limits import default_limits
from balancebot.planner_service.mission.planner import plan_mission
from balancebot.planner_service.mission.timed import check_gate_rule
from balancebot.scenario import catalog
from balancebot.scenario.loader import load_scenario


def backward_crossings(scenario, xy: np.ndarray) -> list[str]:
    """Gates whose segment (post centre to post centre) a step of ``xy`` crosses while moving
    against the gate's normal ``rot90(left - right)``, by orientation signs."""
    found = []
    p, q = xy[:-1], xy[1:]
    for gate in scenario.gates:
        left, right = np.asarray(gate.left), np.asarray(gate.right)
        normal = np.array([left[1] - right[1], right[0] - left[0]])

        def orient(a, b, c):
            return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (
                c[..., 0] - a[..., 0]
            )

        proper = (orient(p, q, left) * orient(p, q, right) < 0.0) & (
            orient(left, right, p) * orient(left, right, q) < 0.0
        )
        backward = (q - p) @ normal < 0.0
        found += [gate.name] * int(np.count_nonzero(proper & backward))
    return found


def trajectory_xy(plan) -> np.ndarray:
    traj = from_wire(plan.extra["trajectory"])
    return np.column_stack([traj.x, traj.y])


CASES = [
    (name, planner, objective, clearance)
    for name in catalog.valid_names()
    for planner in ("astar", "exact")
    for objective in ("time", "length")
    for clearance in (0.0, 0.05)
    if load_scenario(name).gates
]


@pytest.mark.parametrize(("name", "planner", "objective", "clearance"), CASES)
def test_no_plan_of_a_shipped_scenario_crosses_a_gate_the_wrong_way(
    name, planner, objective, clearance
):
    scenario = load_scenario(name)
    options = PlanOptions(planner=planner, objective=objective, clearance_m=clearance)
    plan = plan_mission(scenario, options)
    assert backward_crossings(scenario, trajectory_xy(plan)) == []
    waypoints = np.array([(w.x, w.y) for w in plan.waypoints])
    assert backward_crossings(scenario, waypoints) == []


def test_task4s_plan_sweeps_round_g2_instead_of_coming_back_through_it():
    # It used to cross g2 northward, then back southward between its posts, every lap.
    scenario = load_scenario("task4-gates-3laps")
    for planner in ("astar", "rrtconnect"):
        plan = plan_mission(scenario, PlanOptions(planner=planner, objective="time", seed=1))
        assert backward_crossings(scenario, trajectory_xy(plan)) == [], planner


def test_a_trajectory_with_a_wrong_way_pass_is_never_returned():
    scenario = load_scenario("task4-gates-3laps")
    g2 = scenario.gates[1]
    middle = (np.asarray(g2.left) + np.asarray(g2.right)) / 2.0
    # Straight through g2 southward (its normal points north), at 0.5 m/s.
    y = np.linspace(middle[1] + 0.3, middle[1] - 0.3, 61)
    rows = np.column_stack(
        [
            0.02 * np.arange(61),
            np.full(61, middle[0]),
            y,
            np.full(61, -np.pi / 2),
            0.5 + 0 * y,
            0 * y,
        ]
    )
    traj = from_rows(rows, 0.02, default_limits())
    with pytest.raises(BalanceBotError) as err:
        check_gate_rule(scenario, traj)
    assert err.value.code == ErrorCode.INTERNAL and "g2" in str(err.value)
