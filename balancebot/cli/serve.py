"""``balancebot serve``: run one instance of the planning service (docs/interface.md, "Zenoh").

Without endpoints it listens on tcp/127.0.0.1:7447, where ``balancebot query`` looks first. To
join a Zenoh network instead, ``--connect`` to a router (``balancebot router``, or zenohd) and
start as many instances as you like: clients spread their requests over them. SIGINT or SIGTERM
stops it gracefully: no new requests, running plans finish (or get an error after
``--grace``), workers are stopped, exit status 0.
"""

from __future__ import annotations

import os
import signal
import threading

from balancebot.cli.common import bounded_float, bounded_int, formatter, info
from balancebot.cli.zenoh_args import add_zenoh_arguments
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface.keys import DEFAULT_NAMESPACE, check_namespace
from balancebot.planner_service.service.node import PlanningService
from balancebot.planner_service.service.workers import DEFAULT_PLAN_FUNCTION, WorkerPool
from balancebot.transport import zconfig

DEFAULT_WORKERS = max(1, min(os.cpu_count() or 1, 8))
MAX_WORKERS = 64
WORKER_START_S = 120.0
"""Seconds the workers may take to start (the first start compiles the planners' kernels)."""


def register(sub) -> None:
    parser = sub.add_parser(
        "serve",
        help="run the planning service on Zenoh",
        description=__doc__.replace("``", ""),
        formatter_class=formatter,
    )
    add_zenoh_arguments(
        parser,
        listen_help="Zenoh endpoint to listen on, repeatable (default: "
        f"{zconfig.DEFAULT_ENDPOINT} when no --connect or --zenoh-config is given)",
        connect_help="Zenoh endpoint to connect to, e.g. a router; repeatable",
        default_mode="peer",
    )
    parser.add_argument(
        "--namespace",
        default=DEFAULT_NAMESPACE,
        metavar="NS",
        help="key prefix of the service's key expressions",
    )
    parser.add_argument(
        "--workers",
        type=bounded_int(1, MAX_WORKERS),
        default=DEFAULT_WORKERS,
        metavar="N",
        help="planning processes: requests planned at the same time",
    )
    parser.add_argument(
        "--grace",
        type=bounded_float(0.0, 3600.0),
        default=10.0,
        metavar="S",
        help="seconds running plans get to finish after SIGINT/SIGTERM",
    )
    parser.add_argument(
        "--plan-function",
        default=DEFAULT_PLAN_FUNCTION,
        metavar="MOD:FN",
        help="import path of the planning function (plugins and tests)",
    )
    parser.set_defaults(func=run)


def run(args) -> int:
    if not 1 <= args.workers <= MAX_WORKERS:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            f"--workers must be in [1, {MAX_WORKERS}], got {args.workers}",
            "--workers",
        )
    check_namespace(args.namespace)
    listen = args.listen
    if not listen and not args.connect and args.zenoh_config is None:
        listen = [zconfig.DEFAULT_ENDPOINT]
    config = zconfig.build_config(
        mode=args.mode, listen=listen, connect=args.connect, config_file=args.zenoh_config
    )
    stop = _stop_on_signals()
    session = _open(config, defaulted=listen is not args.listen)
    pool = WorkerPool(args.workers, args.plan_function)
    try:
        pool.start(WORKER_START_S)
    except BalanceBotError:
        session.close()
        raise
    service = PlanningService(session, pool, namespace=args.namespace)
    try:
        service.start()
        where = ", ".join(zconfig.endpoints(config, "listen")) or "(no listener)"
        via = ", ".join(zconfig.endpoints(config, "connect"))
        info(
            f"balancebot serve: serving on {where}{f' via {via}' if via else ''} namespace "
            f"{args.namespace} workers {args.workers} (instance {service.instance})"
        )
        while not stop.wait(0.5):
            if not pool.alive():
                raise BalanceBotError.of(ErrorCode.INTERNAL, "the planning workers stopped")
        info("balancebot serve: stopping")
    finally:
        service.stop(args.grace)
        session.close()
    return 0


def _open(config, *, defaulted: bool):
    try:
        return zconfig.open_session(config, what="the planning service's Zenoh session")
    except BalanceBotError as exc:
        if not defaulted:
            raise
        raise BalanceBotError.of(
            exc.code,
            f"{exc.message}. Is a router or another service there? Then join it with "
            f"--connect {zconfig.DEFAULT_ENDPOINT}, or listen elsewhere with --listen",
            exc.field,
        ) from None


def _stop_on_signals() -> threading.Event:
    """An event set by the first SIGINT or SIGTERM; the second one ends the process at once."""
    stop = threading.Event()

    def handler(signum, _frame):
        if stop.is_set():
            os._exit(128 + signum)  # a user who insists: workers die with us (PDEATHSIG)
        stop.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return stop
