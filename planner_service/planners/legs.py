"""The leg-planning interface shared by every planner: one start-to-goal leg under a gate state.

A mission is a sequence of legs (start -> g1.enter, g1.enter -> g1.exit, ...); each leg is
planned with the set of gates that are still closed at that point. Planners return the raw
polyline; pruning and shortcutting happen afterwards, in the post-processing step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

Point = tuple[float, float]


@dataclass(frozen=True)
class LegPath:
    """A collision-free polyline for one leg, in metres, from the leg's start to its goal.

    points: the polyline's vertices, first = the leg's start, last = its goal (world frame, m).
    optimal_length_m: the planner's own optimum when it differs from the polyline's length
        (the exact planner's arcs), in metres; None when the polyline is the planner's answer.
    """

    points: tuple[Point, ...]
    optimal_length_m: float | None = None


class LegPlanner(Protocol):
    """Anything that plans one leg; raises BalanceBotError (e.g. NO_VALID_PATH) on failure."""

    def plan_leg(
        self,
        start: Point,
        goal: Point,
        closed_gates: frozenset[str],
        time_limit_s: float,
    ) -> LegPath:
        """Plan from ``start`` to ``goal`` (m) with the named gates closed, within the time (s)."""
        ...
