"""The hold test's push schedules and the push experiment's bookkeeping."""

from __future__ import annotations

import numpy as np
import pytest

from balancebot.errors import BalanceBotError
from balancebot.evaluation.pushes import HoldOptions, push_schedule, resolve_hold


@pytest.mark.parametrize("seed", range(5))
def test_paced_pushes_keep_their_gaps_and_poisson_ones_average_the_rate(seed):
    paced = push_schedule(HoldOptions(seconds=200.0, rate=0.5, seed=seed))
    gaps = np.diff([0.0] + [t for t, _ in paced])
    assert gaps.min() >= 1.0 and gaps.max() <= 3.0
    assert all(0.2 <= p.impulse_ns <= 0.4 for _, p in paced)
    poisson = push_schedule(HoldOptions(seconds=2000.0, rate=0.5, seed=seed, schedule="poisson"))
    assert len(poisson) == pytest.approx(1000, rel=0.1)
    assert np.diff([t for t, _ in poisson]).min() < 0.5  # bursts the paced schedule never has


def test_no_pushes_at_rate_zero():
    assert push_schedule(HoldOptions(rate=0.0)) == []


def test_unknown_schedule_and_hold_name_their_field():
    with pytest.raises(BalanceBotError) as err:
        push_schedule(HoldOptions(schedule="burst"))
    assert err.value.field == "schedule"
    with pytest.raises(BalanceBotError) as err:
        resolve_hold("tight", "lqr")
    assert err.value.field == "hold"
    assert resolve_hold("auto", "lqr") == "zero" and resolve_hold("auto", "cascade") == "pose"
