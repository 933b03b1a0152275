"""The console's HTTP server and the token rules, on loopback with stand-in commands."""

from __future__ import annotations

import asyncio
import http.client
import json
import socket
import threading

import pytest
import websockets

from balancebot.model.limits import MANUAL
from balancebot.viz.access import (
    TokenGate,
    is_loopback,
    offered_subprotocols,
    old_name_offered,
    query_token,
    resolve_token,
    token_matches,
    with_subprotocol,
)
from balancebot.viz.console import Broadcast, ConsoleServer, parse_set_point
from balancebot.viz.foxglove_out import FoxgloveOut

TOKEN = "s3cret-token-123"


class Commands:
    """The viewer's commands, standing in: each says whether a subscriber got it."""

    def __init__(self) -> None:
        self.estops = 0
        self.resumes = 0
        self.set_points: list[tuple[float, float]] = []
        self.delivered = True

    def estop(self) -> bool:
        self.estops += 1
        return self.delivered

    def cmd_vel(self, linear: float, angular: float) -> bool:
        self.set_points.append((linear, angular))
        return self.delivered

    def resume(self) -> bool:
        self.resumes += 1
        return self.delivered


@pytest.fixture
def console(request):
    """A console server; ``request.param``: its keywords (``token``, ``allow_drive``)."""
    options = {"token": None, "allow_drive": True, **getattr(request, "param", {})}
    commands, bus = Commands(), Broadcast()
    server = ConsoleServer(
        "127.0.0.1", 0, bus=bus, commands=commands, status=lambda: {"ok": 1}, **options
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
    assert json.loads(data)["delivered"] is True
    assert call(server, "POST", "/api/resume", {})[0] == 200
    assert commands.estops == 1 and commands.set_points == [(MANUAL.linear, -0.5)]
    assert commands.resumes == 1


@pytest.mark.parametrize("console", [{"allow_drive": False}], indirect=True)
def test_without_allow_drive_the_console_may_stop_but_not_drive(console):
    """Driving from the console is opt-in (issue 23): ``balancebot viz --allow-drive``."""
    server, commands, _ = console
    status, data = call(server, "POST", "/api/cmd_vel", {"linear": 0.3, "angular": 0.0})
    assert status == 403 and "--allow-drive" in json.loads(data)["error"]
    assert call(server, "POST", "/api/resume", {})[0] == 403
    assert call(server, "POST", "/api/estop", {})[0] == 200
    assert json.loads(call(server, "GET", "/api/status")[1])["drive"] is False
    assert commands.set_points == [] and commands.resumes == 0 and commands.estops == 1


def test_a_command_nobody_receives_is_reported_not_delivered(console):
    server, commands, _ = console
    commands.delivered = False  # no controller subscribes (or the router hides it)
    for path, body in (("/api/cmd_vel", {"linear": 0.3, "angular": 0}), ("/api/estop", {})):
        status, data = call(server, "POST", path, body)
        reply = json.loads(data)
        assert status == 503 and reply["ok"] is False and reply["delivered"] is False
        assert reply["error"].startswith("not delivered")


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


@pytest.mark.parametrize("console", [{"token": TOKEN}], indirect=True)
def test_with_a_token_the_api_needs_it(console):
    server, commands, _ = console
    assert call(server, "POST", "/api/estop", {})[0] == 401
    assert call(server, "GET", "/api/status")[0] == 401
    assert call(server, "POST", "/api/estop", {}, {"X-Balancebot-Token": "wrong-token"})[0] == 401
    assert call(server, "POST", "/api/estop", {}, {"X-Balancebot-Token": TOKEN})[0] == 200
    assert call(server, "GET", f"/api/status?token={TOKEN}")[0] == 200
    assert call(server, "GET", "/")[0] == 200  # the page itself holds no data
    assert commands.estops == 1


@pytest.mark.parametrize("console", [{"token": TOKEN}], indirect=True)
def test_the_page_loaded_with_the_token_gets_it_as_a_cookie(console):
    server, commands, _ = console
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=10)
    conn.request("GET", "/")
    reply = conn.getresponse()
    reply.read()
    assert reply.getheader("Set-Cookie") is None  # no token offered, none given
    conn.request("GET", f"/?token={TOKEN}")
    reply = conn.getresponse()
    reply.read()
    cookie = reply.getheader("Set-Cookie")
    conn.close()
    assert cookie.startswith(f"balancebot_token={TOKEN};") and "HttpOnly" in cookie
    assert "SameSite=Strict" in cookie
    sent = {"Cookie": f"balancebot_token={TOKEN}"}
    assert call(server, "POST", "/api/estop", {}, sent)[0] == 200
    assert call(server, "POST", "/api/estop", {}, {"Cookie": "balancebot_token=nope"})[0] == 401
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


def test_the_gate_renames_only_an_old_name_offered_alone():
    request = b"GET / HTTP/1.1\r\nHost: x\r\nsec-websocket-protocol: foxglove.websocket.v1\r\n\r\n"
    assert offered_subprotocols(request) == ["foxglove.websocket.v1"]
    assert old_name_offered(request) == "foxglove.websocket.v1"
    renamed = with_subprotocol(request, "foxglove.sdk.v1")
    assert offered_subprotocols(renamed) == ["foxglove.sdk.v1"]
    assert renamed.startswith(b"GET / HTTP/1.1\r\nHost: x\r\n") and renamed.endswith(b"\r\n\r\n")
    both = (
        b"GET / HTTP/1.1\r\nSec-WebSocket-Protocol: foxglove.websocket.v1, foxglove.sdk.v1\r\n\r\n"
    )
    assert old_name_offered(both) is None  # the server's own name: passed on unchanged
    assert old_name_offered(b"GET / HTTP/1.1\r\nSec-WebSocket-Protocol: chat\r\n\r\n") is None


def test_an_old_foxglove_client_gets_in_through_the_token_gate():
    """The real foxglove-sdk server behind the gate with a token: a client offering
    ``foxglove.websocket.v1`` alone is answered with that name, and still needs the token."""
    out = FoxgloveOut("127.0.0.1", 0, lambda: None)
    gate = TokenGate("127.0.0.1", 0, out.port, TOKEN)

    async def first_op(query: str, offer: str) -> tuple[str, str]:
        url = f"ws://127.0.0.1:{gate.port}/{query}"
        async with websockets.connect(url, subprotocols=[offer]) as ws:
            return ws.subprotocol, json.loads(await ws.recv())["op"]

    try:
        for offer in ("foxglove.websocket.v1", "foxglove.sdk.v1"):
            assert asyncio.run(first_op(f"?token={TOKEN}", offer)) == (offer, "serverInfo")
        with pytest.raises(websockets.InvalidStatus, match="401"):
            asyncio.run(first_op("", "foxglove.websocket.v1"))
    finally:
        gate.close()
        out.close()
