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


_prefer_512_bit_vectors()

import hashlib  # noqa: E402
from pathlib import Path  # noqa: E402

import numba  # noqa: E402
from numba.extending import register_jitable  # noqa: E402


def jitable(fn: F) -> F:
    """Register ``fn`` for use inside ``numba.njit`` code; Python calls stay plain Python."""
    return register_jitable(fn)


def jitable_inline(fn: F) -> F:
    """:func:`jitable`, and inlined into its callers already in numba's IR.

    For the functions a tick loop calls whose bodies LLVM's inliner finds too large
    (plant.derivatives, plant.rk4_substep, plant.flows, motors.friction_torque with its tanh): a
    call left in a loop body keeps LLVM from vectorizing the loop across thrusters. IR inlining
    costs compile time (seconds per kernel, once: the kernels are cached), so it is kept to
    those.
    """
    return register_jitable(inline="always")(fn)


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


def cached_kernel(fn: F, **options: Any) -> F:
    """``numba.njit(cache=True, **options)(fn)``, its cache keyed by the package's source as
    well (:func:`invalidate_if_sources_changed`): editing any function it compiles in rebuilds
    it on the next call."""
    dispatcher = numba.njit(cache=True, **options)(fn)
    invalidate_if_sources_changed(dispatcher, package_source_digest())
    _KERNELS.append(dispatcher)
    return dispatcher  # type: ignore[no-any-return]


_KERNELS: list[Any] = []


def is_cached(dispatcher: Any) -> bool:
    """Whether ``dispatcher`` has compiled code already: in memory, or in its on-disk cache
    index (numba's ``IndexDataCacheFile``; an index flushed by
    :func:`invalidate_if_sources_changed` is empty). Unknown cache layouts count as cached, so
    a numba release that changes them costs a missing notice, never a false one."""
    if dispatcher.signatures:
        return True
    cache = getattr(dispatcher, "_cache", None)
    try:
        return bool(cache._cache_file._load_index())  # type: ignore[union-attr]
    except Exception:  # private numba API: a layout it does not have counts as cached
        return True


def kernel_names() -> list[str]:
    """Names of the kernels imported so far (:func:`cached_kernel`)."""
    return [d.py_func.__qualname__ for d in _KERNELS]


def uncached_kernels() -> list[str]:
    """Names of the kernels imported so far (:func:`cached_kernel`) that their first call will
    compile: what the CLI's compile notice counts."""
    return [d.py_func.__qualname__ for d in _KERNELS if not is_cached(d)]
