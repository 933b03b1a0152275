"""Keyboard teleop: the key map (pure) and ``balancebot teleop`` in a pseudo-terminal over Zenoh."""

from __future__ import annotations

import json
import os
import queue
import signal
import socket
import subprocess
import sys
import termios
import threading
from collections.abc import Iterator

import pytest
import zenoh
from hypothesis import given
from hypothesis import strategies as st

from balancebot.controller.node.teleop_keys import (
    DEFAULT_SPEED,
    DEFAULT_TURN,
    MOVE_BINDINGS,
    SPEED_BINDINGS,
    TeleopLimits,
    TeleopState,
    handle_key,
    initial_state,
    robot_line,
    status_line,
    twist_message,
)
from balancebot.transport import zconfig

# --- the pure mapping ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("key", "linear", "angular"),
    [
        ("i", 1, 0),
        ("o", 1, -1),
        ("u", 1, 1),
        ("j", 0, 1),
        ("l", 0, -1),
        (",", -1, 0),
        (".", -1, 1),
        ("m", -1, -1),
    ],
)
def test_move_keys_follow_teleop_twist_keyboard(key: str, linear: int, angular: int) -> None:
    state = handle_key(TeleopState(), key)
    assert (state.linear, state.angular) == (linear * DEFAULT_SPEED, angular * DEFAULT_TURN)
    assert twist_message(state) == {
        "version": 1,
        "linear": linear * DEFAULT_SPEED,
        "angular": angular * DEFAULT_TURN,
    }


@pytest.mark.parametrize("key", ["k", " ", "a", "7", "\x1b"])
def test_stop_keys_zero_the_command_and_keep_the_speeds(key: str) -> None:
    moving = handle_key(handle_key(TeleopState(), "w"), "u")
    stopped = handle_key(moving, key)
    assert (stopped.linear, stopped.angular) == (0.0, 0.0)
    assert (stopped.speed, stopped.turn) == (moving.speed, moving.turn)


@pytest.mark.parametrize(
    ("key", "speed_factor", "turn_factor"),
    [
        ("q", 1.1, 1.1),
        ("z", 0.9, 0.9),
        ("w", 1.1, 1.0),
        ("x", 0.9, 1.0),
        ("e", 1.0, 1.1),
        ("c", 1.0, 0.9),
    ],
)
def test_speed_keys_scale_and_keep_the_direction(
    key: str, speed_factor: float, turn_factor: float
) -> None:
    moving = handle_key(TeleopState(), "u")
    scaled = handle_key(moving, key)
    assert scaled.speed == pytest.approx(DEFAULT_SPEED * speed_factor)
    assert scaled.turn == pytest.approx(DEFAULT_TURN * turn_factor)
    assert scaled.linear == pytest.approx(scaled.speed)  # still latched forward-left
    assert scaled.angular == pytest.approx(scaled.turn)


@given(st.lists(st.sampled_from(sorted(MOVE_BINDINGS) + sorted(SPEED_BINDINGS) + ["k"])))
def test_speeds_never_exceed_the_limits(keys: list[str]) -> None:
    limits = TeleopLimits(max_speed=0.8, max_turn=2.0)
    state = initial_state(0.5, 1.0, limits)
    for key in keys:
        state = handle_key(state, key, limits)
        assert 0.0 < state.speed <= limits.max_speed
        assert 0.0 < state.turn <= limits.max_turn
        assert abs(state.linear) <= limits.max_speed
        assert abs(state.angular) <= limits.max_turn


def test_latched_until_the_next_move_key() -> None:
    state = handle_key(TeleopState(), "i")
    for key in "qqwe":
        state = handle_key(state, key)
    assert state.linear > DEFAULT_SPEED and state.angular == 0.0
    state = handle_key(state, "j")
    assert state.linear == 0.0 and state.angular > DEFAULT_TURN


@pytest.mark.parametrize(("speed", "turn"), [(0.0, 1.0), (1.5, 1.0), (0.5, -1.0), (0.5, 3.5)])
def test_initial_speeds_outside_the_limits_are_rejected(speed: float, turn: float) -> None:
    with pytest.raises(ValueError):
        initial_state(speed, turn)


def test_status_line_shows_speeds_and_command() -> None:
    line = status_line(handle_key(TeleopState(speed=0.55, turn=1.2), "o"))
    assert "speed 0.55 m/s" in line and "turn 1.20 rad/s" in line
    assert "linear +0.55" in line and "angular -1.20" in line
    assert status_line(TeleopState(), heard=False).endswith("no robot listening")
    assert status_line(TeleopState(), heard=True).endswith("|  robot listening")


