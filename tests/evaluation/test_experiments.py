"""Impulse metrics on analytic signals, each impulse experiment, tuning, and their CLI."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from balancebot.cli.main import main
from balancebot.controller.control.gains import DEFAULT
from balancebot.evaluation.experiments import LOOPS, PUSHES, impulse_metrics, run_impulse
from balancebot.evaluation.tuning import evaluate, itae, quick_specs, tune

DOCUMENTED_KEYS = {"ok", "loop", "overshoot", "settling_time_s", "peak", "fell", "plant"}


def test_metrics_of_a_damped_cosine():
    # y = exp(-a t) cos(w t) swings furthest past zero where tan(w t) = -a / w, that is at
    # t = (pi - phi) / w with phi = atan(a / w), where y = -exp(-a t) cos(phi).
    a, w = 2.0, 10.0
    t = np.arange(0.0, 20.0, 0.001)
    y = np.exp(-a * t) * np.cos(w * t)
    overshoot, settling, peak = impulse_metrics(t, y)
    assert peak == pytest.approx(1.0)
    phi = math.atan(a / w)
    assert overshoot == pytest.approx(math.exp(-a * (math.pi - phi) / w) * math.cos(phi), rel=1e-4)
    # The envelope falls under 2 % at ln(50) / a; the last excursion is just before.
    assert math.log(50) / a - 2 * math.pi / w < settling <= math.log(50) / a


def test_metrics_of_a_first_order_decay_with_an_offset():
    t = np.arange(0.0, 10.0, 0.001)
    y = 0.3 - 0.5 * np.exp(-t / 0.2)
    overshoot, settling, peak = impulse_metrics(t, y)
    assert peak == pytest.approx(-0.5, rel=1e-3)
    assert overshoot == 0.0
    assert settling == pytest.approx(0.2 * math.log(50), abs=0.002)


@pytest.mark.parametrize("loop", ["pitch", "velocity", "turn"])
def test_each_push_is_caught_and_settles(loop):
    result = run_impulse(loop, "dynamic", DEFAULT, seed=0)
    assert not result.fell
    assert math.isfinite(result.settling_time_s)
    assert result.settling_time_s < result.spec.record_s - 0.5
    assert 0.0 <= result.overshoot < 0.5
    assert abs(result.peak) > 0.0
    assert set(result.to_json()) >= DOCUMENTED_KEYS


@pytest.mark.parametrize("loop", ["velocity", "turn"])
def test_kinematic_pulses_follow_the_plant_lag(loop):
    result = run_impulse(loop, "kinematic", DEFAULT, seed=0)
    spec = result.spec
    lag = 0.1  # the kinematic plant's velocity time constant
    expected_peak = spec.amplitude * (1.0 - math.exp(-spec.width_s / lag))
    assert result.peak == pytest.approx(expected_peak, rel=0.05)
    assert result.overshoot < 0.01


def test_itae_is_infinite_for_a_fall_and_positive_otherwise():
    caught = run_impulse("turn", "dynamic", DEFAULT, seed=0)
    assert not caught.fell and 0.0 < itae(caught) < math.inf
    # A kick of 15 rad/s in pitch rate, which no balancer recovers from (8 rad/s it does).
    kick = dataclasses.replace(PUSHES["pitch"], amplitude=15.0)
    fallen = run_impulse("pitch", "dynamic", DEFAULT, seed=0, spec=kick)
    assert fallen.fell and itae(fallen) == math.inf


def test_quick_tuning_improves_a_detuned_profile_and_reports_what_it_returns():
    # The pitch loop's damping halved: the search's first steps (each gain scaled by e^0.4 in
    # turn, pitch.kd third) find a strictly better profile.
    pitch = DEFAULT.loop("pitch")
    start = DEFAULT.with_loop("pitch", dataclasses.replace(pitch, kd=0.5 * pitch.kd))
    result = tune(start, max_evaluations=4, quick=True)
    assert result.after.cost < result.before.cost
    assert result.profile.loop("pitch").kd > start.loop("pitch").kd
    # The cost reported is the returned profile's, measured afresh (the weights are the
    # start's ITAE per loop, so at the start the weighted cost is the plain one).
    weights = {
        loop: result.before.cost / (len(LOOPS) * itae(r))
        for loop, r in result.before.results.items()
    }
    again = evaluate(result.profile, 0, quick_specs(), weights)
    assert again.cost == pytest.approx(result.after.cost, rel=1e-12)
    assert result.evaluations >= 4 and result.profile.name == f"{start.name}-tuned"


def test_experiment_cli_json(capsys, tmp_path):
    plot = tmp_path / "turn.png"
    assert main(["experiment", "impulse", "turn", "--json", "--plot", str(plot)]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert set(obj) >= DOCUMENTED_KEYS
    assert obj["ok"] is True and obj["loop"] == "turn" and obj["plant"] == "dynamic"
    assert obj["impulse"]["amplitude"] == PUSHES["turn"].amplitude
    assert plot.stat().st_size > 0


def test_experiment_cli_rejects_pitch_on_the_kinematic_plant(capsys):
    assert main(["experiment", "impulse", "pitch", "--plant", "kinematic", "--json"]) == 2
    obj = json.loads(capsys.readouterr().out)
    assert obj["ok"] is False and obj["error"]["field"] == "plant"


def test_tune_cli_quick_saves_a_loadable_profile(capsys, tmp_path):
    saved = tmp_path / "tuned.json"
    assert main(["tune", "--quick", "--json", "--save", str(saved)]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert obj["ok"] is True
    assert obj["after"]["cost"] <= obj["before"]["cost"]
    assert main(["experiment", "impulse", "turn", "--gains", str(saved), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ok"] is True


def test_a_robot_that_falls_while_calibrating_ends_the_start_instead_of_hanging():
    """Rig.start() waited for a gyro calibration that a fallen controller never finishes."""
    import threading

    from balancebot.controller.control.pid import PidGains
    from balancebot.controller.sim.rig import SimRig

    unstable = DEFAULT.with_loop("pitch", PidGains(kp=-2.76, kd=-0.34, output_limit=1.0))
    rig = SimRig("dynamic", unstable)
    started = threading.Thread(target=rig.start, daemon=True)
    started.start()
    started.join(timeout=30.0)
    assert not started.is_alive()
    assert rig.fallen and not rig.plant.armed
