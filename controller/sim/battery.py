"""The battery of the dynamic plant: a LiPo whose voltage sags with the current and the run.

Terminal voltage ``V = E(q) - R_int I``: ``E`` the open-circuit voltage for the charge ``q``
left (a 3-cell LiPo's discharge curve, :data:`CELL_CURVE`), ``R_int`` the pack's resistance,
``I`` the current drawn. The motors draw through PWM H-bridges: a motor at duty ``d`` sees
``d V`` and carries ``i = (d V - K ω_rel)/R``, of which the battery supplies ``d i`` (negative
when the motor brakes: the bridge returns it). With the idle load ``I_0`` that is linear in
``V``, so the voltage of one control period solves in closed form::

    V = (E - R_int (I_0 - Σ d K ω_rel / R)) / (1 + R_int Σ d² / R)

The voltage is held for the period (the duties are too), then ``q`` falls by ``I dt``. The
motors' electrical time constant (~1 ms, ``motor.py``) is ignored, as there.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from balancebot.model.params import BatteryParams, MotorParams

CELLS = 3
CELL_CURVE: tuple[tuple[float, float], ...] = (
    (0.0, 3.0),
    (0.05, 3.3),
    (0.10, 3.5),
    (0.20, 3.62),
    (0.40, 3.72),
    (0.60, 3.82),
    (0.80, 3.97),
    (1.00, 4.2),
)
"""(state of charge, open-circuit cell voltage V): a typical LiPo discharge curve at low rate
(research "Batteries": 4.2 V full, 3.7 V nominal, 3.3 V late, 3.0 V empty)."""
_SOC = np.array([s for s, _ in CELL_CURVE])
_CELL_V = np.array([v for _, v in CELL_CURVE])


def open_circuit_voltage(soc: float) -> float:
    """Pack voltage at rest for a state of charge in [0, 1], V."""
    return CELLS * float(np.interp(soc, _SOC, _CELL_V))


def soc_for_voltage(volts: float) -> float:
    """The state of charge whose open-circuit voltage is ``volts`` (clamped to [0, 1])."""
    return float(np.interp(volts / CELLS, _CELL_V, _SOC))


class Battery:
    """The pack's state: charge left, last current and terminal voltage."""

    def __init__(self, params: BatteryParams) -> None:
        self.params = params
        self.reset()

    def reset(self) -> None:
        """Back to the initial charge, no current."""
        p = self.params
        self.soc = soc_for_voltage(p.initial_voltage)
        self.current = p.idle_current_a
        self.voltage = open_circuit_voltage(self.soc) - p.internal_resistance * self.current

    @property
    def open_circuit(self) -> float:
        return open_circuit_voltage(self.soc)

    def step(
        self,
        duties: Sequence[float],
        omega_rel: Sequence[float],
        motors: Sequence[MotorParams],
        dt: float,
        armed: bool = True,
    ) -> float:
        """The terminal voltage for this period's ``duties`` (saturated) at these relative wheel
        speeds (rad/s); draws the period's charge. Disarmed motors draw nothing."""
        p = self.params
        r_int, e = p.internal_resistance, self.open_circuit
        quadratic, emf = 0.0, 0.0
        if armed:
            for d, w, m in zip(duties, omega_rel, motors, strict=True):
                quadratic += d * d / m.resistance
                emf += d * m.torque_constant * w / m.resistance
        volts = (e - r_int * (p.idle_current_a - emf)) / (1.0 + r_int * quadratic)
        self.current = p.idle_current_a + volts * quadratic - emf
        self.voltage = volts
        self.soc = max(0.0, self.soc - self.current * dt / (3600.0 * p.capacity_ah))
        return volts
