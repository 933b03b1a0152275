"""``bench control --plan-laps``: a 40-lap plan arrives through the controller's own plan fetch
while the robot's rig balances, and is driven; the run keeps to the robot's install. (Its
timings are the benchmark's to report, not this test's.)"""

from __future__ import annotations

import json
import subprocess
import sys


def test_a_forty_lap_plan_arrives_and_is_driven_on_the_robot_s_install():
    bench = [sys.executable, "-m", "balancebot.cli.main", "bench", "control"]
    options = ["--plan-laps", "40", "--seconds", "1", "--link", "none", "--no-log", "--json"]
    out = subprocess.run(
        [*bench, *options],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    result = json.loads(out.stdout)
    assert out.returncode == 0 and result["ok"], out.stderr
    assert result["laptop_imports"] == [] and result["tracker"] == "trajectory"
    arrival = result["plan_arrival"]
    assert arrival["laps"] == 40 and arrival["rows"] > 14_000
    assert arrival["period_cpu_ms"] is not None and result["state"] == "driving"
    assert result["driven_length_m"] > 0.1
