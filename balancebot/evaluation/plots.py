"""Plots of the rig's runs: impulse responses (the report's Fig. 5-7) and trajectories (Fig. 8).

Matplotlib is imported inside each function (Agg backend), so nothing else pays for it.
"""

from __future__ import annotations

import numpy as np

from balancebot.controller.sim.rig import Trace
from balancebot.evaluation.experiments import ImpulseResult

_UNITS = {"pitch": "pitch (rad)", "velocity": "forward speed (m/s)", "turn": "yaw rate (rad/s)"}


def plot_impulse(result: ImpulseResult, path: str) -> None:
    """Response and set-point pulse, like the report's Fig. 5-7, to a PNG file."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    if result.spec.kind == "pulse":
        ax.plot(result.t, result.reference, "--", color="grey", label="set-point pulse")
    else:
        ax.axvline(0.0, linestyle="--", color="grey", label=f"push of {result.spec.amplitude:g}")
    ax.plot(result.t, result.response, label="true response")
    ax.set_xlabel("time since the impulse (s)")
    ax.set_ylabel(_UNITS[result.loop])
    ax.set_title(
        f"{result.loop} {result.spec.kind} ({result.plant}): "
        f"overshoot {result.overshoot:.0%}, "
        f"settling {result.settling_time_s:.2f} s"
    )
    ax.legend()
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_trajectory(
    trace: Trace,
    path: str,
    title: str,
    disks: np.ndarray | None = None,
    plan_xy: np.ndarray | None = None,
) -> None:
    """Truth against odometry (the report's Fig. 8), with posts (cx, cy, r), the plan and the
    fused estimate when the rig steered by one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    truth, odo = trace.array("truth"), trace.array("odometry")
    fig, ax = plt.subplots(figsize=(6, 6))
    if plan_xy is not None:
        ax.plot(plan_xy[:, 0], plan_xy[:, 1], ":", color="grey", label="plan")
    ax.plot(odo[:, 0], odo[:, 1], label="odometry")
    ax.plot(truth[:, 0], truth[:, 1], label="truth (simulator)")
    estimate = trace.array("estimate")
    if len(estimate) == len(odo) and not np.array_equal(estimate, odo):
        ax.plot(estimate[:, 0], estimate[:, 1], "-.", label="fused (steered by)")
    for cx, cy, r in disks if disks is not None else ():
        ax.add_patch(plt.Circle((cx, cy), r, color="black"))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.legend()
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_push(response, largest_ns: float, path: str) -> None:
    """Pitch and distance from the mark after one push (``pushes.push_response``), to a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_p, ax_d) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    ax_p.plot(response.t, response.pitch)
    ax_p.set_ylabel("pitch (rad)")
    ax_d.plot(response.t, [100.0 * d for d in response.distance])
    ax_d.set_ylabel("distance from the mark (cm)")
    ax_d.set_xlabel("time since the push (s)")
    push = response.push
    ax_p.set_title(
        f"{response.controller}: push {push.impulse_ns:g} N s at {push.height_m:g} m; "
        f"largest survived {largest_ns:.2f} N s"
    )
    for ax in (ax_p, ax_d):
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
