"""``balancebot demo`` as a user runs it: a short mission's files, and nothing left running;
and the children of ``demo`` and ``bench service``, which die with them whatever ends them.

Every process the demo starts inherits a marker in its environment, which is how the tests find
them (the service's workers included) without knowing their ids.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest
from mcap.reader import make_reader
from repo_paths import REPO

from balancebot.cli import demo
from balancebot.controller.node.telemetry_log import read_telemetry
from balancebot.processes import ChildGroup, Interrupted

ROOT = REPO
MARK = "BALANCEBOT_TEST_MARK"


def marked(mark: str) -> list[int]:
    """Live processes (not zombies) whose environment carries ``mark``."""
    found = []
    needle = f"{MARK}={mark}".encode()
    for entry in os.listdir("/proc"):
        if not entry.isdigit() or int(entry) == os.getpid():
            continue
        try:
            environ = Path(f"/proc/{entry}/environ").read_bytes()
            state = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if needle in environ.split(b"\0") and state != "Z":
            found.append(int(entry))
    return found


def wait_until(condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def start_demo(out: Path, *args: str) -> tuple[subprocess.Popen, str]:
    mark = uuid.uuid4().hex
    proc = subprocess.Popen(
        [sys.executable, "-m", "balancebot.cli.main", "demo", "--out", str(out), *args],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env={**os.environ, MARK: mark},
        cwd=ROOT,
    )
    return proc, mark


def test_a_one_lap_demo_writes_its_files_and_stops_everything(tmp_path):
    out = tmp_path / "demo"
    proc, mark = start_demo(out, "--laps", "1", "--rate", "0", "--json")
    stdout, stderr = proc.communicate(timeout=180)
    assert proc.returncode == 0, stderr.decode()
    assert "Traceback" not in stderr.decode()
    summary = json.loads((out / "summary.json").read_text())
    assert json.loads(stdout) == summary
    assert summary["ok"] and summary["laps_completed"] == 1 and summary["fell"] is False
    assert len(summary["lap_times_s"]) == 1 and summary["planned_length_m"] > 0
    for name in ("plan.png", "trajectory.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    messages = read_telemetry(out / "telemetry.mcap")
    assert messages[-1]["state"] == "done" and messages[-1]["laps"] == 1
    wait_until(lambda: marked(mark) == [], 15.0, "every child of the demo to end")


def command_line(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def test_ctrl_c_stops_every_process_and_finalises_the_log(tmp_path):
    out = tmp_path / "demo"
    proc, mark = start_demo(out, "--laps", "3", "--rate", "1")

    def controller_running() -> bool:
        assert proc.poll() is None, proc.stderr.read().decode()
        commands = [command_line(pid) for pid in marked(mark)]
        return any(b"\0control\0" in c for c in commands) and (out / "telemetry.mcap").exists()

    wait_until(controller_running, 120.0, "the demo's controller")
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr.decode()
    assert "Traceback" not in stderr.decode()
    wait_until(lambda: marked(mark) == [], 15.0, "every child of the demo to end")
    with open(out / "telemetry.mcap", "rb") as stream:
        assert make_reader(stream).get_summary() is not None  # finalised, not torn


def test_a_signal_while_a_child_starts_never_orphans_it(tmp_path, monkeypatch):
    children = ChildGroup(tmp_path, stop_order=("control", "viz", "serve"))
    started: list[subprocess.Popen] = []
    real = subprocess.Popen

    def popen(command, **kwargs):
        proc = real(["sleep", "60"], **kwargs)
        started.append(proc)
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C lands before start() has registered it
        return proc

    monkeypatch.setattr(subprocess, "Popen", popen)
    previous = demo._install_handlers(children)
    try:
        with pytest.raises(Interrupted):
            children.start("serve", ["serve"])
        children.stop_all()
        orphans = [p.pid for p in started if p.poll() is None]
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        for proc in started:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert started and orphans == []


def test_bench_service_killed_by_sigkill_takes_its_service_with_it():
    mark = uuid.uuid4().hex
    bench = subprocess.Popen(
        [sys.executable, "-m", "balancebot.cli.main", "bench", "service", "--seconds", "600"],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, MARK: mark},
        cwd=ROOT,
    )
    try:
        # Killed once its service has a planning worker: everything is running by then.
        wait_until(
            lambda: any(b"worker_process" in command_line(p) for p in marked(mark)),
            180.0,
            "the benchmark's service and its worker",
        )
        bench.kill()
        bench.wait()
        wait_until(lambda: marked(mark) == [], 60.0, "the service to die with the benchmark")
    finally:
        for pid in marked(mark):
            os.kill(pid, signal.SIGKILL)
