"""The LQR beside the cascade: its shipped gains, its safety rules and what it does on the
dynamic simulator (deterministic, so the figures are qualities, not timings)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from balancebot.controller.control.cascade import ControllerState
from balancebot.controller.control.lqr import (
    LQR_GAINS_FILE,
    LqrController,
    load_lqr_profile,
    lqr_profile_from_json,
    make_controller,
)
from balancebot.controller.control.lqr_design import design, reduced_model
from balancebot.controller.sensors import Sensors
from balancebot.controller.sim.rig import SimRig
from balancebot.errors import BalanceBotError
from balancebot.evaluation.pushes import PushSpec, push_response
from balancebot.model.params import default_robot


def test_the_shipped_gain_profile_is_a_fresh_design():
    """Change the model or the weights and this fails until the file is regenerated."""
    shipped = json.loads(LQR_GAINS_FILE.read_text())
    fresh = design().to_json()
    assert shipped.keys() == fresh.keys()
    numbers = ("gain", "feedforward", "drive_gain", "speed_observer", "recovery")
    for key in ("gain", "feedforward", "drive_gain"):
        np.testing.assert_allclose(shipped[key], fresh[key], rtol=1e-9, atol=1e-12)
    for key in ("transition", "input", "gain"):
        np.testing.assert_allclose(
            shipped["speed_observer"][key], fresh["speed_observer"][key], rtol=1e-9, atol=1e-12
        )
    np.testing.assert_allclose(shipped["recovery"]["gain"], fresh["recovery"]["gain"], rtol=1e-9)
    assert {k: v for k, v in shipped["recovery"].items() if k != "gain"} == {
        k: v for k, v in fresh["recovery"].items() if k != "gain"
    }
    assert {k: v for k, v in shipped.items() if k not in numbers} == {
        k: v for k, v in fresh.items() if k not in numbers
    }


def test_the_hold_poles_are_where_the_design_puts_them():
    """The common row's longitudinal gains place HOLD_POLES on the discrete model (with the
    position's integral); the whole seven-state loop, yaw included, is stable."""
    import control

    from balancebot.controller.control.lqr_design import HOLD_POLES, HOLD_STATES

    a, b = reduced_model(default_robot())
    profile = design()
    n, dt = a.shape[0], 1.0 / profile.rate_hz
    discrete = control.c2d(control.ss(a, b, np.eye(n), np.zeros((n, 2))), dt, "zoh")
    aug_a = np.zeros((n + 1, n + 1))
    aug_a[:n, :n] = discrete.A
    aug_a[n, 0], aug_a[n, n] = dt, 1.0
    aug_b = np.vstack([discrete.B, np.zeros((1, 2))])
    lon = list(HOLD_STATES)
    k = np.asarray(profile.gain)
    closed = aug_a[np.ix_(lon, lon)] - aug_b[lon, :1] @ k[:1, lon]
    np.testing.assert_allclose(
        np.sort(np.linalg.eigvals(closed).real),
        np.sort(np.exp(np.array(HOLD_POLES) * dt)),
        atol=1e-6,
    )
    assert max(abs(np.linalg.eigvals(aug_a - aug_b @ k))) < 1.0


def test_the_design_stabilises_the_discrete_model():
    import control

    a, b = reduced_model(default_robot())
    profile = design()
    n, dt = a.shape[0], 1.0 / profile.rate_hz
    discrete = control.c2d(control.ss(a, b, np.eye(n), np.zeros((n, 2))), dt, "zoh")
    aug_a = np.zeros((n + 1, n + 1))
    aug_a[:n, :n] = discrete.A
    aug_a[n, 0], aug_a[n, n] = dt, 1.0
    aug_b = np.vstack([discrete.B, np.zeros((1, 2))])
    closed = aug_a - aug_b @ np.asarray(profile.gain)
    assert max(abs(np.linalg.eigvals(closed))) < 1.0
    assert max(abs(np.linalg.eigvals(aug_a))) > 1.0  # upright is unstable without it


