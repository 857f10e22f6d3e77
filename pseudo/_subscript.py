"""Array subscripts for the compiled kernels."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def at(index):
    """An array subscript known to be >= 0.

    Numba adds the array length to a negative signed subscript (Python's
    ``a[-1]``), a few instructions per access; an unsigned subscript has no
    such code.  For the subscripts of the inner loops that are not ``range``
    counters (LLVM drops the code for those itself): indices read from arrays,
    counters advanced by a condition.  Scalar only, so inlining it costs nothing.
    """
    return np.uint64(index)
