"""Write ``sea-trial.csv``: the log a 10 Hz sea-trial recorder would keep of a thruster that is
``fs3510-realistic`` but for three unknowns (swash range x 0.85, swash lag x 1.3, Coulomb
friction x 1.2), turned 0 -> 90 -> 30 deg, with white sensor noise (azimuth 0.05 deg,
pressure 0.2 MPa, flow 0.02 L/s, motor speed 10 rpm). ``azimuthsim calibrate --data`` should
find those three values again from ``fs3510-realistic`` (README, docs/calibration.md)::

    python examples/logs/make_sea_trial.py --out examples/logs/sea-trial.csv
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from azimuthsim import io
from azimuthsim.analysis.calibration import unknowns_named, with_values
from azimuthsim.analysis.log_fit import HeldSetpoint, synthetic_log
from azimuthsim.cosim.scheduler import StepScenario
from azimuthsim.params import load_params

UNKNOWNS = ("pump.swash_limit_rad", "pump.swash_time_constant_s",
            "motor.coulomb_friction_coefficient")
FACTORS = (0.85, 1.3, 1.2)
NOISE = {"azimuth_deg": 0.05, "pressure_MPa": 0.2, "flow_L_per_s": 0.02,
         "motor_speed_rpm": 10.0}
DIGITS = {"time_s": 2, "setpoint_deg": 3, "azimuth_deg": 3, "pressure_MPa": 3,
          "flow_L_per_s": 4, "motor_speed_rpm": 1}  # what a recorder keeps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("sea-trial.csv"))
    out = ap.parse_args().out
    p = load_params("fs3510-realistic")
    us = unknowns_named(UNKNOWNS)
    truth = with_values(p, us, [getattr(getattr(p, u.section), u.field) * f
                                for u, f in zip(us, FACTORS, strict=True)])
    setpoint = HeldSetpoint(np.array([0.0, 1.0, 20.0]), np.radians([0.0, 90.0, 30.0]))
    log = synthetic_log(truth, StepScenario(target_rad=0.0, duration_s=40.0), setpoint,
                        sample_every=10, noise=NOISE, seed=2026)
    io.write_csv(out, {k: np.round(v, DIGITS[k]) for k, v in log.items()})
    for u in us:
        print(f"{u.section}.{u.field} = {getattr(getattr(truth, u.section), u.field):.6g}")
    print(f"wrote {out} ({len(log['time_s'])} rows, {math.ceil(out.stat().st_size / 1024)} kB)")


if __name__ == "__main__":
    main()
