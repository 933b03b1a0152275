"""The MCAP telemetry log: readable after a normal close, after SIGTERM and after SIGKILL."""

from __future__ import annotations

import errno
import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.exceptions import InvalidMagic, McapError
from mcap.reader import make_reader

from balancebot.controller.node import telemetry_log
from balancebot.controller.node.telemetry_log import DamagedLog, TelemetryLog, read_telemetry
from balancebot.interface.telemetry import (
    SCHEMA_NAME,
    TELEMETRY_SCHEMA,
    TELEMETRY_TOPIC,
    encode_message,
)


def telemetry(i: int) -> dict:
    """A docs/interface.md, "Zenoh" telemetry message that differs with ``i``."""
    return {
        "version": 1,
        "t": i * 0.01,
        "pose_odom": {"x": 0.001 * i, "y": -0.002 * i, "theta": 0.01 * i},
        "pose_true": None if i % 2 else {"x": 0.001 * i, "y": 0.0, "theta": 0.0},
        "pitch": 0.001 * (i % 7),
        "v": 0.1,
        "omega": -0.2,
        "duty_left": 0.3,
        "duty_right": -0.3,
        "state": "armed",
    }


def write_log(path: Path, n: int, flush_every: int = 0) -> list[dict]:
    messages = [telemetry(i) for i in range(n)]
    with TelemetryLog(path) as log:
        for i, message in enumerate(messages):
            log.write(message, message["t"])
            if flush_every and (i + 1) % flush_every == 0:
                log.flush()
    return messages


