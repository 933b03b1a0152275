"""interface.strict_json.loads: every number that overflows a float is refused, whether or not
the text takes the quick path (no per-number check when no literal can overflow)."""

from __future__ import annotations

import json

import pytest

from balancebot.errors import BalanceBotError
from balancebot.interface import strict_json


def loads(payload: bytes, max_depth: int = 8):
    return strict_json.loads(payload, what="value", max_bytes=1 << 20, max_depth=max_depth)


@pytest.mark.parametrize(
    "number",
    [
        b"1e999",
        b"-1E+400",
        b"9" * 320 + b".0",
        b"9" * 250 + b".5e80",  # 250 digits and a two-digit exponent: 1e330
        b"0.5e0309",
    ],
)
def test_an_overflowing_number_is_refused(number):
    with pytest.raises(BalanceBotError) as err:
        loads(b'{"rows": [[0.1, 0.2], [' + number + b", 0.3]]}")
    assert "non-finite" in str(err.value)


def test_big_and_tiny_finite_numbers_and_lookalike_strings_pass():
    text = b'[1e99, 1.5e-300, -9.99e307, "e000 and ' + b"7" * 300 + b'"]'
    assert loads(text) == json.loads(text)


def test_depth_counts_arrays_and_objects_not_numbers():
    assert loads(b'{"a": [[1.0, 2.0], {"b": [3]}]}', max_depth=4) == {"a": [[1.0, 2.0], {"b": [3]}]}
    with pytest.raises(BalanceBotError) as err:
        loads(b'{"a": [[1.0, 2.0], {"b": [[3]]}]}', max_depth=4)
    assert "deeper than 4" in str(err.value)
