"""Talkative long work (issue 13, item 6): plain progress lines off a terminal, a notice before
the first compile, `azimuthsim warmup`."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from azimuthsim import cli_common, jit

EXE = str(Path(sys.executable).with_name("azimuthsim"))

LINE = re.compile(r"^azimuthsim: work (\d+) %( \(.*\))?, elapsed \d+:\d\d:\d\d"
                  r"(, about \d+:\d\d:\d\d left)?$")


def _drive(capsys: pytest.CaptureFixture[str], interval_s: float, steps: int,
           fields_text: str = "") -> list[str]:
    with cli_common.PlainProgress("work", interval_s, fields_text) as prog:
        task = prog.add_task("", total=steps, done=0)
        for k in range(steps):
            prog.update(task, advance=1, done=k + 1)
    return capsys.readouterr().err.splitlines()


def test_plain_progress_prints_percentage_elapsed_and_estimate(
        capsys: pytest.CaptureFixture[str]) -> None:
    lines = _drive(capsys, 0.0, 4, "done {done}")
    assert len(lines) == 4  # interval 0: a line per update
    pcts = [int(LINE.match(ln).group(1)) for ln in lines]  # type: ignore[union-attr]
    assert pcts == [25, 50, 75, 100]
    assert "(done 2)" in lines[1]
    assert "left" in lines[0]  # an estimate once some work is done


def test_a_heartbeat_line_comes_while_the_work_reports_nothing(
        capsys: pytest.CaptureFixture[str]) -> None:
    """A compile or one long case sends no update for minutes: the line still comes, every
    interval (here 0.1 s, waited for 1 s: several lines, none of them after the exit)."""
    import time

    with cli_common.PlainProgress("work", 0.1) as prog:
        task = prog.add_task("", total=10)
        prog.update(task, completed=3)
        time.sleep(1.0)
    after = capsys.readouterr().err.splitlines()
    time.sleep(0.3)
    assert capsys.readouterr().err == ""  # the heartbeat stopped with the work
    assert len(after) >= 2 and all(LINE.match(ln) for ln in after), after
    assert all(" 30 %" in ln for ln in after)


def test_plain_progress_is_silent_for_work_shorter_than_the_interval(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert _drive(capsys, 3600.0, 50) == []


def test_progress_bar_off_a_terminal_is_the_plain_one(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("AZIMUTHSIM_PROGRESS_INTERVAL_S", "2.5")
    prog = cli_common.progress_bar("dp", engine="python")  # pytest's stderr is no tty
    assert isinstance(prog, cli_common.PlainProgress)
    assert prog.interval_s == 2.5
    monkeypatch.setenv("AZIMUTHSIM_PROGRESS_INTERVAL_S", "soon")
    assert cli_common.progress_bar("dp", engine="python").interval_s == (
        cli_common.PLAIN_PROGRESS_INTERVAL_S)


def _tiny(x: float) -> float:
    return 2.0 * x


def test_an_uncached_kernel_is_announced_once_and_not_after_compiling(
        capsys: pytest.CaptureFixture[str], tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))  # a fresh cache of its own
    import numba

    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path))
    kernel = jit.cached_kernel(_tiny)
    try:
        assert "_tiny" in jit.uncached_kernels()
        cli_common.compile_notice()
        assert "compiling" in capsys.readouterr().err
        assert kernel(1.5) == 3.0
        assert "_tiny" not in jit.uncached_kernels()
        cli_common.compile_notice()
        assert "_tiny" not in capsys.readouterr().err
    finally:
        jit._KERNELS.remove(kernel)


def test_warmup_leaves_every_kernel_cached(tmp_path: Path) -> None:
    r = subprocess.run([EXE, "warmup"], cwd=tmp_path, capture_output=True, text=True,
                       timeout=900)
    assert r.returncode == 0, r.stderr
    assert "kernels" in r.stdout
    probe = subprocess.run([sys.executable, "-c",
                            "import azimuthsim.dp.simulator, azimuthsim.slewing.kernels\n"
                            "from azimuthsim import jit\nprint(jit.uncached_kernels())"],
                           capture_output=True, text=True, timeout=300)
    assert probe.stdout.strip() == "[]", probe.stdout + probe.stderr
