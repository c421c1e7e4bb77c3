"""The C kernel of the native FMUs is the Python source, translated (azimuthsim.fmu.cgen).

Each translated function is compiled into a shared library and called through ctypes beside
the Python function it comes from. The C is written operation by operation in CPython's order
and compiled without contraction or fast-math, and libm's tanh is CPython's math.tanh, so the
two agree *bit for bit* (stronger than the 1e-12 relative the issue asks for): any difference is
a translation error. The step loop is compared over whole runs of every shipped set, with lost
motors and load, both outer-loop modes and a command delay.
"""

from __future__ import annotations

import ctypes
import math
import os
import shutil
import subprocess
import typing
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from azimuthsim.cosim.scheduler import step_loop_config
from azimuthsim.fmu import cgen
from azimuthsim.fmu.native_build import CFLAGS, STRICT_CFLAGS
from azimuthsim.params import load_params
from azimuthsim.slewing.kernels import step_loop
from azimuthsim.slewing.plant import plant_constants
from azimuthsim.slewing.swash_plate import saturate
from azimuthsim.timing import Clock

# CI installs the compilers (.ci/run): there a missing one fails the tests instead of skipping
pytestmark = pytest.mark.skipif(
    shutil.which("cc") is None and shutil.which("gcc") is None and os.environ.get("CI") != "true",
    reason="no C compiler")

SETS = ("fs3510-paper", "fs3510-physical", "fs3510-realistic")


def compile_library(source: str, tmp: Path, name: str = "kernel",
                    extra: tuple[str, ...] = ()) -> ctypes.CDLL:
    """The kernel's functions as exported symbols (AS_API empty) in a shared library
    (``extra``: flags after the build's own, as a user's would come)."""
    header = tmp / "azimuthsim_kernel.h"
    header.write_text(source, "utf-8")
    unit = tmp / f"{name}.c"
    unit.write_text('#include "azimuthsim_kernel.h"\n', "utf-8")
    lib = tmp / f"lib{name}.so"
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc is not None
    subprocess.run([cc, *CFLAGS, *STRICT_CFLAGS, *extra, "-DAS_API=", "-fPIC", "-shared", "-I",
                    str(tmp), str(unit), "-o", str(lib), "-lm"], check=True, capture_output=True)
    return ctypes.CDLL(str(lib))


class CArray(ctypes.Structure):
    _fields_ = [("data", ctypes.POINTER(ctypes.c_double)), ("rows", ctypes.c_int64),
                ("cols", ctypes.c_int64)]


_STRUCTS: dict[Any, type[ctypes.Structure]] = {}


def ctype(t: Any) -> Any:
    """The ctypes type of a Python annotation, as cgen maps it."""
    if t is float:
        return ctypes.c_double
    if t is int:
        return ctypes.c_int64
    if t is bool:
        return ctypes.c_bool
    if t is np.ndarray or isinstance(t, cgen.ArrayType):
        return CArray
    if t not in _STRUCTS:
        fields = [(n, ctype(ft)) for n, ft in cgen._fields(t)]
        _STRUCTS[t] = type(cgen._c_type(t), (ctypes.Structure,), {"_fields_": fields})
    return _STRUCTS[t]


def to_c(value: Any, t: Any) -> Any:
    if cgen._is_record(t):
        return ctype(t)(*(to_c(v, ft) for v, (_, ft) in zip(value, cgen._fields(t),
                                                              strict=True)))
    return ctype(t)(value)


def from_c(value: Any, t: Any) -> Any:
    if cgen._is_record(t):
        return tuple(from_c(getattr(value, n), ft) for n, ft in cgen._fields(t))
    return value


def flat(value: Any) -> list[float]:
    if isinstance(value, tuple):
        return [x for v in value for x in flat(v)]
    return [value]


def same(a: Any, b: Any) -> bool:
    """Bit for bit (NaN equal to NaN; the sign of a zero counts)."""
    fa, fb = flat(a), flat(b)
    return len(fa) == len(fb) and all(
        (math.isnan(x) and math.isnan(y)) if isinstance(x, float) and math.isnan(x)
        else (x == y and math.copysign(1.0, x) == math.copysign(1.0, y)) for x, y in
        zip(fa, fb, strict=True))


