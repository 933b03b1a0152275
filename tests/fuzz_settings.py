"""Hypothesis profiles of the fuzz tests, and a hard per-example time limit.

Two profiles, chosen by the environment:

- ``fuzz-ci`` (the default, ``make test``): a few hundred cases in all, derandomised so a CI run
  is reproducible;
- ``fuzz`` (``BALANCEBOT_FUZZ=1``, ``make fuzz``): at least 10,000 cases in all, random, with
  Hypothesis's example database so a failure found once is replayed first next time.

Each fuzz test takes a share of the profile's total (:func:`fuzz_settings`); the shares of all
fuzz tests add up to one (:data:`SHARES`). The profiles are registered under their names but never
loaded globally: the other test files use conftest.py's profile.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
from datetime import timedelta

from hypothesis import HealthCheck, settings

FUZZ = os.environ.get("BALANCEBOT_FUZZ") == "1"
PROFILE = "fuzz" if FUZZ else "fuzz-ci"
TOTAL_CASES = {"fuzz-ci": 400, "fuzz": 12_000}
"""Examples run by all fuzz tests together, per profile."""
DEADLINE = {"fuzz-ci": timedelta(seconds=2), "fuzz": timedelta(seconds=5)}
"""Hypothesis's per-example deadline: generous, the machine is shared; a hang is caught by
:func:`hard_deadline` instead."""
HARD_DEADLINE_S = 20.0
"""Seconds after which one example counts as hung and is interrupted."""

SHARES = {
    "loader_mapping": 0.24,
    "loader_text": 0.24,
    "loader_file_bytes": 0.07,
    "wire_bytes": 0.12,
    "wire_text": 0.12,
    "wire_objects": 0.21,
}
"""Each fuzz test's share of the profile's cases (they add up to 1)."""

_COMMON = {
    "suppress_health_check": (HealthCheck.too_slow, HealthCheck.data_too_large),
    "print_blob": True,
}
# Parent: Hypothesis's own defaults, not whatever profile conftest.py has loaded by then.
settings.register_profile(
    "fuzz-ci",
    parent=settings.get_profile("default"),
    max_examples=TOTAL_CASES["fuzz-ci"],
    deadline=DEADLINE["fuzz-ci"],
    derandomize=True,
    database=None,
    **_COMMON,
)
settings.register_profile(
    "fuzz",
    parent=settings.get_profile("default"),
    max_examples=TOTAL_CASES["fuzz"],
    deadline=DEADLINE["fuzz"],
    **_COMMON,
)


def cases(name: str) -> int:
    """How many examples the fuzz test ``name`` runs under the current profile."""
    return max(1, math.ceil(SHARES[name] * TOTAL_CASES[PROFILE]))


def fuzz_settings(name: str) -> settings:
    """The settings of the fuzz test ``name``: the current profile with its share of cases."""
    return settings(settings.get_profile(PROFILE), max_examples=cases(name))


class Hung(AssertionError):
    """One example ran past :data:`HARD_DEADLINE_S`."""


@contextlib.contextmanager
def hard_deadline(seconds: float = HARD_DEADLINE_S):
    """Interrupt the block with :class:`Hung` after ``seconds`` of wall time (main thread only).

    Hypothesis's own deadline only measures an example after it returns; this turns a hang
    into a failure that names the input.
    """

    def expire(_signum, _frame):
        raise Hung(f"one example ran for more than {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)
