"""Automatic gain tuning on the simulator (the report's stated future work).

Cost, minimised by Nelder-Mead (scipy) over the logarithms of the tuned PID gains relative to
the starting profile (so every gain keeps its sign and scales freely):

    I_loop = (1 / |A_loop|) integral over the record of t |y(t)| dt     (ITAE, in s^2)
    J = (J_0 / 3) sum over loops (pitch, velocity, turn) of I_loop / I_loop,0

where each loop's impulse experiment on the dynamic plant (``experiments.py``: a push of
amplitude A in pitch rate, speed or yaw rate, references 0) gives the true response ``y``, with
t from the push, and ``I_loop,0`` are the starting profile's values. Each loop counts by its
improvement, so the short pitch and turn responses weigh as much as the slow velocity one;
``J_0 = sum I_loop,0`` scales J to the plain ITAE sum at the start. A fall costs infinity.
The simulator seed is fixed, so the cost is deterministic.
The position and heading loops and the feed-forwards are not tuned here: the pushes do not
exercise them (the feed-forwards are physical constants, see ``gains.py``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import minimize

from balancebot.controller.control.gains import GainProfile
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.evaluation.experiments import (
    LOOPS,
    PUSHES,
    ImpulseResult,
    ImpulseSpec,
    run_impulse,
)

TUNED_GAINS: tuple[str, ...] = (
    "pitch.kp",
    "pitch.ki",
    "pitch.kd",
    "velocity.kp",
    "velocity.ki",
    "velocity.kd",
    "turn.kp",
    "turn.ki",
)


def quick_specs() -> dict[str, ImpulseSpec]:
    """Shorter records for a quick (test) run."""
    return {k: replace(s, record_s=min(s.record_s, 1.5), lead_s=0.3) for k, s in PUSHES.items()}


def itae(result: ImpulseResult) -> float:
    """ITAE of one impulse response over its amplitude (s^2); infinite if it fell."""
    if result.fell:
        return math.inf
    t = np.asarray(result.t)
    err = np.abs(np.asarray(result.response) - np.asarray(result.reference))
    dt = t[1] - t[0] if len(t) > 1 else 0.0
    return float(np.sum(t * err) * dt / abs(result.spec.amplitude))


@dataclass(frozen=True)
class Evaluation:
    """The cost of one profile and the impulse results behind it."""

    cost: float
    results: dict[str, ImpulseResult]

    def to_json(self) -> dict:
        return {
            "cost": self.cost,
            "loops": {
                name: {
                    "itae": itae(r),
                    "overshoot": r.overshoot,
                    "settling_time_s": r.settling_time_s,
                    "peak": r.peak,
                    "fell": r.fell,
                }
                for name, r in self.results.items()
            },
        }


def evaluate(
    profile: GainProfile,
    seed: int = 0,
    specs: dict[str, ImpulseSpec] | None = None,
    weights: dict[str, float] | None = None,
) -> Evaluation:
    """Run the three pushes; the cost is the weighted sum of their ITAE (module docstring)."""
    specs = specs if specs is not None else PUSHES
    results = {}
    for loop in LOOPS:
        results[loop] = run_impulse(loop, "dynamic", profile, seed=seed, spec=specs[loop])
        if results[loop].fell:
            return Evaluation(math.inf, results)
    w = weights if weights is not None else dict.fromkeys(LOOPS, 1.0)
    return Evaluation(sum(w[loop] * itae(r) for loop, r in results.items()), results)


def gain_value(profile: GainProfile, name: str) -> float:
    """A tuned gain by its name in TUNED_GAINS (``loop.key`` or a feed-forward)."""
    if "." in name:
        loop, key = name.split(".")
        return getattr(profile.loop(loop), key)
    return getattr(profile, name)


def _apply(start: GainProfile, tuned: list[str], x: np.ndarray) -> GainProfile:
    profile = start
    for name, scale in zip(tuned, x, strict=True):
        value = gain_value(start, name) * math.exp(float(scale))
        if "." in name:
            loop, key = name.split(".")
            profile = profile.with_loop(loop, replace(profile.loop(loop), **{key: value}))
        else:
            profile = replace(profile, **{name: value})
    return profile


@dataclass(frozen=True)
class TuneResult:
    """Before/after evaluations, the tuned profile and how the search went."""

    start: GainProfile
    before: Evaluation
    after: Evaluation
    profile: GainProfile
    evaluations: int
    wall_time_s: float

    def to_json(self) -> dict:
        return {
            "ok": True,
            "evaluations": self.evaluations,
            "wall_time_s": self.wall_time_s,
            "before": self.before.to_json(),
            "after": self.after.to_json(),
            "start": self.start.to_json(),
            "profile": self.profile.to_json(),
        }


def tune(
    start: GainProfile,
    max_evaluations: int = 120,
    seed: int = 0,
    quick: bool = False,
    progress: Callable[[int, float], None] | None = None,
) -> TuneResult:
    """Nelder-Mead over log-gains from ``start``; gains that are 0 in ``start`` stay 0."""
    began = time.perf_counter()
    specs = quick_specs() if quick else PUSHES
    before = evaluate(start, seed, specs)
    if not math.isfinite(before.cost):
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            f"profile {start.name!r} does not balance the simulator: tuning needs one that does",
            "gains",
        )
    # Each loop's ITAE relative to the start's, so a loop with short responses (pitch, turn)
    # weighs as much as the slow velocity loop.
    weights = {loop: before.cost / (len(LOOPS) * itae(r)) for loop, r in before.results.items()}
    tuned = [name for name in TUNED_GAINS if gain_value(start, name) != 0.0]
    best = {"cost": before.cost, "x": np.zeros(len(tuned))}
    count = [0]

    def cost(x: np.ndarray) -> float:
        count[0] += 1
        value = evaluate(_apply(start, tuned, x), seed, specs, weights).cost
        if value < best["cost"]:
            best.update(cost=value, x=np.array(x))
        if progress is not None:
            progress(count[0], best["cost"])
        return value

    simplex = np.vstack([np.zeros(len(tuned)), 0.4 * np.eye(len(tuned))])
    minimize(
        cost,
        np.zeros(len(tuned)),
        method="Nelder-Mead",
        options={
            "maxfev": max_evaluations,
            "initial_simplex": simplex,
            "xatol": 1e-3,
            "fatol": 1e-4,
        },
    )
    profile = replace(
        _apply(start, tuned, best["x"]),
        name=f"{start.name}-tuned",
        description=f"tuned from {start.name} by balancebot tune (seed {seed})",
    )
    after = evaluate(profile, seed, specs, weights)
    return TuneResult(start, before, after, profile, count[0], time.perf_counter() - began)
