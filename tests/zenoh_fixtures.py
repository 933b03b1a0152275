"""Zenoh fixtures: a router, planning-service processes and a client, all on loopback.

Ports are chosen at run time; readiness is known from the processes themselves (the router's
"routing on" line, a service's liveliness token and health reply), never from sleeping. Every
session is closed at teardown: a process that exits with Zenoh sessions open can hang.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import uuid
from dataclasses import dataclass
from pathlib import Path

import pytest
import zenoh
from zenoh.handlers import Callback

from balancebot.transport import zconfig
from balancebot.transport.planner_client import PlannerClient

TESTS_DIR = Path(__file__).resolve().parent
FAKE_PLANNER = "fake_planners:plan"
START_TIMEOUT_S = 120.0


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now (a test's own processes
    take it at once; the product never picks a port before binding it)."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def loopback_endpoint() -> str:
    return f"tcp/127.0.0.1:{free_port()}"


def new_namespace() -> str:
    return f"test-{uuid.uuid4().hex[:12]}"


def _env() -> dict:
    path = os.pathsep.join(p for p in (str(TESTS_DIR), os.environ.get("PYTHONPATH")) if p)
    return dict(os.environ, PYTHONPATH=path)


@dataclass
class ServiceProcess:
    """A ``balancebot serve`` child process and its first health reply."""

    proc: subprocess.Popen
    namespace: str
    log: Path
    health: dict | None = None

    @property
    def instance(self) -> str:
        return self.health["instance"]

    def stderr(self) -> str:
        return self.log.read_text(errors="replace")

    def stop(self) -> int:
        """SIGTERM, then the exit status (SIGKILL after 30 s)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            return self.proc.wait(30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.wait()


def start_service(
    router: str,
    namespace: str,
    client: PlannerClient,
    *,
    workers: int = 1,
    plan_function: str = FAKE_PLANNER,
    expect_instances: int = 1,
) -> ServiceProcess:
    """Start ``balancebot serve`` connected to ``router``; return once ``client`` sees it as
    one of ``expect_instances`` live instances that answer health."""
    log = Path(tempfile.mkstemp(prefix="serve-", suffix=".log")[1])
    command = [
        sys.executable,
        "-m",
        "balancebot.cli.main",
        "serve",
        "--connect",
        router,
        "--namespace",
        namespace,
        "--workers",
        str(workers),
        "--plan-function",
        plan_function,
    ]
    with log.open("wb") as err:
        proc = subprocess.Popen(
            command, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err, env=_env()
        )
    service = ServiceProcess(proc, namespace, log)
    try:
        found = client.wait_for_service(expect_instances, START_TIMEOUT_S)
    except Exception as exc:
        service.stop()
        raise AssertionError(f"the service did not start ({exc}):\n{service.stderr()}") from None
    service.health = next(h for h in found if h["pid"] == proc.pid)
    return service


@pytest.fixture(scope="module")
def router_endpoint():
    """``balancebot router`` on a free loopback port; stopped with SIGINT, must exit 0."""
    endpoint = loopback_endpoint()
    proc = subprocess.Popen(
        [sys.executable, "-m", "balancebot.cli.main", "router", "--listen", endpoint],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    line = proc.stderr.readline()
    assert "routing on" in line, line + proc.stderr.read()
    yield endpoint
    proc.send_signal(signal.SIGINT)
    assert proc.wait(30) == 0
    proc.stderr.close()


@pytest.fixture(scope="module")
def planner_client(router_endpoint):
    """A client in its own namespace (``.namespace``), connected to the router."""
    config = zconfig.build_config(mode="client", connect=[router_endpoint])
    client = PlannerClient(config, new_namespace())
    yield client
    client.close()


@pytest.fixture(scope="module")
def planning_service(router_endpoint, planner_client):
    """One service with two workers serving the fake planner (real plans for real scenarios)."""
    service = start_service(router_endpoint, planner_client.namespace, planner_client, workers=2)
    yield service
    assert service.stop() == 0, service.stderr()


def all_replies(
    session: zenoh.Session, key: str, payload: bytes | None, timeout: float = 10.0
) -> list[tuple[bool, bytes]]:
    """Every reply a query gets until Zenoh closes it, from every queryable, unconsolidated:
    [(is_error, payload bytes)]."""
    replies, closed = [], threading.Event()

    def on_reply(reply: zenoh.Reply) -> None:
        sample = reply.ok if reply.ok is not None else reply.err
        replies.append((reply.ok is None, sample.payload.to_bytes()))

    kwargs = {} if payload is None else {"payload": payload}
    session.get(
        key,
        Callback(on_reply, closed.set),
        target=zenoh.QueryTarget.ALL,
        consolidation=zenoh.ConsolidationMode.NONE,
        timeout=timeout,
        **kwargs,
    )
    assert closed.wait(timeout + 5.0), "Zenoh never closed the query"
    return replies
