"""``balancebot bench service``: latency and throughput of the planning service on loopback.

Opens a Zenoh peer on tcp/127.0.0.1:0 (the kernel picks the port as it binds), starts
``balancebot serve`` with W workers connected to it (a child that dies with the benchmark,
whatever ends it), waits for its health reply,
then runs N client threads for S seconds, each sending its next request as soon as the last one
ended. Counts ``replies`` (plans), ``errors`` (error replies) and ``lost`` (no reply by the
request's deadline); ``throughput_per_s`` is replies per second; latency percentiles are over
the plans, from send to reply, and ``planning_ms`` gives the planner's own time for the same
plans, so the difference is what the service adds. With ``--replan F`` that fraction of the
requests are replans (a robot state and progress, docs/interface.md): states drawn along the
scenario's time plan, seeded, with a small offset; their latency is ``replan_ms``.
Stops the service (SIGTERM) and checks that it exits cleanly.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import tempfile
import threading
import time
import uuid
from dataclasses import dataclass, field

import numpy as np

from balancebot.cli.common import (
    add_json_flag,
    bounded_float,
    bounded_int,
    emit_json,
    formatter,
    info,
)
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface import plan_request
from balancebot.interface.plan import PLANNER_IDS
from balancebot.processes import subcommand
from balancebot.transport import zconfig
from balancebot.transport.planner_client import NoReply, PlannerClient

START_TIMEOUT_S = 180.0
WARMUP_REQUESTS = 2


def register(sub) -> None:
    parser = sub.add_parser(
        "service",
        help="latency and throughput of the planning service",
        description=__doc__.replace("``", ""),
        formatter_class=formatter,
    )
    parser.add_argument(
        "--clients",
        type=bounded_int(1, 64),
        default=1,
        metavar="N",
        help="client threads sending requests back to back",
    )
    parser.add_argument(
        "--seconds",
        type=bounded_float(0.0, 3600.0, open_lo=True),
        default=5.0,
        metavar="S",
        help="how long the clients run",
    )
    parser.add_argument(
        "--workers",
        type=bounded_int(1, 64),
        default=1,
        metavar="W",
        help="worker processes of the service",
    )
    parser.add_argument("--planner", default="astar", choices=PLANNER_IDS, help="planner id")
    parser.add_argument("--scenario", default="seed-gates-x10", help="a shipped scenario")
    parser.add_argument(
        "--time-limit",
        type=bounded_float(0.0, plan_request.MAX_TIME_LIMIT_S, open_lo=True),
        default=plan_request.DEFAULT_TIME_LIMIT_S,
        metavar="S",
        help="time_limit_s of each request",
    )
    parser.add_argument(
        "--replan",
        type=bounded_float(0.0, 1.0),
        default=0.0,
        metavar="F",
        help="fraction of the requests that are replans from a robot state",
    )
    parser.add_argument("--seed", type=bounded_int(0, 2**32 - 1), default=0, help="replan states")
    add_json_flag(parser)
    parser.set_defaults(func=run)


@dataclass
class Tally:
    """What the clients saw; appended to by several threads under ``lock``."""

    latencies_s: list[float] = field(default_factory=list)
    planning_s: list[float] = field(default_factory=list)
    replan_s: list[float] = field(default_factory=list)
    replan_planning_s: list[float] = field(default_factory=list)
    replan_errors: int = 0
    errors: int = 0
    lost: int = 0
    error_codes: dict[str, int] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def record(
        self,
        latency_s: float | None,
        plan: dict | None,
        error: BalanceBotError | None,
        replan: bool = False,
    ) -> None:
        with self.lock:
            if replan and error is None:
                self.replan_s.append(latency_s)
                self.replan_planning_s.append(plan["planning_time_s"])
            elif replan and not isinstance(error, NoReply):
                self.replan_errors += 1
            if error is None:
                self.latencies_s.append(latency_s)
                self.planning_s.append(plan["planning_time_s"])
            elif isinstance(error, NoReply):
                self.lost += 1
            else:
                self.errors += 1
                self.error_codes[str(error.code)] = self.error_codes.get(str(error.code), 0) + 1


def run(args) -> int:
    _check(args)
    request = plan_request.build_request(
        args.scenario, planner=args.planner, time_limit_s=args.time_limit
    )
    namespace = f"bench-{uuid.uuid4().hex[:8]}"
    load_before = os.getloadavg()[0]
    config = zconfig.reporting_locators(zconfig.peer_config([], ["tcp/127.0.0.1:0"]))
    with contextlib.closing(zconfig.open_session(config, what="the benchmark")) as session:
        (endpoint,) = zconfig.listening_locators(session)
        with tempfile.TemporaryFile() as log, _service(endpoint, namespace, args.workers, log) as p:
            client = _connect(session, namespace, p, log)
            try:
                for _ in range(WARMUP_REQUESTS * args.workers):
                    client.plan(request).result()
                mix = _replan_mix(client, args) if args.replan > 0 else None
                tally, elapsed = _drive(client, request, args.clients, args.seconds, mix)
                fresh = _fresh_plans(client, mix) if mix is not None else []
            finally:
                client.close()
    result = _report(args, tally, elapsed)
    result["load_1m"] = [load_before, os.getloadavg()[0]]
    result.update(_replan_figures(tally, fresh))
    if args.json:
        emit_json(result)
    else:
        p = {k: "-" if v is None else f"{v:.1f}" for k, v in result["latency_ms"].items()}
        print(
            f"{result['replies']} replies, {result['errors']} errors, {result['lost']} lost in "
            f"{elapsed:.1f} s: {result['throughput_per_s']:.1f}/s; latency p50 {p['p50']} ms, "
            f"p90 {p['p90']} ms, p99 {p['p99']} ms"
        )
        if args.replan > 0:
            r = {k: "-" if v is None else f"{v:.1f}" for k, v in result["replan_ms"].items()}
            print(
                f"{result['replans']} replans, {result['replan_errors']} refused; replan "
                f"latency p50 {r['p50']} ms, p95 {r['p95']} ms, p99 {r['p99']} ms"
            )
            ratio, fresh_ms = result["replan_to_fresh"], result["fresh_plan_ms"]["p50"]
            if ratio is not None:
                print(
                    f"replan p95 / fresh plan p50 ({fresh_ms:.1f} ms, same run): {ratio:.3f}; "
                    f"load {result['load_1m'][0]:.1f} -> {result['load_1m'][1]:.1f}"
                )
    return 0


def _check(args) -> None:
    for name, value in (("--clients", args.clients), ("--workers", args.workers)):
        if value < 1:
            raise BalanceBotError.of(ErrorCode.INVALID_REQUEST, f"{name} must be at least 1", name)
    if not args.seconds > 0:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, "--seconds must be positive", "--seconds"
        )


@contextlib.contextmanager
def _service(endpoint: str, namespace: str, workers: int, log):
    command = subcommand(
        ["serve", "--connect", endpoint, "--namespace", namespace, "--workers", str(workers)]
    )
    proc = subprocess.Popen(
        command, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=log
    )
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
        try:
            status = proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
            status = proc.wait()
        if status != 0:
            info(f"balancebot bench service: the service exited with status {status}")


def _connect(session, namespace: str, proc: subprocess.Popen, log) -> PlannerClient:
    client = PlannerClient(session, namespace)
    deadline = time.monotonic() + START_TIMEOUT_S
    while True:
        try:
            client.wait_for_service(1, 1.0)
            return client
        except BalanceBotError:
            if proc.poll() is not None or time.monotonic() > deadline:
                client.close()
                raise _start_failure(proc, log) from None


def _start_failure(proc: subprocess.Popen, log) -> BalanceBotError:
    log.seek(0)
    tail = log.read().decode("utf-8", errors="replace").strip().splitlines()[-3:]
    status = proc.poll()
    state = f"exited with status {status}" if status is not None else "did not answer"
    return BalanceBotError.of(
        ErrorCode.INTERNAL, f"the benchmark's service {state}: {' | '.join(tail)}"
    )


class ReplanMix:
    """Replan requests drawn along a time plan of the benchmark's scenario (seeded): the
    robot at a sample of the trajectory, offset by about 3 cm and 0.05 rad, at its speed, with
    the progress its reference time implies; ``fraction`` of all requests."""

    def __init__(self, base: dict, plan: dict, fraction: float, seed: int) -> None:
        from balancebot.interface.trajectory import from_wire

        self.base, self.fraction = base, fraction
        self.rows = from_wire(plan["trajectory"]).rows()
        gates = [w for w in plan["waypoints"] if w["kind"] == "cross"]
        self.per_lap = len(dict.fromkeys(w["gate"] for w in gates)) or 1
        self.crossings = _crossing_times(self.rows, gates)
        self._rng = np.random.default_rng(seed)
        self._lock = threading.Lock()

    def next(self) -> tuple[dict, bool]:
        """The next request and whether it is a replan."""
        with self._lock:
            if self._rng.random() >= self.fraction:
                return self.base, False
            row = self.rows[self._rng.integers(0, max(1, len(self.rows) - 25))]
            dx, dy, dth = self._rng.normal(0.0, (0.03, 0.03, 0.05))
        passed = int(np.searchsorted(self.crossings, row[0], side="right"))
        state = {"x": row[1] + dx, "y": row[2] + dy, "theta": row[3] + dth, "v": row[4]}
        lap, next_gate = divmod(passed, self.per_lap)
        if passed == len(self.crossings):  # every gate passed: on the way to the goal
            lap, next_gate = lap - 1, self.per_lap
        progress = {"next_gate": next_gate, "lap": lap + 1}
        return {**self.base, "state": state, "progress": progress}, True


def _crossing_times(rows: np.ndarray, gates: list[dict]) -> np.ndarray:
    from balancebot.controller.tracking.trajectory import waypoint_times

    return np.asarray(waypoint_times(rows, [(w["x"], w["y"]) for w in gates]))


FRESH_PLANS = 3
"""Fresh time plans of the replans' scenario timed after the replans, in the same run."""


