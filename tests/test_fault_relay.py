"""The fault relay of the link-fault tests, against an echo server on loopback: each fault does
what it says (so a link test that passes is not passing through a relay that does nothing).
"""

from __future__ import annotations

import contextlib
import select
import socket
import threading
import time

import pytest
from fault_relay import CHUNK, FaultRelay

WAIT_S = 10.0


@pytest.fixture
def echo():
    """An echo server on a loopback port; yields the port."""
    server = socket.create_server(("127.0.0.1", 0))
    server.settimeout(0.2)
    done = threading.Event()

    def serve(conn: socket.socket) -> None:
        with conn:
            try:
                while data := conn.recv(65536):
                    conn.sendall(data)
            except OSError:
                pass

    def accept() -> None:
        while not done.is_set():
            try:
                conn, _ = server.accept()
            except TimeoutError:
                continue
            threading.Thread(target=serve, args=(conn,), daemon=True).start()

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    yield server.getsockname()[1]
    done.set()
    thread.join(WAIT_S)
    server.close()


@pytest.fixture
def relay(echo):
    link = FaultRelay(echo, seed=3)
    yield link
    link.close()


def connect(relay: FaultRelay) -> socket.socket:
    return socket.create_connection(("127.0.0.1", relay.port), timeout=WAIT_S)


def round_trip(conn: socket.socket, size: int = 100) -> float:
    """Seconds for ``size`` bytes to come back."""
    began = time.monotonic()
    conn.sendall(b"x" * size)
    got = 0
    while got < size:
        got += len(conn.recv(65536))
    return time.monotonic() - began


def test_it_relays_both_ways_and_counts(relay):
    with connect(relay) as conn:
        round_trip(conn, 1000)
    assert relay.directions["up"].bytes == relay.directions["down"].bytes == 1000
    assert relay.accepted == 1


def test_latency_delays_each_direction(relay):
    with connect(relay) as conn:
        fast = round_trip(conn)
        relay.set(latency_s=0.1, jitter_s=0.02)
        slow = [round_trip(conn) for _ in range(5)]
    assert min(slow) >= 2 * (0.1 - 0.02) and fast < 0.1


def test_a_bandwidth_cap_paces_the_bytes(relay):
    relay.set(bandwidth_bps=20000.0)
    with connect(relay) as conn:
        seconds = round_trip(conn, 10000)
    assert seconds >= 0.4  # 10 kB at 20 kB/s each way, pipelined


def test_a_stall_moves_no_byte_until_it_ends(relay):
    with connect(relay) as conn:
        round_trip(conn)
        relay.stall()
        conn.sendall(b"held")
        conn.settimeout(0.5)
        with pytest.raises(TimeoutError):
            conn.recv(10)
        relay.stall(False)
        conn.settimeout(WAIT_S)
        assert conn.recv(10) == b"held"


def test_a_reset_breaks_every_connection(relay):
    with connect(relay) as conn:
        round_trip(conn)
        assert relay.reset() == 2  # the client's end and the server's
        with pytest.raises(ConnectionResetError):
            conn.sendall(b"x")
            conn.recv(10)
    with connect(relay) as again:  # the relay itself goes on
        round_trip(again)


def test_a_partition_holds_new_connections_until_it_heals(relay):
    with connect(relay) as old:
        round_trip(old)
        relay.partition()
        new = connect(relay)
        new.sendall(b"hello")
        old.sendall(b"again")
        for conn in (new, old):
            conn.settimeout(0.5)
            with pytest.raises(TimeoutError):
                conn.recv(10)
        assert relay.directions["up"].bytes == 100
        relay.heal()
        for conn, expected in ((new, b"hello"), (old, b"again")):
            conn.settimeout(WAIT_S)
            assert conn.recv(10) == expected
        new.close()


def test_what_waits_in_the_relay_is_bounded(echo):
    bound = 64 * 1024
    relay = FaultRelay(echo, buffer_bytes=bound)
    try:
        with connect(relay) as conn:
            relay.stall()
            conn.setblocking(False)
            sent = 0
            # Send until nothing more is taken for half a second: the kernel's buffers and the
            # relay's are all full.
            while select.select([], [conn], [], 0.5)[1]:
                with contextlib.suppress(BlockingIOError):
                    sent += conn.send(b"x" * 65536)
            assert sent > bound
            assert bound <= relay.held_bytes() <= bound + CHUNK
    finally:
        relay.close()
