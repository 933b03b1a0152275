"""The Zenoh side of ``balancebot control``: telemetry out, ``cmd_vel`` and estop in, the plan and
the service's health, none of which ever blocks the control loop.

- :class:`ControlLink` declares the publisher of ``NS/robot/telemetry`` and the subscribers of
  ``NS/robot/cmd_vel``, ``NS/robot/estop`` and ``NS/robot/resume``. Their callbacks run on
  Zenoh's threads and only leave the latest set-point (with its arrival time), the estop flag
  and the resume flag for the loop to take.
- :class:`PlanFetch` asks for the plan and re-asks, :data:`RETRY_S` apart, while requests end
  without a reply (no service yet, or one that died) or with a malformed one (said, then asked
  again), until its deadline; an error reply (a bad scenario, no path) ends it at once. A reply
  is read on a thread of its own, not the loop's: decoded, checked and handed to ``prepare``
  (the controller's: the trajectory decoded, checked against the robot's limits and prepared
  for tracking, ``controller/mission/plan_intake.py``); a plan that ``prepare`` refuses is a
  malformed reply too, so a balancing robot keeps balancing while it asks again.
- :class:`HealthMonitor` queries ``NS/planner/health`` every :data:`HEALTH_PERIOD_S` on its own
  thread; the service counts as lost when a query gets no reply within
  :data:`HEALTH_TIMEOUT_S`.
"""

from __future__ import annotations

import logging
import sys
import threading
import time
from collections.abc import Callable

import zenoh

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface.commands import parse_cmd_vel
from balancebot.interface.keys import cmd_vel_key, estop_key, resume_key, telemetry_key
from balancebot.interface.plan_check import malformed
from balancebot.interface.plan_reply import MalformedReply
from balancebot.scenario.arena_update import Arenas, arena_key
from balancebot.transport.arena_state import ask_state, declare_state
from balancebot.transport.planner_client import NoReply, PlannerClient

RETRY_S = 1.0
"""Seconds between two plan requests that got no reply."""
READ_SWITCH_S = 0.0005
"""Python's thread switch interval, s, while a reply is read (the loop waits at most this)."""
HEALTH_PERIOD_S = 0.5
HEALTH_TIMEOUT_S = 1.0

logger = logging.getLogger(__name__)


class Inbox:
    """What the subscribers heard: the latest set-point and whether an estop came."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._command: tuple[float, float, float] | None = None
        self.estop = threading.Event()
        self._resume = threading.Event()
        self.rejected = 0
        """cmd_vel messages that were not valid set-points (ignored)."""
        self.last_command_at: float | None = None
        """time.monotonic() when the last valid set-point arrived (None: none yet)."""
        self._arena: list = []
        self.arena_refused: str | None = None
        """What was wrong with the last arena update that was not one."""
        self.arenas = Arenas()
        """Every scenario's arena as heard (answered on NS/arena/state to later processes)."""

    def on_arena(self, sample: zenoh.Sample) -> None:
        from balancebot.scenario.arena_update import decode_update

        try:
            update = decode_update(sample.payload.to_bytes())
        except BalanceBotError as exc:
            self.arena_refused = exc.message
            return
        self.on_arena_state(update)

    def on_arena_state(self, update) -> None:
        """An update, or the whole arena as another process holds it (asked at start)."""
        self.arenas.apply(update)
        with self._lock:
            self._arena.append(update)

    def take_arena(self) -> list:
        """The arena updates that arrived since the last call, in order."""
        with self._lock:
            updates, self._arena = self._arena, []
        return updates

    def on_cmd_vel(self, sample: zenoh.Sample) -> None:
        command = parse_cmd_vel(sample.payload.to_bytes())
        with self._lock:
            if command is None:
                self.rejected += 1
            else:
                self.last_command_at = time.monotonic()
                self._command = (*command, self.last_command_at)

    def on_estop(self, _sample: zenoh.Sample) -> None:
        # Any message on the estop key disarms: a malformed stop request is still one.
        self.estop.set()

    def on_resume(self, _sample: zenoh.Sample) -> None:
        # Any message on the resume key asks: it carries nothing but the asking.
        self._resume.set()

    def take_resume(self) -> bool:
        """Whether a resume arrived since the last call."""
        asked = self._resume.is_set()
        self._resume.clear()
        return asked

    def take_command(self) -> tuple[float, float, float] | None:
        """The set-point that arrived since the last call: (linear, angular, monotonic time)."""
        with self._lock:
            command, self._command = self._command, None
        return command


class ControlLink:
    """Telemetry publisher, cmd_vel and estop subscribers, and a planner client on ``session``."""

    def __init__(self, session: zenoh.Session, namespace: str) -> None:
        self.session = session
        self.namespace = namespace
        self.inbox = Inbox()
        self.published = 0
        self._entities = []
        try:
            self._publisher = session.declare_publisher(
                telemetry_key(namespace), encoding=zenoh.Encoding.APPLICATION_JSON
            )
            self._entities.append(self._publisher)
            for key, handler in (
                (cmd_vel_key(namespace), self.inbox.on_cmd_vel),
                (estop_key(namespace), self.inbox.on_estop),
                (arena_key(namespace), self.inbox.on_arena),
                (resume_key(namespace), self.inbox.on_resume),
            ):
                self._entities.append(session.declare_subscriber(key, handler))
            self._entities.append(declare_state(session, namespace, self.inbox.arenas))
            self.arena_asked = ask_state(session, namespace, self.inbox.on_arena_state)
            self._entities.append(self.arena_asked)
        except zenoh.ZError as exc:
            self.close()
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST, f"bad namespace {namespace!r}: {exc}", "--namespace"
            ) from None
        self.client: PlannerClient | None = None

    def planner(self) -> PlannerClient:
        """The planning service's client (created on first use: discovery takes a second)."""
        if self.client is None:
            self.client = PlannerClient(self.session, self.namespace)
        return self.client

    def publish(self, payload: bytes) -> None:
        self._publisher.put(payload)
        self.published += 1

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
            self.client = None
        for entity in reversed(self._entities):
            entity.undeclare()
        self._entities.clear()