@pytest.fixture(scope="module")
def lib(tmp_path_factory: pytest.TempPathFactory) -> ctypes.CDLL:
    return compile_library(cgen.kernel_source(), tmp_path_factory.mktemp("cgen"))


def _constants() -> list[Any]:
    out = [plant_constants(load_params(s)) for s in SETS]
    # the paper's ideal clamp and the override band, both integrators
    return out + [c._replace(pressure_override_Pa=0.0, integrator=1.0) for c in out]


def random_value(t: Any, rng: np.random.Generator, consts: list[Any]) -> Any:
    """A value of type ``t``: numbers over many decades and both signs, zeros and the
    physical constants (so every branch of the element functions is taken)."""
    if t is float:
        r = rng.random()
        if r < 0.08:
            return 0.0
        if r < 0.16:
            return float(rng.choice([1.0, -1.0, 0.5, math.pi, -math.pi, 2 * math.pi]))
        return float(rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-9, 9))
    if t is bool:
        return bool(rng.random() < 0.5)
    if t is int:
        return int(rng.integers(1, 4))
    if cgen._is_namedtuple(t) and t.__name__ == "PlantConstants":
        return consts[int(rng.integers(len(consts)))]
    return t(*(random_value(ft, rng, consts) for _, ft in cgen._fields(t))) if (
        cgen._is_namedtuple(t)) else tuple(random_value(ft, rng, consts)
                                           for _, ft in cgen._fields(t))


def physical_value(name: str, t: Any, rng: np.random.Generator, consts: list[Any]) -> Any:
    """Values in the range the slewing loop meets (pressures near the limit, small swash)."""
    scales = {"pressure": 4e7, "swash": 0.4, "speed": 300.0, "flow": 3e-3, "torque": 2e4,
              "angle": 5e3, "azimuth": 7.0, "rad": 4.0, "displacement": 2e-5}
    for key, s in scales.items():
        if t is float and key in name.lower():
            return float(rng.uniform(-s, s))
    return random_value(t, rng, consts)


def _scalar_functions() -> list[str]:
    return [n for n, f in cgen.translated_functions().items()
            if np.ndarray not in typing.get_type_hints(f).values()]


@pytest.mark.parametrize("cname", _scalar_functions())
def test_every_translated_function_agrees_with_python_bit_for_bit(lib: ctypes.CDLL,
                                                                   cname: str) -> None:
    py = cgen.translated_functions()[cname]
    hints = typing.get_type_hints(py)
    params = [(n, hints[n]) for n in hints if n != "return"]
    ret = hints["return"]
    fn = getattr(lib, cname)
    fn.argtypes = [ctype(t) for _, t in params]
    fn.restype = ctype(ret)
    rng = np.random.default_rng(abs(hash(cname)) % 2**32)
    consts = _constants()
    for i in range(400):
        args = [random_value(t, rng, consts) if i % 2 else physical_value(n, t, rng, consts)
                for n, t in params]
        with np.errstate(all="ignore"):
            try:
                want = py(*args)
            except (ZeroDivisionError, OverflowError, ValueError):
                continue  # Python raises where C gives inf/NaN (numba's error_model too)
        got = from_c(fn(*(to_c(a, t) for a, (_, t) in zip(args, params, strict=True))), ret)
        assert same(got, want), f"{cname}{tuple(args)}: C {got} != Python {want}"


