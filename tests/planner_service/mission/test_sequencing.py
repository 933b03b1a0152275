"""Gate sequencing: the legs of a mission, their labels, end points and closed gates."""

from __future__ import annotations

import itertools
import math

from hypothesis import given, settings
from hypothesis import strategies as st

from balancebot.planner_service.mission.sequencing import mission_legs
from balancebot.scenario.loader import load_scenario
from balancebot.scenario.model import Arena, GateSpec, Pose, RobotSpec, Scenario


def _normal(spec: GateSpec) -> tuple[float, float]:
    (lx, ly), (rx, ry) = spec.left, spec.right
    vx, vy = ly - ry, rx - lx
    n = math.hypot(vx, vy)
    return vx / n, vy / n


def test_one_lap_of_four_gates_in_order() -> None:
    scenario = load_scenario("seed-gates-x10")
    legs = mission_legs(scenario)
    assert [(leg.start_label, leg.goal_label) for leg in legs] == [
        ("start", "g1.enter"),
        ("g1.enter", "g1.exit"),
        ("g1.exit", "g2.enter"),
        ("g2.enter", "g2.exit"),
        ("g2.exit", "g3.enter"),
        ("g3.enter", "g3.exit"),
        ("g3.exit", "g4.enter"),
        ("g4.enter", "g4.exit"),
        ("g4.exit", "goal"),
    ]
    closed = [sorted(leg.closed_gates) for leg in legs]
    every = ["g1", "g2", "g3", "g4"]
    # A gate is open for its own pass alone: crossing a passed gate back is a wrong-way pass.
    assert closed == [
        every,
        ["g2", "g3", "g4"],
        every,
        ["g1", "g3", "g4"],
        every,
        ["g1", "g2", "g4"],
        every,
        ["g1", "g2", "g3"],
        every,
    ]
    assert [leg.gate_pass for leg in legs] == [False, True] * 4 + [False]
    assert [leg.goal_kind for leg in legs] == ["enter", "exit"] * 4 + ["goal"]
    assert legs[0].start == scenario.start.xy and legs[-1].goal == scenario.goal.xy


def test_gate_pass_runs_along_the_normal_through_the_centre() -> None:
    scenario = load_scenario("seed-gates-x10")
    for leg in mission_legs(scenario):
        if not leg.gate_pass:
            continue
        spec = next(g for g in scenario.gates if g.name == leg.goal_gate)
        n = _normal(spec)
        d = (leg.goal[0] - leg.start[0], leg.goal[1] - leg.start[1])
        length = math.hypot(*d)
        assert math.isclose(d[0] * n[0] + d[1] * n[1], length, rel_tol=1e-12)
        mid = ((leg.start[0] + leg.goal[0]) / 2, (leg.start[1] + leg.goal[1]) / 2)
        centre = ((spec.left[0] + spec.right[0]) / 2, (spec.left[1] + spec.right[1]) / 2)
        assert math.dist(mid, centre) < 1e-12
        # The footprint at either end is clear of the posts and the gate line.
        assert length / 2 > scenario.robot.radius + spec.post_radius


def test_every_lap_starts_with_every_gate_closed_again() -> None:
    scenario = load_scenario("task4-gates-3laps")
    legs = mission_legs(scenario)
    assert len(legs) == 3 * 8 + 1
    everything = frozenset(g.name for g in scenario.gates)
    firsts = [leg for leg in legs if leg.goal_label == "g1.enter"]
    assert [leg.lap for leg in firsts] == [1, 2, 3]
    assert all(leg.closed_gates == everything for leg in firsts)
    assert [leg.start_label for leg in firsts] == ["start", "g4.exit", "g4.exit"]
    assert legs[-1].closed_gates == everything
    # Laps 2 and 3 repeat lap 2's legs exactly.
    lap2 = [(leg.start, leg.goal, leg.closed_gates) for leg in legs if leg.lap == 2]
    lap3 = [(leg.start, leg.goal, leg.closed_gates) for leg in legs[:-1] if leg.lap == 3]
    assert lap2 == lap3


def test_waypoints_come_before_the_gates_in_every_lap() -> None:
    scenario = Scenario(
        name="mixed",
        arena=Arena(-3, 3, -3, 3),
        robot=RobotSpec(0.2),
        start=Pose(0, 0),
        goal=Pose(1, 1),
        waypoints=((1.0, 0.0), (1.0, 2.0)),
        laps=2,
        gates=(GateSpec("a", (2.0, 0.5), (2.0, -0.5)),),
    )
    labels = [leg.goal_label for leg in mission_legs(scenario)]
    assert labels == ["w1", "w2", "a.enter", "a.exit"] * 2 + ["goal"]
    kinds = [leg.goal_kind for leg in mission_legs(scenario)]
    assert kinds == ["turn", "turn", "enter", "exit"] * 2 + ["goal"]
    fields = [leg.goal_field for leg in mission_legs(scenario)][:4]
    assert fields == ["waypoints[0]", "waypoints[1]", "gates[0].enter", "gates[0].exit"]


def test_no_gates_no_waypoints_is_one_leg() -> None:
    scenario = load_scenario("task2-line")
    legs = mission_legs(scenario)
    assert len(legs) == 1
    assert legs[0].start == (0.0, 0.0) and legs[0].goal == (11.0, 0.0)
    assert legs[0].closed_gates == frozenset() and legs[0].goal_kind == "goal"


_coord = st.floats(-5, 5, allow_nan=False)


@st.composite
def _scenarios(draw) -> Scenario:
    n_gates = draw(st.integers(0, 4))
    gates = []
    for i in range(n_gates):
        x, y = draw(_coord), draw(_coord)
        angle = draw(st.floats(0, 2 * math.pi))
        gates.append(
            GateSpec(f"q{i}", (x, y), (x + 0.6 * math.cos(angle), y + 0.6 * math.sin(angle)))
        )
    waypoints = tuple((draw(_coord), draw(_coord)) for _ in range(draw(st.integers(0, 3))))
    return Scenario(
        name="random",
        arena=Arena(-6, 6, -6, 6),
        robot=RobotSpec(0.2),
        start=Pose(draw(_coord), draw(_coord)),
        goal=Pose(draw(_coord), draw(_coord)),
        gates=tuple(gates),
        waypoints=waypoints,
        laps=draw(st.integers(1, 3)),
    )


@settings(max_examples=60, deadline=None)
@given(_scenarios())
def test_legs_chain_and_gates_close_as_the_rule_says(scenario: Scenario) -> None:
    legs = mission_legs(scenario)
    names = [g.name for g in scenario.gates]
    assert len(legs) == scenario.laps * (len(scenario.waypoints) + 2 * len(names)) + 1
    assert legs[0].start == scenario.start.xy and legs[-1].goal == scenario.goal.xy
    for a, b in itertools.pairwise(legs):
        assert a.goal == b.start and a.goal_label == b.start_label
    assert [leg.index for leg in legs] == list(range(len(legs)))
    for lap in range(1, scenario.laps + 1):
        in_lap = [leg for leg in legs[:-1] if leg.lap == lap]
        passed: list[str] = []
        for leg in in_lap:
            if leg.gate_pass:
                passed.append(leg.goal_gate)
            # Closed: every gate but the one this leg passes.
            own = {leg.goal_gate} if leg.gate_pass else set()
            assert leg.closed_gates == frozenset(names) - own
        assert passed == names