def test_robot_line_shows_the_next_gate_the_count_and_the_guard() -> None:
    assert robot_line(None) == "robot: no telemetry yet"
    message = {
        "state": "manual",
        "next_gate": "g2",
        "gates_passed": 1,
        "laps": 0,
        "laps_requested": 1,
        "guard": {"state": "stop", "obstacle": "g2 left post", "mode": "on"},
        "wrong_way": 1,
        "contact": False,
    }
    line = robot_line(message)
    assert "robot: manual" in line and "next gate g2" in line and "gates 1, laps 0/1" in line
    assert "guard stop: g2 left post" in line and "wrong way x1" in line
    assert "CONTACT" not in line
    assert "CONTACT" in robot_line({**message, "contact": True})
    assert "guard" not in robot_line({**message, "guard": {"mode": "off", "state": "clear"}})


# --- the CLI in a pseudo-terminal ---------------------------------------------------------

TIMEOUT_S = 20.0


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture
def listener() -> Iterator[tuple[str, queue.Queue]]:
    """A Zenoh peer listening on a free loopback port, collecting ``cmd_vel`` payloads."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    config = zconfig.peer_config([], listen=[endpoint])
    received: queue.Queue = queue.Queue()
    with zenoh.open(config) as session:
        session.declare_subscriber(
            "testns/robot/cmd_vel",
            lambda sample: received.put(
                (str(sample.encoding), json.loads(sample.payload.to_bytes()))
            ),
        )
        yield endpoint, received


class Terminal:
    """``balancebot teleop`` with its stdin, stdout and stderr on a pseudo-terminal."""

    def __init__(self, *args: str) -> None:
        self.master, self.slave = os.openpty()
        self.saved = termios.tcgetattr(self.slave)
        loopback = ("--listen", "tcp/127.0.0.1:0")
        command = [sys.executable, "-m", "balancebot.cli.main", "teleop", *loopback, *args]
        self.process = subprocess.Popen(
            command, stdin=self.slave, stdout=self.slave, stderr=self.slave, start_new_session=True
        )
        self.output = bytearray()
        self.reader = threading.Thread(target=self._drain, daemon=True)
        self.reader.start()

    def _drain(self) -> None:
        while True:
            try:
                chunk = os.read(self.master, 4096)
            except OSError:
                return
            if not chunk:
                return
            self.output.extend(chunk)

    def type(self, keys: bytes) -> None:
        os.write(self.master, keys)

    def finish(self) -> int:
        code = self.process.wait(timeout=TIMEOUT_S)
        self.restored = termios.tcgetattr(self.slave) == self.saved
        os.close(self.slave)
        self.reader.join(timeout=TIMEOUT_S)
        os.close(self.master)
        return code

    def kill(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()


def next_command(received: queue.Queue) -> dict:
    encoding, message = received.get(timeout=TIMEOUT_S)
    assert encoding == "application/json"
    return message


def wait_for(received: queue.Queue, linear: float, angular: float) -> dict:
    """Messages until one carries this command (the 10 Hz repeats of the old one come first)."""
    while True:
        message = next_command(received)
        if message["linear"] == pytest.approx(linear) and message["angular"] == pytest.approx(
            angular
        ):
            return message


def quit_and_check_last_is_zero(received: queue.Queue, terminal: Terminal) -> None:
    """After a quit: a zero command arrives, the process exits 0, and nothing follows the zero.

    Every key before the quit moved the robot, so the first zero after it is the stop message;
    Zenoh keeps one publisher's order, so anything published before it has arrived already.
    """
    wait_for(received, 0.0, 0.0)
    code = terminal.finish()
    assert code == 0, bytes(terminal.output).decode(errors="replace")
    assert received.empty()


def test_cli_publishes_keys_and_zero_on_quit(listener) -> None:
    endpoint, received = listener
    terminal = Terminal("--connect", endpoint, "--namespace", "testns", "--speed", "0.4")
    try:
        first = next_command(received)  # readiness: the stopped command at 10 Hz
        assert first == {"version": 1, "linear": 0.0, "angular": 0.0}
        terminal.type(b"i")
        wait_for(received, 0.4, 0.0)
        terminal.type(b"q")
        wait_for(received, 0.44, 0.0)
        terminal.type(b"u")
        wait_for(received, 0.44, 1.1)
        terminal.type(b"\x03")  # Ctrl-C arrives as a key in the raw terminal
        quit_and_check_last_is_zero(received, terminal)
    finally:
        terminal.kill()
    assert terminal.restored
    screen = bytes(terminal.output).decode(errors="replace")
    assert "u    i    o" in screen
    assert "speed 0.44 m/s  turn 1.10 rad/s" in screen
    assert "|  robot listening" in screen


def test_cli_shows_the_next_gate_from_the_robots_telemetry(listener) -> None:
    endpoint, received = listener
    terminal = Terminal("--connect", endpoint, "--namespace", "testns")
    telemetry = {"version": 1, "state": "manual", "next_gate": "g3", "gates_passed": 2}
    try:
        next_command(received)  # connected
        with zenoh.open(zconfig.peer_config([endpoint], [])) as session:
            for _ in range(100):  # until the teleop's subscriber has heard one
                session.put("testns/robot/telemetry", json.dumps(telemetry))
                if b"next gate g3" in terminal.output:
                    break
                threading.Event().wait(0.1)
        terminal.type(b"\x03")
        assert terminal.finish() == 0
    finally:
        terminal.kill()
    screen = bytes(terminal.output).decode(errors="replace")
    assert "robot: manual  |  next gate g3  |  gates 2" in screen


def test_cli_arrow_key_stops_and_esc_quits(listener) -> None:
    endpoint, received = listener
    terminal = Terminal("--connect", endpoint, "--namespace", "testns")
    try:
        next_command(received)
        terminal.type(b"o")
        wait_for(received, 0.5, -1.0)
        terminal.type(b"\x1b[A")  # up arrow: an unbound key, so a stop, not a quit
        wait_for(received, 0.0, 0.0)
        terminal.type(b"i")
        wait_for(received, 0.5, 0.0)
        terminal.type(b"\x1b")
        quit_and_check_last_is_zero(received, terminal)
    finally:
        terminal.kill()
    assert terminal.restored


def test_cli_sigterm_sends_zero_and_restores_the_terminal(listener) -> None:
    endpoint, received = listener
    terminal = Terminal("--connect", endpoint, "--namespace", "testns")
    try:
        next_command(received)
        terminal.type(b"i")
        wait_for(received, 0.5, 0.0)
        terminal.process.send_signal(signal.SIGTERM)
        quit_and_check_last_is_zero(received, terminal)
    finally:
        terminal.kill()
    assert terminal.restored


def test_cli_bad_endpoint_is_a_user_error() -> None:
    terminal = Terminal("--connect", "not-an-endpoint")
    try:
        code = terminal.finish()
    finally:
        terminal.kill()
    screen = bytes(terminal.output).decode(errors="replace")
    assert code == 2
    # Caught while the configuration is built, before any session: the option is named.
    assert "--connect: bad Zenoh endpoint in not-an-endpoint" in screen
    assert "Traceback" not in screen
    assert terminal.restored


def test_cli_r_stops_then_hands_the_robot_back_to_its_plan(listener) -> None:
    """``r``: one zero command, then silence on cmd_vel (the take-over ends) and the resume on
    NS/robot/resume (issue 23: a released robot holds until told); the next key drives."""
    endpoint, received = listener
    resumes: queue.Queue = queue.Queue()
    with zenoh.open(zconfig.peer_config([endpoint], [])) as session:
        session.declare_subscriber("testns/robot/resume", lambda s: resumes.put(s.payload))
        terminal = Terminal("--connect", endpoint, "--namespace", "testns")
        try:
            next_command(received)
            terminal.type(b"i")
            wait_for(received, 0.5, 0.0)
            terminal.type(b"r")
            wait_for(received, 0.0, 0.0)
            for _ in range(3):  # 0.3 s of resumes at 10 Hz: no cmd_vel repeat in between
                assert json.loads(resumes.get(timeout=TIMEOUT_S).to_bytes()) == {"version": 1}
            terminal.type(b"i")
            assert next_command(received) == {"version": 1, "linear": 0.5, "angular": 0.0}
            terminal.type(b"\x03")
            quit_and_check_last_is_zero(received, terminal)
        finally:
            terminal.kill()
    screen = bytes(terminal.output).decode(errors="replace")
    assert "plan resumed: sending nothing" in screen and "r : stop and resume" in screen
