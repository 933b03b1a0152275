"""Telemetry log: the controller's ``NS/robot/telemetry`` messages in an MCAP file.

Topics and schemas are the live view's (docs/interface.md, "Live view",
:mod:`balancebot.interface.topics`), so
one Foxglove layout draws a live run and its log: ``/robot/state`` holds each telemetry object
of docs/interface.md, "Zenoh" (schema ``balancebot.Telemetry``, a full JSON Schema); ``/tf``
(``foxglove.FrameTransforms``), ``/robot/pose_odom`` (``foxglove.PoseInFrame``) and ``/log``
(``foxglove.Log``, the controller's state and message changes) are derived from it; ``/arena``
and ``/plan`` (``foxglove.SceneUpdate``) come from :meth:`TelemetryLog.write_plan`, and
``/arena`` again when a gate opens. Every channel has ``message_encoding="json"`` and schema
encoding ``"jsonschema"`` (the MCAP registry's well-known names), so the ``mcap`` library, the
``mcap`` CLI and Foxglove all read it with no plug-in. Log and publish times are the
message's ``t`` (robot time) in nanoseconds. Non-finite numbers are written as ``null`` (JSON
has no NaN), and the schema allows that.

Surviving a kill: :meth:`TelemetryLog.write` only queues the encoded records; a background
thread moves the queue into the mcap Writer every ``flush_interval_s``, calls the documented
``Writer.flush()`` (it closes the chunk in progress and writes it out) and ``os.fsync``s the
file, so SIGKILL (or a power cut) loses at most the last ``flush_interval_s`` of messages, and
the control loop that writes never waits for compression or the disk. Such a file has no
summary or footer: :func:`read_telemetry` reads it record by record and stops at the torn end,
but reports damage inside the file (:class:`DamagedLog`). :meth:`close` writes the summary and
footer; it is safe to call from a SIGINT/SIGTERM handler (a close that interrupts a
:meth:`flush` in the same thread is deferred to the end of that flush).

Logging never stops what it records: a failed flush or close (disk full, card pulled) is told
once to ``on_error``, logging stops (later messages are dropped) and nothing is raised.
"""

from __future__ import annotations

import contextlib
import errno
import io
import json
import math
import os
import struct
import threading
from collections.abc import Callable
from pathlib import Path

import zstandard
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import Writer

from balancebot.controller.node.mcap_framing import intact_prefix
from balancebot.interface import topics
from balancebot.interface.telemetry import (
    SCHEMA_NAME,
    TELEMETRY_SCHEMA,
    TELEMETRY_TOPIC,
    encode_message,
)
from balancebot.viz.stream import FoxgloveStream

DEFAULT_FLUSH_INTERVAL_S = 0.5
"""Seconds between flushes (a new chunk and an fsync); at most this much is lost on a kill."""

MAX_QUEUED = 25 * 60
"""Messages waiting for the flusher (a minute of telemetry) before the log counts as failed."""

# What a complete record with damaged contents raises: a CRC mismatch (a ValueError), a zstd
# error, a body that does not parse (struct.error, EndOfFile).
_DAMAGE_ERRORS = (McapError, struct.error, ValueError, zstandard.ZstdError)


class DamagedLog(McapError):
    """A telemetry log damaged inside (not merely cut short at the end)."""


def _nanoseconds(t: float) -> int:
    if not math.isfinite(t) or t < 0.0:
        raise ValueError(f"message time must be finite and >= 0 s, got {t!r}")
    return round(t * 1e9)


