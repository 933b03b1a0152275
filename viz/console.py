"""The web console's HTTP server: the page, a Server-Sent Events feed, and two commands.

- ``GET /`` (and ``/console.js``, ``/console.css``): the page, plain HTML and JavaScript shipped
  in the package (no CDN: it works offline).
- ``GET /api/events``: ``text/event-stream`` of ``plan``, ``telemetry``, ``log`` and
  ``status`` events, each one JSON object; the latest plan message is sent first.
- ``POST /api/estop``: the estop, through the viewer's Zenoh session (its identity).
- ``POST /api/cmd_vel`` with ``{"linear": m/s, "angular": rad/s}``: one driving set-point,
  clamped to the manual caps (:data:`~balancebot.model.limits.MANUAL`); the page sends them at
  10 Hz while a key is held. Only with ``allow_drive`` (``balancebot viz --allow-drive``);
  otherwise refused (403).
- ``POST /api/resume``: tell a robot released after a take-over to go on with its plan (only
  with ``allow_drive``).
- ``POST /api/arena`` with ``{"add": [...], "remove": [...], "gates": [...]}`` (any of them, as
  an arena update holds them, docs/interface.md): one update of the shared scenario's arena on
  ``NS/arena/update``. Only with ``allow_arena`` (``balancebot viz --allow-arena``, an
  operator's right); otherwise refused (403). A bad change is 400 naming its field. The
  ``arena`` event then lists what is down (each scenario's whole arena, as heard).

A command's reply says whether it was delivered: 200 with ``"delivered": true`` when a
subscriber (a controller the router lets the viewer reach) received it, else 503 with
``"delivered": false``, never a quiet success.

Every ``/api`` request must carry the token when one is set (see :mod:`.access`): the
``X-Balancebot-Token`` header, the ``balancebot_token`` cookie the page is given when it is
loaded with ``?token=T`` (so the page's own requests carry the token in no URL), or the
``token`` query parameter. Against other web pages driving the robot through the browser: a
POST must be ``application/json`` (which a cross-site form cannot send without a preflight the
server never grants), and a request whose ``Origin`` is not this server is refused.
"""

from __future__ import annotations

import contextlib
import json
import math
import queue
import re
import threading
import time
from collections import deque
from http import HTTPStatus
from http.cookies import CookieError, SimpleCookie
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from urllib.parse import urlsplit

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.model.limits import MANUAL, ManualCaps
from balancebot.viz.access import is_loopback, query_token, token_matches

STATIC = {
    "/": ("index.html", "text/html; charset=utf-8"),
    "/console.js": ("console.js", "text/javascript; charset=utf-8"),
    "/console.css": ("console.css", "text/css; charset=utf-8"),
}
QUEUE_LENGTH = 256
"""Events buffered per browser; a slower one loses the oldest."""
LOG_REPLAY = 50
"""Log lines a browser gets when it connects (the latest ones)."""
KEEPALIVE_S = 1.0
MAX_BODY = 4096
TOKEN_COOKIE = "balancebot_token"
_COOKIE_SAFE = re.compile(r"[A-Za-z0-9._~-]+")
"""Tokens that go in a cookie as they are (generated ones do; others stay in the URL)."""
DRIVE_OFF = "driving from the console is off (start balancebot viz with --allow-drive)"
ARENA_OFF = "changing the arena from the console is off (start balancebot viz with --allow-arena)"
NOT_DELIVERED = (
    "not delivered: nothing subscribes (no controller, or the router does not let this "
    "viewer's identity reach one)"
)


