"""``balancebot bench balance``: the two balance controllers side by side on the dynamic simulator.

Per controller (``cascade``, ``lqr``):

- the pitch impulse's settling time (``experiments.run_impulse``);
- the velocity step's settling time and overshoot (``pushes.velocity_step``, 0 to 0.5 m/s);
- the largest push survived at the centre of mass (``pushes.largest_push``);
- the hold test over ``seeds`` seeds (``pushes.run_hold``: 20 s, 0.2-0.4 N s every 2 s on
  average), with paced and with Poisson pushes;
- the hold test (seed 0) on perturbed robots (:func:`perturbed_robots`): did it fall?
- task 4 (``task gates`` on task4-gates-3laps with the trajectory tracker): time driven, mean
  and largest distance of the true path from the planned trajectory's path;
- the CPU time per control period of the robot's loop (``bench control``'s ``run_budget``,
  link ``none``, passed in by the CLI).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from balancebot.evaluation.experiments import run_impulse
from balancebot.evaluation.pushes import HoldOptions, largest_push, run_hold, velocity_step
from balancebot.model.params import RobotParams, default_robot

CONTROLLERS = ("cascade", "lqr")


def _tracking(result, plan) -> dict:
    from balancebot.evaluation.gates_task import trajectory_rows

    rows = trajectory_rows(plan)
    truth = np.asarray(result.drive.rig.trace.truth)[:, :2]
    path = rows[:, 1:3]
    dist = np.empty(len(truth))
    for start in range(0, len(truth), 500):
        chunk = truth[start : start + 500]
        d2 = ((chunk[:, None, :] - path[None, :, :]) ** 2).sum(axis=2)
        dist[start : start + 500] = np.sqrt(d2.min(axis=1))
    return {"mean_m": float(dist.mean()), "max_m": float(dist.max())}


def task4(controller: str) -> dict:
    """Task 4 on task4-gates-3laps with the trajectory tracker."""
    from balancebot.controller.mission.options import TaskOptions
    from balancebot.evaluation.gates_task import plan_gates, run_gates
    from balancebot.scenario.loader import load_scenario

    scenario = load_scenario("task4-gates-3laps")
    plan, margin = plan_gates(scenario, "astar", objective="time")
    options = TaskOptions(tracker="trajectory", controller=controller)
    result = run_gates(options, scenario, plan, margin)
    obj = result.to_json()
    return {
        "ok": obj["ok"],
        "laps_completed": obj["laps_completed"],
        "duration_s": obj["duration_s"],
        "contact": obj["contact"],
        "fell": obj["fell"],
        "tracking_error": _tracking(result, plan),
    }


def perturbed_robots() -> dict[str, RobotParams]:
    """The robots of research's robustness figures: each change alone, and the worst pair."""
    nominal = default_robot()
    b, sim = nominal.body, nominal.sim

    def motors(r_scale: float = 1.0, k_scale: float = 1.0) -> dict:
        return {
            side: replace(
                m, resistance=m.resistance * r_scale, torque_constant=m.torque_constant * k_scale
            )
            for side, m in (("left", nominal.left), ("right", nominal.right))
        }

    return {
        "mass +20%": replace(nominal, body=replace(b, body_mass=1.2 * b.body_mass)),
        "CoM +25%": replace(nominal, body=replace(b, com_height=1.25 * b.com_height)),
        "motor R +20%": replace(nominal, **motors(r_scale=1.2)),
        "motor K -15%": replace(nominal, **motors(k_scale=0.85)),
        "battery 12.6 V": replace(nominal, sim=replace(sim, battery_voltage=12.6)),
        "battery 10.2 V": replace(nominal, sim=replace(sim, battery_voltage=10.2)),
        "battery 9.9 V": replace(nominal, sim=replace(sim, battery_voltage=9.9)),
        "10.0 V, mass +30%, R +25%": replace(
            nominal,
            body=replace(b, body_mass=1.3 * b.body_mass),
            sim=replace(sim, battery_voltage=10.0),
            **motors(r_scale=1.25),
        ),
    }


