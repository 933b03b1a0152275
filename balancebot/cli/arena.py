"""``balancebot arena SCENARIO``: change the arena while a mission runs (NS/arena/update).

Puts obstacles down (``--add-circle``, ``--add-box``), takes them away (``--remove``) and moves
gates (``--move-gate``) of SCENARIO's arena: one update, published once a subscriber (the
planning service, a controller, the live view) is there to hear it. The service plans with
the updated arena, a controller's collision monitor sees the new obstacles and its mission
replans, the live view draws them. Updates accumulate; a later one needs a higher ``--seq``
(by default the time in milliseconds, so each run's is newer).
"""

from __future__ import annotations

import time

from balancebot.cli.common import (
    add_json_flag,
    bounded_float,
    bounded_int,
    emit_json,
    formatter,
    info,
)
from balancebot.cli.zenoh_args import add_zenoh_arguments
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface.keys import DEFAULT_NAMESPACE
from balancebot.scenario.arena_update import VERSION, encode_update
from balancebot.transport import zconfig
from balancebot.transport.arena_publish import publish_update


def register(sub) -> None:
    parser = sub.add_parser(
        "arena",
        help="put obstacles down, take them away, move gates while a mission runs",
        description=__doc__.replace("``", ""),
        formatter_class=formatter,
    )
    parser.add_argument("scenario", metavar="SCENARIO", help="the scenario whose arena changes")
    parser.add_argument(
        "--add-circle",
        nargs=4,
        action="append",
        default=[],
        metavar=("ID", "X", "Y", "R"),
        help="put down a disk of radius R m at (X, Y) under the name ID (repeatable)%(default).0s",
    )
    parser.add_argument(
        "--add-box",
        nargs=5,
        action="append",
        default=[],
        metavar=("ID", "X", "Y", "W", "H"),
        help="put down an axis-aligned W x H m box centred at (X, Y) (repeatable)%(default).0s",
    )
    parser.add_argument(
        "--remove",
        action="append",
        default=[],
        metavar="ID",
        help="take away the obstacle put down as ID (repeatable)%(default).0s",
    )
    parser.add_argument(
        "--move-gate",
        nargs=5,
        action="append",
        default=[],
        metavar=("NAME", "LX", "LY", "RX", "RY"),
        help="move gate NAME's left and right posts to these points, m (repeatable)%(default).0s",
    )
    parser.add_argument(
        "--seq",
        type=bounded_int(0, 2**53),
        metavar="N",
        help="the update's order (default: ms since 1970)%(default).0s",
    )
    parser.add_argument(
        "--wait",
        type=bounded_float(0.0, 60.0, open_lo=True),
        default=3.0,
        metavar="S",
        help="seconds to wait for a subscriber before giving up",
    )
    parser.add_argument("--namespace", default=DEFAULT_NAMESPACE, metavar="NS", help="key prefix")
    add_zenoh_arguments(
        parser,
        listen_help=None,
        connect_help="Zenoh endpoint of a router or peer, repeatable (default: "
        f"{zconfig.DEFAULT_ENDPOINT} when no --zenoh-config is given)",
        default_mode="client",
    )
    add_json_flag(parser)
    parser.set_defaults(func=run)


def build_update(args) -> dict:
    """The update object the options describe (checked when encoded)."""
    seq = args.seq if args.seq is not None else int(time.time() * 1000)
    add = []
    for key, *numbers in args.add_circle:
        x, y, r = _numbers(numbers, "--add-circle")
        add.append({"id": key, "circle": {"center": [x, y], "radius": r}})
    for key, *numbers in args.add_box:
        x, y, w, h = _numbers(numbers, "--add-box")
        corners = [[x - w / 2, y - h / 2], [x + w / 2, y - h / 2], [x + w / 2, y + h / 2]]
        add.append({"id": key, "polygon": [*corners, [x - w / 2, y + h / 2]]})
    gates = []
    for name, *numbers in args.move_gate:
        lx, ly, rx, ry = _numbers(numbers, "--move-gate")
        gates.append({"name": name, "left": [lx, ly], "right": [rx, ry]})
    if not (add or args.remove or gates):
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            "nothing to change: give --add-circle, --add-box, --remove or --move-gate",
            "--add-circle",
        )
    return {
        "version": VERSION,
        "scenario": args.scenario,
        "seq": seq,
        "add": add,
        "remove": list(args.remove),
        "gates": gates,
    }


def run(args) -> int:
    update = build_update(args)
    payload = encode_update(update)
    connect = args.connect or ([] if args.zenoh_config else [zconfig.DEFAULT_ENDPOINT])
    config = zconfig.build_config(mode=args.mode, connect=connect, config_file=args.zenoh_config)
    key = publish_update(config, args.namespace, payload, args.wait)
    if args.json:
        emit_json({"ok": True, "key": key, "update": update})
    else:
        info(f"balancebot arena: update {update['seq']} of {args.scenario} sent on {key}")
    return 0


def _numbers(values: list[str], option: str) -> list[float]:
    import math

    try:
        numbers = [float(v) for v in values]
    except ValueError:
        numbers = [math.nan]
    if not all(math.isfinite(v) for v in numbers):
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"{option} needs finite numbers, got {values}", option
        )
    return numbers
