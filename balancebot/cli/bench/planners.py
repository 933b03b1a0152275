"""``balancebot bench planners``: compare the planners on sets of scenarios, several seeds each.

Scenarios x planners x seeds under a time limit per leg; each run reports solved, planning
time, length, length over the exact optimum, minimum clearance and waypoint count (and, with
``--kinematic-lap``, the lap time in the kinematic simulator). Output: a summary table (or the
contract's JSON), and on request a results file that a later ``--resume`` continues, a CSV,
box plots, and OMPL's benchmark log with the SQLite database Planner Arena reads.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from balancebot.cli.bench import output as bench_output
from balancebot.cli.common import (
    add_json_flag,
    bounded_float,
    bounded_int,
    emit_json,
    formatter,
    info,
)
from balancebot.cli.zenoh_args import add_zenoh_arguments
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.evaluation.bench import report
from balancebot.evaluation.bench.runs import (
    BenchConfig,
    BenchRunner,
    PlanFn,
    RunRecord,
    execute,
    local_plan,
    run_keys,
)
from balancebot.evaluation.bench.sets import SETS, BenchCase, case_names, resolve_case
from balancebot.evaluation.bench.store import ResultsStore
from balancebot.interface.keys import DEFAULT_NAMESPACE
from balancebot.interface.plan import PLANNER_IDS
from balancebot.transport import zconfig

_DEFAULTS = BenchConfig(planners=PLANNER_IDS)


def register(sub) -> None:
    parser = sub.add_parser(
        "planners",
        help="compare the planners: success, time, length over the exact optimum",
        description="Run every planner on every scenario, once per seed, under a time limit "
        "per leg, and compare them against the exact optimum. With neither --scenario nor "
        "--set, the standard set runs.",
        formatter_class=formatter,
    )
    parser.add_argument(
        "--scenario",
        action="append",
        default=[],
        metavar="S",
        help="a scenario: name, path, gen:SEED:K[:M] or ompl-circles:Q; repeatable%(default).0s",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        choices=tuple(SETS),
        dest="sets",
        help="a standard set of scenarios; repeat for more%(default).0s",
    )
    parser.add_argument(
        "--every",
        type=bounded_int(1, 10_000),
        default=1,
        metavar="N",
        help="keep every N-th case of each --set, from its first (1: all of them)",
    )
    parser.add_argument(
        "--planner",
        action="append",
        default=[],
        metavar="P",
        help=f"planner id (repeat; default all): {', '.join(PLANNER_IDS)}%(default).0s",
    )
    parser.add_argument(
        "--runs",
        type=bounded_int(1, 10_000),
        default=_DEFAULTS.runs,
        metavar="N",
        help="runs per planner and scenario, with seeds 0..N-1",
    )
    parser.add_argument(
        "--time-limit",
        type=bounded_float(0.0, 60.0, open_lo=True),
        default=_DEFAULTS.time_limit_s,
        metavar="S",
        help="seconds per leg",
    )
    parser.add_argument(
        "--kinematic-lap",
        action="store_true",
        help="also drive each plan in the kinematic simulator (lap time)",
    )
    parser.add_argument(
        "--drive",
        choices=("kinematic", "dynamic"),
        help="also drive each run's time plan with the trajectory tracker on this simulator "
        "(driven_time_s, driven_contact)%(default).0s",
    )
    parser.add_argument(
        "--optimal",
        action="store_true",
        help="also solve each case's minimum-time reference with CasADi + IPOPT (the optional "
        "'reference' extra; optimal_time_s, time_ratio)",
    )
    parser.add_argument(
        "--no-timed",
        dest="timed",
        action="store_false",
        help="skip the time-objective plan of each run (time_planned_time_s)",
    )
    parser.add_argument(
        "--results",
        metavar="FILE.jsonl",
        help="write each finished run to this JSON Lines file (started afresh unless "
        "--resume)%(default).0s",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="keep the runs already in --results and do only the others",
    )
    parser.add_argument(
        "--csv",
        metavar="FILE",
        help="write every run to this CSV file, the summary to FILE-summary.csv%(default).0s",
    )
    parser.add_argument(
        "--plots",
        metavar="DIR",
        help="write box plots of planning time and length ratio here%(default).0s",
    )
    parser.add_argument(
        "--ompl-log",
        metavar="FILE",
        help="write OMPL's benchmark log (one per scenario beyond the first: "
        "FILE.<scenario>.log) and build FILE.db with ompl_benchmark_statistics%(default).0s",
    )
    parser.add_argument(
        "--via-service",
        action="store_true",
        help="send the runs to the Zenoh planning service (shared by all its instances)",
    )
    add_zenoh_arguments(
        parser,
        listen_help=None,
        default_mode="client",
        connect_help="with --via-service, Zenoh endpoint of the service or a router, "
        f"repeatable (default: {zconfig.DEFAULT_ENDPOINT})",
    )
    parser.add_argument(
        "--namespace",
        default=DEFAULT_NAMESPACE,
        metavar="NS",
        help="with --via-service, the service's key prefix",
    )
    parser.add_argument(
        "--instances",
        type=bounded_int(1, 64),
        default=1,
        metavar="N",
        help="with --via-service, wait until this many instances answer",
    )
    parser.add_argument(
        "--in-flight",
        type=bounded_int(1, 1024),
        metavar="N",
        help="with --via-service, runs sent at once "
        "(default: all the instances' workers)%(default).0s",
    )
    parser.add_argument(
        "--timeout",
        type=bounded_float(0.0, 600.0, open_lo=True),
        default=10.0,
        metavar="S",
        help="with --via-service, seconds to wait for a plan beyond its time budget",
    )
    add_json_flag(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    config = _config(args)
    names = case_names(
        args.sets or ([] if args.scenario else ["standard"]), args.scenario, every=args.every
    )
    cases = {name: resolve_case(name) for name in names}
    keys = run_keys(cases.values(), config)
    earlier = _earlier_runs(args, config)
    done = {r.key: r for r in earlier}
    todo = [k for k in keys if k not in done]
    info(
        f"bench planners: {len(cases)} scenarios x {len(config.planners)} planners x "
        f"{config.runs} runs = {len(keys)} runs ({len(keys) - len(todo)} already done)"
    )
    with _plan_function(args) as (plan_fn, in_flight):
        runner = BenchRunner(config, plan_fn)
        runner.remember(earlier)
        if todo:
            runner.warm_up(copies=in_flight)
        fresh = _run_all(args, runner, cases, todo, in_flight)
    service = None
    if args.via_service:
        service = {
            "workers": plan_fn.workers,
            "requests_per_instance": plan_fn.requests_per_instance,
        }
    records = [fresh.get(k) or done[k] for k in keys]
    summary = report.summarize(records, config.planners)
    files = bench_output.write_outputs(args, records, summary, cases, config)
    if args.json:
        emit_json(
            {
                "ok": True,
                "runs": [bench_output.run_json(r) for r in records],
                "summary": summary,
                "scenarios": list(cases),
                "time_limit_s": config.time_limit_s,
                "files": files,
                "service": service,
            }
        )
    else:
        bench_output.print_table(summary, config, records)
    return 0


def _config(args: argparse.Namespace) -> BenchConfig:
    planners = tuple(dict.fromkeys(args.planner)) or PLANNER_IDS
    unknown = [p for p in planners if p not in PLANNER_IDS]
    if unknown:
        raise BalanceBotError.of(
            ErrorCode.UNKNOWN_PLANNER,
            f"unknown planner {unknown[0]!r}; choose from {', '.join(PLANNER_IDS)}",
            "planner",
        )
    if args.runs < 1:
        raise BalanceBotError.of(ErrorCode.INVALID_REQUEST, "--runs must be at least 1", "runs")
    if not (math.isfinite(args.time_limit) and args.time_limit > 0.0):
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            "--time-limit must be a positive number of seconds",
            "time_limit",
        )
    if args.resume and not args.results:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            "--resume needs --results FILE.jsonl to resume from",
            "resume",
        )
    for name in ("in_flight", "instances"):
        value = getattr(args, name)
        if value is not None and value < 1:
            flag = "--" + name.replace("_", "-")
            raise BalanceBotError.of(ErrorCode.INVALID_REQUEST, f"{flag} must be at least 1", name)
    if not (math.isfinite(args.timeout) and args.timeout > 0.0):
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, "--timeout must be a positive number of seconds", "timeout"
        )
    return BenchConfig(
        planners=planners,
        runs=args.runs,
        time_limit_s=args.time_limit,
        kinematic_lap=args.kinematic_lap,
        timed=args.timed or args.drive is not None or args.optimal,
        drive=args.drive,
        optimal=_optimal_available(args.optimal),
    )


def _optimal_available(wanted: bool) -> bool:
    """``--optimal`` needs CasADi (``pip install 'balancebot[reference]'``); a clear error else."""
    if wanted:
        try:
            import casadi  # noqa: F401
        except ImportError:
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST,
                "--optimal needs CasADi: pip install 'balancebot[reference]'",
                "optimal",
            ) from None
    return wanted


def _earlier_runs(args: argparse.Namespace, config: BenchConfig) -> list[RunRecord]:
    if not args.resume:
        return []
    try:
        records = [RunRecord.from_json(r) for r in ResultsStore(Path(args.results)).load()]
    except (TypeError, KeyError, AttributeError):
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            f"{args.results} is not a results file of bench planners",
            "results",
        ) from None
    other = {r.time_limit_s for r in records} - {config.time_limit_s}
    if other:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            f"{args.results} holds runs with --time-limit "
            f"{sorted(other)[0]:g}, not {config.time_limit_s:g}: resume "
            "with the same limit or start a new results file",
            "time_limit",
        )
    return records


@contextmanager
def _plan_function(args: argparse.Namespace) -> Iterator[tuple[PlanFn, int]]:
    """How to plan a run, and how many runs to keep going at once."""
    if not args.via_service:
        yield local_plan, 1
        return
    from balancebot.evaluation.bench.remote import service_planner

    with service_planner(
        args.connect,
        mode=args.mode,
        zenoh_config=args.zenoh_config,
        namespace=args.namespace,
        instances=args.instances,
        reply_margin_s=args.timeout,
    ) as remote:
        in_flight = args.in_flight or remote.workers
        info(f"via the planning service: {remote.workers} workers, {in_flight} runs in flight")
        yield remote, in_flight
        spread = ", ".join(f"{n} to {i[:8]}" for i, n in remote.requests_per_instance.items())
        info(f"requests per service instance: {spread}")


def _run_all(
    args: argparse.Namespace,
    runner: BenchRunner,
    cases: dict[str, BenchCase],
    todo: list,
    in_flight: int,
) -> dict:
    fresh: dict = {}
    store = ResultsStore(Path(args.results)) if args.results else None
    if store is not None:
        store.open(resume=args.resume)
    try:
        with bench_output.progress(len(todo)) as advance:
            for record in execute(runner, cases, todo, in_flight):
                if store is not None:
                    store.append(record.to_json())
                fresh[record.key] = record
                advance(record)
    except KeyboardInterrupt:
        if store is not None:
            info(f"{len(fresh)} new runs are saved in {store.path}; --resume continues")
        raise
    finally:
        if store is not None:
            store.close()
    return fresh
