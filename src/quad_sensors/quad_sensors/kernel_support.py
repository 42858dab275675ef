"""What the sensor kernels call beyond :mod:`quad_common.kernels`: rotations and ``hypot``.

- The rotations of :mod:`quad_common.frames` are plain float functions (kernel-ready as
  written); they are registered as kernels here so that compiled sensor kernels can call them.
  Registering a function twice is harmless, so this stays correct when :mod:`quad_common.frames`
  marks them ``@kernel`` itself.
- :func:`hypot` is ``math.hypot``. CPython computes it with its own correctly rounded
  algorithm, not the C library's ``hypot`` that numba calls (they differ in the last bit about
  once in 2,000 GPS fixes), so compiled code calls CPython's function itself, through a ctypes
  callback (about a microsecond; it holds the GIL, which compiled code called from Python has).

Both belong in :mod:`quad_common` (frames and kernels); they are here only until they move there.
"""

from __future__ import annotations

import ctypes
import math

from quad_common.frames import mat_t_vec, mat_vec, matrix_from_quat, quat_rotate, quat_rotate_inverse
from quad_common.kernels import HAVE_NUMBA, kernel

__all__ = ["hypot", "matrix_from_quat", "quat_rotate", "quat_rotate_inverse"]

for _fn in (matrix_from_quat, mat_vec, mat_t_vec, quat_rotate, quat_rotate_inverse):
    kernel(_fn)


def hypot(x: float, y: float) -> float:
    """``math.hypot(x, y)``, the same float in compiled code."""
    return math.hypot(x, y)


if HAVE_NUMBA:
    from numba.extending import overload

    _c_hypot = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_double, ctypes.c_double)(math.hypot)

    @overload(hypot, jit_options={"nopython": True})
    def _hypot_jit(x, y):  # type: ignore[no-untyped-def]  # numba compares the signatures as written
        def impl(x, y):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
            return _c_hypot(x, y)

        return impl
