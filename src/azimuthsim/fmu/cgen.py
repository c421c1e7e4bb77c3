"""C99 generated from the package's own ``@jitable`` functions: the native FMUs' physics.

The native FMUs (docs/fmu.md, "Native binaries") hold no hand-written equation. Their kernel,
``azimuthsim_kernel.h``, is translated at build time from the very Python source the readable
path runs and numba compiles: :func:`kernel_source` starts at the roots of :data:`ROOTS`
(``slewing.kernels.step_loop``, the outer loop's ``outer_command``, ``plant.flows``...) and
translates every function they call, transitively (the element functions of swash_plate, pump,
pressure, motors, gear, pd_controller, azimuth_optimizer, plant and slewing_system). Changing an
equation in Python changes the FMU the next time it is built; there is nothing to keep in step.

What is translated is the subset those functions are written in, and anything else is refused
with :class:`TranslationError` (so a new construct fails the build and ``tests/test_cgen.py``,
never the FMU at run time):

* scalar arithmetic on float, int and bool, with Python's semantics kept where C's differ:
  ``/`` of two ints is a double division, ``//`` and ``%`` of ints floor, ``%`` of floats takes
  the divisor's sign, ``min``/``max`` return the first argument unless another is strictly
  smaller/larger (CPython's rule, NaN included), ``abs``, ``**`` of floats (``pow``), ``int()``
  and ``float()``; ``math.isnan``, ``isfinite``, ``copysign``, ``sqrt``, ``tanh`` (and
  ``mathfn.tanh``, which *is* ``math.tanh`` in Python), ``cos``, ``sin``, ``tan``, ``asin``,
  ``acos``, ``atan``, ``atan2``, ``exp``, ``log`` call libm, as CPython does; ``math.hypot`` is
  CPython's own algorithm (``as_hypot``: C's ``hypot`` differs in the last bit now and then);
* ``NamedTuple`` records become C structs of the same fields (their annotations give the
  types), built with compound literals; a function that returns ``tuple[float, ...]`` returns
  a struct ``as_tuple_...`` with fields ``f0 ..``; tuple unpacking (into names or array
  elements), constant indices, and variable indices of a tuple of one type (as numba);
* ``np.ndarray`` arguments and record fields become ``as_array`` (data, rows, cols) of a number
  of dimensions the translation is given (:data:`Dims`, from example arguments:
  :func:`dims_of`; numba too specialises on them) or that a call site fixes: ``a[i]`` of a 2-D
  array is a row (a view), ``a[i]``/``a[i, j]`` an element, ``a.shape[0]``; ``np.empty`` and
  ``np.zeros`` of one or two dimensions live on the stack when small, else are ``malloc``'d,
  and are freed on every return; an int64 array's elements are doubles in C (exact), and are
  passed to an int parameter with a cast;
* ``if``/``elif``/``else``, ``for ... in range(...)``, ``while``, ``break``, ``continue``,
  conditional expressions, ``and``/``or``/``not``, comparisons (chains too), chained and
  augmented assignments (to array elements too), calls of functions that return nothing;
  module-level float/int/bool constants are written as exact (hexadecimal) literals;
* a parameter whose default is ``None`` (``step_loop``'s ``advance``: the DOP853 reference's
  integrator, Python only) is left out of the C function and its ``is None`` tests are
  constant-folded, as numba prunes them.

Beyond the FMUs' kernel the translator takes the DP plant's segment (``dp.kernels.dp_segment``:
vessel, environment forces, steering loads, every thruster's propeller and slewing loop, the
row record), bit for bit against its Python (tests/test_cgen_dp.py): the groundwork of a native
plant FMU.

Where C and Python cannot agree the translation says so in the docs rather than in code: where
Python raises (a float division or ``%`` by zero, ``**`` overflowing or of a negative base to a
fractional power, ``int()`` of NaN) the C gives inf or NaN, as numba's ``error_model="numpy"``
does (the step loops' divergence checks stop a run on them); an int ``//`` or ``%`` by zero gives
0; ints are int64 and are compared with and divided into doubles after conversion, exact up to
2^53 (the kernels' ints are tick counts and sizes, far below).

Floating point: every operation is written in the Python expression's order, fully
parenthesised, and the build compiles with ``-ffp-contract=off`` and without any fast-math
flag, so each operation is the one IEEE-754 double operation CPython performs: the native
step loop agrees with the readable one bit for bit wherever libm's tanh is the same library
(the test of the Linux binary asserts that; the compiled numba path, which contracts a*b + c and
vectorizes tanh, differs in the last bits, docs/performance.md).

The headers and binaries of an FMU are written by :mod:`azimuthsim.fmu.native_build`
(``write_native_sources(kind, params, out_dir)``: both generated headers, the glue and the FMI
headers; ``build_native_fmu``: the .fmu).
"""

from __future__ import annotations

import ast
import inspect
import math
import textwrap
import types
import typing
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from azimuthsim import mathfn
from azimuthsim.slewing import gear, kernels, motors, pd_controller, plant, slewing_system

ROOTS: tuple[Callable[..., Any], ...] = (
    kernels.step_loop,
    slewing_system.outer_command,
    plant.flows,
    pd_controller.speed_limited_swash,
    gear.azimuth_from_motor_angle,
    gear.motor_angle_from_azimuth,
    motors.theoretical_torque,
    plant.is_finite,
)
"""What the FMUs' glue calls: the thruster's step loop, the controller's outer loop, the
outputs' pump delivery, the swash limit of eq. (11), eq. (15) and (14), eq. (6)'s p D_M and
the divergence check. Everything they call is translated with them."""

PREFIX = "as_"

ROOT_DIMS: dict[tuple[Any, str], int] = {
    (kernels.step_loop, "setpoint_rad"): 1, (kernels.step_loop, "x"): 1,
    (kernels.step_loop, "command"): 1, (kernels.step_loop, "out"): 2,
}
"""The dimensions of the roots' arrays (the thruster FMU's step loop)."""

STACK_DOUBLES = 64
"""An ``np.empty`` array of at most this many doubles lives on the C stack (no allocation)."""


class TranslationError(Exception):
    """A construct of the Python source that the translator does not know (a build error)."""


# ----------------------------------------------------------------------------- types

CType = Any  # float | int | bool | a NamedTuple class | a tuple alias | ArrayType


