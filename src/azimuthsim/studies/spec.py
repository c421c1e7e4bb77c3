"""Study specifications: TOML files (shipped ones by name, or a user's), validated into frozen
objects before anything runs.

A spec names a base case of one model (``step``: one slewing step; ``dp``: a DP run;
``synthetic``: a cheap stand-in for testing and measuring the machinery), the parameters it
varies (a grid, seeded random draws, or both: every draw at every grid point) and the metrics
to keep; optionally a bisection per case that finds the largest value of one parameter for which
the metrics stay within limits. Layout (every key in docs/studies.md)::

    name, description, report = "summary" | "envelope" | "capability" | "monte-carlo", metrics
    [base]        model = "step" | "dp" | "synthetic", then fixed parameters of that model
    [grid]        parameter = [values, ...]                  (cartesian product, in file order)
    [random]      rng_seed, draws
    [random.parameters.NAME]  distribution = "uniform" | "normal" | "integers" | "choice", ...
    [bisection]   parameter, low, high, steps, [bisection.limits] metric = upper limit

Unknown keys, empty grids, wrong types and out-of-range values raise :class:`SpecError` naming
the key and what is allowed (the CLI turns it into one line and exit code 2).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from azimuthsim.errors import InputError
from azimuthsim.io import load_named_toml


class SpecError(InputError):
    """A study spec is invalid (unknown key, empty grid, wrong type, bad range, ...)."""


# --------------------------------------------------------------------------- model parameters


@dataclass(frozen=True, slots=True)
class Param:
    """One parameter a model accepts: its type, default (None: the model's own) and check."""

    name: str
    kind: type  # float, int, bool or str
    doc: str
    default: Any = None
    check: Callable[[Any], str | None] | None = None  # returns what is allowed, or None
    choices: tuple[str, ...] = ()


def _positive(v: Any) -> str | None:
    return None if v > 0 else "0 < x"


def _non_negative(v: Any) -> str | None:
    return None if v >= 0 else "0 <= x"


def _beaufort(v: Any) -> str | None:
    return None if 0 <= v <= 11 else "0 <= x <= 11 (DNV-ST-0111 Table 2-1)"


def _scale(v: Any) -> str | None:
    return None if 0 <= v <= 10 else "0 <= x <= 10"


STEP_PARAMS: tuple[Param, ...] = (
    Param("params", str, "slewing parameter set: fs3510-paper, fs3510-physical, "
          "fs3510-realistic or FILE.toml",
          "fs3510-paper"),
    Param("turn_angle_deg", float, "commanded turn from the initial azimuth, deg", 90.0),
    Param("initial_deg", float, "initial azimuth, deg", 0.0),
    Param("optimize", bool, "shortest-direction optimizer (eq. 10)", True),
    Param("duration_s", float, "simulated time, s", 120.0, _positive),
    Param("outer_period_s", float, "outer (DP) loop period, s", 1.0, _positive),
    Param("inner_period_s", float, "inner (hydraulic) loop period, s", 0.01, _positive),
    Param("load_torque_Nm", float, "load torque at the motor shaft, N*m", 0.0),
    Param("healthy_motors", int, "healthy motors (default: all installed)", None,
          _non_negative),
    Param("tolerance_deg", float, "a turn is complete within this of its target, deg", 1.0,
          _positive),
)

DP_PARAMS: tuple[Param, ...] = (
    Param("scenario", str, "DP scenario: a shipped name or FILE.toml", "station-keeping"),
    Param("thrusters", str, "thruster model", "hydraulic", choices=("ideal", "hydraulic")),
    Param("allocator", str, "thrust allocation", "qp-slew", choices=("pinv", "qp", "qp-slew")),
    Param("duration_s", float, "simulated time, s (default: the scenario's)", None, _positive),
    Param("metrics_start_s", float, "metrics from this time on, s (default: the scenario's)",
          None, _non_negative),
    Param("seed", int, "random seed of the environment (default: the scenario's)", None,
          _non_negative),
    Param("environment_heading_deg", float,
          "wind, waves and current all come from this direction, relative to the heading "
          "setpoint, clockwise, deg (default: the scenario's own directions)"),
    Param("beaufort", float, "wind, Hs, Tp and current from DNV-ST-0111 Table 2-1 "
          "(interpolated; default: the scenario's magnitudes)", None, _beaufort),
    Param("environment_scale", float, "factor on wind speed, current speed and Hs", 1.0,
          _scale),
    Param("thruster_lost", str, "thruster lost at fault_time_s (\"\": none)", ""),
    Param("fault_time_s", float, "time the thruster is lost, s (default: metrics_start_s)",
          None, _non_negative),
    Param("slewing_params", str, "slewing parameter set of every hydraulic azimuth "
          "(\"\": the layout's, fs3510-realistic for HYSY 286)", ""),
)

SYNTHETIC_PARAMS: tuple[Param, ...] = (
    Param("x", float, "input; the metric value equals it", 0.0),
    Param("sleep_s", float, "wall time the case takes, s", 0.0, _non_negative),
    Param("fail", bool, "raise an error instead of returning", False),
    Param("marker_dir", str, "if set, a file named after the case and the worker's pid is "
          "created here when the case starts (a test aid)", ""),
)

MODEL_PARAMS: dict[str, tuple[Param, ...]] = {
    "step": STEP_PARAMS, "dp": DP_PARAMS, "synthetic": SYNTHETIC_PARAMS,
}

STEP_METRICS = (
    "time_to_complete_s", "time_to_90_percent_s", "settling_time_s", "peak_slew_rate_rad_per_s",
    "mean_slew_rate_rad_per_s", "change_in_first_outer_period_rad",
    "peak_motor_speed_rad_per_s", "max_pressure_Pa", "peak_pump_flow_m3_per_s",
    "final_azimuth_error_rad", "slew_window_ahead_rad", "slew_window_back_rad",
)
DP_METRICS = (  # azimuthsim.dp.metrics.dp_metrics without its duration_s / metrics_from_s
    "rms_position_error_m", "max_position_error_m", "max_heading_error_deg",
    "rms_heading_error_deg", "time_outside_footprint_s", "shaft_energy_MJ",
    "total_azimuth_travel_deg", "rms_allocation_shortfall_force_kN",
    "max_allocation_shortfall_force_kN", "max_allocation_shortfall_moment_kNm",
)
SYNTHETIC_METRICS = ("value",)
MODEL_METRICS: dict[str, tuple[str, ...]] = {
    "step": STEP_METRICS, "dp": DP_METRICS, "synthetic": SYNTHETIC_METRICS,
}

REPORTS = ("summary", "envelope", "capability", "monte-carlo")
DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "std"),
                 "integers": ("low", "high"), "choice": ("values",)}
