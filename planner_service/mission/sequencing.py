"""Gate sequencing (docs/interface.md, "Scenario files"): a scenario becomes the ordered legs of
its mission.

Each lap visits the waypoints in order, then passes every gate in order: a leg to the gate's
enter point, the straight pass from enter to exit, and on to the next. At the start of a lap every
gate is closed; a gate opens for its own pass and stays open for the rest of that lap. After the
last lap a final leg leads to the goal, with the last lap's gates still open.

Pure functions of the scenario: no planning, no state.
"""

from __future__ import annotations

from dataclasses import dataclass

from balancebot.geometry.gates import make_gate
from balancebot.scenario.model import Point, Scenario


@dataclass(frozen=True)
class LegSpec:
    """One leg of the mission, before planning.

    index: position in the mission, from 0.
    lap: the lap the leg belongs to, from 1 (the final leg to the goal belongs to the last lap).
    start_label, goal_label: names such as ``start``, ``w1``, ``g1.enter``, ``g1.exit``, ``goal``.
    start, goal: the leg's end points in metres (world frame).
    closed_gates: names of the gates that are obstacles during this leg.
    goal_kind: waypoint kind of the leg's end point: ``turn`` (a scenario waypoint), ``enter``,
        ``exit`` or ``goal``.
    goal_gate: the gate's name when the leg ends at its enter or exit point, else None.
    goal_field: the scenario field that defines the end point, for error messages
        (``waypoints[0]``, ``gates[2].enter``, ``goal``).
    gate_pass: True for a gate's own pass, enter to exit: driven as the straight segment.
    """

    index: int
    lap: int
    start_label: str
    goal_label: str
    start: Point
    goal: Point
    closed_gates: frozenset[str]
    goal_kind: str
    goal_gate: str | None
    goal_field: str
    gate_pass: bool = False


@dataclass(frozen=True)
class _Target:
    label: str
    point: Point
    kind: str
    gate: str | None
    field: str
    opens: str | None = None


def mission_legs(scenario: Scenario) -> tuple[LegSpec, ...]:
    """The legs of the whole mission, all laps, in driving order."""
    all_gates = frozenset(g.name for g in scenario.gates)
    legs: list[LegSpec] = []
    here_label, here = "start", scenario.start.xy
    closed = all_gates
    for lap in range(1, scenario.laps + 1):
        closed = all_gates
        for target in _lap_targets(scenario):
            # A gate opens for its own pass, which is the leg that ends at its exit point.
            if target.opens is not None:
                closed = closed - {target.opens}
            legs.append(
                LegSpec(
                    index=len(legs),
                    lap=lap,
                    start_label=here_label,
                    goal_label=target.label,
                    start=here,
                    goal=target.point,
                    closed_gates=closed,
                    goal_kind=target.kind,
                    goal_gate=target.gate,
                    goal_field=target.field,
                    gate_pass=target.opens is not None,
                )
            )
            here_label, here = target.label, target.point
    legs.append(
        LegSpec(
            index=len(legs),
            lap=scenario.laps,
            start_label=here_label,
            goal_label="goal",
            start=here,
            goal=scenario.goal.xy,
            closed_gates=closed,
            goal_kind="goal",
            goal_gate=None,
            goal_field="goal",
        )
    )
    return tuple(legs)


def _lap_targets(scenario: Scenario) -> list[_Target]:
    """The points one lap visits: the waypoints, then each gate's enter and exit points."""
    targets = [
        _Target(f"w{i + 1}", (float(x), float(y)), "turn", None, f"waypoints[{i}]")
        for i, (x, y) in enumerate(scenario.waypoints)
    ]
    for i, spec in enumerate(scenario.gates):
        gate = make_gate(spec, scenario.robot.radius)
        targets.append(
            _Target(f"{gate.name}.enter", gate.enter, "enter", gate.name, f"gates[{i}].enter")
        )
        targets.append(
            _Target(
                f"{gate.name}.exit",
                gate.exit,
                "exit",
                gate.name,
                f"gates[{i}].exit",
                opens=gate.name,
            )
        )
    return targets
