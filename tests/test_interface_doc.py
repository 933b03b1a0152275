"""docs/interface.md against the code: the page a public clone has instead of a private draft.

A reference page that drifts from the code is worse than none, so this test reads the page and
holds it to the code in both directions:

- commands: every backticked `balancebot ...` span, and every shell-example line starting with
  ``balancebot``, must name a real (sub)subcommand, real options of it and valid choices of its
  first positional; every subcommand of the parser that ``balancebot.cli.main`` builds must be
  named somewhere;
- options: every backticked option in the section of a command (a heading holding a
  `balancebot ...` span) must be an option of that command, and every option of every command
  must be named in its section; an option named elsewhere must belong to some command;
- error codes: every backticked code in the "Error codes" section must be an ``ErrorCode``
  member and every member must be there; a backticked UPPER_SNAKE word anywhere must be one;
- key expressions: every backticked `NS/...` span must be a key the source builds (found by
  reading the f-strings ``f"{namespace}/..."`` of the package folders, since the modules that
  build them are being moved around) and every such key must be documented.

Plain text is not checked, which is how the page describes features that are only planned.
"""

from __future__ import annotations

import argparse
import re
import tomllib
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest

from balancebot.cli.bench import BENCHES
from balancebot.cli.main import COMMANDS, build_parser
from balancebot.errors import ErrorCode

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "interface.md"
DEFAULT_PACKAGE_DIRS = ("balancebot", "planner_service", "controller", "geometry")
HELP = frozenset({"-h", "--help"})

WORD = re.compile(r"[a-z][a-z0-9-]*(?:\|[a-z][a-z0-9-]*)*")
OPTION = re.compile(r"-{1,2}[A-Za-z][A-Za-z0-9-]*")
SPAN = re.compile(r"`([^`]+)`")
CODE_SPAN = re.compile(r"[A-Z][A-Z0-9_]*")
SNAKE_CODE = re.compile(r"[A-Z][A-Z0-9]*(?:_[A-Z0-9]+)+")
KEY_FSTRING = re.compile(r"""f["']\{([^{}"']*)\}/([^"'\s]+)["']""")
NAMESPACE_EXPR = re.compile(r"namespace|\bns\b", re.IGNORECASE)

Cmd = tuple[str, ...]
"""A command path such as ("bench", "grid")."""


# ----- the page --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Section:
    """A heading and what follows it: its inline spans and the command lines of its examples."""

    heading: str
    spans: tuple[str, ...]
    example_lines: tuple[str, ...]


def split_sections(text: str) -> list[Section]:
    """The page cut at every heading (outside code fences)."""
    sections: list[Section] = []
    heading, prose, examples, fenced = "", [], [], False
    for line in [*text.splitlines(), "# end"]:
        if line.lstrip().startswith("```"):
            fenced = not fenced
        elif fenced:
            examples += _example_command(line)
        elif line.startswith("#"):
            sections.append(Section(heading, spans_of(heading, *prose), tuple(examples)))
            heading, prose, examples = line.lstrip("#").strip(), [], []
        else:
            prose.append(line)
    return sections


def spans_of(*lines: str) -> tuple[str, ...]:
    """The backticked spans of these lines, whitespace collapsed (a span may wrap a line)."""
    return tuple(" ".join(s.split()) for s in SPAN.findall("\n".join(lines)))


def _example_command(line: str) -> list[str]:
    command = line.strip().removeprefix("$ ").split(" #")[0].strip()
    return [command] if command.startswith("balancebot ") else []


def command_spans(section: Section) -> list[str]:
    inline = [s for s in section.spans if s.startswith("balancebot ")]
    return inline + list(section.example_lines)


def _tokens(span: str) -> list[str]:
    """The words after ``balancebot``, without brackets, commas or ellipses around them."""
    words = (w.strip("[](),.") for w in span.split()[1:])
    return [w for w in words if w]


def _option_tokens(tokens: list[str]) -> set[str]:
    return {t.split("=")[0] for t in tokens if OPTION.fullmatch(t.split("=")[0])}


# ----- the code --------------------------------------------------------------------------------


@cache
def parser_for(path: Cmd) -> argparse.ArgumentParser | None:
    """The parser of a command path such as ("bench", "grid"), fully registered, or None."""
    node = build_parser(list(path))
    for word in path:
        node = subcommands(node).get(word)
        if node is None:
            return None
    return node


def subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def option_actions(parser: argparse.ArgumentParser) -> list[frozenset[str]]:
    """The option strings of each option of ``parser`` (help left out)."""
    return [
        frozenset(a.option_strings)
        for a in parser._actions
        if a.option_strings and not set(a.option_strings) <= HELP
    ]


def options_of(parser: argparse.ArgumentParser) -> set[str]:
    return set().union(HELP, *option_actions(parser))


