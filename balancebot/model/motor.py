"""DC gearmotor model at the gearbox output (report §II.A, research §1 "Motor").

τ = K (V − K ω_rel)/R − b ω_rel: the back-EMF acts on the wheel speed *relative to the body*,
because the motor is bolted to the body. The electrical time constant (L/R ≈ 1 ms) is far
below the 10 ms control period, so the current is taken as quasi-static.

Plain Python (no numba): the drive limits (``balancebot/model/limits.py``) use it too, and the
simulator's compiled kernels compile :func:`motor_torque_raw` themselves (``dynamics.py``).
"""

from __future__ import annotations

import math

from balancebot.model.params import MotorParams


def motor_torque_raw(
    voltage: float, omega_rel: float, k: float, resistance: float, friction: float
) -> float:
    """Output torque, N·m, for terminal ``voltage`` (V) at relative speed ``omega_rel`` (rad/s)."""
    return k * (voltage - k * omega_rel) / resistance - friction * omega_rel


def motor_torque(voltage: float, omega_rel: float, motor: MotorParams) -> float:
    """Output torque, N·m, of ``motor`` driven at ``voltage`` V spinning at ``omega_rel`` rad/s."""
    return motor_torque_raw(
        voltage, omega_rel, motor.torque_constant, motor.resistance, motor.viscous_friction
    )


def saturate_duty(duty: float) -> float:
    """Clamp a duty cycle to [−1, 1]; a non-finite duty is a controller bug and raises."""
    if not math.isfinite(duty):
        raise ValueError(f"duty must be finite, got {duty!r}")
    return min(1.0, max(-1.0, duty))


def duty_to_voltage(duty: float, battery_voltage: float) -> float:
    """Terminal voltage, V, for a (saturated) PWM duty from an ideal H-bridge."""
    return saturate_duty(duty) * battery_voltage


def no_load_speed(motor: MotorParams, voltage: float) -> float:
    """Speed, rad/s, where the torque falls to zero at ``voltage`` (friction included)."""
    k, r = motor.torque_constant, motor.resistance
    return k * voltage / (k * k + motor.viscous_friction * r)


def stall_torque(motor: MotorParams, voltage: float) -> float:
    """Torque at zero speed, N·m (report eq. 3: τ = K V / r)."""
    return motor.torque_constant * voltage / motor.resistance
