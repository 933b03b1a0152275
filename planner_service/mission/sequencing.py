"""Gate sequencing (docs/interface.md, "Scenario files"): a scenario becomes the ordered legs of
its mission.

Each lap visits the waypoints in order, then passes every gate in order: a leg to the gate's
enter point, the straight pass from enter to exit, and on to the next. Every gate is closed (its
bar an obstacle) except during its own pass: a gate passed before must not be crossed again,
for crossing it back between its posts is a wrong-way pass (docs/interface.md, Gate scoring).
After the last lap a final leg leads to the goal, every gate closed but those whose bar the
footprint at the goal would touch (a goal just past a gate's line is reached through it).

Pure functions of the scenario: no planning, no state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from balancebot.geometry.gates import BAR_HALF_THICKNESS, make_gate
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
    for lap in range(1, scenario.laps + 1):
        for target in _lap_targets(scenario):
            # A gate opens for its own pass (the leg that ends at its exit point) alone.
            closed = all_gates if target.opens is None else all_gates - {target.opens}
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
            closed_gates=all_gates - _touched(scenario, scenario.goal.xy),
            goal_kind="goal",
            goal_gate=None,
            goal_field="goal",
        )
    )
    return tuple(legs)


def _touched(scenario: Scenario, point: Point) -> frozenset[str]:
    """The gates whose bar (post centre to post centre) a footprint at ``point`` would touch."""
    r = scenario.robot.radius + BAR_HALF_THICKNESS
    near = set()
    for g in scenario.gates:
        (lx, ly), (rx, ry) = g.left, g.right
        ex, ey = lx - rx, ly - ry
        u = ((point[0] - rx) * ex + (point[1] - ry) * ey) / (ex * ex + ey * ey)
        u = min(1.0, max(0.0, u))
        if math.hypot(point[0] - rx - u * ex, point[1] - ry - u * ey) <= r:
            near.add(g.name)
    return frozenset(near)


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
