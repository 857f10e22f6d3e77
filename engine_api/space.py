"""Boundary geometry shared by every engine and measurement: the bin's side boundary.

The bin is ``0 <= x < L`` above the floor ``y = 0``, periodic in x (the paper's
choice) or closed by walls at ``x = 0`` and ``x = L``.  A separation along x is
measured by the minimum image when the bin is periodic:

    dx' = dx - L * round(dx / L),   so that  -L/2 <= dx' <= L/2.

Example
-------
>>> import numpy as np
>>> from engine_api.space import minimum_image
>>> minimum_image(np.array([0.5, 9.5, -9.5]), 10.0, periodic=True)
array([ 0.5, -0.5,  0.5])
>>> minimum_image(np.array([9.5]), 10.0, periodic=False)
array([9.5])
"""

from __future__ import annotations

import numpy as np

__all__ = ["minimum_image"]


def minimum_image(dx: np.ndarray, width: float, periodic: bool) -> np.ndarray:
    """Separations ``dx`` (any shape) folded into ``[-L/2, L/2]`` if the bin is periodic."""
    if not periodic:
        return dx
    return dx - width * np.round(dx / width)
