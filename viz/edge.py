"""The viewer's Zenoh side: telemetry and the plan in, estop and ``cmd_vel`` out.

The viewer runs as its own Zenoh identity (``--zenoh-config``), so the router's access rules
decide what its console may do: the sample ``viewer`` identity of ``configs/zenoh-secure/`` may
send the estop but not drive. Subscriber callbacks run on Zenoh's threads and hand decoded
objects on; the plan is also asked for (``NS/robot/plan`` is a queryable of the controller)
every :data:`PLAN_RETRY_S` until one arrives, so a viewer started after the controller draws it.
"""

from __future__ import annotations

import json
import math
import threading
from collections.abc import Callable

import zenoh

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface.keys import cmd_vel_key, estop_key, robot_plan_key, telemetry_key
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
    """Subscribers of telemetry and plan, the plan query, and the command publishers."""

    def __init__(
        self,
        session: zenoh.Session,
        namespace: str,
        on_telemetry: Callable[[dict], None],
        on_plan: Callable[[dict], None],
    ) -> None:
        self.session = session
        self.namespace = namespace
        self._on_telemetry = on_telemetry
        self._on_plan = on_plan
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
            self._cmd_vel = session.declare_publisher(
                cmd_vel_key(namespace), encoding=zenoh.Encoding.APPLICATION_JSON
            )
            self._entities += [self._estop, self._cmd_vel]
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

    def estop(self) -> None:
        self._estop.put(json.dumps({"version": 1}))

    def cmd_vel(self, linear: float, angular: float) -> None:
        if not (math.isfinite(linear) and math.isfinite(angular)):
            raise ValueError("cmd_vel needs finite speeds")
        self._cmd_vel.put(json.dumps({"version": 1, "linear": linear, "angular": angular}))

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
