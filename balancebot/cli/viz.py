"""``balancebot viz``: watch a run live, in Foxglove or in a browser, and stop it from there.

Subscribes to NS/robot/telemetry and NS/robot/plan and serves a Foxglove WebSocket server
(protocol foxglove.sdk.v1, or its old name foxglove.websocket.v1; topics /arena, /plan, /tf,
/robot/pose_odom, /robot/state, /log, the telemetry log's) and a web console: the arena, the
plan and the robot from above, plots of pitch, speed and turn rate, an E-STOP button and, with
--allow-drive only, keyboard driving (arrows or WASD, 10 Hz while held, zero on release) and a
button that resumes the plan after a take-over (the robot holds until told); with
--allow-arena only, putting obstacles down on the map, taking them away and moving gates
(NS/arena/update). The estop, the driving and the arena changes go out through this process's
Zenoh session: with --zenoh-config, the router's access rules for its identity decide whether
they arrive (only the operator's identity may change the arena).

Both servers bind 127.0.0.1 unless --bind says otherwise; bound elsewhere, every client needs
the token (--token, or one generated and printed). Port 0 picks a free port. SIGINT or SIGTERM
stops it (exit status 0). With --json, one object with both addresses is printed once both
servers are up.
"""

from __future__ import annotations

from balancebot.cli.common import PORT, add_json_flag, emit_json, formatter, info
from balancebot.cli.zenoh_args import add_zenoh_arguments
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface.keys import DEFAULT_NAMESPACE
from balancebot.transport import zconfig
from balancebot.viz.viewer import (
    DEFAULT_BIND,
    DEFAULT_FOXGLOVE_PORT,
    DEFAULT_HTTP_PORT,
    ViewerSetup,
    run_viewer,
)


def register(sub) -> None:
    parser = sub.add_parser(
        "viz",
        help="live view: Foxglove WebSocket server and web console with E-STOP",
        description=__doc__.replace("``", ""),
        formatter_class=formatter,
    )
    add_zenoh_arguments(
        parser,
        listen_help="Zenoh endpoint to listen on, repeatable (default: none)",
        connect_help="Zenoh endpoint to connect to, repeatable (default: "
        f"{zconfig.DEFAULT_ENDPOINT}: a router, the service or the controller)",
        default_mode=None,
    )
    parser.add_argument(
        "--namespace", default=DEFAULT_NAMESPACE, metavar="NS", help="key-expression prefix"
    )
    parser.add_argument(
        "--foxglove-port",
        type=PORT,
        default=DEFAULT_FOXGLOVE_PORT,
        metavar="P",
        help="Foxglove WebSocket port (0: a free one)",
    )
    parser.add_argument(
        "--http-port",
        type=PORT,
        default=DEFAULT_HTTP_PORT,
        metavar="P",
        help="web console port (0: a free one)",
    )
    parser.add_argument(
        "--bind", default=DEFAULT_BIND, metavar="ADDR", help="address both servers listen on"
    )
    parser.add_argument(
        "--token",
        metavar="T",
        help="the token clients must give (default: none on loopback, else a random one, "
        "printed)%(default).0s",
    )
    parser.add_argument(
        "--allow-drive",
        action="store_true",
        help="let the console drive (cmd_vel from the keys, the resume button); off: it may "
        "only watch and stop",
    )
    parser.add_argument(
        "--allow-arena",
        action="store_true",
        help="let the console change the arena (put obstacles down on the map, take them away, "
        "move gates: NS/arena/update), an operator's right; off: refused (403)",
    )
    add_json_flag(parser)
    parser.set_defaults(func=run)


def _check(args) -> None:
    for name in ("foxglove_port", "http_port"):
        port = getattr(args, name)
        if not 0 <= port <= 65535:
            option = "--" + name.replace("_", "-")
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST, f"{option} must be in [0, 65535]", option
            )
    if args.token is not None and (len(args.token) < 8 or not args.token.isprintable()):
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, "--token must be at least 8 printable characters", "--token"
        )


def _zenoh_config(args):
    connect = args.connect or ([] if args.zenoh_config else [zconfig.DEFAULT_ENDPOINT])
    if args.zenoh_config:
        return zconfig.build_config(
            mode=None, listen=args.listen, connect=connect, config_file=args.zenoh_config
        )
    return zconfig.peer_config(connect, args.listen)


def run(args) -> int:
    _check(args)
    setup = ViewerSetup(
        namespace=args.namespace,
        bind=args.bind,
        foxglove_port=args.foxglove_port,
        http_port=args.http_port,
        token=args.token,
        allow_drive=args.allow_drive,
        allow_arena=args.allow_arena,
    )

    def announce(viewer) -> None:
        urls = viewer.urls()
        if args.json:
            emit_json({"ok": True, **urls, "namespace": args.namespace, "token": viewer.token})
        else:
            print(f"Foxglove: {urls['foxglove']}", flush=True)
            print(f"console:  {urls['console']}", flush=True)
        info(f"balancebot viz: watching {args.namespace}/robot/*; Ctrl-C stops")

    run_viewer(_zenoh_config(args), setup, announce)
    return 0
