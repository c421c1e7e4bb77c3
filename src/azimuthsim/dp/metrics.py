"""DP performance metrics of a run (computed from the recorded vessel-rate series)."""

from __future__ import annotations

import math

import numpy as np

from azimuthsim import units
from azimuthsim.dp.layout import active_sectors, in_sector
from azimuthsim.dp.simulator import DPRun

FOOTPRINT_RADIUS_M = 2.0
FOOTPRINT_HEADING_RAD = math.radians(1.0)


def dp_metrics(run: DPRun, *, settle_s: float | None = None) -> dict[str, float]:
    """Metrics over the run from ``settle_s`` on (default: the scenario's metrics_start_s), to
    leave out the start-up transient (the vessel starts at rest with idle thrusters).

    Position error: horizontal distance from the operator's setpoint; heading error: wrapped
    difference to the setpoint heading. Energy: the thrusters' shaft energy (actuator-disc power
    over each thruster's figure of merit, dp.thrusters.shaft_power). Azimuth travel: total
    angle turned by all azimuth thrusters.
    """
    c = run.columns
    t = c["time_s"]
    start = run.scenario.metrics_start_s if settle_s is None else settle_s
    if start >= t[-1]:
        start = 0.0
    sel = t >= start - 1e-12
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    e = c["position_error_m"][sel]
    h = c["heading_error_rad"][sel]
    outside = (e > FOOTPRINT_RADIUS_M) | (np.abs(h) > FOOTPRINT_HEADING_RAD)
    power = sum(c[f"{n}_shaft_power_W"][sel] for n in run.thruster_names)
    travel = 0.0
    for s in run.scenario.thrusters:
        if s.kind == "azimuth":
            travel += float(np.sum(np.abs(np.diff(c[f"{s.name}_azimuth_rad"][sel]))))
    force_short = np.hypot(c["shortfall_x_N"][sel], c["shortfall_y_N"][sel])
    moment_short = np.abs(c["shortfall_n_Nm"][sel])
    return {
        "duration_s": float(t[-1]),
        "metrics_from_s": float(start),
        "rms_position_error_m": float(np.sqrt(np.mean(e**2))),
        "max_position_error_m": float(np.max(e)),
        "max_heading_error_deg": float(units.rad_to_deg(np.max(np.abs(h)))),
        "rms_heading_error_deg": float(units.rad_to_deg(np.sqrt(np.mean(h**2)))),
        "time_outside_footprint_s": float(np.count_nonzero(outside) * dt),
        "shaft_energy_MJ": float(np.sum(power) * dt / 1e6),
        "total_azimuth_travel_deg": float(units.rad_to_deg(travel)),
        "rms_allocation_shortfall_force_kN": float(np.sqrt(np.mean(force_short**2)) / 1e3),
        "max_allocation_shortfall_force_kN": float(np.max(force_short) / 1e3),
        "max_allocation_shortfall_moment_kNm": float(np.max(moment_short) / 1e3),
    }


def thrust_inside_sectors(run: DPRun) -> dict[str, float]:
    """Per azimuth with forbidden sectors: the largest thrust it delivered [N] at a recorded
    tick while its azimuth lay inside a sector in force (0.0 if never). A sector is in force
    while the thruster it protects is available (layout.active_sectors)."""
    c = run.columns
    specs = run.scenario.thrusters
    out: dict[str, float] = {}
    for s in specs:
        if s.kind != "azimuth" or not s.forbidden_sectors_rad:
            continue
        az, thrust = c[f"{s.name}_azimuth_rad"], c[f"{s.name}_thrust_N"]
        up = {o.name: c[f"{o.name}_available"] > 0.5 for o in specs}
        worst = 0.0
        for k in range(az.size):
            now = {name: bool(v[k]) for name, v in up.items()}
            if any(in_sector(float(az[k]), sec) for sec in active_sectors(s, now)):
                worst = max(worst, abs(float(thrust[k])))
        out[s.name] = worst
    return out
