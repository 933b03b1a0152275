"""Who may reach the viewer: loopback freely, anywhere else only with a token.

Both servers bind 127.0.0.1 unless told otherwise. Bound to any other address they require a
token (``--token``, or one generated and printed at start): the console's API takes it as the
``token`` query parameter or an ``X-Balancebot-Token`` header, the Foxglove WebSocket as the
``token`` query parameter of its URL (``ws://HOST:8765/?token=T``), checked by
:class:`TokenGate`, a small TCP relay in front of the Foxglove server (which has no
authentication of its own) that reads the upgrade request and passes the connection through
when the token is right. Tokens are compared in constant time.

The gate also answers older Foxglove clients: foxglove-sdk serves the WebSocket protocol only
under its new name :data:`SUBPROTOCOL`, while clients built on ``@foxglove/ws-protocol`` (and
Lichtblick before December 2025) offer the same protocol under its old name,
``foxglove.websocket.v1``. A client offering only an old name gets its request passed on with
the new name, and the server's answer passed back with the name the client offered.
"""

from __future__ import annotations

import contextlib
import hmac
import ipaddress
import secrets
import socket
import threading
from urllib.parse import parse_qs, urlsplit

TOKEN_BYTES = 24
HEADER_LIMIT = 16384
"""Bytes of request header the gate reads before it gives up on a client."""
HANDSHAKE_TIMEOUT_S = 10.0
REFUSED = b"HTTP/1.1 401 Unauthorized\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"
SUBPROTOCOL = "foxglove.sdk.v1"
"""The WebSocket subprotocol foxglove-sdk serves."""
OLD_SUBPROTOCOLS = ("foxglove.websocket.v1",)
"""Older names of the same protocol, which the gate accepts and answers with."""
_PROTOCOL_FIELD = b"sec-websocket-protocol"


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def resolve_token(bind: str, given: str | None) -> str | None:
    """The token the servers require: ``given`` if any, None on loopback without one, else a
    fresh random one."""
    if given:
        return given
    return None if is_loopback(bind) else secrets.token_urlsafe(TOKEN_BYTES)


def token_matches(expected: str | None, offered: str | None) -> bool:
    if expected is None:
        return True
    return offered is not None and hmac.compare_digest(expected.encode(), offered.encode())


def query_token(target: str) -> str | None:
    """The ``token`` query parameter of a request target such as ``/api/events?token=T``."""
    values = parse_qs(urlsplit(target).query).get("token")
    return values[0] if values else None


def request_target(header: bytes) -> str | None:
    """The target of an HTTP request's first line (``GET /?token=T HTTP/1.1``)."""
    first = header.split(b"\r\n", 1)[0].decode("latin-1").split()
    return first[1] if len(first) == 3 else None


def offered_subprotocols(header: bytes) -> list[str]:
    """The subprotocols a WebSocket upgrade request offers (``Sec-WebSocket-Protocol``)."""
    offered: list[str] = []
    for line in header.split(b"\r\n\r\n", 1)[0].split(b"\r\n")[1:]:
        name, _, value = line.partition(b":")
        if name.strip().lower() == _PROTOCOL_FIELD:
            offered += [v.strip() for v in value.decode("latin-1").split(",") if v.strip()]
    return offered


def with_subprotocol(header: bytes, name: str) -> bytes:
    """``header`` (a request's or a response's) with its ``Sec-WebSocket-Protocol`` fields
    replaced by one naming ``name`` alone."""
    head, sep, rest = header.partition(b"\r\n\r\n")
    lines = head.split(b"\r\n")
    kept = [lines[0]] + [
        line for line in lines[1:] if line.partition(b":")[0].strip().lower() != _PROTOCOL_FIELD
    ]
    kept.append(b"Sec-WebSocket-Protocol: " + name.encode("latin-1"))
    return b"\r\n".join(kept) + sep + rest


def old_name_offered(header: bytes) -> str | None:
    """The old subprotocol name to answer with, when the request offers one and not
    :data:`SUBPROTOCOL` itself; None otherwise (the request goes on unchanged)."""
    offered = offered_subprotocols(header)
    if SUBPROTOCOL in offered:
        return None
    return next((name for name in offered if name in OLD_SUBPROTOCOLS), None)


class TokenGate:
    """Listens on ``(host, port)`` and relays each connection whose request carries the token
    (any, when ``token`` is None) to the server at ``127.0.0.1:backend_port``; others get 401
    and are closed. A request offering an old name of the protocol only is renamed on the way
    (see the module's text)."""

    def __init__(self, host: str, port: int, backend_port: int, token: str | None) -> None:
        self.backend_port = backend_port
        self.token = token
        self.refused = 0
        self._sock = socket.create_server((host, port), reuse_port=False)
        self.port = self._sock.getsockname()[1]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._accept, name="token-gate", daemon=True)
        self._thread.start()

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                client, _ = self._sock.accept()
            except OSError:
                return  # closed
            threading.Thread(target=self._serve, args=(client,), daemon=True).start()

    def _serve(self, client: socket.socket) -> None:
        with contextlib.ExitStack() as stack:
            stack.enter_context(client)
            header = self._read_header(client)
            target = None if header is None else request_target(header)
            if target is None or not token_matches(self.token, query_token(target)):
                self.refused += 1
                with contextlib.suppress(OSError):
                    client.sendall(REFUSED)
                return
            backend = stack.enter_context(
                socket.create_connection(("127.0.0.1", self.backend_port))
            )
            old_name = old_name_offered(header)
            if old_name is not None:
                header = with_subprotocol(header, SUBPROTOCOL)
            backend.sendall(header)
            if old_name is not None and not self._answer_as(old_name, backend, client):
                return
            client.settimeout(None)
            pump = threading.Thread(target=_pump, args=(backend, client), daemon=True)
            pump.start()
            _pump(client, backend)
            pump.join()

    def _answer_as(self, name: str, backend: socket.socket, client: socket.socket) -> bool:
        """Pass the server's answer to the client, its subprotocol renamed ``name`` when it
        accepted the upgrade; False when the server closed before answering."""
        answer = self._read_header(backend)
        if answer is None:
            return False
        if answer.startswith(b"HTTP/1.1 101") and offered_subprotocols(answer) == [SUBPROTOCOL]:
            answer = with_subprotocol(answer, name)
        try:
            client.sendall(answer)
        except OSError:
            return False
        backend.settimeout(None)
        return True

    @staticmethod
    def _read_header(client: socket.socket) -> bytes | None:
        client.settimeout(HANDSHAKE_TIMEOUT_S)
        data = b""
        try:
            while b"\r\n\r\n" not in data:
                chunk = client.recv(4096)
                if not chunk or len(data) > HEADER_LIMIT:
                    return None
                data += chunk
        except OSError:
            return None
        return data

    def close(self) -> None:
        self._stop.set()
        self._sock.close()


def _pump(source: socket.socket, sink: socket.socket) -> None:
    """Copy bytes until either side closes, then shut the other down."""
    try:
        while chunk := source.recv(65536):
            sink.sendall(chunk)
    except OSError:
        pass
    finally:
        with contextlib.suppress(OSError):
            sink.shutdown(socket.SHUT_WR)
        with contextlib.suppress(OSError):
            source.shutdown(socket.SHUT_RD)
