"""Benchmark runs planned by the Zenoh planning service instead of in this process.

A :class:`ServicePlanner` is a ``PlanFn`` for :class:`~.bench_runs.BenchRunner`: it sends the
case's scenario mapping with the run's planner, seed and grid resolution through
:class:`~.client.PlannerClient`, which spreads the requests over every live instance of the
service. The bench's time limit is per leg, the wire's is per request (shared among the distinct
planned legs, :func:`~balancebot.planner_service.service.intake.leg_time_limit`), so each request
asks for the budget that gives
every leg the bench's limit: a remote run plans under the same per-leg limit as a local one, and
deterministic planners return the same plan.

A request that gets no reply at all (the service is gone) stops the bench with
:class:`~.bench_runs.BenchAbort`: it is not the planner's failure. Every other error reply is the
run's result, as it would be locally.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.evaluation.bench.runs import BenchAbort
from balancebot.evaluation.bench.sets import BenchCase
from balancebot.interface import plan_request
from balancebot.interface.keys import DEFAULT_NAMESPACE
from balancebot.interface.plan import Plan, PlanOptions
from balancebot.interface.plan_check import decode_plan
from balancebot.planner_service.service import intake
from balancebot.transport import zconfig
from balancebot.transport.planner_client import NoReply, PlannerClient

WAIT_FOR_SERVICE_S = 30.0

RUN_TO_COMPLETION = frozenset({"astar", "exact"})
"""Planners that ignore the time limit and always finish (their searches are exhaustive). In
this process nothing stops them; the service enforces every request's budget, so they get the
largest one it allows, and then plan exactly what they plan here."""


def request_budget(case: BenchCase, options: PlanOptions) -> float:
    """The wire's ``time_limit_s`` that gives each planned leg ``options.time_limit_s``."""
    if options.planner in RUN_TO_COMPLETION:
        return plan_request.MAX_TIME_LIMIT_S
    return options.time_limit_s / intake.leg_time_limit(case.scenario, 1.0)


class ServicePlanner:
    """Plans a case through the service; ``workers`` is how many plans its instances run at
    once (the most worth keeping in flight: more would wait in its queues)."""

    def __init__(self, client: PlannerClient, workers: int, reply_margin_s: float) -> None:
        self.client = client
        self.workers = workers
        self.reply_margin_s = reply_margin_s
        self.requests_per_instance: dict[str, int] = {}
        self._lock = threading.Lock()

    def __call__(self, case: BenchCase, options: PlanOptions) -> Plan:
        budget = request_budget(case, options)
        request = plan_request.build_request(
            case.scenario.to_mapping(),
            planner=options.planner,
            time_limit_s=budget,
            seed=options.seed,
            resolution_m=options.resolution_m,
        )
        handle = self.client.plan(request, timeout=budget + self.reply_margin_s)
        try:
            plan = handle.result()
        except NoReply as exc:
            raise BenchAbort(exc.problems) from None
        finally:
            with self._lock:
                name = handle.instance or "(shared key)"
                self.requests_per_instance[name] = self.requests_per_instance.get(name, 0) + 1
        return decode_plan(plan)[0]


@contextmanager
def service_planner(
    connect: Sequence[str],
    *,
    mode: str = "client",
    zenoh_config: str | None = None,
    namespace: str = DEFAULT_NAMESPACE,
    instances: int = 1,
    reply_margin_s: float = 10.0,
) -> Iterator[ServicePlanner]:
    """A :class:`ServicePlanner` once ``instances`` instances of the service answer; the Zenoh
    session is closed on exit."""
    if not connect and zenoh_config is None:
        connect = [zconfig.DEFAULT_ENDPOINT]
    config = zconfig.build_config(mode=mode, connect=connect, config_file=zenoh_config)
    try:
        client = PlannerClient(config, namespace)
    except BalanceBotError as exc:
        where = ", ".join(connect) or "the configured endpoints"
        raise BalanceBotError.of(
            ErrorCode.TIMEOUT,
            f"cannot reach a planning service at {where}: {exc.problems[0].message}",
        ) from None
    try:
        found = client.wait_for_service(instances, WAIT_FOR_SERVICE_S)
        workers = sum(int(h.get("workers", 1)) for h in found)
        yield ServicePlanner(client, max(1, workers), reply_margin_s)
    finally:
        client.close()
