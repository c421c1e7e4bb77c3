"""Calibrate the parameters the paper leaves out against the responses it reports.

The unknowns (docs/parameters.md) are searched in log space with scipy's Nelder-Mead inside
box bounds. The objective is a sum of squares of

* log(model / paper) for each reported peak slew rate, motor speed and pump flow (Fig. 5c-h);
* the shortfall of the pressure peaks from +-21 MPa (Fig. 5i), relative;
* the overshoot past the target, relative to the step (the paper's approach is "smooth");
* the excess of |t_async - t_sync| / t_sync over 30 % (Fig. 6, the issue's tolerance).

The same function calibrates a user's own thruster: pass their parameter set, their unknowns and
their reported peaks (see scripts/calibrate.py for the command line).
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
from azimuthsim.errors import AzimuthsimError, DivergenceError
from azimuthsim.params.schema import SlewingParams
from azimuthsim.scenarios import paper


@dataclass(frozen=True, slots=True)
class Unknown:
    """A parameter to calibrate: ``section.field`` with its search bounds (SI)."""

    section: str
    field: str
    low: float
    high: float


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
    lo = np.log([u.low for u in unknowns])
    hi = np.log([u.high for u in unknowns])
    x0 = np.log([float(getattr(getattr(p, u.section), u.field)) for u in unknowns])
    x0 = np.clip(x0, lo, hi)
    count = [0]
    first_error: list[str] = []

    def cost(z: np.ndarray) -> float:
        count[0] += 1
        zc = np.clip(z, lo, hi)
        try:
            q = with_values(p, unknowns, np.exp(zc))
            r = residuals(q, tg)
        except AzimuthsimError as exc:  # an invalid corner (flow above full stroke), divergence
            if not first_error:
                first_error.append(str(exc))
            return INVALID_COST
        c = float(np.sum(r**2) + np.sum((z - zc) ** 2))
        if not math.isfinite(c):
            return INVALID_COST
        if progress is not None:
            progress(count[0], c)
        return c

    opt = minimize(cost, x0, method="Nelder-Mead",
                   options={"maxfev": max_evaluations, "xatol": 1e-3, "fatol": 1e-6})
    if not float(opt.fun) < INVALID_COST:  # every trial invalid, diverged or not finite
        why = f" (first: {first_error[0]})" if first_error else ""
        raise DivergenceError(f"calibration found no finite cost in {count[0]} evaluations: "
                              f"every trial set was invalid or diverged{why}; nothing written")
    best = np.exp(np.clip(opt.x, lo, hi))
    q = with_values(p, unknowns, best)
    return CalibrationResult(
        params=q,
        values={f"{u.section}.{u.field}": float(v) for u, v in zip(unknowns, best, strict=True)},
        cost=float(opt.fun),
        evaluations=count[0],
    )
