"""The DP plant's segment, translated to C by azimuthsim.fmu.cgen, is the Python one, bit for bit.

The groundwork of a native plant FMU (issue 22, item 4): ``dp.kernels.dp_segment`` (the vessel's
RK4, the environment's forces, the steering loads, every thruster's propeller lag and slewing
step loop, the back-driven flags, the row record) and everything it calls are translated with
the array dimensions of a real run (``cgen.dims_of``, as numba specialises on its arguments).
Its arguments are captured from the readable engine in the middle of two DP scenarios, the
segment is run once as Python and once as C on copies, and every array it writes (vessel state,
fleet state, rows) and its return value must be the same doubles.
"""

from __future__ import annotations

import copy
import ctypes
import inspect
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from azimuthsim.dp import engine as dp_engine
from azimuthsim.dp import kernels
from azimuthsim.dp.scenario import load_scenario
from azimuthsim.dp.simulator import simulate_dp
from azimuthsim.fmu import cgen
from test_cgen import CArray, compile_library

pytestmark = pytest.mark.skipif(
    shutil.which("cc") is None and shutil.which("gcc") is None and os.environ.get("CI") != "true",
    reason="no C compiler")

CAPTURE_FROM_TICK = 2000  # 20 s in: the thrusters turn, the loads act


def capture(scenario: str, duration_s: float, n: int = 3) -> list[dict[str, Any]]:
    """The keyword arguments of the first ``n`` dp_segment calls from CAPTURE_FROM_TICK on."""
    calls: list[dict[str, Any]] = []
    cls = next(c for _, c in inspect.getmembers(dp_engine, inspect.isclass)
               if hasattr(c, "_next_event"))
    init = cls.__init__

    def spy(**kw: Any) -> int:
        if len(calls) < n and kw["k_start"] >= CAPTURE_FROM_TICK:
            calls.append(copy.deepcopy(kw))
        return int(kernels.dp_segment(**kw))

    def patched(self: Any, *a: Any, **k: Any) -> None:
        init(self, *a, **k)
        self._segment = spy

    cls.__init__ = patched  # type: ignore[method-assign]
    try:
        simulate_dp(load_scenario(scenario), engine="python", duration_s=duration_s)
    finally:
        cls.__init__ = init  # type: ignore[method-assign]
    assert len(calls) == n
    return calls


def dims(call: dict[str, Any]) -> cgen.Dims:
    out: cgen.Dims = {(kernels.dp_segment, "x"): call["x"].ndim,
                      (kernels.dp_segment, "out"): call["out"].ndim}
    for name in ("vk", "env", "cmd", "fleet"):
        out.update(cgen.dims_of(call[name]))
    return out


class Marshal:
    """Python values as the C kernel's structs; arrays as float64 copies (int64 arrays, exact
    in a double, included) that the C writes into and the test reads back."""

    def __init__(self, translator: cgen.Translator) -> None:
        self.tr = translator
        self.keep: list[Any] = []
        self.structs: dict[Any, type[ctypes.Structure]] = {}

    def ctype(self, t: Any) -> Any:
        if t is float:
            return ctypes.c_double
        if t is int:
            return ctypes.c_int64
        if t is bool:
            return ctypes.c_bool
        if isinstance(t, cgen.ArrayType):
            return CArray
        if t not in self.structs:
            fields = [(n, self.ctype(ft)) for n, ft in cgen._fields(t)]
            self.structs[t] = type(cgen._c_type(t), (ctypes.Structure,), {"_fields_": fields})
        return self.structs[t]

    def array(self, a: np.ndarray) -> tuple[CArray, np.ndarray]:
        buf = np.ascontiguousarray(a, dtype=np.float64).copy()
        self.keep.append(buf)
        rows, cols = (buf.shape[0], buf.shape[1]) if buf.ndim == 2 else (buf.shape[0], 1)
        return CArray(buf.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), rows, cols), buf

    def value(self, v: Any, t: Any, written: dict[str, np.ndarray], path: str) -> Any:
        if isinstance(t, cgen.ArrayType):
            arr, buf = self.array(v)
            written[path] = buf
            return arr
        if cgen._is_record(t):
            return self.ctype(t)(*(self.value(getattr(v, n) if hasattr(v, n) else v[i], ft,
                                              written, f"{path}.{n}")
                                   for i, (n, ft) in enumerate(cgen._fields(t))))
        return self.ctype(t)(v)


