"""Helpers of the live-view tests: a planning service, controllers and a viewer as processes on
loopback, each in its own process group and killed (with its group) at teardown.

Readiness is always something the process said (the service's health reply, the viewer's JSON
line with its addresses, a line of the controller's log), waited for with a deadline.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

import zenoh

from balancebot.transport import zconfig
from balancebot.transport.planner_client import PlannerClient

SCENARIO = "seed-gates-x10"
START_TIMEOUT_S = 120.0


def free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def new_namespace() -> str:
    return f"test-viz-{uuid.uuid4().hex[:8]}"


def wait_until(condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


class Procs:
    """``balancebot`` subprocesses with their output in files under ``folder``."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.started: list[subprocess.Popen] = []

    def start(self, *args: str) -> subprocess.Popen:
        n = len(self.started)
        with (
            open(self.folder / f"{n}.out", "wb") as out,
            open(self.folder / f"{n}.err", "wb") as err,
        ):
            proc = subprocess.Popen(
                [sys.executable, "-m", "balancebot.cli.main", *args],
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=err,
                start_new_session=True,
            )
        self.started.append(proc)
        return proc

    def output(self, proc) -> tuple[str, str]:
        n = self.started.index(proc)
        out = (self.folder / f"{n}.out").read_text(errors="replace")
        return out, (self.folder / f"{n}.err").read_text(errors="replace")

    def stop(self, proc, timeout: float = 30.0) -> int:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
        return proc.wait(timeout)

    def close(self) -> None:
        for proc in self.started:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()


def start_service(procs: Procs, namespace: str) -> tuple[subprocess.Popen, str]:
    """``balancebot serve`` on a free endpoint, once it answers health."""
    endpoint = free_endpoint()
    proc = procs.start("serve", "--listen", endpoint, "--namespace", namespace, "--workers", "1")
    with zenoh.open(zconfig.peer_config([endpoint], [])) as session:
        client = PlannerClient(session, namespace)
        try:
            client.wait_for_service(1, timeout=START_TIMEOUT_S)
        finally:
            client.close()
    return proc, endpoint


def start_viewer(procs: Procs, namespace: str, *zenoh_args: str) -> tuple[subprocess.Popen, dict]:
    """``balancebot viz`` on free ports; its JSON line (addresses) once both servers are up."""
    proc = procs.start(
        "viz",
        *zenoh_args,
        "--namespace",
        namespace,
        "--foxglove-port",
        "0",
        "--http-port",
        "0",
        "--json",
    )

    def announced() -> bool:
        assert proc.poll() is None, procs.output(proc)[1]
        return procs.output(proc)[0].strip().endswith("}")

    wait_until(announced, 60.0, "the viewer's addresses")
    return proc, json.loads(procs.output(proc)[0])


def start_control(procs: Procs, namespace: str, connect: list[str], *extra: str):
    """``balancebot control`` of :data:`SCENARIO` on the kinematic plant, listening on a free
    endpoint; (process, its endpoint)."""
    endpoint = free_endpoint()
    args = ["control", SCENARIO, "--plant", "kinematic", "--namespace", namespace]
    args += ["--listen", endpoint, *extra]
    for ep in connect:
        args += ["--connect", ep]
    return procs.start(*args), endpoint
