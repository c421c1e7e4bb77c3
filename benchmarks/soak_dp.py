#!/usr/bin/env python3
"""Soak benchmark of a long DP run: max RSS and wall time of ``azimuthsim dp`` against the
run's length.

    python benchmarks/soak_dp.py                       # 1 h and 24 h of simulated time
    python benchmarks/soak_dp.py --durations 300,3600  # other lengths (the first: the base)

Each run is ``azimuthsim dp --scenario station-keeping --duration-s D`` (hydraulic, qp-slew,
compiled engine) in its own subprocess, after one unmeasured warm-up run that fills numba's
cache; max RSS is that child's own (os.wait4: the kernel's ru_maxrss of the one process), wall
time by time.perf_counter around it. The bounds (issue 12): max RSS of the longest run within
1.2x of the first's, wall time no worse than linear, at most 30x from 1 h to 24 h (the bound
is scaled by the ratio of the durations: 30/24 of it). A benchmark, not a test: it reports,
and with ``--strict`` exits 1 when a bound is broken. The numbers are in docs/performance.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

RSS_BOUND = 1.2  # longest run's max RSS over the first's
WALL_BOUND_PER_DURATION = 30.0 / 24.0  # wall-time ratio over the duration ratio (24 h: 30x)
SCENARIO = "station-keeping"
WARMUP_S = 300.0  # beyond the scenario's metrics start (200 s)


def run_dp(duration_s: float, out: Path) -> dict[str, Any]:
    """One ``azimuthsim dp`` in a subprocess: wall time, max RSS, exit code, its summary."""
    cmd = [sys.executable, "-m", "azimuthsim.cli", "dp", "--scenario", SCENARIO,
           "--duration-s", f"{duration_s:g}", "--out", str(out)]
    with tempfile.TemporaryFile("w+") as so, tempfile.TemporaryFile("w+") as se:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=so, stderr=se, text=True)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        so.seek(0)
        se.seek(0)
        stdout, stderr = so.read().strip(), se.read().strip()
    if proc.returncode != 0:
        raise SystemExit(f"soak_dp: {' '.join(cmd)} failed ({proc.returncode}): {stderr}")
    # ru_maxrss: KiB on Linux, bytes on macOS
    rss_bytes = usage.ru_maxrss * (1 if sys.platform == "darwin" else 1024)
    parquet = out / "timeseries.parquet"
    return {"duration_s": duration_s, "wall_s": wall, "max_rss_MB": rss_bytes / 1e6,
            "real_time_factor": duration_s / wall,
            "parquet_MB": parquet.stat().st_size / 1e6 if parquet.exists() else None,
            "summary": stdout.splitlines()[-1] if stdout else ""}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--durations", default="3600,86400",
                    help="simulated durations in s, comma-separated (the first is the base)")
    ap.add_argument("--json", type=Path, default=None, help="also write the results here")
    ap.add_argument("--strict", action="store_true", help="exit 1 when a bound is broken")
    args = ap.parse_args()
    durations = [float(d) for d in args.durations.split(",")]
    rows = []
    with tempfile.TemporaryDirectory(prefix="azimuthsim-soak-") as tmp:
        run_dp(WARMUP_S, Path(tmp) / "warmup")
        for d in durations:
            rows.append(run_dp(d, Path(tmp) / f"run-{d:g}"))
            r = rows[-1]
            print(f"{d:>9g} s simulated: wall {r['wall_s']:8.1f} s, max RSS "
                  f"{r['max_rss_MB']:7.1f} MB, real-time factor {r['real_time_factor']:6.0f}, "
                  f"parquet {r['parquet_MB']:.1f} MB", flush=True)
    base, last = rows[0], rows[-1]
    rss_ratio = last["max_rss_MB"] / base["max_rss_MB"]
    wall_ratio = last["wall_s"] / base["wall_s"]
    wall_bound = WALL_BOUND_PER_DURATION * last["duration_s"] / base["duration_s"]
    ok_rss, ok_wall = rss_ratio <= RSS_BOUND, wall_ratio <= wall_bound
    print(f"max RSS {last['duration_s']:g} s / {base['duration_s']:g} s: {rss_ratio:.3f} "
          f"(bound {RSS_BOUND:g}: {'ok' if ok_rss else 'BROKEN'})")
    print(f"wall    {last['duration_s']:g} s / {base['duration_s']:g} s: {wall_ratio:.2f} "
          f"(bound {wall_bound:.3g}: {'ok' if ok_wall else 'BROKEN'})")
    from azimuthsim import __version__

    result = {"azimuthsim": __version__, "python": platform.python_version(),
              "machine": platform.machine(), "cpus": os.cpu_count(), "scenario": SCENARIO,
              "runs": rows, "rss_ratio": rss_ratio, "rss_bound": RSS_BOUND,
              "wall_ratio": wall_ratio, "wall_bound": wall_bound}
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
        print(f"wrote {args.json}")
    return 1 if args.strict and not (ok_rss and ok_wall) else 0


if __name__ == "__main__":
    raise SystemExit(main())
