"""Figures of DP runs: the track with the hull and its heading, the errors with the scenario's
events, commanded vs actual azimuths with the forbidden sectors, thrusts, and the comparison of
configurations.

Builders (``*_figure``) return :class:`matplotlib.figure.Figure` objects (tests inspect them);
``render_*`` return the file bytes in a format of :data:`azimuthsim.io.FIGURE_FORMATS`. Long
series are thinned for drawing only (plots.common.thin); every metric is computed upstream from
the full series.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from azimuthsim import units
from azimuthsim.dp.layout import ThrusterSpec, active_sectors
from azimuthsim.dp.metrics import FOOTPRINT_HEADING_RAD, FOOTPRINT_RADIUS_M
from azimuthsim.dp.scenario import DPScenario
from azimuthsim.dp.simulator import DPRun
from azimuthsim.dp.vessel import hull_outline_m, rotation
from azimuthsim.plots.common import (
    DEFAULT_FORMAT,
    figure_bytes,
    figure_name,
    new_figure,
    plot_thinned,
    thin_indices,
)

FIGURE_STEMS = ("track", "errors", "azimuths", "thrusts")
COMPARISON_STEM = "comparison"

FORBIDDEN_SECTOR_GID = "forbidden-sector"
HULL_GID = "hull"
HULL_OUTLINES = 4
"""Hull outlines drawn on the track: at the start, the end and evenly between."""


def _label(run: DPRun) -> str:
    return f"{run.thrusters_mode}/{run.allocator}"


# --------------------------------------------------------------------------- events


def _mark_events(ax: Any, sc: DPScenario, end_s: float, *, legend: bool) -> None:
    """The scenario's events on a time axis: the metrics window's start (the part before it,
    the start-up transient the metrics leave out, shaded), environment changes (ramps shaded,
    steps as lines: the squall of weather-reversal), setpoint changes and faults."""
    first = legend

    def lab(text: str) -> str | None:
        return text if first else None

    if sc.metrics_start_s > 0:
        ax.axvspan(0.0, min(sc.metrics_start_s, end_s), color="0.92", zorder=0,
                   label=lab(f"before the metrics start ({sc.metrics_start_s:g} s)"))
    for i, ch in enumerate(sc.environment.changes):
        if ch.time_s > end_s:
            continue
        what = (f"environment change at {ch.time_s:g} s: turns "
                f"{math.degrees(ch.rotate_rad):g}\N{DEGREE SIGN}"
                + (f", \N{MULTIPLICATION SIGN}{ch.scale:g}" if ch.scale != 1.0 else "")
                + (f" over {ch.ramp_s:g} s" if ch.ramp_s > 0 else ""))
        label = lab(what) if i == 0 else None
        if ch.ramp_s > 0:
            ax.axvspan(ch.time_s, min(ch.time_s + ch.ramp_s, end_s), color="tab:cyan",
                       alpha=0.35, zorder=0, label=label)
        else:
            ax.axvline(ch.time_s, color="tab:cyan", lw=1.2, zorder=0, label=label)
    for i, sp in enumerate(s for s in sc.setpoints[1:] if s.time_s <= end_s):
        ax.axvline(sp.time_s, color="tab:green", ls="-.", lw=0.9, zorder=0,
                   label=lab("setpoint change") if i == 0 else None)
    for i, f in enumerate(f for f in sc.faults if f.time_s <= end_s):
        ax.axvline(f.time_s, color="tab:red", ls=":", lw=1.1, zorder=0,
                   label=lab(f"fault ({f.kind}, {f.thruster})") if i == 0 else None)


# --------------------------------------------------------------------------- track


def body_to_north_east(points_b: np.ndarray, north_m: float, east_m: float,
                       heading_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """Body-frame points (x forward, y starboard) placed at the CO's (north, east) with the
    heading psi (clockwise from north): (n, e) = (N, E) + R(psi) (x, y), R the body-to-NED
    rotation of the vessel model (dp.vessel.rotation; Fossen 2021, ch. 2)."""
    r = rotation(heading_rad)[:2, :2]
    n_e = points_b @ r.T
    return north_m + n_e[:, 0], east_m + n_e[:, 1]


def _draw_hulls(ax: Any, run: DPRun, times_i: np.ndarray) -> None:
    from matplotlib.patches import Polygon

    c = run.columns
    v = run.scenario.vessel
    outline = hull_outline_m(v.length_m, v.beam_m)
    thr = np.array([[s.x_m, s.y_m] for s in run.scenario.thrusters])
    when = ", ".join(f"{c['time_s'][j]:g}" for j in times_i)
    for k, i in enumerate(times_i):
        n, e = body_to_north_east(outline, float(c["north_m"][i]), float(c["east_m"][i]),
                                  float(c["heading_rad"][i]))
        shade = _shade(k, len(times_i))
        hull = Polygon(np.column_stack([e, n]), closed=True, fill=False, lw=1.0,
                       color=shade,
                       label=(f"hull {v.length_m:g} m \N{MULTIPLICATION SIGN} {v.beam_m:g} m "
                              f"at t = {when} s "
                              "(darker: later)") if k == 0 else None)
        hull.set_gid(HULL_GID)
        ax.add_patch(hull)
        tn, te = body_to_north_east(thr, float(c["north_m"][i]), float(c["east_m"][i]),
                                    float(c["heading_rad"][i]))
        ax.plot(te, tn, ".", ms=3, color=shade,
                label="thrusters" if k == 0 else None)


def _heading_arrows(ax: Any, run: DPRun, times_i: np.ndarray, length_m: float) -> None:
    """An arrow along the bow from the CO at each of the hull outlines' times (same shades)."""
    c = run.columns
    for k, i in enumerate(times_i):
        psi = float(c["heading_rad"][i])
        n0, e0 = float(c["north_m"][i]), float(c["east_m"][i])
        ax.annotate("", xy=(e0 + length_m * math.sin(psi), n0 + length_m * math.cos(psi)),
                    xytext=(e0, n0), arrowprops=dict(arrowstyle="->", lw=1.0,
                                                     color=_shade(k, len(times_i))))
    headings = ", ".join(f"{round(math.degrees(float(c['heading_rad'][i])), 1) + 0.0:.1f}"
                         for i in times_i)  # (+ 0.0: no "-0.0")
    ax.plot([], [], color=_shade(1, 1), lw=1.0,
            label=f"heading (arrow along the bow): {headings}\N{DEGREE SIGN}")


