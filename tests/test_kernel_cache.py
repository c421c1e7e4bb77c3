"""Compiled kernels are rebuilt when any function they compile changes: numba keys its disk
cache by the kernel's own file only, so azimuthsim keys it by the package's source too
(jit.cached_kernel). Issue: "editing an element function changes the next compiled run's
result"."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import azimuthsim
from azimuthsim.jit import invalidate_if_sources_changed, source_digest

PACKAGE = Path(azimuthsim.__file__).resolve().parent

RUN = """
import math
from azimuthsim.params import load_params
from azimuthsim.cosim.scheduler import StepScenario, simulate_step
run = simulate_step(load_params("fs3510-paper"), StepScenario(target_rad=math.radians(90.0),
                    duration_s=5.0), engine="compiled")
print(repr(float(run.azimuth_rad[-1])))
"""


def _run(root: Path) -> float:
    out = subprocess.run([sys.executable, "-c", RUN], capture_output=True, text=True,
                         check=True, timeout=600, env={"PYTHONPATH": str(root), "PATH": ""},
                         cwd=root)
    return float(out.stdout.strip().splitlines()[-1])


def test_editing_an_element_function_changes_the_next_compiled_run(tmp_path: Path) -> None:
    """A copy of the package: run the compiled step (it compiles and caches), edit the pump's
    flow equation in pump.py (not the kernel's file), run again in a new process: the result
    follows the edit instead of the cached machine code."""
    root = tmp_path / "src"
    shutil.copytree(PACKAGE, root / "azimuthsim",
                    ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    first = _run(root)
    assert _run(root) == first  # cached and unchanged: the same answer
    pump = root / "azimuthsim" / "slewing" / "pump.py"
    text = pump.read_text("utf-8")
    edited = text.replace("return saturate(speed_rad_per_s * gain_m3_per_rad2 * swash_rad,",
                          "return saturate(0.5 * speed_rad_per_s * gain_m3_per_rad2 * swash_rad,")
    assert edited != text
    pump.write_text(edited, "utf-8")
    assert _run(root) != first


def test_the_stamp_flushes_only_on_a_new_digest(tmp_path: Path) -> None:
    import numba

    def add_one(x: float) -> float:
        return x + 1.0

    d = numba.njit(cache=True)(add_one)
    assert invalidate_if_sources_changed(d, "a")  # no stamp yet: flushed and stamped
    assert not invalidate_if_sources_changed(d, "a")
    assert invalidate_if_sources_changed(d, "b")
    assert d(1.0) == 2.0


def test_the_digest_covers_every_module(tmp_path: Path) -> None:
    root = tmp_path / "pkg"
    (root / "sub").mkdir(parents=True)
    (root / "a.py").write_text("x = 1\n")
    (root / "sub" / "b.py").write_text("y = 2\n")
    before = source_digest(root)
    (root / "sub" / "b.py").write_text("y = 3\n")
    assert source_digest(root) != before