TOP_KEYS = ("name", "description", "report", "metrics", "base", "grid", "random", "bisection")
MAX_CASES = 1_000_000


# --------------------------------------------------------------------------- the spec objects


@dataclass(frozen=True, slots=True)
class Distribution:
    parameter: str
    kind: str  # uniform | normal | integers | choice
    a: float = 0.0  # low / mean
    b: float = 0.0  # high / std
    values: tuple[Any, ...] = ()


@dataclass(frozen=True, slots=True)
class RandomDraws:
    rng_seed: int
    draws: int
    distributions: tuple[Distribution, ...]  # sorted by parameter name


@dataclass(frozen=True, slots=True)
class Bisection:
    """Largest ``parameter`` in (low, high) for which every metric stays <= its limit.

    ``low`` is taken as held and ``high`` as not held without running them; each of ``steps``
    probes halves the bracket, so the answer is within (high - low) / 2**steps below the true
    limit (for a monotone criterion)."""

    parameter: str
    low: float
    high: float
    steps: int
    limits: tuple[tuple[str, float], ...]

    @property
    def resolution(self) -> float:
        return (self.high - self.low) / 2.0**self.steps


@dataclass(frozen=True, slots=True)
class StudySpec:
    name: str
    description: str
    source: str
    text: str  # the TOML as read (copied next to the results)
    model: str
    report: str
    metrics: tuple[str, ...]
    base: tuple[tuple[str, Any], ...]
    grid: tuple[tuple[str, tuple[Any, ...]], ...]
    random: RandomDraws | None
    bisection: Bisection | None

    @property
    def param_names(self) -> tuple[str, ...]:
        """The parameters the spec names (base, grid, random, bisection), in that order."""
        names = [k for k, _ in self.base] + [k for k, _ in self.grid]
        if self.random is not None:
            names += [d.parameter for d in self.random.distributions]
        if self.bisection is not None:
            names.append(self.bisection.parameter)
        return tuple(names)

    def param(self, name: str) -> Param:
        return {p.name: p for p in MODEL_PARAMS[self.model]}[name]