def _shade(k: int, n: int) -> tuple[float, float, float, float]:
    """The colour of the k-th of n outline times: darker later."""
    return (0.1, 0.2, 0.5, 0.25 + 0.65 * k / max(1, n - 1))


def _outline_rows(t: np.ndarray) -> np.ndarray:
    """Rows of the :data:`HULL_OUTLINES` outline times: the start, the end and evenly between,
    each rounded to a whole number of seconds where the run is long enough."""
    want = np.linspace(float(t[0]), float(t[-1]), HULL_OUTLINES)
    if float(t[-1]) - float(t[0]) >= 10.0 * HULL_OUTLINES:
        want = np.round(want)
    return np.unique(np.clip(np.searchsorted(t, want), 0, t.size - 1))


def track_figure(run: DPRun) -> Figure:
    """Left: the hull to scale at a few times with the track and the footprint; right: the
    track of the CO (the body frame's origin, amidships on the centreline: the point the DP
    controller positions) with the heading at the same times."""
    c = run.columns
    fig = new_figure((11.0, 6.4))
    ax_hull, ax = fig.subplots(1, 2, width_ratios=(1.0, 1.15))
    times_i = _outline_rows(c["time_s"])
    sps = sorted({(float(n), float(e)) for n, e in zip(c["setpoint_north_m"],
                                                       c["setpoint_east_m"], strict=True)})
    keep = thin_indices(c["position_error_m"])
    for a in (ax_hull, ax):
        for j, (n, e) in enumerate(sps):
            a.add_patch(_circle(e, n, FOOTPRINT_RADIUS_M,
                                f"{FOOTPRINT_RADIUS_M:g} m footprint about the setpoint"
                                if j == 0 else None))
            a.plot([e], [n], "k+", ms=10, label="setpoint" if j == 0 else None)
        a.plot(c["east_m"][keep], c["north_m"][keep], color="tab:blue", lw=1.2,
               label="track of the CO")
        a.set_aspect("equal", adjustable="datalim")
        a.set_xlabel("East (m)")
        a.set_ylabel("North (m)")
        a.grid(True, alpha=0.3)
    _draw_hulls(ax_hull, run, times_i)
    ax_hull.autoscale_view()
    ax_hull.set_title("vessel to scale", fontsize=10)
    ax_hull.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), fontsize=7, ncol=2)
    span = max(float(np.ptp(c["east_m"])), float(np.ptp(c["north_m"])), 2 * FOOTPRINT_RADIUS_M)
    _heading_arrows(ax, run, times_i, 0.25 * span)
    ax.plot([c["east_m"][0]], [c["north_m"][0]], "o", color="tab:green", label="start")
    ax.plot([c["east_m"][-1]], [c["north_m"][-1]], "s", color="tab:red", label="end")
    ax.set_title("track of the CO (body-frame origin, amidships) and heading", fontsize=10)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), fontsize=7, ncol=2)
    fig.suptitle(f"{run.scenario.name} ({_label(run)}): track and heading")
    return fig


