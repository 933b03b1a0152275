"""The Foxglove WebSocket server (``foxglove-sdk``, protocol ``foxglove.sdk.v1``), on loopback
behind :class:`.access.TokenGate`, which also answers clients offering the old name.

One JSON channel per topic of :mod:`.topics`, in its own ``foxglove.Context`` (so two viewers
in one process never share channels). Nothing is latched on the WebSocket: a message logged
before a client subscribed is never seen, so the scenes are re-sent every :data:`RESEND_S`
and at once when a client subscribes. No client capability is advertised: a Foxglove client can
watch, never publish.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import foxglove
from foxglove.websocket import ServerListener

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface import topics
from balancebot.interface.telemetry import TELEMETRY_SCHEMA, encode_message

RESEND_S = 1.0
"""Seconds between two sends of the scenes (``/arena``, ``/plan``)."""


class _Subscribed(ServerListener):
    """Wakes the scene re-sender when a client subscribes to anything."""

    def __init__(self, wake: threading.Event) -> None:
        self.wake = wake
        self.subscriptions = 0

    def on_subscribe(self, client, channel) -> None:
        self.subscriptions += 1
        self.wake.set()


class FoxgloveOut:
    """The server and its channels; :meth:`send` logs (topic, message) pairs on them, and
    ``resend()`` (the owner's: the current scenes) is called every :data:`RESEND_S`."""

    def __init__(self, host: str, port: int, resend: Callable[[], None]) -> None:
        self.context = foxglove.Context()
        self.channels = {
            topic: foxglove.Channel(topic, schema=_schema(name), context=self.context)
            for topic, name in topics.SCHEMAS.items()
        }
        self._wake = threading.Event()
        self.listener = _Subscribed(self._wake)
        try:
            self.server = foxglove.start_server(
                name="balancebot",
                host=host,
                port=port,
                context=self.context,
                server_listener=self.listener,
            )
        except RuntimeError as exc:
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST,
                f"cannot serve Foxglove on {host}:{port}: {exc}",
                "--foxglove-port",
            ) from None
        self.port = self.server.port
        self._resend = resend
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._resend_loop, name="scenes", daemon=True)
        self._thread.start()

    def send(self, records: list[tuple[str, dict]], ns: int) -> None:
        for topic, message in records:
            self.channels[topic].log(encode_message(message), log_time=ns)

    def _resend_loop(self) -> None:
        while not self._stop.is_set():
            self._wake.wait(RESEND_S)
            self._wake.clear()
            if not self._stop.is_set():
                self._resend()

    def close(self) -> None:
        self._stop.set()
        self._wake.set()
        self._thread.join(RESEND_S + 1.0)
        self.server.stop()


def _schema(name: str) -> dict:
    return TELEMETRY_SCHEMA if name == topics.STATE_SCHEMA else topics.minimal_schema(name)