# --------------------------------------------------------------------------- validation


def _type_name(kind: type) -> str:
    return {float: "a number", int: "an integer", bool: "true or false", str: "a string"}[kind]


def check_value(p: Param, value: Any, where: str) -> Any:
    """``value`` converted to the parameter's type, or SpecError naming ``where``."""
    ok: bool
    if p.kind is float:
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        if ok and not math.isfinite(value):
            raise SpecError(f"{where} must be finite, got {value!r}")
        value = float(value) if ok else value
    elif p.kind is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif p.kind is bool:
        ok = isinstance(value, bool)
    else:
        ok = isinstance(value, str)
    if not ok:
        raise SpecError(f"{where} must be {_type_name(p.kind)}, got {value!r}")
    if p.choices and value not in p.choices:
        raise SpecError(f"{where} = {value!r} is not allowed: give one of "
                        f"{', '.join(p.choices)}")
    if p.check is not None:
        allowed = p.check(value)
        if allowed is not None:
            raise SpecError(f"{where} = {value!r} is out of range: allowed {allowed}")
    return value


def _table(data: Mapping[str, Any], key: str, where: str) -> dict[str, Any]:
    t = data.get(key, {})
    if not isinstance(t, dict):
        raise SpecError(f"{where}: [{key}] must be a table")
    return t


def _unknown(t: Mapping[str, Any], allowed: tuple[str, ...] | list[str], where: str,
             prefix: str) -> None:
    bad = [k for k in t if k not in allowed]
    if bad:
        raise SpecError(f"{where}: unknown key {prefix}{bad[0]} (allowed: "
                        f"{', '.join(allowed) if allowed else 'none'})")


def _number(t: Mapping[str, Any], key: str, where: str, *, integer: bool = False) -> Any:
    if key not in t:
        raise SpecError(f"{where}: missing key {key}")
    v = t[key]
    if isinstance(v, bool) or not isinstance(v, int if integer else int | float):
        raise SpecError(f"{where}: {key} must be {'an integer' if integer else 'a number'}, "
                        f"got {v!r}")
    if not integer and not math.isfinite(v):
        raise SpecError(f"{where}: {key} must be finite, got {v!r}")
    return int(v) if integer else float(v)


def _random(t: dict[str, Any], params: dict[str, Param], source: str) -> RandomDraws:
    _unknown(t, ("rng_seed", "draws", "parameters"), source, "random.")
    seed = _number(t, "rng_seed", f"{source} [random]", integer=True)
    draws = _number(t, "draws", f"{source} [random]", integer=True)
    if seed < 0:
        raise SpecError(f"{source}: random.rng_seed = {seed} is out of range: allowed 0 <= x")
    if not 1 <= draws <= MAX_CASES:
        raise SpecError(f"{source}: random.draws = {draws} is out of range: allowed "
                        f"1 <= x <= {MAX_CASES}")
    raw = t.get("parameters", {})
    if not isinstance(raw, dict) or not raw:
        raise SpecError(f"{source}: [random] needs at least one [random.parameters.NAME] table")
    dists = []
    for name in sorted(raw):
        where = f"{source} random.parameters.{name}"
        if name not in params:
            raise SpecError(f"{source}: unknown key random.parameters.{name} (allowed: "
                            f"{', '.join(params)})")
        d = raw[name]
        if not isinstance(d, dict):
            raise SpecError(f"{where} must be a table with distribution = ...")
        kind = d.get("distribution")
        if kind not in DISTRIBUTIONS:
            raise SpecError(f"{where}.distribution = {kind!r} is not allowed: give one of "
                            f"{', '.join(DISTRIBUTIONS)}")
        _unknown(d, ("distribution", *DISTRIBUTIONS[kind]), where, ".")
        p = params[name]
        if kind == "choice":
            vals = d.get("values")
            if not isinstance(vals, list) or not vals:
                raise SpecError(f"{where}.values must be a non-empty list")
            dists.append(Distribution(name, kind, values=tuple(
                check_value(p, v, f"{where}.values[{i}]") for i, v in enumerate(vals))))
            continue
        if kind == "integers" and p.kind not in (int, float):
            raise SpecError(f"{where}: integers needs a numeric parameter; {name} is "
                            f"{_type_name(p.kind)}")
        if kind in ("uniform", "normal") and p.kind is not float:
            raise SpecError(f"{where}: {kind} needs a real-valued parameter; {name} is "
                            f"{_type_name(p.kind)}")
        ka, kb = DISTRIBUTIONS[kind]
        a = _number(d, ka, where, integer=kind == "integers")
        b = _number(d, kb, where, integer=kind == "integers")
        if kind == "uniform" and not a < b:
            raise SpecError(f"{where}: low = {a} must be < high = {b}")
        if kind == "integers" and not a <= b:
            raise SpecError(f"{where}: low = {a} must be <= high = {b}")
        if kind == "normal" and not b > 0:
            raise SpecError(f"{where}: std = {b} is out of range: allowed 0 < x")
        dists.append(Distribution(name, kind, float(a), float(b)))
    return RandomDraws(seed, draws, tuple(dists))


