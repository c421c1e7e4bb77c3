"""Benchmark of the live console (issue 14, item 6; docs/console.md), run by ``make bench``.

Starts ``azimuthsim serve`` on a free loopback port with one page watching (a WebSocket client
reading every frame) and measures:

- the server's CPU at ``--speed 1`` (user + system time of its process over a wall interval,
  from /proc; target <= 10 % of one core);
- the highest speed that keeps pace (real-time factor >= 90 % of the speed, as the page's
  "keeping up" flag has it) among 1, 2, 5, 10, 20, 50;
- the latency from a control sent to the first streamed frame that shows its effect (a
  setpoint; target <= one outer period + one frame = 1.1 s), at speed 1.

Writes benchmarks/console.json.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

from websockets.sync.client import connect

EXE = str(Path(sys.executable).with_name("azimuthsim"))


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class Page:
    """A page: reads every frame in a thread, keeps the latest."""

    def __init__(self, url: str) -> None:
        self.ws = connect(url.replace("http", "ws") + "ws", max_size=2**22)
        self.latest: dict = {}
        self.replies: list[dict] = []
        self.frames = 0
        self._stop = False
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop:
            try:
                m = json.loads(self.ws.recv(timeout=5))
            except Exception:
                return
            if m["type"] == "state":
                self.latest = m
                self.frames += 1
            elif m["type"] in ("ack", "error"):
                self.replies.append(m)

    def send(self, message: dict) -> None:
        self.ws.send(json.dumps(message))

    def close(self) -> None:
        self._stop = True
        self.ws.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="short intervals (smoke test)")
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("console.json"))
    args = ap.parse_args(argv)
    cpu_window, settle = (4.0, 2.0) if args.quick else (30.0, 5.0)
    proc = subprocess.Popen([EXE, "serve", "--port", "0", "--speed", "1"],
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        url = proc.stdout.readline().split()[2]
        page = Page(url)
        time.sleep(settle)
        c0, w0, f0 = cpu_s(proc.pid), time.monotonic(), page.frames
        time.sleep(cpu_window)
        c1, w1, f1 = cpu_s(proc.pid), time.monotonic(), page.frames
        cpu_pct = 100.0 * (c1 - c0) / (w1 - w0)
        frame_hz = (f1 - f0) / (w1 - w0)

        latencies = []
        for i in range(3 if args.quick else 12):
            target = 5.0 + i
            # controls spread over the phases of the outer period (a golden-ratio sequence)
            time.sleep((i * 0.6180339887) % 1.0)
            t_send = time.monotonic()
            page.send({"type": "setpoint", "north_m": target, "east_m": 0.0})
            while page.latest.get("setpoint", {}).get("north_m") != target:
                time.sleep(0.002)
                if time.monotonic() - t_send > 5.0:
                    raise RuntimeError("the setpoint never reached the frames")
            latencies.append(time.monotonic() - t_send)

        keeps = {}
        for speed in (1, 2, 5, 10, 20, 50):
            page.send({"type": "speed", "speed": speed})
            time.sleep(4.0 if not args.quick else 2.0)
            s = page.latest
            keeps[speed] = {"real_time_factor": s["real_time_factor"],
                            "keeping_up": s["keeping_up"]}
        highest = max((sp for sp, k in keeps.items()
                       if k["real_time_factor"] >= 0.9 * sp), default=0)
        page.close()
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    result = {
        "cpu_percent_of_one_core_at_speed_1": cpu_pct, "frames_per_s_to_one_page": frame_hz,
        "control_to_frame_latency_s": {"median": statistics.median(latencies),
                                       "max": max(latencies), "all": latencies},
        "highest_speed_keeping_pace": highest, "speeds": keeps, "quick": args.quick,
    }
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"console: CPU {cpu_pct:.1f} % of one core at x1 ({frame_hz:.1f} frames/s to one "
          f"page); control -> frame latency median {statistics.median(latencies):.3f} s, max "
          f"{max(latencies):.3f} s (target <= 1.1 s); keeps pace up to x{highest}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
