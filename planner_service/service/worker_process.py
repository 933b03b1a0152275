"""A planning worker process of ``balancebot serve``: the child side of :mod:`.workers`.

Started as ``python -m balancebot.planner_service.service.worker_process --fd FD --parent PID
--plan-function MOD:FN``. It loads the planning function, plans a tiny warm-up mission (so
imports and compiled kernels are loaded before the first request's budget starts), says
"ready", then plans one request at a time: ``(job_id, PlanRequest)`` in, ``("result", job_id,
"ok", plan JSON)`` or ``("result", job_id, "error", [problem objects])`` out. ``None`` or the end
of its socket stops it; it also dies with the service (``PR_SET_PDEATHSIG`` on Linux).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import signal
from collections.abc import Callable
from multiprocessing.connection import Connection

from balancebot.errors import BalanceBotError, ErrorCode, Problem
from balancebot.interface.plan_request import PlanRequest
from balancebot.planner_service.service import intake
from balancebot.processes import die_with_parent

logger = logging.getLogger(__name__)

DEFAULT_PLAN_FUNCTION = "balancebot.planner_service.mission.planner:plan_mission"


def resolve_plan_function(path: str) -> Callable:
    """``module:function`` to the function; BalanceBotError if it cannot be imported."""
    module_name, _, name = path.partition(":")
    try:
        function = getattr(importlib.import_module(module_name), name)
    except (ImportError, AttributeError, ValueError) as exc:
        raise BalanceBotError.of(
            ErrorCode.INTERNAL, f"cannot load the planning function {path!r}: {exc}"
        ) from None
    if not callable(function):
        raise BalanceBotError.of(ErrorCode.INTERNAL, f"{path!r} is not callable")
    return function


WARMUP_REQUEST = PlanRequest(
    scenario={
        "name": "warmup",
        "arena": {"xmin": 0.0, "xmax": 1.0, "ymin": 0.0, "ymax": 1.0},
        "robot": {"max_width": 0.1},
        "start": {"x": 0.2, "y": 0.2},
        "goal": {"x": 0.8, "y": 0.8},
    },
    time_limit_s=5.0,
)
"""A tiny mission each worker plans before it reports ready, so that imports and compiled
kernels are loaded before the first request's time budget starts."""


def run_job(plan: Callable, request: PlanRequest, *, quiet: bool = False) -> tuple[str, object]:
    """Plan one request: ("ok", plan JSON) or ("error", [problem objects])."""
    try:
        scenario, options = intake.resolve(request)
        if request.replan:
            from balancebot.planner_service.mission.replan import plan_from_state

            body = plan_from_state(scenario, options, **request.replan_args()).to_json()
        else:
            body = plan(scenario, options).to_json()
        if request.arena is not None:
            body["arena_seq"] = request.arena.seq
        return "ok", body
    except BalanceBotError as exc:
        return "error", [p.to_json() for p in exc.problems]
    except Exception as exc:  # a planner bug: the caller gets INTERNAL, the worker lives on
        message = f"the planner failed: {type(exc).__name__}: {exc}"
        if not quiet:
            logger.warning("balancebot serve: %s", message)
        return "error", [Problem(ErrorCode.INTERNAL, message).to_json()]


def worker_main(conn: Connection, parent: int, plan_function: str) -> None:
    # Ctrl-C reaches the whole process group; the service decides when its workers stop.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(parent, signal.SIGKILL)
    try:
        plan = resolve_plan_function(plan_function)
    except BalanceBotError as exc:
        conn.send(("fatal", exc.message))
        return
    run_job(plan, WARMUP_REQUEST, quiet=True)
    conn.send(("ready", os.getpid()))
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        job_id, request = message
        status, body = run_job(plan, request)
        conn.send(("result", job_id, status, body))


def _main() -> None:
    parser = argparse.ArgumentParser(description="a planning worker of `balancebot serve`")
    parser.add_argument("--fd", type=int, required=True)
    parser.add_argument("--parent", type=int, required=True)
    parser.add_argument("--plan-function", default=DEFAULT_PLAN_FUNCTION)
    args = parser.parse_args()
    worker_main(Connection(args.fd), args.parent, args.plan_function)


if __name__ == "__main__":
    _main()
