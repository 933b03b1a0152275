"""``balancebot router``: a Zenoh router in this process, so no zenohd binary is needed.

Services, controllers and clients on other machines ``--connect`` to it; it routes their
queries, publications and liveliness tokens. Runs until SIGINT or SIGTERM.
"""

from __future__ import annotations

import signal
import threading

from balancebot.cli.common import formatter, info
from balancebot.cli.zenoh_args import add_zenoh_arguments
from balancebot.transport import zconfig
from balancebot.transport.router import run_router


def register(sub) -> None:
    parser = sub.add_parser(
        "router",
        help="run a Zenoh router (no separate binary needed)",
        description=__doc__.replace("``", ""),
        formatter_class=formatter,
    )
    add_zenoh_arguments(
        parser,
        listen_help="Zenoh endpoint to listen on, repeatable (default: "
        f"{zconfig.DEFAULT_ENDPOINT} when no --zenoh-config is given)",
        connect_help="another router to connect to, repeatable",
        default_mode=None,
    )
    parser.set_defaults(func=run)


def run(args) -> int:
    listen = args.listen
    if not listen and args.zenoh_config is None:
        listen = [zconfig.DEFAULT_ENDPOINT]
    config = zconfig.build_config(
        mode="router", listen=listen, connect=args.connect, config_file=args.zenoh_config
    )
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    run_router(config, stop, info)
    return 0
