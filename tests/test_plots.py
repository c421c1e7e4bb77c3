"""The paper's figures and the one-run overview: files, formats, atomic writes, input checks."""

from __future__ import annotations

import os
import struct
from pathlib import Path

import pytest

from azimuthsim.analysis.comparison import run_paper_scenarios
from azimuthsim.cosim.scheduler import SlewingRun
from azimuthsim.errors import OutputError
from azimuthsim.params.loader import load_params
from azimuthsim.plots import (
    FIGURE_NAMES,
    required_run_keys,
    write_paper_figures,
    write_run_figure,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
EXPECTED = [f"fig5{c}.png" for c in "abcdefghij"] + ["fig6.png"]


@pytest.fixture(scope="module")
def runs() -> dict[str, SlewingRun]:
    return run_paper_scenarios(load_params("fs3510-paper"))


@pytest.fixture(scope="module")
def written(runs: dict[str, SlewingRun],
            tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Path]]:
    out = tmp_path_factory.mktemp("figs") / "not" / "yet" / "there"  # created on demand
    return out, write_paper_figures(runs, out)


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, f"{path.name} is not a PNG"
    assert data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    return width, height


def test_eleven_named_figures(written: tuple[Path, list[Path]]) -> None:
    out, paths = written
    assert [p.name for p in paths] == EXPECTED
    assert list(FIGURE_NAMES) == EXPECTED
    assert all(p.parent == out for p in paths)
    assert sorted(os.listdir(out)) == sorted(EXPECTED)  # no temporary files left behind


def test_figures_are_valid_pngs_of_reasonable_size(written: tuple[Path, list[Path]]) -> None:
    for path in written[1]:
        assert path.is_file()
        assert 15_000 < path.stat().st_size < 2_000_000, path.name  # drawn, not blank or huge
        assert png_size(path) == (840, 480), path.name  # 7 x 4 in at 120 dpi


def test_rewrite_replaces_files_and_leaves_no_temporaries(
    runs: dict[str, SlewingRun], tmp_path: Path
) -> None:
    for p in EXPECTED:
        (tmp_path / p).write_bytes(b"stale")
    paths = write_paper_figures(runs, tmp_path / ".")
    assert sorted(os.listdir(tmp_path)) == sorted(EXPECTED)
    assert all(p.read_bytes()[:8] == PNG_MAGIC for p in paths)


@pytest.mark.parametrize("missing", ["opt_180deg_sync", "noopt_185deg_async", "opt_270deg_async"])
def test_missing_run_is_refused_before_anything_is_written(
    runs: dict[str, SlewingRun], tmp_path: Path, missing: str
) -> None:
    assert missing in required_run_keys()
    partial = {k: v for k, v in runs.items() if k != missing}
    with pytest.raises((KeyError, ValueError), match=missing) as info:
        write_paper_figures(partial, tmp_path)
    assert "missing" in str(info.value)
    assert os.listdir(tmp_path) == []


def test_all_required_runs_come_from_run_paper_scenarios(runs: dict[str, SlewingRun]) -> None:
    assert set(required_run_keys()) <= set(runs)


def test_failed_write_leaves_no_temporary_file(
    runs: dict[str, SlewingRun], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def fail(src: str | Path, dst: str | Path) -> None:
        raise OSError("disk full")

    (tmp_path / "run.png").write_bytes(b"previous")
    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OutputError, match="disk full"):  # one line, exit 2 at the CLI
        write_run_figure(runs["opt_90deg_async"], tmp_path / "run.png", "90 deg")
    assert os.listdir(tmp_path) == ["run.png"]
    assert (tmp_path / "run.png").read_bytes() == b"previous"  # the old file is untouched


def test_run_figure(runs: dict[str, SlewingRun], tmp_path: Path) -> None:
    target = tmp_path / "sub" / "run.png"
    out = write_run_figure(runs["opt_270deg_async"], target, "270 deg, optimized")
    assert out == target
    assert png_size(target) == (1320, 840)  # 11 x 7 in at 120 dpi
    assert target.stat().st_size > 30_000
    assert os.listdir(target.parent) == ["run.png"]
