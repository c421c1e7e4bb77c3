"""Calibrate the parameters the paper leaves out against the responses it reports.

The unknowns (docs/parameters.md) are searched in log space with scipy's Nelder-Mead inside
box bounds. The objective is a sum of squares of

* log(model / paper) for each reported peak slew rate, motor speed and pump flow (Fig. 5c-h);
* the shortfall of the pressure peaks from +-21 MPa (Fig. 5i), relative;
* the overshoot past the target, relative to the step (the paper's approach is "smooth");
* the excess of |t_async - t_sync| / t_sync over 30 % (Fig. 6, the issue's tolerance).

The same function calibrates a user's own thruster: pass their parameter set, their unknowns and
their reported peaks (see scripts/calibrate.py for the command line). The search in log space
(:class:`LogSpaceSearch`) is also the one of the fit to a measured log (analysis.log_fit).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy.optimize import minimize

from azimuthsim.analysis.metrics import settling_time_s, signed_peak
from azimuthsim.cosim.scheduler import SlewingRun, simulate_step
from azimuthsim.errors import AzimuthsimError, DivergenceError, InputError
from azimuthsim.params.schema import SlewingParams
from azimuthsim.scenarios import paper


@dataclass(frozen=True, slots=True)
class Unknown:
    """A parameter to calibrate: ``section.field`` with its search bounds (SI)."""

    section: str
    field: str
    low: float
    high: float

    def value_in(self, p: SlewingParams) -> float:
        """The unknown's value in the set ``p`` (SI)."""
        return float(getattr(getattr(p, self.section), self.field))


PAPER_UNKNOWNS: tuple[Unknown, ...] = (
    Unknown("pump", "swash_limit_rad", 0.005, 0.5),
    Unknown("pump", "swash_time_constant_s", 0.01, 2.0),
    Unknown("pump", "flow_limit_m3_per_s", 1.0e-3, 4.5e-3),
    Unknown("motor", "coulomb_friction_coefficient", 1e-3, 0.5),
    Unknown("motor", "shaft_inertia_kg_m2", 0.0207, 1.0e4),
)


@dataclass(frozen=True, slots=True)
class PeakTarget:
    """A reported signed peak for a no-optimization run from 0 deg to ``target_deg``."""

    target_deg: float
    quantity: str  # "slew", "motor", "flow"
    value_si: float


def paper_peak_targets() -> list[PeakTarget]:
    """Fig. 5c-h peaks in SI. The 270 deg optimized run turns -90 deg: the mirror of the 90 deg
    run, so its numbers are compared with the 90 deg run with the sign flipped."""
    from azimuthsim.analysis.comparison import TO_PAPER_UNIT

    out = []
    kind = {"peak_slew_rate_rad_per_s": "slew", "peak_motor_speed_rad_per_s": "motor",
            "peak_pump_flow_m3_per_s": "flow"}
    for r in paper.REPORTED:
        if r.quantity not in kind or not r.fidelity_check:
            continue
        scale = TO_PAPER_UNIT[r.unit](1.0)
        value = r.value / scale
        tgt = r.target_deg
        if r.optimize:  # 270 deg with optimization == -90 deg turn
            tgt, value = 90.0, -value
        out.append(PeakTarget(tgt, kind[r.quantity], value))
    return out


def with_values(p: SlewingParams, unknowns: Sequence[Unknown], values: Sequence[float]
                ) -> SlewingParams:
    """A copy of ``p`` with the unknowns set (validated by the dataclasses)."""
    sections: dict[str, Any] = {}
    for u, v in zip(unknowns, values, strict=True):
        sec = sections.get(u.section, getattr(p, u.section))
        sections[u.section] = replace(sec, **{u.field: float(v)})
    return replace(p, **sections)


def _peak(run: SlewingRun, quantity: str) -> float:
    series = {"slew": run.slew_rate_rad_per_s, "motor": run.motor_speed_rad_per_s,
              "flow": run.pump_flow_m3_per_s}[quantity]
    return signed_peak(series)


