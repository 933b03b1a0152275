"""Keyboard teleoperation logic, laid out like ROS's ``teleop_twist_keyboard`` (no I/O here),
and the lines it draws (the command sent; the robot's state from its telemetry).

Keys (research section 6)::

    u    i    o         forward-left   forward   forward-right
    j    k    l         turn left      stop      turn right
    m    ,    .         back-right     back      back-left

``m`` and ``.`` follow teleop_twist_keyboard, whose backward diagonals turn the robot's nose
the way it would turn going forward (``m`` = (-1, -1), ``.`` = (-1, +1)). ``q``/``z`` scale
both speeds by 1.1/0.9, ``w``/``x`` the linear speed only, ``e``/``c`` the angular speed only.
``k``, space and every other unbound key stop. Commands are latched: the last one stays until
another key (the robot's own deadman still stops it when the messages stop coming). ``r``
hands the robot back to its plan: a zero command, then silence on ``cmd_vel`` (the take-over
ends) and ``NS/robot/resume`` for :data:`RESUME_S` (docs/interface.md); the next key drives
again.

The speeds are clamped to ``(0, max]``: 1.0 m/s and 3.0 rad/s by default, a little over the
report robot's safe envelope (research section 3: Team 5 peaked at ~1.6 m/s in a drag race;
turning on the spot at 3 rad/s is ~0.32 m/s at each wheel).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from balancebot.model.limits import MANUAL

MOVE_BINDINGS: dict[str, tuple[int, int]] = {
    "i": (1, 0),
    "o": (1, -1),
    "u": (1, 1),
    "j": (0, 1),
    "l": (0, -1),
    ",": (-1, 0),
    ".": (-1, 1),
    "m": (-1, -1),
}
"""Key -> (linear direction, angular direction); angular + is counter-clockwise (left)."""

SPEED_BINDINGS: dict[str, tuple[float, float]] = {
    "q": (1.1, 1.1),
    "z": (0.9, 0.9),
    "w": (1.1, 1.0),
    "x": (0.9, 1.0),
    "e": (1.0, 1.1),
    "c": (1.0, 0.9),
}
"""Key -> (linear speed factor, angular speed factor)."""

RESUME_KEY = "r"
"""Stop driving and tell the robot to resume its plan."""
RESUME_S = 3.0
"""Seconds the resume is repeated for (the robot takes it once released: 0.5 s of deadman and
its 1 s hold)."""

DEFAULT_SPEED = 0.5
"""Initial linear speed, m/s (teleop_twist_keyboard's default)."""
DEFAULT_TURN = 1.0
"""Initial angular speed, rad/s (teleop_twist_keyboard's default)."""

HELP_TEXT = """\
Drive the BalanceBot from the keyboard (latched: a command holds until the next key)
---------------------------
Moving around:
   u    i    o
   j    k    l
   m    ,    .

k, space or any other key : stop
r : stop and resume the plan (the next key drives again)
q/z : increase/decrease both speeds by 10%
w/x : increase/decrease linear speed only by 10%
e/c : increase/decrease angular speed only by 10%
Esc or Ctrl-C : quit (sends a zero command)"""


@dataclass(frozen=True)
class TeleopLimits:
    """Upper bounds on the speeds the keys can reach.

    max_speed: linear speed cap, m/s. max_turn: angular speed cap, rad/s. By default the drive
    limits' manual caps (:func:`balancebot.model.limits.manual_caps`).
    """

    max_speed: float = MANUAL.linear
    max_turn: float = MANUAL.angular

    def __post_init__(self) -> None:
        if not (self.max_speed > 0.0 and self.max_turn > 0.0):
            raise ValueError("speed limits must be positive")


@dataclass(frozen=True)
class TeleopState:
    """Speeds and the latched direction.

    speed: linear speed scale, m/s. turn: angular speed scale, rad/s.
    linear_dir, angular_dir: the latched direction, each -1, 0 or +1.
    """

    speed: float = DEFAULT_SPEED
    turn: float = DEFAULT_TURN
    linear_dir: int = 0
    angular_dir: int = 0

    @property
    def linear(self) -> float:
        """Commanded linear velocity, m/s."""
        return self.linear_dir * self.speed

    @property
    def angular(self) -> float:
        """Commanded angular velocity, rad/s (+ turns left)."""
        return self.angular_dir * self.turn


def initial_state(
    speed: float = DEFAULT_SPEED, turn: float = DEFAULT_TURN, limits: TeleopLimits | None = None
) -> TeleopState:
    """A stopped state with the given speeds; raises ValueError outside ``(0, limit]``."""
    limits = limits or TeleopLimits()
    if not 0.0 < speed <= limits.max_speed:
        raise ValueError(f"speed must be in (0, {limits.max_speed}] m/s, got {speed}")
    if not 0.0 < turn <= limits.max_turn:
        raise ValueError(f"turn must be in (0, {limits.max_turn}] rad/s, got {turn}")
    return TeleopState(speed=speed, turn=turn)


def handle_key(state: TeleopState, key: str, limits: TeleopLimits | None = None) -> TeleopState:
    """The state after pressing ``key`` (a single character)."""
    limits = limits or TeleopLimits()
    if key in MOVE_BINDINGS:
        linear_dir, angular_dir = MOVE_BINDINGS[key]
        return replace(state, linear_dir=linear_dir, angular_dir=angular_dir)
    if key in SPEED_BINDINGS:
        speed_factor, turn_factor = SPEED_BINDINGS[key]
        return replace(
            state,
            speed=min(limits.max_speed, state.speed * speed_factor),
            turn=min(limits.max_turn, state.turn * turn_factor),
        )
    return replace(state, linear_dir=0, angular_dir=0)


def twist_message(state: TeleopState) -> dict:
    """The ``NS/robot/cmd_vel`` payload (docs/interface.md, "Zenoh") for ``state``."""
    return {"version": 1, "linear": state.linear, "angular": state.angular}


def status_line(state: TeleopState, heard: bool | None = None, resuming: bool = False) -> str:
    """One line for the screen: the speed scales, the command being sent (or, ``resuming``,
    that the plan has the robot back) and, when ``heard`` is known, whether anything subscribes
    to the commands."""
    sending = (
        "plan resumed: sending nothing (any key drives)"
        if resuming
        else f"sending linear {state.linear:+.2f} m/s  angular {state.angular:+.2f} rad/s"
    )
    line = f"speed {state.speed:.2f} m/s  turn {state.turn:.2f} rad/s  |  {sending}"
    if heard is None:
        return line
    return line + ("  |  robot listening" if heard else "  |  no robot listening")


def robot_line(telemetry: dict | None) -> str:
    """One line for the screen from the robot's latest telemetry message: its state, the gate
    to pass next and the count, what the collision monitor is doing, wrong-way passes and
    contact."""
    if not isinstance(telemetry, dict):
        return "robot: no telemetry yet"
    parts = [f"robot: {telemetry.get('state', '?')}"]
    if telemetry.get("next_gate") is not None:
        parts.append(f"next gate {telemetry['next_gate']}")
    if "gates_passed" in telemetry:
        laps = f"{telemetry.get('laps', 0)}/{telemetry.get('laps_requested', '?')}"
        parts.append(f"gates {telemetry['gates_passed']}, laps {laps}")
    guard = telemetry.get("guard")
    if isinstance(guard, dict) and guard.get("mode") != "off":
        state = str(guard.get("state", "?"))
        parts.append(f"guard {state}" + (f": {guard['obstacle']}" if guard.get("obstacle") else ""))
    if telemetry.get("wrong_way"):
        parts.append(f"wrong way x{telemetry['wrong_way']}")
    if telemetry.get("contact"):
        parts.append("CONTACT")
    return "  |  ".join(parts)
