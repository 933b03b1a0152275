"""The controller's link to the service, without Zenoh: the plan fetch survives malformed
replies, the health monitor survives any failure and counts only an ok health as alive."""

from __future__ import annotations

import sys
import threading

import pytest

from balancebot.controller.node import link
from balancebot.controller.node.link import HealthMonitor, PlanFetch
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface.plan_reply import MalformedReply

PLAN = {"planner": "astar", "waypoints": []}


class _Handle:
    def __init__(self, outcome) -> None:
        self.outcome = outcome

    def done(self) -> bool:
        return True

    def result(self, timeout=None):
        if isinstance(self.outcome, Exception):
            raise self.outcome
        return self.outcome


class _Client:
    namespace = "test"

    def __init__(self, outcomes) -> None:
        self.outcomes = list(outcomes)
        self.sent = 0

    def plan(self, request, timeout=None) -> _Handle:
        self.sent += 1
        return _Handle(self.outcomes.pop(0))


def _malformed() -> MalformedReply:
    return MalformedReply.of(
        ErrorCode.INTERNAL, "the service sent a malformed plan: plan.waypoints[1].kind ..."
    )


def _read(fetch: PlanFetch, now: float):
    """Poll once the reply that came is read (on the fetch's own thread)."""
    assert fetch.poll(now) is None  # the reply came: reading it starts, the loop goes on
    fetch.wait_read(5.0)
    return fetch.poll(now)


def test_a_malformed_plan_reply_is_said_and_asked_again():
    client = _Client([_malformed(), PLAN])
    fetch = PlanFetch(client, {"version": 1}, 30.0, 0.0, "here")
    assert fetch.poll(0.0) is None  # sent
    assert _read(fetch, 0.1) is None  # the malformed reply: no plan, no error raised
    assert "plan.waypoints[1].kind" in fetch.malformed  # said (logged) as this
    assert fetch.poll(0.5) is None and client.sent == 1  # waits RETRY_S before asking again
    assert fetch.poll(1.2) is None and client.sent == 2
    assert _read(fetch, 1.3) == PLAN and fetch.attempts == 2


def test_only_malformed_replies_end_in_a_timeout_that_says_so():
    fetch = PlanFetch(_Client([_malformed()] * 5), {"version": 1}, 2.0, 0.0, "here")
    now = 0.0
    with pytest.raises(BalanceBotError) as caught:
        while True:
            fetch.poll(now)
            fetch.wait_read(5.0)
            now += 0.25
    assert caught.value.code == ErrorCode.TIMEOUT and "malformed" in caught.value.message


def test_a_plan_is_prepared_off_the_polling_thread_and_a_refused_one_is_asked_again():
    """``prepare`` (the controller's: decode and check the trajectory) runs on the fetch's
    thread; a plan it refuses is a malformed reply: said, asked again, nothing raised."""
    ran_on, intervals = [], []
    before = sys.getswitchinterval()

    def prepare(plan):
        ran_on.append(threading.current_thread())
        intervals.append(sys.getswitchinterval())
        if plan.get("bad"):
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST, "unknown key 'frame'", "trajectory.frame"
            )
        return ("prepared", plan)

    client = _Client([{**PLAN, "bad": True}, PLAN])
    fetch = PlanFetch(client, {"version": 1}, 30.0, 0.0, "here", prepare=prepare)
    assert fetch.poll(0.0) is None
    assert _read(fetch, 0.1) is None
    assert "malformed plan: plan.trajectory.frame unknown key 'frame'" in fetch.malformed
    assert fetch.poll(1.2) is None and client.sent == 2
    assert _read(fetch, 1.3) == ("prepared", PLAN)
    assert ran_on and threading.main_thread() not in ran_on
    # The loop thread waits at most READ_SWITCH_S for the interpreter while a reply is read.
    assert intervals == [link.READ_SWITCH_S] * 2 and sys.getswitchinterval() == before


def test_an_error_reply_still_ends_the_fetch():
    error = BalanceBotError.of(ErrorCode.NO_VALID_PATH, "no path", "scenario")
    fetch = PlanFetch(_Client([error]), {"version": 1}, 30.0, 0.0, "here")
    fetch.poll(0.0)
    with pytest.raises(BalanceBotError) as caught:
        _read(fetch, 0.1)
    assert caught.value.code == ErrorCode.NO_VALID_PATH


class _Health:
    """A client whose health queries do, one at a time as the test lets them, what the next
    item of ``script`` says (the last item is repeated)."""

    def __init__(self, script) -> None:
        self.script = list(script)
        self.asked = threading.Semaphore(0)
        self.go = threading.Semaphore(0)

    def health(self, timeout):
        step = self.script.pop(0) if len(self.script) > 1 else self.script[0]
        self.asked.release()
        self.go.acquire()
        if isinstance(step, Exception):
            raise step
        return step


def _verdicts(script, count: int) -> list[bool]:
    """``alive`` after each of the first ``count`` health queries."""
    client = _Health(script)
    monitor = HealthMonitor(client)
    seen = []
    try:
        assert client.asked.acquire(timeout=30.0), "the monitor never asked"
        for _ in range(count):
            client.go.release()  # this query answers...
            assert client.asked.acquire(timeout=30.0), "the monitor stopped asking"
            seen.append(monitor.alive)  # ... and the next has begun: its verdict is in
    finally:
        for _ in range(10):
            client.go.release()
        monitor.stop()
    return seen


@pytest.fixture(autouse=True)
def fast_health(monkeypatch):
    monkeypatch.setattr(link, "HEALTH_PERIOD_S", 0.001)


def test_the_health_monitor_survives_any_failure():
    ok = [{"ok": True, "instance": "a"}]
    script = [RuntimeError("a bug in the client"), RuntimeError("again"), ok]
    assert _verdicts(script, 3) == [False, False, True]  # still asking, and back


def test_a_service_with_no_worker_ready_is_not_alive():
    ready = [{"ok": True, "instance": "a"}]
    busy = [{"ok": False, "instance": "a", "ready": 0}]
    assert _verdicts([ready, busy, ready], 3) == [True, False, True]