def first_choices(parser: argparse.ArgumentParser) -> tuple[str, ...] | None:
    """The choices of the first positional argument, if it has any."""
    for action in parser._actions:
        if not action.option_strings and not isinstance(action, argparse._SubParsersAction):
            return tuple(action.choices) if action.choices else None
    return None


def all_command_paths() -> list[Cmd]:
    """Every command and subcommand path of the CLI."""
    paths: list[Cmd] = []
    pending: list[Cmd] = [(name,) for name in COMMANDS]
    while pending:
        path = pending.pop(0)
        paths.append(path)
        pending += [(*path, sub) for sub in subcommands(parser_for(path))]
    return paths


def package_dirs() -> list[Path]:
    """The repository folders installed as packages (pyproject's package-dir) and the defaults."""
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    mapped = pyproject.get("tool", {}).get("setuptools", {}).get("package-dir", {})
    names = {str(v).split("/")[0] for v in mapped.values()} | set(DEFAULT_PACKAGE_DIRS)
    return sorted(ROOT / n for n in names if (ROOT / n).is_dir())


def code_keys(sources: list[str]) -> set[str]:
    """Key expressions built as ``f"{namespace}/..."``, written ``NS/...`` with ``*`` for ids."""
    keys = set()
    for text in sources:
        for prefix, rest in KEY_FSTRING.findall(text):
            if NAMESPACE_EXPR.search(prefix):
                keys.add("NS/" + re.sub(r"\{[^{}]*\}", "*", rest))
    return keys


def source_texts() -> list[str]:
    return [p.read_text(encoding="utf-8") for d in package_dirs() for p in sorted(d.rglob("*.py"))]


def doc_key(span: str) -> str:
    return re.sub(r"<[^<>]*>", "*", span)


# ----- the checks: each returns the problems it found -------------------------------------------


def resolve(span: str) -> tuple[list[Cmd], list[str], list[str]]:
    """The command paths a span names, the tokens after them, and the span's problems."""
    tokens = _tokens(span)
    paths: list[Cmd] = [()]
    while tokens and WORD.fullmatch(tokens[0]):
        subs = subcommands(parser_for(paths[0]))
        if not subs:
            break
        unknown = [w for w in tokens[0].split("|") if w not in subs]
        if unknown:
            where = " ".join(("balancebot", *paths[0]))
            return paths, tokens[1:], [f"`{span}`: {where} has no subcommand {unknown[0]!r}"]
        paths = [(*p, w) for p in paths for w in tokens[0].split("|")]
        tokens = tokens[1:]
    return paths, tokens, []


def check_span(span: str) -> list[str]:
    paths, rest, problems = resolve(span)
    for path in paths:
        parser = parser_for(path)
        name = " ".join(("balancebot", *path))
        problems += [
            f"`{span}`: {name} has no option {o}" for o in _option_tokens(rest) - options_of(parser)
        ]
        choices = first_choices(parser)
        if choices and rest and WORD.fullmatch(rest[0]):
            problems += [
                f"`{span}`: {w!r} is not a choice of {name} ({', '.join(choices)})"
                for w in rest[0].split("|")
                if w not in choices
            ]
    return problems


def check_commands(sections: list[Section]) -> list[str]:
    """Named commands exist; every command of the CLI is named."""
    problems, named = [], set()
    for section in sections:
        for span in command_spans(section):
            problems += check_span(span)
            for path in resolve(span)[0]:
                named |= {path[:i] for i in range(1, len(path) + 1)}
    missing = [p for p in all_command_paths() if p not in named]
    return problems + [f"not documented: balancebot {' '.join(p)}" for p in missing]


def section_path(section: Section) -> Cmd | None:
    """The command a section documents: the one its heading names, if it names one."""
    spans = [s for s in spans_of(section.heading) if s.startswith("balancebot ")]
    if not spans:
        return None
    paths, _, problems = resolve(spans[0])
    return paths[0] if len(paths) == 1 and paths[0] and not problems else None


def named_options(section: Section, path: Cmd | None) -> set[str]:
    """Options the section names on their own, plus those of its spans for its own command."""
    alone = [s.split() for s in section.spans if OPTION.match(s)]
    found = set().union(*(_option_tokens(words) for words in alone))
    for span in command_spans(section):
        paths, rest, _ = resolve(span)
        if path is not None and paths == [path]:
            found |= _option_tokens(rest)
    return found


def check_options(sections: list[Section]) -> list[str]:
    """Options named exist; each command's section names every option of that command."""
    problems, documented = [], set()
    every = set().union(*(options_of(parser_for(p)) for p in all_command_paths()))
    for section in sections:
        path = section_path(section)
        named = named_options(section, path)
        known = every if path is None else options_of(parser_for(path))
        where = "any command" if path is None else " ".join(("balancebot", *path))
        problems += [f"{section.heading}: {o} is not an option of {where}" for o in named - known]
        if path is not None:
            documented.add(path)
            problems += _undocumented_options(section, path, named)
    leaves = [p for p in all_command_paths() if option_actions(parser_for(p))]
    problems += [f"no section for balancebot {' '.join(p)}" for p in leaves if p not in documented]
    return problems


