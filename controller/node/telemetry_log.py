"""Telemetry log: the controller's ``NS/robot/telemetry`` messages in an MCAP file.

Topics and schemas are the live view's (CONTRACT section 7, :mod:`balancebot.viz.topics`), so
one Foxglove layout draws a live run and its log: ``/robot/state`` holds each telemetry object
of CONTRACT section 4 (schema ``balancebot.Telemetry``, a full JSON Schema); ``/tf``
(``foxglove.FrameTransforms``), ``/robot/pose_odom`` (``foxglove.PoseInFrame``) and ``/log``
(``foxglove.Log``, the controller's state and message changes) are derived from it; ``/arena``
and ``/plan`` (``foxglove.SceneUpdate``) come from :meth:`TelemetryLog.write_plan`, and
``/arena`` again when a gate opens. Every channel has ``message_encoding="json"`` and schema
encoding ``"jsonschema"`` (the MCAP registry's well-known names), so the ``mcap`` library, the
``mcap`` CLI and Foxglove all read it with no plug-in. Log and publish times are the
message's ``t`` (robot time) in nanoseconds. Non-finite numbers are written as ``null`` (JSON
has no NaN), and the schema allows that.

Surviving a kill: the mcap Writer keeps the chunk being built in memory. A background thread
calls the documented ``Writer.flush()`` every ``flush_interval_s`` (it closes the chunk in
progress and writes it out) and then ``os.fsync``s the file, so SIGKILL — or a power cut —
loses at most the last ``flush_interval_s`` of messages. Such a file has no summary or footer;
:func:`read_telemetry` reads it record by record and stops at the torn end. :meth:`close`
writes the summary and footer; it is safe to call from a SIGINT/SIGTERM handler (a close that
interrupts a :meth:`write` in the same thread is deferred to the end of that write).
"""

from __future__ import annotations

import json
import math
import os
import struct
import threading
from pathlib import Path
from typing import Any

import zstandard
from mcap.exceptions import InvalidMagic, McapError
from mcap.reader import NonSeekingReader
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import Writer

from balancebot.viz import topics
from balancebot.viz.stream import FoxgloveStream

TELEMETRY_TOPIC = topics.STATE
"""The telemetry objects' channel."""
SCHEMA_NAME = topics.STATE_SCHEMA
DEFAULT_FLUSH_INTERVAL_S = 0.5
"""Seconds between flushes (a new chunk and an fsync); at most this much is lost on a kill."""

_NUMBER = {"type": ["number", "null"], "description": "null when not finite"}
_POSE = {
    "type": "object",
    "properties": {"x": _NUMBER, "y": _NUMBER, "theta": _NUMBER},
    "required": ["x", "y", "theta"],
}
TELEMETRY_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": SCHEMA_NAME,
    "description": "BalanceBot telemetry (CONTRACT section 4); SI units, radians",
    "type": "object",
    "properties": {
        "version": {"type": "integer", "const": 1},
        "t": {"type": "number", "description": "controller time, s"},
        "pose_odom": {**_POSE, "description": "odometry pose: m, m, rad"},
        "pose_true": {
            "anyOf": [_POSE, {"type": "null"}],
            "description": "simulator ground truth: m, m, rad; null on the real robot",
        },
        "pitch": {**_NUMBER, "description": "body pitch, rad (+ leaning forward)"},
        "v": {**_NUMBER, "description": "forward speed, m/s"},
        "omega": {**_NUMBER, "description": "yaw rate, rad/s"},
        "duty_left": {**_NUMBER, "description": "left PWM duty in [-1, 1]"},
        "duty_right": {**_NUMBER, "description": "right PWM duty in [-1, 1]"},
        "state": {"type": "string", "description": "controller state"},
    },
    "required": [
        "version",
        "t",
        "pose_odom",
        "pose_true",
        "pitch",
        "v",
        "omega",
        "duty_left",
        "duty_right",
        "state",
    ],
    "additionalProperties": True,
}

# What a torn tail can raise: a short read (EndOfFile), a record cut inside its fields
# (struct.error), a chunk cut short (zstd error or a CRC mismatch, a ValueError).
_TORN_TAIL_ERRORS = (McapError, struct.error, ValueError, zstandard.ZstdError)


