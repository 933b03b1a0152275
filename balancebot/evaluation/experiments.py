"""The report's impulse experiments (Fig. 5-7) on the simulated rig
(:mod:`balancebot.controller.sim.rig`).

Impulse experiment, exactly. The robot is calibrated (IMU offsets, duty 0) and balances at rest
for ``lead_s`` with all references 0; then, at t = 0:

- on the dynamic plant, a *push*: the plant's state gets an instantaneous kick of ``amplitude``
  in the loop's own variable (pitch: pitch rate, rad/s; velocity: forward speed, m/s; turn: yaw
  rate, rad/s), a true impulse of force or torque, while the references stay 0;
- on the kinematic plant (no body to push), a *set-point pulse*: the linear- or turning-velocity
  command is ``amplitude`` for ``width_s`` (there is no pitch loop there).

The response ``y`` is the true pitch, forward speed or yaw rate from the plant (the report's
Optitrack role), recorded for ``record_s`` from t = 0. With ``y_f`` the mean of its last 0.5 s:

- ``peak``: the extreme of ``y - y_f`` (signed, in the loop's unit: rad, m/s, rad/s);
- ``overshoot``: the largest swing of ``y - y_f`` past zero to the side opposite the peak,
  after the peak, as a fraction of ``|peak|`` (how far the loop overshoots equilibrium on its
  way back; the report's Fig. 6 "overshoot larger than the impulse" is > 1);
- ``settling_time_s``: from t = 0 to the last sample outside ``y_f +- 2 % |peak|`` (the whole
  record if it never settles);
- ``fell``: whether the robot fell (then overshoot and settling are infinite).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from balancebot.controller.control.cascade import CascadeConfig
from balancebot.controller.control.gains import DEFAULT, GainProfile
from balancebot.controller.sim.rig import SimRig
from balancebot.errors import BalanceBotError, ErrorCode

PLANTS: tuple[str, ...] = ("dynamic", "kinematic")
LOOPS: tuple[str, ...] = ("pitch", "velocity", "turn")
SETTLING_BAND = 0.02


@dataclass(frozen=True)
class ImpulseSpec:
    """One impulse: a push (``width_s`` 0) or a set-point pulse, and the record to keep."""

    loop: str
    amplitude: float
    width_s: float
    record_s: float
    lead_s: float = 1.0

    @property
    def kind(self) -> str:
        return "push" if self.width_s == 0.0 else "pulse"


PUSHES: dict[str, ImpulseSpec] = {
    "pitch": ImpulseSpec("pitch", amplitude=2.0, width_s=0.0, record_s=2.0),
    "velocity": ImpulseSpec("velocity", amplitude=0.5, width_s=0.0, record_s=4.0),
    "turn": ImpulseSpec("turn", amplitude=3.0, width_s=0.0, record_s=1.5),
}
"""The dynamic plant's impulses (pitch rate rad/s, speed m/s, yaw rate rad/s)."""

PULSES: dict[str, ImpulseSpec] = {
    "velocity": ImpulseSpec("velocity", amplitude=0.5, width_s=0.2, record_s=2.0),
    "turn": ImpulseSpec("turn", amplitude=3.0, width_s=0.1, record_s=1.5),
}
"""The kinematic plant's set-point pulses (m/s, rad/s for ``width_s`` seconds)."""

_TRUTH_COLUMN = {"pitch": 3, "velocity": 4, "turn": 5}


def default_spec(loop: str, plant: str) -> ImpulseSpec:
    """The documented impulse of ``loop`` on ``plant``."""
    if loop not in LOOPS:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"unknown loop {loop!r}: use one of {LOOPS}", "loop"
        )
    if plant == "kinematic":
        if loop == "pitch":
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST,
                "the kinematic plant has no pitch: use --plant dynamic",
                "plant",
            )
        return PULSES[loop]
    return PUSHES[loop]


@dataclass(frozen=True)
class ImpulseResult:
    """Metrics and the recorded response of one impulse experiment."""

    loop: str
    plant: str
    spec: ImpulseSpec
    overshoot: float
    settling_time_s: float
    peak: float
    fell: bool
    t: tuple[float, ...]
    response: tuple[float, ...]
    reference: tuple[float, ...]

    def to_json(self) -> dict:
        return {
            "ok": not self.fell,
            "loop": self.loop,
            "overshoot": self.overshoot,
            "settling_time_s": self.settling_time_s,
            "peak": self.peak,
            "fell": self.fell,
            "plant": self.plant,
            "impulse": {
                "kind": self.spec.kind,
                "amplitude": self.spec.amplitude,
                "width_s": self.spec.width_s,
                "record_s": self.spec.record_s,
            },
        }


def impulse_metrics(t: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """(overshoot, settling_time_s, peak) of response ``y`` sampled at ``t`` (onset at 0)."""
    final = float(np.mean(y[t >= t[-1] - 0.5]))
    e = y - final
    i_peak = int(np.argmax(np.abs(e)))
    peak = float(e[i_peak])
    if peak == 0.0:
        return 0.0, 0.0, 0.0
    swing = float(np.max(-np.sign(peak) * e[i_peak:]))
    overshoot = max(0.0, swing) / abs(peak)
    outside = np.nonzero(np.abs(e) > SETTLING_BAND * abs(peak))[0]
    settling = float(t[outside[-1]]) if len(outside) else 0.0
    return overshoot, settling, peak


def _kick(rig: SimRig, spec: ImpulseSpec) -> None:
    pushes = {
        "pitch": {"dpitch_rate": spec.amplitude},
        "velocity": {"dv": spec.amplitude},
        "turn": {"dyaw_rate": spec.amplitude},
    }
    rig.plant.push(**pushes[spec.loop])


def run_impulse(
    loop: str,
    plant: str = "dynamic",
    profile: GainProfile = DEFAULT,
    seed: int = 0,
    spec: ImpulseSpec | None = None,
    cascade: CascadeConfig | None = None,
    controller: str = "cascade",
) -> ImpulseResult:
    """Run one impulse experiment and measure it (see the module docstring)."""
    spec = spec if spec is not None else default_spec(loop, plant)
    rig = SimRig(plant, profile, seed=seed, cascade=cascade, controller=controller)
    rig.start()
    for _ in range(round(spec.lead_s / rig.dt)):
        rig.step(0.0, 0.0)
    onset = rig.t
    if spec.kind == "push":
        _kick(rig, spec)
    ts, ys, refs = [], [], []
    column = _TRUTH_COLUMN[spec.loop]
    for k in range(round(spec.record_s / rig.dt)):
        pulse = spec.amplitude if k * rig.dt < spec.width_s - 1e-9 else 0.0
        refs.append(pulse)
        rig.step(pulse if spec.loop == "velocity" else 0.0, pulse if spec.loop == "turn" else 0.0)
        ts.append(rig.t - onset)
        ys.append(rig.trace.truth[-1][column])
        if rig.fallen:
            break
    fell = rig.fallen
    if fell:
        overshoot, settling, peak = math.inf, math.inf, float(np.max(np.abs(ys)))
    else:
        overshoot, settling, peak = impulse_metrics(np.asarray(ts), np.asarray(ys))
    return ImpulseResult(
        spec.loop, plant, spec, overshoot, settling, peak, fell, tuple(ts), tuple(ys), tuple(refs)
    )
