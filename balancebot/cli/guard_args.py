"""``--guard``: the collision monitor's mode per kind of driving (the parsing only)."""

from __future__ import annotations

from balancebot.controller.mission.guard import GuardModes
from balancebot.controller.tracking.collision_monitor import GUARD_MODES
from balancebot.errors import BalanceBotError, ErrorCode


def add_guard_argument(parser) -> None:
    parser.add_argument(
        "--guard",
        action="append",
        default=[],
        metavar="[KIND=]MODE",
        help=f"collision monitor between the commands and the cascade, MODE one of "
        f"{', '.join(GUARD_MODES)}, for both kinds of driving or for KIND manual (cmd_vel: "
        "stops 3 cm short) or plan (the tracker: a last guard, 1 cm short); repeatable; "
        "default on for both%(default).0s",
    )


def guard_modes(args) -> GuardModes:
    """The parsed ``--guard`` values; a bad one is an INVALID_REQUEST naming ``--guard``."""
    try:
        return GuardModes.parse(args.guard)
    except ValueError as exc:
        raise BalanceBotError.of(ErrorCode.INVALID_REQUEST, str(exc), "--guard") from None
