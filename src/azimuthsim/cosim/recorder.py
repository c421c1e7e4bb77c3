"""The tidy table of a slewing run: one row per inner tick, edge units in the column names."""

from __future__ import annotations

import numpy as np

from azimuthsim import units
from azimuthsim.cosim.scheduler import SlewingRun

STEP_COLUMNS = ("time_s", "setpoint_deg", "azimuth_deg", "slew_rate_rpm", "motor_speed_rpm",
                "flow_L_per_s", "pressure_MPa", "motor_torque_Nm", "swash_fraction")


CSV_BYTES_PER_ROW = 400
"""Memory of one row of the step CSV while it is written: the edge-unit columns (9 x 8 bytes)
and the text (9 numbers of up to 24 characters, with separators), rounded up."""


def run_table(run: SlewingRun) -> dict[str, np.ndarray]:
    """Columns of ``azimuthsim step``'s CSV (edge units) from a run (SI)."""
    table = {
        "time_s": run.time_s,
        "setpoint_deg": units.rad_to_deg(run.setpoint_rad),
        "azimuth_deg": units.rad_to_deg(run.azimuth_rad),
        "slew_rate_rpm": units.rad_per_s_to_rpm(run.slew_rate_rad_per_s),
        "motor_speed_rpm": units.rad_per_s_to_rpm(run.motor_speed_rad_per_s),
        "flow_L_per_s": units.m3_per_s_to_l_per_s(run.pump_flow_m3_per_s),
        "pressure_MPa": units.pa_to_mpa(run.pressure_Pa),
        "motor_torque_Nm": run.motor_torque_Nm,
        "swash_fraction": run.swash_fraction,
    }
    assert tuple(table) == STEP_COLUMNS
    return table
