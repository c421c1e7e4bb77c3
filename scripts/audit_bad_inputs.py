#!/usr/bin/env python3
"""Re-run of issue 12's bad-input audit as a matrix: every command, every option, with values
that do not parse, are not finite, lie out of range or name files that cannot be used.

    python scripts/audit_bad_inputs.py [--jobs 2] [--out audit.md]

Each case runs the installed ``azimuthsim`` in a subprocess in an empty folder, off a terminal.
A bare command or group prints its help on stdout and exits 2 (as click's convention).
A case **fails** when it ends in a traceback (or exit 1), prints click's usage box, is refused
with more than one stderr line (the compile notice aside), leaves a file behind after a
refusal, prints a NaN, or runs past its time limit. Cases that run (exit 0) are listed for a
reading: a value such as ``--initial-deg 0`` is valid and should run.

It is a script, not a test (some 300 subprocesses take minutes); tests/test_bad_inputs.py holds
one case per class of bad input for CI.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

EXE = str(Path(sys.executable).with_name("azimuthsim"))
LONG = "x" * 300
NUMBERS = ["abc", "nan", "inf", "-inf", "-1", "0", "1e308", "-1e308", ""]
INTEGERS = ["abc", "2.5", "-1", "0", "1e3", "99999999999999999999", ""]
OUT_PATHS = ["/proc/azs/x", "/nonexistent/a/b", f"{LONG}/x", LONG, "/"]


@dataclass(frozen=True)
class Command:
    args: tuple[str, ...]  # a valid, quick invocation, with OUT for the output
    numbers: tuple[str, ...] = ()
    integers: tuple[str, ...] = ()
    names: tuple[str, ...] = ()  # --params / --scenario / --spec / --slewing-params
    choices: tuple[str, ...] = ()
    out: str = "--out"
    out_suffix: str = ""


COMMANDS = [
    Command(("step", "--target-deg", "90", "--duration-s", "5", "--out", "OUT"),
            numbers=("--target-deg", "--initial-deg", "--duration-s", "--outer-period-s",
                     "--inner-period-s", "--load-torque-Nm"),
            integers=("--healthy-motors", "--command-delay-periods"), names=("--params",),
            choices=("--engine",), out_suffix=".csv"),
    Command(("constraints", "--out", "OUT"),
            numbers=("--load-torque-Nm", "--outer-period-s", "--tolerance-deg"),
            integers=("--healthy-motors",), names=("--params",)),
    Command(("linear", "--out", "OUT"), numbers=("--step-deg",), names=("--params",)),
    Command(("calibrate", "--max-evaluations", "2", "--out", "OUT"),
            integers=("--max-evaluations",), names=("--params",), out_suffix=".toml"),
    Command(("dp", "--scenario", "station-keeping", "--duration-s", "12", "--metrics-start-s",
             "2", "--out", "OUT"), numbers=("--duration-s", "--metrics-start-s"),
            integers=("--seed",), names=("--scenario", "--slewing-params"),
            choices=("--thrusters", "--allocator", "--engine")),
    Command(("dp-compare", "--scenario", "station-keeping", "--duration-s", "12", "--out", "OUT"),
            numbers=("--duration-s",), integers=("--seed",),
            names=("--scenario", "--slewing-params")),
    Command(("sweep", "--spec", "slewing-envelope", "--out", "OUT"),
            numbers=("--connect-timeout-s",), integers=("--workers",), names=("--spec",),
            choices=("--scheduler",)),
    Command(("fmu", "build", "--out", "OUT"), names=("--params",)),
    Command(("paper", "--out", "OUT"), names=("--params",)),
]


def _bad_files(root: Path) -> dict[str, str]:
    """Parameter / scenario / spec files that cannot be used."""
    root.mkdir(parents=True, exist_ok=True)
    files = {
        "broken.toml": "[motor\nx = ",
        "empty.toml": "",
        "unknown.toml": "[nonsense]\nvalue = 1\n",
        "binary.toml": "\x00\x01\x02",
    }
    for name, text in files.items():
        (root / name).write_text(text)
    (root / "folder.toml").mkdir(exist_ok=True)
    return {name: str(root / name) for name in [*files, "folder.toml"]}


def cases(bad: dict[str, str]) -> list[tuple[str, list[str]]]:
    out: list[tuple[str, list[str]]] = [
        ("no command", []), ("unknown command", ["fly"]), ("unknown flag", ["step", "--fast"]),
        ("missing option", ["step", "--out", "OUT.csv"]), ("bare group", ["fmu"]),
    ]
    for c in COMMANDS:
        base = list(c.args)
        target = f"OUT{c.out_suffix}"
        base = [target if a == "OUT" else a for a in base]

        def with_opt(opt: str, value: str, base: list[str] = base) -> list[str]:
            if opt in base:
                i = base.index(opt)
                return [*base[:i + 1], value, *base[i + 2:]]
            return [*base, opt, value]

        name = " ".join(c.args[:2] if c.args[0] == "fmu" else c.args[:1])
        for opt in c.numbers:
            out += [(f"{name} {opt} {v!r}", with_opt(opt, v)) for v in NUMBERS]
        for opt in c.integers:
            out += [(f"{name} {opt} {v!r}", with_opt(opt, v)) for v in INTEGERS]
        for opt in c.names:
            out += [(f"{name} {opt} {v}", with_opt(opt, path))
                    for v, path in [("nope", "nope"), ("missing.toml", "/nonexistent.toml"),
                                    *bad.items()]]
        for opt in c.choices:
            out += [(f"{name} {opt} bogus", with_opt(opt, "bogus")),
                    (f"{name} {opt} ''", with_opt(opt, ""))]
        out += [(f"{name} --out {p[:20]}", with_opt(c.out, p + c.out_suffix)) for p in OUT_PATHS]
    return out


@dataclass(frozen=True)
class Outcome:
    label: str
    rc: int | None
    verdict: str
    stderr_first: str


def _stderr_lines(text: str) -> list[str]:
    return [ln for ln in text.splitlines()
            if ln.strip() and not ln.startswith("azimuthsim: compiling")]


def run_case(label: str, args: list[str], timeout_s: float) -> Outcome:
    with tempfile.TemporaryDirectory() as tmp:
        try:
            r = subprocess.run([EXE, *args], cwd=tmp, capture_output=True, text=True,
                               timeout=timeout_s, env={**os.environ, "COLUMNS": "100"})
        except subprocess.TimeoutExpired:
            return Outcome(label, None, "FAIL timeout", "")
        left = sorted(p.name for p in Path(tmp).iterdir())
        lines = _stderr_lines(r.stderr)
        first = lines[0][:160] if lines else ""
        if "Traceback" in r.stderr or r.returncode == 1:
            return Outcome(label, r.returncode, "FAIL traceback", first)
        if "Usage:" in r.stderr:
            return Outcome(label, r.returncode, "FAIL usage box", first)
        if r.returncode == 0:
            bad = "nan" in r.stdout.lower().split()
            return Outcome(label, 0, "FAIL nan output" if bad else "ran", first)
        if r.returncode == 2 and len(lines) == 1 and not left:
            return Outcome(label, 2, "refused", first)
        if r.returncode == 2 and not lines and "--help" in r.stdout and not left:
            return Outcome(label, 2, "help", "")  # a bare command or group: its help, exit 2
        why = f"{len(lines)} stderr lines" if len(lines) != 1 else f"left {left}"
        return Outcome(label, r.returncode, f"FAIL refusal ({why})", first)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--timeout-s", type=float, default=240.0)
    ap.add_argument("--out", type=Path, default=Path("audit.md"))
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        todo = cases(_bad_files(Path(tmp) / "bad"))
        with ThreadPoolExecutor(args.jobs) as pool:
            results = list(pool.map(lambda c: run_case(c[0], c[1], args.timeout_s), todo))
    counts: dict[str, int] = {}
    for o in results:
        key = o.verdict.split(" (")[0]
        counts[key] = counts.get(key, 0) + 1
    rows = [f"| {o.label} | {o.rc} | {o.verdict} | {o.stderr_first.replace('|', '/')} |"
            for o in results]
    summary = ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
    args.out.write_text(f"# Bad-input audit: {len(results)} cases\n\n{summary}\n\n"
                        "| case | exit | verdict | stderr |\n|---|---|---|---|\n"
                        + "\n".join(rows) + "\n")
    print(f"{len(results)} cases: {summary}; wrote {args.out}")
    return 1 if any(o.verdict.startswith("FAIL") for o in results) else 0


if __name__ == "__main__":
    raise SystemExit(main())