@dataclass(frozen=True)
class ArrayType:
    """A float64 array of ``ndim`` dimensions (1 or 2): ``as_array`` in C. numpy's type does
    not say how many dimensions an array has; numba takes it from the arguments it compiles
    for, and so does the translator (:data:`Dims`): ``a[i]`` of a 2-D array is a row (a view),
    of a 1-D one a number."""

    ndim: int


Dims = dict[tuple[Any, str], int]
"""The number of dimensions of each ``np.ndarray`` a translation meets that no call site fixes:
keyed by (root function, parameter name) and (NamedTuple class, field name)."""

_FIELD_DIMS: Dims = {}  # the dims of the translation under way (NamedTuple fields)


def dims_of(record: Any) -> Dims:
    """The :data:`Dims` of every array field of a NamedTuple instance (and of the records it
    holds), for :func:`kernel_source`."""
    out: Dims = {}
    for name in record._fields:
        value = getattr(record, name)
        if isinstance(value, np.ndarray):
            out[(type(record), name)] = value.ndim
        elif _is_namedtuple(type(value)):
            out.update(dims_of(value))
    return out


def _array_hint(t: Any, owner: Any, name: str, dims: Dims) -> Any:
    if t is not np.ndarray:
        return t
    if (owner, name) not in dims:
        label = getattr(owner, "__qualname__", owner)
        raise TranslationError(f"{label}.{name} is an np.ndarray of unknown dimensions: give "
                               "them in dims (cgen.dims_of of an example, or (owner, name): n)")
    return ArrayType(dims[(owner, name)])


def _is_namedtuple(t: Any) -> bool:
    return isinstance(t, type) and issubclass(t, tuple) and hasattr(t, "_fields")


def _tuple_elems(t: Any) -> tuple[Any, ...] | None:
    if typing.get_origin(t) is tuple:
        args = typing.get_args(t)
        if Ellipsis in args:
            raise TranslationError(f"variable-length tuple type {t} is not translated")
        return args
    return None


def _fields(t: Any) -> tuple[tuple[str, Any], ...]:
    """(name, type) of the fields of a NamedTuple class or a tuple type."""
    if _is_namedtuple(t):
        hints = typing.get_type_hints(t)
        return tuple((n, _array_hint(hints[n], t, n, _FIELD_DIMS)) for n in t._fields)
    elems = _tuple_elems(t)
    if elems is not None:
        return tuple((f"f{i}", e) for i, e in enumerate(elems))
    raise TranslationError(f"{t} has no fields")


def _c_type(t: Any) -> str:
    if t is float:
        return "double"
    if t is bool:
        return "bool"
    if t is int:
        return "int64_t"
    if isinstance(t, ArrayType):
        return "as_array"
    if _is_namedtuple(t):
        return PREFIX + str(t.__name__)
    elems = _tuple_elems(t)
    if elems is not None:
        return f"{PREFIX}tuple_{''.join(_code(e) for e in elems)}"
    raise TranslationError(f"type {t!r} has no C translation")


def _code(t: Any) -> str:
    if t is float:
        return "d"
    if t is int:
        return "i"
    if t is bool:
        return "b"
    raise TranslationError(f"tuple element type {t!r} is not translated")


def _is_record(t: Any) -> bool:
    return _is_namedtuple(t) or _tuple_elems(t) is not None


def _numeric(t: Any) -> bool:
    return t in (float, int, bool)


def _arith(a: Any, b: Any) -> Any:
    if not (_numeric(a) and _numeric(b)):
        raise TranslationError(f"arithmetic on {a} and {b}")
    return float if float in (a, b) else int


