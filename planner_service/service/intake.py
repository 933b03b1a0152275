"""A decoded plan request made ready for the planners, in a worker (docs/interface.md, "Plan
request").

The interface (:mod:`balancebot.interface.plan_request`) checks the envelope; here the service
applies its own policy: the grid planner's size bound, and the request's budget shared among
the legs actually planned. ``time_limit_s`` on the wire is the budget of the whole request; the
planners' ``PlanOptions.time_limit_s`` is per leg, so the budget is shared equally among the
distinct free legs (gate passes are straight, and later laps reuse the first lap's path).
"""

from __future__ import annotations

import math

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface.plan import PlanOptions
from balancebot.interface.plan_request import PlanRequest, decode_request
from balancebot.planner_service.mission.sequencing import mission_legs
from balancebot.planner_service.planners.grid_astar import MAX_GRID_CELLS
from balancebot.scenario.model import Scenario

LEG_SHARE = 0.8
"""Fraction of a request's budget given to planning legs; the rest covers set-up and checks."""


def resolve(request: PlanRequest) -> tuple[Scenario, PlanOptions]:
    """The validated scenario and the planner's options of ``request``; raises BalanceBotError."""
    scenario = request.scenario_value()
    if request.arena is not None:  # the service's arena updates (docs/interface.md)
        scenario = request.arena.world(scenario)
    if request.moved_gates:  # a replan's own knowledge of moved gates
        scenario = moved(scenario, request.moved_gates)
    options = PlanOptions(
        planner=request.planner,
        time_limit_s=leg_time_limit(scenario, request.time_limit_s),
        seed=request.seed,
        resolution_m=request.resolution_m,
        clearance_m=request.clearance_m,
        objective=request.objective,
        battery_v=request.battery_v,
    )
    if options.planner == "astar":
        check_grid(scenario, options.resolution_m)
    return scenario, options


def moved(scenario: Scenario, gates) -> Scenario:
    """``scenario`` with ``gates`` (``(name, left, right)``) moved; INVALID_REQUEST naming
    ``gates`` for a gate it has not."""
    from dataclasses import replace

    where = {name: (left, right) for name, left, right in gates}
    unknown = set(where) - {g.name for g in scenario.gates}
    if unknown:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            f"gates: {scenario.name} has no gate {sorted(unknown)[0]!r}",
            "gates",
        )
    return replace(
        scenario,
        gates=tuple(
            replace(g, left=where[g.name][0], right=where[g.name][1]) if g.name in where else g
            for g in scenario.gates
        ),
    )


def parse_request(payload: bytes | None) -> tuple[Scenario, PlanOptions]:
    """Both steps at once: a request payload to (Scenario, PlanOptions), or BalanceBotError."""
    return resolve(decode_request(payload))


def leg_time_limit(scenario: Scenario, time_limit_s: float) -> float:
    """Seconds each planned leg may take so the whole mission fits ``time_limit_s``."""
    distinct = {
        (leg.start, leg.goal, leg.closed_gates)
        for leg in mission_legs(scenario)
        if not leg.gate_pass and leg.start != leg.goal
    }
    return LEG_SHARE * time_limit_s / max(1, len(distinct))


def check_grid(scenario: Scenario, resolution_m: float) -> None:
    """LIMIT_EXCEEDED before rasterising a grid larger than the grid planner accepts."""
    arena = scenario.arena
    across, down = arena.width / resolution_m + 1, arena.height / resolution_m + 1
    # An arena spanning most of the float range has an infinite width: too many cells too.
    cells = math.ceil(across) * math.ceil(down) if math.isfinite(across * down) else math.inf
    if cells > MAX_GRID_CELLS:
        raise BalanceBotError.of(
            ErrorCode.LIMIT_EXCEEDED,
            f"a {resolution_m:g} m grid over this arena has about {cells} cells; at most "
            f"{MAX_GRID_CELLS} are allowed (use a coarser resolution_m)",
            "options.resolution_m",
        )
