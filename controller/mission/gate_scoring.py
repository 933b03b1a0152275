"""Gate passes scored from the pose: the report's task 3 judged as the robot drives.

Pure (no Zenoh, no clock of its own): :class:`GateScorer` is fed the robot's position after
every control period and tells which gate it crossed, how, and where the mission stands.

A *crossing* is the robot's centre going from one side of a gate's line to the other between
its two post centres (a change of side beyond a post is driving round the gate, not through
it). It is judged against the gate rule of docs/interface.md, "Scenario files":

- ``counted``: along the gate's normal, and the gate is the next one in the scenario's order;
- ``wrong_way``: against the normal (whichever gate it is);
- ``out_of_order``: along the normal through a gate that is not the next one (a gate already
  passed in this lap, or one further on).

A crossing of a gate already passed in this lap is ``open``. A gate has a direction: a wrong-way
crossing breaks the gate rule whether or not the gate is open (passed before), and a mission
with one fails (docs/interface.md, Gate scoring). Only ``counted`` crossings advance the
mission: the pass of the last gate ends a lap, and the next lap starts at the first gate again.
Laps go on being scored past the scenario's ``laps`` (``complete`` says when those are done). A
crossing is ``grazed`` when the footprint at the crossing point overlaps a post: it still counts
(the mission's ``contact`` says it touched).

Sides are remembered per gate, and a position exactly on a gate's line keeps the side it had, so
a robot that stops on a line and goes back has not crossed it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from balancebot.geometry.gates import Gate, make_gate
from balancebot.scenario.model import Scenario

RESULTS = ("counted", "wrong_way", "out_of_order")


@dataclass(frozen=True)
class Crossing:
    """One crossing of a gate's line between its posts.

    gate: the gate's name. t: when it was seen, s (the time of the period that ended on the far
    side). lap: the lap it happened in (0-based). result: one of :data:`RESULTS`. open: the
    gate had been passed in this lap already. grazed: the footprint at the crossing point
    overlapped a post. point: where the centre crossed, m.
    """

    gate: str
    t: float
    lap: int
    result: str
    open: bool
    grazed: bool
    point: tuple[float, float]

    def to_json(self) -> dict:
        return {
            "gate": self.gate,
            "t": self.t,
            "lap": self.lap,
            "result": self.result,
            "open": self.open,
            "grazed": self.grazed,
            "point": list(self.point),
        }


class _GateSide:
    """A gate's line and which side of it the robot was last seen on."""

    def __init__(self, gate: Gate) -> None:
        self.gate = gate
        self.side = 0
        self.last: tuple[float, float] | None = None

    def signed_distance(self, x: float, y: float) -> float:
        """Distance of ``(x, y)`` from the gate's line, m, positive on the exit side."""
        rx, ry = self.gate.right
        nx, ny = self.gate.normal
        return (x - rx) * nx + (y - ry) * ny

    def step(self, x: float, y: float) -> tuple[int, float, tuple[float, float]] | None:
        """(direction +1/-1, fraction along right->left, crossing point) if the move from the
        last off-line position to ``(x, y)`` crossed the line between the post centres."""
        s = self.signed_distance(x, y)
        if s == 0.0:
            return None
        side = 1 if s > 0.0 else -1
        previous, last = self.side, self.last
        self.side, self.last = side, (x, y)
        if previous in (0, side) or last is None:
            return None
        s0 = self.signed_distance(*last)
        f = s0 / (s0 - s)
        point = (last[0] + f * (x - last[0]), last[1] + f * (y - last[1]))
        (rx, ry), (lx, ly) = self.gate.right, self.gate.left
        along = ((point[0] - rx) * (lx - rx) + (point[1] - ry) * (ly - ry)) / self.gate.width**2
        if not 0.0 <= along <= 1.0:
            return None
        return side, along, point


