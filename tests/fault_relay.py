"""A TCP relay on loopback that plays a bad Wi-Fi link: latency and jitter, a bandwidth cap,
stalls, resets and a partition that heals.

A client connects to ``relay.endpoint`` instead of the real server (``127.0.0.1:upstream``); the
relay opens one upstream connection per client connection and copies bytes both ways, through
the faults set at the time:

- ``latency_s``/``jitter_s``: each chunk is delivered ``latency_s`` plus a uniform draw in
  ``[-jitter_s, +jitter_s]`` after it was read (a seeded generator), and never before the chunk
  ahead of it (TCP keeps order);
- ``bandwidth_bps``: at most this many bytes per second in each direction of each connection;
- :meth:`stall`: no byte moves in either direction, the connections stay open (a link that is
  up but carries nothing);
- :meth:`reset`: every connection is closed with a TCP reset at both ends;
- :meth:`partition`: a stall that new connections join too: they are accepted but not carried
  on to the server, nor closed, until :meth:`heal` (a SYN into the void, whose retransmission
  gets through once the link is back). A side that closes during the partition is not seen
  closing from the other side until the heal.

Everything is bounded: each direction of a connection holds at most ``buffer_bytes`` read but
not yet delivered (then the relay stops reading, and TCP's flow control pushes back on the
sender, as a full network would), and the recording keeps at most ``record_bytes``.
All the work runs on an asyncio loop in a thread of its own; the methods are thread-safe, and a
fault is in force when its method returns.
"""

from __future__ import annotations

import asyncio
import contextlib
import random
import socket
import struct
import threading
import time
from collections import deque
from dataclasses import dataclass, field

CHUNK = 16384
"""Bytes read at a time."""
PACE_CHUNK = 512
"""Bytes written at a time under a bandwidth cap."""


@dataclass
class Direction:
    """What went one way (``up``: client to server, ``down``: server to client)."""

    bytes: int = 0
    last_at: float | None = None
    """time.time() of the last write in this direction."""
    recorded: bytearray = field(default_factory=bytearray)


@dataclass(eq=False)
class _Pipe:
    """One direction of one connection: chunks read, waiting for their delivery time."""

    queue: deque = field(default_factory=deque)
    """(deliver_at in loop time, bytes or None for end of stream)."""
    held: int = 0
    last_due: float = 0.0
    ready: asyncio.Event = field(default_factory=asyncio.Event)
    room: asyncio.Event = field(default_factory=asyncio.Event)