def test_the_feedforward_holds_a_steady_speed_on_the_linear_model():
    a, b = reduced_model(default_robot())
    profile = design()
    u = np.asarray(profile.feedforward) @ np.array([0.5, 0.0])
    s = np.zeros(6)
    s[1], s[2] = profile.lean_per_speed * 0.5, 0.5
    np.testing.assert_allclose((a @ s + b @ u)[[2, 3, 5]], 0.0, atol=1e-9)


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"controller": "cascade"}, "controller"),
        ({"gain": [[1.0] * 7]}, "gain"),
        ({"gain": [[1.0] * 7, [math.nan] * 7]}, "gain"),
        ({"rate_hz": 0}, "rate_hz"),
        ({"state": ["pitch"]}, "state"),
        ({"speed_observer": {"inputs": ["pitch"]}}, "speed_observer"),
        (
            {
                "speed_observer": {
                    "inputs": ["pitch", "pitch_rate", "turn_rate", "common", "differential"],
                    "transition": [[1.0]],
                }
            },
            "speed_observer",
        ),
        (
            {
                "recovery": {
                    "gain": [[0.0] * 7] * 2,
                    "after_periods": 0,
                    "calm_pitch_rad": 0.1,
                    "calm_rate_rad_s": 1.0,
                    "calm_speed_mps": 0.1,
                    "blend_periods": 5,
                }
            },
            "recovery",
        ),
        (
            {
                "recovery": {
                    "gain": [[0.0] * 7] * 2,
                    "after_periods": 7,
                    "calm_pitch_rad": -1,
                    "calm_rate_rad_s": 1.0,
                    "calm_speed_mps": 0.1,
                    "blend_periods": 5,
                }
            },
            "recovery",
        ),
    ],
)
def test_a_bad_gain_profile_names_its_field(change, field):
    obj = {**json.loads(LQR_GAINS_FILE.read_text()), **change}
    with pytest.raises(BalanceBotError) as err:
        lqr_profile_from_json(obj)
    assert err.value.field == field


def test_gains_for_another_rate_are_refused():
    from dataclasses import replace

    from balancebot.controller.control.cascade import CascadeConfig

    with pytest.raises(BalanceBotError, match="Hz"):
        LqrController(load_lqr_profile(), config=replace(CascadeConfig(), rate_hz=200.0))


def test_an_unknown_controller_is_refused():
    with pytest.raises(BalanceBotError) as err:
        make_controller("pid")
    assert err.value.field == "controller"


def _upright(k: int, pitch: float = 0.0, counts: int = 0) -> Sensors:
    return Sensors(k * 0.01, counts, counts, math.pi + pitch, 0.0, 0.0, 0.0, 0.0, 9.81)


def test_tip_over_estop_and_bad_data_latch_as_in_the_cascade():
    controller = LqrController()
    for k in range(10):
        controller.step(_upright(k))
    assert controller.state is ControllerState.ARMED
    controller.step(_upright(10, pitch=1.0))
    assert controller.state is ControllerState.FALLEN
    assert controller.step(_upright(11)).left == 0.0
    controller.reset()
    for k in range(5):
        controller.step(_upright(k))
    controller.estop()
    assert (
        controller.step(_upright(6)).right == 0.0 and controller.state is ControllerState.DISARMED
    )
    controller.reset()
    controller.step(_upright(0))
    controller.step(_upright(1), v_ref=math.nan)
    assert controller.state is ControllerState.DISARMED


def test_saturation_and_anti_windup_bound_the_duty_and_the_integral():
    """Held 1 m off its reference (encoders say so), the duties stay within +-1 and the
    integral within its limit; the position error is leashed."""
    controller = LqrController()
    for k in range(5):
        controller.step(_upright(k))
    far = int(1.0 / (math.pi * 0.08006) * 979.2)
    for k in range(5, 400):
        duty = controller.step(_upright(k, counts=far))
        assert abs(duty.left) <= 1.0 and abs(duty.right) <= 1.0
        assert abs(duty.left) + abs(duty.right) <= 2.0
    s = controller.state_vector
    assert abs(s[0]) <= controller.lqr.position_leash_m + 1e-12
    assert abs(s[-1]) <= controller.lqr.integral_limit + 1e-12


def test_the_lqr_balances_quietly_at_rest():
    """No chattering: at rest the duties barely move (a first design banged +-1 at 100 Hz)."""
    rig = SimRig("dynamic", controller="lqr")
    rig.start()
    for _ in range(300):
        rig.step(0.0, 0.0)
    duty = np.asarray(rig.trace.duty[-200:])
    assert not rig.fallen
    assert duty.std(axis=0).max() < 0.05


def test_the_lqr_comes_back_to_its_mark_after_a_push():
    """Integral action on position: pushed 0.3 N s at the CoM, it returns within 1 cm."""
    response = push_response(PushSpec(0.3, 0.0844, 0.0), controller="lqr", record_s=4.0)
    assert response.survived
    assert response.max_distance_m > 0.03
    assert response.position_recovery_s < 4.0


