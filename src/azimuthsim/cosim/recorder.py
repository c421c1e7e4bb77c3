"""The tidy table of a slewing run: one row per inner tick, edge units in the column names."""

from __future__ import annotations

import numpy as np

from azimuthsim.cosim.scheduler import SlewingRun

STEP_COLUMNS = ("time_s", "setpoint_deg", "azimuth_deg", "slew_rate_rpm", "motor_speed_rpm",
                "flow_L_per_s", "pressure_MPa", "motor_torque_Nm", "swash_fraction")


CSV_BYTES_PER_ROW = 400
"""Memory of one row of the step CSV while it is written: the edge-unit columns (9 x 8 bytes)
and the text (9 numbers of up to 24 characters, with separators), rounded up."""


def run_table(run: SlewingRun) -> dict[str, np.ndarray]:
    """Columns of ``azimuthsim step``'s CSV (edge units) from a run (SI): the run's
    :meth:`~azimuthsim.cosim.scheduler.SlewingRun.edge_table`, the one naming of its columns."""
    table = run.edge_table()
    assert tuple(table) == STEP_COLUMNS
    return table
