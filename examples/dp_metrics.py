"""A DP run from Python and its metrics: station keeping, hydraulic thrusters against ideal ones.

    .venv/bin/python examples/dp_metrics.py --out out/examples --duration-s 20

Loads the shipped station-keeping scenario, runs it twice for a short time (the readable Python
engine, no compilation; engine="compiled" is the fast one once compiled), computes the metrics
of azimuthsim.dp.metrics from --settle-s on, prints them side by side and writes them to
OUT/dp-metrics.json.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from azimuthsim import __version__, io
from azimuthsim.dp.metrics import dp_metrics
from azimuthsim.dp.scenario import load_scenario
from azimuthsim.dp.simulator import simulate_dp

SHOWN = ("rms_position_error_m", "max_position_error_m", "max_heading_error_deg",
         "shaft_energy_MJ", "total_azimuth_travel_deg")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/examples"), help="result folder")
    parser.add_argument("--duration-s", type=float, default=20.0, help="simulated time, s")
    parser.add_argument("--settle-s", type=float, default=10.0, help="metrics from this time, s")
    parser.add_argument("--seed", type=int, default=1, help="the environment's random seed")
    args = parser.parse_args(argv)
    sc = load_scenario("station-keeping")
    metrics = {}
    for thrusters in ("ideal", "hydraulic"):
        run = simulate_dp(sc, thrusters=thrusters, allocator="qp-slew",
                          duration_s=args.duration_s, seed=args.seed, engine="python")
        metrics[thrusters] = dp_metrics(run, settle_s=args.settle_s)
    print(f"{sc.name}, {args.duration_s:g} s, metrics from {args.settle_s:g} s:")
    print(f"  {'metric':28s} {'ideal':>10s} {'hydraulic':>10s}")
    for key in SHOWN:
        print(f"  {key:28s} {metrics['ideal'][key]:10.4g} {metrics['hydraulic'][key]:10.4g}")
    path = io.write_json(args.out / "dp-metrics.json", {
        "azimuthsim": __version__, "scenario": sc.name, "seed": args.seed,
        "duration_s": args.duration_s, "settle_s": args.settle_s, "metrics": metrics})
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
