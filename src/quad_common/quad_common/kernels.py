"""Kernels: the cores' numerics written once, as functions that run on one vehicle and, compiled, on many.

A kernel is a module-level function over floats, ints, bools, tuples of those, NamedTuples of
those (a core's public coefficients, e.g. :class:`quad_dynamics.plant.PlantCoefficients`) and
float64 numpy arrays; it returns a value or a tuple and keeps no state. The nodes and the direct
loop call it as the plain Python function it is (no compilation, no numba needed at run time);
the batched loop (:mod:`quadsim.sim.batch`) calls the same function from numba-compiled loops
over vehicles. numba compiles IEEE double arithmetic without fast-math (no reassociation, no
fused multiply-add) and calls the C library for ``math.sin``, ``cos``, ``atan2``, ``asin``,
``sqrt`` as CPython does, so the compiled form gives the same floats; ``test_kernels`` checks
every kernel against its Python form, float for float, on the arguments real flights give it.

What a kernel may use, so that numba can compile it:

- floats, ints, bools, tuples and NamedTuples of them, float64 arrays; no None (a switch is a
  bool in the coefficients), no objects, no dataclasses, no dicts, no strings;
- plain loops and ``if``; no generators, comprehensions, ``zip`` or ``*args``;
- ``math`` functions (``math.remainder``, which numba lacks, is given to it here), and
  :func:`hypot` from here in place of ``math.hypot`` (numba's is the C library's, which rounds
  differently from CPython's); other kernels, called directly;
- each variable keeps one type on every path (``x = 0`` then ``x = 0.5`` is an int and a float).
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import math
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, Generic, TypeVar

import numpy as np

__all__ = ["HAVE_NUMBA", "KERNELS", "hypot", "jit", "kernel", "remainder", "vehicles"]

F = TypeVar("F", bound=Callable[..., Any])

HAVE_NUMBA = importlib.util.find_spec("numba") is not None
"""numba is installed (it is pinned in requirements.txt; the cores run without it)."""

KERNELS: list[Callable[..., Any]] = []
"""Every kernel defined so far, in definition order."""
_pending: list[Callable[..., Any]] = []
"""Kernels defined before numba was loaded, registered with it when it is."""
_numba: Any = None
_sources: set[str] = {__file__}
"""The source files of every kernel (and jit function) so far: the compiled loops' cache key."""
_register: Callable[[Callable[..., Any]], Any] | None = None


def kernel(fn: F) -> F:
    """Mark ``fn`` a kernel: returned unchanged (a plain Python function), and registered with
    numba, once the batched loop loads it, so that compiled code calling ``fn`` compiles it too.
    numba is not imported here (it takes 0.3-0.5 s: the nodes do not pay it)."""
    _sources.add(inspect.getfile(fn))
    KERNELS.append(fn)
    if _register is not None:
        _register(fn)
    else:
        _pending.append(fn)
    return fn


remainder = math.remainder
"""IEEE 754 remainder of x by y: ``math.remainder`` itself, which kernels call by that name (numba
lacks it; compiled code gets :func:`_remainder_port`, CPython's algorithm: the remainder is exact,
so every correct implementation agrees)."""


def hypot(x: float, y: float) -> float:
    """``math.hypot(x, y)``, the same float in compiled code: CPython computes it with its own
    algorithm, not the C library's ``hypot`` that numba would call (they differ in the last bit
    about once in 2,000 GPS fixes), so compiled code runs :func:`_hypot_port`, CPython's."""
    return math.hypot(x, y)


_DBL_MIN = 2.2250738585072014e-308


def _hypot_port(x: float, y: float) -> float:
    """CPython 3.11's ``math.hypot`` of two coordinates (``vector_norm`` in Modules/mathmodule.c:
    lossless scaling, Dekker's exact products, the differential correction), operation for
    operation, for compiled code; ``test_kernels`` checks it against ``math.hypot``."""
    a, b = math.fabs(x), math.fabs(y)
    if math.isnan(a) or math.isnan(b):
        return math.inf if math.isinf(a) or math.isinf(b) else math.nan
    mx = a if a >= b else b
    if math.isinf(mx):
        return mx
    if mx == 0.0:
        return mx
    f = 1.0
    e = math.frexp(mx)[1]
    if e < -1023:  # subnormal: scaled to normal first, as CPython does
        a, b, mx, f = a / _DBL_MIN, b / _DBL_MIN, mx / _DBL_MIN, _DBL_MIN
        e = math.frexp(mx)[1]
    scale = math.ldexp(1.0, -e)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for v in (a, b):
        v *= scale
        ph, pl = _dl_mul(v, v)
        sh = csum + ph
        sl = ph - (sh - csum)
        csum = sh
        frac1 += pl
        frac2 += sl
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    ph, pl = _dl_mul(-h, h)
    sh = csum + ph
    sl = ph - (sh - csum)
    csum = sh
    frac1 += pl
    frac2 += sl
    v = csum - 1.0 + (frac1 + frac2)
    h += v / (2.0 * h)
    return f * (h / scale)


