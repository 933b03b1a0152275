"""Publish one arena update (docs/interface.md, "Arena updates") once someone listens."""

from __future__ import annotations

import time

import zenoh

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.scenario.arena_update import arena_key
from balancebot.transport import zconfig

POLL_S = 0.05
"""Seconds between two looks at the publisher's matching subscribers."""


def publish_update(config, namespace: str, payload: bytes, wait_s: float) -> str:
    """Put ``payload`` on ``NS/arena/update`` once a subscriber matches (within ``wait_s``
    seconds, else TIMEOUT and nothing is sent); the key it went on."""
    session = zconfig.open_session(config, what="the arena command's Zenoh session")
    key = arena_key(namespace)
    try:
        publisher = session.declare_publisher(key, encoding=zenoh.Encoding.APPLICATION_JSON)
        deadline = time.monotonic() + wait_s
        while not publisher.matching_status.matching:
            if time.monotonic() > deadline:
                raise BalanceBotError.of(
                    ErrorCode.TIMEOUT,
                    f"nobody subscribes to {key} (no service, controller or live view) within "
                    f"{wait_s:g} s: the update was not sent",
                )
            time.sleep(POLL_S)
        publisher.put(payload)
        publisher.undeclare()
    finally:
        session.close()
    return key