def _bisection(t: dict[str, Any], params: dict[str, Param], metrics: tuple[str, ...],
               source: str) -> Bisection:
    where = f"{source} [bisection]"
    _unknown(t, ("parameter", "low", "high", "steps", "limits"), source, "bisection.")
    name = t.get("parameter")
    floats = [p.name for p in params.values() if p.kind is float]
    if name not in floats:
        raise SpecError(f"{source}: bisection.parameter = {name!r} is not allowed: give one of "
                        f"{', '.join(floats)}")
    low, high = _number(t, "low", where), _number(t, "high", where)
    check_value(params[name], low, f"{source}: bisection.low")
    check_value(params[name], high, f"{source}: bisection.high")
    if not low < high:
        raise SpecError(f"{source}: bisection.low = {low} must be < bisection.high = {high}")
    steps = _number(t, "steps", where, integer=True)
    if not 1 <= steps <= 30:
        raise SpecError(f"{source}: bisection.steps = {steps} is out of range: allowed "
                        "1 <= x <= 30")
    lim = t.get("limits")
    if not isinstance(lim, dict) or not lim:
        raise SpecError(f"{source}: [bisection.limits] must be a table metric = upper limit "
                        f"with at least one of {', '.join(metrics)}")
    _unknown(lim, metrics, source, "bisection.limits.")
    limits = tuple((m, _number(lim, m, f"{source} [bisection.limits]")) for m in lim)
    return Bisection(str(name), low, high, steps, limits)


def _grid(data: dict[str, Any], params: dict[str, Any], source: str
          ) -> list[tuple[str, tuple[Any, ...]]]:
    grid_t = _table(data, "grid", source)
    _unknown(grid_t, list(params), source, "grid.")
    grid = []
    for k, vals in grid_t.items():
        if not isinstance(vals, list):
            raise SpecError(f"{source}: grid.{k} must be a list of values, got {vals!r}")
        if not vals:
            raise SpecError(f"{source}: grid.{k} is empty: give at least one value")
        grid.append((k, tuple(check_value(params[k], v, f"{source}: grid.{k}[{i}]")
                              for i, v in enumerate(vals))))
    return grid


def _optional_table(data: dict[str, Any], key: str, source: str) -> dict[str, Any] | None:
    t = data.get(key)
    if t is not None and not isinstance(t, dict):
        raise SpecError(f"{source}: [{key}] must be a table")
    return t


def _each_parameter_once(source: str, sections: list[tuple[str, list[str]]]) -> None:
    seen: dict[str, str] = {}
    for section, names in sections:
        for k in names:
            if k in seen:
                raise SpecError(f"{source}: {k} is given in both [{seen[k]}] and [{section}]; "
                                "give each parameter in one place")
            seen[k] = section


