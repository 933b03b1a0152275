"""``balancebot tune``: automatic gain tuning on the dynamic simulator, before/after table."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from balancebot.cli.common import SEED, add_json_flag, bounded_int, emit_json, formatter, info
from balancebot.controller.control.gains import load_profile
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.evaluation.experiments import LOOPS
from balancebot.evaluation.tuning import TUNED_GAINS, gain_value, tune


def register(sub) -> None:
    parser = sub.add_parser(
        "tune",
        help="tune the cascade's gains on the simulator (Nelder-Mead on impulse ITAE)",
        description="Minimise the sum over the pitch, velocity and turn pushes of "
        "ITAE / amplitude (each loop weighted by its starting value), infinite if the robot "
        "falls, by Nelder-Mead over the log-gains of the start profile. Gains that are 0 in "
        "the start stay 0. Prints the gains and the impulse figures before and after.",
        formatter_class=formatter,
    )
    parser.add_argument(
        "--gains",
        default="default",
        metavar="NAME|FILE",
        help="start profile (it must balance the simulator)",
    )
    parser.add_argument(
        "--evaluations",
        type=bounded_int(1, 10_000),
        default=120,
        metavar="N",
        help="cost evaluations (each runs the three pushes)",
    )
    parser.add_argument("--seed", type=SEED, default=0, metavar="N", help="simulator seed")
    parser.add_argument(
        "--quick", action="store_true", help="short records and 6 evaluations (a smoke test)"
    )
    parser.add_argument(
        "--save",
        metavar="FILE.json",
        help="write the tuned profile (load it with --gains FILE.json)",
    )
    add_json_flag(parser)
    parser.set_defaults(func=run)


def _print(result) -> None:
    names = [n for n in TUNED_GAINS if gain_value(result.profile, n) != 0.0]
    start = result.start
    print(f"{'gain':<14}{'before':>12}{'after':>12}")
    for name in names:
        before, after = gain_value(start, name), gain_value(result.profile, name)
        print(f"{name:<14}{before:>12.4g}{after:>12.4g}")
    print(f"\n{'loop':<10}{'':>4}{'ITAE':>10}{'overshoot':>11}{'settling s':>12}")
    for loop in LOOPS:
        for label, ev in (("before", result.before), ("after", result.after)):
            m = ev.to_json()["loops"][loop]
            print(
                f"{loop:<10}{label:>6}{m['itae']:>10.4f}{m['overshoot']:>11.1%}"
                f"{m['settling_time_s']:>12.2f}"
            )
    print(
        f"\ncost {result.before.cost:.4f} -> {result.after.cost:.4f} in "
        f"{result.evaluations} evaluations, {result.wall_time_s:.1f} s"
    )


def run(args: argparse.Namespace) -> int:
    if args.evaluations < 1:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, "--evaluations must be at least 1", "evaluations"
        )
    start = load_profile(args.gains)
    budget = 6 if args.quick else args.evaluations

    def progress(count: int, best: float) -> None:
        if count % 10 == 0:
            info(f"evaluation {count}/{budget}: best cost {best:.4f}")

    result = tune(
        start, max_evaluations=budget, seed=args.seed, quick=args.quick, progress=progress
    )
    if args.save:
        out = Path(args.save)
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps(result.profile.to_json(), indent=2) + "\n")
        except OSError as exc:
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST, f"cannot write {out}: {exc.strerror or exc}", "save"
            ) from None
        info(f"wrote {out}")
    if args.json:
        emit_json(result.to_json())
    else:
        _print(result)
    return 0
