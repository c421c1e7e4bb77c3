"""Run the paper's scenarios and compare every reported number with the model's."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from azimuthsim import units
from azimuthsim.analysis.metrics import settling_time_s, summary
from azimuthsim.cosim.scheduler import SlewingRun, simulate_step
from azimuthsim.params.schema import SlewingParams
from azimuthsim.scenarios import paper

# SI -> the paper's unit, for each unit the paper uses.
TO_PAPER_UNIT: dict[str, Callable[[float], float]] = {
    "deg": lambda x: float(units.rad_to_deg(x)),
    "rpm": lambda x: float(units.rad_per_s_to_rpm(x)),
    "L/s": lambda x: float(units.m3_per_s_to_l_per_s(x)),
    "MPa": lambda x: float(units.pa_to_mpa(x)),
    "N*m": lambda x: x,
    "s": lambda x: x,
}


@dataclass(frozen=True, slots=True)
class ComparisonRow:
    metric: str
    unit: str
    paper: float
    model: float
    rel_error: float
    source: str
    tolerance: str
    passed: bool | None  # None: not one of the fidelity targets
    target_on: str = ""  # what ``tolerance`` is applied to (the reports' "target applies to")


def run_paper_scenarios(
    p: SlewingParams, progress: Callable[[str], None] | None = None,
    targets_deg: Iterable[float] = paper.TARGETS_DEG,
) -> dict[str, SlewingRun]:
    """All Fig. 5 runs (async, with and without optimization) and the Fig. 6 sync/async pair."""
    runs: dict[str, SlewingRun] = {}
    jobs = [(t, opt, "async") for opt in (False, True) for t in targets_deg]
    jobs.append((180.0, True, "sync"))
    for tgt, opt, mode in jobs:
        key = paper.scenario_key(tgt, opt, mode)
        period = paper.SYNC_PERIOD_S if mode == "sync" else paper.ASYNC_PERIOD_S
        runs[key] = simulate_step(p, paper.step_scenario(tgt, opt, outer_period_s=period))
        if progress is not None:
            progress(key)
    return runs


def _model_value(r: paper.Reported, runs: dict[str, SlewingRun]) -> float:
    if r.quantity == "settling_sync":
        return settling_time_s(runs[paper.scenario_key(r.target_deg, r.optimize, "sync")])
    if r.quantity == "settling_async":
        return settling_time_s(runs[paper.scenario_key(r.target_deg, r.optimize, "async")])
    run = runs[paper.scenario_key(r.target_deg, r.optimize, "async")]
    return TO_PAPER_UNIT[r.unit](summary(run)[r.quantity])


def _check(r: paper.Reported, model: float) -> tuple[str, bool | None]:
    if r.quantity == "final_azimuth_rad":
        tol = f"+-{paper.FINAL_ANGLE_TOLERANCE_DEG:g} deg"
        ok = abs(model - r.value) <= paper.FINAL_ANGLE_TOLERANCE_DEG
    elif r.quantity.startswith(("max_", "min_")):
        tol = f"+-{paper.LIMIT_TOLERANCE:.0%}"
        ok = abs(model - r.value) <= paper.LIMIT_TOLERANCE * abs(r.value)
    elif r.quantity.startswith("settling"):
        return "see sync/async check", None
    else:
        tol = f"+-{paper.PEAK_TOLERANCE:.0%}"
        ok = abs(model - r.value) <= paper.PEAK_TOLERANCE * abs(r.value)
    return tol, (ok if r.fidelity_check else None)


def _target_on(r: paper.Reported) -> str:
    """What :func:`_check`'s target is applied to, in words (the reports' column; no "|",
    which would split a markdown cell)."""
    if r.quantity == "final_azimuth_rad":
        return "model - paper, deg"
    if r.quantity.startswith("settling"):
        return ""
    return "model vs paper (relative)"


def compare(runs: dict[str, SlewingRun]) -> list[ComparisonRow]:
    rows = []
    for r in paper.REPORTED:
        model = _model_value(r, runs)
        rel = (model - r.value) / abs(r.value) if r.value != 0 else math.nan
        tol, ok = _check(r, model)
        rows.append(ComparisonRow(r.metric, r.unit, r.value, model, rel, r.source, tol, ok,
                                  _target_on(r)))
    sync = _model_value(paper.REPORTED[-1], runs)
    asyn = _model_value(paper.REPORTED[-2], runs)
    rel = abs(asyn - sync) / sync if sync > 0 and math.isfinite(sync) else math.inf
    rows.append(ComparisonRow(
        "settling async vs sync 180deg", "-", (12.0 - 10.0) / 10.0, rel,
        (rel - 0.2) / 0.2, "Fig. 6", f"<= {paper.SYNC_ASYNC_TOLERANCE:.0%}",
        bool(rel <= paper.SYNC_ASYNC_TOLERANCE),
        "the model value: abs(t_async - t_sync) / t_sync (not model vs paper)",
    ))
    return rows


def fidelity_passed(rows: list[ComparisonRow]) -> bool:
    return all(r.passed for r in rows if r.passed is not None)