def test_closed_log_has_every_message_in_order(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    messages = write_log(path, 250, flush_every=40)
    assert read_telemetry(path) == messages
    with path.open("rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None  # footer and summary written by close()
        state = next(c.id for c in summary.channels.values() if c.topic == TELEMETRY_TOPIC)
        assert summary.statistics.channel_message_counts[state] == 250
        assert summary.statistics.chunk_count >= 250 // 40
        stamps = [m.log_time for _, _, m in reader.iter_messages(topics=[TELEMETRY_TOPIC])]
    assert stamps == [round(m["t"] * 1e9) for m in messages]


def test_schema_and_encoding_fields(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    write_log(path, 3)
    with path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    (channel,) = (c for c in summary.channels.values() if c.topic == TELEMETRY_TOPIC)
    schema = summary.schemas[channel.schema_id]
    assert channel.topic == TELEMETRY_TOPIC
    assert channel.message_encoding == "json"
    assert schema.encoding == "jsonschema"
    assert schema.name == SCHEMA_NAME
    stored = json.loads(schema.data)
    assert stored == TELEMETRY_SCHEMA
    assert set(stored["required"]) == set(telemetry(0))


def test_the_namespace_is_metadata_and_topic_filters(tmp_path: Path) -> None:
    path = tmp_path / "ns.mcap"
    with TelemetryLog(path, namespace="lab") as log:
        log.write(telemetry(0), 0.0)
    assert read_telemetry(path) == [telemetry(0)]
    assert read_telemetry(path, topic="/tf")[0]["transforms"][0]["child_frame_id"] == "base_link"
    assert read_telemetry(path, topic="balancebot/robot/telemetry") == []
    with path.open("rb") as stream:
        (record,) = make_reader(stream).iter_metadata()
    assert (record.name, record.metadata) == ("balancebot", {"namespace": "lab"})


def test_non_finite_numbers_become_null(tmp_path: Path) -> None:
    message = telemetry(0) | {"pitch": math.nan, "v": math.inf}
    assert json.loads(encode_message(message))["pitch"] is None
    path = tmp_path / "nan.mcap"
    with TelemetryLog(path) as log:
        log.write(message, 0.0)
    (read,) = read_telemetry(path)
    assert read["pitch"] is None and read["v"] is None and read["omega"] == -0.2


def test_write_after_close_and_bad_time_raise(tmp_path: Path) -> None:
    log = TelemetryLog(tmp_path / "x.mcap")
    with pytest.raises(ValueError, match="time"):
        log.write(telemetry(0), -1.0)
    log.close()
    log.close()  # idempotent
    assert log.closed
    with pytest.raises(ValueError, match="closed"):
        log.write(telemetry(0), 0.0)


def test_not_an_mcap_file_raises(tmp_path: Path) -> None:
    path = tmp_path / "plain.mcap"
    path.write_bytes(b"this is not an mcap file at all")
    with pytest.raises(InvalidMagic):
        read_telemetry(path)


@pytest.fixture(scope="module")
def flushed_log_bytes(tmp_path_factory: pytest.TempPathFactory):
    """A closed log's bytes, its messages, and (file size, messages in it) after each flush."""
    path = tmp_path_factory.mktemp("torn") / "full.mcap"
    messages = [telemetry(i) for i in range(120)]
    flushed = []
    with TelemetryLog(path) as log:
        for i, message in enumerate(messages):
            log.write(message, message["t"])
            if (i + 1) % 10 == 0:
                log.flush()
                flushed.append((path.stat().st_size, i + 1))
    return path.read_bytes(), messages, flushed


@settings(max_examples=60, deadline=None)
@given(fraction=st.floats(min_value=0.0, max_value=1.0))
def test_any_truncation_reads_every_message_flushed_before_the_cut(
    flushed_log_bytes, fraction: float, tmp_path_factory
) -> None:
    data, messages, flushed = flushed_log_bytes
    cut = int(fraction * len(data))
    path = tmp_path_factory.mktemp("cut") / "cut.mcap"
    path.write_bytes(data[:cut])
    read = read_telemetry(path)
    on_disk = max((count for size, count in flushed if size <= cut), default=0)
    assert len(read) >= on_disk
    assert read == messages[: len(read)]
    if cut == len(data):
        assert len(read) == len(messages)


def test_damage_inside_the_file_is_reported_not_taken_for_a_torn_tail(
    flushed_log_bytes, tmp_path
) -> None:
    data, _, flushed = flushed_log_bytes
    # A byte inside the second chunk's compressed records: the chunk is complete (more
    # chunks follow), so its CRC or decompression fails where a torn tail would not.
    damaged = bytearray(data)
    damaged[(flushed[0][0] + flushed[1][0]) // 2] ^= 0xFF
    path = tmp_path / "damaged.mcap"
    path.write_bytes(bytes(damaged))
    with pytest.raises(DamagedLog, match="damaged after 10 messages"):
        read_telemetry(path)
    # The same damage in a file cut short still is damage, not a tail.
    path.write_bytes(bytes(damaged[: flushed[5][0] + 5]))
    with pytest.raises(DamagedLog):
        read_telemetry(path)


CHILD = textwrap.dedent(
    """
    import signal, sys, time
    from balancebot.controller.node.telemetry_log import TelemetryLog

    log = TelemetryLog(sys.argv[1], flush_interval_s=0.5)

    def on_term(signum, frame):
        log.close()
        sys.exit(0)

    signal.signal(signal.SIGTERM, on_term)
    start = time.monotonic()
    marked = False
    i = 0
    while True:
        t = time.monotonic() - start
        log.write({"version": 1, "t": t, "i": i}, t)
        i += 1
        if t >= 1.5 and log.durable > 0 and not marked:
            # t of the message just written; messages already on disk (a kill keeps them)
            print("MARK", repr(t), log.durable, flush=True)
            marked = True
        time.sleep(0.005)
    """
)


def run_child_until_mark(path: Path) -> tuple[subprocess.Popen, float, int]:
    """Start the writer; return it, its time at the marker (after >= 1.5 s of writing) and the
    messages it had on disk then."""
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE, text=True
    )
    line = child.stdout.readline()
    assert line.startswith("MARK"), f"child ended early: {line!r}"
    _, t, durable = line.split()
    return child, float(t), int(durable)


def assert_contiguous(messages: list[dict]) -> None:
    assert [m["i"] for m in messages] == list(range(len(messages)))


def test_sigkill_keeps_every_message_already_flushed(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    child, _, durable = run_child_until_mark(path)
    child.send_signal(signal.SIGKILL)
    child.wait()
    child.stdout.close()
    # No footer: the seeking reader cannot find a summary.
    with path.open("rb") as stream, pytest.raises(McapError):
        make_reader(stream).get_summary()
    messages = read_telemetry(path)
    assert_contiguous(messages)
    assert len(messages) >= durable
    assert all(m["version"] == 1 for m in messages)


def test_sigterm_handler_closes_the_log(tmp_path: Path) -> None:
    path = tmp_path / "terminated.mcap"
    child, t_mark, _ = run_child_until_mark(path)
    child.send_signal(signal.SIGTERM)
    assert child.wait() == 0
    child.stdout.close()
    with path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    messages = read_telemetry(path)
    assert summary.statistics.message_count == len(messages)
    assert_contiguous(messages)
    assert messages[-1]["t"] >= t_mark
    assert os.path.getsize(path) > 0


def test_a_failed_flush_is_said_once_and_stops_the_log_without_raising(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def disk_full(fd: int) -> None:
        raise OSError(28, "No space left on device")

    said = []
    log = TelemetryLog(tmp_path / "full.mcap", flush_interval_s=0.01, on_error=said.append)
    monkeypatch.setattr(telemetry_log.os, "fsync", disk_full)
    log.write(telemetry(0), 0.0)
    log._flusher.join(timeout=30.0)  # the flusher stops at its first error
    assert not log._flusher.is_alive()
    for i in range(1, 5):  # the loop writes on: nothing raises, nothing is kept
        log.write(telemetry(i), 0.01 * i)
    log.close()
    assert [e.errno for e in said] == [28] and log.error is said[0]
    monkeypatch.undo()
    assert read_telemetry(tmp_path / "full.mcap") == [telemetry(0)]


def test_a_full_disk_never_raises_from_write_or_close() -> None:
    said = []
    log = TelemetryLog("/dev/full", flush_interval_s=0.01, on_error=said.append)
    for i in range(200):
        log.write(telemetry(i), 0.01 * i)
    log.close()  # the footer cannot be written either: said already, not raised
    assert len(said) == 1 and said[0].errno == errno.ENOSPC


def test_write_never_waits_for_a_flush_in_progress(tmp_path: Path) -> None:
    log = TelemetryLog(tmp_path / "slow.mcap", flush_interval_s=0.01)
    entered, release = threading.Event(), threading.Event()
    flush = log._writer.flush

    def slow_flush() -> None:  # compression and the disk, stuck
        entered.set()
        release.wait(60.0)
        flush()

    log._writer.flush = slow_flush
    log.write(telemetry(0), 0.0)
    try:
        assert entered.wait(30.0), "the flusher never flushed"
        writer = threading.Thread(target=lambda: log.write(telemetry(1), 0.01))
        writer.start()
        writer.join(30.0)
        assert not writer.is_alive(), "write() waited for the flush"
    finally:
        release.set()
    log.close()
    assert read_telemetry(tmp_path / "slow.mcap") == [telemetry(0), telemetry(1)]
