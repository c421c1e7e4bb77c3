"""Runs as pandas DataFrames: a slewing step and a short DP run, exported and read back.

    .venv/bin/python examples/dataframe_export.py --out out/examples

Needs pandas (pip install 'azimuthsim[pandas]'). SlewingRun.to_dataframe() has the columns of
`azimuthsim step`'s CSV and DPRun.to_dataframe() those of `azimuthsim dp`'s
timeseries.parquet, in edge units named in each column (deg, rpm, MPa, L/s, kN). Writes
OUT/step.csv and OUT/dp.csv, reads them back with pandas.read_csv and prints a few values.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import pandas as pd

from azimuthsim.cosim.scheduler import StepScenario, simulate_step
from azimuthsim.dp.scenario import load_scenario
from azimuthsim.dp.simulator import simulate_dp
from azimuthsim.params import load_params


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/examples"), help="result folder")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)

    p = load_params("fs3510-realistic")
    step = simulate_step(p, StepScenario(target_rad=math.radians(120.0), duration_s=15.0))
    step_df = step.to_dataframe()
    step_df.to_csv(args.out / "step.csv", index=False)
    back = pd.read_csv(args.out / "step.csv")
    peak = back.loc[back["pressure_MPa"].abs().idxmax()]
    print(f"step: {len(back)} rows, columns {', '.join(back.columns)}")
    print(f"  final azimuth {back['azimuth_deg'].iloc[-1]:.2f} deg, peak |pressure| "
          f"{abs(peak['pressure_MPa']):.2f} MPa at {peak['time_s']:.2f} s, peak motor speed "
          f"{back['motor_speed_rpm'].abs().max():.0f} rpm")

    dp = simulate_dp(load_scenario("station-keeping"), duration_s=10.0, seed=1, engine="python")
    dp_df = dp.to_dataframe()
    dp_df.to_csv(args.out / "dp.csv", index=False)
    dp_back = pd.read_csv(args.out / "dp.csv")
    azimuths = [c for c in dp_back.columns if c.endswith("_azimuth_deg")]
    print(f"dp: {len(dp_back)} rows x {len(dp_back.columns)} columns; azimuths: "
          f"{', '.join(azimuths)}")
    last = dp_back.iloc[-1]
    print(f"  at {last['time_s']:g} s: north {last['north_m']:.3f} m, east {last['east_m']:.3f} "
          f"m, heading {last['heading_deg']:.3f} deg")
    print(f"wrote {args.out / 'step.csv'}, {args.out / 'dp.csv'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
