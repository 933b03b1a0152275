"""``balancebot experiment impulse LOOP``: the report's impulse responses (Fig. 5-7), measured."""

from __future__ import annotations

import argparse
from pathlib import Path

from balancebot.cli.common import SEED, Parser, add_json_flag, emit_json, formatter, info
from balancebot.controller.control.gains import load_profile
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.evaluation.experiments import LOOPS, PLANTS, run_impulse
from balancebot.evaluation.plots import plot_impulse


def register(sub) -> None:
    parser = sub.add_parser(
        "experiment", help="controller experiments on the simulator", formatter_class=formatter
    )
    inner = parser.add_subparsers(dest="experiment", metavar="EXPERIMENT", parser_class=Parser)
    inner.required = True
    impulse = inner.add_parser(
        "impulse",
        help="impulse response of one loop: overshoot, settling time, peak",
        description="Balance at rest, then push the robot (dynamic plant: an instantaneous kick "
        "of pitch rate, speed or yaw rate) or pulse the set-point (kinematic plant), and "
        "measure the true response: peak (extreme deviation from the final value), overshoot "
        "(swing past the final value on the other side, as a fraction of the peak) and "
        "settling time (last time outside +-2 % of the peak around the final value).",
        formatter_class=formatter,
    )
    impulse.add_argument("loop", choices=LOOPS, metavar="LOOP", help=" | ".join(LOOPS))
    impulse.add_argument("--plant", choices=PLANTS, default="dynamic", help="simulator")
    impulse.add_argument(
        "--gains",
        default="default",
        metavar="NAME|FILE",
        help="gain profile name or a JSON file from 'balancebot tune --save'",
    )
    impulse.add_argument("--seed", type=SEED, default=0, metavar="N", help="simulator seed")
    impulse.add_argument("--plot", metavar="FILE.png", help="draw the response to this PNG")
    add_json_flag(impulse)
    impulse.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    result = run_impulse(args.loop, args.plant, load_profile(args.gains), seed=args.seed)
    if args.plot:
        out = Path(args.plot)
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            plot_impulse(result, str(out))
        except OSError as exc:
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST, f"cannot write {out}: {exc.strerror or exc}", "plot"
            ) from None
        info(f"wrote {out}")
    if args.json:
        emit_json(result.to_json())
    else:
        spec = result.spec
        print(
            f"{result.loop} {spec.kind} of {spec.amplitude:g} on the {result.plant} plant: "
            f"peak {result.peak:+.4f}, overshoot {result.overshoot:.1%}, settling "
            f"{result.settling_time_s:.2f} s, fell={result.fell}"
        )
    return 3 if result.fell else 0
