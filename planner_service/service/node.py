"""The planning service on Zenoh (docs/interface.md, "Zenoh"): queryables in front of a worker pool.

An instance declares

- ``NS/planner/plan``: the shared key; a query there reaches one instance (Zenoh sends it to the
  nearest complete queryable);
- ``NS/planner/instance/<id>/plan``: this instance alone, for clients that spread their queries
  over the instances themselves (:mod:`balancebot.transport.planner_dispatch`);
- ``NS/planner/health``;
- the liveliness token ``NS/planner/alive/<id>``, which vanishes when the instance stops or dies.

``<id>`` is the Zenoh session id. Every plan query gets exactly one reply: ``query.reply`` with
the plan, or ``query.reply_err`` with an error object, by its time limit plus KILL_GRACE_S. The
envelope is checked here, in the main process; the scenario and the plan are handled in a worker
(:mod:`balancebot.planner_service.service.workers`), so health replies never wait for a planner.
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import replace
from functools import partial

import zenoh

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface import plan_reply, plan_request, replan_request
from balancebot.interface.keys import (
    DEFAULT_NAMESPACE,
    alive_key,
    check_namespace,
    health_key,
    instance_plan_key,
    plan_key,
)
from balancebot.planner_service.service.workers import Outcome, WorkerPool
from balancebot.scenario.arena_update import Arenas, arena_key, decode_update
from balancebot.transport.arena_state import ask_state, declare_state

logger = logging.getLogger(__name__)

KILL_GRACE_S = 0.25
"""Seconds past a request's time limit before its worker is killed and TIMEOUT is replied."""


class PlanningService:
    """One instance of the service on an open ``session``, planning with ``pool``.

    ``start()`` declares the queryables and the liveliness token; ``stop(grace_s)`` withdraws
    them, lets running plans finish for up to ``grace_s`` seconds and stops the pool.
    """

    def __init__(
        self, session: zenoh.Session, pool: WorkerPool, *, namespace: str = DEFAULT_NAMESPACE
    ) -> None:
        self.session = session
        self.pool = pool
        self.namespace = check_namespace(namespace)
        self.instance = str(session.zid())
        self._declared: list = []
        self.arenas = Arenas()
        """The arena updates heard on NS/arena/update, applied to every plan of their scenario."""

    def start(self) -> None:
        ns = self.namespace
        for key, handler in (
            (plan_key(ns), self._on_plan),
            (instance_plan_key(ns, self.instance), self._on_plan),
            (health_key(ns), self._on_health),
        ):
            self._declared.append(
                self.session.declare_queryable(key, partial(handler, key), complete=True)
            )
        self._declared.append(self.session.declare_subscriber(arena_key(ns), self._on_arena))
        # The arena as it is (for processes started later) and, from those started before us,
        # what was changed before we came (docs/interface.md, NS/arena/state).
        self._declared.append(declare_state(self.session, ns, self.arenas))
        self.arena_asked = ask_state(self.session, ns, self._on_arena_state)
        self._declared.append(self.arena_asked)
        # Declared last, so a client that sees the token finds the queryables already there.
        self._declared.append(self.session.liveliness().declare_token(alive_key(ns, self.instance)))

    def stop(self, grace_s: float) -> None:
        for entity in reversed(self._declared):
            entity.undeclare()
        self._declared.clear()
        self.pool.shutdown(grace_s)

    def _on_plan(self, key: str, query: zenoh.Query) -> None:
        received = time.monotonic()
        try:
            request = plan_request.decode_request(_payload(query))
        except BalanceBotError as exc:
            self._answer(key, query, exc)
            return
        except Exception as exc:  # a bug of ours must still get its one reply
            self._answer(key, query, _internal(exc))
            return
        arena = self.arenas.get(replan_request.scenario_name(request) or "")
        if arena is not None:
            request = replace(request, arena=arena)
        deadline = received + request.time_limit_s + KILL_GRACE_S
        self.pool.submit(request, deadline, partial(self._answer, key, query))

    def _on_arena(self, sample: zenoh.Sample) -> None:
        """An arena update: kept for the plans of its scenario (a bad one is said and dropped)."""
        try:
            update = decode_update(sample.payload.to_bytes())
        except BalanceBotError as exc:
            logger.warning("balancebot serve: an arena update was refused: %s", exc)
            return
        if self.arenas.apply(update):
            logger.info(
                "balancebot serve: arena of %s updated (seq %d)", update.scenario, update.seq
            )

    def _on_arena_state(self, snapshot) -> None:
        """The arena of a scenario as another process holds it (asked at start)."""
        if self.arenas.apply(snapshot):
            logger.info(
                "balancebot serve: arena of %s as it is (seq %d)", snapshot.scenario, snapshot.seq
            )

    def _answer(self, key: str, query: zenoh.Query, outcome: Outcome) -> None:
        """Send the one reply of a plan query, then close the query."""
        with query:
            try:
                self._reply(key, query, outcome)
            except zenoh.ZError as exc:  # e.g. the session closed under us: nothing to tell
                logger.error("balancebot serve: could not send a reply: %s", exc)

    def _reply(self, key: str, query: zenoh.Query, outcome: Outcome) -> None:
        if isinstance(outcome, dict):
            try:
                payload = plan_reply.ok_reply(outcome, self.instance)
            except ValueError as exc:  # a plan with NaN cannot be written as JSON
                outcome = _internal(exc)
            else:
                query.reply(key, payload, encoding=zenoh.Encoding.APPLICATION_JSON)
                return
        query.reply_err(
            plan_reply.error_reply(outcome, self.instance), encoding=zenoh.Encoding.APPLICATION_JSON
        )

    def _on_health(self, key: str, query: zenoh.Query) -> None:
        stats = self.pool.stats()
        with query:
            query.reply(
                key,
                plan_reply.health_reply(
                    workers=stats.size,
                    instance=self.instance,
                    busy=stats.busy,
                    queued=stats.queued,
                    ready=stats.ready,
                    pid=os.getpid(),
                    worker_pids=list(stats.pids),
                ),
                encoding=zenoh.Encoding.APPLICATION_JSON,
            )


def _payload(query: zenoh.Query) -> bytes | None:
    payload = query.payload
    return None if payload is None else payload.to_bytes()


def _internal(exc: Exception) -> BalanceBotError:
    logger.error("balancebot serve: internal error: %s: %s", type(exc).__name__, exc)
    return BalanceBotError.of(ErrorCode.INTERNAL, f"the service failed: {type(exc).__name__}")