def _run_both(lib: ctypes.CDLL, set_name: str, healthy: int, load_Nm: float, outer: bool,
              delay: int, n: int = 400) -> None:
    p = load_params(set_name)
    clock = Clock.from_seconds(inner_period_s=0.01, outer_period_s=1.0)
    cfg = step_loop_config(p, clock, healthy, n_ticks=n, optimize=True, load_torque_Nm=load_Nm,
                           command_delay_periods=delay, outer_updates=outer, record=True)
    c = plant_constants(p)
    setpoint = np.where(np.arange(n + 1) < 150, math.radians(120.0), math.radians(-170.0))
    x0 = np.array([0.0, 0.0, 0.0, 0.3 * p.motor.gear_ratio])
    cmd0 = (np.full(4, math.nan) if outer
            else np.array([x0[3] + 0.8 * p.motor.gear_ratio, math.nan, 2e-3, 1e-4]))
    x_py, cmd_py, out_py = x0.copy(), cmd0.copy(), np.zeros((8, n + 1))
    stop_py = step_loop(setpoint, cfg, c, x_py, cmd_py, out_py)
    x_c, cmd_c, out_c = x0.copy(), cmd0.copy(), np.zeros((8, n + 1))

    def arr(a: np.ndarray) -> CArray:
        rows, cols = (a.shape[0], a.shape[1]) if a.ndim == 2 else (a.shape[0], 1)
        return CArray(a.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), rows, cols)

    fn = lib.as_step_loop
    fn.argtypes = [CArray, ctype(type(cfg)), ctype(type(c)), CArray, CArray, CArray]
    fn.restype = ctypes.c_int64
    sp = np.ascontiguousarray(setpoint, dtype=float)
    stop_c = fn(arr(sp), to_c(cfg, type(cfg)), to_c(c, type(c)), arr(x_c), arr(cmd_c),
                arr(out_c))
    assert stop_c == stop_py == n
    assert np.array_equal(out_c, out_py, equal_nan=True)
    assert np.array_equal(x_c, x_py) and np.array_equal(cmd_c, cmd_py, equal_nan=True)
    assert np.ptp(out_py[0]) > 0.02 * p.motor.gear_ratio  # the thruster did turn (> 1 deg)


@pytest.mark.parametrize("set_name", SETS)
@pytest.mark.parametrize(("healthy", "load_Nm"), [(6, 0.0), (2, 0.0), (6, 60.0), (3, -40.0)])
def test_the_step_loop_in_c_is_the_python_step_loop(lib: ctypes.CDLL, set_name: str,
                                                    healthy: int, load_Nm: float) -> None:
    _run_both(lib, set_name, healthy, load_Nm, outer=True, delay=0)


@pytest.mark.parametrize("set_name", SETS)
@pytest.mark.parametrize(("outer", "delay"), [(False, 0), (True, 1)])
def test_the_step_loop_in_c_with_the_outer_loop_outside_or_delayed(
        lib: ctypes.CDLL, set_name: str, outer: bool, delay: int) -> None:
    _run_both(lib, set_name, 4, 25.0, outer=outer, delay=delay)


def test_the_kernel_is_generated_from_the_source_as_it_is_now(tmp_path: Path) -> None:
    """A function the translator has never seen (defined here) is translated and runs: the C is
    made from the Python at build time, not kept beside it."""
    def clipped_gain(x: float, k: float, limit: float) -> float:
        y = k * x
        return saturate(y, limit) if limit > 0.0 else y

    lib = compile_library(cgen.kernel_source((clipped_gain,)), tmp_path)
    fn = lib.as_clipped_gain
    fn.argtypes = [ctypes.c_double] * 3
    fn.restype = ctypes.c_double
    assert fn(2.0, 3.0, 5.0) == 5.0 and fn(2.0, 3.0, 0.0) == 6.0 and fn(-2.0, 3.0, 5.0) == -5.0


def _try_block(x: float) -> float:
    try:
        return 1.0 / x
    except ZeroDivisionError:
        return 0.0


def _a_list(x: float) -> float:
    values = [x, 2.0 * x]
    return values[0]


def _unknown_call(x: float) -> float:
    return float(np.sin(x))


@pytest.mark.parametrize(("fn", "what"), [(_try_block, "Try"), (_a_list, "List"),
                                          (_unknown_call, "the call of")])
def test_a_construct_the_translator_does_not_know_fails_the_build(fn: Any, what: str) -> None:
    with pytest.raises(cgen.TranslationError, match=what) as err:
        cgen.kernel_source((fn,))
    assert fn.__name__ in str(err.value) and "line" in str(err.value)


def test_python_semantics_kept_where_c_differs(tmp_path: Path) -> None:
    """Floor division and modulo of negative ints, % of floats, min/max with NaN."""

    def int_ops(a: int, b: int) -> int:
        return a // b * 1000 + a % b

    def float_ops(x: float, y: float) -> float:
        return x % y + max(x, y) * 0.0

    def nan_min(x: float, y: float) -> float:
        return min(x, y)

    lib = compile_library(cgen.kernel_source((int_ops, float_ops, nan_min)), tmp_path)
    lib.as_int_ops.argtypes = [ctypes.c_int64] * 2
    lib.as_int_ops.restype = ctypes.c_int64
    for a in (-7, 7, 0, -1):
        for b in (3, -3):
            assert lib.as_int_ops(a, b) == int_ops(a, b)
    lib.as_float_ops.argtypes = [ctypes.c_double] * 2
    lib.as_float_ops.restype = ctypes.c_double
    for x in (-7.5, 7.5, 0.0, -0.0):
        for y in (2.0, -2.0):
            assert same(lib.as_float_ops(x, y), float_ops(x, y))
    lib.as_nan_min.argtypes = [ctypes.c_double] * 2
    lib.as_nan_min.restype = ctypes.c_double
    for x, y in ((math.nan, 1.0), (1.0, math.nan), (-0.0, 0.0), (0.0, -0.0)):
        assert same(lib.as_nan_min(x, y), nan_min(x, y))


