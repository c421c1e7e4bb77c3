"""Operator actions on a running DP simulation: what the live console's controls send
(docs/console-protocol.md) and what its action log replays (``azimuthsim dp --replay``).

An action arrives as a JSON object in edge units (degrees, kN, kN*m) and is parsed here, once,
into a frozen record in SI units (:func:`parse_action`); anything malformed, of the wrong type,
not finite or out of range is refused with an InputError that names the field, its unit and
the allowed range. The live console and the replay both parse the logged message with this
function, so that they apply the same action (the one rule for both).

The actions take effect at an outer tick, as step 1 of the tick order (dp.engine), after the
scenario's own faults: the operator's controls reach the DP controller and the allocation
when they next run.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

from azimuthsim.dp.environment import EnvironmentChange, EnvironmentParams
from azimuthsim.errors import InputError, ParameterError

MODES = ("dp", "joystick")
"""dp: the DP controller holds the setpoint; joystick: the operator's force demand goes to the
allocation directly (the DP controller is off)."""

MAX_SETPOINT_M = 10_000.0
"""|north|, |east| of a setpoint: within 10 km of the origin."""

MAX_JOYSTICK_FORCE_N = 1.0e7
MAX_JOYSTICK_MOMENT_NM = 1.0e9
"""|surge|, |sway| up to 10 MN and |yaw| up to 1 GN*m: far beyond any DP vessel's thrusters
(the allocation reports what it cannot deliver as shortfall), yet finite."""

WEATHER_FIELDS: dict[str, tuple[str, str, bool]] = {
    # message key -> (EnvironmentParams field, edge unit, in degrees)
    "wind_speed_m_per_s": ("wind_speed_m_per_s", "m/s", False),
    "wind_from_deg": ("wind_from_n_rad", "deg", True),
    "current_speed_m_per_s": ("current_speed_m_per_s", "m/s", False),
    "current_to_deg": ("current_to_n_rad", "deg", True),
    "hs_m": ("significant_wave_height_m", "m", False),
    "tp_s": ("peak_period_s", "s", False),
    "wave_from_deg": ("wave_from_n_rad", "deg", True),
}


@dataclass(frozen=True, slots=True)
class SetSetpoint:
    north_m: float
    east_m: float
    heading_rad: float | None  # None: keep the setpoint's heading


@dataclass(frozen=True, slots=True)
class SetHeading:
    heading_rad: float


@dataclass(frozen=True, slots=True)
class SetMode:
    mode: str


@dataclass(frozen=True, slots=True)
class Joystick:
    surge_N: float
    sway_N: float
    yaw_Nm: float


@dataclass(frozen=True, slots=True)
class Weather:
    """New values of some of the environment's parameters (EnvironmentParams fields, SI)."""

    values: tuple[tuple[str, float], ...]


@dataclass(frozen=True, slots=True)
class Squall:
    """A squall: the wind (only) freshens by :data:`SQUALL_SCALE` and veers by
    :data:`SQUALL_VEER_RAD` within :data:`SQUALL_RISE_S`, holds for :data:`SQUALL_HOLD_S` and
    dies away over :data:`SQUALL_DECAY_S` (:func:`squall_changes`)."""


SQUALL_SCALE = 1.7
SQUALL_VEER_RAD = math.radians(45.0)
SQUALL_RISE_S = 30.0
SQUALL_HOLD_S = 240.0
SQUALL_DECAY_S = 120.0
"""A squall's shape (assumed, of the order of squalls met offshore: a front that raises the
wind by well over half and turns it by tens of degrees within a minute or so, for some
minutes; DNV-RP-C205 calls squalls "strong winds ... of short duration", minutes to an hour):
12 m/s becomes 20 m/s in 30 s, 45 deg veered, for 4 min, then dies away over 2 min. Wind only;
the waves and the current do not follow so fast."""


def squall_changes(t_s: float) -> tuple[EnvironmentChange, EnvironmentChange]:
    """The two wind-only changes of a squall starting at ``t_s``: up, and back after the hold."""
    up = EnvironmentChange(time_s=t_s, rotate_rad=SQUALL_VEER_RAD, ramp_s=SQUALL_RISE_S,
                           scale=SQUALL_SCALE, applies_to="wind")
    down = EnvironmentChange(time_s=t_s + SQUALL_RISE_S + SQUALL_HOLD_S,
                             rotate_rad=-SQUALL_VEER_RAD, ramp_s=SQUALL_DECAY_S,
                             scale=1.0 / SQUALL_SCALE, applies_to="wind")
    return up, down


