"""``balancebot teleop``: drive the robot from the keyboard over Zenoh (the report's task 3).

Publishes ``{"version": 1, "linear": m/s, "angular": rad/s}`` on ``NS/robot/cmd_vel`` at 10 Hz,
and at once whenever a key changes the command; the controller's deadman stops the robot half a
second after the messages stop. Esc, Ctrl-C, Ctrl-D, SIGINT, SIGTERM or SIGHUP quit; every
exit sends a zero command and restores the terminal. The key help and the current speeds are
drawn on stderr (the terminal), so stdout carries only the ``--json`` summary.

Zenoh: a peer session with multicast scouting off that connects to ``--connect`` endpoints
(default ``tcp/127.0.0.1:7447``, the controller's or a router's endpoint on this machine).
"""

from __future__ import annotations

import argparse
import json
import os
import select
import signal
import sys
import termios
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TextIO

import zenoh

from balancebot.cli.common import add_json_flag, emit_json
from balancebot.controller.teleop import (
    DEFAULT_SPEED,
    DEFAULT_TURN,
    HELP_TEXT,
    TeleopLimits,
    TeleopState,
    handle_key,
    initial_state,
    status_line,
    twist_message,
)
from balancebot.errors import BalanceBotError, ErrorCode

DEFAULT_CONNECT = "tcp/127.0.0.1:7447"
DEFAULT_NAMESPACE = "balancebot"
PUBLISH_RATE_HZ = 10.0
ESCAPE_WAIT_S = 0.05
"""How long a lone Esc waits for the rest of an arrow key's escape sequence, s."""
QUIT_KEYS = frozenset({"\x03", "\x04"})  # Ctrl-C, Ctrl-D; a lone Esc quits too


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults shown, and the key map in the description kept as drawn."""


def _formatter(prog: str) -> argparse.HelpFormatter:
    return _HelpFormatter(prog, max_help_position=32)


class _Quit(Exception):
    """Raised by the signal handlers so the ``finally`` blocks run."""


def register(sub) -> None:
    limits = TeleopLimits()
    parser = sub.add_parser(
        "teleop",
        help="drive the robot from the keyboard (task 3)",
        description="Keyboard driving with teleop_twist_keyboard's layout.\n\n" + HELP_TEXT,
        formatter_class=_formatter,
    )
    parser.add_argument(
        "--connect",
        action="append",
        metavar="EP",
        # "%(default).0s" prints nothing; it stops argparse from appending "(default: None)".
        help=f"Zenoh endpoint to connect to, repeatable (default: {DEFAULT_CONNECT})%(default).0s",
    )
    parser.add_argument(
        "--listen",
        action="append",
        metavar="EP",
        help="Zenoh endpoint to listen on, repeatable (default: Zenoh's peer default, a random "
        "TCP port on every interface, so other peers can reach this one)%(default).0s",
    )
    parser.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help="a Zenoh json5 config (authentication, access control: see docs/security.md); "
        "--connect/--listen are written over it, its mode is kept%(default).0s",
    )
    parser.add_argument(
        "--namespace", default=DEFAULT_NAMESPACE, metavar="NS", help="key-expression prefix"
    )
    parser.add_argument(
        "--speed",
        type=float,
        default=DEFAULT_SPEED,
        metavar="V",
        help=f"initial linear speed, m/s (at most {limits.max_speed})",
    )
    parser.add_argument(
        "--turn",
        type=float,
        default=DEFAULT_TURN,
        metavar="W",
        help=f"initial angular speed, rad/s (at most {limits.max_turn})",
    )
    add_json_flag(parser)
    parser.set_defaults(func=run)


def zenoh_config(connect: list[str], listen: list[str] | None = None) -> zenoh.Config:
    """A peer configuration that connects to ``connect`` with multicast scouting off.

    ``listen`` replaces Zenoh's default listening endpoints when given.
    """
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps("peer"))
    config.insert_json5("connect/endpoints", json.dumps(connect))
    if listen is not None:
        config.insert_json5("listen/endpoints", json.dumps(listen))
    config.insert_json5("scouting/multicast/enabled", "false")
    return config


def _initial(args) -> TeleopState:
    try:
        return initial_state(args.speed, args.turn)
    except ValueError as exc:
        field = "--speed" if "speed" in str(exc) else "--turn"
        raise BalanceBotError.of(ErrorCode.INVALID_REQUEST, str(exc), field) from None


def _file_config(path: str, connect: list[str] | None, listen: list[str] | None) -> zenoh.Config:
    """The config file's settings, its mode kept, with the command line's endpoints over it
    (a missing or invalid file is an INVALID_REQUEST naming --zenoh-config)."""
    from balancebot.planner_service.zconfig import build_config

    return build_config(mode=None, listen=listen or (), connect=connect or (), config_file=path)


def _open_session(
    connect: list[str], listen: list[str] | None, config: zenoh.Config | None = None
) -> zenoh.Session:
    try:
        return zenoh.open(config if config is not None else zenoh_config(connect, listen))
    except zenoh.ZError as exc:
        endpoints = f"connect {connect}, listen {listen or 'default'}"
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"cannot open a Zenoh session ({endpoints}): {exc}", None
        ) from None


def _declare_publisher(session: zenoh.Session, key_expr: str) -> zenoh.Publisher:
    try:
        return session.declare_publisher(key_expr, encoding=zenoh.Encoding.APPLICATION_JSON)
    except zenoh.ZError as exc:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"bad key expression {key_expr!r}: {exc}", "--namespace"
        ) from None


def run(args) -> int:
    state = _initial(args)
    fd = sys.stdin.fileno()
    if not os.isatty(fd):
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, "teleop reads keys from a terminal; stdin is not one", None
        )
    key_expr = f"{args.namespace}/robot/cmd_vel"
    if args.zenoh_config:
        config = _file_config(args.zenoh_config, args.connect, args.listen)
        connect = args.connect or ["the config file's endpoints"]
    else:
        config, connect = None, args.connect or [DEFAULT_CONNECT]
    session = _open_session(connect, args.listen, config)
    try:
        publisher = _declare_publisher(session, key_expr)
        sys.stderr.write(f"{HELP_TEXT}\npublishing on {key_expr} via {', '.join(connect)}\n")
        teleop = KeyboardTeleop(publisher, state, sys.stderr)
        try:
            with _raw_terminal(fd), _quit_on_signals():
                teleop.run(fd)
        finally:
            teleop.stop()
    finally:
        session.close()
    if args.json:
        emit_json(
            {
                "ok": True,
                "key_expr": key_expr,
                "messages": teleop.sent,
                "speed": teleop.state.speed,
                "turn": teleop.state.turn,
            }
        )
    return 0


class KeyboardTeleop:
    """Keys from a terminal in, ``cmd_vel`` messages out, the status line on ``screen``."""

    def __init__(self, publisher, state: TeleopState, screen: TextIO) -> None:
        self.publisher = publisher
        self.state = state
        self.screen = screen
        self.limits = TeleopLimits()
        self.sent = 0
        self.heard: bool | None = None

    def publish(self) -> None:
        self.publisher.put(json.dumps(twist_message(self.state)))
        self.sent += 1

    def run(self, fd: int) -> None:
        """Read keys from ``fd`` and publish until a quit key."""
        period = 1.0 / PUBLISH_RATE_HZ
        self._draw()
        next_publish = time.monotonic()
        while True:
            keys = _read_keys(fd, max(0.0, next_publish - time.monotonic()))
            changed = False
            for key in keys:
                if key is None:
                    return
                new = handle_key(self.state, key, self.limits)
                changed = changed or new != self.state
                self.state = new
            now = time.monotonic()
            if changed or now >= next_publish:
                self.publish()
                next_publish = now + period
            heard = self.publisher.matching_status
            if changed or heard != self.heard:
                self.heard = heard
                self._draw()

    def stop(self) -> None:
        """Latch a stop and send it: the last message is always a zero command."""
        self.state = TeleopState(self.state.speed, self.state.turn)
        self.publish()
        self._draw()
        self.screen.write("\nstopped: sent a zero command\n")
        self.screen.flush()

    def _draw(self) -> None:
        self.screen.write("\r\x1b[2K" + status_line(self.state, self.heard))
        self.screen.flush()


def _read_keys(fd: int, timeout: float) -> list[str | None]:
    """Keys typed within ``timeout`` seconds; ``None`` stands for a quit request.

    An arrow key's escape sequence counts as one unbound key (a stop); a lone Esc quits.
    """
    ready, _, _ = select.select([fd], [], [], timeout)
    if not ready:
        return []
    data = os.read(fd, 64)
    if not data:
        return [None]  # the terminal went away
    if data == b"\x1b":
        more, _, _ = select.select([fd], [], [], ESCAPE_WAIT_S)
        if not more:
            return [None]
        data += os.read(fd, 64)
    keys: list[str | None] = []
    text = data.decode("utf-8", errors="replace")
    i = 0
    while i < len(text):
        char = text[i]
        if char == "\x1b":
            keys.append("\x1b")  # unbound: stop
            i = _skip_escape_sequence(text, i)
            continue
        keys.append(None if char in QUIT_KEYS else char)
        i += 1
    return keys


def _skip_escape_sequence(text: str, start: int) -> int:
    """Index just past the CSI/SS3 sequence (ESC [ ... final, ESC O x) that begins at start."""
    i = start + 1
    if i < len(text) and text[i] in "[O":
        i += 1
        while i < len(text) and not ("@" <= text[i] <= "~"):
            i += 1
        i += 1
    return min(i, len(text))


@contextmanager
def _raw_terminal(fd: int) -> Iterator[None]:
    """No echo, no line buffering, Ctrl-C as a key; output processing stays on."""
    saved = termios.tcgetattr(fd)
    raw = termios.tcgetattr(fd)
    raw[3] &= ~(termios.ICANON | termios.ECHO | termios.ISIG | termios.IEXTEN)
    raw[6][termios.VMIN] = 1
    raw[6][termios.VTIME] = 0
    termios.tcsetattr(fd, termios.TCSADRAIN, raw)
    try:
        yield
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, saved)


@contextmanager
def _quit_on_signals() -> Iterator[None]:
    def handler(signum, frame):
        raise _Quit(signal.Signals(signum).name)

    previous = {
        sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
    }
    try:
        yield
    except _Quit:
        pass
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
