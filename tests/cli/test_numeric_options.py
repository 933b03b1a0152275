"""Every numeric option of every subcommand, walked on the real parser: finite and within its
documented range, checked at parse time. A value out of range (inf, -inf, nan, 0, negative,
huge) exits 2 with the option named; one in range parses to itself. Nothing runs."""

from __future__ import annotations

import argparse
import json
import math

import pytest

from balancebot.cli import bench
from balancebot.cli.common import SEED, Bounded, UsageError
from balancebot.cli.main import COMMANDS, build_parser, main
from balancebot.interface.plan_request import MAX_SEED

PROBES = ["inf", "-inf", "nan", "0", "-1", "-0.5", "0.5", "1", "3", "1e300", "1" + "0" * 30]


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _leaves() -> list[tuple[tuple[str, ...], argparse.ArgumentParser]]:
    """(words, parser) of every runnable subcommand, each built as its words would build it."""
    found = []

    def walk(words: tuple[str, ...], parser: argparse.ArgumentParser) -> None:
        children = _subparsers(parser)
        if not children:
            found.append((words, parser))
        for name, child in children.items():
            walk((*words, name), child)

    paths = [(name,) for name in COMMANDS if name != "bench"]
    paths += [("bench", name) for name in bench.BENCHES]
    for path in paths:
        parser = build_parser(list(path))
        for word in path:
            parser = _subparsers(parser)[word]
        walk(path, parser)
    return found


LEAVES = _leaves()
OPTIONS = [
    (words, parser, action)
    for words, parser in LEAVES
    for action in parser._actions
    if action.option_strings and isinstance(action.type, Bounded)
]


def _id(option) -> str:
    words, _, action = option
    return " ".join([*words, action.option_strings[-1]])


def _given(flag: str, text: str, nargs) -> list[str]:
    """The option with ``text`` as its value (every one of its values, for ``nargs=N``)."""
    if isinstance(nargs, int):
        return [flag, *[text] * nargs]
    return [f"{flag}={text}"]


def test_the_walk_reaches_every_subcommand_and_numeric_option():
    names = {" ".join(words) for words, _ in LEAVES}
    assert {"plan", "control", "task", "bench service", "scenario generate", "demo"} <= names
    assert len(OPTIONS) >= 40


@pytest.mark.parametrize(("words", "parser"), LEAVES, ids=[" ".join(w) for w, _ in LEAVES])
def test_no_numeric_option_takes_a_bare_int_or_float(words, parser):
    plain = [a.option_strings for a in parser._actions if a.type in (int, float)]
    assert plain == [], f"{' '.join(words)}: use bounded_int/bounded_float for {plain}"


@pytest.mark.parametrize("option", OPTIONS, ids=_id)
def test_each_value_is_refused_naming_the_option_or_parsed_as_given(option, capsys):
    words, parser, action = option
    bounds = action.type
    flag = action.option_strings[-1]
    defaults = action.default if isinstance(action.default, list | tuple) else [action.default]
    assert all(d is None or bounds.contains(d) for d in defaults), "default out of range"
    assert bounds.range_text in " ".join(parser.format_help().split())  # documented
    for text in PROBES:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if bounds.kind is float:
            fits = bounds.contains(value)
        else:  # an integer option takes integer digits only
            fits = text.lstrip("-").isdigit() and bounds.contains(value)
        if fits:
            try:
                parsed, _ = parser.parse_known_args(_given(flag, text, action.nargs))
            except UsageError as exc:  # a positional missing, say: never this option
                assert flag not in exc.message, exc.message
            else:
                value = getattr(parsed, action.dest)
                parts = value if isinstance(action.nargs, int) else [value]
                assert all(v == bounds.kind(text) for v in parts)
        else:
            argv = [*words, *_given(flag, text, action.nargs), "--json"]
            assert main(argv) == 2, f"{flag}={text} accepted"
            out, err = capsys.readouterr()
            assert flag in err and "Traceback" not in err and len(err.splitlines()) == 1, err
            assert json.loads(out)["error"]["field"] in action.option_strings


def test_the_seed_range_is_the_wires():
    assert SEED.hi == MAX_SEED and SEED.lo == 0
