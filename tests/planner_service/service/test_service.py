"""The planning service end to end: real processes on loopback behind ``balancebot router``.

One service (two workers, the fake planner of fake_planners.py, which plans real scenarios with
the real planner) answers most tests; the scale-out and shutdown tests start their own.
"""

from __future__ import annotations

import json
import math
import os
import signal
import tempfile
import time
from pathlib import Path

import pytest
from service_helpers import fake, health_of, raw_query, wait_gone, wait_health
from zenoh_fixtures import new_namespace, start_service

from balancebot.cli.main import main
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.geometry.gates import make_gate
from balancebot.interface import plan_request
from balancebot.interface.keys import plan_key
from balancebot.planner_service.mission.planner import plan_mission
from balancebot.planner_service.service import intake
from balancebot.scenario.loader import load_scenario
from balancebot.transport import zconfig
from balancebot.transport.planner_client import NoReply, PlannerClient


def children_of(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                status = (entry / "status").read_text()
            except OSError:
                continue
            if f"\nPPid:\t{pid}\n" in status:
                found.append(int(entry.name))
    return found


# --- a valid plan, from the real planner ----------------------------------------------------


def test_plan_by_name_is_the_real_planners_plan(planning_service, planner_client):
    request = plan_request.build_request("seed-gates-x10", planner="astar", time_limit_s=5.0)
    handle = planner_client.plan(request)
    plan = handle.result()
    assert handle.instance == planning_service.instance
    scenario, options = intake.resolve(plan_request.decode_request(json.dumps(request).encode()))
    assert plan["waypoints"] == plan_mission(scenario, options).to_json()["waypoints"]
    kinds = [w["kind"] for w in plan["waypoints"]]
    assert kinds[0] == "start" and kinds[-1] == "goal"
    entered = [w["gate"] for w in plan["waypoints"] if w["kind"] == "enter"]
    assert entered == [g.name for g in scenario.gates] * scenario.laps
    drive = [(w["x"], w["y"]) for w in plan["waypoints"]]
    assert plan["length_m"] == pytest.approx(sum(map(math.dist, drive, drive[1:])))


def test_a_replan_comes_from_the_service_and_a_bad_state_is_refused(planner_client):
    state = {"x": 0.0, "y": 0.0, "theta": 0.0, "v": 0.0}
    request = plan_request.build_request("seed-gates-x10", objective="time", state=state)
    plan = planner_client.plan(request).result()
    assert plan["replan"]["lap"] == 1 and plan["waypoints"][0]["kind"] == "start"
    assert [w["gate"] for w in plan["waypoints"] if w["kind"] == "cross"] == [
        "g1",
        "g2",
        "g3",
        "g4",
    ]
    post = {"x": 0.62, "y": -0.01, "theta": 0.0, "v": 0.5}  # g1's right post
    with pytest.raises(BalanceBotError) as caught:
        planner_client.plan(
            plan_request.build_request("seed-gates-x10", objective="time", state=post)
        ).result()
    assert caught.value.code == ErrorCode.START_OCCUPIED


def test_the_service_plans_with_the_arena_the_operator_changed(
    router_endpoint, planning_service, planner_client, capsys
):
    """``balancebot arena`` puts a box down on seed-gates-x10's course: the service's plans of
    that scenario go round it (and say which update they used); other scenarios' do not."""
    request = plan_request.build_request("seed-gates-x10", objective="time", time_limit_s=5.0)
    before = planner_client.plan(request).result()
    assert "arena_seq" not in before
    scenario = load_scenario("seed-gates-x10")
    marks = [p for g in scenario.gates for p in (g.left, g.right)]
    gates = [make_gate(g, scenario.robot.radius) for g in scenario.gates]
    marks += [p for g in gates for p in (g.enter, g.exit)] + [scenario.start.xy, scenario.goal.xy]
    from balancebot.interface.trajectory import from_wire

    xy = from_wire(before["trajectory"]).rows()[:, 1:3]
    spot = next(p for p in xy if min(math.dist(p, m) for m in marks) > 0.28)
    row = {"x": float(spot[0]), "y": float(spot[1])}
    box = ["--add-circle", "box", str(row["x"]), str(row["y"]), "0.05"]
    args = ["arena", "seed-gates-x10", *box, "--seq", "7", "--connect", router_endpoint]
    assert main([*args, "--namespace", planner_client.namespace, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["update"]["seq"] == 7
    # The update and the query travel on different sessions: ask until a plan has used it.
    deadline = time.monotonic() + 10.0
    while "arena_seq" not in (after := planner_client.plan(request).result()):
        assert time.monotonic() < deadline, planning_service.stderr()
    assert after["arena_seq"] == 7
    xy = from_wire(after["trajectory"]).rows()[:, 1:3]
    assert min(math.dist(p, (row["x"], row["y"])) for p in xy) > 0.05 + 0.1225
    other = planner_client.plan(plan_request.build_request("slalom", time_limit_s=5.0)).result()
    assert "arena_seq" not in other


def test_an_arena_update_nobody_hears_is_not_called_sent(router_endpoint, capsys):
    args = ["arena", "seed-gates-x10", "--remove", "box", "--wait", "0.3"]
    assert main([*args, "--connect", router_endpoint, "--namespace", new_namespace()]) != 0
    assert "nobody subscribes" in capsys.readouterr().err


def test_plan_by_mapping_equals_plan_by_name(planning_service, planner_client):
    by_name = planner_client.plan(plan_request.build_request("seed-gates-x10", time_limit_s=5.0))
    mapping = load_scenario("seed-gates-x10").to_mapping()
    by_mapping = planner_client.plan(plan_request.build_request(mapping, time_limit_s=5.0))
    assert by_mapping.result()["waypoints"] == by_name.result()["waypoints"]


# --- one error reply per malformed query, and the service lives on -------------------------


def _request(**fields) -> bytes:
    return json.dumps({"version": 1, "scenario_name": "seed-gates-x10", **fields}).encode()


MALFORMED = {
    "no payload": (None, ErrorCode.INVALID_REQUEST, None),
    "empty payload": (b"", ErrorCode.INVALID_REQUEST, None),
    "not JSON": (b"plan please", ErrorCode.INVALID_REQUEST, None),
    "not UTF-8": (b"\xff\xfe{}", ErrorCode.INVALID_REQUEST, None),
    "not an object": (b"[1, 2]", ErrorCode.INVALID_REQUEST, None),
    "wrong version": (_request(version=2), ErrorCode.INVALID_REQUEST, "version"),
    "wrong type": (_request(time_limit_s="soon"), ErrorCode.INVALID_REQUEST, "time_limit_s"),
    "unknown key": (_request(colour="red"), ErrorCode.INVALID_REQUEST, "colour"),
    "unknown planner": (_request(planner="dijkstra"), ErrorCode.UNKNOWN_PLANNER, "planner"),
    "unknown scenario": (
        _request(scenario_name="atlantis"),
        ErrorCode.INVALID_SCENARIO,
        "scenario_name",
    ),
    "NaN": (
        b'{"version": 1, "scenario_name": "seed-gates-x10", "seed": NaN}',
        ErrorCode.INVALID_REQUEST,
        None,
    ),
    "huge": (b" " * (plan_request.MAX_PAYLOAD_BYTES + 1), ErrorCode.LIMIT_EXCEEDED, None),
    "deeply nested": (
        b'{"version": 1, "options": ' + b"[" * 5000 + b"]" * 5000 + b"}",
        ErrorCode.LIMIT_EXCEEDED,
        None,
    ),
    "time limit too long": (_request(time_limit_s=31), ErrorCode.LIMIT_EXCEEDED, "time_limit_s"),
    "invalid scenario": (
        json.dumps({"version": 1, "scenario": {"arena": 1}}).encode(),
        ErrorCode.INVALID_SCENARIO,
        "arena",
    ),
}


@pytest.mark.parametrize("payload, code, field", MALFORMED.values(), ids=MALFORMED.keys())
def test_malformed_query_gets_one_error_reply(
    planning_service, planner_client, payload, code, field
):
    replies = raw_query(planner_client.session, plan_key(planner_client.namespace), payload)
    assert len(replies) == 1
    is_error, body = replies[0]
    assert is_error and body["version"] == 1 and body["ok"] is False
    assert body["error"]["code"] == code
    if field is not None:
        problems = body["error"].get("problems", [body["error"]])
        assert field in [p["field"] for p in problems]
    assert health_of(planner_client, planning_service.proc.pid)["ok"] is True


# --- concurrency, timeouts and crashes ----------------------------------------------------------


def test_workers_plan_at_the_same_time(planning_service, planner_client):
    wait_health(planner_client, planning_service.proc.pid, lambda h: h["ready"] == 2)
    with tempfile.TemporaryDirectory() as folder:
        # Each plan waits for the other to be running: only overlapping plans both succeed.
        handles = [planner_client.plan(fake("rendezvous", dir=folder, party=2)) for _ in range(2)]
        for handle in handles:
            assert handle.result()["scenario"] == "fake-rendezvous"


def test_health_answers_while_every_worker_is_busy(planning_service, planner_client):
    pid = planning_service.proc.pid
    wait_health(planner_client, pid, lambda h: h["ready"] == 2)
    with tempfile.TemporaryDirectory() as folder:
        handles = [planner_client.plan(fake("hold", dir=folder)) for _ in range(2)]
        health = wait_health(planner_client, pid, lambda h: h["busy"] == 2)
        assert health["workers"] == 2 and not any(h.done() for h in handles)
        Path(folder, "release").touch()
        for handle in handles:
            assert handle.result()["scenario"] == "fake-hold"


def test_a_full_queue_refuses_at_once_and_loses_nothing_queued(planning_service, planner_client):
    pid = planning_service.proc.pid
    wait_health(planner_client, pid, lambda h: h["ready"] == 2)
    queue_limit = 16 * 2  # WorkerPool's default: 16 waiting requests per worker
    with tempfile.TemporaryDirectory() as folder:
        try:
            held = [planner_client.plan(fake("hold", dir=folder)) for _ in range(2)]
            wait_health(planner_client, pid, lambda h: h["busy"] == 2)
            queued = [planner_client.plan(fake("echo")) for _ in range(queue_limit)]
            wait_health(planner_client, pid, lambda h: h["queued"] == queue_limit)
            with pytest.raises(BalanceBotError) as caught:
                planner_client.plan(fake("echo")).result()
            assert caught.value.code == ErrorCode.LIMIT_EXCEEDED and "busy" in caught.value.message
            assert not any(handle.done() for handle in queued)
        finally:
            Path(folder, "release").touch()
        assert [h.result()["scenario"] for h in held] == ["fake-hold"] * 2
        assert [h.result()["scenario"] for h in queued] == ["fake-echo"] * queue_limit


def test_overrunning_worker_is_killed_and_replaced(planning_service, planner_client):
    pid = planning_service.proc.pid
    before = set(wait_health(planner_client, pid, lambda h: h["ready"] == 2)["worker_pids"])
    with pytest.raises(BalanceBotError) as caught:
        planner_client.plan(fake("sleep", time_limit_s=0.3)).result()
    assert caught.value.code == ErrorCode.TIMEOUT and not isinstance(caught.value, NoReply)
    after = set(wait_health(planner_client, pid, lambda h: h["ready"] == 2)["worker_pids"])
    killed = before - after
    assert len(killed) == 1 and len(after - before) == 1
    wait_gone(killed)
    assert planner_client.plan(fake("echo")).result()["scenario"] == "fake-echo"


def test_crashed_worker_gives_internal_and_the_pool_heals(planning_service, planner_client):
    pid = planning_service.proc.pid
    before = set(wait_health(planner_client, pid, lambda h: h["ready"] == 2)["worker_pids"])
    with pytest.raises(BalanceBotError) as caught:
        planner_client.plan(fake("crash")).result()
    assert caught.value.code == ErrorCode.INTERNAL
    after = set(wait_health(planner_client, pid, lambda h: h["ready"] == 2)["worker_pids"])
    assert len(before - after) == 1
    assert planner_client.plan(fake("echo")).result()["scenario"] == "fake-echo"


def test_planner_exception_gives_internal_and_the_worker_lives(planning_service, planner_client):
    pid = planning_service.proc.pid
    before = wait_health(planner_client, pid, lambda h: h["ready"] == 2)["worker_pids"]
    with pytest.raises(BalanceBotError) as caught:
        planner_client.plan(fake("raise")).result()
    assert caught.value.code == ErrorCode.INTERNAL and "RuntimeError" in caught.value.message
    assert health_of(planner_client, pid)["worker_pids"] == before


# --- scale-out and shutdown --------------------------------------------------------------------


def test_instances_share_load_and_a_killed_one_is_avoided(
    router_endpoint, planning_service, planner_client
):
    other = start_service(
        router_endpoint, planner_client.namespace, planner_client, expect_instances=2
    )
    try:
        handles = [planner_client.plan(fake("echo")) for _ in range(4)]
        for handle in handles:
            handle.result()
        assert {h.instance for h in handles} == {planning_service.instance, other.instance}
        os.kill(other.proc.pid, signal.SIGKILL)
        other.proc.wait()
        handles = [planner_client.plan(fake("echo")) for _ in range(4)]
        for handle in handles:
            assert handle.result()["scenario"] == "fake-echo"
        assert all(h.instance == planning_service.instance for h in handles)
        wait_gone(other.health["worker_pids"])
    finally:
        other.stop()


def test_sigterm_answers_the_query_in_flight_and_exits_cleanly(router_endpoint):
    config = zconfig.build_config(mode="client", connect=[router_endpoint])
    with PlannerClient(config, new_namespace()) as client, tempfile.TemporaryDirectory() as folder:
        service = start_service(router_endpoint, client.namespace, client)
        pid = service.proc.pid
        handle = client.plan(fake("hold", time_limit_s=20.0, dir=folder))
        wait_health(client, pid, lambda h: h["busy"] == 1)
        workers = children_of(pid)
        service.proc.send_signal(signal.SIGTERM)
        # The plan is let go only once the service is stopping (its token withdrawn): a
        # running plan finishes, and its answer is the plan itself.
        assert client.selector.wait_until(lambda ids: service.instance not in ids, 30.0)
        Path(folder, "release").touch()
        assert handle.result()["scenario"] == "fake-hold"
        assert service.proc.wait(30) == 0, service.stderr()
        assert workers and set(workers) >= set(service.health["worker_pids"])
        wait_gone(workers)


# --- the command line on top ----------------------------------------------------------------


def test_query_command_prints_the_plan(planning_service, planner_client, router_endpoint, capsys):
    argv = [
        "query",
        "seed-gates-x10",
        "--connect",
        router_endpoint,
        "--namespace",
        planner_client.namespace,
        "--time-limit",
        "5",
    ]
    assert main([*argv, "--json"]) == 0
    reply = json.loads(capsys.readouterr().out)
    assert reply["ok"] is True and reply["plan"]["scenario"] == "seed-gates-x10"
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert text.startswith("plan for seed-gates-x10 by astar")
    assert len(text.splitlines()) == 2 + len(reply["plan"]["waypoints"])


def test_query_command_without_a_service_says_so(router_endpoint, capsys):
    namespace = new_namespace()
    argv = [
        "query",
        "seed-gates-x10",
        "--connect",
        router_endpoint,
        "--namespace",
        namespace,
        "--timeout",
        "0.3",
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"no planning service answered on {namespace} within 0.3 s" in err
    assert "balancebot serve" in err and len(err.strip().splitlines()) == 1


def test_bench_service_reports_the_contract_fields(capsys):
    argv = [
        "bench",
        "service",
        "--clients",
        "2",
        "--seconds",
        "0.5",
        "--workers",
        "1",
        "--time-limit",
        "5",
        "--json",
    ]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["ok"] is True and result["lost"] == 0 and result["errors"] == 0
    assert result["replies"] > 0
    assert result["throughput_per_s"] == pytest.approx(
        result["replies"] / result["seconds"], rel=1e-3
    )
    p = result["latency_ms"]
    assert 0 < p["p50"] <= p["p90"] <= p["p99"]