class FaultRelay:
    """A relay from ``127.0.0.1:<port>`` to ``127.0.0.1:upstream_port``; see the module doc."""

    def __init__(
        self,
        upstream_port: int,
        *,
        scheme: str = "tcp",
        seed: int = 0,
        buffer_bytes: int = 256 * 1024,
        record_bytes: int = 0,
    ) -> None:
        self.upstream_port = upstream_port
        self.scheme = scheme
        self.buffer_bytes = buffer_bytes
        self.record_bytes = record_bytes
        self.latency_s = 0.0
        self.jitter_s = 0.0
        self.bandwidth_bps: float | None = None
        self.stalled = False
        self.partitioned = False
        self.accepted = 0
        self.directions = {"up": Direction(), "down": Direction()}
        self._random = random.Random(seed)
        self._ends: set[asyncio.StreamWriter] = set()
        self._pipes: set[_Pipe] = set()
        self._tasks: set[asyncio.Task] = set()
        self._loop = asyncio.new_event_loop()
        self._changed: asyncio.Event | None = None
        self._thread = threading.Thread(target=self._loop.run_forever, name="relay", daemon=True)
        self._thread.start()
        self._server = self._call(self._start())
        self.port = self._server.sockets[0].getsockname()[1]

    @property
    def endpoint(self) -> str:
        return f"{self.scheme}/127.0.0.1:{self.port}"

    # ----- the faults (any thread) -------------------------------------------------------------

    def set(self, **faults) -> None:
        """Set ``latency_s``, ``jitter_s`` and ``bandwidth_bps`` (None: no cap)."""
        unknown = set(faults) - {"latency_s", "jitter_s", "bandwidth_bps"}
        assert not unknown, f"unknown faults {unknown}"
        self._call(self._apply(faults))

    def clear(self) -> None:
        """No latency, no cap, no stall, no partition."""
        faults = dict(latency_s=0.0, jitter_s=0.0, bandwidth_bps=None)
        self._call(self._apply({**faults, "stalled": False, "partitioned": False}))

    def stall(self, on: bool = True) -> None:
        self._call(self._apply({"stalled": on}))

    def partition(self) -> None:
        self._call(self._apply({"partitioned": True}))

    def heal(self) -> None:
        self._call(self._apply({"partitioned": False, "stalled": False}))

    def reset(self) -> int:
        """Close every connection with a reset at both ends; how many sockets were reset."""
        return self._call(self._reset())

    def held_bytes(self) -> int:
        """Bytes read and not yet delivered, in every direction of every connection."""
        return sum(pipe.held for pipe in list(self._pipes))

    def recorded(self, direction: str) -> bytes:
        return bytes(self.directions[direction].recorded)

    def close(self) -> None:
        self._call(self._stop())
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(10)
        self._loop.close()

    def _call(self, coroutine):
        return asyncio.run_coroutine_threadsafe(coroutine, self._loop).result(30)

    async def _apply(self, faults: dict) -> None:
        for name, value in faults.items():
            setattr(self, name, value)
        self._changed.set()
        self._changed = asyncio.Event()

    # ----- the loop's side ---------------------------------------------------------------------

    async def _start(self) -> asyncio.Server:
        self._changed = asyncio.Event()
        return await asyncio.start_server(self._accept, "127.0.0.1", 0)

    async def _stop(self) -> None:
        self._server.close()
        await self._reset()
        for task in list(self._tasks):
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)

    async def _reset(self) -> int:
        ends = list(self._ends)
        self._ends.clear()
        for end in ends:
            with contextlib.suppress(OSError):
                # SO_LINGER 0: closing sends RST, not FIN.
                end.get_extra_info("socket").setsockopt(
                    socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0)
                )
            end.transport.abort()
        return len(ends)

    def _spawn(self, coroutine) -> None:
        task = asyncio.ensure_future(coroutine)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    async def _accept(self, reader, writer) -> None:
        self.accepted += 1
        self._ends.add(writer)
        while self.partitioned:  # held: neither carried on nor closed
            await self._changed.wait()
        try:
            up_reader, up_writer = await asyncio.open_connection("127.0.0.1", self.upstream_port)
        except OSError:
            writer.close()
            return
        if writer not in self._ends:  # reset while it was being connected
            up_writer.transport.abort()
            return
        self._ends.add(up_writer)
        for src, dst, name in ((reader, up_writer, "up"), (up_reader, writer, "down")):
            pipe = _Pipe()
            pipe.room.set()
            self._pipes.add(pipe)
            self._spawn(self._read(src, pipe))
            self._spawn(self._write(dst, pipe, self.directions[name]))

    async def _read(self, src: asyncio.StreamReader, pipe: _Pipe) -> None:
        while True:
            await pipe.room.wait()
            try:
                data = await src.read(CHUNK)
            except OSError:
                data = b""
            now = self._loop.time()
            delay = self.latency_s + self._random.uniform(-self.jitter_s, self.jitter_s)
            pipe.last_due = max(pipe.last_due, now + max(0.0, delay))
            pipe.queue.append((pipe.last_due, data or None))
            pipe.held += len(data)
            if pipe.held >= self.buffer_bytes:
                pipe.room.clear()
            pipe.ready.set()
            if not data:
                return

    async def _write(self, dst: asyncio.StreamWriter, pipe: _Pipe, seen: Direction) -> None:
        try:
            while True:
                while not pipe.queue:
                    pipe.ready.clear()
                    await pipe.ready.wait()
                due, data = pipe.queue[0]
                await self._until_moving(due)
                if data is None:
                    self._pipes.discard(pipe)
                    self._ends.discard(dst)
                    dst.close()
                    return
                await self._send(dst, data, seen)
                pipe.queue.popleft()
                pipe.held -= len(data)
                if pipe.held < self.buffer_bytes:
                    pipe.room.set()
        except (OSError, ConnectionError):
            self._pipes.discard(pipe)
            self._ends.discard(dst)
            dst.transport.abort()

    async def _until_moving(self, due: float) -> None:
        """Return once ``due`` (loop time) has come and the link is neither stalled nor cut."""
        while True:
            changed = self._changed
            if self.stalled or self.partitioned:
                await changed.wait()
                continue
            wait = due - self._loop.time()
            if wait <= 0:
                return
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(changed.wait(), wait)

    async def _send(self, dst: asyncio.StreamWriter, data: bytes, seen: Direction) -> None:
        step = PACE_CHUNK if self.bandwidth_bps else len(data)
        for i in range(0, len(data), step):
            piece = data[i : i + step]
            await self._until_moving(0.0)
            # Counted before the write: the peer cannot have a byte the counters do not show.
            seen.bytes += len(piece)
            seen.last_at = time.time()
            room = self.record_bytes - len(seen.recorded)
            if room > 0:
                seen.recorded += piece[:room]
            dst.write(piece)
            await dst.drain()
            if self.bandwidth_bps:
                await asyncio.sleep(len(piece) / self.bandwidth_bps)