def residuals(p: SlewingParams, targets: Sequence[PeakTarget]) -> np.ndarray:
    runs = {t: simulate_step(p, paper.step_scenario(t, False)) for t in {x.target_deg
                                                                         for x in targets}}
    res = []
    for x in targets:
        m = _peak(runs[x.target_deg], x.quantity)
        res.append(math.log(m / x.value_si) if m * x.value_si > 0 else 5.0)
    limit = p.circuit.pressure_limit_Pa
    for run in runs.values():
        res.append(3.0 * max(0.0, 0.99 - run.pressure_Pa.max() / limit))
        res.append(3.0 * max(0.0, 0.99 + run.pressure_Pa.min() / limit))
        step = abs(run.steering_target_rad[-1] - run.azimuth_rad[0])
        over = np.max(np.sign(run.steering_target_rad[-1]) * (run.azimuth_rad
                                                               - run.steering_target_rad[-1]))
        res.append(2.0 * max(0.0, float(over)) / step)
        res.append(10.0 * max(0.0, abs(run.azimuth_rad[-1] - run.steering_target_rad[-1])
                              - math.radians(0.25)))
    sync = settling_time_s(simulate_step(p, paper.step_scenario(180.0, True,
                                                                outer_period_s=0.01)))
    asyn = settling_time_s(runs[180.0]) if 180.0 in runs else sync
    rel = abs(asyn - sync) / sync if math.isfinite(sync) and math.isfinite(asyn) else 10.0
    res.append(2.0 * max(0.0, rel - 0.25))
    return np.asarray(res)


INVALID_COST = 1e6
"""The cost of a trial set that is invalid or diverges (Nelder-Mead needs a number)."""


@dataclass(frozen=True, slots=True)
class CalibrationResult:
    params: SlewingParams
    values: dict[str, float]
    cost: float
    evaluations: int


def unknown_name(u: Unknown) -> str:
    return f"{u.section}.{u.field}"


DEFAULT_UNKNOWNS: tuple[Unknown, ...] = tuple(u for u in PAPER_UNKNOWNS
                                              if u.field != "shaft_inertia_kg_m2")
"""What ``azimuthsim calibrate`` frees by default: the paper's unknowns but the inertia (the
paper's own results fix J, docs/parameters.md)."""


def flow_limit_can_act(p: SlewingParams) -> bool:
    """Whether the pump's flow limiter can ever cut the delivery of ``p``: not when the
    controller's motor-speed limit already caps the swash so that the delivery feeds every
    installed motor at omega_max (saturation of eq. 11, slewing.pd_controller.
    speed_limited_swash: delivery <= D_M * omega_max) below the flow limit, e.g.
    fs3510-realistic (1700 rpm: 2.14e-3 < 2.709e-3 m^3/s)."""
    omega_max = p.controller.motor_speed_limit_rad_per_s
    if omega_max <= 0.0:  # no speed limit (the paper's controller)
        return True
    capped = p.total_displacement_m3_per_rad(p.motor.motors_installed) * omega_max
    return bool(capped > p.pump.flow_limit_m3_per_s)


def default_unknowns(p: SlewingParams) -> tuple[Unknown, ...]:
    """What ``calibrate --data`` frees by default for the set ``p``: :data:`DEFAULT_UNKNOWNS`,
    less the flow limit where it cannot act (:func:`flow_limit_can_act`): a log of that set
    cannot identify it."""
    if flow_limit_can_act(p):
        return DEFAULT_UNKNOWNS
    return tuple(u for u in DEFAULT_UNKNOWNS if u.field != "flow_limit_m3_per_s")