@dataclass(frozen=True, slots=True)
class LoseMotors:
    thruster: str
    motors: int


@dataclass(frozen=True, slots=True)
class LoseThruster:
    thruster: str


@dataclass(frozen=True, slots=True)
class Restore:
    """The thruster available again with all its motors."""

    thruster: str


@dataclass(frozen=True, slots=True)
class SetAllocator:
    allocator: str


@dataclass(frozen=True, slots=True)
class SetThrusters:
    """``ideal`` (every azimuth turns at once) or a slewing parameter set of the hydraulic
    azimuths (a shipped set's name)."""

    name: str


@dataclass(frozen=True, slots=True)
class Reset:
    """The scenario's start again: vessel, thrusters, weather, controls; the clock runs on."""


Action = (SetSetpoint | SetHeading | SetMode | Joystick | Weather | Squall | LoseMotors
          | LoseThruster | Restore | SetAllocator | SetThrusters | Reset)

SIMULATION_TYPES = ("setpoint", "heading", "mode", "joystick", "weather", "squall", "fault",
                    "restore", "allocator", "thrusters", "reset")
"""Message types that change the simulation (logged and replayed)."""

PACING_TYPES = ("pause", "resume", "speed")
"""Message types of the live console's pacing (logged, not replayed: console.live)."""


def shown(v: Any, limit: int = 40) -> str:
    """A value as an error message shows it: its repr, cut short."""
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) >= 10**30:
        return f"an integer of {len(str(abs(v)))} digits"
    text = repr(v)
    return text if len(text) <= limit else text[:limit] + "..."


