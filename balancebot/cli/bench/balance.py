"""``balancebot bench balance``: the cascade and the LQR side by side (docs/interface.md)."""

from __future__ import annotations

from balancebot.cli.common import add_json_flag, bounded_float, bounded_int, emit_json, formatter


def register(sub) -> None:
    parser = sub.add_parser(
        "balance",
        help="the balance controllers side by side on the dynamic simulator",
        description="For the cascade and the LQR: pitch impulse settling, velocity step "
        "settling and overshoot, the largest push at the centre of mass, the hold test over "
        "--seeds seeds, task 4 (time and tracking error) and the CPU time per period of the "
        "robot's loop (as bench control, without a link).",
        formatter_class=formatter,
    )
    parser.add_argument(
        "--seeds", type=bounded_int(1, 100), default=10, metavar="N", help="hold-test seeds"
    )
    parser.add_argument(
        "--control-seconds",
        type=bounded_float(0.1, 600.0),
        default=10.0,
        metavar="S",
        help="robot seconds of the CPU measurement per controller",
    )
    add_json_flag(parser)
    parser.set_defaults(func=run)


def run(args) -> int:
    from balancebot.evaluation.balance_bench import bench_balance, text_table
    from balancebot.evaluation.budget import BudgetOptions, run_budget

    def control_cpu(controller: str) -> dict:
        options = BudgetOptions(seconds=args.control_seconds, link="none", controller=controller)
        result = run_budget(options)
        # The budget's own ``ok`` also asks that no laptop library is loaded, which this
        # process (the balance bench, on the laptop) cannot meet: here a period is measured,
        # and it counts when the robot did not fall (`bench control` checks the install).
        return {"ok": not result["fell"], **result["period_cpu_ms"]}

    result = bench_balance(args.seeds, control_cpu)
    if args.json:
        emit_json(result)
    else:
        print(text_table(result))
    return 0 if result["ok"] else 1