def _hypot(x: float, y: float) -> float:
    return math.hypot(x, y)


def test_hypot_is_cpythons_not_cs(tmp_path: Path) -> None:
    """CPython's math.hypot is its own algorithm (a scaled, error-compensated sum of squares),
    not C's hypot, whose last bit differs now and then (it did in a DP run's bearing load); the
    translation carries CPython's (cgen's as_hypot). Random pairs over 20 decades, zeros,
    subnormals and infinities."""
    lib = compile_library(cgen.kernel_source((_hypot,), {}), tmp_path)
    fn = lib.as__hypot
    fn.argtypes = [ctypes.c_double] * 2
    fn.restype = ctypes.c_double
    rng = np.random.default_rng(7)
    pairs = rng.standard_normal((50_000, 2)) * 10.0 ** rng.uniform(-10, 10, (50_000, 1))
    special = [(0.0, 0.0), (-0.0, 3.0), (5e-324, 1e-320), (math.inf, math.nan), (-3.0, 4.0),
               (1e308, 1e308)]
    for x, y in [*map(tuple, pairs), *special]:
        assert same(fn(x, y), math.hypot(x, y)), (x, y)


def _loop_variable_after(n: int) -> int:
    i = -1
    s = 0
    for i in range(n):
        s += i
    return i + 1000 * s


def _loop_variable_reassigned(n: int) -> int:
    s = 0
    for i in range(n):
        s += i
        i = i + 2  # Python ignores this for the next pass; so must the C
    return s


def _bump(a: np.ndarray) -> float:
    a[0] = a[0] + 1.0
    return float(a[0])


def _chained_with_a_call(a: np.ndarray) -> float:
    return 1.0 if 0.0 < _bump(a) < 100.0 else 0.0


def test_a_for_loop_keeps_pythons_loop_variable(tmp_path: Path) -> None:
    """After the loop the name holds the last value (its old one for an empty range), and an
    assignment to it in the body does not change the iteration (found by review: a plain C for
    over the name got both wrong)."""
    lib = compile_library(cgen.kernel_source((_loop_variable_after, _loop_variable_reassigned),
                                             {}), tmp_path)
    for name, py in (("as__loop_variable_after", _loop_variable_after),
                     ("as__loop_variable_reassigned", _loop_variable_reassigned)):
        fn = getattr(lib, name)
        fn.argtypes = [ctypes.c_int64]
        fn.restype = ctypes.c_int64
        for n in (0, 1, 3, 15):
            assert fn(n) == py(n), (name, n)


def test_a_call_evaluated_twice_by_c_is_refused() -> None:
    with pytest.raises(cgen.TranslationError, match="middle of a chained comparison"):
        cgen.kernel_source((_chained_with_a_call,),
                           {(_chained_with_a_call, "a"): 1})


def test_the_kernel_stays_exact_when_built_with_contraction_on(tmp_path: Path) -> None:
    """A tool that compiles the FMU's sources with its own flags: ``-ffp-contract=fast
    -march=native`` (GCC would fuse a*b + c on an FMA machine) changes nothing, because the
    generated header turns contraction off itself (its pragma); and ``-ffast-math`` is refused
    outright (its #error)."""
    lib = compile_library(cgen.kernel_source(), tmp_path, "contracted",
                          ("-ffp-contract=fast", "-march=native"))
    _run_both(lib, "fs3510-realistic", 6, 60.0, outer=True, delay=0)
    _run_both(lib, "fs3510-paper", 3, -40.0, outer=True, delay=0)
    with pytest.raises(subprocess.CalledProcessError) as err:
        compile_library(cgen.kernel_source(), tmp_path, "fast", ("-ffast-math",))
    assert b"without -ffast-math" in err.value.stderr
