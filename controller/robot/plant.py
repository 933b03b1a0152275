"""The real robot as a plant: BeagleBone + Robotics Cape driven through ``rcpy``.

Same interface as the simulator's plants: ``step(duty_left, duty_right, dt) -> Sensors``
(:class:`~balancebot.controller.sensors.Sensors`), ``reset()``, ``disarm()``,
``armed``, ``fallen``, ``t``, ``truth`` (always None: no ground truth on the robot). ``rcpy``
is imported when a plant is created, never when this module is imported, so the rest of the
package runs on machines without the cape.

rcpy API used (mcdeoliveira/rcpy ``doc/modules.rst``, ``rcpy/{__init__,motor,encoder,
mpu9250}.py``, ``src/_mpu9250.c``): ``rcpy.set_state(rcpy.RUNNING)`` / ``get_state()``;
``rcpy.motor.motorN.set(duty)``, ``.free_spin()``; ``rcpy.encoder.encoderN.get()`` /
``.reset()``; ``rcpy.adc.battery.get_voltage()`` (librobotcontrol's ``rc_adc_batt()``, read
every ``BATTERY_EVERY`` samples, 5 Hz as rc_balance's battery thread; a cape library without it
leaves ``Sensors.battery_v`` NaN, and the controller assumes the nominal voltage);
``rcpy.mpu9250.IMU(enable_dmp=True, dmp_sample_rate=100, orientation=...)``
whose ``read()`` blocks until the next DMP sample and returns ``accel`` (m/s²), ``gyro``
(deg/s), ``quat`` and ``tb`` (Tait-Bryan pitch about x, roll about y, yaw about z, rad).

One ``step``: apply the duties (clamped to ±``max_duty``, signed by the wiring) if armed, then
block on the DMP — so the DMP paces the loop at 100 Hz, as rc_balance's DMP interrupt does —
then read the encoders and build the :class:`Sensors` sample.

Pitch: ``pitch = pitch_sign · wrap(tb[0] − upright_pitch)``, and ``Sensors.pitch_raw`` is
``wrap(π + pitch)``, the simulator's convention (near ±π upright), so the cascade's own
calibration (unwrap, subtract the mean of the first samples) works unchanged. The plant's
``pitch`` is only for its safety rules; a wrong ``upright_pitch`` by a few degrees only moves
the thresholds by as much.

Safety, after librobotcontrol's ``rc_balance`` (research section 2):
- starts disarmed, motors in free spin; **arming**: |pitch| > 0.3 rad for 0.4 s (the robot
  lies tipped over), then |pitch| < 0.3 rad for 0.4 s (it is held upright) — checked on every
  DMP sample rather than rc_balance's 20 Hz;
- **tip-over**: armed and |pitch| > 0.85 rad → free spin both motors, ``fallen``; the same
  gesture re-arms (pick it up, hold it upright);
- **saturation**: mean |duty| > 0.95 for 0.4 s → disarm as a fall (rc_balance's rule on u1);
- **latched disarm** until :meth:`reset`: :meth:`disarm` (the estop), a non-finite sensor value
  or duty, or rcpy leaving ``RUNNING`` for ``EXITING``. ``PAUSED`` disarms and needs the
  gesture again once back in ``RUNNING``.
Encoders are *not* zeroed on arming (rc_balance zeroes them): :class:`Sensors` counts are
cumulative, so a controller that wants fresh loops resets itself when ``armed`` turns True.
"""

from __future__ import annotations

import contextlib
import importlib
import math
import threading
import time
import weakref
from collections.abc import Mapping
from enum import StrEnum
from types import ModuleType

from balancebot.controller.robot.params import RobotPlantParams
from balancebot.controller.sensors import Sensors
from balancebot.geometry.angles import wrap_angle


class RcpyUnavailable(ImportError):
    """``rcpy`` cannot be imported: not on a BeagleBone with the Robotics Cape library."""


class Phase(StrEnum):
    WAITING_TIP = "waiting_tip"
    """Disarmed; waiting for |pitch| > start_angle for start_delay."""
    WAITING_UPRIGHT = "waiting_upright"
    """Disarmed; waiting for |pitch| < start_angle for start_delay."""
    ARMED = "armed"
    LATCHED = "latched"
    """Disarmed until reset()."""


BATTERY_EVERY = 20
"""DMP samples between two battery readings (5 Hz at 100 Hz)."""


def _import_rcpy() -> dict[str, ModuleType]:
    try:
        modules = {
            name: importlib.import_module(f"rcpy{name}")
            for name in ("", ".motor", ".encoder", ".mpu9250")
        }
        with contextlib.suppress(ImportError):
            modules[".adc"] = importlib.import_module("rcpy.adc")
        return modules
    except ImportError as exc:
        raise RcpyUnavailable(
            f"--plant robot needs rcpy on a BeagleBone with the Robotics Cape library "
            f"(pip3 install rcpy; see docs/robot.md): {exc}"
        ) from exc


