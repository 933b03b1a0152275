"""``balancebot bench robust``: a mission driven in many worlds drawn from a documented
distribution (``planner_service/bench/robust.py``), run by run into a results file, on local
processes or a Dask cluster (``--scheduler``)."""

from __future__ import annotations

import argparse
import time
from collections.abc import Iterator
from pathlib import Path

from balancebot.cli.common import (
    SEED,
    add_controller_argument,
    add_json_flag,
    bounded_int,
    emit_json,
    formatter,
    info,
)
from balancebot.cli.world_args import add_world_argument, world_from_args
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.evaluation.bench import robust
from balancebot.evaluation.bench.store import ResultsStore

TARGETS_MISSED = 3
"""Exit status when the runs miss a target (docs/interface.md)."""


def register(sub) -> None:
    parser = sub.add_parser(
        "robust",
        help="a mission in many worlds that differ from the model",
        description="Draw --runs worlds from the documented distribution (battery 9.9-12.6 V, "
        "mass, centre of mass, inertias, motors, friction, wheels, slip, IMU, latency), plan "
        "SCENARIO for each at the voltage its robot reads, drive it on the dynamic simulator "
        "and score it; the nominal world once as the reference time.",
        formatter_class=formatter,
    )
    parser.add_argument(
        "--scenario", default="task4-gates-3laps", metavar="S", help="a gate scenario"
    )
    parser.add_argument(
        "--runs", type=bounded_int(1, 10_000), default=100, metavar="N", help="worlds to draw"
    )
    parser.add_argument("--seed", type=SEED, default=0, metavar="K", help="seed of the worlds")
    parser.add_argument(
        "--workers", type=bounded_int(1, 64), default=2, metavar="W", help="local processes"
    )
    parser.add_argument(
        "--scheduler",
        metavar="ADDR",
        help="a Dask scheduler (tcp://host:8786) to run on instead of local processes "
        "(needs the dask extra)%(default).0s",
    )
    parser.add_argument(
        "--results",
        metavar="FILE.jsonl",
        help="append each run's record here as it finishes%(default).0s",
    )
    parser.add_argument(
        "--resume", action="store_true", help="keep the runs already in --results, do the rest"
    )
    parser.add_argument("--plot", metavar="FILE.png", help="times and outcomes%(default).0s")
    parser.add_argument(
        "--events",
        action="store_true",
        help="add two shoves and an obstacle put down on the path to every drawn world (the "
        "documented distribution), and drive each world without them too for the time lost",
    )
    add_world_argument(parser)
    add_controller_argument(parser)
    add_json_flag(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from balancebot.scenario.loader import load_scenario

    if args.resume and not args.results:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, "--resume needs --results FILE.jsonl", "--resume"
        )
    scenario = load_scenario(args.scenario)
    if not scenario.gates:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"{scenario.name} has no gates to drive", "--scenario"
        )
    extra = world_from_args(args)
    if extra is not None:
        extra.check_scenario(scenario)
    records = _kept(args)
    done = {r["run"] for r in records}
    wanted = ["nominal", *range(args.runs)]
    jobs = [
        robust.RobustJob(args.scenario, args.seed, i, extra, args.controller, args.events)
        for i in wanted
        if i not in done
    ]
    began = time.monotonic()
    store = ResultsStore(Path(args.results)) if args.results else None
    if store is not None:
        store.open(resume=args.resume)
    try:
        for k, record in enumerate(_execute(jobs, args), start=1):
            records.append(record)
            if store is not None:
                store.append(record)
            info(f"[{k}/{len(jobs)}] run {record['run']}: {_line(record)}")
    finally:
        if store is not None:
            store.close()
    records = [r for r in records if r["run"] in set(wanted)]
    figures = robust.summary(records)
    if args.plot:
        _plot(records, Path(args.plot))
    result = {
        "ok": figures["targets_met"],
        "bench": "robust",
        "scenario": scenario.name,
        "seed": args.seed,
        "workers": None if args.scheduler else args.workers,
        "scheduler": args.scheduler,
        **figures,
        "targets": robust.TARGETS,
        "wall_s": time.monotonic() - began,
        "results": args.results,
        "plot": args.plot,
        "distribution": {k: [s.lo, s.hi, s.why] for k, s in robust.DISTRIBUTION.items()},
        "events": args.events,
        "event_distribution": (
            {k: [s.lo, s.hi, s.why] for k, s in robust.EVENTS.items()} if args.events else None
        ),
    }
    if args.json:
        emit_json(result)
    else:
        _print(result)
    return 0 if result["ok"] else TARGETS_MISSED


