"""The planning service's Python client: non-blocking plan requests, health, instance discovery.

    with PlannerClient(zconfig.build_config(mode="client", connect=[ep])) as client:
        handle = client.plan(plan_request.build_request("seed-gates-x10"))
        ...                       # do something else; handle.done() tells when it has ended
        plan = handle.result()    # the plan object, or BalanceBotError with the service's error

The client follows the instances' liveliness tokens (``NS/planner/alive/<id>``) and sends each
request to one instance's own key, the one with the fewest of its requests outstanding
(:mod:`balancebot.transport.planner_dispatch`); with no instance known it falls back to
the shared key ``NS/planner/plan``. When a query ends without any reply (the instance died, even by
``kill -9``: Zenoh closes the query as soon as the connection drops) and time remains, it is
sent once more to another instance; otherwise the caller gets :class:`NoReply` (TIMEOUT).
"""

from __future__ import annotations

import json
import threading
import time

import zenoh
from zenoh.handlers import Callback

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface import plan_reply, plan_request
from balancebot.interface.keys import (
    DEFAULT_NAMESPACE,
    alive_key,
    check_namespace,
    health_key,
    instance_plan_key,
    plan_key,
)
from balancebot.transport.planner_dispatch import InstanceSelector
from balancebot.transport.zconfig import DEFAULT_ENDPOINT, build_config, open_session

REPLY_MARGIN_S = 1.0
"""Seconds a client waits past a request's time limit by default (the service's own margin is
smaller, KILL_GRACE_S)."""
RETRY_MIN_S = 0.05
"""Seconds that must remain before a request without a reply is sent to another instance."""
FINAL_WAIT_S = 1.0
"""Seconds past a request's deadline that ``result()`` waits for Zenoh to close the query."""
DISCOVERY_WAIT_S = 1.0
"""Seconds a new client waits for the liveliness tokens already declared."""


class NoReply(BalanceBotError):
    """TIMEOUT: no instance replied by the deadline (as opposed to a TIMEOUT reply)."""


class PlanHandle:
    """A plan request in flight: ``done()``, ``result(timeout)``, and ``instance`` (who got it)."""

    def __init__(self, client: PlannerClient, payload: bytes, timeout_s: float) -> None:
        self._client = client
        self._payload = payload
        self._timeout_s = timeout_s
        self._deadline = time.monotonic() + timeout_s
        self._lock = threading.Lock()
        self._done = threading.Event()
        self._reply: tuple[bytes, bool] | None = None  # (payload, is_error)
        self._failure: BalanceBotError | None = None
        self._tried: list[str | None] = []

    @property
    def instance(self) -> str | None:
        """The instance asked last (None: the shared key, no instance being known)."""
        return self._tried[-1] if self._tried else None

    @property
    def asked(self) -> tuple[str | None, ...]:
        """Every instance asked, in order (two when the first ended without a reply)."""
        return tuple(self._tried)

    @property
    def replied(self) -> bool:
        return self._reply is not None

    def done(self) -> bool:
        return self._done.is_set()

    def result(self, timeout: float | None = None) -> dict:
        """The plan object; BalanceBotError with the service's error, NoReply if no reply came
        by the request's deadline, TimeoutError if ``timeout`` seconds pass first (the request
        goes on)."""
        if timeout is not None:
            if not self._done.wait(timeout):
                raise TimeoutError("the plan request has not ended yet")
        elif not self._done.wait(max(0.0, self._deadline - time.monotonic()) + FINAL_WAIT_S):
            raise self._no_reply()  # Zenoh should have closed the query by now
        if self._failure is not None:
            raise self._failure
        payload, is_error = self._reply
        return plan_reply.decode_reply(payload, is_error=is_error)["plan"]

    def _send(self) -> None:
        selector = self._client.selector
        instance = selector.acquire(exclude=[i for i in self._tried if i is not None])
        self._tried.append(instance)
        ns = self._client.namespace
        key = plan_key(ns) if instance is None else instance_plan_key(ns, instance)
        try:
            self._client.session.get(
                key,
                Callback(self._on_reply, self._on_final),
                payload=self._payload,
                encoding=zenoh.Encoding.APPLICATION_JSON,
                timeout=max(0.001, self._deadline - time.monotonic()),
            )
        except zenoh.ZError as exc:
            if instance is not None:
                selector.release(instance)
            self._finish(BalanceBotError.of(ErrorCode.INTERNAL, f"cannot send the query: {exc}"))

    def _on_reply(self, reply: zenoh.Reply) -> None:
        with self._lock:
            if self._reply is not None:
                return
            if reply.ok is not None:
                self._reply = (reply.ok.payload.to_bytes(), False)
            else:
                self._reply = (reply.err.payload.to_bytes(), True)

    def _on_final(self) -> None:
        instance = self.instance
        if instance is not None:
            self._client.selector.release(instance)
        if self._reply is not None:
            self._finish(None)
            return
        others = set(self._client.selector.instances()) - set(self._tried)
        if len(self._tried) < 2 and others and self._deadline - time.monotonic() > RETRY_MIN_S:
            self._send()
            return
        self._finish(self._no_reply())

    def _no_reply(self) -> NoReply:
        ns = self._client.namespace
        if not self._client.selector.instances() and self._tried == [None]:
            message = (
                f"no planning service answered on {ns} within {self._timeout_s:g} s; "
                "start one with `balancebot serve`"
            )
        else:
            asked = ", ".join(i or plan_key(ns) for i in self._tried)
            message = f"no reply within {self._timeout_s:g} s (asked {asked})"
        return NoReply.of(ErrorCode.TIMEOUT, message)

    def _finish(self, failure: BalanceBotError | None) -> None:
        self._failure = failure
        self._done.set()


