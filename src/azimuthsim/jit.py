"""``@jitable``: one source of truth for the physics, readable from Python, callable from numba.

:func:`jitable` is ``numba.extending.register_jitable``. The decorated function is returned
unchanged, so Python callers (the readable path, the scipy reference, the tests) run the plain
Python function; numba-compiled kernels (slewing.kernels, dp.kernels) that call it compile the
very same source. There is no second copy of an equation anywhere.

Vector width: on CPUs with AVX-512, LLVM's tuning for them ("+prefer-256-bit") keeps vectorized
loops at 256 bits to spare the clock drop of 512-bit arithmetic. For the batch kernel of
``benchmarks/batch_kernel.py`` 512 bits are faster nonetheless (docs/performance.md: 61 against
36 million thruster-substeps/s on an AVX-512 Xeon). That preference is the user's to change, not
this package's: only with ``AZIMUTHSIM_PREFER_512_BIT=1`` in the environment (and neither
NUMBA_CPU_NAME nor NUMBA_CPU_FEATURES chosen) does importing azimuthsim switch it off, before
numba builds its target machine. Nothing else about numba's configuration is touched.

numba is imported only when something needs it, so a process that only runs the Python path
(an FMU instance, ``--help``) does not pay for it (numba, llvmlite and the parts of scipy numba
loads: about 0.25 s here, docs/fmu.md). :func:`jitable` registers a function with numba at once
if numba is imported already, otherwise right after numba's import, whoever imports it (a
one-shot import hook); :func:`cached_kernel` compiles on the first call, which imports numba.
So a compiled kernel, or any ``numba.njit`` function of a test or a user, sees every jitable
function of the modules imported so far, exactly as when numba was imported up front.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])


def _prefer_512_bit_vectors() -> None:
    if (os.environ.get("AZIMUTHSIM_PREFER_512_BIT") != "1" or "NUMBA_CPU_NAME" in os.environ
            or "NUMBA_CPU_FEATURES" in os.environ):
        return
    import llvmlite.binding as llvm
    from numba.core import config

    if getattr(config, "CPU_NAME", None) is not None or getattr(
            config, "CPU_FEATURES", None) is not None:
        return
    features = llvm.get_host_cpu_features().flatten()
    # prefer-256-bit is a tuning flag of the CPU model (skylake-avx512 and later), not one of
    # the host's feature bits: switching it off is appending it with a minus
    if "+avx512f" in features and "prefer-256-bit" not in features:
        features += ",-prefer-256-bit"
        os.environ["NUMBA_CPU_FEATURES"] = features  # numba may re-read its config from here
        config.CPU_FEATURES = features  # type: ignore[attr-defined]


_prefer_512_bit_vectors()  # imports numba only when AZIMUTHSIM_PREFER_512_BIT=1 asks for it

import hashlib  # noqa: E402
import importlib.abc  # noqa: E402
import importlib.util  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402
from types import ModuleType  # noqa: E402

_PENDING: list[Callable[[], None]] = []
"""Registrations with numba waiting for numba's import (:func:`when_numba_loads`)."""


def _numba_loaded() -> bool:
    module = sys.modules.get("numba")
    spec = getattr(module, "__spec__", None)
    # a module in sys.modules is only complete once its code has run: importlib marks a
    # module that is still executing with spec._initializing
    return module is not None and not getattr(spec, "_initializing", False)


def _run_pending() -> None:
    while _PENDING:
        _PENDING.pop(0)()


class _AfterNumbaImport(importlib.abc.MetaPathFinder):
    """One-shot import hook: runs the pending registrations once ``import numba`` is done."""

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> Any:
        if fullname != "numba":
            return None
        sys.meta_path.remove(self)  # one shot; the other finders locate numba
        spec = importlib.util.find_spec(fullname)
        loader = None if spec is None else spec.loader
        if loader is None or not hasattr(loader, "exec_module"):
            return spec
        run = loader.exec_module

        def exec_module(module: ModuleType) -> None:
            run(module)
            _run_pending()

        loader.exec_module = exec_module  # type: ignore[method-assign]
        return spec


def when_numba_loads(register: Callable[[], None]) -> None:
    """Call ``register`` now if numba is imported, else right after numba's import."""
    if _numba_loaded():
        _run_pending()
        register()
        return
    _PENDING.append(register)
    if not any(isinstance(f, _AfterNumbaImport) for f in sys.meta_path):
        sys.meta_path.insert(0, _AfterNumbaImport())


def _register_jitable(fn: Callable[..., Any], **options: Any) -> None:
    from numba.extending import register_jitable

    if options:
        register_jitable(**options)(fn)
    else:  # numba's decorator without arguments takes the function itself
        register_jitable(fn)


def jitable(fn: F) -> F:
    """Register ``fn`` for use inside ``numba.njit`` code; Python calls stay plain Python."""
    when_numba_loads(lambda: _register_jitable(fn))
    return fn