def _kept(args) -> list[dict]:
    """The records of this scenario, seed and controller already in --results (with --resume)."""
    if not args.resume:
        return []
    records = ResultsStore(Path(args.results)).load()
    for r in records:
        if not isinstance(r, dict) or "outcome" not in r or "run" not in r:
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST,
                f"{args.results} is not a results file of bench robust",
                "--results",
            )
        mine = (args.scenario, args.seed, args.controller, args.events)
        theirs = (
            r.get("scenario"),
            r.get("seed"),
            r.get("controller", "cascade"),
            r.get("with_events", False),
        )
        if theirs != mine:
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST,
                f"{args.results} holds runs of {r.get('scenario')} seed {r.get('seed')} "
                f"({r.get('controller', 'cascade')}, events {r.get('with_events', False)}): "
                "resume with the same --scenario, --seed, --controller and --events, or start "
                "a new results file",
                "--results",
            )
    return records


def _execute(jobs: list[robust.RobustJob], args) -> Iterator[dict]:
    """The jobs' records as they finish: on Dask, on local processes, or here for one worker."""
    if not jobs:
        return
    if args.scheduler:
        yield from _on_dask(jobs, args.scheduler)
    elif args.workers == 1:
        for job in jobs:
            yield robust.run_job(job)
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        context = multiprocessing.get_context("spawn")  # no threads or locks inherited
        with ProcessPoolExecutor(args.workers, mp_context=context) as pool:
            futures = [pool.submit(robust.run_job, job) for job in jobs]
            for future in as_completed(futures):
                yield future.result()


def _on_dask(jobs: list[robust.RobustJob], address: str) -> Iterator[dict]:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            "--scheduler needs dask.distributed: pip install 'balancebot[dask]'",
            "--scheduler",
        ) from None
    try:
        client = Client(address, timeout="10s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"no Dask scheduler at {address}: {exc}", "--scheduler"
        ) from None
    with client:
        futures = client.map(robust.run_job, jobs, pure=False)
        for future in as_completed(futures):
            yield future.result()


def _line(r: dict) -> str:
    clear = r["min_clearance_m"]
    return (
        f"{r['outcome']}, {r['laps']}/{r['laps_requested']} laps, {r['time_s']:.2f} s, "
        f"clearance {100 * clear:.1f} cm, battery {r['plan_battery_v']:.2f} V, "
        f"{r['replans']} replans, {r['wall_s']:.1f} s"
    )


def _plot(records: list[dict], path: Path) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        robust.save_plot(records, path)
    except OSError as exc:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"cannot write {path}: {exc.strerror or exc}", "--plot"
        ) from None
    info(f"wrote {path}")


def _print(result: dict) -> None:
    def num(key: str, unit: str = "", digits: int = 2) -> str:
        value = result[key]
        return "-" if value is None else f"{value:.{digits}f}{unit}"

    print(f"bench robust: {result['scenario']}, {result['runs']} worlds, seed {result['seed']}")
    print(f"  finished {result['finished']}/{result['runs']} ({100 * result['finish_rate']:.0f} %)")
    print(f"  outcomes {result['outcomes']}")
    print(
        f"  time p50 {num('time_p50_s', ' s')}, p95 {num('time_p95_s', ' s')}, nominal "
        f"{num('nominal_time_s', ' s')}: p95 / nominal {num('p95_over_nominal', '', 3)}"
    )
    print(f"  least clearance {num('least_clearance_m', ' m', 4)}; wall {result['wall_s']:.0f} s")
    print(
        f"  replans {result['replans']} ({result['replans_used']} driven) in "
        f"{result['runs_replanned']} runs; slowed for effort in {result['slowed_by_effort']}"
    )
    lost = result["time_lost_per_event_s"]
    if lost is not None:
        print(f"  time lost per event: median {lost['p50']:.2f} s, max {lost['max']:.2f} s")
    print(f"  targets met: {result['targets_met']}")
