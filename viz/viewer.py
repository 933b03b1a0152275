"""``balancebot viz``: the viewer process, from parsed options to a running Foxglove server and
web console, until a signal stops it.

Telemetry and plan messages come from :class:`.edge.ViewerEdge` (Zenoh threads), go through
one :class:`.stream.FoxgloveStream` (under a lock) to the Foxglove channels, and as events to
the console's browsers. Live times are wall-clock nanoseconds.
"""

from __future__ import annotations

import signal
import threading
import time
from dataclasses import dataclass

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface.topics import LOG
from balancebot.transport import zconfig
from balancebot.viz.access import TokenGate, resolve_token
from balancebot.viz.console import Broadcast, ConsoleServer
from balancebot.viz.edge import ViewerEdge
from balancebot.viz.foxglove_out import FoxgloveOut
from balancebot.viz.stream import FoxgloveStream

DEFAULT_FOXGLOVE_PORT = 8765
DEFAULT_HTTP_PORT = 8080
DEFAULT_BIND = "127.0.0.1"


@dataclass(frozen=True)
class ViewerSetup:
    """How the viewer runs: the namespace, the bind address, both ports (0: a free one), the
    token (None: generated when the bind address is not loopback) and whether the console may
    drive (``cmd_vel`` and the resume; off by default: it may only watch and stop)."""

    namespace: str
    bind: str = DEFAULT_BIND
    foxglove_port: int = DEFAULT_FOXGLOVE_PORT
    http_port: int = DEFAULT_HTTP_PORT
    token: str | None = None
    allow_drive: bool = False
    allow_arena: bool = False
    """Whether the console may change the arena (put obstacles down, take them away, move
    gates): an operator's right, off by default."""


class Viewer:
    """The running viewer: Zenoh edge, Foxglove server (behind the token gate) and
    console. Use as a context manager; :meth:`close` stops everything."""

    def __init__(self, config, setup: ViewerSetup) -> None:
        self.setup = setup
        self.token = resolve_token(setup.bind, setup.token)
        self.stream = FoxgloveStream()
        self.bus = Broadcast()
        self.telemetry = 0
        self._lock = threading.Lock()
        self._closers = []
        try:
            self._start(config)
        except BaseException:
            self.close()
            raise

    def _start(self, config) -> None:
        setup = self.setup
        # The SDK's server on loopback, reached only through the gate: it checks the token
        # (if any) and answers clients that offer the protocol's old name (viz/access.py).
        self.foxglove = FoxgloveOut("127.0.0.1", 0, self._resend)
        self._closers.append(self.foxglove.close)
        gate = _gate(setup.bind, setup.foxglove_port, self.foxglove.port, self.token)
        self._closers.append(gate.close)
        self.foxglove_port = gate.port
        self.session = zconfig.open_session(config, what="the viewer's Zenoh session")
        self._closers.append(self.session.close)
        self.edge = ViewerEdge(
            self.session,
            setup.namespace,
            self.on_telemetry,
            self.on_plan,
            allow_drive=setup.allow_drive,
            allow_arena=setup.allow_arena,
            on_arena=self.on_arena,
        )
        self._closers.append(self.edge.close)
        self.console = ConsoleServer(
            setup.bind,
            setup.http_port,
            bus=self.bus,
            commands=self.edge,
            token=self.token,
            status=self.status,
            allow_drive=setup.allow_drive,
            allow_arena=setup.allow_arena,
        )
        self._closers.append(self.console.close)

    def urls(self) -> dict:
        host = self.setup.bind if ":" not in self.setup.bind else f"[{self.setup.bind}]"
        suffix = "" if self.token is None else f"?token={self.token}"
        return {
            "foxglove": f"ws://{host}:{self.foxglove_port}/{suffix}",
            "console": f"http://{host}:{self.console.port}/{suffix}",
        }

    def status(self) -> dict:
        return {
            "namespace": self.setup.namespace,
            "controller": self.edge.controller_heard,
            "plan": self.edge.have_plan.is_set(),
            "telemetry": self.telemetry,
            "foxglove": self.urls()["foxglove"].split("?")[0],
        }

    def on_plan(self, message: dict) -> None:
        with self._lock:
            ns = time.time_ns()
            records = self.stream.on_plan(message, ns)
            self.foxglove.send(records, ns)
        self.bus.publish("plan", message)
        self._logs(records)

    def on_arena(self, snapshots: list[dict]) -> None:
        """The arenas as heard (``--allow-arena``): the console lists what is down."""
        self.bus.publish("arena", {"arenas": snapshots})

    def on_telemetry(self, message: dict) -> None:
        with self._lock:
            ns = time.time_ns()
            records = self.stream.on_telemetry(message, ns)
            self.foxglove.send(records, ns)
            self.telemetry += 1
        if records:
            self.bus.publish("telemetry", message)
            self._logs(records)

    def _logs(self, records) -> None:
        for topic, line in records:
            if topic == LOG:
                self.bus.publish("log", line)

    def _resend(self) -> None:
        with self._lock:
            ns = time.time_ns()
            self.foxglove.send(self.stream.scenes(ns), ns)

    def close(self) -> None:
        while self._closers:
            self._closers.pop()()

    def __enter__(self) -> Viewer:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


def _gate(bind: str, port: int, backend: int, token: str | None) -> TokenGate:
    try:
        return TokenGate(bind, port, backend, token)
    except OSError as exc:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            f"cannot serve Foxglove on {bind}:{port}: {exc.strerror}",
            "--foxglove-port",
        ) from None


def run_viewer(config, setup: ViewerSetup, announce) -> Viewer:
    """Serve until SIGINT or SIGTERM; ``announce(viewer)`` is called once both servers are up
    (the CLI prints the addresses there)."""
    stop = threading.Event()
    previous = {
        sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)
    }
    try:
        with Viewer(config, setup) as viewer:
            announce(viewer)
            stop.wait()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return viewer
