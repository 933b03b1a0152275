"""The worker pool in this process (no Zenoh): sending a job never holds the lock health needs,
and a worker that hangs up is dealt with at once, never waited for."""

from __future__ import annotations

import json
import threading
import time

import pytest
from service_helpers import fake
from zenoh_fixtures import TESTS_DIR

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface import plan_request
from balancebot.planner_service.service import workers
from balancebot.planner_service.service.workers import WorkerPool

WAIT_S = 60.0


@pytest.fixture
def pool(monkeypatch):
    monkeypatch.setenv("PYTHONPATH", str(TESTS_DIR))
    pools = []

    def make(size: int) -> WorkerPool:
        pools.append(WorkerPool(size, "fake_planners:plan"))
        pools[-1].start(120.0)
        return pools[-1]

    yield make
    for p in pools:
        p.shutdown(0.0)


def _submit(pool: WorkerPool, request: dict) -> tuple[threading.Event, list]:
    done, outcome = threading.Event(), []

    def on_done(result) -> None:
        outcome.append(result)
        done.set()

    payload = json.dumps(request).encode()
    pool.submit(plan_request.decode_request(payload), time.monotonic() + 30, on_done)
    return done, outcome


class _StuckSend:
    """A worker's connection whose send is stuck (a 1 MiB pickle into a full socket)."""

    def __init__(self, conn) -> None:
        self.conn = conn
        self.entered, self.release = threading.Event(), threading.Event()

    def send(self, obj) -> None:
        self.entered.set()
        self.release.wait(WAIT_S)
        self.conn.send(obj)

    def __getattr__(self, name):
        return getattr(self.conn, name)


def test_health_never_waits_for_a_job_being_sent(pool):
    p = pool(1)
    stuck = _StuckSend(p._workers[0].conn)
    p._workers[0].conn = stuck
    done, outcome = _submit(p, fake("echo"))
    try:
        assert stuck.entered.wait(WAIT_S), "the job was never sent"
        seen = []
        asker = threading.Thread(target=lambda: seen.append(p.stats()))
        asker.start()
        asker.join(WAIT_S / 2)
        assert seen, "stats() waited for the send"
        assert seen[0].busy == 1 and seen[0].queued == 0
    finally:
        stuck.release.set()
    assert done.wait(WAIT_S) and outcome[0]["scenario"] == "fake-echo"


def test_a_worker_that_hangs_up_is_killed_at_once(pool, monkeypatch):
    # Were the monitor to wait for the worker to exit, this wait would hold every job up.
    monkeypatch.setattr(workers, "CRASH_WAIT_S", 3 * WAIT_S, raising=False)
    p = pool(2)
    victim = set(p.stats().pids)
    done, outcome = _submit(p, fake("hang-up"))
    assert done.wait(WAIT_S), "the hung-up job was never answered"
    assert isinstance(outcome[0], BalanceBotError) and outcome[0].code == ErrorCode.INTERNAL
    assert "exit status -9" in outcome[0].message  # killed, not waited for
    echo, result = _submit(p, fake("echo"))
    assert echo.wait(WAIT_S) and result[0]["scenario"] == "fake-echo"
    deadline = time.monotonic() + WAIT_S
    while p.stats().ready < 2:  # the replacement warms up
        assert time.monotonic() < deadline, p.stats()
        time.sleep(0.05)
    assert len(victim & set(p.stats().pids)) == 1