def _hold_summary(holds) -> dict:
    return {
        "passed": sum(h.within_limit for h in holds),
        "seeds": len(holds),
        "falls": sum(h.fell for h in holds),
        "max_distance_m": max(h.max_distance_m for h in holds),
        "off_balance_s": max(h.off_balance_s for h in holds),
    }


def bench_balance(seeds: int, control_cpu) -> dict:
    """The ``--json`` object of ``bench balance``; ``control_cpu(controller)`` measures the
    robot's loop (the CLI passes ``bench control``'s, an edge this core may not import)."""
    rows = {}
    for controller in CONTROLLERS:
        pitch = run_impulse("pitch", controller=controller)
        step = velocity_step(controller=controller)
        push = largest_push(0.0844, controller=controller)
        holds = [run_hold(HoldOptions(seed=k), controller) for k in range(seeds)]
        bursts = [
            run_hold(HoldOptions(seed=k, schedule="poisson"), controller) for k in range(seeds)
        ]
        perturbed = {
            name: run_hold(HoldOptions(seed=0), controller, robot=robot).fell
            for name, robot in perturbed_robots().items()
        }
        rows[controller] = {
            "pitch_settling_s": pitch.settling_time_s,
            "velocity_step": step.to_json(),
            "largest_push_ns": push.largest_ns,
            "hold": _hold_summary(holds),
            "hold_poisson": _hold_summary(bursts),
            "perturbed_falls": [name for name, fell in perturbed.items() if fell],
            "perturbed_robots": len(perturbed),
            "task4": task4(controller),
            "control_cpu_ms": control_cpu(controller),
        }
    cascade, lqr = rows["cascade"]["largest_push_ns"], rows["lqr"]["largest_push_ns"]
    ok = all(r["control_cpu_ms"]["ok"] for r in rows.values())
    return {
        "ok": ok,
        "controllers": rows,
        "push_ratio": lqr / cascade if cascade > 0.0 else math.inf,
    }


def text_table(result: dict) -> str:
    rows = result["controllers"]
    names = list(rows)

    def line(label: str, fmt) -> str:
        return f"  {label:<34}" + "".join(f"{fmt(rows[n]):>14}" for n in names)

    return "\n".join(
        [
            "balancebot bench balance (dynamic simulator)",
            f"  {'':<34}" + "".join(f"{n:>14}" for n in names),
            line("pitch impulse settling, s", lambda r: f"{r['pitch_settling_s']:.2f}"),
            line(
                "velocity step settling, s",
                lambda r: f"{r['velocity_step']['settling_time_s']:.2f}",
            ),
            line("velocity step overshoot", lambda r: f"{r['velocity_step']['overshoot']:.1%}"),
            line("largest push at the CoM, N s", lambda r: f"{r['largest_push_ns']:.2f}"),
            line(
                "hold test passed (10 cm, no fall)",
                lambda r: f"{r['hold']['passed']}/{r['hold']['seeds']}",
            ),
            line(
                "hold: largest distance, cm", lambda r: f"{100 * r['hold']['max_distance_m']:.1f}"
            ),
            line("hold: time off balance, s", lambda r: f"{r['hold']['off_balance_s']:.2f}"),
            line(
                "hold, poisson pushes: passed",
                lambda r: f"{r['hold_poisson']['passed']}/{r['hold_poisson']['seeds']}",
            ),
            line(
                "hold, poisson: largest distance, cm",
                lambda r: f"{100 * r['hold_poisson']['max_distance_m']:.1f}",
            ),
            line(
                "perturbed robots held, no fall",
                lambda r: (
                    f"{r['perturbed_robots'] - len(r['perturbed_falls'])}/{r['perturbed_robots']}"
                ),
            ),
            line("task4 time, s", lambda r: f"{r['task4']['duration_s']:.2f}"),
            line("task4 laps", lambda r: f"{r['task4']['laps_completed']}"),
            line(
                "task4 tracking error mean/max, cm",
                lambda r: (
                    f"{100 * r['task4']['tracking_error']['mean_m']:.1f}/"
                    f"{100 * r['task4']['tracking_error']['max_m']:.1f}"
                ),
            ),
            line("CPU per period p99, ms", lambda r: f"{r['control_cpu_ms']['p99']:.3f}"),
            f"  largest push, lqr / cascade: {result['push_ratio']:.2f}",
        ]
    )
