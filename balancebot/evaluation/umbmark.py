"""UMBmark (Borenstein & Feng 1996): calibrate wheel diameters and base from square runs.

Procedure (research section 4): drive a square of side ``L`` clockwise and counter-clockwise,
several times each, on odometry feedback, turning on the spot; record the end-pose error
``eps = truth - odometry`` of each run. Per direction the centre of gravity of the errors is
``(x_cg, y_cg)``; the score is ``E_max,syst = max(r_cg,cw, r_cg,ccw)``. The corrections, with the
square started facing +x at the origin (the orientation these signs hold for):

    beta  = (x_cg,cw - x_cg,ccw) / (-4 L)     (curvature error of a straight leg, Type B)
    alpha = (x_cg,cw + x_cg,ccw) / (-4 L)     (turn-angle error, Type A)
    R     = (L / 2) / sin(beta / 2)
    E_b   = (pi / 2) / (pi / 2 - alpha),       b_new = E_b b
    E_d   = D_R / D_L = (R + b / 2) / (R - b / 2)
    D_R   = 2 D_avg / (1 + 1 / E_d),           D_L = 2 D_avg / (1 + E_d)

The formulas are first order in the errors, so :func:`calibrate` repeats the whole procedure with
the corrected parameters (each pass leaves a residual of second order). The mean diameter
``D_avg`` is kept: a square cannot see a common scale error of both wheels.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Literal

from balancebot.controller.control.odometry import OdometryParams

Direction = Literal["cw", "ccw"]
SquareRunner = Callable[[OdometryParams, Direction], tuple[float, float]]
"""Drives one square with the given odometry parameters; returns (truth - odometry) x, y."""


@dataclass(frozen=True)
class UmbmarkCorrection:
    """One UMBmark evaluation and the parameters it implies (lengths in metres, angles rad).

    cg_cw, cg_ccw: centres of gravity of the end errors per direction.
    e_max_syst: the UMBmark score, max(r_cg,cw, r_cg,ccw).
    alpha, beta: turn-angle and straight-leg curvature errors (radians).
    e_d, e_b: diameter ratio D_R / D_L and base scale implied by this pass.
    params: the corrected odometry parameters.
    """

    cg_cw: tuple[float, float]
    cg_ccw: tuple[float, float]
    e_max_syst: float
    alpha: float
    beta: float
    e_d: float
    e_b: float
    params: OdometryParams

    def to_json(self) -> dict:
        return {
            "cg_cw": list(self.cg_cw),
            "cg_ccw": list(self.cg_ccw),
            "e_max_syst": self.e_max_syst,
            "alpha": self.alpha,
            "beta": self.beta,
            "e_d": self.e_d,
            "e_b": self.e_b,
            "wheel_diameter_left": self.params.wheel_diameter_left,
            "wheel_diameter_right": self.params.wheel_diameter_right,
            "wheel_base": self.params.wheel_base,
        }


def _centre(errors: Sequence[tuple[float, float]]) -> tuple[float, float]:
    if not errors:
        raise ValueError("UMBmark needs at least one run per direction")
    n = len(errors)
    return (sum(e[0] for e in errors) / n, sum(e[1] for e in errors) / n)


def umbmark_correction(
    cw_errors: Sequence[tuple[float, float]],
    ccw_errors: Sequence[tuple[float, float]],
    side: float,
    params: OdometryParams,
) -> UmbmarkCorrection:
    """Apply the UMBmark formulas to the end errors (truth - odometry) of square runs."""
    cw, ccw = _centre(cw_errors), _centre(ccw_errors)
    beta = (cw[0] - ccw[0]) / (-4.0 * side)
    alpha = (cw[0] + ccw[0]) / (-4.0 * side)
    b = params.wheel_base
    if abs(beta) < 1e-12:
        e_d = 1.0
    else:
        radius = (side / 2.0) / math.sin(beta / 2.0)
        e_d = (radius + b / 2.0) / (radius - b / 2.0)
    e_b = (math.pi / 2.0) / (math.pi / 2.0 - alpha)
    ratio = params.wheel_diameter_right / params.wheel_diameter_left * e_d
    d_avg = params.wheel_diameter
    corrected = replace(
        params,
        wheel_diameter_right=2.0 * d_avg / (1.0 + 1.0 / ratio),
        wheel_diameter_left=2.0 * d_avg / (1.0 + ratio),
        wheel_base=b * e_b,
    )
    return UmbmarkCorrection(
        cg_cw=cw,
        cg_ccw=ccw,
        e_max_syst=max(math.hypot(*cw), math.hypot(*ccw)),
        alpha=alpha,
        beta=beta,
        e_d=e_d,
        e_b=e_b,
        params=corrected,
    )


def evaluate(
    run_square: SquareRunner, params: OdometryParams, side: float, runs: int
) -> UmbmarkCorrection:
    """Drive ``runs`` squares each way with ``params`` and evaluate them."""
    cw = [run_square(params, "cw") for _ in range(runs)]
    ccw = [run_square(params, "ccw") for _ in range(runs)]
    return umbmark_correction(cw, ccw, side, params)


def calibrate(
    run_square: SquareRunner,
    params: OdometryParams,
    side: float,
    runs: int = 5,
    passes: int = 2,
) -> list[UmbmarkCorrection]:
    """Repeat UMBmark ``passes`` times, each with the previous pass's corrected parameters.

    Returns every pass; the last one's ``params`` are the calibration. Borenstein & Feng use five
    runs per direction.
    """
    if passes < 1 or runs < 1:
        raise ValueError("passes and runs must be at least 1")
    history: list[UmbmarkCorrection] = []
    for _ in range(passes):
        result = evaluate(run_square, params, side, runs)
        history.append(result)
        params = result.params
    return history
