"""Kernels: the cores' numerics written once, as functions that run on one vehicle and, compiled, on many.

A kernel is a module-level function over floats, ints, bools, tuples of those, NamedTuples of
those (a core's public coefficients, e.g. :class:`quad_dynamics.plant.PlantCoefficients`) and
float64 numpy arrays; it returns a value or a tuple and keeps no state. The nodes and the direct
loop call it as the plain Python function it is (no compilation, no numba needed at run time);
the batched loop (:mod:`quadsim.sim.batch`) calls the same function from numba-compiled loops
over vehicles. numba compiles IEEE double arithmetic without fast-math (no reassociation, no
fused multiply-add) and calls the C library for ``math.sin``, ``cos``, ``atan2``, ``asin``,
``sqrt`` as CPython does, so the compiled form gives the same floats; ``test_kernels`` checks
every kernel against its Python form, float for float, on random arguments.

What a kernel may use, so that numba can compile it:

- floats, ints, bools, tuples and NamedTuples of them, float64 arrays; no None (a switch is a
  bool in the coefficients), no objects, no dataclasses, no dicts, no strings;
- plain loops and ``if``; no generators, comprehensions, ``zip`` or ``*args``;
- ``math`` functions, and :func:`remainder` from here in place of ``math.remainder`` (which numba
  lacks); other kernels, called directly;
- each variable keeps one type on every path (``x = 0`` then ``x = 0.5`` is an int and a float).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import importlib.util
import math
from collections.abc import Callable
from typing import Any, Generic, TypeVar

__all__ = ["HAVE_NUMBA", "jit", "kernel", "remainder"]

F = TypeVar("F", bound=Callable[..., Any])

HAVE_NUMBA = importlib.util.find_spec("numba") is not None
"""numba is installed (it is pinned in requirements.txt; the cores run without it)."""

_pending: list[Callable[..., Any]] = []
"""Kernels defined before numba was loaded, registered with it when it is."""
_numba: Any = None
_register: Callable[[Callable[..., Any]], Any] | None = None


def kernel(fn: F) -> F:
    """Mark ``fn`` a kernel: returned unchanged (a plain Python function), and registered with
    numba, once the batched loop loads it, so that compiled code calling ``fn`` compiles it too.
    numba is not imported here (it takes 0.3-0.5 s: the nodes do not pay it)."""
    if _register is not None:
        _register(fn)
    else:
        _pending.append(fn)
    return fn


def remainder(x: float, y: float) -> float:
    """IEEE 754 remainder of x by y (``math.remainder``; exact, so every implementation agrees)."""
    return math.remainder(x, y)


def _load() -> Any:
    """numba, imported and given the kernels defined so far."""
    global _numba, _register
    if _numba is not None:
        return _numba
    if not HAVE_NUMBA:  # pragma: no cover
        raise RuntimeError("numba is not installed: the batched loop needs it (pip install numba)")
    import numba
    from numba.extending import overload, register_jitable

    libm = ctypes.CDLL(ctypes.util.find_library("m"))
    c_remainder = libm.remainder
    c_remainder.restype = ctypes.c_double
    c_remainder.argtypes = (ctypes.c_double, ctypes.c_double)

    @overload(remainder, jit_options={"nopython": True})
    def _remainder_jit(x, y):  # type: ignore[no-untyped-def]  # numba compares the signatures as written
        def impl(x, y):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
            return c_remainder(x, y)

        return impl

    for fn in _pending:
        register_jitable(fn)
    _pending.clear()
    _register = register_jitable
    _numba = numba
    return numba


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
            c = self._compiled = _load().njit(self.py_func)
        return c(*args)


def jit(fn: F) -> F:
    """``fn`` compiled by numba (nopython, no fast-math) on its first call, for the batched loop's
    loops over vehicles. A jit function calls kernels, not other jit functions.

    Compiled once per process (a few seconds for the whole loop), not cached on disk: numba's
    cache does not see a change in a kernel of another module, and a stale copy is exactly the
    second implementation the kernels exist to remove."""
    return _Compiled(fn)  # type: ignore[return-value]
