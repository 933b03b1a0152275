"""Named gain profiles of the cascade (report Table 2 and our own), and their JSON form.

Loop units in the ``default`` profile (SI, as this package's cascade uses them):

- pitch: error in rad -> duty (fraction of full PWM, +-1);
- velocity: error in m/s -> pitch set-point in rad;
- turn: error in rad/s -> differential duty (+ turns left);
- position: along-track distance in m -> linear-velocity reference in m/s;
- heading: heading error in rad -> turning-velocity reference in rad/s;
- turn_feedforward: differential duty per rad/s of reference, added to the turn loop;
- velocity_feedforward: common duty per m/s of reference, added to the pitch loop's output.

The two feed-forwards are ours (the report has none): at a steady speed the motors must
supply their back-EMF, duty = v / (R w_nl) with w_nl = V / K, about 0.65 per m/s here; without
it a P velocity loop settles ~30 % short of its reference or needs a slow integral. Likewise a
steady yaw rate needs a differential duty of about W / (2 R w_nl) = 0.067 per rad/s.

How ``default`` was found on the simulator: the pitch and velocity gains by discrete pole
placement (100 Hz, zero-order hold) on the simulator's linearisation at upright
(``sim.linear.linearize_analytic``; states pitch, speed, pitch rate) at -8, -10 and -60 1/s,
which gives u = 2.76 pitch + 0.34 pitch_rate + 2.76 x 0.82 speed, i.e. pitch kp 2.76, kd 0.34
(on the gyro) and velocity kp 0.82; then checked on the nonlinear simulator against a grid of
+-10 % around it (the shortest pitch and velocity settling of the grid) and against
``balancebot tune``, which lowers its ITAE cost by about 10 % but lengthens the pitch settling
from 0.55 to about 0.9 s, so the pole-placed gains stay. No integrators: the calibration and
the feed-forwards leave no steady error for them, and each one added a slow tail to the
impulse responses. The turn loop is P 0.1 plus the feed-forward. Position (2.5 m/s per m) and
heading (6 rad/s per rad) were set by hand for RTR.

``report-table2`` is the report's Table 2 exactly as printed, in the report hardware's units,
which the report does not state. It is recorded for reference and comparison, not expected to
suit this SI cascade. Measured on the simulator: its pitch and velocity gains (3.0/20/0.15 and
0.1/0/0.005) happen to balance it, so the report's pitch loop was most likely rad -> duty as
here; its turning gain of 7.0e3 (and heading gain of 8.0e-5) cannot be rad/s -> duty: at rest
the turn loop bangs between full duties (and with encoder turn rates the robot spins).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from pathlib import Path

from balancebot.controller.control.pid import PidGains
from balancebot.errors import BalanceBotError, ErrorCode

LOOPS: tuple[str, ...] = ("pitch", "velocity", "turn", "position", "heading")


@dataclass(frozen=True)
class GainProfile:
    """Gains of all five loops of report Fig. 1 (units in the module docstring)."""

    name: str
    description: str
    pitch: PidGains
    velocity: PidGains
    turn: PidGains
    position: PidGains
    heading: PidGains
    turn_feedforward: float = 0.0
    velocity_feedforward: float = 0.0
    si_units: bool = True

    def loop(self, name: str) -> PidGains:
        if name not in LOOPS:
            raise KeyError(name)
        return getattr(self, name)

    def with_loop(self, name: str, gains: PidGains) -> GainProfile:
        if name not in LOOPS:
            raise KeyError(name)
        return replace(self, **{name: gains})

    def to_json(self) -> dict:
        obj: dict = {
            "name": self.name,
            "description": self.description,
            "si_units": self.si_units,
            "turn_feedforward": self.turn_feedforward,
            "velocity_feedforward": self.velocity_feedforward,
        }
        for name in LOOPS:
            obj[name] = self.loop(name).to_json()
        return obj


REPORT_TABLE2 = GainProfile(
    name="report-table2",
    description="Report Table 2 as printed, in the report hardware's (unstated) units: "
    "recorded for reference; its turning gains are not rad/s -> duty.",
    pitch=PidGains(kp=3.0, ki=20.0, kd=0.15),
    velocity=PidGains(kp=0.1, ki=0.0, kd=5.0e-3),
    turn=PidGains(kp=7.0e3, ki=0.0, kd=6.0e2),
    position=PidGains(kp=1.0, ki=0.0, kd=0.01),
    heading=PidGains(kp=8.0e-5, ki=0.0, kd=1.0e-6),
    si_units=False,
)

DEFAULT = GainProfile(
    name="default",
    description="Pole placement on the simulator's linearisation, checked on the nonlinear "
    "simulator (SI units; see the module docstring).",
    pitch=PidGains(kp=2.76, ki=0.0, kd=0.34, output_limit=1.0),
    velocity=PidGains(kp=0.82, ki=0.0, kd=0.0, output_limit=0.35),
    turn=PidGains(kp=0.1, ki=0.0, kd=0.0, output_limit=0.5),
    position=PidGains(kp=2.5, ki=0.0, kd=0.0, output_limit=1.0),
    heading=PidGains(kp=6.0, ki=0.0, kd=0.0, output_limit=3.0),
    turn_feedforward=0.067,
    velocity_feedforward=0.65,
)

PROFILES: dict[str, GainProfile] = {p.name: p for p in (DEFAULT, REPORT_TABLE2)}


def _gains_from_json(obj: dict, field: str) -> PidGains:
    known = set(PidGains.__dataclass_fields__)
    unknown = set(obj) - known
    if unknown:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"unknown gain keys {sorted(unknown)}", field
        )
    values = {}
    for key, value in obj.items():
        number = math.inf if value is None else value
        if not isinstance(number, int | float) or math.isnan(number):
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST, "gains must be numbers", f"{field}.{key}"
            )
        values[key] = float(number)
    return PidGains(**values)


def profile_from_json(obj: dict) -> GainProfile:
    """A profile from :meth:`GainProfile.to_json` output (``null`` limits read as infinite)."""
    try:
        loops = {name: _gains_from_json(obj[name], name) for name in LOOPS}
    except KeyError as exc:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"gain file lacks loop {exc}", str(exc.args[0])
        ) from None
    return GainProfile(
        name=str(obj.get("name", "custom")),
        description=str(obj.get("description", "")),
        turn_feedforward=float(obj.get("turn_feedforward", 0.0)),
        velocity_feedforward=float(obj.get("velocity_feedforward", 0.0)),
        si_units=bool(obj.get("si_units", True)),
        **loops,
    )


def load_profile(ref: str) -> GainProfile:
    """A profile by name (``default``, ``report-table2``) or from a JSON file (``tune --save``)."""
    if ref in PROFILES:
        return PROFILES[ref]
    path = Path(ref)
    if not path.is_file():
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            f"unknown gain profile {ref!r}: use one of {sorted(PROFILES)} or a JSON file",
            "gains",
        )
    try:
        obj = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"cannot read {ref}: {exc}", "gains"
        ) from None
    if isinstance(obj, dict) and "profile" in obj:
        obj = obj["profile"]
    if not isinstance(obj, dict):
        raise BalanceBotError.of(ErrorCode.INVALID_REQUEST, f"{ref}: not a gain profile", "gains")
    return profile_from_json(obj)
