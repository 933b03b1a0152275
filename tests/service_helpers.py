"""Helpers of the planning-service tests: fake-planner requests, raw queries, health and process
waits (shared by the service, fault and security tests)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import zenoh
from zenoh_fixtures import all_replies

from balancebot.interface import plan_request
from balancebot.transport.planner_client import PlannerClient

WAIT_S = 60.0


def fake(name: str, time_limit_s: float = 5.0, **args) -> dict:
    """A request for the fake planner's behaviour ``name`` with its arguments."""
    scenario = {
        "name": f"fake-{name}",
        "description": json.dumps(args),
        "arena": {"xmin": 0.0, "xmax": 1.0, "ymin": 0.0, "ymax": 1.0},
        "robot": {"max_width": 0.1},
        "start": {"x": 0.2, "y": 0.2},
        "goal": {"x": 0.8, "y": 0.8},
    }
    return plan_request.build_request(scenario, time_limit_s=time_limit_s)


def raw_query(session: zenoh.Session, key: str, payload: bytes | None, timeout: float = 10.0):
    """Every reply a query gets, until Zenoh closes it: [(is_error, decoded JSON)]."""
    replies = all_replies(session, key, payload, timeout)
    return [(is_error, json.loads(body)) for is_error, body in replies]


def health_of(client: PlannerClient, pid: int) -> dict:
    return next(h for h in client.health() if h["pid"] == pid)


def wait_health(client: PlannerClient, pid: int, predicate) -> dict:
    """Ask for health until ``predicate(health)`` holds (each answer is a fresh query)."""
    deadline = time.monotonic() + WAIT_S
    while True:
        health = health_of(client, pid)
        if predicate(health):
            return health
        assert time.monotonic() < deadline, health


def process_gone(pid: int) -> bool:
    """True once ``pid`` no longer exists (or is a zombie, already dead)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return True
    return state in ("Z", "X")


def wait_gone(pids) -> None:
    deadline = time.monotonic() + WAIT_S
    while not all(process_gone(p) for p in pids):
        assert time.monotonic() < deadline, [p for p in pids if not process_gone(p)]
        time.sleep(0.01)
