"""The paper job and the constraints table: run, compare, then write every file atomically.

Everything is computed before the first file is written, so a failing run leaves no partial
result set behind; each file itself is written atomically (azimuthsim.io).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from azimuthsim import __version__, io, units
from azimuthsim.analysis.comparison import (
    ComparisonRow,
    compare,
    fidelity_passed,
    run_paper_scenarios,
)
from azimuthsim.analysis.constraints import SlewConstraints
from azimuthsim.cosim.recorder import run_table
from azimuthsim.cosim.scheduler import SlewingRun
from azimuthsim.params.schema import SlewingParams


@dataclass(frozen=True, slots=True)
class PaperReport:
    runs: dict[str, SlewingRun]
    rows: list[ComparisonRow]
    passed: bool
    files: list[Path]
    summary_text: str


def _fmt(v: float) -> str:
    if not math.isfinite(v):
        return str(v)
    return f"{v:.4g}"


def _target_cells(r: ComparisonRow) -> tuple[str, str, str]:
    """(target, what the target is applied to, pass) of a row; empty without a target."""
    if r.passed is None:
        return "", "", ""
    return r.tolerance, r.target_on, "yes" if r.passed else "NO"


def comparison_markdown(p: SlewingParams, rows: list[ComparisonRow], passed: bool) -> str:
    header = ["metric", "unit", "paper", "model", "model vs paper", "source", "target",
              "target applies to", "pass"]
    body = []
    for r in rows:
        target, on, mark = _target_cells(r)
        body.append([r.metric, r.unit, _fmt(r.paper), _fmt(r.model),
                     f"{r.rel_error:+.1%}" if math.isfinite(r.rel_error) else "n/a", r.source,
                     target, on, "**NO**" if mark == "NO" else mark])
    verdict = "all fidelity targets met" if passed else "SOME FIDELITY TARGETS MISSED"
    return (
        f"# Paper comparison: {p.name}\n\n"
        f"azimuthsim {__version__}; parameter set `{p.name}` ({p.description}).\n"
        f"Runs: 0 deg -> target at t = 0, asynchronous T_out = 1 s, T_in = 0.01 s, 60 s; Fig. 6 "
        f"also synchronous (T_out = T_in = 0.01 s).\n\n"
        f"**{verdict}** (rows with a target; see docs/validation.md for the rows without one and "
        f"for where the paper contradicts itself). \"model vs paper\" is (model - paper) / "
        f"|paper|, for information; each target applies to the quantity its row names, which "
        f"is not always that deviation (the settling row's target is on the model's own "
        f"async-vs-sync difference).\n\n" + io.markdown_table(header, body)
    )


def paper_report(
    p: SlewingParams, out_dir: Path, progress: Callable[[str], None] | None = None,
    shown_as: Path | None = None, fmt: str = "png", plots: bool = True,
) -> PaperReport:
    """Run all paper scenarios, compare, and write figures (as ``fmt``; none if not
    ``plots``), time series and tables into ``out_dir``; the summary names the folder
    ``shown_as`` (the CLI writes into a staged folder that becomes ``shown_as``,
    io.staged_folder)."""
    if plots:
        from azimuthsim.io import check_figure_format

        check_figure_format(fmt)  # before the runs
    runs = run_paper_scenarios(p, progress=progress)
    rows = compare(runs)
    passed = fidelity_passed(rows)
    out_dir.mkdir(parents=True, exist_ok=True)
    ts_dir = out_dir / "timeseries"
    ts_dir.mkdir(exist_ok=True)
    files: list[Path] = []
    if plots:
        from azimuthsim.plots.paper_figures import write_paper_figures

        files += write_paper_figures(runs, out_dir, fmt)
    for key, run in runs.items():
        files.append(io.write_csv(ts_dir / f"{key}.csv", run_table(run)))
    files.append(io.write_csv(out_dir / "paper_comparison.csv", {
        "metric": [f"{r.metric} [{r.unit}]" for r in rows],
        "paper": [r.paper for r in rows],
        "model": [r.model for r in rows],
        "rel_error": [r.rel_error for r in rows],
        "source": [r.source for r in rows],
        "target": [_target_cells(r)[0] for r in rows],
        "target_applies_to": [_target_cells(r)[1] for r in rows],
        "pass": [_target_cells(r)[2].lower() for r in rows],
    }))
    md = comparison_markdown(p, rows, passed)
    files.append(io.write_text(out_dir / "paper_comparison.md", md))
    n_targets = sum(r.passed is not None for r in rows)
    n_pass = sum(bool(r.passed) for r in rows)
    figures = f", fig5a-j.{fmt}, fig6.{fmt}" if plots else ""
    text = (f"{p.name}: {n_pass}/{n_targets} fidelity targets met; wrote {len(files)} files to "
            f"{shown_as or out_dir} (paper_comparison.md{figures}, timeseries/)")
    missed = [r.metric for r in rows if r.passed is False]
    if missed:
        text += "\nmissed: " + "; ".join(missed)
    return PaperReport(runs, rows, passed, files, text)


def constraints_outputs(c: SlewConstraints, out: Path,
                        meta: Mapping[str, Any] | None = None) -> str:
    """Write the constraints CSV (edge units) with its sidecar ``<name>.csv.json`` (what made
    it: version, parameter set, motors, load, period, tolerance, and ``meta``) and return the
    table as text."""
    cols = {
        # the turns are a grid given in whole degrees: undo the deg -> rad -> deg round-off
        "turn_deg": [round(float(units.rad_to_deg(r.turn_rad)), 9) for r in c.turns],
        "peak_slew_rate_deg_per_s": [float(units.rad_to_deg(r.peak_slew_rate_rad_per_s))
                                     for r in c.turns],
        "peak_slew_rate_rpm": [float(units.rad_per_s_to_rpm(r.peak_slew_rate_rad_per_s))
                               for r in c.turns],
        "time_to_90_percent_s": [r.time_to_90_percent_s for r in c.turns],
        "time_to_complete_s": [r.time_to_complete_s for r in c.turns],
        "mean_slew_rate_deg_per_s": [float(units.rad_to_deg(c.mean_slew_rate_rad_per_s(r)))
                                     for r in c.turns],
    }
    io.write_csv(out, cols, meta={
        "azimuthsim": __version__, "params": c.params_name, "healthy_motors": c.healthy_motors,
        "load_torque_Nm": c.load_torque_Nm, "outer_period_s": c.outer_period_s,
        "tolerance_deg": float(units.rad_to_deg(c.tolerance_rad)), **(meta or {})})
    head = [
        f"slew constraints for {c.params_name} ({c.healthy_motors} healthy motors, load "
        f"{c.load_torque_Nm:g} N*m, turn complete within "
        f"{float(units.rad_to_deg(c.tolerance_rad)):g} deg)",
        f"  max slew rate (simulated): "
        f"{float(units.rad_to_deg(c.max_simulated_slew_rate_rad_per_s)):.2f} deg/s = "
        f"{float(units.rad_per_s_to_rpm(c.max_simulated_slew_rate_rad_per_s)):.2f} rpm",
        f"  delivery-limited ceiling:  "
        f"{float(units.rad_to_deg(c.flow_limited_slew_rate_rad_per_s)):.2f} deg/s = "
        f"{float(units.rad_per_s_to_rpm(c.flow_limited_slew_rate_rad_per_s)):.2f} rpm",
        f"  largest change in one {c.outer_period_s:g} s outer period from rest: "
        f"{float(units.rad_to_deg(c.max_change_per_outer_period_rad)):.3f} deg",
        f"  allocation slew window per outer period from rest (slewing.reach, as the DP loop "
        f"uses it): {float(units.rad_to_deg(c.window_rad[0])):.3f} .. "
        f"+{float(units.rad_to_deg(c.window_rad[1])):.3f} deg",
        "  paper eq. (20): 10 deg/s",
        "",
    ]
    body = io.markdown_table(
        ["turn deg", "peak deg/s", "peak rpm", "t 90% s", "t complete s", "mean deg/s"],
        [[f"{a:g}", f"{b:.2f}", f"{c_:.3f}", f"{d:.2f}", f"{e:.2f}", f"{f:.2f}"]
         for a, b, c_, d, e, f in zip(*cols.values(), strict=True)],
    )
    return "\n".join(head) + body + f"wrote {out}"
