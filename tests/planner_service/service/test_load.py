"""Load: 8 clients back to back against a service of 2 workers lose and duplicate no reply.

Each client thread sends its next plan request (seed-gates-x10, astar, the real planner) as soon
as the last one has ended, with raw Zenoh queries so that every reply is counted: a query that
ends without a reply is lost, one with two is duplicated. ``make test`` runs LOAD_SECONDS = 5 s;
``BALANCEBOT_FUZZ=1`` (``make fuzz``) runs the issue's 60 s and also ``balancebot bench
service`` for the interface's figures. ``BALANCEBOT_LOAD_SECONDS`` overrides the duration.
The latency percentiles are printed, never asserted: the machine is shared.
"""

from __future__ import annotations

import json
import os
import threading
import time
from dataclasses import dataclass, field

import numpy as np
import pytest
import zenoh
from fuzz_settings import FUZZ
from zenoh.handlers import Callback

from balancebot.cli.main import main
from balancebot.interface import plan_request
from balancebot.interface.keys import plan_key

CLIENTS = 8
WORKERS = 2
LOAD_SECONDS = float(os.environ.get("BALANCEBOT_LOAD_SECONDS", 60.0 if FUZZ else 5.0))
TIME_LIMIT_S = 5.0
REPLY_MARGIN_S = 5.0
"""Seconds past a request's time limit a client waits before it counts the request as lost."""
REQUEST = json.dumps(
    plan_request.build_request("seed-gates-x10", time_limit_s=TIME_LIMIT_S)
).encode()


@dataclass
class Tally:
    """Per-query outcomes of every client, appended to under ``lock``."""

    latencies_s: list[float] = field(default_factory=list)
    per_client: list[int] = field(default_factory=lambda: [0] * CLIENTS)
    lost: int = 0
    duplicated: int = 0
    errors: list[dict] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)


def one_query(session: zenoh.Session, key: str) -> tuple[list[tuple[bool, bytes]], float, bool]:
    """Send REQUEST once: its replies, the seconds to the first one, and whether it closed."""
    replies, closed = [], threading.Event()
    sent = time.perf_counter()
    first = []

    def on_reply(reply: zenoh.Reply) -> None:
        first.append(time.perf_counter() - sent)
        sample = reply.ok if reply.ok is not None else reply.err
        replies.append((reply.ok is None, sample.payload.to_bytes()))

    session.get(
        key,
        Callback(on_reply, closed.set),
        payload=REQUEST,
        encoding=zenoh.Encoding.APPLICATION_JSON,
        consolidation=zenoh.ConsolidationMode.NONE,
        timeout=TIME_LIMIT_S + REPLY_MARGIN_S,
    )
    ended = closed.wait(TIME_LIMIT_S + 2 * REPLY_MARGIN_S)
    return replies, (first[0] if first else float("nan")), ended


def drive(session: zenoh.Session, key: str, seconds: float) -> Tally:
    tally = Tally()
    end = time.perf_counter() + seconds

    def client(index: int) -> None:
        while time.perf_counter() < end:
            replies, latency, ended = one_query(session, key)
            with tally.lock:
                tally.per_client[index] += 1
                if not ended or not replies:
                    tally.lost += 1
                    continue
                tally.duplicated += len(replies) - 1
                is_error, body = replies[0]
                if is_error:
                    tally.errors.append(json.loads(body)["error"])
                else:
                    tally.latencies_s.append(latency)

    threads = [threading.Thread(target=client, args=(i,)) for i in range(CLIENTS)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    return tally


def test_eight_clients_against_two_workers_lose_and_duplicate_nothing(
    planning_service, planner_client, capsys
):
    # planning_service (conftest.py): one instance with WORKERS workers behind a router.
    tally = drive(planner_client.session, plan_key(planner_client.namespace), LOAD_SECONDS)
    health = planner_client.health()
    ms = np.asarray(tally.latencies_s) * 1000.0
    with capsys.disabled():
        print(
            f"\nload: {CLIENTS} clients x {LOAD_SECONDS:g} s, {WORKERS} workers: "
            f"{len(ms)} replies, {tally.lost} lost, {tally.duplicated} duplicated, "
            f"{len(tally.errors)} errors; latency ms p50 {np.percentile(ms, 50):.0f} "
            f"p90 {np.percentile(ms, 90):.0f} p99 {np.percentile(ms, 99):.0f}"
        )
    assert (tally.lost, tally.duplicated, tally.errors) == (0, 0, [])
    assert all(n > 0 for n in tally.per_client), tally.per_client
    assert len(ms) == sum(tally.per_client)
    assert any(h["pid"] == planning_service.proc.pid and h["ready"] == WORKERS for h in health)


@pytest.mark.skipif(not FUZZ, reason="60 s: runs under BALANCEBOT_FUZZ=1 (make fuzz)")
def test_bench_service_holds_the_load(capsys):
    argv = ["bench", "service", "--clients", str(CLIENTS), "--seconds", f"{LOAD_SECONDS:g}"]
    assert main([*argv, "--workers", str(WORKERS), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    with capsys.disabled():
        print(f"\nbench service: {json.dumps(result)}")
    assert (result["lost"], result["errors"]) == (0, 0)
    assert result["replies"] > 0 and result["latency_ms"]["p99"] is not None


def test_bench_service_replan_mix_reports_the_ratio_to_a_fresh_plan(capsys):
    """A replan mix reports the replans' own planning time, fresh plans timed in the same run,
    the ratio of the two and the load it ran under (docs/interface.md, bench service)."""
    argv = ["bench", "service", "--scenario", "task4-gates-3laps", "--replan", "1", "--seconds"]
    assert main([*argv, "1", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["replans"] > 0 and result["lost"] == 0
    fresh, replan = result["fresh_plan_ms"]["p50"], result["replan_ms"]["p95"]
    assert fresh > 0 and result["replan_to_fresh"] == pytest.approx(replan / fresh)
    planning = result["replan_planning_ms"]
    assert 0 < planning["p50"] <= planning["p95"] <= result["replan_ms"]["p99"]
    assert len(result["load_1m"]) == 2 and min(result["load_1m"]) >= 0