def literal(value: float | int | bool) -> str:
    """An exact C literal of a Python number (a double as its hexadecimal form)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return f"INT64_C({value})"
    if math.isnan(value):
        return "NAN"
    if math.isinf(value):
        return "INFINITY" if value > 0 else "(-INFINITY)"
    return f"({value.hex()})"


# ----------------------------------------------------------------------------- the translator

_MATH_CALLS = {"isnan": ("isnan", bool), "isfinite": ("isfinite", bool),
               "copysign": ("copysign", float), "sqrt": ("sqrt", float),
               "tanh": ("tanh", float), "fabs": ("fabs", float), "cos": ("cos", float),
               "sin": ("sin", float), "tan": ("tan", float), "atan": ("atan", float),
               "atan2": ("atan2", float), "hypot": ("as_hypot", float), "exp": ("exp", float),
               "log": ("log", float), "asin": ("asin", float), "acos": ("acos", float)}

_BINOPS: dict[type, str] = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*"}
_CMPOPS: dict[type, str] = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=",
                            ast.Eq: "==", ast.NotEq: "!="}
_C_KEYWORDS = frozenset((
    "auto", "break", "case", "char", "const", "continue", "default", "do", "double", "else",
    "enum", "extern", "float", "for", "goto", "if", "inline", "int", "long", "register",
    "restrict", "return", "short", "signed", "sizeof", "static", "struct", "switch", "typedef",
    "union", "unsigned", "void", "volatile", "while", "bool", "true", "false"))


@dataclass
class _Function:
    py: Callable[..., Any]
    cname: str
    params: list[tuple[str, Any]]  # translated (name, type)
    pruned: frozenset[str]  # parameters with a None default, left out
    returns: Any
    tree: ast.FunctionDef


class Translator:
    """Translates :data:`ROOTS` and what they call (module docstring)."""

    def __init__(self, roots: tuple[Callable[..., Any], ...] = ROOTS,
                 dims: Dims | None = None) -> None:
        self.dims: Dims = dict(ROOT_DIMS if dims is None else dims)
        _FIELD_DIMS.clear()
        _FIELD_DIMS.update((k, v) for k, v in self.dims.items() if isinstance(k[0], type))
        self.functions: dict[Callable[..., Any], _Function] = {}
        self.order: list[_Function] = []  # callees before callers
        self.records: list[Any] = []  # struct types, dependencies first
        self.bodies: dict[Callable[..., Any], str] = {}
        self._names: dict[str, Callable[..., Any]] = {}
        self.indexed: set[Any] = set()  # homogeneous tuples indexed with a variable
        for r in roots:
            self._function(r)

    # -- registry
    def _record(self, t: Any) -> None:
        if not _is_record(t) or t in self.records:
            return
        for _, ft in _fields(t):
            self._record(ft)
        self.records.append(t)

    def _function(self, fn: Callable[..., Any],
                  arg_types: dict[str, Any] | None = None) -> _Function:
        """The translation of ``fn``; its array parameters take their dimensions from
        ``arg_types`` (a call site) or :attr:`dims` (a root). One translation per function:
        a second call with arrays of other dimensions is refused."""
        fn = inspect.unwrap(fn)
        if fn in self.functions:
            f = self.functions[fn]
            for name, t in f.params:
                given = (arg_types or {}).get(name)
                if isinstance(t, ArrayType) and given is not None and given != t:
                    raise TranslationError(f"{fn.__qualname__} called with {name} of "
                                           f"{given.ndim} dimensions, translated for {t.ndim}")
            return f
        cname = PREFIX + fn.__name__
        if cname in self._names and self._names[cname] is not fn:
            raise TranslationError(f"two functions translate to {cname}")
        self._names[cname] = fn
        source = textwrap.dedent(inspect.getsource(fn))
        tree = ast.parse(source).body[0]
        if not isinstance(tree, ast.FunctionDef):
            raise TranslationError(f"{fn.__qualname__} is not a plain function")
        hints = typing.get_type_hints(fn)
        sig = inspect.signature(fn)
        params, pruned = [], set()
        for name, prm in sig.parameters.items():
            if prm.default is None:
                pruned.add(name)
                continue
            if name not in hints:
                raise TranslationError(f"{fn.__qualname__}: parameter {name} has no annotation")
            t = hints[name]
            if t is np.ndarray and arg_types and isinstance(arg_types.get(name), ArrayType):
                t = arg_types[name]
            t = _array_hint(t, fn, name, self.dims)
            params.append((name, t))
            self._record(t)
        ret = hints.get("return")
        if ret is type(None):
            ret = None
        self._record(ret)
        f = _Function(fn, cname, params, frozenset(pruned), ret, tree)
        self.functions[fn] = f
        body = _Body(self, f).emit()
        self.bodies[fn] = body
        self.order.append(f)
        return f

    # -- output
    def struct_definitions(self) -> str:
        out = []
        for t in self.records:
            members = " ".join(f"{_c_type(ft)} {n};" for n, ft in _fields(t))
            out.append(f"typedef struct {{ {members} }} {_c_type(t)};")
        for t in self.records:  # y[j] with a variable j: the field by its number
            if t in self.indexed:
                flds = _fields(t)
                cases = " ".join(f"case {i}: return t.{n};" for i, (n, _) in enumerate(flds))
                out.append(f"static inline {_c_type(flds[0][1])} {_c_type(t)}_at("
                           f"{_c_type(t)} t, int64_t i) {{ switch (i) {{ {cases} default: "
                           f"return t.{flds[-1][0]}; }} }}")
        return "\n".join(out)

    def signature(self, f: _Function) -> str:
        ret = "void" if f.returns is None else _c_type(f.returns)
        args = ", ".join(f"{_c_type(t)} {_cname(n)}" for n, t in f.params) or "void"
        return f"{ret} {f.cname}({args})"

    def source(self) -> str:
        parts = [_HEADER, self.struct_definitions(), ""]
        for f in self.order:
            parts.append(f"/* {f.py.__module__}.{f.py.__qualname__} */")
            parts.append(f"AS_API {self.signature(f)};")
        parts.append("")
        for f in self.order:
            parts.append(f"/* {f.py.__module__}.{f.py.__qualname__} */")
            parts.append(f"AS_API {self.signature(f)}\n{self.bodies[f.py]}\n")
        parts.append("#endif /* AZIMUTHSIM_KERNEL_H */\n")
        return "\n".join(parts)


def _zero(t: Any) -> str:
    """The initial value of a hoisted declaration (every local is set before it is read)."""
    if t is float:
        return "0.0"
    if t is int:
        return "0"
    if t is bool:
        return "false"
    return "{0}"


def _cname(name: str) -> str:
    return name + "_" if name in _C_KEYWORDS else name


_HEADER = """\
/* azimuthsim_kernel.h: GENERATED by azimuthsim.fmu.cgen from the package's Python source.
   Do not edit: change the Python function and rebuild the FMU (docs/architecture.md).
   Each operation is CPython's, in its order: compile without fast-math and without
   contracting a*b + c into one rounding (-ffp-contract=off), or the results differ from the
   Python path in the last bits. */
#ifndef AZIMUTHSIM_KERNEL_H
#define AZIMUTHSIM_KERNEL_H
#if defined(__FAST_MATH__)
#error "azimuthsim_kernel.h: compile without -ffast-math (IEEE operations as CPython's)"
#endif
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#elif defined(__GNUC__)
#pragma GCC optimize("fp-contract=off")
#endif
#include <float.h>
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdlib.h>

#ifndef AS_API
#define AS_API static inline
#endif

typedef struct { double *data; int64_t rows; int64_t cols; } as_array;

/* np.empty / np.zeros: the caller's stack buffer when it holds rows * cols, else malloc */
static inline as_array as_array_empty(int64_t rows, int64_t cols, double *stack,
                                      int64_t stack_size, int zero) {
    as_array a;
    int64_t i, n = rows * cols > 0 ? rows * cols : 1;
    a.data = n <= stack_size ? stack : (double *)malloc((size_t)n * sizeof(double));
    a.rows = rows;
    a.cols = cols;
    if (zero && a.data != NULL)
        for (i = 0; i < n; ++i) a.data[i] = 0.0;
    return a;
}
/* a[i] of a 2-D array: row i, a view of the same data */
static inline as_array as_row(as_array a, int64_t i) {
    as_array r;
    r.data = a.data + i * a.cols;
    r.rows = a.cols;
    r.cols = 1;
    return r;
}
static inline void as_array_free(as_array a, double *stack) {
    if (a.data != stack) free(a.data);
}
/* Python's // and % on ints (floor), % on floats (the divisor's sign), min/max of two */
static inline int64_t as_floordiv_i(int64_t a, int64_t b) {
    int64_t q;
    if (b == 0) return 0; /* Python raises ZeroDivisionError; no translated code divides by 0 */
    q = a / b;
    return (a % b != 0 && ((a < 0) != (b < 0))) ? q - 1 : q;
}
static inline int64_t as_mod_i(int64_t a, int64_t b) {
    int64_t r;
    if (b == 0) return 0; /* as as_floordiv_i */
    r = a % b;
    return (r != 0 && ((r < 0) != (b < 0))) ? r + b : r;
}
static inline double as_mod_d(double a, double b) {
    double r = fmod(a, b);
    if (r != 0.0) { if ((r < 0.0) != (b < 0.0)) r += b; } else r = copysign(0.0, b);
    return r;
}
/* math.hypot(x, y) as CPython 3.11 computes it (Modules/mathmodule.c, vector_norm): not C's
   hypot, whose last bit can differ. The coordinates are scaled by a power of two so that the
   largest lies in [0.5, 1), squared exactly (Dekker's split product), summed with the
   rounding errors kept apart, and the square root gets one Newton correction. */