# --------------------------------------------------------------------------- errors


def errors_figure(run: DPRun) -> Figure:
    c = run.columns
    t = c["time_s"]
    end = float(t[-1])
    fig = new_figure((8.0, 5.4))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    plot_thinned(ax1, t, c["position_error_m"], color="tab:blue", label="position error")
    ax1.axhline(FOOTPRINT_RADIUS_M, color="tab:red", ls="--", lw=0.8,
                label=f"{FOOTPRINT_RADIUS_M:g} m footprint")
    _mark_events(ax1, run.scenario, end, legend=True)
    ax1.set_ylabel("Position error (m)")
    ax1.legend(fontsize=7, loc="upper left")
    ax1.grid(True, alpha=0.3)
    plot_thinned(ax2, t, units.rad_to_deg(c["heading_error_rad"]), color="tab:purple",
                 label="heading error")
    for s in (1, -1):
        ax2.axhline(s * math.degrees(FOOTPRINT_HEADING_RAD), color="tab:red", ls="--", lw=0.8,
                    label=(f"\N{PLUS-MINUS SIGN}{math.degrees(FOOTPRINT_HEADING_RAD):g}"
                           "\N{DEGREE SIGN} footprint") if s > 0 else None)
    _mark_events(ax2, run.scenario, end, legend=False)
    ax2.set_ylabel("Heading error (\N{DEGREE SIGN})")
    ax2.set_xlabel("Time (s)")
    ax2.set_xlim(0.0, end)
    ax2.legend(fontsize=7, loc="upper left")
    ax2.grid(True, alpha=0.3)
    ax1.set_title(f"{run.scenario.name} ({_label(run)}): errors from the setpoint")
    return fig


# --------------------------------------------------------------------------- azimuths


def _true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index of each run of True in ``mask``."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1, strict=True))


def sector_masks(run: DPRun, spec: ThrusterSpec) -> list[np.ndarray]:
    """Per forbidden sector of ``spec``, whether it is in force at each row (dp.layout's
    active_sectors on the recorded availabilities)."""
    c = run.columns
    names = [s.name for s in run.scenario.thrusters]
    # each row's availabilities as the bits of one integer: a few distinct states to ask about
    code = sum(np.asarray(c[f"{n}_available"], dtype=np.int64) << j for j, n in enumerate(names))
    states, which = np.unique(np.asarray(code), return_inverse=True)
    masks = []
    for sector in spec.forbidden_sectors_rad:
        on = np.array([sector in active_sectors(spec, {n: bool((int(s) >> j) & 1)
                                                       for j, n in enumerate(names)})
                       for s in states], dtype=bool)
        masks.append(on[np.asarray(which).ravel()])
    return masks