class PlanFetch:
    """A plan request that is re-sent while it gets no reply, polled without blocking; a reply
    is read and given to ``prepare`` (default: the plan itself) on a thread of its own."""

    def __init__(
        self,
        client: PlannerClient,
        request: dict,
        timeout_s: float,
        now: float,
        where: str,
        prepare: Callable[[dict], object] | None = None,
    ) -> None:
        self.client = client
        self.prepare = prepare if prepare is not None else (lambda plan: plan)
        self.request = request
        self.deadline = now + timeout_s
        self.timeout_s = timeout_s
        self.where = where
        self.attempts = 0
        self.malformed: str | None = None
        """What was wrong with the last malformed reply, if one came."""
        self._handle = None
        self._next_try = now
        self._reading: threading.Thread | None = None
        self._read: tuple[object, BalanceBotError | None] = (None, None)

    def poll(self, now: float) -> object | None:
        """The prepared plan once it has come; None meanwhile. Raises BalanceBotError when the
        service answered with an error, or TIMEOUT when nobody answered by the deadline."""
        if self._reading is not None:
            return self._take_read(now)
        if self._handle is None:
            if now < self._next_try:
                return None
            if now >= self.deadline:
                raise self._gave_up()
            self.attempts += 1
            attempt_s = max(0.1, self.deadline - now)
            self._handle = self.client.plan(self.request, timeout=attempt_s)
            return None
        if not self._handle.done():
            return None
        handle, self._handle = self._handle, None
        self._reading = threading.Thread(
            target=self._read_reply, args=(handle,), name="plan-read", daemon=True
        )
        self._reading.start()
        return None

    def wait_read(self, timeout: float | None = None) -> None:
        """Wait (at most ``timeout`` s) until a reply being read is read (for shutdown, tests)."""
        if self._reading is not None:
            self._reading.join(timeout)

    def _read_reply(self, handle) -> None:
        """On the reading thread: the reply decoded and prepared, or what stopped it. Python
        hands the interpreter between threads every ``sys.getswitchinterval()`` (5 ms): while
        this reads, the loop thread would wait that long each time it wants it back (a missed
        period), so the interval is :data:`READ_SWITCH_S` meanwhile."""
        interval = sys.getswitchinterval()
        sys.setswitchinterval(READ_SWITCH_S)
        try:
            self._read = self._read_and_prepare(handle)
        finally:
            sys.setswitchinterval(interval)

    def _read_and_prepare(self, handle) -> tuple[object, BalanceBotError | None]:
        try:
            plan = handle.result(timeout=0.0)
        except BalanceBotError as exc:  # NoReply, MalformedReply, or the service's error
            return None, exc
        try:
            return self.prepare(plan), None
        except MalformedReply as exc:
            return None, exc
        except (BalanceBotError, ValueError) as exc:  # a plan this controller must not drive
            field = getattr(exc, "field", None) or "plan"
            where = field if field.startswith("plan") else f"plan.{field}"
            message = getattr(exc, "message", str(exc))
            return None, malformed(where, message)
        except Exception as exc:  # a bug here must not end the controller: the robot balances
            return None, malformed("plan", f"could not be prepared ({exc!r})")

    def _take_read(self, now: float) -> object | None:
        if self._reading.is_alive():
            return None
        self._reading = None
        prepared, error = self._read
        self._read = (None, None)
        if isinstance(error, NoReply):
            self._next_try = now + RETRY_S
            return None
        if isinstance(error, MalformedReply):  # not an answer: say so, keep balancing, ask again
            self.malformed = error.message
            logger.info(f"balancebot control: {error.message}; asking again in {RETRY_S:g} s")
            self._next_try = now + RETRY_S
            return None
        if error is not None:
            raise error
        return prepared

    def _gave_up(self) -> BalanceBotError:
        ns = self.client.namespace
        tries = "1 request" if self.attempts == 1 else f"{self.attempts} requests"
        if self.malformed is not None:
            return NoReply.of(
                ErrorCode.TIMEOUT,
                f"no valid plan came on {ns} within {self.timeout_s:g} s ({tries}); the last "
                f"reply: {self.malformed}",
            )
        return NoReply.of(
            ErrorCode.TIMEOUT,
            f"no planning service answered on {ns} ({self.where}) within {self.timeout_s:g} s "
            f"({tries}); start one with `balancebot serve`",
        )


class HealthMonitor:
    """Queries the service's health on a thread; ``alive`` is the last query's verdict: an
    instance answered ok (it has a worker ready). Any failure of the query counts as lost and
    the thread goes on asking."""

    def __init__(self, client: PlannerClient) -> None:
        self.client = client
        self._alive = True
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="health", daemon=True)
        self._thread.start()

    @property
    def alive(self) -> bool:
        return self._alive

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                answers = self.client.health(HEALTH_TIMEOUT_S)
                self._alive = any(h.get("ok") is True for h in answers)
            except Exception:  # a closing session, a bug: the service counts as lost, never dead
                self._alive = False
            self._stop.wait(HEALTH_PERIOD_S)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(HEALTH_TIMEOUT_S + 1.0)
