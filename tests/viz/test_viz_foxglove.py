"""``balancebot viz``'s Foxglove server with plain WebSocket clients, while a mission runs.

A real service, controller (kinematic plant) and viewer run as processes on loopback. The
viewer starts after the controller has its plan, so the plan it draws came from its query of
``NS/robot/plan``. Clients offer the protocol under its new name (``foxglove.sdk.v1``, what
foxglove-sdk serves) and under its old one (``foxglove.websocket.v1``: Python's
``websockets``, and ``@foxglove/ws-protocol``'s ``FoxgloveClient`` under Node, installed from
``tests/viz/node/package-lock.json``). The run's MCAP log is then read back: the same topics
and schema names.
"""

from __future__ import annotations

import asyncio
import json
import shutil
import struct
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
import websockets
from live_view import start_control, start_viewer, wait_until
from mcap.reader import make_reader

from balancebot.interface.topics import SCHEMAS

OPCODE_MESSAGE = 1
NEW_NAME, OLD_NAME = "foxglove.sdk.v1", "foxglove.websocket.v1"
NODE_CLIENT = Path(__file__).parent / "node"
"""package.json, its lockfile and foxglove_client.cjs; ``npm ci`` fills node_modules."""


@dataclass(frozen=True)
class Live:
    """The mission, and what each client read while it ran (all of them at once: the mission
    is short): by client, ``(serverInfo, channels, messages)`` or the exception it raised; the
    Node client's exit status, stdout and stderr, or the reason it did not run."""

    control: subprocess.Popen
    log: Path
    viewer: subprocess.Popen
    urls: dict
    reads: dict
    node: subprocess.CompletedProcess | str


