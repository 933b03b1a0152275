"""Hypothesis strategies of the fuzz tests: the shipped scenarios' mappings mutated, and the odd
values and keys that do not belong in them (shared by the loader's and the wire's fuzzers)."""

from __future__ import annotations

import copy
import math

import yaml
from hypothesis import strategies as st

from balancebot.scenario import catalog

SHIPPED = {name: (catalog.scenario_dir() / f"{name}.yaml").read_bytes() for name in catalog.names()}
BASES = {name: yaml.safe_load(text) for name, text in SHIPPED.items()}


# --- values and keys that do not belong ---------------------------------------------------------

SPECIAL_NUMBERS = st.sampled_from(
    [
        math.nan,
        math.inf,
        -math.inf,
        1e308,
        -1e308,
        5e-324,
        -0.0,
        10**400,
        -(10**400),
        2**63,
        2**64 + 1,
        -(2**63) - 1,
    ]
)
ODD_TEXT = st.text(alphabet=st.characters(exclude_categories=()), max_size=24) | st.sampled_from(
    ["", " ", "\x00", "\ufeff", "\u2028", "e\u0301", "😀" * 50, "x" * 3000, "\U0010ffff"]
)


MAX_REPEATED = 1200
"""Longest list a mutation makes: past the loader's limits. Only small lists are repeated, so an
example stays a few megabytes at most."""


def nested(depth: int, leaf: object = 0.0) -> object:
    value = leaf
    for i in range(depth):
        value = [value] if i % 2 else {"k": value}
    return value


JUNK = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.floats(),
    SPECIAL_NUMBERS,
    ODD_TEXT,
    st.binary(max_size=8),
    st.integers(1, 400).map(nested),
    st.integers(0, 1200).map(lambda n: [[0.5, 0.5]] * n),
    st.lists(st.floats() | st.integers() | st.none(), max_size=4),
    st.dictionaries(ODD_TEXT, st.floats() | st.integers(), max_size=3),
)


def mostly(usual: st.SearchStrategy, odd: st.SearchStrategy) -> st.SearchStrategy:
    """``usual`` three times in four, else ``odd`` (``|`` would weigh each of odd's branches
    like ``usual``)."""
    return st.integers(0, 3).flatmap(lambda k: odd if k == 0 else usual)


NUMERIC_JUNK = st.booleans().flatmap(lambda special: SPECIAL_NUMBERS if special else JUNK)
"""Half the time a number no float holds, or none at all: where the crashes hide."""
ODD_KEYS = ODD_TEXT | st.integers() | st.sampled_from([None, True, 1.5, math.nan, (1, 2)])


def containers(value: object, path: tuple = ()) -> list[tuple]:
    """The paths of every mapping and list inside ``value``, the root first."""
    if not isinstance(value, dict | list):
        return []
    found = [path]
    for key, child in value.items() if isinstance(value, dict) else enumerate(value):
        found += containers(child, (*path, key))
    return found


def at(root: object, path: tuple) -> object:
    for key in path:
        root = root[key]
    return root


def pick(draw, items: list) -> object:
    """One of ``items`` by its index: ``sampled_from(items)`` would put the items in the
    strategy's repr, which Hypothesis builds for its statistics (megabytes of document)."""
    return items[draw(st.integers(0, len(items) - 1))]


@st.composite
def mutated_mappings(draw) -> object:
    """A shipped scenario's mapping with one to five random mutations anywhere inside it."""
    data = copy.deepcopy(BASES[draw(st.sampled_from(sorted(BASES)))])
    for _ in range(draw(st.integers(1, 5))):
        places = containers(data)
        if not places:
            break
        node = at(data, pick(draw, places))
        keys = list(node) if isinstance(node, dict) else list(range(len(node)))
        op = draw(st.sampled_from(["replace", "delete", "extra", "wrap", "repeat", "root"]))
        if op == "root":
            data = draw(JUNK) if draw(st.booleans()) else [data]
        elif op == "extra" and isinstance(node, dict):
            node[draw(ODD_KEYS)] = draw(JUNK)
        elif op == "extra":
            node.append(draw(JUNK))
        elif not keys:
            continue
        elif op == "replace":
            node[pick(draw, keys)] = draw(NUMERIC_JUNK)
        elif op == "delete":
            del node[pick(draw, keys)]
        elif op == "wrap":
            key = pick(draw, keys)
            node[key] = pick(draw, [[node[key]], {"value": node[key]}, nested(30)])
        else:  # repeat: long lists, beyond and within the loader's limits (1000 entries)
            key = pick(draw, keys)
            small = isinstance(node[key], list) and len(repr(node[key])) <= 4000
            if small and 0 < len(node[key]) <= MAX_REPEATED // 2:
                times = draw(st.integers(2, MAX_REPEATED // len(node[key])))
                # Copies, not references: a later mutation inside a shared entry would multiply
                # the document at every repeat (a value of 10**15 entries no JSON encoder ends).
                node[key] = [copy.deepcopy(entry) for entry in node[key] * times]
    return data
