"""Helpers every subcommand shares: JSON output, scenario arguments, error reporting, and the
type of every numeric option (:func:`bounded_float`, :func:`bounded_int`): finite and within a
documented range, checked at parse time (exit 2 naming the option), the range shown in --help."""

from __future__ import annotations

import argparse
import json
import logging
import math
import re
import sys
from dataclasses import dataclass

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface import strict_json


class UsageError(BalanceBotError):
    """A bad command line: reported like any other user error (exit status 2)."""


class Parser(argparse.ArgumentParser):
    """argparse that reports a bad command line as a BalanceBotError instead of exiting."""

    def error(self, message: str):
        # "argument --time-limit/-t: ..." names the option: it is the error's field.
        named = re.match(r"argument ([^\s:/]+)", message)
        field_path = named.group(1) if named else None
        raise UsageError.of(ErrorCode.INVALID_REQUEST, f"{self.prog}: {message}", field_path)


@dataclass(frozen=True)
class Bounded:
    """An argparse ``type``: a finite ``kind`` (int or float) in ``[lo, hi]`` (``(lo, hi]``
    with ``open_lo``); anything else is an ArgumentTypeError, which argparse reports with the
    option's name."""

    kind: type
    lo: float
    hi: float
    open_lo: bool = False

    @property
    def __name__(self) -> str:  # what argparse calls the type in its messages
        return self.kind.__name__

    @property
    def range_text(self) -> str:
        return f"{'(' if self.open_lo else '['}{self.lo:g}, {self.hi:g}]"

    def __call__(self, text: str) -> int | float:
        noun = "an integer" if self.kind is int else "a number"
        try:
            value = self.kind(text)
        except (ValueError, OverflowError):
            value = None
        if value is None or not self.contains(value):
            raise argparse.ArgumentTypeError(f"expected {noun} in {self.range_text}, got {text!r}")
        return value

    def contains(self, value: float) -> bool:
        above = value > self.lo if self.open_lo else value >= self.lo
        return math.isfinite(value) and above and value <= self.hi


def bounded_float(lo: float, hi: float, *, open_lo: bool = False) -> Bounded:
    """A finite float in ``[lo, hi]``, or ``(lo, hi]`` with ``open_lo``."""
    return Bounded(float, lo, hi, open_lo)


def bounded_int(lo: int, hi: int) -> Bounded:
    """An integer in ``[lo, hi]``."""
    return Bounded(int, lo, hi)


SEED = bounded_int(0, 2**32 - 1)
"""A seed: 32 bits, what numpy and OMPL take (the wire's MAX_SEED)."""
LAPS = bounded_int(1, 1000)
"""Laps of a mission (the scenario loader's limit)."""
SPEED = bounded_float(0.0, 1.5, open_lo=True)
"""A cruise speed, m/s: below the motors' no-load rim speed of 1.62 m/s."""
RATE = bounded_float(0.0, 1000.0)
"""Simulated seconds per wall second (0: as fast as possible)."""
ROBOT_TIME = bounded_float(0.0, 86_400.0, open_lo=True)
"""A mission's budget of robot time, s: at most a day."""
WAIT = bounded_float(0.0, 3600.0, open_lo=True)
"""Seconds to wait for something: at most an hour."""
CLEARANCE = bounded_float(0.0, 0.5)
"""Metres of room kept from the posts (the planner's MAX_CLEARANCE_M)."""
RESOLUTION = bounded_float(0.0, 1.0, open_lo=True)
"""A grid cell, m."""
ANGLE = bounded_float(-2 * math.pi, 2 * math.pi)
"""An angle, rad: a turn either way at most."""
PORT = bounded_int(0, 65_535)
"""A TCP port (0: one the kernel picks)."""


class RangeHelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows the defaults and, for a bounded number, its range."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = super()._get_help_string(action) or ""
        if isinstance(action.type, Bounded):
            text += f" (range {action.type.range_text})"
        return text


def formatter(prog: str) -> argparse.HelpFormatter:
    return RangeHelpFormatter(prog, max_help_position=32)


def add_controller_argument(parser: argparse.ArgumentParser) -> None:
    """``--controller cascade|lqr``: the balance controller (docs/interface.md)."""
    parser.add_argument(
        "--controller",
        choices=("cascade", "lqr"),
        default="cascade",
        help="balance controller: the report's cascade, or the LQR (shipped gain profile)",
    )


def add_json_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--json", action="store_true", help="print exactly one JSON object on stdout"
    )


def emit_json(obj: dict) -> None:
    """Print one JSON object on stdout."""
    sys.stdout.write(json.dumps(strict_json.finite(obj), allow_nan=False) + "\n")
    sys.stdout.flush()


def info(message: str) -> None:
    """Progress for the user: the ``balancebot`` logger at INFO, on stderr (stdout stays
    machine-readable; ``-q`` hides it, ``-v`` adds the packages' DEBUG diagnostics)."""
    logging.getLogger("balancebot").info(message)


class _StderrHandler(logging.StreamHandler):
    """Writes to whatever ``sys.stderr`` is when a record comes (a test's capture too)."""

    def __init__(self) -> None:
        super().__init__()

    @property
    def stream(self):  # type: ignore[override]
        return sys.stderr

    @stream.setter
    def stream(self, _value) -> None:
        pass


def configure_logging(verbose: int = 0, quiet: int = 0) -> None:
    """The one logging configuration of the command line: messages alone on stderr.

    Default INFO (progress and warnings), ``-q`` WARNING, ``-qq`` ERROR, ``-v`` DEBUG with the
    logger's name before each message. Every package logs through ``logging.getLogger(__name__)``.
    """
    level = {0: logging.INFO, 1: logging.WARNING}.get(quiet, logging.ERROR)
    if verbose:
        level = logging.DEBUG
    handler = _StderrHandler()
    fmt = "%(name)s: %(levelname)s: %(message)s" if verbose else "%(message)s"
    handler.setFormatter(logging.Formatter(fmt))
    root = logging.getLogger("balancebot")
    root.handlers[:] = [handler]
    root.setLevel(level)
    root.propagate = True  # pytest's caplog (and any root handler) sees the records too
