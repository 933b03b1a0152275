"""Print the README's odometry / motion-capture table from the code as it is.

    .venv/bin/python scripts/readme_pose_table.py

Runs each row's ``balancebot task ...`` (dynamic plant, seed 0) and prints the Markdown rows,
the gates' lap time and least clearance, for README.md's "Odometry fused with motion capture"
section. About a minute on this machine.
"""

from __future__ import annotations

import json
import subprocess
import sys

ROWS = [
    ("`task square` (gyrodometry alone)", ["task", "square"]),
    (
        "`task square --heading encoders` (encoders alone)",
        ["task", "square", "--heading", "encoders"],
    ),
    ("`task square --mocap 120` (fused)", ["task", "square", "--mocap", "120"]),
    (
        "`task square --heading encoders --mocap 120` (fused)",
        ["task", "square", "--heading", "encoders", "--mocap", "120"],
    ),
    ("`task gates` (task4-gates-3laps, odometry alone)", ["task", "gates"]),
    ("`task gates --mocap 120` (fused)", ["task", "gates", "--mocap", "120"]),
    (
        "`task gates --mocap 120 --mocap-dropout-every 3.5` (a 1 s dropout in every lap, 7 in all)",
        ["task", "gates", "--mocap", "120", "--mocap-dropout-every", "3.5"],
    ),
]


def mm(metres: float) -> str:
    """Millimetres as the README writes them: whole above 10, two figures below."""
    value = 1000.0 * metres
    return f"{value:.0f} mm" if abs(value) >= 10 else f"{value:.2g} mm"


def run(args: list[str]) -> dict:
    out = subprocess.run(
        [sys.executable, "-m", "balancebot.cli.main", *args, "--json"],
        capture_output=True,
        text=True,
        check=False,
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> int:
    print("| run | mean dx | mean dy | mean dtheta | final pose error | largest |")
    print("|---|---|---|---|---|---|")
    print("| report Table 4, square x4 (odometry, real robot) | 44 mm | 35 mm | 0.135 rad | | |")
    extra = []
    for label, args in ROWS:
        d = run(args)
        m = d["mean_diff"]
        print(
            f"| {label} | {mm(m['x'])} | {mm(m['y'])} | {m['theta']:.2g} rad "
            f"| {mm(d['final_pose_error_m'])} | {mm(d['max_pose_error_m'])} |"
        )
        if args[1] == "gates":
            clearance = d.get("min_clearance_m")
            extra.append(
                f"{label}: ok {d.get('ok')}, laps {d.get('laps')}, "
                f"mission {d.get('mission_time_s')} s, least clearance {clearance} m"
            )
    print()
    print("\n".join(extra))
    return 0


if __name__ == "__main__":
    sys.exit(main())
