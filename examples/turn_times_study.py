"""A custom study from Python: the time to turn 30, 60 and 120 deg with 3 healthy motors.

    .venv/bin/python examples/turn_times_study.py --out out/examples

Each turn is a step from rest (analysis.turn_times: complete = within 1 deg of the target and
staying there), for the fs3510-realistic set with all six motors and with three. Prints the
table and writes it to OUT/turn-times.csv (plain CSV, pandas.read_csv reads it with no options)
with what made it in OUT/turn-times.csv.json.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from azimuthsim import __version__, io
from azimuthsim.analysis.turn_times import turn_times

TURNS_DEG = (30.0, 60.0, 120.0)
PARAMS = "fs3510-realistic"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/examples"), help="result folder")
    args = parser.parse_args(argv)
    motors = (6, 3)
    times = {n: turn_times(PARAMS, TURNS_DEG, healthy_motors=n, duration_s=40.0) for n in motors}
    print(f"time to turn ({PARAMS}, from rest, within 1 deg):")
    print("  turn   " + "  ".join(f"{n} motors" for n in motors))
    for turn in TURNS_DEG:
        print(f"  {turn:4.0f} deg " + "  ".join(f"{times[n][turn]:6.2f} s " for n in motors))
    table = args.out / "turn-times.csv"
    io.write_csv(table, {"turn_deg": list(TURNS_DEG),
                         **{f"time_to_complete_{n}_motors_s": [times[n][t] for t in TURNS_DEG]
                            for n in motors}},
                 meta={"azimuthsim": __version__, "params": PARAMS, "tolerance_deg": 1.0,
                       "description": "time to turn from rest: within tolerance of the target "
                                      "and staying there"})
    print(f"wrote {table}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
