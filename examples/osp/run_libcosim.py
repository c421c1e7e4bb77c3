"""Run OspSystemStructure.xml (thruster FMU every 0.01 s, controller FMU every 1 s) in libcosim.

    .venv/bin/python examples/osp/run_libcosim.py --out out/osp

Builds AzimuthThruster.fmu and AzimuthController.fmu into --out (nothing binary is checked in),
copies OspSystemStructure.xml beside them, runs it with libcosimpy and compares the thruster's
azimuth with azimuthsim's native two-rate run of the same case (cosim.scheduler.simulate_step):
like-for-like with the outer command delayed one outer period, as libcosim's fixed-step
exchange does (StepScenario(..., command_delay_periods=1)), and with the paper's scheme (no
delay). The same two FMUs also run in a small fmpy master in either ordering. Writes
osp_vs_native.png (or .svg, .pdf: --format) and osp_azimuth.csv; exits 1 if a like-for-like
comparison is off by more than 0.1 deg. README.md explains the numbers.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from azimuthsim.errors import AzimuthsimError
from azimuthsim.fmu.report import osp_example
from azimuthsim.io import FIGURE_FORMATS

HERE = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/osp"),
                        help="folder for the FMUs, the staged structure file and the results")
    parser.add_argument("--params", default="fs3510-paper",
                        help="parameter set: fs3510-paper (default: the documented comparison), "
                             "fs3510-physical, fs3510-realistic or FILE.toml")
    parser.add_argument("--duration-s", type=float, default=40.0,
                        help="simulated time, s (a whole number of seconds)")
    parser.add_argument("--format", choices=FIGURE_FORMATS, default="png",
                        help="figure file format (default: png)")
    parser.add_argument("--runtime", choices=("native", "python"), default="native",
                        help="native C binaries (default) or the pythonfmu build")
    args = parser.parse_args(argv)
    try:
        result = osp_example(HERE / "OspSystemStructure.xml", args.out, params=args.params,
                             duration_s=args.duration_s, fmt=args.format,
                             runtime=args.runtime)
    except AzimuthsimError as exc:
        print(f"run_libcosim: error: {exc}", file=sys.stderr)
        return 2
    print(result.text)
    print("wrote " + ", ".join(str(f) for f in result.files))
    if not result.ok:
        print("run_libcosim: a like-for-like comparison is off by more than 0.1 deg",
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