def _fresh_plans(client: PlannerClient, mix: ReplanMix) -> list[float]:
    """Latencies of :data:`FRESH_PLANS` fresh time plans (the replans' base request), s: what
    a replan saves, measured under the same load."""
    out = []
    for _ in range(FRESH_PLANS):
        sent = time.perf_counter()
        client.plan(mix.base).result()
        out.append(time.perf_counter() - sent)
    return out


def _replan_figures(tally: Tally, fresh_s: list[float]) -> dict:
    """The replans' own planning time, the fresh plans' latency and replan p95 over fresh p50."""
    replan = _percentiles(tally.replan_s, (95,))["p95"]
    fresh = _percentiles(fresh_s, (50,))["p50"]
    return {
        "replan_planning_ms": _percentiles(tally.replan_planning_s, (50, 95)),
        "fresh_plan_ms": {"p50": fresh},
        "replan_to_fresh": None if replan is None or not fresh else replan / fresh,
    }


def _replan_mix(client: PlannerClient, args) -> ReplanMix:
    base = plan_request.build_request(
        args.scenario, planner=args.planner, time_limit_s=args.time_limit, objective="time"
    )
    plan = client.plan(base).result()
    return ReplanMix(base, plan, args.replan, args.seed)


def _drive(client: PlannerClient, request: dict, clients: int, seconds: float, mix=None):
    tally = Tally()
    start = time.perf_counter()
    end = start + seconds

    def loop() -> None:
        while time.perf_counter() < end:
            sent = time.perf_counter()
            ask, replan = mix.next() if mix is not None else (request, False)
            try:
                plan = client.plan(ask).result()
                tally.record(time.perf_counter() - sent, plan, None, replan)
            except BalanceBotError as exc:
                tally.record(None, None, exc, replan)

    threads = [threading.Thread(target=loop, name=f"bench-client-{i}") for i in range(clients)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    return tally, time.perf_counter() - start


def _report(args, tally: Tally, elapsed: float) -> dict:
    pct = _percentiles(tally.latencies_s)
    return {
        "ok": True,
        "clients": args.clients,
        "workers": args.workers,
        "seconds": round(elapsed, 3),
        "replies": len(tally.latencies_s),
        "errors": tally.errors,
        "lost": tally.lost,
        "throughput_per_s": len(tally.latencies_s) / elapsed,
        "latency_ms": pct,
        # The planner's own time for the same replies: latency minus this is the service's share.
        "planning_ms": _percentiles(tally.planning_s),
        "planner": args.planner,
        "scenario": args.scenario,
        "error_codes": tally.error_codes,
        "cpu_count": os.cpu_count(),
        "replan_fraction": args.replan,
        "replans": len(tally.replan_s),
        "replan_errors": tally.replan_errors,
        "replan_ms": _percentiles(tally.replan_s, (50, 90, 95, 99)),
    }


def _percentiles(seconds: list[float], quantiles=(50, 90, 99)) -> dict:
    ms = np.asarray(seconds) * 1000.0
    return {f"p{q}": float(np.percentile(ms, q)) if ms.size else None for q in quantiles}