class Broadcast:
    """Events fanned out to every connected browser, the latest plan kept for newcomers."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._queues: list[queue.Queue] = []
        self.plan: dict | None = None
        self._logs: deque[bytes] = deque(maxlen=LOG_REPLAY)
        self.sent = 0

    def publish(self, event: str, data: dict) -> None:
        text = f"event: {event}\ndata: {json.dumps(data, allow_nan=False)}\n\n".encode()
        with self._lock:
            if event == "plan":
                self.plan = data
            elif event == "log":
                self._logs.append(text)
            targets = list(self._queues)
        for q in targets:
            while True:
                try:
                    q.put_nowait(text)
                    break
                except queue.Full:
                    with contextlib.suppress(queue.Empty):
                        q.get_nowait()
        self.sent += 1

    def subscribe(self) -> queue.Queue:
        q: queue.Queue = queue.Queue(QUEUE_LENGTH)
        with self._lock:
            self._queues.append(q)
            if self.plan is not None:
                q.put_nowait(f"event: plan\ndata: {json.dumps(self.plan)}\n\n".encode())
            for text in self._logs:
                q.put_nowait(text)
        return q

    def unsubscribe(self, q: queue.Queue) -> None:
        with self._lock:
            self._queues.remove(q)

    @property
    def browsers(self) -> int:
        with self._lock:
            return len(self._queues)


def parse_set_point(body: bytes, limits: ManualCaps) -> tuple[float, float]:
    """(linear, angular) from a ``cmd_vel`` request body, clamped to ``limits``; ValueError
    naming the field if it is not one."""
    try:
        data = json.loads(body)
    except (ValueError, UnicodeDecodeError):
        raise ValueError("body: expected a JSON object") from None
    if not isinstance(data, dict):
        raise ValueError("body: expected a JSON object")
    out = []
    for name, cap in (("linear", limits.linear), ("angular", limits.angular)):
        value = data.get(name)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{name}: expected a number")
        if not math.isfinite(value):
            raise ValueError(f"{name}: expected a finite number")
        out.append(max(-cap, min(cap, float(value))))
    return out[0], out[1]


class ConsoleServer(ThreadingHTTPServer):
    """The console on ``(host, port)``; ``commands`` has ``estop()``, ``cmd_vel(l, a)`` and
    ``resume()``, each returning whether a subscriber received it. ``allow_drive``: whether
    the page may drive (``cmd_vel``, resume); ``status()`` is extended with it as ``drive``."""

    daemon_threads = True

    def __init__(
        self,
        host,
        port,
        *,
        bus,
        commands,
        token,
        status,
        limits: ManualCaps = MANUAL,
        allow_drive: bool = False,
        allow_arena: bool = False,
    ):
        self.bus, self.commands, self.token = bus, commands, token
        self.status = lambda: {**status(), "drive": allow_drive, "arena": allow_arena}
        self.limits = limits
        self.allow_drive = allow_drive
        self.allow_arena = allow_arena
        self.stopping = threading.Event()
        self.estops = 0
        self.set_points = 0
        try:
            super().__init__((host, port), ConsoleHandler)
        except OSError as exc:
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST,
                f"cannot serve the console on {host}:{port}: {exc.strerror}",
                "--http-port",
            ) from None
        self.port = self.server_address[1]
        self._thread = threading.Thread(target=self.serve_forever, name="console", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self.stopping.set()
        self.shutdown()
        self.server_close()


class ConsoleHandler(BaseHTTPRequestHandler):
    server: ConsoleServer
    protocol_version = "HTTP/1.1"

    def log_message(self, format, *args) -> None:
        pass  # one line per request would drown the viewer's own output

    def do_GET(self) -> None:
        path = urlsplit(self.path).path
        if path in STATIC:
            self._static(*STATIC[path])
        elif path == "/api/events" and self._allowed():
            self._events()
        elif path == "/api/status" and self._allowed():
            self._json(HTTPStatus.OK, self.server.status())
        elif not path.startswith("/api/"):
            self._json(HTTPStatus.NOT_FOUND, {"ok": False, "error": f"no page {path}"})

    def do_POST(self) -> None:
        path = urlsplit(self.path).path
        if not self._allowed():
            return
        if self.headers.get("Content-Type", "").split(";")[0].strip() != "application/json":
            self._json(HTTPStatus.UNSUPPORTED_MEDIA_TYPE, {"ok": False, "error": "send JSON"})
            return
        length = int(self.headers.get("Content-Length") or 0)
        if length > MAX_BODY:
            self._json(HTTPStatus.REQUEST_ENTITY_TOO_LARGE, {"ok": False, "error": "too big"})
            return
        body = self.rfile.read(length)
        if path in ("/api/cmd_vel", "/api/resume") and not self.server.allow_drive:
            self._json(HTTPStatus.FORBIDDEN, {"ok": False, "error": DRIVE_OFF})
        elif path == "/api/arena" and not self.server.allow_arena:
            self._json(HTTPStatus.FORBIDDEN, {"ok": False, "error": ARENA_OFF})
        elif path == "/api/arena":
            self._arena(body)
        elif path == "/api/estop":
            self._command(self.server.commands.estop)
            self.server.estops += 1
        elif path == "/api/resume":
            self._command(self.server.commands.resume)
        elif path == "/api/cmd_vel":
            try:
                linear, angular = parse_set_point(body, self.server.limits)
            except ValueError as exc:
                self._json(HTTPStatus.BAD_REQUEST, {"ok": False, "error": str(exc)})
                return
            self._command(self.server.commands.cmd_vel, linear, angular)
            self.server.set_points += 1
        else:
            self._json(HTTPStatus.NOT_FOUND, {"ok": False, "error": f"no endpoint {path}"})

    def _arena(self, body: bytes) -> None:
        """One arena update from the page's change; the reply says whether it was delivered."""
        try:
            change = json.loads(body.decode("utf-8"))
            if not isinstance(change, dict):
                raise ValueError("send a JSON object")
        except (UnicodeDecodeError, ValueError) as exc:
            self._json(HTTPStatus.BAD_REQUEST, {"ok": False, "error": f"not JSON: {exc}"})
            return
        try:
            delivered, update = self.server.commands.arena(change)
        except BalanceBotError as exc:
            problem = exc.problems[0]
            error = {"ok": False, "error": problem.message, "field": problem.field}
            self._json(HTTPStatus.BAD_REQUEST, error)
            return
        except Exception as exc:  # the Zenoh session is closing: say so, keep serving
            self._json(HTTPStatus.SERVICE_UNAVAILABLE, {"ok": False, "error": str(exc)})
            return
        reply = {"ok": delivered, "delivered": delivered, "update": update}
        if not delivered:
            reply["error"] = NOT_DELIVERED
        self._json(HTTPStatus.OK if delivered else HTTPStatus.SERVICE_UNAVAILABLE, reply)

    def _command(self, send, *args) -> None:
        """Send a command; the browser hears whether a subscriber received it (a closing
        session refuses)."""
        try:
            delivered = bool(send(*args))
        except Exception as exc:  # the Zenoh session is closing: say so, keep serving
            self._json(HTTPStatus.SERVICE_UNAVAILABLE, {"ok": False, "error": str(exc)})
            return
        reply = {"ok": delivered, "sent": list(args), "delivered": delivered}
        if not delivered:
            reply["error"] = NOT_DELIVERED
        self._json(HTTPStatus.OK if delivered else HTTPStatus.SERVICE_UNAVAILABLE, reply)

    def _allowed(self) -> bool:
        """The token (when one is set) and, for a browser, an Origin that is this server."""
        origin, host = self.headers.get("Origin"), self.headers.get("Host") or ""
        if self.server.token is None and not is_loopback(urlsplit(f"//{host}").hostname or ""):
            # No token means loopback only: a page on another name (DNS rebinding) is refused.
            self._json(HTTPStatus.FORBIDDEN, {"ok": False, "error": "not a loopback host"})
            return False
        if origin is not None and origin not in (f"http://{host}", f"https://{host}"):
            self._json(HTTPStatus.FORBIDDEN, {"ok": False, "error": "foreign origin"})
            return False
        offered = (
            self.headers.get("X-Balancebot-Token") or self._cookie_token() or query_token(self.path)
        )
        if not token_matches(self.server.token, offered):
            self._json(HTTPStatus.UNAUTHORIZED, {"ok": False, "error": "token required"})
            return False
        return True

    def _cookie_token(self) -> str | None:
        try:
            cookie = SimpleCookie(self.headers.get("Cookie") or "")
        except CookieError:
            return None
        morsel = cookie.get(TOKEN_COOKIE)
        return None if morsel is None else morsel.value

    def _static(self, name: str, content_type: str) -> None:
        data = resources.files("balancebot.viz").joinpath("static", name).read_bytes()
        self.send_response(HTTPStatus.OK)
        token = query_token(self.path)
        if (
            self.server.token is not None
            and token_matches(self.server.token, token)
            and _COOKIE_SAFE.fullmatch(token)
        ):
            # The page's own requests then carry the token in a header and this cookie, in no
            # URL (HttpOnly: no script reads it; SameSite: no other site's page sends it).
            self.send_header(
                "Set-Cookie", f"{TOKEN_COOKIE}={token}; Path=/; HttpOnly; SameSite=Strict"
            )
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(data)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(data)

    def _json(self, status: HTTPStatus, obj: dict) -> None:
        data = json.dumps(obj).encode()
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def _events(self) -> None:
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", "text/event-stream")
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.close_connection = True
        q = self.server.bus.subscribe()
        try:
            next_status = 0.0
            while not self.server.stopping.is_set():
                if time.monotonic() >= next_status:  # also the keep-alive
                    next_status = time.monotonic() + KEEPALIVE_S
                    status = json.dumps(self.server.status())
                    self.wfile.write(f"event: status\ndata: {status}\n\n".encode())
                with contextlib.suppress(queue.Empty):
                    self.wfile.write(q.get(timeout=max(0.0, next_status - time.monotonic())))
                self.wfile.flush()
        except OSError:
            pass  # the browser went away
        finally:
            self.server.bus.unsubscribe(q)
