"""A Zenoh router in this process, so no zenohd binary is needed.

Services, controllers and clients on other machines connect to it; it routes their queries,
publications and liveliness tokens until ``stop`` is set.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import zenoh

from balancebot.transport import zconfig


def run_router(config: zenoh.Config, stop: threading.Event, say: Callable[[str], None]) -> None:
    """Route with ``config`` (mode router) until ``stop`` is set; ``say`` gets the status lines."""
    session = zconfig.open_session(config, what="the Zenoh router")
    try:
        where = ", ".join(zconfig.endpoints(config, "listen"))
        say(f"balancebot router: routing on {where} (zenoh id {session.zid()})")
        while not stop.wait(0.5):
            pass
        say("balancebot router: stopping")
    finally:
        session.close()