class GateScorer:
    """Scores gate passes from consecutive positions; see the module docstring.

    ``gates`` in the order they must be passed, ``laps`` the laps the mission asks for.
    """

    def __init__(self, gates: Sequence[Gate], laps: int = 1) -> None:
        if laps < 1:
            raise ValueError("laps must be at least 1")
        self.gates = tuple(gates)
        self.laps_requested = laps
        self._sides = [_GateSide(g) for g in self.gates]
        self.next_index = 0
        """Index of the gate to pass next."""
        self.gates_passed = 0
        self.laps = 0
        self.lap_ends: list[float] = []
        """Time at the end of each lap, s (the period of its last gate's pass)."""
        self.crossings: list[Crossing] = []
        self.wrong_way = 0
        self.out_of_order = 0
        self.completed_at: float | None = None
        """When the last of ``laps_requested`` laps ended, s."""

    @classmethod
    def for_scenario(cls, scenario: Scenario) -> GateScorer:
        gates = [make_gate(spec, scenario.robot.radius) for spec in scenario.gates]
        return cls(gates, scenario.laps)

    def move_gates(self, gates: Sequence[Gate]) -> None:
        """The gates where they are now (moved on the arena): the count goes on, and a moved
        gate's side is read afresh from the robot's last position."""
        sides = []
        for gate, old in zip(gates, self._sides, strict=True):
            if gate == old.gate:
                sides.append(old)
                continue
            side = _GateSide(gate)
            if old.last is not None:
                s = side.signed_distance(*old.last)
                side.side, side.last = (1 if s > 0.0 else -1 if s < 0.0 else 0), old.last
            sides.append(side)
        self.gates, self._sides = tuple(gates), sides

    @property
    def next_gate(self) -> str | None:
        return self.gates[self.next_index].name if self.gates else None

    @property
    def complete(self) -> bool:
        return self.completed_at is not None

    def passed_this_lap(self) -> frozenset[str]:
        """The gates already passed in the current lap (open, by the gate rule)."""
        return frozenset(g.name for g in self.gates[: self.next_index])

    def exit_side(self, index: int, x: float, y: float) -> bool:
        """Whether ``(x, y)`` is strictly on gate ``index``'s exit side."""
        return self._sides[index].signed_distance(x, y) > 0.0

    def update(self, t: float, x: float, y: float) -> list[Crossing]:
        """The crossings made by moving to ``(x, y)`` at time ``t`` (s), in gate order."""
        found: list[Crossing] = []
        for index, gate_side in enumerate(self._sides):
            hit = gate_side.step(x, y)
            if hit is not None:
                found.append(self._judge(index, t, *hit))
        self.crossings.extend(found)
        return found

    def _judge(
        self, index: int, t: float, direction: int, along: float, point: tuple[float, float]
    ) -> Crossing:
        gate = self.gates[index]
        reach = (gate.robot_radius + gate.post_radius) / gate.width
        grazed = along < reach or along > 1.0 - reach
        lap, is_open = self.laps, index < self.next_index
        if direction < 0:
            result = "wrong_way"
            self.wrong_way += 1
        elif index != self.next_index:
            result = "out_of_order"
            self.out_of_order += 1
        else:
            result = "counted"
            self._count(t)
        return Crossing(gate.name, t, lap, result, is_open, grazed, point)

    def _count(self, t: float) -> None:
        self.gates_passed += 1
        self.next_index += 1
        if self.next_index == len(self.gates):
            self.next_index = 0
            self.laps += 1
            self.lap_ends.append(t)
            if self.laps == self.laps_requested:
                self.completed_at = t

    def lap_times(self, started_at: float | None) -> list[float]:
        """Duration of each finished lap, s, the first from ``started_at`` (None: from 0)."""
        times, previous = [], 0.0 if started_at is None else started_at
        for end in self.lap_ends:
            times.append(end - previous)
            previous = end
        return times

    def progress(self, started_at: float | None) -> dict:
        """The scoring fields of the telemetry and the summary."""
        last = self.crossings[-1].to_json() if self.crossings else None
        return {
            "gates_passed": self.gates_passed,
            "gates_per_lap": len(self.gates),
            "laps": self.laps,
            "laps_requested": self.laps_requested,
            "lap_times_s": self.lap_times(started_at),
            "next_gate": self.next_gate,
            "wrong_way": self.wrong_way,
            "out_of_order": self.out_of_order,
            "last_crossing": last,
        }
