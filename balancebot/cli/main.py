"""The ``balancebot`` console script: builds the parser from the subcommand modules, runs one.

Each subcommand module has ``register(subparsers)``, which adds its parser and sets
``func=run``; ``run(args) -> int`` returns the exit status or raises :class:`BalanceBotError`.
User mistakes exit 2 with one line on stderr (and the interface's error object with ``--json``);
a failure of the program itself exits 1. Set ``BALANCEBOT_DEBUG=1`` to see tracebacks.
"""

from __future__ import annotations

import importlib
import os
import sys
import traceback

from balancebot.cli.common import Parser, configure_logging, emit_json, formatter
from balancebot.errors import BalanceBotError, ErrorCode, Problem

# Subcommands in the order --help lists them, with their one-line help. Only the module of the
# subcommand being run is imported, so start-up stays fast and one command's heavy imports
# (OMPL, Zenoh, numba) never slow or break another.
COMMANDS: dict[str, str] = {
    "scenario": "list, check, inspect, draw and generate scenarios",
    "plan": "plan the whole mission (all gates, all laps)",
    "serve": "run the planning service on Zenoh",
    "query": "ask a running planning service for a plan",
    "router": "run a Zenoh router in-process",
    "certs": "create the certificates of a network secured with mutual TLS",
    "control": "the controller process: fetch the plan and drive it",
    "teleop": "drive the robot from the keyboard (task 3)",
    "task": "the report's tasks 1, 2 and 4 in simulation, scored",
    "experiment": "impulse responses like the report's Fig. 5-7",
    "tune": "tune the cascade's gains on the simulator",
    "bench": "benchmarks that compare against peers",
    "demo": "the whole mission end to end on the embedded default",
    "viz": "live view: Foxglove WebSocket server and web console with E-STOP",
    "mocap": "bridge a motion-capture system's rigid body to NS/robot/mocap",
    "arena": "put obstacles down, take them away, move gates while a mission runs",
}


def _wanted(argv: list[str]) -> str | None:
    """The subcommand named on the command line: the first word that is not an option."""
    return next((a for a in argv if not a.startswith("-")), None)


def build_parser(argv: list[str] | None = None) -> Parser:
    parser = Parser(
        prog="balancebot",
        description="Plan and drive a self-balancing robot through gates.",
        formatter_class=formatter,
    )
    parser.add_argument(
        "-v", "--verbose", action="count", default=0, help="diagnostics too (DEBUG logging)"
    )
    parser.add_argument(
        "-q", "--quiet", action="count", default=0, help="warnings only (-qq: errors only)"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True
    wanted = _wanted(argv or [])
    for name, text in COMMANDS.items():
        if name == wanted:
            module = importlib.import_module(f"balancebot.cli.{name}")
            if name == "bench":  # a group: the words after it pick the benchmark to import
                rest = argv[argv.index(name) + 1 :]
                module.register(sub, rest)
            else:
                module.register(sub)
        else:
            sub.add_parser(name, help=text, add_help=False)
    return parser


def _report(problems: list[Problem], as_json: bool) -> None:
    for p in problems:
        print(f"balancebot: error: {p}", file=sys.stderr)
    if as_json:
        error = BalanceBotError(problems).to_json()
        emit_json({"ok": False, "error": error})


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    as_json = "--json" in argv
    try:
        args = build_parser(argv).parse_args(argv)
        configure_logging(args.verbose, args.quiet)
        return int(args.func(args) or 0)
    except BalanceBotError as exc:
        _report(exc.problems, as_json)
        return 2
    except BrokenPipeError:
        # The reader went away (`balancebot ... | head`): not a failure of ours. Point stdout at
        # devnull so the interpreter's final flush does not raise again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print("balancebot: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug of ours: one line, traceback on request
        if os.environ.get("BALANCEBOT_DEBUG"):
            traceback.print_exc()
        message = f"internal error: {type(exc).__name__}: {exc}"
        print(f"balancebot: {message} (set BALANCEBOT_DEBUG=1 for details)", file=sys.stderr)
        if as_json:
            emit_json(
                {
                    "ok": False,
                    "error": {"code": str(ErrorCode.INTERNAL), "message": message, "field": None},
                }
            )
        return 1


if __name__ == "__main__":
    sys.exit(main())