def _dl_mul(x: float, y: float) -> tuple[float, float]:
    """Dekker's mul12: x y as an exact sum hi + lo."""
    p = x * y
    t = x * 134217729.0
    xh = t - (t - x)
    xl = x - xh
    t = y * 134217729.0
    yh = t - (t - y)
    yl = y - yh
    return p, (((xh * yh - p) + xh * yl) + xl * yh) + xl * yl


def _remainder_port(x: float, y: float) -> float:
    """CPython's ``math.remainder`` (``m_remainder`` in Modules/mathmodule.c), operation for
    operation, for compiled code (numba has no ``math.fmod``; its ``np.fmod`` is C's): fmod is
    exact, and so is every step after it."""
    absx = math.fabs(x)
    absy = math.fabs(y)
    m = np.fmod(absx, absy)
    c = absy - m
    if m < c:
        r = m
    elif m > c:
        r = -c
    else:  # half-way: the quotient rounds to even
        r = m - 2.0 * np.fmod(0.5 * (absx - m), absy)
    return math.copysign(1.0, x) * r


def _load() -> Any:
    """numba, imported and given the kernels defined so far."""
    global _numba, _register
    if _numba is not None:
        return _numba
    if not HAVE_NUMBA:  # pragma: no cover
        raise RuntimeError("numba is not installed: the batched loop needs it (pip install numba)")
    import numba
    from numba.extending import overload, register_jitable

    @overload(math.remainder, jit_options={"nopython": True})
    def _remainder_jit(x, y):  # type: ignore[no-untyped-def]  # numba compares the signatures as written
        def impl(x, y):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
            return _remainder_port(x, y)

        return impl

    @overload(hypot, jit_options={"nopython": True})
    def _hypot_jit(x, y):  # type: ignore[no-untyped-def]
        def impl(x, y):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
            return _hypot_port(x, y)

        return impl

    register_jitable(_dl_mul)
    register_jitable(_hypot_port)
    register_jitable(_remainder_port)
    for fn in _pending:
        register_jitable(fn)
    _pending.clear()
    _register = register_jitable
    _numba = numba
    return numba


def _cache_dir() -> str | None:
    """Where compiled loops are kept: a directory named by the hash of every kernel's module
    source (and numba's and Python's versions), so that a change to any kernel compiles afresh;
    None (no cache) when a kernel has no source file."""
    h = hashlib.sha256(f"{sys.version} numba {_numba.__version__}".encode())
    for path in sorted(_sources):
        if not os.path.isfile(path):
            return None
        h.update(path.encode())
        h.update(Path(path).read_bytes())
    root = os.environ.get("QUADSIM_KERNEL_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
        "quadsim",
        "kernels",
    )
    return os.path.join(root, h.hexdigest()[:20])


class _Compiled(Generic[F]):
    """A function compiled by numba on its first call."""

    def __init__(self, fn: F) -> None:
        self.py_func = fn
        self._compiled: Any = None
        self.__doc__ = fn.__doc__
        self.__name__ = fn.__name__

    def __call__(self, *args: Any) -> Any:
        c = self._compiled
        if c is None:
            numba = _load()
            _sources.add(inspect.getfile(self.py_func))
            where = _cache_dir()
            if where is not None:
                numba.config.CACHE_DIR = where
            c = self._compiled = numba.njit(self.py_func, cache=where is not None)
        return c(*args)


def jit(fn: F) -> F:
    """``fn`` compiled by numba (nopython, no fast-math) on its first call, for the batched loop's
    loops over vehicles. A jit function calls kernels, not other jit functions.

    Compiled once (about 13 s for the whole batched loop) and kept on disk under a directory named
    by the hash of every kernel module's source (:func:`_cache_dir`; ``QUADSIM_KERNEL_CACHE``
    moves it): numba's own cache key sees only the file of the compiled function, not a change
    to a kernel it calls in another module, and a stale copy would be exactly the second
    implementation the kernels exist to remove."""
    return _Compiled(fn)  # type: ignore[return-value]


def vehicles(values: Any) -> Any:
    """The per-vehicle values (coefficients NamedTuples of one type) as a list a jit function can
    index: a numba typed list."""
    from numba.typed import List

    _load()
    return List(values)
