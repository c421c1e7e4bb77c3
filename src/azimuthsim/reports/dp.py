"""Outputs of ``azimuthsim dp`` and ``azimuthsim dp-compare``, written atomically.

timeseries.parquet holds one row per vessel tick (10 Hz by default) with edge units in the
column names (angles in deg, pressures in MPa, thrust in kN, forces in kN, moments in kN*m);
metrics.json the metrics of azimuthsim.dp.metrics; PNG plots. Everything is computed before the
first file is written.
"""

from __future__ import annotations

import io as _io
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from azimuthsim import __version__, io, units
from azimuthsim.dp.metrics import dp_metrics
from azimuthsim.dp.scenario import DPScenario
from azimuthsim.dp.simulator import DPRun, simulate_dp

COMPARE_CONFIGS = (("ideal", "pinv"), ("hydraulic", "pinv"), ("hydraulic", "qp"),
                   ("hydraulic", "qp-slew"))


def edge_columns(run: DPRun) -> dict[str, np.ndarray]:
    """SI columns -> edge units, renaming the unit suffix."""
    out: dict[str, np.ndarray] = {}
    for name, v in run.columns.items():
        if name.endswith("_rad_per_s"):
            out[name[: -len("_rad_per_s")] + "_deg_per_s"] = units.rad_to_deg(v)
        elif name.endswith("_rad"):
            out[name[: -len("_rad")] + "_deg"] = units.rad_to_deg(v)
        elif name.endswith("_Pa"):
            out[name[: -len("_Pa")] + "_MPa"] = units.pa_to_mpa(v)
        elif name.endswith("_load_torque_Nm"):  # at the motor shaft: tens of N*m
            out[name] = v
        elif name.endswith("_Nm"):
            out[name[: -len("_Nm")] + "_kNm"] = v / 1e3
        elif name.endswith("_N"):
            out[name[: -len("_N")] + "_kN"] = v / 1e3
        elif name.endswith("_W"):
            out[name[: -len("_W")] + "_kW"] = v / 1e3
        elif name.endswith("_available"):
            out[name] = v.astype(bool)
        else:
            out[name] = v
    return out


def parquet_bytes(run: DPRun) -> bytes:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table(edge_columns(run))
    meta = {b"azimuthsim": __version__.encode(), b"scenario": run.scenario.name.encode(),
            b"thrusters": run.thrusters_mode.encode(), b"allocator": run.allocator.encode()}
    table = table.replace_schema_metadata(meta)
    buf = _io.BytesIO()
    pq.write_table(table, buf, compression="zstd")
    return buf.getvalue()


def _finite_json(d: dict[str, float]) -> dict[str, float | str]:
    return {k: (v if math.isfinite(v) else str(v)) for k, v in d.items()}


def run_outputs(run: DPRun, out_dir: Path, seed: int) -> list[Path]:
    from azimuthsim.plots.dp_figures import render_dp_figures

    metrics = dp_metrics(run)
    images = render_dp_figures(run)
    data = parquet_bytes(run)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = [io.write_bytes(out_dir / "timeseries.parquet", data)]
    files.append(io.write_json(out_dir / "metrics.json", {
        "azimuthsim": __version__, "scenario": run.scenario.name, "seed": seed,
        "thrusters": run.thrusters_mode, "allocator": run.allocator,
        "metrics": _finite_json(metrics)}))
    files += [io.write_bytes(out_dir / n, b) for n, b in images.items()]
    return files


def compare_runs(sc: DPScenario, *, duration_s: float | None, seed: int | None,
                 progress: Callable[[str, float], None] | None = None,
                 slewing_params: str | None = None) -> list[DPRun]:
    runs = []
    for mode, alloc in COMPARE_CONFIGS:
        label = f"{mode}/{alloc}"

        def tick(t: float, lb: str = label) -> None:
            if progress is not None:
                progress(lb, t)

        runs.append(simulate_dp(sc, thrusters=mode, allocator=alloc, duration_s=duration_s,
                                seed=seed, progress=tick, slewing_params=slewing_params))
    return runs


COMPARE_METRICS = ("rms_position_error_m", "max_position_error_m", "max_heading_error_deg",
                   "time_outside_footprint_s", "shaft_energy_MJ", "total_azimuth_travel_deg",
                   "rms_allocation_shortfall_force_kN")


def comparison_outputs(runs: Sequence[DPRun], out_dir: Path) -> tuple[list[Path], str]:
    from azimuthsim.plots.dp_figures import render_comparison

    rows = [dp_metrics(r) for r in runs]
    labels = [f"{r.thrusters_mode}/{r.allocator}" for r in runs]
    png = render_comparison(runs, rows)
    cols: dict[str, Any] = {"configuration": labels}
    for k in COMPARE_METRICS:
        cols[k] = [row[k] for row in rows]
    summary = comparison_summary(labels, rows)
    md = (f"# DP comparison: {runs[0].scenario.name}\n\n{runs[0].scenario.description}\n\n"
          f"azimuthsim {__version__}; duration {rows[0]['duration_s']:g} s.\n\n"
          + io.markdown_table(["configuration", *COMPARE_METRICS],
                              [[lb, *[row[k] for k in COMPARE_METRICS]]
                               for lb, row in zip(labels, rows, strict=True)])
          + "\n" + summary + "\n")
    out_dir.mkdir(parents=True, exist_ok=True)
    files = [io.write_csv(out_dir / "comparison.csv", cols),
             io.write_text(out_dir / "comparison.md", md),
             io.write_bytes(out_dir / "comparison.png", png)]
    return files, md


def comparison_summary(labels: Sequence[str], rows: Sequence[dict[str, float]]) -> str:
    """The finding in words: what the hydraulics add over ideal thrusters, what qp-slew wins
    back. A difference below 5 % of the ideal RMS error is called insignificant."""
    by = dict(zip(labels, rows, strict=True))
    lines = []
    if "ideal/pinv" in by and "hydraulic/pinv" in by:
        a, b = by["ideal/pinv"], by["hydraulic/pinv"]
        added = b["rms_position_error_m"] - a["rms_position_error_m"]
        significant = abs(added) > 0.05 * a["rms_position_error_m"]
        lines.append(
            f"- hydraulic slewing adds {added:+.3g} m RMS "
            f"({added / a['rms_position_error_m']:+.0%}) and "
            f"{b['max_position_error_m'] - a['max_position_error_m']:+.3g} m max position error "
            "over ideal thrusters (pinv)"
            + ("." if significant else ": no significant effect in this scenario."))
        if "hydraulic/qp-slew" in by:
            c = by["hydraulic/qp-slew"]
            won = b["rms_position_error_m"] - c["rms_position_error_m"]
            share = f" ({won / added:.0%} of what the hydraulics added)" if (
                significant and added > 0) else ""
            lines.append(f"- qp-slew changes the RMS error by {-won:+.3g} m{share} and the max by "
                         f"{c['max_position_error_m'] - b['max_position_error_m']:+.3g} m "
                         "against hydraulic/pinv.")
    return "\n".join(lines)
