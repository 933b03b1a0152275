"""``balancebot plan SCENARIO``: plan the whole mission (all gates, all laps) and report it.

Before the mission, the planner plans a tiny warm-up mission (loading its modules and compiled
kernels), so the reported ``planning_time_s`` is the planning itself, as the service reports it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from balancebot.cli.common import (
    CLEARANCE,
    RESOLUTION,
    SEED,
    add_json_flag,
    bounded_float,
    emit_json,
    formatter,
    info,
)
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface.plan import OBJECTIVES, PLANNER_IDS, Plan, PlanOptions
from balancebot.planner_service.mission.planner import plan_mission, warm_up
from balancebot.scenario.loader import load_scenario

_DEFAULTS = PlanOptions()


def register(sub) -> None:
    parser = sub.add_parser(
        "plan",
        help="plan the whole mission (all gates, all laps)",
        description="Plan the mission of SCENARIO: waypoints, then every gate in order and "
        "direction, every lap, then the goal. Prints the legs (or the plan as JSON).",
        formatter_class=formatter,
    )
    parser.add_argument(
        "scenario", metavar="SCENARIO", help="a YAML path or the name of a shipped scenario"
    )
    parser.add_argument(
        "--planner",
        default=_DEFAULTS.planner,
        metavar="P",
        help=f"planner id: {', '.join(PLANNER_IDS)}",
    )
    parser.add_argument(
        "--time-limit",
        type=bounded_float(0.0, 60.0, open_lo=True),
        default=_DEFAULTS.time_limit_s,
        metavar="S",
        help="seconds per leg (OMPL's optimising planners use all of it)",
    )
    parser.add_argument(
        "--seed",
        type=SEED,
        default=_DEFAULTS.seed,
        metavar="N",
        help="random seed of the OMPL planners (same seed, same samples)",
    )
    parser.add_argument(
        "--resolution",
        type=RESOLUTION,
        default=_DEFAULTS.resolution_m,
        metavar="M",
        help="grid cell size in metres for astar",
    )
    parser.add_argument(
        "--clearance",
        type=CLEARANCE,
        default=_DEFAULTS.clearance_m,
        metavar="M",
        help="extra room in metres to keep from obstacles where it fits (0: shortest path)",
    )
    parser.add_argument(
        "--objective",
        choices=OBJECTIVES,
        default=_DEFAULTS.objective,
        help="length: the shortest path (its trajectory stops at every corner); time: the "
        "fastest trajectory the robot can drive through the gates without stopping",
    )
    parser.add_argument(
        "--plot",
        metavar="FILE.png",
        help="also draw the C-space, path, waypoints and gates to this PNG",
    )
    add_json_flag(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    options = PlanOptions(
        planner=args.planner,
        time_limit_s=args.time_limit,
        seed=args.seed,
        resolution_m=args.resolution,
        clearance_m=args.clearance,
        objective=args.objective,
    )
    # Load the planner's code and compiled kernels first, so planning_time_s measures planning.
    warm_up(options.planner)
    plan = plan_mission(scenario, options)
    if args.plot:
        _plot(scenario, plan, Path(args.plot))
    if args.json:
        emit_json({"ok": True, "plan": plan.to_json()})
    else:
        _print_summary(plan)
    return 0


def _plot(scenario, plan: Plan, out: Path) -> None:
    from balancebot.planner_service.mission.plot import save_plan_plot

    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        save_plan_plot(scenario, plan, out)
    except (OSError, ValueError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"cannot write the plot {out}: {reason}", "plot"
        ) from None
    info(f"wrote {out}")


def _print_summary(plan: Plan) -> None:
    turns = sum(w.kind == "turn" for w in plan.waypoints)
    print(
        f"{plan.planner} on {plan.scenario}: {plan.length_m:.3f} m in {len(plan.legs)} legs, "
        f"{len(plan.waypoints)} waypoints ({turns} turns), planned in "
        f"{plan.planning_time_s:.3f} s{_driven(plan)}"
    )
    if plan.optimal_length_m is not None:
        print(f"optimal length with arcs: {plan.optimal_length_m:.3f} m")
    width = max(len(f"{leg.start} -> {leg.goal}") for leg in plan.legs)
    for leg in plan.legs:
        name = f"{leg.start} -> {leg.goal}"
        print(f"  {name:<{width}}  {leg.length_m:7.3f} m  {leg.planning_time_s:7.4f} s")


def _driven(plan: Plan) -> str:
    traj = plan.extra.get("trajectory")
    if traj is None:
        return ""
    return f"; objective {plan.extra.get('objective')}: driven in {traj['duration_s']:.2f} s"
