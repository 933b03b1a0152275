"""``balancebot teleop``: drive the robot from the keyboard over Zenoh (the report's task 3).

Publishes ``{"version": 1, "linear": m/s, "angular": rad/s}`` on ``NS/robot/cmd_vel`` at 10 Hz,
and at once whenever a key changes the command; the controller's deadman stops the robot half a
second after the messages stop. Under the command it shows what the robot's telemetry says: its
state, the gate to pass next, gates and laps so far, and what the collision monitor is doing.
r stops the robot and hands it back to its plan (NS/robot/resume; after a take-over the robot
holds until told so); the next key drives again. Esc, Ctrl-C, Ctrl-D, SIGINT, SIGTERM or
SIGHUP quit; every exit sends a zero command (unless r handed the robot back) and restores the
terminal. The key help and the current speeds are drawn on stderr (the terminal), so stdout
carries only the ``--json`` summary.

Zenoh: a peer session with multicast scouting off that connects to ``--connect`` endpoints
(default ``tcp/127.0.0.1:7447``, the controller's or a router's endpoint on this machine).
"""

from __future__ import annotations

import argparse
import os
import sys

from balancebot.cli.common import RangeHelpFormatter, add_json_flag, bounded_float, emit_json
from balancebot.controller.node.teleop import drive_from_terminal
from balancebot.controller.node.teleop_keys import (
    DEFAULT_SPEED,
    DEFAULT_TURN,
    HELP_TEXT,
    TeleopLimits,
    TeleopState,
    initial_state,
)
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface.keys import resume_key
from balancebot.transport import zconfig

DEFAULT_CONNECT = "tcp/127.0.0.1:7447"
DEFAULT_NAMESPACE = "balancebot"


class _HelpFormatter(RangeHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults shown, and the key map in the description kept as drawn."""


def _formatter(prog: str) -> argparse.HelpFormatter:
    return _HelpFormatter(prog, max_help_position=32)


def register(sub) -> None:
    limits = TeleopLimits()
    parser = sub.add_parser(
        "teleop",
        help="drive the robot from the keyboard (task 3)",
        description="Keyboard driving with teleop_twist_keyboard's layout.\n\n" + HELP_TEXT,
        formatter_class=_formatter,
    )
    parser.add_argument(
        "--connect",
        action="append",
        metavar="EP",
        # "%(default).0s" prints nothing; it stops argparse from appending "(default: None)".
        help=f"Zenoh endpoint to connect to, repeatable (default: {DEFAULT_CONNECT})%(default).0s",
    )
    parser.add_argument(
        "--listen",
        action="append",
        metavar="EP",
        help="Zenoh endpoint to listen on, repeatable (default: Zenoh's peer default, a random "
        "TCP port on every interface, so other peers can reach this one)%(default).0s",
    )
    parser.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help="a Zenoh json5 config (authentication, access control: see docs/security.md); "
        "--connect/--listen are written over it, its mode is kept%(default).0s",
    )
    parser.add_argument(
        "--namespace", default=DEFAULT_NAMESPACE, metavar="NS", help="key-expression prefix"
    )
    parser.add_argument(
        "--speed",
        type=bounded_float(0.0, limits.max_speed, open_lo=True),
        default=DEFAULT_SPEED,
        metavar="V",
        help=f"initial linear speed, m/s (at most {limits.max_speed})",
    )
    parser.add_argument(
        "--turn",
        type=bounded_float(0.0, limits.max_turn, open_lo=True),
        default=DEFAULT_TURN,
        metavar="W",
        help=f"initial angular speed, rad/s (at most {limits.max_turn})",
    )
    add_json_flag(parser)
    parser.set_defaults(func=run)


def _initial(args) -> TeleopState:
    try:
        return initial_state(args.speed, args.turn)
    except ValueError as exc:
        field = "--speed" if "speed" in str(exc) else "--turn"
        raise BalanceBotError.of(ErrorCode.INVALID_REQUEST, str(exc), field) from None


def _file_config(path: str, connect: list[str] | None, listen: list[str] | None):
    """The config file's settings, its mode kept, with the command line's endpoints over it
    (a missing or invalid file is an INVALID_REQUEST naming --zenoh-config)."""
    return zconfig.build_config(
        mode=None, listen=listen or (), connect=connect or (), config_file=path
    )


def run(args) -> int:
    state = _initial(args)
    fd = sys.stdin.fileno()
    if not os.isatty(fd):
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, "teleop reads keys from a terminal; stdin is not one", None
        )
    key_expr = f"{args.namespace}/robot/cmd_vel"
    if args.zenoh_config:
        config = _file_config(args.zenoh_config, args.connect, args.listen)
        connect = args.connect or ["the config file's endpoints"]
    else:
        connect = args.connect or [DEFAULT_CONNECT]
        config = zconfig.peer_config(connect, args.listen)
    teleop = drive_from_terminal(
        config,
        key_expr,
        state,
        fd,
        sys.stderr,
        via=connect,
        telemetry_key=f"{args.namespace}/robot/telemetry",
        resume_key=resume_key(args.namespace),
    )
    if args.json:
        emit_json(
            {
                "ok": True,
                "key_expr": key_expr,
                "messages": teleop.sent,
                "speed": teleop.state.speed,
                "turn": teleop.state.turn,
            }
        )
    return 0
