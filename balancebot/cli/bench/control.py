"""``balancebot bench control``: the CPU time per control period of what the robot runs.

Runs the controller's own 100 Hz loop on the robot's rig (the rcpy plant on a stand-in cape
whose robot is the simulator's linearisation, so nothing is compiled and no motor turns), the
mission runner with its tracker driving a square, telemetry encoded and published on Zenoh
over loopback and written to an MCAP log, and prints the median, p99 and max of the loop
thread's CPU time per period (the wall time beside it), without the IMU read where the robot
waits for its DMP sample. The target is p99 <= 0.5 ms here, so that a BeagleBone (Cortex-A8,
roughly 10-20x slower at Python) keeps its 10 ms period with margin. --link stalled stops the
router once telemetry flows, so the link stops draining: telemetry is dropped, the loop must
not slow down. Fails (exit 1) if anything outside the robot's install was imported.
"""

from __future__ import annotations

from balancebot.cli.common import (
    add_controller_argument,
    add_json_flag,
    bounded_float,
    bounded_int,
    emit_json,
    formatter,
)
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.evaluation.budget import LINKS, TRACKERS, BudgetOptions, run_budget


def register(sub) -> None:
    parser = sub.add_parser(
        "control",
        help="CPU time per control period of what the robot runs",
        description=__doc__.replace("``", ""),
        formatter_class=formatter,
    )
    parser.add_argument(
        "--seconds",
        type=bounded_float(0.1, 3600.0),
        default=30.0,
        metavar="S",
        help="robot seconds of driving after arming (100 periods a second)",
    )
    parser.add_argument("--link", choices=LINKS, default="ok", help="the telemetry link")
    parser.add_argument("--tracker", choices=TRACKERS, default="rtr", help="path tracker")
    parser.add_argument(
        "--realtime",
        action="store_true",
        help="pace the loop at 100 Hz as the robot's DMP does (default: as fast as it goes)",
    )
    parser.add_argument("--no-log", action="store_true", help="do not write the MCAP log")
    parser.add_argument(
        "--plan-laps",
        type=bounded_int(4, 1000),
        default=None,
        metavar="N",
        help="a timed plan of N laps arrives once the robot balances (the trajectory tracker "
        "drives it): its period is reported",
    )
    add_controller_argument(parser)
    add_json_flag(parser)
    parser.set_defaults(func=run)


def run(args) -> int:
    if not 0.1 <= args.seconds <= 3600.0:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, "--seconds must be in [0.1, 3600]", "--seconds"
        )
    options = BudgetOptions(
        seconds=args.seconds,
        link=args.link,
        tracker=args.tracker,
        realtime=args.realtime,
        log=not args.no_log,
        plan_laps=args.plan_laps,
        controller=args.controller,
    )
    result = run_budget(options)
    if args.json:
        emit_json(result)
    else:
        print(text_report(result))
    return 0 if result["ok"] else 1


def _ms(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def _row(name: str, stats: dict | None) -> str:
    if stats is None:
        return f"  {name:<22} -"
    return (
        f"  {name:<22} median {stats['median']:.3f}  p99 {stats['p99']:.3f}  max {stats['max']:.3f}"
    )


def text_report(result: dict) -> str:
    lines = [
        f"balancebot bench control: {result['periods']} periods, link {result['link']}, "
        f"tracker {result['tracker']}, controller {result['controller']}, {result['machine']}, "
        f"Python {result['python']}",
        _row("CPU per period, ms", result["period_cpu_ms"]),
        _row("wall per period, ms", result["period_wall_ms"]),
    ]
    stalled = result.get("stalled")
    if stalled is not None:
        lines.append(f"  with the link stalled ({stalled['periods']} periods):")
        lines.append(_row("  CPU per period, ms", stalled["period_cpu_ms"]))
        lines.append(_row("  wall per period, ms", stalled["period_wall_ms"]))
    telemetry = result["telemetry"]
    lines.append(
        f"  telemetry: {telemetry['published']} published, {telemetry['received']} received; "
        f"missed periods {result['missed_periods']}; state {result['state']}"
    )
    arrival = result.get("plan_arrival")
    if arrival is not None:
        lines.append(
            f"  a {arrival['laps']}-lap plan ({arrival['rows']} rows) arrived: that period "
            f"CPU {_ms(arrival['period_cpu_ms'])} ms, wall {_ms(arrival['period_wall_ms'])} ms; "
            f"around it max CPU {arrival['around_max_cpu_ms']:.3f} ms, "
            f"wall {arrival['around_max_wall_ms']:.3f} ms"
        )
    if result["laptop_imports"]:
        lines.append(f"  FAILED: imported {', '.join(result['laptop_imports'])}")
    return "\n".join(lines)
