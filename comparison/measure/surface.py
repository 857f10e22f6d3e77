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
    radii = np.asarray(geometry.grain_radii(), dtype=np.float64)
    _exposed_discs(x, y, radii, float(geometry.width), geometry.periodic, samples_per_cell,
                   exposed)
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


@njit(cache=True)
def _exposed_discs(x, y, radii, width, periodic, samples_per_cell, exposed):
    """Mark in ``exposed`` the discs highest over at least one sample (a compiled loop:
    it runs after every event, and at N = 10^4 the array version cost a fifth of an
    avalanche).  A disc whose ``y + r`` does not exceed the outline found so far at a
    sample cannot be highest there (rounded, ``sqrt(r^2 - dx^2) <= sqrt(r^2) = r``), so
    its square root is skipped: the same discs marked (in steady piles at N = 3000 and
    10^4, 17 % of the covered samples still take one)."""
    spacing = 1.0 / samples_per_cell
    samples = int(math.ceil(width * samples_per_cell))
    envelope = np.full(samples, -np.inf)
    owner = np.full(samples, -1, dtype=np.int64)
    for grain in range(x.shape[0]):
        radius = radii[grain]
        # A disc covers the samples within its radius r of its centre: at most
        # 2r / spacing + 1 of them.
        span = int(math.ceil(2.0 * radius / spacing)) + 1
        base = int(math.floor((x[grain] - radius) / spacing))
        for shift in range(span + 1):
            sample = base + shift
            dx = (sample + 0.5) * spacing - x[grain]
            if abs(dx) >= radius:
                continue
            if periodic:
                # The wrap of a sample at most one width out of range, without
                # the integer division of a modulo (most of the loop's time).
                if sample < 0:
                    sample += samples
                elif sample >= samples:
                    sample -= samples
            elif sample < 0 or sample >= samples:
                continue
            if y[grain] + radius <= envelope[sample]:
                continue
            top = y[grain] + math.sqrt(radius * radius - dx * dx)
            if top > envelope[sample]:
                envelope[sample] = top
                owner[sample] = grain
    for sample in range(samples):
        if owner[sample] >= 0:
            exposed[owner[sample]] = True


def reaches_surface(exposed_before: np.ndarray, moved: np.ndarray) -> bool:
    """Whether an avalanche that moved the grains ``moved`` reached the surface.

    ``exposed_before`` is :func:`exposed_grains` of the pile before the avalanche.
    """
    moved = np.asarray(moved, dtype=np.int64)
    return bool(moved.size) and bool(np.any(exposed_before[moved]))
