"""The viewer's Zenoh side: telemetry and the plan in, estop (and, with ``--allow-drive``,
``cmd_vel`` and the resume; with ``--allow-arena``, arena updates) out.

The viewer runs as its own Zenoh identity (``--zenoh-config``), so the router's access rules
decide what its console may do: the sample ``viewer`` identity of ``configs/zenoh-secure/`` may
send the estop but not drive. Each command says whether anything receives it (the publisher's
matching status: a subscriber the router lets this identity reach), so the console reports a
command nobody hears as not delivered instead of sent. Subscriber callbacks run on Zenoh's
threads and hand decoded objects on; the plan is also asked for (``NS/robot/plan`` is a
queryable of the controller) every :data:`PLAN_RETRY_S` until one arrives, so a viewer started
after the controller draws it. With ``allow_arena`` it also follows the arena updates
(``NS/arena/update``, and ``NS/arena/state`` once at start) to show what was put down, under
which id, and publishes the console's own.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable

import zenoh

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface.commands import cmd_vel_message
from balancebot.interface.keys import (
    cmd_vel_key,
    estop_key,
    resume_key,
    robot_plan_key,
    telemetry_key,
)
from balancebot.scenario.arena_update import (
    VERSION,
    Arenas,
    arena_key,
    decode_update,
    encode_update,
)
from balancebot.transport.arena_state import ask_state
from balancebot.viz.stream import decode_plan_message

PLAN_RETRY_S = 1.0
PLAN_QUERY_TIMEOUT_S = 2.0


def decode_object(payload: bytes) -> dict | None:
    try:
        message = json.loads(payload)
    except (ValueError, UnicodeDecodeError):
        return None
    return message if isinstance(message, dict) else None


class ViewerEdge:
    """Subscribers of telemetry and plan, the plan query, and the command publishers (the
    driving ones, ``cmd_vel`` and resume, only when ``allow_drive``)."""

    def __init__(
        self,
        session: zenoh.Session,
        namespace: str,
        on_telemetry: Callable[[dict], None],
        on_plan: Callable[[dict], None],
        *,
        allow_drive: bool = False,
        allow_arena: bool = False,
        on_arena: Callable[[list[dict]], None] | None = None,
    ) -> None:
        self.session = session
        self.namespace = namespace
        self._on_telemetry = on_telemetry
        self._on_plan = on_plan
        self._on_arena = on_arena if on_arena is not None else (lambda snapshots: None)
        self.arenas = Arenas()
        """The arena updates heard (with ``allow_arena``): what the console lists."""
        self.scenario_name: str | None = None
        """The name of the scenario the controller shares (the arena the console changes)."""
        self._arena = None
        self.have_plan = threading.Event()
        self._stop = threading.Event()
        self._entities = []
        try:
            # BLOCK: the default drops a put after 1 ms of a full queue; a stop must not be lost.
            self._estop = session.declare_publisher(
                estop_key(namespace),
                encoding=zenoh.Encoding.APPLICATION_JSON,
                congestion_control=zenoh.CongestionControl.BLOCK,
            )
            self._entities.append(self._estop)
            self._cmd_vel = self._resume = None
            if allow_drive:
                self._cmd_vel = session.declare_publisher(
                    cmd_vel_key(namespace), encoding=zenoh.Encoding.APPLICATION_JSON
                )
                self._resume = session.declare_publisher(
                    resume_key(namespace),
                    encoding=zenoh.Encoding.APPLICATION_JSON,
                    congestion_control=zenoh.CongestionControl.BLOCK,
                )
                self._entities += [self._cmd_vel, self._resume]
            if allow_arena:
                # Remote only: our own subscriber below must not count as the update's hearer.
                self._arena = session.declare_publisher(
                    arena_key(namespace),
                    encoding=zenoh.Encoding.APPLICATION_JSON,
                    congestion_control=zenoh.CongestionControl.BLOCK,
                    allowed_destination=zenoh.Locality.REMOTE,
                )
                self._entities.append(self._arena)
                self._entities.append(
                    session.declare_subscriber(arena_key(namespace), self._arena_update)
                )
                self._entities.append(ask_state(session, namespace, self._arena_heard))
            self._entities.append(
                session.declare_subscriber(telemetry_key(namespace), self._telemetry)
            )
            self._entities.append(session.declare_subscriber(robot_plan_key(namespace), self._plan))
        except zenoh.ZError as exc:
            self.close()
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST, f"bad namespace {namespace!r}: {exc}", "--namespace"
            ) from None
        self._asker = threading.Thread(target=self._ask_for_plan, name="plan-query", daemon=True)
        self._asker.start()

    @property
    def controller_heard(self) -> bool:
        """Whether a subscriber of the estop key (a controller) is reachable."""
        return bool(self._estop.matching_status.matching)

    def estop(self) -> bool:
        """Put the estop; whether a subscriber (a controller) receives it."""
        return _put(self._estop, {"version": 1})

    def cmd_vel(self, linear: float, angular: float) -> bool:
        """Put one set-point; whether a subscriber receives it. Refused without
        ``allow_drive``."""
        if self._cmd_vel is None:
            raise PermissionError("driving is off (balancebot viz --allow-drive)")
        if not (math.isfinite(linear) and math.isfinite(angular)):
            raise ValueError("cmd_vel needs finite speeds")
        return _put(self._cmd_vel, cmd_vel_message(linear, angular))

    def resume(self) -> bool:
        """Tell a released robot to go on with its plan; whether a subscriber receives it."""
        if self._resume is None:
            raise PermissionError("driving is off (balancebot viz --allow-drive)")
        return _put(self._resume, {"version": 1})

    def arena(self, change: dict) -> tuple[bool, dict]:
        """Publish one arena update of the shared scenario made of ``change`` (its ``add``,
        ``remove``, ``gates``): ``(whether a subscriber received it, the update)``. Refused
        without ``allow_arena`` (PermissionError); before any plan names the scenario, and as
        :func:`encode_update` refuses a bad one, BalanceBotError (INVALID_REQUEST naming the
        field)."""
        if self._arena is None:
            raise PermissionError("changing the arena is off (balancebot viz --allow-arena)")
        if self.scenario_name is None:
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST,
                "no scenario yet: the controller has not shared its plan (NS/robot/plan)",
                "scenario",
            )
        unknown = sorted(set(change) - {"add", "remove", "gates"})
        if unknown:
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST,
                f"unknown key {unknown[0]!r} (allowed: add, remove, gates)",
                unknown[0],
            )
        held = self.arenas.get(self.scenario_name)
        last = -1 if held is None else held.seq
        update = {
            "version": VERSION,
            "scenario": self.scenario_name,
            # Newer than anything heard, and than any earlier run's (ms since 1970).
            "seq": max(int(time.time() * 1000), last + 1),
            **change,
        }
        payload = encode_update(update)
        delivered = bool(self._arena.matching_status.matching)
        self._arena.put(payload)
        if delivered:  # what is down now, as the others heard it
            self._arena_heard(decode_update(payload))
        return delivered, update

    def _arena_update(self, sample: zenoh.Sample) -> None:
        try:
            update = decode_update(sample.payload.to_bytes())
        except BalanceBotError:
            return  # the controller and the service say so; the console shows what lands
        self._arena_heard(update)

    def _arena_heard(self, update) -> None:
        if self.arenas.apply(update):
            self._on_arena(self.arenas.snapshots())

    def _telemetry(self, sample: zenoh.Sample) -> None:
        message = decode_object(sample.payload.to_bytes())
        if message is not None:
            self._on_telemetry(message)

    def _plan(self, sample: zenoh.Sample) -> None:
        self._take_plan(sample.payload.to_bytes())

    def _take_plan(self, payload: bytes) -> None:
        message = decode_plan_message(payload)
        if message is None:
            return
        scenario = message.get("scenario")
        if isinstance(scenario, dict) and isinstance(scenario.get("name"), str):
            self.scenario_name = scenario["name"]
        if message.get("plan") is not None:
            self.have_plan.set()
        self._on_plan(message)

    def _ask_for_plan(self) -> None:
        key = robot_plan_key(self.namespace)
        while not self._stop.is_set() and not self.have_plan.is_set():
            try:
                replies = self.session.get(key, timeout=PLAN_QUERY_TIMEOUT_S)
                for reply in replies:
                    if reply.ok is not None:
                        self._take_plan(reply.ok.payload.to_bytes())
            except zenoh.ZError:
                return  # the session is closing
            self._stop.wait(PLAN_RETRY_S)

    def close(self) -> None:
        self._stop.set()
        for entity in reversed(self._entities):
            entity.undeclare()
        self._entities.clear()


def _put(publisher: zenoh.Publisher, message: dict) -> bool:
    """Put ``message``; whether anything subscribes that the router lets this session reach
    (checked before the put: a put nobody matches is lost)."""
    delivered = bool(publisher.matching_status.matching)
    publisher.put(json.dumps(message))
    return delivered