typedef struct { double hi; double lo; } as_dl;
static inline as_dl as_dl_split(double x) {
    double t = x * 134217729.0; /* 2^27 + 1 */
    as_dl r;
    r.hi = t - (t - x);
    r.lo = x - r.hi;
    return r;
}
static inline as_dl as_dl_mul(double x, double y) {
    as_dl xx = as_dl_split(x), yy = as_dl_split(y), r;
    r.hi = x * y;
    r.lo = (xx.hi * yy.hi - r.hi) + xx.hi * yy.lo + xx.lo * yy.hi + xx.lo * yy.lo;
    return r;
}
static inline as_dl as_dl_fast_sum(double a, double b) {
    as_dl r;
    r.hi = a + b;
    r.lo = (a - r.hi) + b;
    return r;
}
static double as_vector_norm2(double x0, double x1, double max) {
    double vec[2], x, h, scale, csum = 1.0, frac1 = 0.0, frac2 = 0.0;
    as_dl pr, sm;
    int max_e, i;
    if (isinf(max)) return max;
    if (max == 0.0) return max;
    frexp(max, &max_e);
    if (max_e < -1023) /* subnormal: to normals first */
        return DBL_MIN * as_vector_norm2(x0 / DBL_MIN, x1 / DBL_MIN, max / DBL_MIN);
    scale = ldexp(1.0, -max_e);
    vec[0] = x0;
    vec[1] = x1;
    for (i = 0; i < 2; ++i) {
        x = vec[i] * scale;
        pr = as_dl_mul(x, x);
        sm = as_dl_fast_sum(csum, pr.hi);
        csum = sm.hi;
        frac1 += pr.lo;
        frac2 += sm.lo;
    }
    h = sqrt(csum - 1.0 + (frac1 + frac2));
    pr = as_dl_mul(-h, h);
    sm = as_dl_fast_sum(csum, pr.hi);
    csum = sm.hi;
    frac1 += pr.lo;
    frac2 += sm.lo;
    x = csum - 1.0 + (frac1 + frac2);
    h += x / (2.0 * h);
    return h / scale;
}
static inline double as_hypot(double x, double y) {
    double ax = fabs(x), ay = fabs(y), max = ax > ay ? ax : ay;
    if (isinf(ax) || isinf(ay)) return INFINITY;
    if (isnan(ax) || isnan(ay)) return NAN;
    return as_vector_norm2(ax, ay, max);
}
static inline double as_min_d(double a, double b) { return b < a ? b : a; }
static inline double as_max_d(double a, double b) { return b > a ? b : a; }
static inline int64_t as_min_i(int64_t a, int64_t b) { return b < a ? b : a; }
static inline int64_t as_max_i(int64_t a, int64_t b) { return b > a ? b : a; }
"""


class _Body:
    """One function's body: local types (hoisted declarations), statements, expressions."""

    def __init__(self, tr: Translator, f: _Function) -> None:
        self.tr, self.f = tr, f
        self.globals = f.py.__globals__
        self.locals: dict[str, Any] = dict(f.params)
        self.declared: dict[str, Any] = {}
        self.arrays: list[str] = []  # np.empty arrays to free on return
        self.buffers: list[str] = []  # their stack buffers
        self.tmp = 0

    def fail(self, node: ast.AST, what: str) -> TranslationError:
        return TranslationError(f"{self.f.py.__module__}.{self.f.py.__qualname__}, line "
                                f"{getattr(node, 'lineno', '?')}: {what} is not translated")

    def fresh(self, stem: str) -> str:
        self.tmp += 1
        return f"_{stem}{self.tmp}"

    # -- statements
    def emit(self) -> str:
        stmts = [s for s in self.f.tree.body
                 if not (isinstance(s, ast.Expr) and isinstance(s.value, ast.Constant))]
        body = list(self.block(stmts, 1))
        if self.f.returns is None and self.arrays:  # the end of a function returning nothing
            body += [f"    as_array_free({a}, {a}_stack);" for a in self.arrays]
        decls = [f"    {_c_type(t)} {_cname(n)} = {_zero(t)};" for n, t in self.declared.items()]
        decls += [f"    double {b}[{STACK_DOUBLES}];" for b in self.buffers]
        return "{\n" + "\n".join(decls + body) + "\n}"

    def block(self, stmts: list[ast.stmt], depth: int) -> Iterator[str]:
        for s in stmts:
            yield from self.statement(s, depth)

    def declare(self, name: str, t: Any, node: ast.AST) -> None:
        known = self.locals.get(name)
        if known is None:
            self.locals[name] = t
            self.declared[name] = t
            self._register(t)
        elif known is not t and not (_numeric(known) and _numeric(t) and known is float):
            raise self.fail(node, f"{name} assigned a {t} after a {known}")

    def _register(self, t: Any) -> None:
        self.tr._record(t)

    def statement(self, s: ast.stmt, d: int) -> Iterator[str]:
        ind = "    " * d
        simple = {ast.Break: "break;", ast.Continue: "continue;", ast.Pass: ";"}
        if type(s) in simple:
            yield ind + simple[type(s)]
        elif isinstance(s, ast.Return):
            yield from self._return(s, ind)
        elif isinstance(s, ast.Assign) and len(s.targets) == 1:
            yield from self._assign(s.targets[0], s.value, ind)
        elif isinstance(s, ast.Assign):  # a = b = value: the value once, then each name
            if not all(isinstance(t, ast.Name) for t in s.targets):
                raise self.fail(s, "a chained assignment to something other than names")
            code, t = self.expr(s.value)
            tmp = self.fresh("c")
            yield f"{ind}{{ {_c_type(t)} {tmp} = {code};"
            for target in s.targets:
                yield self._store(target, tmp, t, ind + "  ")
            yield f"{ind}}}"
        elif isinstance(s, ast.While) and not s.orelse:
            code, t = self.expr(s.test)
            if t is not bool:
                raise self.fail(s, f"a while on a {t}")
            yield f"{ind}while ({code}) {{"
            yield from self.block(s.body, d + 1)
            yield f"{ind}}}"
        elif isinstance(s, ast.Expr) and isinstance(s.value, ast.Call):
            code, _ = self.expr(s.value)
            yield f"{ind}{code};"
        elif isinstance(s, ast.AnnAssign) and s.value is not None:
            yield from self._assign(s.target, s.value, ind)
        elif isinstance(s, ast.AugAssign):
            yield self._augmented(s, ind)
        elif isinstance(s, ast.If):
            yield from self._if(s, d)
        elif isinstance(s, ast.For):
            yield from self._for(s, d)
        elif not (isinstance(s, ast.Expr) and isinstance(s.value, ast.Constant)):
            raise self.fail(s, type(s).__name__)

    def _augmented(self, s: ast.AugAssign, ind: str) -> str:
        op = _BINOPS.get(type(s.op))
        if op is not None and isinstance(s.target, ast.Subscript):  # a[i] += x
            if any(isinstance(n, ast.Call) for n in ast.walk(s.target)):
                raise self.fail(s, "a call in the target of an augmented assignment (C would "
                                "evaluate it twice)")
            lhs, lt = self.subscript(s.target)
            code, t = self.expr(s.value)
            if lt is not float or not _numeric(t):
                raise self.fail(s, "an augmented store of a non-number into an array")
            return f"{ind}{lhs} = {lhs} {op} {code if t is float else f'(double)({code})'};"
        if op is None or not isinstance(s.target, ast.Name):
            raise self.fail(s, "this augmented assignment")
        code, t = self.expr(s.value)
        known = self.locals.get(s.target.id)
        if known is None or not _numeric(t):
            raise self.fail(s, f"augmented assignment to {s.target.id}")
        if known is int and t is float:
            raise self.fail(s, f"{s.target.id} turning from int to float")
        return f"{ind}{_cname(s.target.id)} = {_cname(s.target.id)} {op} {code};"

    def _if(self, s: ast.If, d: int) -> Iterator[str]:
        ind = "    " * d
        const = self.constant_test(s.test)
        if const is True:
            yield from self.block(s.body, d)
        elif const is False:
            yield from self.block(s.orelse, d)
        else:
            code, t = self.expr(s.test)
            if t is not bool:
                raise self.fail(s, f"an if on a {t}")
            yield f"{ind}if ({code}) {{"
            yield from self.block(s.body, d + 1)
            if s.orelse:
                yield f"{ind}}} else {{"
                yield from self.block(s.orelse, d + 1)
            yield f"{ind}}}"

    def _return(self, s: ast.Return, ind: str) -> Iterator[str]:
        if s.value is None:
            code = None
        elif isinstance(s.value, ast.Tuple):
            code = self.record_literal(self.f.returns, s.value.elts, s)
        else:
            code, t = self.expr(s.value)
            if self.f.returns is float and t is int:
                code = f"(double)({code})"
            elif t is not self.f.returns and not (self.f.returns is float and t is float):
                raise self.fail(s, f"returning a {t} from a function declared {self.f.returns}")
        if self.arrays:
            if code is None:
                yield from (f"{ind}as_array_free({a}, {a}_stack);" for a in self.arrays)
                yield f"{ind}return;"
                return
            r = self.fresh("ret")
            yield f"{ind}{{ {_c_type(self.f.returns)} {r} = {code};"
            yield from (f"{ind}  as_array_free({a}, {a}_stack);" for a in self.arrays)
            yield f"{ind}  return {r}; }}"
        else:
            yield f"{ind}return{'' if code is None else ' ' + code};"

    def _assign(self, target: ast.expr, value: ast.expr, ind: str) -> Iterator[str]:
        if isinstance(target, ast.Name):
            if isinstance(value, ast.Call) and self.dotted(value.func) in ("np.empty",
                                                                             "np.zeros"):
                yield self._assign_empty(target, value, ind)
                return
            code, t = self.expr(value)
            self.declare(target.id, t, target)
            if self.locals[target.id] is float and t is int:
                code = f"(double)({code})"
            yield f"{ind}{_cname(target.id)} = {code};"
        elif isinstance(target, ast.Subscript):
            lhs, lt = self.subscript(target)
            code, t = self.expr(value)
            if lt is not float or not _numeric(t):
                raise self.fail(target, "storing a non-number into an array")
            yield f"{ind}{lhs} = {code if t is float else f'(double)({code})'};"
        elif isinstance(target, ast.Tuple) and isinstance(value, ast.Tuple):
            yield from self._assign_pairs(target, value, ind)
        elif isinstance(target, ast.Tuple):
            yield from self._unpack(target, value, ind)
        else:
            raise self.fail(target, f"assignment to a {type(target).__name__}")

    def _assign_empty(self, target: ast.Name, value: ast.Call, ind: str) -> str:
        """``name = np.empty(n)``, ``np.empty((rows, cols))`` or ``np.zeros(...)``: a buffer of
        :data:`STACK_DOUBLES` on the stack when it is that small (step_loop's command history
        without a delay: one row), else malloc'd; freed on every return."""
        shape = value.args[0] if len(value.args) == 1 and not value.keywords else None
        if shape is None:
            raise self.fail(value, "np.empty/np.zeros with more than a shape")
        elts = shape.elts if isinstance(shape, ast.Tuple) else [shape]
        if len(elts) not in (1, 2):
            raise self.fail(value, "an array of more than two dimensions")
        sizes = [self.expr(x) for x in elts]
        if any(t is not int for _, t in sizes):
            raise self.fail(value, "an array of a non-int shape")
        if target.id in self.locals:
            raise self.fail(value, f"{target.id} assigned a second array")
        self.declare(target.id, ArrayType(len(elts)), target)
        name = _cname(target.id)
        self.arrays.append(name)
        self.buffers.append(f"{name}_stack")
        r, c = (sizes[0][0], "INT64_C(1)") if len(elts) == 1 else (sizes[0][0], sizes[1][0])
        zero = 1 if self.dotted(value.func) == "np.zeros" else 0
        return (f"{ind}{name} = as_array_empty({r}, {c}, {name}_stack, {STACK_DOUBLES}, "
                f"{zero});")

    def _assign_pairs(self, target: ast.Tuple, value: ast.Tuple, ind: str) -> Iterator[str]:
        """``a, b = x, y``: every value first (into temporaries), then the names."""
        if len(target.elts) != len(value.elts):
            raise self.fail(target, "unpacking of unequal length")
        temps = []
        for v in value.elts:
            code, t = self.expr(v)
            tmp = self.fresh("v")
            temps.append((tmp, t))
            yield f"{ind}{_c_type(t)} {tmp} = {code};"
        for elt, (tmp, t) in zip(target.elts, temps, strict=True):
            yield self._store(elt, tmp, t, ind)

    def _unpack(self, target: ast.Tuple, value: ast.expr, ind: str) -> Iterator[str]:
        """``a, b = record``: the record's fields in order."""
        code, t = self.expr(value)
        flds = _fields(t) if _is_record(t) else None
        if flds is None or len(flds) != len(target.elts):
            raise self.fail(target, f"unpacking a {t}")
        tmp = self.fresh("tup")
        yield f"{ind}{{ {_c_type(t)} {tmp} = {code};"
        for elt, (fname, ft) in zip(target.elts, flds, strict=True):
            yield self._store(elt, f"{tmp}.{fname}", ft, ind + "  ")
        yield f"{ind}}}"

    def _store(self, target: ast.expr, code: str, t: Any, ind: str) -> str:
        """One element of an unpacking: into a name (declared) or an array element; into
        ``_``, nowhere (a value left unused, as in ``lo, hi, _, _ = window``)."""
        if isinstance(target, ast.Name) and target.id == "_":
            return f"{ind}/* _: unused */"
        if isinstance(target, ast.Name):
            self.declare(target.id, t, target)
            if self.locals[target.id] is float and t is int:
                code = f"(double)({code})"
            return f"{ind}{_cname(target.id)} = {code};"
        if isinstance(target, ast.Subscript):
            lhs, lt = self.subscript(target)
            if lt is not float or not _numeric(t):
                raise self.fail(target, "storing a non-number into an array")
            return f"{ind}{lhs} = {code if t is float else f'(double)({code})'};"
        raise self.fail(target, "unpacking into something other than names and elements")

    def _for(self, s: ast.For, d: int) -> Iterator[str]:
        ind = "    " * d
        it = s.iter
        if not (isinstance(it, ast.Call) and isinstance(it.func, ast.Name)
                and it.func.id == "range" and 1 <= len(it.args) <= 2 and not s.orelse):
            raise self.fail(s, "a for loop that is not over range(n) or range(a, b)")
        if not isinstance(s.target, ast.Name):
            raise self.fail(s, "a for loop target that is not a name")
        bounds = [self.expr(a) for a in it.args]
        if any(t is not int for _, t in bounds):
            raise self.fail(s, "range() of a non-int")
        lo, hi = ("INT64_C(0)", bounds[0][0]) if len(bounds) == 1 else (bounds[0][0],
                                                                        bounds[1][0])
        unused = s.target.id == "_"
        if not unused:
            self.declare(s.target.id, int, s.target)
        end, counter = self.fresh("end"), self.fresh("i")
        v = _cname(s.target.id)
        # a hidden counter, the name set from it each pass: as in Python, an assignment to the
        # name in the body does not change the iteration, and after the loop the name holds the
        # last value (its old one when the range is empty)
        yield f"{ind}{{ int64_t {end} = {hi}, {counter};"
        yield f"{ind}for ({counter} = {lo}; {counter} < {end}; {counter}++) {{"
        if not unused:
            yield f"{ind}    {v} = {counter};"
        yield from self.block(s.body, d + 1)
        yield f"{ind}}} }}"

    def constant_test(self, test: ast.expr) -> bool | None:
        """``p is None`` / ``p is not None`` for a parameter left out (module docstring)."""
        if (isinstance(test, ast.Compare) and len(test.ops) == 1
                and isinstance(test.left, ast.Name) and test.left.id in self.f.pruned
                and isinstance(test.comparators[0], ast.Constant)
                and test.comparators[0].value is None):
            if isinstance(test.ops[0], ast.Is):
                return True
            if isinstance(test.ops[0], ast.IsNot):
                return False
        return None

    # -- expressions
    def dotted(self, node: ast.expr) -> str | None:
        if isinstance(node, ast.Name):
            return node.id
        if isinstance(node, ast.Attribute):
            head = self.dotted(node.value)
            return None if head is None else f"{head}.{node.attr}"
        return None

    def resolve(self, node: ast.expr) -> Any:
        """The Python object a global name or module attribute stands for (no local)."""
        if isinstance(node, ast.Name):
            if node.id in self.locals or node.id in self.f.pruned:
                return None
            if node.id in self.globals:
                return self.globals[node.id]
            import builtins

            return getattr(builtins, node.id, None)
        if isinstance(node, ast.Attribute):
            head = self.resolve(node.value)
            if isinstance(head, types.ModuleType):
                return getattr(head, node.attr, None)
        return None

    def expr(self, e: ast.expr) -> tuple[str, Any]:
        handlers: dict[type, Callable[[Any], tuple[str, Any]]] = {
            ast.Constant: self._constant, ast.Name: self._name, ast.Attribute: self._attribute,
            ast.BinOp: self.binop, ast.UnaryOp: self._unary, ast.BoolOp: self._boolop,
            ast.Compare: self._compare, ast.IfExp: self._ifexp, ast.Subscript: self.subscript,
            ast.Call: self.call}
        handler = handlers.get(type(e))
        if handler is None:
            raise self.fail(e, type(e).__name__)
        return handler(e)

    def _constant(self, e: ast.Constant) -> tuple[str, Any]:
        v = e.value
        if isinstance(v, bool | int | float):
            return literal(v), type(v)
        raise self.fail(e, f"the constant {v!r}")

    def _name(self, e: ast.Name) -> tuple[str, Any]:
        if e.id in self.locals:
            return _cname(e.id), self.locals[e.id]
        obj = self.resolve(e)
        if isinstance(obj, bool | int | float) and not isinstance(obj, type):
            return literal(obj), type(obj)
        raise self.fail(e, f"the name {e.id}")

    def _attribute(self, e: ast.Attribute) -> tuple[str, Any]:
        obj = self.resolve(e)
        if isinstance(obj, bool | int | float):
            return literal(obj), type(obj)
        code, t = self.expr(e.value)
        if not _is_namedtuple(t):
            raise self.fail(e, f"attribute {e.attr} of a {t}")
        ft = dict(_fields(t)).get(e.attr)
        if ft is None:
            raise self.fail(e, f"{t.__name__} has no field {e.attr}")
        return f"{code}.{e.attr}", ft

    def _unary(self, e: ast.UnaryOp) -> tuple[str, Any]:
        code, t = self.expr(e.operand)
        if isinstance(e.op, ast.USub) and t in (float, int):
            return f"(-{code})", t
        if isinstance(e.op, ast.UAdd) and t in (float, int):
            return code, t
        if isinstance(e.op, ast.Not) and t is bool:
            return f"(!{code})", bool
        raise self.fail(e, f"unary {type(e.op).__name__} on a {t}")

    def _boolop(self, e: ast.BoolOp) -> tuple[str, Any]:
        parts = [self.expr(v) for v in e.values]
        if any(t is not bool for _, t in parts):
            raise self.fail(e, "and/or of non-bools")
        op = " && " if isinstance(e.op, ast.And) else " || "
        return "(" + op.join(c for c, _ in parts) + ")", bool

    def _compare(self, e: ast.Compare) -> tuple[str, Any]:
        const = self.constant_test(e)
        if const is not None:
            return literal(const), bool
        left, lt = self.expr(e.left)
        terms = []
        if any(isinstance(n, ast.Call) for m in e.comparators[:-1] for n in ast.walk(m)):
            # C would evaluate a middle operand twice (a < f(x) < b), Python once
            raise self.fail(e, "a call in the middle of a chained comparison")
        for op, right in zip(e.ops, e.comparators, strict=True):
            cop = _CMPOPS.get(type(op))
            rc, rt = self.expr(right)
            if cop is None or not (_numeric(lt) and _numeric(rt)):
                raise self.fail(e, f"comparison {type(op).__name__} of {lt} and {rt}")
            terms.append(f"({left} {cop} {rc})")
            left, lt = rc, rt
        return "(" + " && ".join(terms) + ")", bool

    def _ifexp(self, e: ast.IfExp) -> tuple[str, Any]:
        test, tt = self.expr(e.test)
        body, bt = self.expr(e.body)
        other, ot = self.expr(e.orelse)
        if tt is not bool:
            raise self.fail(e, "a conditional on a non-bool")
        if bt is not ot:
            if not (_numeric(bt) and _numeric(ot)):
                raise self.fail(e, f"a conditional of a {bt} and a {ot}")
            bt = float
            body = body if bt is float else f"(double)({body})"
        return f"({test} ? {body} : {other})", bt

    def binop(self, e: ast.BinOp) -> tuple[str, Any]:
        (a, at), (b, bt) = self.expr(e.left), self.expr(e.right)
        t = _arith(at, bt)
        if isinstance(e.op, ast.Div):
            return f"((double)({a}) / (double)({b}))", float
        if isinstance(e.op, ast.FloorDiv):
            if t is not int:
                raise self.fail(e, "// of floats")
            return f"as_floordiv_i({a}, {b})", int
        if isinstance(e.op, ast.Mod):
            return (f"as_mod_i({a}, {b})", int) if t is int else (f"as_mod_d({a}, {b})", float)
        if isinstance(e.op, ast.Pow):  # CPython's float ** float (an int exponent too) is pow()
            if t is int:
                raise self.fail(e, "** of two ints")
            return f"pow((double)({a}), (double)({b}))", float
        op = _BINOPS.get(type(e.op))
        if op is None:
            raise self.fail(e, f"the operator {type(e.op).__name__}")
        if t is float and (at is int or bt is int):
            a = a if at is float else f"(double)({a})"
            b = b if bt is float else f"(double)({b})"
        return f"({a} {op} {b})", t

    def subscript(self, e: ast.Subscript) -> tuple[str, Any]:
        idx = e.slice
        if isinstance(e.value, ast.Attribute) and e.value.attr == "shape":
            code, t = self.expr(e.value.value)  # a.shape[0] / a.shape[1]
            axis = idx.value if isinstance(idx, ast.Constant) else None
            if isinstance(t, ArrayType) and isinstance(axis, int) and 0 <= axis < t.ndim:
                return f"{code}.{('rows', 'cols')[axis]}", int
            raise self.fail(e, "this .shape index")
        code, t = self.expr(e.value)
        if isinstance(t, ArrayType):
            if isinstance(idx, ast.Tuple):
                if len(idx.elts) != 2 or t.ndim != 2:
                    raise self.fail(e, f"{len(idx.elts)} indices of a {t.ndim}-D array")
                (i, it), (j, jt) = self.expr(idx.elts[0]), self.expr(idx.elts[1])
                if it is not int or jt is not int:
                    raise self.fail(e, "a non-int array index")
                return f"{code}.data[({i}) * {code}.cols + ({j})]", float
            i, it = self.expr(idx)
            if it is not int:
                raise self.fail(e, "a non-int array index")
            if t.ndim == 2:  # a row: a view of the same data
                return f"as_row({code}, {i})", ArrayType(1)
            return f"{code}.data[{i}]", float
        if _is_record(t) and isinstance(idx, ast.Constant) and isinstance(idx.value, int):
            flds = _fields(t)
            if not 0 <= idx.value < len(flds):
                raise self.fail(e, f"index {idx.value} of a {t}")
            name, ft = flds[idx.value]
            return f"{code}.{name}", ft
        if _is_record(t) and len({ft for _, ft in _fields(t)}) == 1:
            i, it = self.expr(idx)  # y[j] of a homogeneous tuple, as numba allows
            if it is not int:
                raise self.fail(e, "a non-int tuple index")
            self.tr.indexed.add(t)
            return f"{_c_type(t)}_at({code}, {i})", _fields(t)[0][1]
        raise self.fail(e, f"subscript of a {t}")

    def record_literal(self, t: Any, args: list[ast.expr], node: ast.AST) -> str:
        flds = _fields(t)
        if len(args) != len(flds):
            raise self.fail(node, f"{len(args)} values for {_c_type(t)}")
        vals = [self.coerce(a, ft, f"{_c_type(t)}'s {n}")
                for a, (n, ft) in zip(args, flds, strict=True)]
        self._register(t)
        return f"(({_c_type(t)}){{{', '.join(vals)}}})"

    def coerce(self, node: ast.expr, want: Any, what: str) -> str:
        """``node`` as a value of type ``want`` (a parameter or a field): an int widened to a
        double, a bool to a number, an int64 array's element (a double in C, exact) to an
        int; anything else of another type refused."""
        code, t = self.expr(node)
        if t == want:
            return code
        if want is float and _numeric(t):
            return f"(double)({code})"
        if want is int and t is float and isinstance(node, ast.Subscript) and isinstance(
                self.expr(node.value)[1], ArrayType):
            return f"(int64_t)({code})"
        raise self.fail(node, f"a {t} as {what} ({want})")

    def call(self, e: ast.Call) -> tuple[str, Any]:
        obj = self.resolve(e.func)
        if _is_namedtuple(obj):
            return self._record_call(obj, e)
        if obj in (abs, min, max):
            return self._builtin_call(obj, e)
        if obj in (int, float) and len(e.args) == 1 and not e.keywords:
            c, t = self.expr(e.args[0])
            if obj is float:
                return (c if t is float else f"(double)({c})"), float
            if t is float:  # int() of a float truncates towards zero, as a C cast
                return f"(int64_t)({c})", int
            return c, int
        if obj is mathfn.tanh or (isinstance(obj, types.BuiltinFunctionType)
                                  and getattr(obj, "__module__", None) == "math"):
            return self._math_call(obj, e)
        if isinstance(obj, types.FunctionType) and obj.__module__.startswith("azimuthsim."):
            return self._function_call(obj, e)
        raise self.fail(e, f"the call of {self.dotted(e.func) or 'an expression'}")

    def _record_call(self, cls: Any, e: ast.Call) -> tuple[str, Any]:
        if not e.keywords:
            return self.record_literal(cls, list(e.args), e), cls
        order = list(cls._fields)
        given: dict[str, ast.expr] = dict(zip(order, e.args, strict=False))
        given.update({k.arg: k.value for k in e.keywords if k.arg is not None})
        if set(given) != set(order):
            raise self.fail(e, f"{cls.__name__}(...) without every field")
        return self.record_literal(cls, [given[n] for n in order], e), cls

    def _builtin_call(self, fn: Any, e: ast.Call) -> tuple[str, Any]:
        if e.keywords:
            raise self.fail(e, f"{fn.__name__} with keywords")
        parts = [self.expr(a) for a in e.args]
        if fn is abs:
            if len(parts) != 1 or parts[0][1] not in (float, int):
                raise self.fail(e, "abs of this")
            c, t = parts[0]
            return (f"fabs({c})", float) if t is float else (f"llabs({c})", int)
        if len(parts) != 2:
            raise self.fail(e, f"{fn.__name__} of {len(parts)} arguments")
        t = _arith(parts[0][1], parts[1][1])
        args = [c if ct is t else f"(double)({c})" for c, ct in parts]
        return f"as_{fn.__name__}_{'d' if t is float else 'i'}({args[0]}, {args[1]})", t

    def _math_call(self, fn: Any, e: ast.Call) -> tuple[str, Any]:
        fname = "tanh" if fn is mathfn.tanh else fn.__name__
        if fname not in _MATH_CALLS or e.keywords:
            raise self.fail(e, f"math.{fname}")
        cfn, rt = _MATH_CALLS[fname]
        args = []
        for a in e.args:
            c, t = self.expr(a)
            args.append(c if t is float else f"(double)({c})")
        return f"{cfn}({', '.join(args)})", rt

    def _function_call(self, fn: Callable[..., Any], e: ast.Call) -> tuple[str, Any]:
        sig = inspect.signature(inspect.unwrap(fn))
        bound = sig.bind(*e.args, **{k.arg: k.value for k in e.keywords if k.arg})
        arg_types = {name: self.expr(node)[1] for name, node in bound.arguments.items()
                     if not (isinstance(node, ast.Constant) and node.value is None)}
        g = self.tr._function(fn, arg_types)
        args = []
        for pname, ptype in g.params:
            node = bound.arguments.get(pname)
            if node is None:
                default = sig.parameters[pname].default
                if default is inspect.Parameter.empty:
                    raise self.fail(e, f"{pname} missing")
                args.append(literal(default))
                continue
            args.append(self.coerce(node, ptype, f"{g.py.__qualname__}'s {pname}"))
        for pname in g.pruned:
            node = bound.arguments.get(pname)
            if node is not None and not (isinstance(node, ast.Constant) and node.value is None):
                raise self.fail(e, f"passing {pname} (a Python-only argument)")
        return f"{g.cname}({', '.join(args)})", g.returns


def kernel_source(roots: tuple[Callable[..., Any], ...] = ROOTS,
                  dims: Dims | None = None) -> str:
    """``azimuthsim_kernel.h``: the structs and functions of ``roots`` and all they call
    (``dims``: the dimensions of their arrays, :data:`ROOT_DIMS` by default)."""
    return Translator(roots, dims).source()


def translated_functions(roots: tuple[Callable[..., Any], ...] = ROOTS,
                         dims: Dims | None = None) -> dict[str, Callable[..., Any]]:
    """C name -> the Python function it is translated from (for the equivalence tests)."""
    return {f.cname: f.py for f in Translator(roots, dims).order}


def translated_parameters(roots: tuple[Callable[..., Any], ...] = ROOTS,
                          dims: Dims | None = None) -> dict[str, list[tuple[str, Any]]]:
    """C name -> its translated (parameter, type) list (ArrayType for arrays)."""
    return {f.cname: f.params for f in Translator(roots, dims).order}