def _shade_sectors(ax: Any, run: DPRun, spec: ThrusterSpec, *, label: bool) -> int:
    """Shade the forbidden sectors, repeated every 360 deg across the axis' angle range (the
    azimuths are continuous angles), while each is in force; returns the patches drawn."""
    from matplotlib.patches import Rectangle

    t = run.columns["time_s"]
    lo_y, hi_y = ax.get_ylim()
    drawn = 0
    for sector, mask in zip(spec.forbidden_sectors_rad, sector_masks(run, spec), strict=True):
        a, b = (math.degrees(x) for x in sector)
        for k in range(math.floor((lo_y - b) / 360.0), math.ceil((hi_y - a) / 360.0) + 1):
            if a + 360.0 * k >= hi_y or b + 360.0 * k <= lo_y:
                continue  # outside the axis
            for i0, i1 in _true_runs(mask):
                t0, t1 = float(t[i0]), float(t[min(i1 + 1, t.size - 1)])
                # above the grey span before the metrics start (zorder 0), below the curves
                r = Rectangle((t0, a + 360.0 * k), t1 - t0, b - a, color="tab:red", alpha=0.15,
                              lw=0, zorder=1,
                              label=("forbidden sector (in force)" if label and drawn == 0
                                     else None))
                r.set_gid(FORBIDDEN_SECTOR_GID)
                ax.add_patch(r)
                drawn += 1
    ax.set_ylim(lo_y, hi_y)
    return drawn


def azimuths_figure(run: DPRun) -> Figure:
    c = run.columns
    t = c["time_s"]
    azimuths = [s for s in run.scenario.thrusters if s.kind == "azimuth"]
    fig = new_figure((8.0, 2.2 * max(1, len(azimuths)) + 0.6))
    axes = np.atleast_1d(fig.subplots(max(1, len(azimuths)), 1, sharex=True))
    for ax, spec in zip(axes, azimuths, strict=False):
        plot_thinned(ax, t, units.rad_to_deg(c[f"{spec.name}_azimuth_cmd_rad"]), color="0.5",
                     ls="--", lw=1.0, label="commanded")
        plot_thinned(ax, t, units.rad_to_deg(c[f"{spec.name}_azimuth_rad"]),
                     color="tab:blue", lw=1.2, label="actual")
        lo, hi = ax.get_ylim()
        ax.set_ylim(min(lo, -185.0), max(hi, 185.0))  # at least one full turn, for the sectors
        ax.set_yticks(np.arange(math.ceil(ax.get_ylim()[0] / 90.0) * 90.0,
                                ax.get_ylim()[1] + 1e-9, 90.0))
        _shade_sectors(ax, run, spec, label=True)
        _mark_events(ax, run.scenario, float(t[-1]), legend=ax is axes[0])
        ax.set_ylabel(f"{spec.name} (\N{DEGREE SIGN})")
        ax.set_xlim(0.0, float(t[-1]))
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    axes[-1].set_xlabel("Time (s)")
    axes[0].set_title(f"{run.scenario.name} ({_label(run)}): azimuth, commanded vs actual\n"
                      "(direction of the thrust from the bow, clockwise: 90\N{DEGREE SIGN} "
                      "pushes to starboard)", fontsize=10)
    return fig


# --------------------------------------------------------------------------- thrusts


def thrusts_figure(run: DPRun) -> Figure:
    c = run.columns
    t = c["time_s"]
    fig = new_figure((8.0, 1.8 * len(run.thruster_names) + 0.6))
    axes = np.atleast_1d(fig.subplots(len(run.thruster_names), 1, sharex=True))
    for ax, name in zip(axes, run.thruster_names, strict=True):
        plot_thinned(ax, t, c[f"{name}_thrust_cmd_N"] / 1e3, color="0.5", ls="--", lw=1.0,
                     label="commanded")
        plot_thinned(ax, t, c[f"{name}_thrust_N"] / 1e3, color="tab:orange", lw=1.2,
                     label="actual")
        _mark_events(ax, run.scenario, float(t[-1]), legend=False)
        ax.set_ylabel(f"{name} (kN)")
        ax.set_xlim(0.0, float(t[-1]))
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    axes[-1].set_xlabel("Time (s)")
    axes[0].set_title(f"{run.scenario.name} ({_label(run)}): thrust, commanded vs actual")
    return fig