def _metric_names(data: dict[str, Any], model: str, metrics_all: tuple[str, ...],
                  source: str) -> tuple[str, ...]:
    metrics_v = data.get("metrics", list(metrics_all))
    if not isinstance(metrics_v, list) or not metrics_v or not all(
            isinstance(m, str) for m in metrics_v):
        raise SpecError(f"{source}: metrics must be a non-empty list of names out of "
                        f"{', '.join(metrics_all)}")
    for m in metrics_v:
        if m not in metrics_all:
            raise SpecError(f"{source}: metrics: unknown metric {m!r} for model {model} "
                            f"(allowed: {', '.join(metrics_all)})")
    return tuple(metrics_v)


def _report_kind(data: dict[str, Any], model: str, grid: list[tuple[str, Any]],
                 random: Any, bisection: Any, source: str) -> str:
    report = data.get("report", "summary")
    if report not in REPORTS:
        raise SpecError(f"{source}: report = {report!r} is not allowed: give one of "
                        f"{', '.join(REPORTS)}")
    grid_names = [k for k, _ in grid]
    if report == "envelope" and (model != "step" or "turn_angle_deg" not in grid_names):
        raise SpecError(f"{source}: report = \"envelope\" needs base.model = \"step\" and "
                        "grid.turn_angle_deg")
    if report == "capability" and (bisection is None or len(grid) == 0):
        raise SpecError(f"{source}: report = \"capability\" needs a [bisection] table and a "
                        "[grid] whose first key is the direction (e.g. environment_heading_deg)")
    if report == "monte-carlo" and random is None:
        raise SpecError(f"{source}: report = \"monte-carlo\" needs a [random] table")
    return str(report)


def spec_from_dict(data: dict[str, Any], source: str, text: str = "") -> StudySpec:
    """Validate a parsed spec (see the module docstring) into a :class:`StudySpec`."""
    _unknown(data, TOP_KEYS, source, "")
    base_t = dict(_table(data, "base", source))
    model = base_t.pop("model", None)
    if model not in MODEL_PARAMS:
        raise SpecError(f"{source}: base.model = {model!r} is not allowed: give one of "
                        f"{', '.join(MODEL_PARAMS)}")
    params = {p.name: p for p in MODEL_PARAMS[model]}
    metrics_all = MODEL_METRICS[model]

    _unknown(base_t, list(params), source, "base.")
    base = tuple((k, check_value(params[k], v, f"{source}: base.{k}")) for k, v in base_t.items())
    grid = _grid(data, params, source)
    random_t = _optional_table(data, "random", source)
    random = None if random_t is None else _random(random_t, params, source)
    bis_t = _optional_table(data, "bisection", source)
    bisection = None if bis_t is None else _bisection(bis_t, params, metrics_all, source)
    _each_parameter_once(source, [
        ("base", [k for k, _ in base]), ("grid", [k for k, _ in grid]),
        ("random", [d.parameter for d in random.distributions] if random else []),
        ("bisection", [bisection.parameter] if bisection else [])])

    n_cases = math.prod(len(v) for _, v in grid) * (random.draws if random else 1)
    if n_cases > MAX_CASES:
        raise SpecError(f"{source}: the spec makes {n_cases} cases; at most {MAX_CASES}")
    metrics = _metric_names(data, model, metrics_all, source)
    report = _report_kind(data, model, grid, random, bisection, source)

    name = data.get("name", Path(source).stem)
    description = data.get("description", "")
    if not isinstance(name, str) or not name or not isinstance(description, str):
        raise SpecError(f"{source}: name must be a non-empty string and description a string")
    return StudySpec(name=name, description=description, source=source, text=text, model=model,
                     report=report, metrics=metrics, base=base, grid=tuple(grid),
                     random=random, bisection=bisection)


def shipped_spec_names() -> tuple[str, ...]:
    folder = resources.files("azimuthsim.studies").joinpath("specs")
    return tuple(sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml")))


def load_spec(name_or_path: str | Path) -> StudySpec:
    """A shipped spec by name (see :func:`shipped_spec_names`) or a user's TOML file."""
    data, source, text = load_named_toml(str(name_or_path), shipped_spec_names(),
                                         "azimuthsim.studies", "specs", "study spec", SpecError)
    return spec_from_dict(data, source, text)
