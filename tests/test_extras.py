"""A light install (issue 13, item 5): the core runs `step`, `dp` and the paper's report without
the [fmu] and [studies] extras; a command that needs a missing extra says which one, in one
line, exit 2.

The extras are hidden from a subprocess by entering None for their modules in sys.modules (an
import then fails, and importlib.util.find_spec reports them missing), as on a core install.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from azimuthsim.errors import EXTRAS

HIDE = [m for mods in EXTRAS.values() for m in mods]

RUN = ("import sys\n"
       f"for m in {HIDE!r}:\n"
       "    sys.modules[m] = None\n"
       "from azimuthsim.cli import main\n"
       "sys.argv = ['azimuthsim', *sys.argv[1:]]\n"
       "main()\n")


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", RUN, *args], cwd=cwd, capture_output=True,
                          text=True, timeout=600)


def test_the_extras_match_pyproject() -> None:
    import tomllib

    toml = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())
    extras = toml["project"]["optional-dependencies"]
    core = " ".join(toml["project"]["dependencies"])
    for extra, modules in EXTRAS.items():
        declared = " ".join(extras[extra])
        for m in modules:
            assert m in declared and m not in core, (extra, m)


@pytest.mark.parametrize(("args", "extra"), [
    (["fmu", "build", "--runtime", "python", "--out", "f"], "fmu"),
    (["fmu", "build-controller", "--runtime", "python", "--out", "f"], "fmu"),
    (["sweep", "--spec", "slewing-envelope", "--out", "s"], "studies"),
    (["serve", "--port", "0"], "console"),
])
def test_a_command_needing_a_missing_extra_names_it(tmp_path: Path, args: list[str],
                                                    extra: str) -> None:
    r = _run(args, tmp_path)
    assert r.returncode == 2
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and f"pip install 'azimuthsim[{extra}]'" in lines[0], r.stderr
    assert list(tmp_path.iterdir()) == []


def test_the_core_runs_step_dp_and_the_paper_report_without_extras(tmp_path: Path) -> None:
    r = _run(["step", "--target-deg", "60", "--duration-s", "5", "--engine", "python",
              "--out", "s.csv"], tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "s.csv").stat().st_size > 0
    r = _run(["dp", "--scenario", "station-keeping", "--duration-s", "12",
              "--metrics-start-s", "2", "--engine", "python", "--out", "dp"], tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "dp" / "metrics.json").is_file()
    # the paper command's modules import without the extras (its full run is test_paper's)
    probe = subprocess.run([sys.executable, "-c", RUN.split("from azimuthsim.cli")[0]
                            + "import azimuthsim.reports.paper, azimuthsim.reports.linear\n"],
                           capture_output=True, text=True, timeout=120)
    assert probe.returncode == 0, probe.stderr
    # the native FMUs need no extra, only a C compiler (docs/fmu.md)
    if shutil.which("cc") or shutil.which("gcc"):
        r = _run(["fmu", "build", "--no-win64", "--out", "f"], tmp_path)
        assert r.returncode == 0, r.stderr
        assert (tmp_path / "f" / "AzimuthThruster.fmu").is_file()