def test_the_lqr_survives_a_push_that_fells_the_cascade():
    push = PushSpec(1.2, 0.0844, 0.0)
    assert not push_response(push, controller="cascade", record=False).survived
    assert push_response(push, controller="lqr", record=False).survived


def test_the_lqr_follows_a_speed_and_a_turn():
    rig = SimRig("dynamic", controller="lqr", record=True)
    rig.start()
    for _ in range(300):
        rig.step(0.4, 1.0)
    truth = np.asarray(rig.trace.truth[-50:])
    assert truth[:, 4].mean() == pytest.approx(0.4, abs=0.02)
    assert truth[:, 5].mean() == pytest.approx(1.0, abs=0.05)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_speed_step_settles_without_overshoot(seed):
    """The drive gains: a 0.5 m/s step of v_ref settles in 0.6 s, overshooting under 10 %,
    whatever the noise (the drive law on the low-passed speed settled in 0.44 s for seed 0
    and in 2.4-3.0 s for the others: its speed noise crossed the 2 % band)."""
    from balancebot.evaluation.pushes import velocity_step

    step = velocity_step(0.5, controller="lqr", seed=seed)
    assert not step.fell
    assert step.settling_time_s <= 0.6 and step.overshoot <= 0.10
    assert step.final_mps == pytest.approx(0.5, abs=0.02)


@pytest.mark.parametrize("seed", [0, 1])
def test_a_pitch_impulse_settles_within_0_4_s(seed):
    """Issue 27's target, on the dynamic simulator (the LQR on its low-passed speed: 1.48 s)."""
    from balancebot.evaluation.experiments import run_impulse

    result = run_impulse("pitch", controller="lqr", seed=seed)
    assert not result.fell
    assert result.settling_time_s <= 0.4


def test_the_speed_observer_follows_a_shove_better_than_the_low_pass():
    """After a 0.3 N s push the observer's speed is nearer the true speed than the cascade's
    low-passed one (no lag, no encoder-count steps)."""
    rig = SimRig("dynamic", controller="lqr", record=False)
    rig.start()
    for _ in range(100):
        rig.step(0.0, 0.0)
    rig.plant.apply_push(0.3, 0.0844, 0.0)
    observed, filtered = [], []
    for _ in range(100):
        rig.step(0.0, 0.0)
        truth = rig.truth.v
        observed.append(rig.controller.state_vector[2] - truth)
        filtered.append(rig.controller.v - truth)
    rms = [float(np.sqrt(np.mean(np.square(e)))) for e in (observed, filtered)]
    assert rms[0] < 0.5 * rms[1]


def test_a_saturating_shove_hands_over_to_the_recovery_gains_and_back():
    """1.4 N s at the CoM saturates the hold's fast gains: the recovery gains take over, the
    robot survives and the fast gains are back once it is calm. Without the recovery the
    fast gains alone fall."""
    from dataclasses import replace

    profile = load_lqr_profile()

    def shove(lqr) -> tuple[bool, bool, float]:
        rig = SimRig("dynamic", controller="lqr", record=False)
        rig.controller = LqrController(lqr, rig.controller.geometry, rig.controller.config)
        rig.start()
        for _ in range(100):
            rig.step(0.0, 0.0)
        rig.plant.apply_push(1.4, 0.0844, 0.0)
        recovered = False
        for _ in range(400):
            rig.step(0.0, 0.0)
            recovered |= rig.controller.recovering
            if rig.fallen:
                break
        return rig.fallen, recovered, rig.controller._blend

    fell, recovered, blend = shove(profile)
    assert not fell and recovered and blend == 1.0
    fell, recovered, _ = shove(replace(profile, recovery=None))
    assert fell and not recovered


def test_after_driving_it_holds_where_v_ref_returned_to_zero():
    rig = SimRig("dynamic", controller="lqr", record=False)
    rig.start()
    for _ in range(100):
        rig.step(0.3, 0.0)
    assert rig.controller.mode == "drive"
    rig.step(0.0, 0.0)
    mark = rig.truth.x
    assert rig.controller.mode == "hold"
    for _ in range(300):
        rig.step(0.0, 0.0)
    assert abs(rig.truth.x - mark) < 0.02  # back at the mark, by its integral action
    assert abs(rig.truth.v) < 0.01