def _finite(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {key: _finite(value) for key, value in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(value) for value in obj]
    return obj


def encode_message(message: dict) -> bytes:
    """The UTF-8 JSON of ``message`` with non-finite numbers as null."""
    try:
        return json.dumps(message, allow_nan=False, separators=(",", ":")).encode()
    except ValueError:
        # A NaN or an infinity somewhere (rare): walk the message only then, since the walk
        # costs the robot's 100 Hz loop as much as the encoding itself.
        return json.dumps(_finite(message), allow_nan=False, separators=(",", ":")).encode()


def _nanoseconds(t: float) -> int:
    if not math.isfinite(t) or t < 0.0:
        raise ValueError(f"message time must be finite and >= 0 s, got {t!r}")
    return round(t * 1e9)


class TelemetryLog:
    """An MCAP writer for telemetry, flushed to disk every ``flush_interval_s`` seconds.

    ``TelemetryLog(path)`` creates (or truncates) ``path``; ``write(message, t)`` appends one
    telemetry dict at time ``t`` (s, ≥ 0) with its transform, pose and log lines;
    ``write_plan(message, t)`` the scenes of an ``NS/robot/plan`` message; ``close()``
    finalises the file. ``namespace`` is recorded in the file's ``balancebot`` metadata. Use it
    as a context manager. Thread-safe.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        namespace: str | None = None,
        flush_interval_s: float = DEFAULT_FLUSH_INTERVAL_S,
    ) -> None:
        if not flush_interval_s > 0.0:
            raise ValueError(f"flush_interval_s must be positive, got {flush_interval_s!r}")
        self.path = Path(path)
        self.flush_interval_s = flush_interval_s
        self._file = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(self._file)
        self._writer.start(profile="", library="balancebot")
        self._channels = _register_channels(self._writer)
        if namespace is not None:
            self._writer.add_metadata("balancebot", {"namespace": namespace})
        self._stream = FoxgloveStream()
        self._lock = threading.RLock()
        self._sequence = 0
        self._count = 0
        self._dirty = True
        self._busy = False
        self._close_pending = False
        self._closed = False
        self._flush_error: OSError | None = None
        self._stop = threading.Event()
        self._flusher = threading.Thread(target=self._flush_loop, name="mcap-flush", daemon=True)
        self._flusher.start()

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def count(self) -> int:
        """Telemetry messages written so far."""
        return self._count

    def write(self, message: dict, t: float) -> None:
        """Append one telemetry ``message`` logged at time ``t`` seconds.

        Raises ValueError after :meth:`close` or for a negative or non-finite ``t``, and the
        OSError of a failed background flush (the log stops flushing after one).
        """
        stamp = _nanoseconds(t)
        with self._lock:
            self._check_open()
            records = self._stream.on_telemetry(message, stamp) or [(TELEMETRY_TOPIC, message)]
            self._add(records, stamp)
            self._count += 1

    def write_plan(self, message: dict, t: float) -> None:
        """Append the ``/arena`` and ``/plan`` scenes of an ``NS/robot/plan`` ``message``
        (``{"version", "plan", "scenario"}``) at time ``t`` seconds; raises like :meth:`write`."""
        stamp = _nanoseconds(t)
        with self._lock:
            self._check_open()
            self._add(self._stream.on_plan(message, stamp), stamp)

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"telemetry log {self.path} is closed")
        if self._flush_error is not None:
            raise self._flush_error

    def _add(self, records: list[tuple[str, dict]], stamp: int) -> None:
        self._busy = True
        try:
            for topic, record in records:
                self._writer.add_message(
                    channel_id=self._channels[topic],
                    log_time=stamp,
                    publish_time=stamp,
                    data=encode_message(record),
                    sequence=self._sequence,
                )
                self._sequence += 1
            self._dirty = True
        finally:
            self._busy = False
            if self._close_pending:
                self._finish()

    def flush(self) -> None:
        """Write the chunk in progress to disk now (the background thread does this too)."""
        with self._lock:
            if self._closed or not self._dirty:
                return
            self._busy = True
            try:
                self._writer.flush()
                self._dirty = False
                fd = self._file.fileno()
            finally:
                self._busy = False
                if self._close_pending:
                    self._finish()
            if self._closed:
                return  # _finish() has synced and closed the file
        # fsync outside the lock: on an SD card it can take tens of ms, and the 100 Hz loop
        # must not wait for it. The data is already in the kernel, so a kill cannot lose it.
        try:
            os.fsync(fd)
        except OSError:
            if not self._closed:
                raise  # a close() in between has synced the file itself

    def close(self) -> None:
        """Finalise the file (summary, footer) and close it; later calls do nothing."""
        with self._lock:
            if self._closed:
                return
            if self._busy:
                # A signal handler interrupted write() or flush() in this thread.
                self._close_pending = True
                return
            self._finish()
        if threading.current_thread() is not self._flusher:
            self._flusher.join()

    def _finish(self) -> None:
        self._closed = True
        self._close_pending = False
        self._stop.set()
        self._writer.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()

    def _flush_loop(self) -> None:
        while not self._stop.wait(self.flush_interval_s):
            try:
                self.flush()
            except OSError as exc:  # disk full, card pulled: the next write() reports it
                self._flush_error = exc
                return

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

    Works on a finalised file and on one cut short by a kill: records are read in sequence
    (no summary needed) and reading stops at the first torn record. ``topic`` selects a
    channel (default: the telemetry objects of ``/robot/state``; None: every channel with
    JSON messages). A file that does not start with the MCAP magic raises
    :class:`mcap.exceptions.InvalidMagic`.
    """
    messages: list[dict] = []
    with open(path, "rb") as stream:
        reader = NonSeekingReader(stream)
        try:
            for _, channel, message in reader.iter_messages(log_time_order=False):
                if channel.message_encoding != MessageEncoding.JSON:
                    continue
                if topic is None or channel.topic == topic:
                    messages.append(json.loads(message.data))
        except InvalidMagic:
            raise  # not an MCAP file at all, rather than one cut short
        except _TORN_TAIL_ERRORS:
            pass
    return messages