def as_float(v: Any) -> float | None:
    """``v`` as a finite float, or None (not a number, a bool, an integer beyond floats)."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        return None
    try:
        x = float(v)
    except OverflowError:
        return None
    return x if math.isfinite(x) else None


def _number(msg: Mapping[str, Any], key: str, unit: str, lo: float, hi: float,
            where: str) -> float:
    v = msg.get(key)
    x = as_float(v)
    if x is None or not lo <= x <= hi:
        raise InputError(f"{where}: {key} must be a finite number within [{lo:g}, {hi:g}] "
                         f"{unit}, got {shown(v)}")
    return x


def check_keys(msg: Mapping[str, Any], required: tuple[str, ...], optional: tuple[str, ...] = ()
          ) -> None:
    where = str(msg.get("type"))
    unknown = sorted(set(msg) - {"type", *required, *optional})
    if unknown:
        allowed = ", ".join((*required, *optional)) or "none"
        raise InputError(f"{where}: unknown field {shown(unknown[0])} (fields: {allowed})")
    missing = [k for k in required if k not in msg]
    if missing:
        raise InputError(f"{where}: missing field {missing[0]!r}")


def _name(msg: Mapping[str, Any], key: str, allowed: tuple[str, ...], where: str) -> str:
    v = msg.get(key)
    if not isinstance(v, str) or v not in allowed:
        raise InputError(f"{where}: {key} must be one of {', '.join(allowed)}, got {shown(v)}")
    return v


def _heading(msg: Mapping[str, Any], where: str) -> float:
    return math.radians(_number(msg, "heading_deg", "deg", -360.0, 360.0, where))


def _setpoint(msg: Mapping[str, Any]) -> Action:
    check_keys(msg, ("north_m", "east_m"), ("heading_deg",))
    n = _number(msg, "north_m", "m", -MAX_SETPOINT_M, MAX_SETPOINT_M, "setpoint")
    e = _number(msg, "east_m", "m", -MAX_SETPOINT_M, MAX_SETPOINT_M, "setpoint")
    h = _heading(msg, "setpoint") if msg.get("heading_deg") is not None else None
    return SetSetpoint(n, e, h)


def _weather(msg: Mapping[str, Any]) -> Action:
    check_keys(msg, (), tuple(WEATHER_FIELDS))
    values = []
    for key, (field, unit, in_deg) in WEATHER_FIELDS.items():
        if key not in msg:
            continue
        if in_deg:
            values.append((field, math.radians(_number(msg, key, unit, -360.0, 360.0,
                                                       "weather"))))
        else:
            v = as_float(msg.get(key))
            if v is None:
                raise InputError(f"weather: {key} must be a finite number ({unit}), got "
                                 f"{shown(msg.get(key))}")
            values.append((field, v))
    if not values:
        raise InputError(f"weather: give at least one of {', '.join(WEATHER_FIELDS)}")
    # the ranges of EnvironmentParams' fields (one rule): its validation names field, unit
    # and range
    try:
        replace(EnvironmentParams(), **dict[str, Any](values))
    except ParameterError as exc:
        names = {f: k for k, (f, _, _) in WEATHER_FIELDS.items()}
        text = str(exc)
        for field, key in names.items():  # the message's own key, not the scenario file's
            text = text.replace(f"environment.{field}", key)
        raise InputError(f"weather: {text}") from None
    return Weather(tuple(values))


def _fault(msg: Mapping[str, Any], thrusters: Mapping[str, int]) -> Action:
    kind = msg.get("kind")
    if kind == "motors-lost":
        check_keys(msg, ("thruster", "kind", "motors"))
    else:
        check_keys(msg, ("thruster", "kind"))
    name = _name(msg, "thruster", tuple(thrusters), "fault")
    if kind == "thruster-lost":
        return LoseThruster(name)
    if kind != "motors-lost":
        raise InputError(f"fault: kind must be motors-lost or thruster-lost, got {kind!r}")
    installed = thrusters[name]
    if installed == 0:
        raise InputError(f"fault: {name} has no hydraulic slewing motors to lose")
    k = msg.get("motors")
    if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= installed:
        raise InputError(f"fault: motors must be an integer within [1, {installed}] for "
                         f"{name}, got {shown(k)}")
    return LoseMotors(name, k)


def parse_action(msg: Any, *, thrusters: Mapping[str, int], allocators: tuple[str, ...],
                 thruster_sets: tuple[str, ...]) -> Action:
    """The action of a control message (module docstring), or InputError.

    ``thrusters``: name -> slewing motors installed (0 for a tunnel or an ideal azimuth) of the
    layout; ``allocators`` and ``thruster_sets``: the names allowed."""
    if not isinstance(msg, Mapping):
        raise InputError(f"a control must be a JSON object, got {type(msg).__name__}")
    kind = msg.get("type")
    if not isinstance(kind, str) or kind not in SIMULATION_TYPES:
        raise InputError(f"unknown control type {shown(kind)} (types: "
                         f"{', '.join((*SIMULATION_TYPES, *PACING_TYPES))})")
    if kind == "setpoint":
        return _setpoint(msg)
    if kind == "heading":
        check_keys(msg, ("heading_deg",))
        return SetHeading(_heading(msg, "heading"))
    if kind == "mode":
        check_keys(msg, ("mode",))
        return SetMode(_name(msg, "mode", MODES, "mode"))
    if kind == "joystick":
        check_keys(msg, ("surge_kN", "sway_kN", "yaw_kNm"))
        f, m = MAX_JOYSTICK_FORCE_N / 1e3, MAX_JOYSTICK_MOMENT_NM / 1e3
        return Joystick(1e3 * _number(msg, "surge_kN", "kN", -f, f, "joystick"),
                        1e3 * _number(msg, "sway_kN", "kN", -f, f, "joystick"),
                        1e3 * _number(msg, "yaw_kNm", "kN*m", -m, m, "joystick"))
    if kind == "weather":
        return _weather(msg)
    if kind == "fault":
        return _fault(msg, thrusters)
    if kind == "restore":
        check_keys(msg, ("thruster",))
        return Restore(_name(msg, "thruster", tuple(thrusters), "restore"))
    if kind == "allocator":
        check_keys(msg, ("allocator",))
        return SetAllocator(_name(msg, "allocator", allocators, "allocator"))
    if kind == "thrusters":
        check_keys(msg, ("set",))
        return SetThrusters(_name(msg, "set", thruster_sets, "thrusters"))
    if kind == "squall":
        check_keys(msg, ())
        return Squall()
    check_keys(msg, ())
    return Reset()