class RobotPlant:
    """The robot through rcpy: ``step(duty_left, duty_right, dt) -> Sensors`` at the DMP's pace."""

    truth = None
    """No ground truth on the real robot (telemetry's ``pose_true`` is null)."""

    def __init__(
        self,
        params: RobotPlantParams | None = None,
        rcpy: Mapping[str, ModuleType] | None = None,
    ) -> None:
        """``rcpy``: the modules ``""``, ``".motor"``, ``".encoder"``, ``".mpu9250"`` to drive
        instead of rcpy's own (``balancebot bench control`` passes a stand-in cape)."""
        self.params = params if params is not None else RobotPlantParams()
        self._motor_lock = threading.Lock()
        modules = rcpy if rcpy is not None else _import_rcpy()
        self._rcpy = modules[""]
        wiring = self.params.wiring
        motor, encoder = modules[".motor"], modules[".encoder"]
        self._motor_error = motor.error
        self._motors = (
            getattr(motor, f"motor{wiring.left_motor}"),
            getattr(motor, f"motor{wiring.right_motor}"),
        )
        self._encoders = (
            getattr(encoder, f"encoder{wiring.left_encoder}"),
            getattr(encoder, f"encoder{wiring.right_encoder}"),
        )
        adc = modules.get(".adc")
        self._battery = None if adc is None else getattr(adc, "battery", None)
        self.battery_v = math.nan
        """The last battery reading, V (NaN: none)."""
        self._free_spin()
        self._imu = modules[".mpu9250"].IMU(
            enable_dmp=True,
            dmp_sample_rate=self.params.dmp_rate_hz,
            orientation=int(self.params.imu.orientation),
            enable_magnetometer=False,
        )
        self._rcpy.set_state(self._rcpy.RUNNING)
        self._closed = threading.Event()
        self._reading_since: float | None = None
        self.read_wall_s = 0.0
        """How long the last IMU read took (waiting for the DMP sample), s of wall time."""
        self.reset()
        # The thread holds the plant weakly, so it ends with the plant (or with close()).
        self._watchdog = threading.Thread(
            target=_watch, args=(weakref.ref(self),), name="imu-watchdog", daemon=True
        )
        self._watchdog.start()

    @property
    def armed(self) -> bool:
        return self._phase == Phase.ARMED

    @property
    def fallen(self) -> bool:
        """True once the robot tipped over (or saturated) while armed, until :meth:`reset`."""
        return self._fallen

    @property
    def phase(self) -> Phase:
        return self._phase

    @property
    def reason(self) -> str:
        """Why the plant last disarmed ("" if it never did)."""
        return self._reason

    @property
    def pitch(self) -> float:
        """The plant's own pitch estimate from the last sample, rad (+ leaning forward)."""
        return self._pitch

    @property
    def t(self) -> float:
        """Time of the last sample, s: DMP samples since reset times the DMP period."""
        return self._samples * self.params.dt

    def reset(self, pose: object = None, pitch: float = 0.0) -> Sensors:
        """Disarm, zero the encoders, clear latches and the fall; return a fresh sample.

        ``pose`` and ``pitch`` exist for the simulators' signature: the robot is wherever the
        operator put it.
        """
        self._free_spin()
        for enc in self._encoders:
            enc.reset()
        self._phase = self._waiting_phase()
        self._fallen = False
        self._reason = ""
        self._timer = 0.0
        self._saturated_for = 0.0
        self._samples = -1
        self._pitch = 0.0
        return self._sample()

    def disarm(self, reason: str = "disarm requested") -> None:
        """Free-spin both motors now; stays disarmed until :meth:`reset` (the estop)."""
        self._latch(reason)

    def close(self) -> None:
        """Disarm for good before the program exits (rcpy's own exit handler does the rest)."""
        self._latch("closed")
        self._closed.set()

    def _check_read(self) -> None:
        """Latch when the IMU read in progress has blocked for ``sensor_timeout_s``.

        Only a blocked read counts: time between reads is the control loop's, and a test rig
        whose fake IMU answers at once must not trip the watchdog when the machine is busy.
        """
        since = self._reading_since
        silent = 0.0 if since is None else time.monotonic() - since
        if silent > self.params.sensor_timeout_s and self._phase != Phase.LATCHED:
            self._latch(f"no IMU sample for {silent:.2f} s")

    def step(self, duty_left: float, duty_right: float, dt: float) -> Sensors:
        """Apply the duties if armed, wait for the next DMP sample, return it."""
        if not math.isclose(dt, self.params.dt, rel_tol=1e-6):
            raise ValueError(f"dt must be the DMP period {self.params.dt} s, got {dt}")
        self._check_rcpy_state()
        if self.armed:
            self._drive(duty_left, duty_right, dt)
        return self._sample()

    def _drive(self, duty_left: float, duty_right: float, dt: float) -> None:
        if not (math.isfinite(duty_left) and math.isfinite(duty_right)):
            self._latch("non-finite duty")
            return
        limit = self.params.max_duty
        duties = [max(-limit, min(limit, d)) for d in (duty_left, duty_right)]
        rule = self.params.arming
        mean = 0.5 * (abs(duties[0]) + abs(duties[1]))
        self._saturated_for = self._saturated_for + dt if mean > rule.saturation_duty else 0.0
        if self._saturated_for > rule.saturation_time + 1e-9:
            self._fall(f"duty saturated for {self._saturated_for:.2f} s")
            return
        wiring = self.params.wiring
        with self._motor_lock:  # the watchdog may have latched since the sample was read
            if self._phase != Phase.ARMED:
                return
            self._motors[0].set(wiring.left_motor_sign * duties[0])
            self._motors[1].set(wiring.right_motor_sign * duties[1])

    def _check_rcpy_state(self) -> None:
        state = self._rcpy.get_state()
        if state == self._rcpy.EXITING:
            self._latch("rcpy is exiting")
        elif state != self._rcpy.RUNNING and self._phase != Phase.LATCHED:
            # Not RUNNING (rc_balance: PAUSED): disarm, and hold the arming gesture at its start.
            if self.armed:
                self._free_spin()
                self._reason = "rcpy paused"
            self._phase, self._timer = self._waiting_phase(), 0.0

    def _sample(self) -> Sensors:
        self._reading_since = since = time.monotonic()
        try:
            data = self._imu.read()
        finally:
            self._reading_since = None
        self.read_wall_s = time.monotonic() - since
        self._samples += 1
        wiring, mounting = self.params.wiring, self.params.imu
        counts = (
            wiring.left_encoder_sign * int(self._encoders[0].get()),
            wiring.right_encoder_sign * int(self._encoders[1].get()),
        )
        gyro = mounting.to_body(tuple(math.radians(w) for w in data["gyro"]))
        accel = mounting.to_body(data["accel"])
        tb_pitch = float(data["tb"][0])
        values = (*gyro, *accel, tb_pitch)
        if not all(math.isfinite(v) for v in values):
            self._latch("non-finite sensor data")
            pitch_raw = math.nan
        else:
            self._pitch = mounting.pitch_sign * wrap_angle(tb_pitch - mounting.upright_pitch)
            pitch_raw = wrap_angle(math.pi + self._pitch)
            self._supervise()
        if self._battery is not None and self._samples % BATTERY_EVERY == 0:
            self.battery_v = _reading(self._battery)
        return Sensors(
            self.t,
            counts[0],
            counts[1],
            pitch_raw,
            gyro[1],
            gyro[2],
            accel[0],
            accel[1],
            accel[2],
            battery_v=self.battery_v,
        )

    def _supervise(self) -> None:
        rule, dt, tilt = self.params.arming, self.params.dt, abs(self._pitch)
        if self._phase == Phase.ARMED:
            if tilt > rule.tip_angle:
                self._fall(f"|pitch| {tilt:.2f} rad > {rule.tip_angle} rad")
        elif self._phase == Phase.WAITING_TIP:
            self._timer = self._timer + dt if tilt > rule.start_angle else 0.0
            if self._timer >= rule.start_delay - 1e-9:
                self._phase, self._timer = Phase.WAITING_UPRIGHT, 0.0
        elif self._phase == Phase.WAITING_UPRIGHT:
            self._timer = self._timer + dt if tilt < rule.start_angle else 0.0
            if self._timer >= rule.start_delay - 1e-9:
                self._phase, self._timer, self._saturated_for = Phase.ARMED, 0.0, 0.0

    def _waiting_phase(self) -> Phase:
        return Phase.WAITING_TIP if self.params.arming.tip_first else Phase.WAITING_UPRIGHT

    def _fall(self, reason: str) -> None:
        self._free_spin()
        self._fallen = True
        self._reason = reason
        self._phase, self._timer = self._waiting_phase(), 0.0

    def _latch(self, reason: str) -> None:
        if self._phase != Phase.LATCHED:
            self._reason = reason
        self._phase = Phase.LATCHED
        self._free_spin()

    def _free_spin(self) -> None:
        with self._motor_lock:
            self._free_spin_unlocked()

    def _free_spin_unlocked(self) -> None:
        for motor in self._motors:
            # After the cape library's exit cleanup the motors are off and rcpy raises.
            with contextlib.suppress(self._motor_error):
                motor.free_spin()


def _reading(battery) -> float:
    """One battery reading, V; NaN when the ADC fails or reads nonsense (then the controller
    keeps its last filtered value)."""
    try:
        volts = float(battery.get_voltage())
    except Exception:  # the cape library's ADC error types are not part of rcpy's API
        return math.nan
    return volts if math.isfinite(volts) and volts > 0.0 else math.nan


def _watch(plant_ref: weakref.ReferenceType) -> None:
    """The IMU watchdog's loop: check the plant every quarter timeout while it lives."""
    plant = plant_ref()
    if plant is None:
        return
    period, closed = plant.params.sensor_timeout_s / 4.0, plant._closed
    del plant
    while not closed.wait(period):
        plant = plant_ref()
        if plant is None:
            return
        plant._check_read()
        del plant
