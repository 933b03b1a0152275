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

WAYPOINT_KINDS = ("start", "enter", "exit", "turn", "goal", "cross")
BATTERY_V_RANGE = (6.0, 13.0)
"""Battery voltages, V, a plan may be asked to assume (``PlanOptions.battery_v``, the wire's
``options.battery_v``): a 3-cell LiPo under load down to well past its 9 V cut-off, up to just
above its 12.6 V full charge."""
MAX_CLEARANCE_M = 0.5
"""Largest clearance a request may ask for, in metres."""
OBJECTIVES = ("length", "time")
"""``length``: the shortest path (its trajectory stops at every corner, as RTR drives it);
``time``: the fastest trajectory the robot can drive without stopping (docs/interface.md, "Timed
trajectories")."""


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
    objective: one of OBJECTIVES.
    battery_v: the battery voltage, V, the trajectory's drive limits are derived for
        (``controller/limits.py``); None = the nominal 11.1 V.
    """

    planner: str = "astar"
    time_limit_s: float = 1.0
    seed: int = 0
    resolution_m: float = 0.01
    clearance_m: float = 0.0
    objective: str = "length"
    battery_v: float | None = None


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


COMPACT_AT = 2000
"""Waypoints beyond which a plan with a lap block is sent compact: the repeated laps once."""


@dataclass(frozen=True)
class LapBlock:
    """Where a plan's laps repeat: ``waypoints`` and ``legs`` are the ``[start, stop)`` index
    ranges of one lap that is driven ``count`` more times right after it."""

    waypoints: tuple[int, int]
    legs: tuple[int, int]
    count: int


@dataclass(frozen=True)
class Plan:
    """A whole mission's path: all gates, all laps, as labelled waypoints (docs/interface.md, "The
    command line").

    ``lap_block`` marks the laps that repeat exactly; a plan of more than :data:`COMPACT_AT`
    waypoints sends them once, with ``"repeat"`` saying how often (see :func:`expand_plan`),
    so a 1000-lap mission stays far below the wire's 1 MiB."""

    planner: str
    scenario: str
    length_m: float
    planning_time_s: float
    waypoints: tuple[Waypoint, ...]
    legs: tuple[LegResult, ...] = ()
    optimal_length_m: float | None = None
    extra: dict = field(default_factory=dict, compare=False)
    lap_block: LapBlock | None = field(default=None, compare=False)

    def to_json(self) -> dict:
        obj = self._flat_json()
        block = self.lap_block
        if block is None or block.count < 1 or len(self.waypoints) <= COMPACT_AT:
            return obj
        return compact_plan(obj, block)

    def _flat_json(self) -> dict:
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


def compact_plan(obj: dict, block: LapBlock) -> dict:
    """The plan object with the ``count`` copies after ``block``'s lap left out."""
    (wa, wb), (la, lb) = block.waypoints, block.legs
    w, legs = obj["waypoints"], obj["legs"]
    skip_w, skip_l = block.count * (wb - wa), block.count * (lb - la)
    return {
        **obj,
        "waypoints": w[:wb] + w[wb + skip_w :],
        "legs": legs[:lb] + legs[lb + skip_l :],
        "repeat": {"waypoints": [wa, wb], "legs": [la, lb], "count": block.count},
    }


def expand_plan(obj: dict) -> dict:
    """A plan object with its ``repeat`` block (if any) written out in full: the lap's waypoints
    and legs ``count`` more times (the legs' ``lap`` counting on). Raises ValueError for a
    block that does not fit the lists."""
    rep = obj.get("repeat")
    if rep is None:
        return obj
    (wa, wb), (la, lb), count = rep["waypoints"], rep["legs"], rep["count"]
    w, legs = obj["waypoints"], obj["legs"]
    if not (0 <= wa <= wb <= len(w) and 0 <= la <= lb <= len(legs) and 0 <= count <= 10**6):
        raise ValueError("the plan's repeat block does not fit its waypoints and legs")
    lap_legs = legs[la:lb]
    more_legs = [
        {**leg, "lap": leg.get("lap", 1) + k + 1} for k in range(count) for leg in lap_legs
    ]
    out = {k: v for k, v in obj.items() if k != "repeat"}
    out["waypoints"] = w[:wb] + w[wa:wb] * count + w[wb:]
    out["legs"] = legs[:lb] + more_legs + legs[lb:]
    return out
