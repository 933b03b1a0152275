"""The least excursion any controller could hold a shove to (a linear programme on the design
model): a lower bound on the hold test, so the controllers' figures must lie above it."""

from __future__ import annotations

import pytest

from balancebot.evaluation.push_bound import least_excursion
from balancebot.evaluation.pushes import PushSpec, push_response


def test_the_bound_grows_with_the_shove():
    small, large = least_excursion([(0.0, 0.3)]), least_excursion([(0.0, 0.56)])
    assert 0.0 < small < large


@pytest.mark.parametrize("controller", ["cascade", "lqr"])
def test_no_controller_beats_the_bound(controller):
    """Relation: the simulator's robot, with either controller, goes at least as far."""
    response = push_response(PushSpec(0.3, 0.0844, 0.0), controller=controller, record_s=2.0)
    assert response.survived
    assert response.max_distance_m >= least_excursion([(0.0, 0.3)])


def test_the_poisson_bursts_leave_less_than_a_centimetre_of_the_10_cm():
    """The hold test's Poisson schedule brings bursts of about 0.6 N s forward (seed 0: 0.56
    at once; seed 9: 0.27 and 0.36, 0.02 s apart): even knowing them in advance, at full duty,
    the robot leaves its mark by more than 9 cm; a single shove of 0.63 N s cannot be held
    within 10 cm at all."""
    assert least_excursion([(0.0, 0.56)]) > 0.09
    assert 0.09 < least_excursion([(0.0, 0.27), (0.02, 0.36)]) < 0.10
    assert least_excursion([(0.0, 0.63)]) > 0.10


def test_a_push_outside_the_horizon_is_refused():
    with pytest.raises(ValueError, match="horizon"):
        least_excursion([(3.0, 0.3)], horizon_s=2.0)
