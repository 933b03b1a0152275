"""The demo's live viewer: a ``balancebot viz`` child on default or free ports; its addresses."""

from __future__ import annotations

import json
import socket
import time

from balancebot.errors import BalanceBotError, ErrorCode

VIEWER_START_S = 60.0
"""Seconds the viewer may take to print its addresses."""


def port_or_free(port: int) -> int:
    """``port`` if it can be bound on loopback now, else 0 (the viewer picks a free one)."""
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.bind(("127.0.0.1", port))
    except OSError:
        return 0
    return port


def viz_args(args, viz_ep: str, namespace: str) -> list[str]:
    """The viewer's command line: listening where the controller will connect."""
    return [
        "viz",
        "--listen",
        viz_ep,
        "--namespace",
        namespace,
        "--foxglove-port",
        str(port_or_free(args.foxglove_port)),
        "--http-port",
        str(port_or_free(args.http_port)),
        "--json",
    ]


def wait_for_viewer(children, check_alive) -> dict:
    """The viewer's addresses, from the one JSON line it prints once both servers are up."""
    deadline = time.monotonic() + VIEWER_START_S
    while time.monotonic() < deadline:
        check_alive(children, "viz")
        text = children.output("viz").strip()
        if text.endswith("}"):
            return json.loads(text.splitlines()[-1])
        time.sleep(0.05)  # polling the child's output file: nothing to wait on
    raise BalanceBotError.of(
        ErrorCode.INTERNAL,
        f"the viewer did not start in {VIEWER_START_S:g} s: {children.tail('viz')}",
    )
