"""Ctrl-C always stops a run: exit 130, one line on stderr, no output folder.

OSQP catches SIGINT while it iterates and returns "interrupted" instead; before the adapter
(dp/allocation/osqp_adapter.py) turned that status into KeyboardInterrupt, 5 of 25 Ctrl-Cs
during a qp run were swallowed and the run finished with exit 0.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")

# A QP whose every solve takes a long time inside OSQP's C code (tiny tolerances, a large
# iteration cap), solved over and over from a cold start: a SIGINT sent from outside lands
# inside OSQP's solve nearly every time.
CHILD = r"""
import sys
import numpy as np
import scipy.sparse as sp
from azimuthsim.dp.allocation.osqp_adapter import OsqpSolver

rng = np.random.default_rng(0)
n, m = 300, 600
M = rng.normal(size=(n, n))
P = sp.csc_matrix(np.triu(M @ M.T + 1e-3 * np.eye(n)))
A = sp.csc_matrix(rng.normal(size=(m, n)))
lo, hi = -rng.uniform(0.0, 1.0, m), rng.uniform(0.0, 1.0, m)
s = OsqpSolver()
s.setup(P, rng.normal(size=n), A, lo, hi, {"eps_abs": 1e-14, "eps_rel": 1e-14,
        "max_iter": 10**9, "verbose": False, "polishing": False})
print("ready", flush=True)
try:
    for _ in range(100):
        s.warm_start(np.zeros(n), np.zeros(m))
        s.solve()
except KeyboardInterrupt:
    print("interrupted", flush=True)
    sys.exit(130)
print("finished", flush=True)
"""


def test_ctrl_c_inside_an_osqp_solve_raises_keyboard_interrupt() -> None:
    proc = subprocess.Popen([sys.executable, "-c", CHILD], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "ready"
    time.sleep(1.0)  # well inside the first solve
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, (out, err)
    assert out.strip().splitlines()[-1] == "interrupted"  # OSQP itself prints a line first


@pytest.mark.parametrize("allocator", ["qp", "qp-slew"])
def test_ctrl_c_stops_a_dp_run_with_exit_130_and_no_files(tmp_path: Path, allocator: str) -> None:
    out = tmp_path / "run"
    exe = Path(sys.executable).with_name("azimuthsim")
    proc = subprocess.Popen([str(exe), "dp", "--scenario", "weather-reversal", "--allocator",
                             allocator, "--duration-s", "36000", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(6.0)  # started (imports, compiled kernels from the cache) and simulating
    assert proc.poll() is None, "the 10 h run ended before the interrupt"
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, (stdout, stderr)
    assert stderr.strip().splitlines()[-1] == "azimuthsim: interrupted"
    assert "Traceback" not in stderr
    assert not out.exists()


def test_a_ctrl_c_swallowed_inside_a_callback_is_not_printed_but_still_stops() -> None:
    """Where a Ctrl-C lands inside a C callback (numba's compiler writing its disk cache),
    Python reports the KeyboardInterrupt as an unraisable exception ("Exception ignored ...
    Traceback"). The CLI's hook drops that report, keeps the flag that stops the run, and
    passes every other unraisable exception on."""
    from types import SimpleNamespace

    from azimuthsim import cli_common

    seen: list[object] = []
    hook = cli_common._quiet_interrupts(seen.append)
    try:
        hook(SimpleNamespace(exc_value=KeyboardInterrupt()))
        assert seen == []
        with pytest.raises(KeyboardInterrupt):
            cli_common.raise_if_interrupted()
        other = SimpleNamespace(exc_value=ValueError("x"))
        hook(other)
        assert seen == [other]
    finally:
        cli_common._interrupted.clear()
