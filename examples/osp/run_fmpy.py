"""Run the thruster FMU alone in fmpy (its outer loop inside) beside the native run.

    .venv/bin/python examples/osp/run_fmpy.py --out out/osp --target-deg 180

Builds AzimuthThruster.fmu into --out, simulates a setpoint step with fmpy.simulate_fmu with
communication steps of 0.01 s (the inner period) and of 1 s (100 inner ticks per step), and
compares the azimuth with azimuthsim's native run of the paper's scheme
(cosim.scheduler.simulate_step, no command delay: the outer loop runs inside the FMU in the
native order). Writes fmpy_vs_native.png (or .svg, .pdf: --format) and fmpy_azimuth.csv;
exits 1 if a run is off by more than 0.1 deg.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from azimuthsim.errors import AzimuthsimError
from azimuthsim.fmu.report import fmpy_example
from azimuthsim.io import FIGURE_FORMATS


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/osp"),
                        help="folder for the FMU and the results")
    parser.add_argument("--params", default="fs3510-paper",
                        help="parameter set: fs3510-paper (default: the documented comparison), "
                             "fs3510-physical, fs3510-realistic or FILE.toml")
    parser.add_argument("--target-deg", type=float, default=180.0,
                        help="setpoint step from 0 deg at t = 0, deg")
    parser.add_argument("--duration-s", type=float, default=40.0,
                        help="simulated time, s (a whole number of seconds)")
    parser.add_argument("--format", choices=FIGURE_FORMATS, default="png",
                        help="figure file format (default: png)")
    parser.add_argument("--runtime", choices=("native", "python"), default="native",
                        help="native C binaries (default) or the pythonfmu build")
    args = parser.parse_args(argv)
    try:
        result = fmpy_example(args.out, params=args.params,
                              target_rad=math.radians(args.target_deg),
                              duration_s=args.duration_s, fmt=args.format,
                             runtime=args.runtime)
    except AzimuthsimError as exc:
        print(f"run_fmpy: error: {exc}", file=sys.stderr)
        return 2
    print(result.text)
    print("wrote " + ", ".join(str(f) for f in result.files))
    if not result.ok:
        print("run_fmpy: a run is off by more than 0.1 deg", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
