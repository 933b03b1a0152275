"""``--world FILE|NAME`` for the commands that simulate (task, control, demo, bench robust):
a world file (docs/interface.md, "World files") read once, here at the edge."""

from __future__ import annotations

import argparse

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.scenario.world import World, load_world, world_names


def add_world_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--world",
        metavar="FILE|NAME",
        help="a world file (YAML) or a shipped world's name ("
        + ", ".join(world_names())
        + "): the simulated robot's deviations, battery and events%(default).0s",
    )


def world_from_args(args: argparse.Namespace) -> World | None:
    """The ``--world`` of ``args``, validated (BalanceBotError, exit 2), or None."""
    ref = getattr(args, "world", None)
    return None if ref is None else load_world(ref)


def world_argv(args: argparse.Namespace) -> list[str]:
    """``--world`` again, for a child process."""
    ref = getattr(args, "world", None)
    return [] if ref is None else ["--world", str(ref)]


def refuse_gate_events(world: World | None, task: str) -> None:
    """A task without gates cannot meet an event at a gate, nor move one (INVALID_WORLD)."""
    if world is None:
        return
    for i, event in enumerate(world.events):
        if event.gate is not None:
            raise BalanceBotError.of(
                ErrorCode.INVALID_WORLD, f"{task} has no gates to pass", f"events[{i}].at.gate"
            )
        if event.kind == "gate_moves":
            raise BalanceBotError.of(
                ErrorCode.INVALID_WORLD, f"{task} has no gates to move", f"events[{i}].gate_moves"
            )