class TelemetryLog:
    """An MCAP writer for telemetry, flushed to disk every ``flush_interval_s`` seconds.

    ``TelemetryLog(path)`` creates (or truncates) ``path``; ``write(message, t)`` appends one
    telemetry dict at time ``t`` (s, >= 0) with its transform, pose and log lines;
    ``write_plan(message, t)`` the scenes of an ``NS/robot/plan`` message; ``close()``
    finalises the file. ``namespace`` is recorded in the file's ``balancebot`` metadata. Use it
    as a context manager. Thread-safe. ``on_error(exc)`` is called once, from whichever thread
    met it, when the log fails (an OSError); ``error`` holds that error.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        namespace: str | None = None,
        flush_interval_s: float = DEFAULT_FLUSH_INTERVAL_S,
        on_error: Callable[[OSError], None] | None = None,
    ) -> None:
        if not flush_interval_s > 0.0:
            raise ValueError(f"flush_interval_s must be positive, got {flush_interval_s!r}")
        self.path = Path(path)
        self.flush_interval_s = flush_interval_s
        self.error: OSError | None = None
        self._on_error = on_error
        self._file = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(self._file)
        self._writer.start(profile="", library="balancebot")
        self._channels = _register_channels(self._writer)
        if namespace is not None:
            self._writer.add_metadata("balancebot", {"namespace": namespace})
        self._stream = FoxgloveStream()
        # _lock guards the queue and the flags, and is never held over I/O; _io guards the
        # Writer and the file (the flusher, flush() and close()). Both re-entrant: a signal
        # handler may close() in the middle of write() or flush() in the same thread.
        self._lock = threading.RLock()
        self._io = threading.RLock()
        self._in_io = threading.local()
        self._queue: list[tuple[int, list[tuple[int, int, bytes]], int]] = []
        """(log time ns, [(channel, sequence, data)], telemetry messages among them)."""
        self._sequence = 0
        self._count = 0
        self._durable = 0
        self._close_pending = False
        self._closed = False
        self._stop = threading.Event()
        self._flusher = threading.Thread(target=self._flush_loop, name="mcap-flush", daemon=True)
        self._flusher.start()

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def count(self) -> int:
        """Telemetry messages accepted so far."""
        return self._count

    @property
    def durable(self) -> int:
        """Telemetry messages written out and fsynced: a kill now cannot lose them."""
        return self._durable

    def write(self, message: dict, t: float) -> None:
        """Queue one telemetry ``message`` logged at time ``t`` seconds, with the records
        derived from it (never waits on disk).

        Raises ValueError after :meth:`close` or for a negative or non-finite ``t``. Once the
        log has failed (``error``), messages are dropped.
        """
        stamp = _nanoseconds(t)
        with self._lock:
            if self._accepting():
                records = self._stream.on_telemetry(message, stamp) or [(TELEMETRY_TOPIC, message)]
                self._queue_records(stamp, records, telemetry=1)
                self._count += 1

    def write_plan(self, message: dict, t: float) -> None:
        """Queue the ``/arena`` and ``/plan`` scenes of an ``NS/robot/plan`` ``message``
        (``{"version", "plan", "scenario"}``) at time ``t`` seconds; raises like :meth:`write`."""
        stamp = _nanoseconds(t)
        with self._lock:
            if self._accepting():
                self._queue_records(stamp, self._stream.on_plan(message, stamp), telemetry=0)

    def _accepting(self) -> bool:
        """Whether a write is taken (``_lock`` held): ValueError once closed, False once the
        log has failed or its queue is full (which fails it)."""
        if self._closed:
            raise ValueError(f"telemetry log {self.path} is closed")
        if self.error is None and len(self._queue) >= MAX_QUEUED:
            self._fail(OSError(errno.ENOBUFS, "the disk does not keep up with the log"))
        return self.error is None

    def _queue_records(self, stamp: int, records: list[tuple[str, dict]], telemetry: int) -> None:
        encoded = []
        for topic, record in records:
            encoded.append((self._channels[topic], self._sequence, encode_message(record)))
            self._sequence += 1
        self._queue.append((stamp, encoded, telemetry))

    def flush(self) -> None:
        """Write the queued messages to disk now (the background thread does this too)."""
        self._in_io.active = True  # before acquiring: a handler's close() then waits for us
        try:
            with self._io:
                if not self._file.closed:
                    self._write_out(finish=False)
        finally:
            self._in_io.active = False
        if self._close_pending:
            self._close_pending = False
            with self._io:
                self._write_out(finish=True)

    def close(self) -> None:
        """Finalise the file (summary, footer) and close it; later calls do nothing."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._stop.set()
        if getattr(self._in_io, "active", False):
            self._close_pending = True  # a signal handler interrupted flush() in this thread
            return
        if threading.current_thread() is not self._flusher:
            self._flusher.join()
        with self._io:
            self._write_out(finish=True)

    def _write_out(self, *, finish: bool) -> None:
        """Move the queue into the Writer, then flush and fsync, or finish and close (``_io``
        held). An OSError fails the log instead of propagating."""
        with self._lock:
            batch, self._queue = self._queue, []
        try:
            if self.error is None and not self._file.closed:
                for stamp, records, _ in batch:
                    for channel, sequence, data in records:
                        self._writer.add_message(
                            channel_id=channel,
                            log_time=stamp,
                            publish_time=stamp,
                            data=data,
                            sequence=sequence,
                        )
                if finish:
                    self._writer.finish()
                elif batch:
                    self._writer.flush()
                self._file.flush()
                os.fsync(self._file.fileno())
                self._durable += sum(telemetry for _, _, telemetry in batch)
        except OSError as exc:
            self._fail(exc)
        finally:
            if finish:
                with contextlib.suppress(OSError):
                    self._file.close()

    def _fail(self, exc: OSError) -> None:
        with self._lock:
            if self.error is not None:
                return
            self.error = exc
            self._queue.clear()
        if self._on_error is not None:
            self._on_error(exc)

    def _flush_loop(self) -> None:
        while not self._stop.wait(self.flush_interval_s) and self.error is None:
            self.flush()

    def __enter__(self) -> TelemetryLog:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


