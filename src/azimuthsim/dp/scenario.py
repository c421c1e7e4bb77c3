"""DP scenarios: TOML files (shipped ones selectable by name, or a user's), validated.

Degrees appear in the files (headings, directions) and are converted here; unknown keys,
impossible layouts (a thruster outside the hull, zero thrust limits), periods that do not divide
and unknown thruster names in faults are rejected with a ParameterError/TimingError.

File layout (see src/azimuthsim/dp/scenarios/*.toml for complete examples)::

    name, description, duration_s, seed, metrics_start_s
    [timing]      outer_period_s, inner_period_s, vessel_period_s
    [vessel]      model, initial_north_m, initial_east_m, initial_heading_deg
    [thrusters]   layout = "hysy286" | "path.toml"   (or [[thrusters.thruster]] tables)
    [setpoint]    north_m, east_m, heading_deg, [[setpoint.change]] time_s, north_m, ...
    [environment] see azimuthsim.dp.environment.environment_from_table
    [controller]  see azimuthsim.dp.dp_controller.controller_from_table
    [noise]       position_std_m, heading_std_deg
    [[fault]]     time_s, thruster, kind = "motors-lost" | "thruster-lost", motors
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from azimuthsim.dp.dp_controller import DPControllerParams, controller_from_table
from azimuthsim.dp.environment import EnvironmentParams, environment_from_table
from azimuthsim.dp.layout import ThrusterSpec, check_inside_hull, layout_from_list, load_layout
from azimuthsim.dp.vessel import VesselParams, load_vessel
from azimuthsim.errors import ParameterError, finite_number
from azimuthsim.io import load_named_toml
from azimuthsim.timing import Clock, seconds_to_ns

SCENARIO_NAMES = ("station-keeping", "setpoint-move", "heading-change", "weather-reversal",
                  "motors-lost", "thruster-lost", "current-only", "current-head")


@dataclass(frozen=True, slots=True)
class SetpointChange:
    time_s: float
    north_m: float
    east_m: float
    heading_rad: float


@dataclass(frozen=True, slots=True)
class Fault:
    time_s: float
    thruster: str
    kind: str  # "motors-lost" | "thruster-lost"
    motors: int  # motors lost (motors-lost)


@dataclass(frozen=True, slots=True)
class DPScenario:
    name: str
    description: str
    duration_s: float
    seed: int
    outer_period_s: float
    inner_period_s: float
    vessel_period_s: float
    vessel: VesselParams
    thrusters: tuple[ThrusterSpec, ...]
    initial_eta_n: tuple[float, float, float]
    setpoints: tuple[SetpointChange, ...]  # first one at t = 0
    environment: EnvironmentParams
    controller: DPControllerParams
    position_noise_std_m: float
    heading_noise_std_rad: float
    faults: tuple[Fault, ...]
    metrics_start_s: float = 0.0  # metrics leave out the start-up transient before this

    @property
    def clock(self) -> Clock:
        return Clock.from_seconds(inner_period_s=self.inner_period_s,
                                  outer_period_s=self.outer_period_s)

    @property
    def vessel_ratio(self) -> int:
        return seconds_to_ns(self.vessel_period_s, name="vessel period") // (
            self.clock.inner_period_ns)

    def setpoint_at(self, t_s: float) -> SetpointChange:
        current = self.setpoints[0]
        for sp in self.setpoints[1:]:
            if sp.time_s <= t_s:
                current = sp
        return current


TOP_KEYS = {"name", "description", "duration_s", "seed", "metrics_start_s", "timing", "vessel",
            "thrusters", "setpoint", "environment", "controller", "noise", "fault"}


def _table(data: dict[str, Any], key: str, allowed: set[str], where: str) -> dict[str, Any]:
    t = data.get(key, {})
    if not isinstance(t, dict):
        raise ParameterError(f"{where}: [{key}] must be a table")
    unknown = sorted(set(t) - allowed)
    if unknown:
        raise ParameterError(f"{where}: unknown key {key}.{unknown[0]} (allowed: "
                             f"{', '.join(sorted(allowed))})")
    return t


def _num(t: dict[str, Any], key: str, where: str, default: float | None = None, *,
         positive: bool = False, non_negative: bool = False) -> float:
    if key not in t:
        if default is None:
            raise ParameterError(f"{where}: missing {key}")
        return default
    v = finite_number(t[key], f"{where}: {key}", ParameterError)
    if positive and not v > 0:
        raise ParameterError(f"{where}: {key} = {v!r} is out of range: allowed 0 < x")
    if non_negative and not v >= 0:
        raise ParameterError(f"{where}: {key} = {v!r} is out of range: allowed 0 <= x")
    return v


def _timing(data: dict[str, Any], source: str) -> tuple[float, float, float, float]:
    """(duration, outer, inner, vessel period) in s, checked against each other."""
    timing = _table(data, "timing", {"outer_period_s", "inner_period_s", "vessel_period_s"},
                    source)
    duration = _num(data, "duration_s", source, positive=True)
    outer = _num(timing, "outer_period_s", source, 1.0, positive=True)
    inner = _num(timing, "inner_period_s", source, 0.01, positive=True)
    vessel_period = _num(timing, "vessel_period_s", source, 0.1, positive=True)
    clock = Clock.from_seconds(inner_period_s=inner, outer_period_s=outer)
    clock.ticks_for(duration)
    v_ns = seconds_to_ns(vessel_period, name="vessel period")
    if v_ns % clock.inner_period_ns != 0 or clock.outer_period_ns % v_ns != 0:
        raise ParameterError(f"{source}: vessel period {vessel_period:g} s must be an integer "
                             f"multiple of the inner period {inner:g} s and divide the outer "
                             f"period {outer:g} s")
    if vessel_period > 0.1 + 1e-12:
        raise ParameterError(f"{source}: vessel period {vessel_period:g} s is out of range: "
                             "the vessel runs at 10 Hz or faster (<= 0.1 s)")
    return duration, outer, inner, vessel_period


def _thruster_specs(data: dict[str, Any], source: str) -> tuple[ThrusterSpec, ...]:
    thr_t = _table(data, "thrusters", {"layout", "thruster"}, source)
    if "thruster" in thr_t:
        if "layout" in thr_t:
            raise ParameterError(f"{source}: give either thrusters.layout or "
                                 "[[thrusters.thruster]], not both")
        return tuple(layout_from_list(thr_t["thruster"], source))
    layout = thr_t.get("layout", "hysy286")
    if not isinstance(layout, str):
        raise ParameterError(f"{source}: thrusters.layout must be a string")
    return tuple(load_layout(layout))


def _setpoints(data: dict[str, Any], source: str,
               initial: tuple[float, float, float]) -> tuple[SetpointChange, ...]:
    sp_t = _table(data, "setpoint", {"north_m", "east_m", "heading_deg", "change"}, source)
    first = SetpointChange(0.0, _num(sp_t, "north_m", source, initial[0]),
                           _num(sp_t, "east_m", source, initial[1]),
                           math.radians(_num(sp_t, "heading_deg", source,
                                             math.degrees(initial[2]))))
    changes = [first]
    raw_changes = sp_t.get("change", [])
    if not isinstance(raw_changes, list):
        raise ParameterError(f"{source}: setpoint.change must be a list of tables")
    for i, c in enumerate(raw_changes):
        where = f"{source} setpoint.change #{i + 1}"
        if not isinstance(c, dict):
            raise ParameterError(f"{where}: must be a table")
        bad = sorted(set(c) - {"time_s", "north_m", "east_m", "heading_deg"})
        if bad:
            raise ParameterError(f"{where}: unknown key '{bad[0]}'")
        prev = changes[-1]
        changes.append(SetpointChange(
            _num(c, "time_s", where, non_negative=True),
            _num(c, "north_m", where, prev.north_m), _num(c, "east_m", where, prev.east_m),
            math.radians(_num(c, "heading_deg", where, math.degrees(prev.heading_rad)))))
        if changes[-1].time_s < prev.time_s:
            raise ParameterError(f"{where}: setpoint changes must be in time order")
    return tuple(changes)


def _fault(f: Any, where: str, names: dict[str, ThrusterSpec]) -> Fault:
    if not isinstance(f, dict):
        raise ParameterError(f"{where}: must be a table")
    bad = sorted(set(f) - {"time_s", "thruster", "kind", "motors"})
    if bad:
        raise ParameterError(f"{where}: unknown key '{bad[0]}'")
    name, kind = f.get("thruster"), f.get("kind")
    if name not in names:
        raise ParameterError(f"{where}: unknown thruster {name!r} (layout has "
                             f"{', '.join(names)})")
    if kind not in ("motors-lost", "thruster-lost"):
        raise ParameterError(f"{where}: kind must be 'motors-lost' or 'thruster-lost'")
    motors = f.get("motors", 0)
    if kind == "motors-lost":
        spec = names[name]
        if spec.kind != "azimuth" or not spec.hydraulic:
            raise ParameterError(f"{where}: motors-lost needs a hydraulic azimuth thruster")
        if isinstance(motors, bool) or not isinstance(motors, int) or motors < 1:
            raise ParameterError(f"{where}: motors must be a positive integer")
    return Fault(_num(f, "time_s", where, non_negative=True), str(name), str(kind), int(motors))


def _faults(data: dict[str, Any], source: str,
            specs: tuple[ThrusterSpec, ...]) -> tuple[Fault, ...]:
    raw_faults = data.get("fault", [])
    if not isinstance(raw_faults, list):
        raise ParameterError(f"{source}: fault must be a list of [[fault]] tables")
    names = {s.name: s for s in specs}
    return tuple(_fault(f, f"{source} fault #{i + 1}", names) for i, f in enumerate(raw_faults))


def scenario_from_dict(data: dict[str, Any], source: str) -> DPScenario:
    unknown = sorted(set(data) - TOP_KEYS)
    if unknown:
        raise ParameterError(f"{source}: unknown key '{unknown[0]}' (allowed: "
                             f"{', '.join(sorted(TOP_KEYS))})")
    vessel_t = _table(data, "vessel", {"model", "initial_north_m", "initial_east_m",
                                       "initial_heading_deg"}, source)
    noise_t = _table(data, "noise", {"position_std_m", "heading_std_deg"}, source)
    duration, outer, inner, vessel_period = _timing(data, source)
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ParameterError(f"{source}: seed must be a non-negative integer, got {seed!r}")

    model = vessel_t.get("model", "hysy286")
    if not isinstance(model, str):
        raise ParameterError(f"{source}: vessel.model must be a string")
    vessel = load_vessel(model)
    initial = (_num(vessel_t, "initial_north_m", source, 0.0),
               _num(vessel_t, "initial_east_m", source, 0.0),
               math.radians(_num(vessel_t, "initial_heading_deg", source, 0.0)))
    specs = _thruster_specs(data, source)
    check_inside_hull(specs, vessel.length_m, vessel.beam_m)
    changes = _setpoints(data, source, initial)

    env_t = data.get("environment", {})
    ctrl_t = data.get("controller", {})
    if not isinstance(env_t, dict) or not isinstance(ctrl_t, dict):
        raise ParameterError(f"{source}: [environment] and [controller] must be tables")
    environment = environment_from_table(env_t)
    controller = controller_from_table(ctrl_t)
    faults = _faults(data, source, specs)

    desc = data.get("description", "")
    name = data.get("name", Path(source).stem)
    if not isinstance(desc, str) or not isinstance(name, str):
        raise ParameterError(f"{source}: name and description must be strings")
    return DPScenario(
        name=name, description=desc, duration_s=duration, seed=seed, outer_period_s=outer,
        inner_period_s=inner, vessel_period_s=vessel_period, vessel=vessel, thrusters=specs,
        initial_eta_n=initial, setpoints=tuple(changes), environment=environment,
        controller=controller,
        position_noise_std_m=_num(noise_t, "position_std_m", source, 0.0, non_negative=True),
        heading_noise_std_rad=math.radians(_num(noise_t, "heading_std_deg", source, 0.0,
                                                non_negative=True)),
        faults=tuple(faults),
        metrics_start_s=_num(data, "metrics_start_s", source, 0.0, non_negative=True),
    )


def load_scenario(name_or_path: str) -> DPScenario:
    """A shipped scenario by name (see SCENARIO_NAMES) or a user's TOML file."""
    data, source, _text = load_named_toml(str(name_or_path), SCENARIO_NAMES, "azimuthsim.dp",
                                          "scenarios", "scenario", ParameterError)
    return scenario_from_dict(data, source)
