"""The teleop node: keys from a terminal in, ``NS/robot/cmd_vel`` out, over a Zenoh session.

The key map and the command logic are :mod:`.teleop_keys` (pure); this module holds the I/O: the
session, its publisher and the subscriber of the robot's telemetry (so the screen shows the gate
to pass next, the count and what the collision monitor does), the raw terminal, the signals that
quit. Every exit sends a zero command (unless ``r`` already handed the robot back to its plan
after one) and restores the terminal.
"""

from __future__ import annotations

import json
import os
import select
import signal
import termios
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import TextIO

import zenoh

from balancebot.controller.node.teleop_keys import (
    HELP_TEXT,
    RESUME_KEY,
    RESUME_S,
    TeleopLimits,
    TeleopState,
    handle_key,
    robot_line,
    status_line,
    twist_message,
)
from balancebot.errors import BalanceBotError, ErrorCode

PUBLISH_RATE_HZ = 10.0
ESCAPE_WAIT_S = 0.05
"""How long a lone Esc waits for the rest of an arrow key's escape sequence, s."""
QUIT_KEYS = frozenset({"\x03", "\x04"})  # Ctrl-C, Ctrl-D; a lone Esc quits too


class _Quit(Exception):
    """Raised by the signal handlers so the ``finally`` blocks run."""


def drive_from_terminal(
    config: zenoh.Config,
    key_expr: str,
    state: TeleopState,
    fd: int,
    screen: TextIO,
    *,
    via: Sequence[str],
    telemetry_key: str | None = None,
    resume_key: str | None = None,
) -> KeyboardTeleop:
    """Publish the terminal's driving commands on ``key_expr`` until a quit key or signal,
    showing what the robot says on ``telemetry_key`` (if given); ``r`` puts on ``resume_key``
    (if given)."""
    session = _open_session(config, via)
    try:
        publisher = _declare_publisher(session, key_expr)
        resume = None if resume_key is None else _declare_publisher(session, resume_key)
        robot = RobotStatus()
        if telemetry_key is not None:
            session.declare_subscriber(telemetry_key, robot.on_telemetry)
        screen.write(f"{HELP_TEXT}\npublishing on {key_expr} via {', '.join(via)}\n")
        teleop = KeyboardTeleop(publisher, state, screen, robot, resume=resume)
        try:
            with _raw_terminal(fd), _quit_on_signals():
                teleop.run(fd)
        finally:
            teleop.stop()
    finally:
        session.close()
    return teleop


def _open_session(config: zenoh.Config, via: Sequence[str]) -> zenoh.Session:
    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            f"cannot open a Zenoh session (connect {', '.join(via)}): {exc}",
            None,
        ) from None


def _declare_publisher(session: zenoh.Session, key_expr: str) -> zenoh.Publisher:
    try:
        return session.declare_publisher(key_expr, encoding=zenoh.Encoding.APPLICATION_JSON)
    except zenoh.ZError as exc:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"bad key expression {key_expr!r}: {exc}", "--namespace"
        ) from None


class RobotStatus:
    """The robot's latest telemetry message, left by Zenoh's thread for the drawing loop."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._latest: dict | None = None

    def on_telemetry(self, sample) -> None:
        try:
            message = json.loads(sample.payload.to_bytes())
        except (ValueError, UnicodeDecodeError):
            return
        if isinstance(message, dict):
            with self._lock:
                self._latest = message

    def line(self) -> str:
        with self._lock:
            return robot_line(self._latest)


class KeyboardTeleop:
    """Keys from a terminal in, ``cmd_vel`` messages out, the status lines on ``screen``."""

    def __init__(
        self,
        publisher,
        state: TeleopState,
        screen: TextIO,
        robot: RobotStatus | None = None,
        *,
        resume=None,
    ) -> None:
        self.publisher = publisher
        self.resume = resume
        """The ``NS/robot/resume`` publisher (None: ``r`` only stops)."""
        self.resuming = False
        """``r`` handed the robot back to its plan: no ``cmd_vel`` until the next key."""
        self.resumes = 0
        self._resume_until = 0.0
        self.state = state
        self.screen = screen
        self.robot = robot if robot is not None else RobotStatus()
        self.limits = TeleopLimits()
        self.sent = 0
        self.heard: bool | None = None
        self._robot_line = ""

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
                changed = changed or new != self.state or self.resuming
                self.state = new
                if key == RESUME_KEY and self.resume is not None:
                    self.publish()  # a zero first: the robot stops, then the take-over ends
                    self.resuming, self._resume_until = True, time.monotonic() + RESUME_S
                elif self.resuming:
                    self.resuming = False  # any other key drives again
            now = time.monotonic()
            if changed or now >= next_publish:
                if not self.resuming:
                    self.publish()
                elif now < self._resume_until:
                    self.resume.put(json.dumps({"version": 1}))
                    self.resumes += 1
                next_publish = now + period
            heard = self.publisher.matching_status
            robot = self.robot.line()
            if changed or heard != self.heard or robot != self._robot_line:
                self.heard = heard
                self._draw()

    def stop(self) -> None:
        """Latch a stop and send it: the last message is always a zero command (after ``r``
        it was one already, and a new one would take the robot over from its plan again)."""
        self.state = TeleopState(self.state.speed, self.state.turn)
        if not self.resuming:
            self.publish()
        self._draw()
        said = "the plan has the robot" if self.resuming else "sent a zero command"
        self.screen.write(f"\n\nstopped: {said}\n")
        self.screen.flush()

    def _draw(self) -> None:
        """The command line, and the robot's line under it; the cursor stays on the first."""
        self._robot_line = self.robot.line()
        self.screen.write(
            f"\r\x1b[2K{status_line(self.state, self.heard, self.resuming)}\n"
            f"\x1b[2K{self._robot_line}\x1b[1A\r"
        )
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