def run_both(lib: ctypes.CDLL, tr: cgen.Translator, call: dict[str, Any]) -> None:
    py_args = copy.deepcopy(call)
    want = kernels.dp_segment(**py_args)
    params = tr.functions[kernels.dp_segment].params
    m = Marshal(tr)
    written: dict[str, np.ndarray] = {}
    c_args = [m.value(call[n], t, written, n) for n, t in params]
    fn = lib.as_dp_segment
    fn.argtypes = [m.ctype(t) for _, t in params]
    fn.restype = ctypes.c_int64
    got = fn(*c_args)
    assert got == want
    compared = 0
    for path, buf in written.items():
        obj: Any = py_args
        for part in path.split("."):
            obj = obj[part] if isinstance(obj, dict) else getattr(obj, part)
        assert np.array_equal(buf, np.asarray(obj, dtype=np.float64), equal_nan=True), path
        compared += 1
    assert compared > 30  # x, out and every array of the fleet, the commands, the environment


@pytest.fixture(scope="module")
def calls() -> dict[str, list[dict[str, Any]]]:
    return {s: capture(s, 24.0) for s in ("weather-reversal", "motors-lost")}


@pytest.mark.parametrize("scenario", ["weather-reversal", "motors-lost"])
def test_the_dp_segment_in_c_is_the_python_segment(calls: dict[str, list[dict[str, Any]]],
                                                   scenario: str, tmp_path: Path) -> None:
    first = calls[scenario][0]
    tr = cgen.Translator((kernels.dp_segment,), dims(first))
    lib = compile_library(tr.source(), tmp_path)
    for call in calls[scenario]:
        run_both(lib, tr, call)
    # the segment moved the vessel and the thrusters (a copy that did nothing would pass too)
    after = copy.deepcopy(first)
    kernels.dp_segment(**after)
    assert not np.array_equal(after["x"], first["x"])
    assert not np.array_equal(after["fleet"].slewing, first["fleet"].slewing)


@pytest.mark.parametrize("scenario", ["weather-reversal", "motors-lost"])
def test_the_slew_windows_in_c_are_the_python_windows(calls: dict[str, list[dict[str, Any]]],
                                                     scenario: str, tmp_path: Path) -> None:
    """dp.kernels.fleet_slew_windows (slewing.reach run forward under the load envelope: the
    allocation's window, what a plant FMU would hand a qp-slew allocation), C against Python,
    on the fleet of each captured segment."""
    d = dims(calls[scenario][0])
    d[(kernels.fleet_slew_windows, "out")] = 2
    tr = cgen.Translator((kernels.fleet_slew_windows,), d)
    lib = compile_library(tr.source(), tmp_path)
    params = tr.functions[kernels.fleet_slew_windows].params
    widths = []
    for call in calls[scenario]:
        f = call["fleet"]
        n = f.kind.shape[0]
        want = np.zeros((n, 2))
        kernels.fleet_slew_windows(copy.deepcopy(f), 100, 0.01, want)
        m = Marshal(tr)
        written: dict[str, np.ndarray] = {}
        args = [m.value(f, params[0][1], written, "fleet"), ctypes.c_int64(100),
                ctypes.c_double(0.01), m.value(np.zeros((n, 2)), params[3][1], written, "out")]
        fn = lib.as_fleet_slew_windows
        fn.argtypes = [m.ctype(t) for _, t in params]
        fn.restype = None
        fn(*args)
        assert np.array_equal(written["out"], want)
        widths.append(float(np.max(want[:, 1] - want[:, 0])))
    assert max(widths) > 0.01  # windows of a turning fleet, not zeros


def test_an_array_of_unknown_dimensions_is_refused() -> None:
    with pytest.raises(cgen.TranslationError, match="unknown dimensions"):
        cgen.kernel_source((kernels.dp_segment,), {})