class PlannerClient:
    """A client of the planning service in ``namespace``.

    ``session``: an open Zenoh session (kept open on close), a Zenoh config to open one with,
    or None for client mode on DEFAULT_ENDPOINT. ``discover``: follow the instances' liveliness
    and spread requests over them; without it every request goes to the shared key.
    """

    def __init__(
        self,
        session: zenoh.Session | zenoh.Config | None = None,
        namespace: str = DEFAULT_NAMESPACE,
        *,
        discover: bool = True,
    ) -> None:
        if session is None:
            session = build_config(mode="client", connect=[DEFAULT_ENDPOINT])
        check_namespace(namespace)
        self._owns_session = isinstance(session, zenoh.Config)
        self.session = open_session(session) if self._owns_session else session
        self.namespace = namespace
        self.selector = InstanceSelector()
        self._subscriber = None
        if discover:
            self._discover()

    def _discover(self) -> None:
        liveliness = self.session.liveliness()
        key = alive_key(self.namespace)
        self._subscriber = liveliness.declare_subscriber(key, self._on_liveliness, history=True)
        for reply in liveliness.get(key, timeout=DISCOVERY_WAIT_S):
            if reply.ok is not None:
                self.selector.add(_instance_of(reply.ok.key_expr))

    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        instance = _instance_of(sample.key_expr)
        if sample.kind == zenoh.SampleKind.PUT:
            self.selector.add(instance)
        else:
            self.selector.remove(instance)

    def plan(self, request: dict, timeout: float | None = None) -> PlanHandle:
        """Send a plan request (docs/interface.md, "Zenoh") and return at once. ``timeout`` in
        seconds
        defaults to the request's ``time_limit_s`` plus REPLY_MARGIN_S."""
        try:
            payload = json.dumps(request, allow_nan=False).encode("utf-8")
        except (TypeError, ValueError) as exc:
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST, f"the request cannot be sent as JSON: {exc}"
            ) from None
        if timeout is None:
            limit = request.get("time_limit_s", plan_request.DEFAULT_TIME_LIMIT_S)
            limit = limit if isinstance(limit, int | float) else plan_request.DEFAULT_TIME_LIMIT_S
            timeout = limit + REPLY_MARGIN_S
        handle = PlanHandle(self, payload, timeout)
        handle._send()
        return handle

    def health(self, timeout: float = 2.0) -> list[dict]:
        """The health object of every instance that answers within ``timeout`` seconds (its
        ``ok`` is false while it has no worker ready)."""
        # Every instance replies on the same key: without NONE, Zenoh would keep only one.
        answers = self.session.get(
            health_key(self.namespace),
            target=zenoh.QueryTarget.ALL,
            consolidation=zenoh.ConsolidationMode.NONE,
            timeout=timeout,
        )
        found = []
        for reply in answers:
            if reply.ok is None:
                continue
            try:
                found.append(plan_reply.decode_health(reply.ok.payload.to_bytes()))
            except BalanceBotError:
                continue
        return found

    def wait_for_service(self, count: int = 1, timeout: float = 30.0) -> list[dict]:
        """Wait until ``count`` instances are live and answer health ok; their health objects.
        NoReply if they are not there within ``timeout`` seconds."""
        deadline = time.monotonic() + timeout
        enough = self.selector.wait_until(lambda ids: len(ids) >= count, timeout)
        if self._subscriber is not None and not enough:
            raise NoReply.of(
                ErrorCode.TIMEOUT,
                f"fewer than {count} planning services on {self.namespace} after {timeout:g} s",
            )
        found = [h for h in self.health(max(0.1, deadline - time.monotonic())) if h["ok"]]
        if len(found) < count:
            raise NoReply.of(
                ErrorCode.TIMEOUT,
                f"only {len(found)} of {count} planning "
                f"services on {self.namespace} answered health ok",
            )
        return found

    def close(self) -> None:
        if self._subscriber is not None:
            self._subscriber.undeclare()
            self._subscriber = None
        if self._owns_session:
            self.session.close()

    def __enter__(self) -> PlannerClient:
        return self

    def __exit__(self, *_exc) -> None:
        self.close()


def _instance_of(key_expr: zenoh.KeyExpr) -> str:
    return str(key_expr).rsplit("/", 1)[-1]