def _register_channels(writer: Writer) -> dict[str, int]:
    """One JSON channel per live-view topic; topic -> channel id."""
    schema_ids: dict[str, int] = {}
    for name in dict.fromkeys(topics.SCHEMAS.values()):
        full = name == SCHEMA_NAME
        data = json.dumps(TELEMETRY_SCHEMA).encode() if full else topics.schema_bytes(name)
        schema_ids[name] = writer.register_schema(
            name=name, encoding=SchemaEncoding.JSONSchema, data=data
        )
    return {
        topic: writer.register_channel(
            topic=topic, message_encoding=MessageEncoding.JSON, schema_id=schema_ids[name]
        )
        for topic, name in topics.SCHEMAS.items()
    }


def read_telemetry(path: str | os.PathLike, topic: str | None = TELEMETRY_TOPIC) -> list[dict]:
    """Every telemetry message in the MCAP file at ``path``, in file order.

    Works on a finalised file and on one cut short by a kill: records are read in sequence (no
    summary needed) up to the last complete one (:mod:`.mcap_framing`); a torn record at the
    end is skipped. Damage inside the file (a complete record that fails its CRC or does not
    decompress or parse) raises :class:`DamagedLog`. ``topic`` selects a channel (default: the
    telemetry objects of ``/robot/state``; None: every channel with JSON messages). A file that
    does not start with the MCAP magic raises :class:`mcap.exceptions.InvalidMagic`.
    """
    messages: list[dict] = []
    with open(path, "rb") as stream:
        data, _torn = intact_prefix(stream)
    reader = NonSeekingReader(io.BytesIO(data), validate_crcs=True)
    try:
        for _, channel, message in reader.iter_messages(log_time_order=False):
            if channel.message_encoding != MessageEncoding.JSON:
                continue
            if topic is None or channel.topic == topic:
                messages.append(json.loads(message.data))
    except _DAMAGE_ERRORS as exc:
        raise DamagedLog(
            f"{path} is damaged after {len(messages)} messages: {type(exc).__name__}: {exc}"
        ) from None
    return messages
