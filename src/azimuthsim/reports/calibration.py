"""The outputs of a fit to a measured log (``azimuthsim calibrate --data``): the fitted set's
TOML, a markdown fit report (parameters with start, fit, 1-sigma and bounds; residuals by
channel; the verdict), the residual plot and the residual table, written all or nothing.

The fit is :mod:`azimuthsim.analysis.log_fit`; this module only formats and writes it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from azimuthsim import io
from azimuthsim.analysis.log_fit import (
    DIFF_STEP,
    POOR_FIT_NRMS,
    SPAN_FLOOR_FRACTION,
    LogFitResult,
)
from azimuthsim.params.loader import params_to_toml
from azimuthsim.params.schema import SlewingParams
from azimuthsim.plots.calibration import log_fit_figure


@dataclass(frozen=True, slots=True)
class LogFitFiles:
    params_toml: Path
    report_md: Path
    residuals_figure: Path
    residuals_csv: Path

    def all(self) -> tuple[Path, Path, Path, Path]:
        return (self.params_toml, self.report_md, self.residuals_figure, self.residuals_csv)


def log_fit_files(out_toml: Path, report_dir: Path | None = None,
                  fmt: str = "png") -> LogFitFiles:
    """Where the outputs go: the set at ``out_toml``, the report, plot and table named after it
    (``<stem>_report.md``, ``<stem>_residuals.<fmt>`` / ``.csv``) in ``report_dir`` (default:
    beside the set)."""
    folder = out_toml.parent if report_dir is None else report_dir
    stem = out_toml.stem
    return LogFitFiles(out_toml, folder / f"{stem}_report.md", folder / f"{stem}_residuals.{fmt}",
                       folder / f"{stem}_residuals.csv")


NOT_IDENTIFIED = "not identified by this log: kept at start value"


def _caveats(result: LogFitResult) -> str:
    """The parameters the verdict must name: not identified (kept at their start value) and
    pressed against a bound."""
    parts = []
    if result.not_identified:
        parts.append(f"{', '.join(e.name for e in result.not_identified)} {NOT_IDENTIFIED}")
    if result.at_bounds:
        parts.append(", ".join(f"{e.name} at its {e.at_bound} bound" for e in result.at_bounds)
                     + " (a 1-sigma at a bound means little)")
    return "".join(f"; {p}" for p in parts)


def verdict_line(result: LogFitResult) -> str:
    """One line: a good fit, or a poor one naming the channels past :data:`POOR_FIT_NRMS`;
    either naming the parameters not identified or at a bound."""
    worst = max(result.channels, key=lambda c: c.nrms)
    if not result.poor:
        return (f"good fit: every channel's normalised RMS residual is within "
                f"{POOR_FIT_NRMS:g} (largest {worst.nrms:.3g}, {worst.channel.column})"
                + _caveats(result))
    bad = ", ".join(f"{c.channel.column} {c.nrms:.3g}" for c in result.poor_channels)
    return (f"POOR FIT: normalised RMS residual above {POOR_FIT_NRMS:g} ({bad}): the model "
            "does not explain the log to within its noise (check the model's structure, the "
            "unknowns freed, the load, the healthy motors, the periods, and that the log's "
            "first row is an outer-loop tick: docs/calibration.md)" + _caveats(result))


def fitted_name(result: LogFitResult, data: str) -> str:
    """``<start set>-fit-<log stem>``: the fitted machine is not the set it started from."""
    return f"{result.start.name}-fit-{Path(data).stem}"


def fitted_params(result: LogFitResult, data: str) -> SlewingParams:
    """The fitted set (:func:`fitted_name`), its description saying what was fitted to what
    and what was kept (validated by SlewingParams, as every set)."""
    fitted = [e.name for e in result.estimates if e.identified]
    kept = [e.name for e in result.not_identified]
    what = (f"{', '.join(fitted)} fitted to the log {data}" if fitted
            else f"nothing fitted to the log {data}")
    if kept:
        what += f"; {', '.join(kept)} {NOT_IDENTIFIED}"
    return dataclasses.replace(result.params, name=fitted_name(result, data),
                               description=f"{result.start.description}; {what} "
                               f"(azimuthsim calibrate --data, from {result.start.name})")


def _sigma_text(sigma: float, value: float) -> tuple[str, str]:
    if not math.isfinite(sigma):
        return "not identified", "inf"
    return f"{sigma:.3g}", f"{100.0 * sigma / abs(value):.3g} %"


def fit_report_markdown(result: LogFitResult, data: str, files: LogFitFiles) -> str:
    """The fit report: what was fitted to what, the parameters, the residuals, the verdict."""
    log, s = result.log, result.scenario
    n_rows = log.time_s.size
    lines = [
        f"# Fit of {result.start.name} to {data}",
        "",
        f"**Verdict: {verdict_line(result)}.**",
        "",
        f"- log: {n_rows} rows over {float(log.elapsed_s[-1]):g} s; channels fitted: "
        f"{', '.join(c.channel.column for c in result.channels)}; setpoint: "
        f"{log.setpoint.column}"
        + (f"; ignored columns: {', '.join(log.ignored)}" if log.ignored else ""),
        f"- model: {result.start.name} from rest at the log's first azimuth, inner period "
        f"{s.inner_period_s:g} s, outer period {s.outer_period_s:g} s (first outer tick "
        f"{result.outer_phase_s:g} s after the log's first row), "
        f"{'with' if s.optimize else 'without'} the direction optimizer, load torque "
        f"{s.load_torque_Nm:g} N*m, healthy motors "
        f"{'all' if s.healthy_motors is None else s.healthy_motors}, engine {result.engine}",
        f"- fit: least squares in log space (scipy trf), {result.evaluations} model runs; "
        f"{result.status.rstrip('.')}; reduced chi-square {result.reduced_chi2:.4g}",
        f"- fitted set: `{files.params_toml}` (named {fitted_name(result, data)}); residual "
        f"plot: `{files.residuals_figure}`; residual table: `{files.residuals_csv}` (model - "
        "measured at the log's times, the log's units; this report is its provenance)",
        "",
        "## Parameters",
        "",
    ]
    rows: list[list[Any]] = []
    for e in result.estimates:
        sigma, rel = _sigma_text(e.sigma, e.value)
        bound = {"lower": f"at lower bound {e.low:g}", "upper": f"at upper bound {e.high:g}"
                 }.get(e.at_bound, "no")
        fit = (f"{e.value:.6g}" if e.identified else
               f"{e.value:.6g} ({NOT_IDENTIFIED}; the search ended at {e.searched:.6g})")
        rows.append([e.name, e.unit, f"{e.start:.6g}", fit, sigma, rel,
                     f"{e.low:g} .. {e.high:g}", bound])
    lines.append(io.markdown_table(["parameter", "unit", "start", "fit", "1-sigma", "1-sigma %",
                                    "bounds", "bound hit"], rows))
    lines += [
        "1-sigma: the diagonal of s^2 (J^T J)^-1, J the Jacobian of the normalised residuals "
        f"in log space (finite differences, step {DIFF_STEP:g}) and s^2 the reduced "
        "chi-square; a parameter with an infinite 1-sigma is not identified by this log and "
        "is kept at its start value in the fitted set. It assumes independent noise and a "
        "model that is smooth in the parameter "
        "(a parameter at a bound or a correlated residual makes it optimistic).",
        "",
        "## Residuals by channel",
        "",
    ]
    rows = []
    for c in result.channels:
        ch = c.channel
        noise = f"{float(ch.to_log_unit(c.noise_si)):.4g}" + (" (given)" if c.noise_given
                                                                else "")
        rows.append([ch.column, ch.unit_label, noise,
                     float(ch.to_log_unit(c.scale_si)), float(ch.to_log_unit(c.rms_si)),
                     float(ch.to_log_unit(c.max_si)), c.nrms,
                     "POOR" if c.nrms > POOR_FIT_NRMS else "ok"])
    lines.append(io.markdown_table(["channel", "unit", "noise", "scale", "RMS",
                                    "max abs residual", "normalised RMS", "verdict"], rows))
    lines += [
        "Residual = model - measured at the log's times. Each channel's scale is its noise "
        "sigma estimated from the second differences of the log (median absolute deviation), "
        f"but at least {SPAN_FLOOR_FRACTION:g} of its span, or the sigma given with --noise; "
        "normalised RMS = RMS / scale, "
        f"about 1 for a model that explains the channel to within its noise. The fit is poor "
        f"when a channel's normalised RMS exceeds {POOR_FIT_NRMS:g} (docs/calibration.md).",
        "",
    ]
    return "\n".join(lines)


def residual_table(result: LogFitResult) -> dict[str, np.ndarray]:
    """The residual table (the log's units): the time, and per channel measured, model and
    residual."""
    table: dict[str, np.ndarray] = {"time_s": result.log.time_s}
    for c in result.channels:
        ch = c.channel
        table[f"{ch.column}_measured"] = ch.to_log_unit(ch.values)
        table[f"{ch.column}_model"] = ch.to_log_unit(c.model_si)
        table[f"{ch.column}_residual"] = ch.to_log_unit(c.residual_si)
    return table


def write_log_fit(result: LogFitResult, data: str, files: LogFitFiles) -> str:
    """Write the four outputs all or nothing; returns the report's markdown."""
    md = fit_report_markdown(result, data, files)
    worst = max(c.nrms for c in result.channels)
    figure = log_fit_figure(result, f"{result.start.name} fitted to {Path(data).name}: "
                             f"{'POOR FIT' if result.poor else 'good fit'} (largest normalised "
                             f"RMS {worst:.3g}, threshold {POOR_FIT_NRMS:g})",
                            files.residuals_figure.suffix.lstrip("."))
    with io.atomic_files(*files.all()) as staged:
        io.write_text(staged[0], params_to_toml(fitted_params(result, data)))
        io.write_text(staged[1], md)
        io.write_bytes(staged[2], figure)
        io.write_csv(staged[3], residual_table(result))
    return md


def summary_text(result: LogFitResult, files: LogFitFiles) -> str:
    """What the command prints: the files, the verdict, each parameter with its 1-sigma."""
    lines = [f"wrote {files.params_toml}, {files.report_md}, {files.residuals_figure}, "
             f"{files.residuals_csv} after {result.evaluations} model runs",
             f"  {verdict_line(result)}"]
    for e in result.estimates:
        unit = "" if e.unit == "-" else f" {e.unit}"
        if not e.identified:
            lines.append(f"  {e.name} = {e.value:.6g}{unit}: {NOT_IDENTIFIED} (the search "
                         f"ended at {e.searched:.6g})")
            continue
        sigma, rel = _sigma_text(e.sigma, e.value)
        bound = f" (at {e.at_bound} bound)" if e.at_bound else ""
        lines.append(f"  {e.name} = {e.value:.6g} +- {sigma}{unit} ({rel}){bound}")
    return "\n".join(lines)