def unknowns_named(names: Sequence[str]) -> tuple[Unknown, ...]:
    """The :data:`PAPER_UNKNOWNS` of the given ``section.field`` names, or InputError."""
    known = {unknown_name(u): u for u in PAPER_UNKNOWNS}
    chosen: list[Unknown] = []
    for name in names:
        if name not in known:
            raise InputError(f"unknown parameter to fit {name!r}: give one or more of "
                             f"{', '.join(known)}")
        if known[name] in chosen:
            raise InputError(f"parameter to fit {name!r} is named twice")
        chosen.append(known[name])
    if not chosen:
        raise InputError("no parameter to fit: give one or more of " + ", ".join(known))
    return tuple(chosen)


class LogSpaceSearch:
    """The search of every calibration here: the unknowns in log space inside their box
    (``low``, ``high``; ``start`` is the set's own values, clipped into the box), the trial sets
    built with :func:`with_values` and their residuals by ``residual_fn``. A trial set that is
    invalid (a corner where the flow limit passes the full stroke) or diverges is counted, its
    first error kept, and gives None; a calibration that finds no valid set raises
    :meth:`no_finite_cost`."""

    def __init__(self, p: SlewingParams, unknowns: Sequence[Unknown],
                 residual_fn: Callable[[SlewingParams], np.ndarray]) -> None:
        self.p = p
        self.unknowns = tuple(unknowns)
        self.residual_fn = residual_fn
        self.low = np.log([u.low for u in self.unknowns])
        self.high = np.log([u.high for u in self.unknowns])
        self.start = np.clip(np.log([u.value_in(p)
                                     for u in self.unknowns]), self.low, self.high)
        self.evaluations = 0
        self.first_error: list[str] = []

    def params_at(self, z: np.ndarray) -> SlewingParams:
        return with_values(self.p, self.unknowns, np.exp(np.clip(z, self.low, self.high)))

    def residuals(self, z: np.ndarray) -> np.ndarray | None:
        """The residuals of the set at log-values ``z`` (clipped into the box), or None."""
        self.evaluations += 1
        try:
            r = np.asarray(self.residual_fn(self.params_at(z)), dtype=float)
        except AzimuthsimError as exc:  # an invalid corner, a divergence
            if not self.first_error:
                self.first_error.append(str(exc))
            return None
        return r if bool(np.all(np.isfinite(r))) else None

    def no_finite_cost(self) -> DivergenceError:
        why = f" (first: {self.first_error[0]})" if self.first_error else ""
        return DivergenceError(f"calibration found no finite cost in {self.evaluations} "
                               f"evaluations: every trial set was invalid or diverged{why}; "
                               "nothing written")

    def result(self, z: np.ndarray, cost: float) -> CalibrationResult:
        best = np.exp(np.clip(z, self.low, self.high))
        return CalibrationResult(
            params=with_values(self.p, self.unknowns, best),
            values={unknown_name(u): float(v) for u, v in zip(self.unknowns, best,
                                                                strict=True)},
            cost=cost, evaluations=self.evaluations)


def calibrate(
    p: SlewingParams,
    unknowns: Sequence[Unknown] = PAPER_UNKNOWNS,
    targets: Sequence[PeakTarget] | None = None,
    *,
    max_evaluations: int = 400,
    progress: Callable[[int, float], None] | None = None,
) -> CalibrationResult:
    """Fit ``unknowns`` (start: their values in ``p``) to the targets; returns the best set."""
    tg = list(targets) if targets is not None else paper_peak_targets()
    search = LogSpaceSearch(p, unknowns, lambda q: residuals(q, tg))

    def cost(z: np.ndarray) -> float:
        r = search.residuals(z)
        if r is None:
            return INVALID_COST
        zc = np.clip(z, search.low, search.high)
        c = float(np.sum(r**2) + np.sum((z - zc) ** 2))
        if not math.isfinite(c):
            return INVALID_COST
        if progress is not None:
            progress(search.evaluations, c)
        return c

    opt = minimize(cost, search.start, method="Nelder-Mead",
                   options={"maxfev": max_evaluations, "xatol": 1e-3, "fatol": 1e-6})
    if not float(opt.fun) < INVALID_COST:  # every trial invalid, diverged or not finite
        raise search.no_finite_cost()
    return search.result(opt.x, float(opt.fun))
