"""``balancebot bench grid|planners|service|control|robust|balance``: each benchmark lives in
its own module, imported only when it is the one being run."""

from __future__ import annotations

import importlib

from balancebot.cli.common import Parser, formatter

BENCHES: dict[str, str] = {
    "grid": "grid A* on a MovingAI map: optimality and time per query, against pyastar2d",
    "planners": "compare planners: success, time, length against the exact optimum",
    "service": "latency and throughput of the planning service",
    "control": "CPU time per control period of what the robot runs",
    "robust": "a mission in many worlds that differ from the model",
    "balance": "the balance controllers side by side on the dynamic simulator",
}


def register(sub, argv: list[str] | None = None) -> None:
    """Add ``bench``; ``argv`` (the words after ``bench``) picks the one module to import."""
    parser = sub.add_parser(
        "bench", help="benchmarks that compare against peers", formatter_class=formatter
    )
    inner = parser.add_subparsers(dest="bench", metavar="BENCH", parser_class=Parser)
    inner.required = True
    wanted = next((a for a in argv or [] if not a.startswith("-")), None)
    for name, text in BENCHES.items():
        if name == wanted:
            importlib.import_module(f"balancebot.cli.bench.{name}").register(inner)
        else:
            inner.add_parser(name, help=text, add_help=False)