_BUILDERS = {"track": track_figure, "errors": errors_figure, "azimuths": azimuths_figure,
             "thrusts": thrusts_figure}


def render_dp_figures(run: DPRun, fmt: str = DEFAULT_FORMAT) -> dict[str, bytes]:
    """The four figures of a run as ``fmt`` bytes, keyed by file name (track.png, ...)."""
    return {figure_name(stem, fmt): figure_bytes(_BUILDERS[stem](run), fmt)
            for stem in FIGURE_STEMS}


def _circle(x: float, y: float, r: float, label: str | None = None) -> Any:
    from matplotlib.patches import Circle

    return Circle((x, y), r, fill=False, ls="--", color="tab:red", lw=0.8, label=label)


# --------------------------------------------------------------------------- comparison

_BARS = (("rms_position_error_m", "RMS position error", "m", "{:.3g} m"),
         ("max_position_error_m", "max position error", "m", "{:.3g} m"),
         ("time_outside_footprint_s", "time outside the footprint", "s", "{:.1f} s"))


def comparison_figure(runs: Sequence[DPRun], rows: Sequence[dict[str, float]]) -> Figure:
    """Position error of each configuration over time; below, one bar chart per metric in its
    own unit, each bar labelled with its value."""
    fig = new_figure((10.0, 7.0))
    mosaic = fig.subplot_mosaic([["err"] * len(_BARS), [k for k, *_ in _BARS]],
                                height_ratios=(1.2, 1.0))
    ax1 = mosaic["err"]
    colours = [f"C{i}" for i in range(len(runs))]
    for run, colour in zip(runs, colours, strict=True):
        plot_thinned(ax1, run.columns["time_s"], run.columns["position_error_m"], lw=1.1,
                     color=colour, label=_label(run))
    ax1.axhline(FOOTPRINT_RADIUS_M, color="tab:red", ls="--", lw=0.8,
                label=f"{FOOTPRINT_RADIUS_M:g} m footprint")
    _mark_events(ax1, runs[0].scenario, float(runs[0].columns["time_s"][-1]), legend=True)
    ax1.set_xlabel("Time (s)")
    ax1.set_ylabel("Position error (m)")
    ax1.grid(True, alpha=0.3)
    ax1.legend(fontsize=7, loc="upper left")
    ax1.set_title(f"{runs[0].scenario.name}: position error by configuration")
    labels = [_label(r) for r in runs]
    x = np.arange(len(runs))
    for key, title, unit, fmt in _BARS:
        ax = mosaic[key]
        vals = np.array([row[key] for row in rows], dtype=float)
        bars = ax.bar(x, np.where(np.isfinite(vals), vals, 0.0), color=colours)
        ax.bar_label(bars, labels=[fmt.format(v) for v in vals], fontsize=7, padding=2)
        top = float(np.nanmax(vals)) if np.isfinite(vals).any() else 0.0
        ax.set_ylim(0.0, 1.18 * top if top > 0 else 1.0)  # room for the labels
        ax.set_xticks(x, labels, rotation=25, ha="right", fontsize=7)
        ax.set_ylabel(f"{title} ({unit})", fontsize=8)
        ax.grid(True, axis="y", alpha=0.3)
    start = runs[0].scenario.metrics_start_s
    mosaic[_BARS[1][0]].set_title(
        f"metrics from t = {start:g} s on" if start > 0 else "metrics over the whole run",
        fontsize=9)
    return fig


def render_comparison(runs: Sequence[DPRun], rows: Sequence[dict[str, float]],
                      fmt: str = DEFAULT_FORMAT) -> bytes:
    return figure_bytes(comparison_figure(runs, rows), fmt)
