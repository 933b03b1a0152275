"""The planners' public, transport-free interface: options in, a typed :class:`Plan` out.

``plan_mission(scenario, options)`` (in :mod:`balancebot.planner_service.mission.planner`) is
the one entry point the CLI, the Zenoh service and the benchmarks call. Failures raise
:class:`balancebot.errors.BalanceBotError` with a contract error code.
"""

from __future__ import annotations

from dataclasses import dataclass, field

PLANNER_IDS: tuple[str, ...] = (
    "astar",
    "exact",
    "rrtconnect",
    "rrtstar",
    "informedrrtstar",
    "bitstar",
    "prmstar",
    "fmt",
    "aorrtc",
)

WAYPOINT_KINDS = ("start", "enter", "exit", "turn", "goal")


@dataclass(frozen=True)
class PlanOptions:
    """How to plan.

    planner: one of PLANNER_IDS.
    time_limit_s: seconds each leg may take (OMPL planners use all of it; others stop early).
    seed: seed of every random choice (OMPL's RNG), for reproducible runs.
    resolution_m: grid cell size in metres for ``astar``.
    clearance_m: extra room in metres the path keeps from obstacles on each side where it can
        (planned for a footprint this much wider; see ``planner_service/clearance.py``); 0 =
        the true footprint, the shortest path.
    """

    planner: str = "astar"
    time_limit_s: float = 1.0
    seed: int = 0
    resolution_m: float = 0.01
    clearance_m: float = 0.0


@dataclass(frozen=True)
class Waypoint:
    """A point the robot is asked to reach, in metres, with its role in the mission."""

    x: float
    y: float
    kind: str = "turn"
    gate: str | None = None

    def to_json(self) -> dict:
        return {"x": self.x, "y": self.y, "kind": self.kind, "gate": self.gate}


@dataclass(frozen=True)
class LegResult:
    """One leg of the mission: labels such as ``start`` or ``g1.enter``, its length (metres),
    planning time (seconds) and the lap it belongs to (1-based; labels repeat across laps)."""

    start: str
    goal: str
    length_m: float
    planning_time_s: float
    optimal_length_m: float | None = None
    lap: int = 1

    def to_json(self) -> dict:
        obj = {
            "from": self.start,
            "to": self.goal,
            "lap": self.lap,
            "length_m": self.length_m,
            "planning_time_s": self.planning_time_s,
        }
        if self.optimal_length_m is not None:
            obj["optimal_length_m"] = self.optimal_length_m
        return obj


@dataclass(frozen=True)
class Plan:
    """A whole mission's path: all gates, all laps, as labelled waypoints (CONTRACT section 1)."""

    planner: str
    scenario: str
    length_m: float
    planning_time_s: float
    waypoints: tuple[Waypoint, ...]
    legs: tuple[LegResult, ...] = ()
    optimal_length_m: float | None = None
    extra: dict = field(default_factory=dict, compare=False)

    def to_json(self) -> dict:
        obj = {
            "planner": self.planner,
            "scenario": self.scenario,
            "length_m": self.length_m,
            "planning_time_s": self.planning_time_s,
            "waypoints": [w.to_json() for w in self.waypoints],
            "legs": [leg.to_json() for leg in self.legs],
        }
        if self.optimal_length_m is not None:
            obj["optimal_length_m"] = self.optimal_length_m
        obj.update(self.extra)
        return obj
