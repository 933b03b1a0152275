"""The console's HTTP server and the token rules, on loopback with stand-in commands."""

from __future__ import annotations

import http.client
import json
import socket
import threading

import pytest

from balancebot.model.limits import MANUAL
from balancebot.viz.access import (
    TokenGate,
    is_loopback,
    query_token,
    resolve_token,
    token_matches,
)
from balancebot.viz.console import Broadcast, ConsoleServer, parse_set_point

TOKEN = "s3cret-token-123"


class Commands:
    def __init__(self) -> None:
        self.estops = 0
        self.set_points: list[tuple[float, float]] = []

    def estop(self) -> None:
        self.estops += 1

    def cmd_vel(self, linear: float, angular: float) -> None:
        self.set_points.append((linear, angular))


@pytest.fixture
def console(request):
    token = getattr(request, "param", None)
    commands, bus = Commands(), Broadcast()
    server = ConsoleServer(
        "127.0.0.1", 0, bus=bus, commands=commands, token=token, status=lambda: {"ok": 1}
    )
    yield server, commands, bus
    server.close()


def call(server, method, path, body=None, headers=None):
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=10)
    sent = {"Content-Type": "application/json", **(headers or {})}
    conn.request(method, path, body=None if body is None else json.dumps(body), headers=sent)
    reply = conn.getresponse()
    data = reply.read()
    conn.close()
    return reply.status, data


def test_the_page_and_its_script_are_served(console):
    server, _, _ = console
    status, page = call(server, "GET", "/")
    assert status == 200 and b'<script src="console.js">' in page
    status, script = call(server, "GET", "/console.js")
    assert status == 200 and b"/api/events" in script and b"http" not in script.split(b"\n")[0]
    assert call(server, "GET", "/nothing")[0] == 404


def test_estop_and_set_points_reach_the_commands(console):
    server, commands, _ = console
    assert call(server, "POST", "/api/estop", {})[0] == 200
    status, data = call(server, "POST", "/api/cmd_vel", {"linear": 9.0, "angular": -0.5})
    assert status == 200 and json.loads(data)["sent"] == [MANUAL.linear, -0.5]
    assert commands.estops == 1 and commands.set_points == [(MANUAL.linear, -0.5)]


@pytest.mark.parametrize(
    "body, field",
    [
        ({"linear": "fast", "angular": 0}, "linear"),
        ({"linear": 0}, "angular"),
        ({"linear": True, "angular": 0}, "linear"),
        ([1, 2], "body"),
    ],
)
def test_a_bad_set_point_is_refused_naming_its_field(console, body, field):
    server, commands, _ = console
    status, data = call(server, "POST", "/api/cmd_vel", body)
    assert status == 400 and json.loads(data)["error"].startswith(field)
    assert commands.set_points == []
    with pytest.raises(ValueError, match="finite"):
        parse_set_point(b'{"linear": NaN, "angular": 0}', MANUAL)


def test_other_web_pages_cannot_command_through_the_browser(console):
    server, commands, _ = console
    assert call(server, "POST", "/api/estop", {}, {"Content-Type": "text/plain"})[0] == 415
    foreign = {"Origin": "http://evil.example"}
    assert call(server, "POST", "/api/cmd_vel", {"linear": 1, "angular": 0}, foreign)[0] == 403
    rebound = {"Host": f"evil.example:{server.port}"}
    assert call(server, "POST", "/api/estop", {}, rebound)[0] == 403
    same = {"Origin": f"http://127.0.0.1:{server.port}"}
    assert call(server, "POST", "/api/estop", {}, same)[0] == 200
    assert commands.estops == 1 and commands.set_points == []


@pytest.mark.parametrize("console", [TOKEN], indirect=True)
def test_with_a_token_the_api_needs_it(console):
    server, commands, _ = console
    assert call(server, "POST", "/api/estop", {})[0] == 401
    assert call(server, "GET", "/api/status")[0] == 401
    assert call(server, "POST", "/api/estop", {}, {"X-Balancebot-Token": "wrong-token"})[0] == 401
    assert call(server, "POST", "/api/estop", {}, {"X-Balancebot-Token": TOKEN})[0] == 200
    assert call(server, "GET", f"/api/status?token={TOKEN}")[0] == 200
    assert call(server, "GET", "/")[0] == 200  # the page itself holds no data
    assert commands.estops == 1


def test_the_event_feed_starts_with_the_plan_and_the_latest_log_lines(console):
    server, _, bus = console
    bus.publish("plan", {"version": 1, "plan": None, "scenario": {"name": "s"}})
    bus.publish("log", {"message": "state: driving"})
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=10)
    conn.request("GET", "/api/events")
    reply = conn.getresponse()
    assert reply.getheader("Content-Type") == "text/event-stream"
    events = []
    while len(events) < 4:
        line = reply.fp.readline().decode()
        if line.startswith("event: "):
            events.append(line.split(": ", 1)[1].strip())
            if len(events) == 3:
                bus.publish("telemetry", {"t": 1.0})
    assert events == ["status", "plan", "log", "telemetry"]
    conn.close()


def test_a_slow_browser_loses_the_oldest_events_not_the_newest():
    bus = Broadcast()
    q = bus.subscribe()
    for i in range(1000):
        bus.publish("telemetry", {"i": i})
    texts = [q.get_nowait().decode() for _ in range(q.qsize())]
    assert '"i": 999' in texts[-1] and len(texts) < 1000


def test_token_rules():
    assert resolve_token("127.0.0.1", None) is None
    assert resolve_token("::1", None) is None and resolve_token("localhost", None) is None
    generated = resolve_token("0.0.0.0", None)
    assert generated and len(generated) >= 24 and generated != resolve_token("0.0.0.0", None)
    assert resolve_token("0.0.0.0", "given-token") == "given-token"
    assert token_matches(None, None) and not token_matches("a", None)
    assert token_matches("abc", "abc") and not token_matches("abc", "abd")
    assert query_token("/api/events?token=x%2By&n=1") == "x+y" and query_token("/") is None
    assert not is_loopback("192.168.1.2") and not is_loopback("example.org")


@pytest.fixture
def echo_backend():
    """A loopback server that answers every connection with what it first received."""
    sock = socket.create_server(("127.0.0.1", 0))

    def serve():
        while True:
            try:
                conn, _ = sock.accept()
            except OSError:
                return
            with conn:
                conn.sendall(b"echo:" + conn.recv(4096))

    threading.Thread(target=serve, daemon=True).start()
    yield sock.getsockname()[1]
    sock.close()


def through_gate(gate: TokenGate, target: str) -> bytes:
    with socket.create_connection(("127.0.0.1", gate.port), timeout=10) as conn:
        conn.sendall(f"GET {target} HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\n\r\n".encode())
        data = b""
        while chunk := conn.recv(4096):
            data += chunk
    return data


def test_the_gate_relays_only_requests_with_the_token(echo_backend):
    gate = TokenGate("127.0.0.1", 0, echo_backend, TOKEN)
    try:
        assert through_gate(gate, "/").startswith(b"HTTP/1.1 401")
        assert through_gate(gate, "/?token=nope").startswith(b"HTTP/1.1 401")
        relayed = through_gate(gate, f"/?token={TOKEN}")
        assert relayed.startswith(b"echo:GET /?token=")
        assert gate.refused == 2
    finally:
        gate.close()