def _undocumented_options(section: Section, path: Cmd, named: set[str]) -> list[str]:
    actions = option_actions(parser_for(path))
    return [
        f"{section.heading}: {' / '.join(sorted(a))} is not documented"
        for a in actions
        if not a & named
    ]


def check_codes(sections: list[Section]) -> list[str]:
    """Codes named are ErrorCode members; the Error codes section names every member."""
    members = set(ErrorCode.__members__)
    problems, listed = [], set()
    for section in sections:
        is_table = section.heading.lower() == "error codes"
        pattern = CODE_SPAN if is_table else SNAKE_CODE
        names = {s for s in section.spans if pattern.fullmatch(s)}
        problems += [f"{section.heading}: {n} is not an error code" for n in names - members]
        if is_table:
            listed |= names
    return problems + [f"error code not documented: {c}" for c in sorted(members - listed)]


def check_keys(sections: list[Section], keys: set[str]) -> list[str]:
    """Keys named are built by the code; every key the code builds is named."""
    named = {doc_key(s) for section in sections for s in section.spans if s.startswith("NS/")}
    problems = [f"{k} is not a key expression of the code" for k in sorted(named - keys)]
    return problems + [f"key expression not documented: {k}" for k in sorted(keys - named)]


def all_problems(text: str, keys: set[str]) -> list[str]:
    sections = split_sections(text)
    return (
        check_commands(sections)
        + check_options(sections)
        + check_codes(sections)
        + check_keys(sections, keys)
    )


# ----- the tests -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def doc_text() -> str:
    return DOC.read_text(encoding="utf-8")


@pytest.fixture(scope="module")
def keys() -> set[str]:
    return code_keys(source_texts())


def test_the_keys_are_still_built_the_way_this_test_reads_them(keys: set[str]) -> None:
    assert {"NS/planner/plan", "NS/planner/health", "NS/robot/telemetry"} <= keys


def test_the_parser_walk_sees_every_command_and_bench() -> None:
    assert set(subcommands(parser_for(()))) == set(COMMANDS)
    assert set(subcommands(parser_for(("bench",)))) == set(BENCHES)


def test_commands_match_the_cli(doc_text: str) -> None:
    assert check_commands(split_sections(doc_text)) == []


def test_options_match_each_command(doc_text: str) -> None:
    assert check_options(split_sections(doc_text)) == []


def test_error_codes_match_errorcode(doc_text: str) -> None:
    assert check_codes(split_sections(doc_text)) == []


def test_key_expressions_match_the_code(doc_text: str, keys: set[str]) -> None:
    assert check_keys(split_sections(doc_text), keys) == []


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (("`balancebot plan SCENARIO`", "`balancebot teleport SCENARIO`"), "no subcommand"),
        (("`balancebot bench grid MAP SCEN`", "`balancebot bench disk MAP`"), "no subcommand"),
        (("`balancebot scenario show SCENARIO`", "`balancebot scenario draw X`"), "'draw'"),
        (("`balancebot tune`", "`balancebot tune --warp`"), "no option --warp"),
        (("`--limit N`", "`--limit N`, `--fast`"), "--fast is not an option"),
        (("`--limit N`:", "Rows:"), "--limit is not documented"),
        (("`balancebot task square|line", "`balancebot task square|circle"), "not a choice"),
        (("| `INTERNAL` |", "| `INTERNAL_ERROR` |"), "INTERNAL_ERROR is not an error code"),
        (("| `INTERNAL` |", "| internal |"), "error code not documented: INTERNAL"),
        (("`NS/robot/estop`", "`NS/robot/eject`"), "NS/robot/eject is not a key"),
        (("`NS/planner/health`", "`NS/planner/wellness`"), "not documented: NS/planner/health"),
        (("### `balancebot demo`", "### The demo"), "no section for balancebot demo"),
    ],
)
def test_a_doctored_page_is_caught(
    doc_text: str, keys: set[str], change: tuple[str, str], expected: str
) -> None:
    old, new = change
    assert old in doc_text, f"the page no longer holds {old!r}: update this test"
    problems = all_problems(doc_text.replace(old, new), keys)
    assert any(expected in p for p in problems), problems


def test_a_command_missing_from_the_page_is_caught(doc_text: str, keys: set[str]) -> None:
    kept = [line for line in doc_text.splitlines() if "balancebot router" not in line]
    problems = all_problems("\n".join(kept), keys)
    assert "not documented: balancebot router" in problems
