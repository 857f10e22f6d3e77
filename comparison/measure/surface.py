"""Which grains lie on the top surface, and whether an avalanche reached it.

A disc is *exposed* when part of its upper outline can be seen from straight above:
at some horizontal position ``x`` its top ``y_i + sqrt(r_i^2 - (x - x_i)^2)`` is the
highest of all discs over ``x`` (the first disc in index order where two tie
exactly).  The positions are sampled, ``samples_per_cell`` per
cell, at the sample centres ``(k + 1/2) / samples_per_cell`` (the column centres of
:func:`comparison.measure.packing.top_surface` for one sample per cell); a disc that
shows less than one sample spacing of its outline can be missed, which the default of
8 samples per cell makes a sliver of about a tenth of a radius.

A lattice site is exposed when it is the highest occupied site of its column.

An avalanche *reaches the surface* when at least one grain that was exposed before it
moved during it.  The paper's Fig. 1 shows an avalanche that does; in a pile much
taller than wide most avalanches die inside the bed.

Examples
--------
Three discs in a row on the floor and two on top, one in each pocket: the middle
floor disc is hidden under the two upper ones.

>>> import numpy as np
>>> from engine_api import Geometry
>>> r = 0.75
>>> lift = r + np.sqrt((2 * r) ** 2 - r**2)
>>> x = np.array([1.0, 2.5, 4.0, 1.75, 3.25])
>>> y = np.array([r, r, r, lift, lift])
>>> exposed_grains(Geometry(x=x, y=y, radius=r, width=8.0, boundary="walls")).tolist()
[True, False, True, True, True]
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from comparison.measure._outline import upper_outline
from engine_api import Geometry, InputError, Snapshot

__all__ = ["DEFAULT_SAMPLES_PER_CELL", "exposed_grains", "reaches_surface"]

#: Horizontal samples per cell at which the upper outline is looked at.
DEFAULT_SAMPLES_PER_CELL = 8


def exposed_grains(geometry: Geometry | Snapshot, *,
                   samples_per_cell: int = DEFAULT_SAMPLES_PER_CELL) -> np.ndarray:
    """Mask of the grains seen from straight above (module docstring).

    Parameters
    ----------
    geometry : Geometry or Snapshot
    samples_per_cell : int
        Horizontal samples per cell (discs only).

    Returns
    -------
    ndarray of bool, shape (N,)
    """
    if not isinstance(geometry, Geometry | Snapshot):
        raise InputError(f"expected a Snapshot or a Geometry, got {type(geometry).__name__}")
    if isinstance(samples_per_cell, bool) or not isinstance(samples_per_cell, int) \
            or samples_per_cell < 1:
        raise InputError(f"samples_per_cell must be a positive integer, got {samples_per_cell!r}")
    x = np.asarray(geometry.x, dtype=np.float64)
    y = np.asarray(geometry.y, dtype=np.float64)
    exposed = np.zeros(x.shape[0], dtype=bool)
    if x.shape[0] == 0:
        return exposed
    if geometry.lattice:
        _exposed_sites(np.round(x).astype(np.int64), y, int(round(geometry.width)), exposed)
        return exposed
    samples = int(math.ceil(float(geometry.width) * samples_per_cell))
    envelope = np.empty(samples)
    owner = np.empty(samples, dtype=np.int64)
    upper_outline(np.ascontiguousarray(x), np.ascontiguousarray(y),
                  np.ascontiguousarray(geometry.grain_radii(), dtype=np.float64),
                  geometry.periodic, samples_per_cell, envelope, owner)
    exposed[owner[owner >= 0]] = True
    return exposed


@njit(cache=True)
def _exposed_sites(columns, y, width, exposed):
    """Mark the highest site of every column (a compiled loop: per event at N = 10^4 a
    sort would cost more than a lattice avalanche)."""
    top = np.full(width, -1, dtype=np.int64)
    for site in range(columns.shape[0]):
        column = columns[site]
        if top[column] < 0 or y[site] > y[top[column]]:
            top[column] = site
    for column in range(width):
        if top[column] >= 0:
            exposed[top[column]] = True


def reaches_surface(exposed_before: np.ndarray, moved: np.ndarray) -> bool:
    """Whether an avalanche that moved the grains ``moved`` reached the surface.

    ``exposed_before`` is :func:`exposed_grains` of the pile before the avalanche.
    """
    moved = np.asarray(moved, dtype=np.int64)
    return bool(moved.size) and bool(np.any(exposed_before[moved]))
