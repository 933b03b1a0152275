"""``balancebot experiment impulse LOOP``: the report's impulse responses (Fig. 5-7), measured;
``balancebot experiment push``: the largest push survived and the recovery from one."""

from __future__ import annotations

import argparse
from pathlib import Path

from balancebot.cli.common import (
    SEED,
    Parser,
    add_controller_argument,
    add_json_flag,
    bounded_float,
    emit_json,
    formatter,
    info,
)
from balancebot.controller.control.gains import load_profile
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.evaluation.experiments import LOOPS, PLANTS, run_impulse
from balancebot.evaluation.plots import plot_impulse
from balancebot.evaluation.pushes import HOLDS, resolve_hold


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
    add_controller_argument(impulse)
    impulse.add_argument("--seed", type=SEED, default=0, metavar="N", help="simulator seed")
    impulse.add_argument("--plot", metavar="FILE.png", help="draw the response to this PNG")
    add_json_flag(impulse)
    impulse.set_defaults(func=run)
    _register_push(inner)


def _register_push(inner) -> None:
    push = inner.add_parser(
        "push",
        help="the largest push survived, and the recovery from one",
        description="On the dynamic simulator the robot holds its mark; a horizontal impulse "
        "at --height above the axle, --direction from its heading, pushes it. Bisection "
        "(to --tolerance N s) finds the largest impulse it survives; one push of --impulse "
        "is recorded for the pitch and position recovery times (the last time |pitch| is "
        "above 0.01 rad, and the distance from the mark above 1 cm).",
        formatter_class=formatter,
    )
    add_controller_argument(push)
    push.add_argument(
        "--impulse",
        type=bounded_float(0.0, 10.0),
        default=0.3,
        metavar="NS",
        help="the push recorded for the recovery times, N s",
    )
    push.add_argument(
        "--height",
        type=bounded_float(0.0, 1.0),
        default=0.0844,
        metavar="M",
        help="height of the push above the axle, m (default: the centre of mass)",
    )
    push.add_argument(
        "--direction",
        type=bounded_float(-10.0, 10.0),
        default=0.0,
        metavar="RAD",
        help="direction from the heading, rad (0 forward, pi/2 to the left)",
    )
    push.add_argument(
        "--tolerance",
        type=bounded_float(0.001, 1.0),
        default=0.01,
        metavar="NS",
        help="bisection tolerance, N s",
    )
    push.add_argument(
        "--hold",
        choices=HOLDS,
        default="auto",
        help="how the mark is held: pose (the runner's position loop), zero (references "
        "zero), auto (zero for lqr, pose for cascade)",
    )
    push.add_argument("--seed", type=SEED, default=0, metavar="N", help="simulator seed")
    push.add_argument("--plot", metavar="FILE.png", help="draw pitch and distance to this PNG")
    add_json_flag(push)
    push.set_defaults(func=run_push)


def _write_plot(path: str, draw) -> None:
    out = Path(path)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        draw(str(out))
    except OSError as exc:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"cannot write {out}: {exc.strerror or exc}", "plot"
        ) from None
    info(f"wrote {out}")


def run_push(args: argparse.Namespace) -> int:
    from balancebot.evaluation.pushes import PushSpec, largest_push, push_response

    spec = PushSpec(args.impulse, args.height, args.direction)
    response = push_response(spec, args.controller, seed=args.seed, record_s=4.0, hold=args.hold)
    largest = largest_push(
        args.height,
        args.direction,
        args.controller,
        seed=args.seed,
        tolerance=args.tolerance,
        hold=args.hold,
    )
    if args.plot:
        from balancebot.evaluation.plots import plot_push

        _write_plot(args.plot, lambda out: plot_push(response, largest.largest_ns, out))
    obj = {
        "ok": response.survived,
        "controller": args.controller,
        "hold": resolve_hold(args.hold, args.controller),
        "largest_push_ns": largest.largest_ns,
        "smallest_fall_ns": largest.failed_ns,
        "tolerance_ns": args.tolerance,
        "push": response.to_json(),
    }
    if args.json:
        emit_json(obj)
    else:
        print(
            f"{args.controller}: survives pushes up to {largest.largest_ns:.2f} N s at "
            f"{args.height:g} m (falls at {largest.failed_ns:.2f}); a push of {args.impulse:g} "
            f"N s: survived={response.survived}, pitch recovered in "
            f"{response.pitch_recovery_s:.2f} s, position in {response.position_recovery_s:.2f} "
            f"s, {100 * response.max_distance_m:.1f} cm off at most"
        )
    return 0 if response.survived else 3


def run(args: argparse.Namespace) -> int:
    if args.controller == "lqr" and args.plant == "kinematic":
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            "the kinematic plant has no balance controller: use --plant dynamic",
            "controller",
        )
    result = run_impulse(
        args.loop,
        args.plant,
        load_profile(args.gains),
        seed=args.seed,
        controller=args.controller,
    )
    if args.plot:
        _write_plot(args.plot, lambda out: plot_impulse(result, out))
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
