"""Figures of DP runs: track with footprint, errors, commanded vs actual azimuths, thrusts, and
the comparison of configurations."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from azimuthsim import units
from azimuthsim.dp.metrics import FOOTPRINT_HEADING_RAD, FOOTPRINT_RADIUS_M
from azimuthsim.dp.simulator import DPRun
from azimuthsim.plots.common import new_figure, png_bytes


def _label(run: DPRun) -> str:
    return f"{run.thrusters_mode}/{run.allocator}"


def render_dp_figures(run: DPRun) -> dict[str, bytes]:
    c = run.columns
    t = c["time_s"]
    out: dict[str, bytes] = {}

    fig = new_figure((6.5, 6.0))
    ax = fig.add_subplot()
    ax.plot(c["east_m"], c["north_m"], color="tab:blue", lw=1.2, label="vessel (CO)")
    sps = sorted({(float(n), float(e)) for n, e in zip(c["setpoint_north_m"],
                                                       c["setpoint_east_m"], strict=True)})
    for n, e in sps:
        ax.add_patch(_circle(e, n, FOOTPRINT_RADIUS_M))
        ax.plot([e], [n], "k+", ms=10)
    ax.plot([c["east_m"][0]], [c["north_m"][0]], "o", color="tab:green", label="start")
    ax.plot([c["east_m"][-1]], [c["north_m"][-1]], "s", color="tab:red", label="end")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("East (m)")
    ax.set_ylabel("North (m)")
    ax.set_title(f"{run.scenario.name} ({_label(run)}): track, {FOOTPRINT_RADIUS_M:g} m footprint")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    out["track.png"] = png_bytes(fig)

    fig = new_figure((8.0, 5.0))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.plot(t, c["position_error_m"], color="tab:blue")
    ax1.axhline(FOOTPRINT_RADIUS_M, color="tab:red", ls="--", lw=0.8, label="2 m footprint")
    ax1.set_ylabel("Position error (m)")
    ax1.legend(fontsize=8)
    ax1.grid(True, alpha=0.3)
    ax2.plot(t, units.rad_to_deg(c["heading_error_rad"]), color="tab:purple")
    for s in (1, -1):
        ax2.axhline(s * math.degrees(FOOTPRINT_HEADING_RAD), color="tab:red", ls="--", lw=0.8)
    ax2.set_ylabel("Heading error (°)")
    ax2.set_xlabel("Time (s)")
    ax2.grid(True, alpha=0.3)
    ax1.set_title(f"{run.scenario.name} ({_label(run)}): errors from the setpoint")
    out["errors.png"] = png_bytes(fig)

    azimuths = [s for s in run.scenario.thrusters if s.kind == "azimuth"]
    fig = new_figure((8.0, 2.2 * max(1, len(azimuths)) + 0.6))
    axes = np.atleast_1d(fig.subplots(max(1, len(azimuths)), 1, sharex=True))
    for ax, spec in zip(axes, azimuths, strict=False):
        ax.plot(t, units.rad_to_deg(c[f"{spec.name}_azimuth_cmd_rad"]), color="0.5", ls="--",
                lw=1.0, label="commanded")
        ax.plot(t, units.rad_to_deg(c[f"{spec.name}_azimuth_rad"]), color="tab:blue", lw=1.2,
                label="actual")
        ax.set_ylabel(f"{spec.name} (°)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    axes[-1].set_xlabel("Time (s)")
    axes[0].set_title(f"{run.scenario.name} ({_label(run)}): azimuth, commanded vs actual")
    out["azimuths.png"] = png_bytes(fig)

    fig = new_figure((8.0, 1.8 * len(run.thruster_names) + 0.6))
    axes = np.atleast_1d(fig.subplots(len(run.thruster_names), 1, sharex=True))
    for ax, name in zip(axes, run.thruster_names, strict=True):
        ax.plot(t, c[f"{name}_thrust_cmd_N"] / 1e3, color="0.5", ls="--", lw=1.0,
                label="commanded")
        ax.plot(t, c[f"{name}_thrust_N"] / 1e3, color="tab:orange", lw=1.2, label="actual")
        ax.set_ylabel(f"{name} (kN)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    axes[-1].set_xlabel("Time (s)")
    axes[0].set_title(f"{run.scenario.name} ({_label(run)}): thrust, commanded vs actual")
    out["thrusts.png"] = png_bytes(fig)
    return out


def _circle(x: float, y: float, r: float) -> Any:
    from matplotlib.patches import Circle

    return Circle((x, y), r, fill=False, ls="--", color="tab:red", lw=0.8)


def render_comparison(runs: Sequence[DPRun], rows: Sequence[dict[str, float]]) -> bytes:
    fig = new_figure((9.0, 6.0))
    ax1, ax2 = fig.subplots(2, 1)
    for run in runs:
        ax1.plot(run.columns["time_s"], run.columns["position_error_m"], lw=1.1,
                 label=_label(run))
    ax1.axhline(FOOTPRINT_RADIUS_M, color="tab:red", ls="--", lw=0.8)
    ax1.set_xlabel("Time (s)")
    ax1.set_ylabel("Position error (m)")
    ax1.grid(True, alpha=0.3)
    ax1.legend(fontsize=8)
    ax1.set_title(f"{runs[0].scenario.name}: position error by configuration")
    keys = ["rms_position_error_m", "max_position_error_m", "time_outside_footprint_s"]
    x = np.arange(len(keys))
    width = 0.8 / max(1, len(runs))
    for i, (run, row) in enumerate(zip(runs, rows, strict=True)):
        base = np.array([max(r[k] for r in rows) for k in keys])
        vals = np.array([row[k] for k in keys]) / np.where(base > 0, base, 1.0)
        ax2.bar(x + i * width, vals, width, label=_label(run))
    ax2.set_xticks(x + width * (len(runs) - 1) / 2, ["RMS error", "max error", "time outside"])
    ax2.set_ylabel("relative to the worst")
    ax2.grid(True, axis="y", alpha=0.3)
    ax2.legend(fontsize=8)
    return png_bytes(fig)
