"""Zenoh session configuration shared by every node: service, controller, teleop, router, clients.

A configuration starts from a json5 file (``--zenoh-config``: TLS, usrpwd authentication,
access control ...) or from Zenoh's defaults, and then the command line's mode and endpoints are
written into it. Without a file, multicast scouting is off: processes find each other through
explicit endpoints (loopback by default), never by surprise on a shared network.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import zenoh

from balancebot.errors import BalanceBotError, ErrorCode

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
"""Where ``serve`` and ``router`` listen and ``query`` connects when given no endpoint."""
MODES = ("peer", "client", "router")


def build_config(
    *,
    mode: str | None = "peer",
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    config_file: str | Path | None = None,
) -> zenoh.Config:
    """A Zenoh configuration: ``config_file`` (or the defaults) with these settings written in.

    Without a file, an empty ``listen`` means "listen nowhere" (a peer that only connects out),
    and multicast scouting is disabled. With a file, only the settings given here override it;
    ``mode=None`` keeps the file's mode (Zenoh's default, peer, without a file).
    """
    if mode is None:
        config = _load(config_file) if config_file is not None else zenoh.Config()
        return _with_endpoints(config, listen, connect, from_file=config_file is not None)
    if mode not in MODES:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            f"unknown Zenoh mode {mode!r}; choose one of {', '.join(MODES)}",
            "--mode",
        )
    config = _load(config_file) if config_file is not None else zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    return _with_endpoints(config, listen, connect, from_file=config_file is not None)


def peer_config(connect: Sequence[str], listen: Sequence[str] | None = None) -> zenoh.Config:
    """A peer configuration that connects to ``connect`` with multicast scouting off.

    ``listen`` replaces Zenoh's default listening endpoints when given (None keeps Zenoh's: a
    random TCP port on every interface, so other peers can reach this one).
    """
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps("peer"))
    _insert(config, "connect/endpoints", list(connect), "--connect")
    if listen is not None:
        _insert(config, "listen/endpoints", list(listen), "--listen")
    config.insert_json5("scouting/multicast/enabled", "false")
    return config


def _with_endpoints(
    config: zenoh.Config, listen: Sequence[str], connect: Sequence[str], *, from_file: bool
) -> zenoh.Config:
    if not from_file or listen:
        _insert(config, "listen/endpoints", list(listen), "--listen")
    if not from_file or connect:
        _insert(config, "connect/endpoints", list(connect), "--connect")
    if not from_file:
        config.insert_json5("scouting/multicast/enabled", "false")
    return config


def endpoints(config: zenoh.Config, which: str) -> list[str]:
    """The ``listen`` or ``connect`` endpoints a configuration holds (all modes together)."""
    value = json.loads(config.get_json(f"{which}/endpoints"))
    if isinstance(value, dict):  # Zenoh's per-mode form {"router": [...], "peer": [...]}
        return sorted({e for v in value.values() for e in v})
    return list(value or [])


def error_text(exc: Exception) -> str:
    """A Zenoh error without the Rust source location it ends with."""
    return str(exc).split(" at /")[0].strip()


def _insert(config: zenoh.Config, key: str, value: list[str], option: str) -> None:
    try:
        config.insert_json5(key, json.dumps(value))
    except zenoh.ZError as exc:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            f"bad Zenoh endpoint in {', '.join(value)}: {error_text(exc)}",
            option,
        ) from None


def open_session(config: zenoh.Config, *, what: str = "a Zenoh session") -> zenoh.Session:
    """``zenoh.open`` with its failure (an endpoint in use, nothing to connect to) reported as
    a BalanceBotError naming the endpoints."""
    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        listen, connect = endpoints(config, "listen"), endpoints(config, "connect")
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            f"cannot open {what} (listen: {', '.join(listen) or 'none'}; connect: "
            f"{', '.join(connect) or 'none'}): {error_text(exc)}",
            "--listen" if listen else "--connect",
        ) from None


def _load(path: str | Path) -> zenoh.Config:
    if not Path(path).is_file():
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"no Zenoh config file {path}", "--zenoh-config"
        )
    try:
        return zenoh.Config.from_file(str(path))
    except zenoh.ZError as exc:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            f"the Zenoh config file {path} is not valid: {error_text(exc)}",
            "--zenoh-config",
        ) from None


def reporting_locators(config: zenoh.Config) -> zenoh.Config:
    """``config`` with the session's own admin space readable, so :func:`listening_locators`
    can tell where it listens: a listener on port 0 gets a free port from the kernel when it
    binds, with no gap in which another process could take it."""
    config.insert_json5("adminspace", '{"enabled": true, "permissions": {"read": true}}')
    return config


def listening_locators(session: zenoh.Session, timeout_s: float = 5.0) -> list[str]:
    """The locators ``session`` listens on (it needs :func:`reporting_locators`' config)."""
    for reply in session.get(f"@/{session.zid()}/*", timeout=timeout_s):
        if reply.ok is None:
            continue
        try:
            locators = json.loads(reply.ok.payload.to_bytes()).get("locators")
        except (ValueError, AttributeError):
            continue
        if locators:
            return list(locators)
    raise BalanceBotError.of(ErrorCode.INTERNAL, "the Zenoh session reported no listening locator")
