"""``balancebot viz``'s Foxglove server with a plain WebSocket client, while a mission runs.

A real service, controller (kinematic plant) and viewer run as processes on loopback. The
viewer starts after the controller has its plan, so the plan it draws came from its query of
``NS/robot/plan``. The run's MCAP log is then read back: the same topics and schema names.
"""

from __future__ import annotations

import asyncio
import json
import struct
import time

import websockets
from live_view import start_control, start_viewer, wait_until
from mcap.reader import make_reader

from balancebot.interface.topics import SCHEMAS

OPCODE_MESSAGE = 1


async def read_every_topic(url: str, timeout: float = 60.0) -> tuple[dict, dict, dict]:
    """serverInfo, the advertised channels by topic, and one decoded message per topic."""
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None) as ws:
        assert ws.subprotocol == "foxglove.sdk.v1"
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


async def refused(url: str) -> int:
    try:
        async with websockets.connect(url, subprotocols=["foxglove.websocket.v1"]):
            return 101
    except websockets.InvalidStatus as exc:
        return exc.response.status_code


def test_every_topic_live_and_in_the_log(procs, service, tmp_path):
    namespace, service_ep = service
    log = tmp_path / "run.mcap"
    control, control_ep = start_control(
        procs, namespace, [service_ep], "--rate", "2", "--log", str(log), "--json"
    )
    wait_until(lambda: "plan by" in procs.output(control)[1], 120.0, "the controller's plan")
    viewer, urls = start_viewer(procs, namespace, "--connect", control_ep)
    assert urls["foxglove"].startswith("ws://127.0.0.1:") and urls["token"] is None

    info, channels, messages = asyncio.run(read_every_topic(urls["foxglove"]))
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
    assert asyncio.run(refused(urls["foxglove"])) == 400

    assert control.wait(120) == 0, procs.output(control)[1]
    assert procs.stop(viewer) == 0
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