def jitable_inline(fn: F) -> F:
    """:func:`jitable`, and inlined into its callers already in numba's IR.

    For the functions a tick loop calls whose bodies LLVM's inliner finds too large
    (plant.derivatives, plant.rk4_substep, plant.flows, motors.friction_torque with its tanh): a
    call left in a loop body keeps LLVM from vectorizing the loop across thrusters. IR inlining
    costs compile time (seconds per kernel, once: the kernels are cached), so it is kept to
    those.
    """
    when_numba_loads(lambda: _register_jitable(fn, inline="always"))
    return fn


_PACKAGE_DIR = Path(__file__).resolve().parent


def source_digest(package_dir: Path = _PACKAGE_DIR) -> str:
    """sha256 of every ``.py`` file of the package (relative path and bytes, in path order):
    what a compiled kernel may have compiled in through ``@jitable`` calls."""
    h = hashlib.sha256()
    for path in sorted(package_dir.rglob("*.py")):
        if "__pycache__" in path.parts:
            continue
        h.update(path.relative_to(package_dir).as_posix().encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


_DIGEST: str | None = None


def package_source_digest() -> str:
    """:func:`source_digest` of the installed package, computed once per process."""
    global _DIGEST
    if _DIGEST is None:
        _DIGEST = source_digest()
    return _DIGEST


def invalidate_if_sources_changed(dispatcher: Any, digest: str) -> bool:
    """Empty ``dispatcher``'s on-disk cache index unless it was written for ``digest``.

    numba keys a cached kernel by its own function's bytecode and its file's timestamp only:
    after an edit of an element function in another module (pump.py, vessel.py, ...) it would
    load machine code with the old physics. A stamp file next to the index records the source
    digest the cache belongs to; on a mismatch the index is flushed, so the next call compiles
    afresh and caches again. Returns True when it flushed. A cache directory that cannot be
    written leaves numba's own behaviour (it then does not cache either).
    """
    cache = getattr(dispatcher, "_cache", None)
    if cache is None or not hasattr(cache, "flush"):
        return False
    try:
        stamp = Path(cache.cache_path) / f"{dispatcher.py_func.__qualname__}.azimuthsim-source"
        if stamp.is_file() and stamp.read_text("ascii") == digest:
            return False
        cache.flush()
        stamp.parent.mkdir(parents=True, exist_ok=True)
        stamp.write_text(digest, "ascii")
    except OSError:
        return False
    return True


class _LazyKernel:
    """numba's dispatcher of one function, made on the first call or attribute access."""

    def __init__(self, fn: Callable[..., Any], options: dict[str, Any]) -> None:
        self._fn = fn
        self._options = options
        self._dispatcher: Any = None
        self.__wrapped__ = fn
        self.__doc__ = fn.__doc__
        self.__name__ = fn.__name__
        self.__qualname__ = fn.__qualname__
        self.__module__ = fn.__module__

    def dispatcher(self) -> Any:
        if self._dispatcher is None:
            import numba  # the registrations of when_numba_loads run here if still pending

            _run_pending()
            d = numba.njit(cache=True, **self._options)(self._fn)
            invalidate_if_sources_changed(d, package_source_digest())
            self._dispatcher = d
        return self._dispatcher

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self.dispatcher()(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:  # py_func, signatures, stats, _cache, ...
        if name.startswith("__") or name in ("_fn", "_options", "_dispatcher"):
            raise AttributeError(name)
        return getattr(self.dispatcher(), name)


def cached_kernel(fn: F, **options: Any) -> F:
    """``numba.njit(cache=True, **options)(fn)``, its cache keyed by the package's source as
    well (:func:`invalidate_if_sources_changed`): editing any function it compiles in rebuilds
    it on the next call. The dispatcher is made on the first call (which imports numba), so
    importing a module that defines kernels costs nothing until one runs."""
    kernel = _LazyKernel(fn, options)
    _KERNELS.append(kernel)
    return kernel  # type: ignore[return-value]


_KERNELS: list[_LazyKernel] = []


def is_cached(kernel: _LazyKernel) -> bool:
    """Whether ``kernel`` has compiled code already: in memory, or in its on-disk cache index
    (numba's ``IndexDataCacheFile``; an index flushed by :func:`invalidate_if_sources_changed`
    is empty). Asking makes the dispatcher (imports numba): asked only before compiled work.
    Unknown cache layouts count as cached, so a numba release that changes them costs a
    missing notice, never a false one."""
    dispatcher = kernel.dispatcher()
    if dispatcher.signatures:
        return True
    cache = getattr(dispatcher, "_cache", None)
    try:
        return bool(cache._cache_file._load_index())  # type: ignore[union-attr]
    except Exception:  # private numba API: a layout it does not have counts as cached
        return True


def kernel_names() -> list[str]:
    """Names of the kernels imported so far (:func:`cached_kernel`)."""
    return [k.__qualname__ for k in _KERNELS]


def uncached_kernels() -> list[str]:
    """Names of the kernels imported so far (:func:`cached_kernel`) that their first call will
    compile: what the CLI's compile notice counts."""
    return [k.__qualname__ for k in _KERNELS if not is_cached(k)]