def node_client() -> str:
    """``node``, with tests/viz/node/node_modules (``npm ci`` from the lockfile, once); raises
    LookupError naming what is missing when node or npm is absent."""
    node, npm = shutil.which("node"), shutil.which("npm")
    if node is None or npm is None:
        raise LookupError("no node/npm on PATH (apt-get install nodejs npm)")
    if not (NODE_CLIENT / "node_modules" / "@foxglove" / "ws-protocol").is_dir():
        done = subprocess.run(
            [npm, "ci", "--no-audit", "--no-fund", "--loglevel=error"],
            cwd=NODE_CLIENT,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert done.returncode == 0, f"npm ci in {NODE_CLIENT} failed:\n{done.stderr}"
    return node


@pytest.fixture(scope="module")
def live(procs, service, tmp_path_factory):
    try:
        node = node_client()
    except LookupError as missing:
        node = None
        why = str(missing)
    namespace, service_ep = service
    log = tmp_path_factory.mktemp("foxglove") / "run.mcap"
    control, control_ep = start_control(
        procs, namespace, [service_ep], "--rate", "2", "--log", str(log), "--json"
    )
    wait_until(lambda: "plan by" in procs.output(control)[1], 120.0, "the controller's plan")
    viewer, urls = start_viewer(procs, namespace, "--connect", control_ep)
    url = urls["foxglove"]
    script = [node, str(NODE_CLIENT / "foxglove_client.cjs"), url, "60"]
    fox = None if node is None else subprocess.Popen(script, stdout=-1, stderr=-1, text=True)

    async def read_all() -> list:
        offers = [read_every_topic(url, offer=offer) for offer in (NEW_NAME, OLD_NAME)]
        return await asyncio.gather(*offers, return_exceptions=True)

    reads = dict(zip((NEW_NAME, OLD_NAME), asyncio.run(read_all()), strict=True))
    if fox is not None:
        out, err = fox.communicate(timeout=90)
        why = subprocess.CompletedProcess(script, fox.returncode, out, err)
    return Live(control, log, viewer, urls, reads, why)


def read_by(live: Live, offer: str) -> tuple[dict, dict, dict]:
    read = live.reads[offer]
    if isinstance(read, BaseException):
        raise read
    return read


async def read_every_topic(
    url: str, timeout: float = 60.0, offer: str = NEW_NAME
) -> tuple[dict, dict, dict]:
    """serverInfo, the advertised channels by topic, and one decoded message per topic, by a
    client offering the subprotocol ``offer`` alone (and answered with it)."""
    async with websockets.connect(url, subprotocols=[offer], max_size=None) as ws:
        assert ws.subprotocol == offer
        info = json.loads(await ws.recv())
        advertise = json.loads(await ws.recv())
        assert advertise["op"] == "advertise"
        channels = {c["topic"]: c for c in advertise["channels"]}
        subscriptions = {100 + i: c for i, c in enumerate(advertise["channels"])}
        await ws.send(
            json.dumps(
                {
                    "op": "subscribe",
                    "subscriptions": [
                        {"id": sid, "channelId": c["id"]} for sid, c in subscriptions.items()
                    ],
                }
            )
        )
        messages: dict[str, dict] = {}
        deadline = time.monotonic() + timeout
        while len(messages) < len(channels) or not _has_plan(messages):
            frame = await asyncio.wait_for(ws.recv(), max(0.1, deadline - time.monotonic()))
            if not isinstance(frame, bytes):
                continue
            assert frame[0] == OPCODE_MESSAGE
            sid, log_time = struct.unpack_from("<IQ", frame, 1)
            topic = subscriptions[sid]["topic"]
            message = json.loads(frame[13:].decode())
            message["_log_time"] = log_time
            messages[topic] = message
        return info, channels, messages


def _has_plan(messages: dict) -> bool:
    plan = messages.get("/plan")
    return bool(plan and plan["entities"] and len(plan["entities"][0]["lines"][0]["points"]) > 2)


async def refused(url: str, offer: str) -> int:
    try:
        async with websockets.connect(url, subprotocols=[offer]):
            return 101
    except websockets.InvalidStatus as exc:
        return exc.response.status_code


def test_every_topic_live(live):
    urls = live.urls
    assert urls["foxglove"].startswith("ws://127.0.0.1:") and urls["token"] is None
    info, channels, messages = read_by(live, NEW_NAME)
    assert info["op"] == "serverInfo"
    assert {t: c["schemaName"] for t, c in channels.items()} == SCHEMAS
    assert {c["encoding"] for c in channels.values()} == {"json"}
    now = time.time_ns()
    assert all(abs(m["_log_time"] - now) < 120e9 for m in messages.values())  # wall clock
    arena = {e["id"] for e in messages["/arena"]["entities"]}
    assert {"arena", "robot", "gate/g1", "gate/g4"} <= arena
    assert messages["/tf"]["transforms"][0]["child_frame_id"] == "base_link"
    assert messages["/robot/pose_odom"]["frame_id"] == "world"
    assert messages["/robot/state"]["version"] == 1 and "pose_odom" in messages["/robot/state"]
    assert messages["/log"]["message"]


def test_a_client_offering_the_old_name_is_answered_with_it(live):
    """Older Foxglove clients (issue 23): the same protocol under ``foxglove.websocket.v1``."""
    info, channels, messages = read_by(live, OLD_NAME)
    assert info["op"] == "serverInfo"
    assert {t: c["schemaName"] for t, c in channels.items()} == SCHEMAS
    assert messages["/robot/state"]["version"] == 1 and "pose_odom" in messages["/robot/state"]
    assert asyncio.run(refused(live.urls["foxglove"], "foxglove.websocket.v2")) == 400


def test_foxglove_ws_protocol_client_under_node_reads_every_topic(live):
    """The reference client of the old name, ``@foxglove/ws-protocol``'s ``FoxgloveClient``."""
    if isinstance(live.node, str):
        pytest.skip(live.node)
    done = live.node
    assert done.returncode == 0, done.stdout + done.stderr
    seen = json.loads(done.stdout)
    assert seen["subprotocol"] == OLD_NAME and seen["errors"] == []
    assert seen["serverInfo"]["op"] == "serverInfo"
    assert seen["channels"] == SCHEMAS
    messages = seen["messages"]
    assert messages["/tf"]["transforms"][0]["child_frame_id"] == "base_link"
    assert messages["/robot/state"]["version"] == 1 and _has_plan(messages)


def test_every_topic_in_the_log(live, procs):
    control, log = live.control, live.log
    assert control.wait(120) == 0, procs.output(control)[1]
    assert procs.stop(live.viewer) == 0
    with log.open("rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        logged = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        counts = summary.statistics.channel_message_counts
        assert logged == SCHEMAS
        assert all(counts.get(c.id, 0) > 0 for c in summary.channels.values()), counts
        assert {c.message_encoding for c in summary.channels.values()} == {"json"}
        plans = [json.loads(m.data) for _, _, m in reader.iter_messages(topics=["/plan"])]
    assert len(plans[-1]["entities"][0]["lines"][0]["points"]) > 2
