"""``balancebot query SCENARIO``: ask a running planning service for a plan.

SCENARIO is a shipped scenario's name (sent by name) or a YAML file (checked here, then sent as
a scenario mapping). Prints a summary of the plan and its waypoints, or with ``--json`` the
contract's ``{"ok": true, "plan": ...}``.
"""

from __future__ import annotations

from balancebot.cli.common import (
    RESOLUTION,
    SEED,
    WAIT,
    add_json_flag,
    bounded_float,
    emit_json,
    formatter,
)
from balancebot.cli.zenoh_args import add_zenoh_arguments
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface import plan_request
from balancebot.interface.keys import DEFAULT_NAMESPACE
from balancebot.interface.plan import OBJECTIVES, PLANNER_IDS
from balancebot.scenario import catalog
from balancebot.scenario.loader import load_scenario
from balancebot.transport import zconfig
from balancebot.transport.planner_client import NoReply, PlannerClient


def register(sub) -> None:
    parser = sub.add_parser(
        "query",
        help="ask a running planning service for a plan",
        description=__doc__.replace("``", ""),
        formatter_class=formatter,
    )
    parser.add_argument(
        "scenario", metavar="SCENARIO", help="a shipped scenario's name or a YAML file"
    )
    parser.add_argument("--planner", default="astar", choices=PLANNER_IDS, help="planner id")
    parser.add_argument(
        "--objective",
        choices=OBJECTIVES,
        default="length",
        help="length: the shortest path; time: the fastest trajectory through the gates",
    )
    parser.add_argument(
        "--time-limit",
        type=bounded_float(0.0, plan_request.MAX_TIME_LIMIT_S, open_lo=True),
        default=plan_request.DEFAULT_TIME_LIMIT_S,
        metavar="S",
        help="seconds the service may take for the whole plan",
    )
    parser.add_argument(
        "--timeout",
        type=WAIT,
        metavar="S",
        help="seconds to wait for the reply (default: the time limit + 1 s)%(default).0s",
    )
    parser.add_argument(
        "--seed", type=SEED, default=0, metavar="N", help="seed of the planner's random choices"
    )
    parser.add_argument(
        "--resolution",
        type=RESOLUTION,
        metavar="M",
        help="grid cell size in metres for astar (default: the planner's)%(default).0s",
    )
    parser.add_argument(
        "--namespace",
        default=DEFAULT_NAMESPACE,
        metavar="NS",
        help="key prefix of the service's key expressions",
    )
    add_zenoh_arguments(
        parser,
        listen_help=None,
        connect_help="Zenoh endpoint of the service or a router, repeatable (default: "
        f"{zconfig.DEFAULT_ENDPOINT} when no --zenoh-config is given)",
        default_mode="client",
    )
    add_json_flag(parser)
    parser.set_defaults(func=run)


def run(args) -> int:
    request = plan_request.build_request(
        _scenario(args.scenario),
        planner=args.planner,
        time_limit_s=args.time_limit,
        seed=args.seed,
        resolution_m=args.resolution,
        objective=args.objective,
    )
    if args.timeout is not None and args.timeout <= 0:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, "--timeout must be positive", "--timeout"
        )
    connect = args.connect
    if not connect and args.zenoh_config is None:
        connect = [zconfig.DEFAULT_ENDPOINT]
    config = zconfig.build_config(mode=args.mode, connect=connect, config_file=args.zenoh_config)
    client = _client(config, args.namespace, connect)
    try:
        handle = client.plan(request, timeout=args.timeout)
        plan = handle.result()
        instance = handle.instance
    finally:
        client.close()
    if args.json:
        emit_json({"ok": True, "plan": plan})
    else:
        print(summary(plan, instance))
    return 0


def _scenario(ref: str) -> str | dict:
    """A shipped name goes by name, so the service uses its own copy; a file is validated here."""
    if ref in catalog.names():
        return ref
    return load_scenario(ref).to_mapping()


def _client(config, namespace: str, connect: list[str]) -> PlannerClient:
    try:
        return PlannerClient(config, namespace)
    except BalanceBotError:
        where = ", ".join(connect) or "the configured endpoints"
        raise NoReply.of(
            ErrorCode.TIMEOUT,
            f"no planning service answered on {namespace}: nothing listens at {where}; "
            "start one with `balancebot serve`",
        ) from None


def summary(plan: dict, instance: str | None = None) -> str:
    """The plan as a few lines of text: totals, then one line per waypoint."""
    by = f" (instance {instance[:8]})" if instance else ""
    lines = [
        f"plan for {plan['scenario']} by {plan['planner']}{by}: {plan['length_m']:.3f} m, "
        f"{len(plan['waypoints'])} waypoints, {len(plan['legs'])} legs, planned in "
        f"{plan['planning_time_s'] * 1000:.1f} ms"
        + (f"; driven in {plan['trajectory']['duration_s']:.2f} s" if "trajectory" in plan else ""),
        f"{'#':>4}  {'kind':<6} {'gate':<8} {'x [m]':>8} {'y [m]':>8}",
    ]
    for i, w in enumerate(plan["waypoints"]):
        lines.append(f"{i:>4}  {w['kind']:<6} {w['gate'] or '-':<8} {w['x']:>8.3f} {w['y']:>8.3f}")
    return "\n".join(lines)
