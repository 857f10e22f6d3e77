"""Density of sites for the lattice automata (Manna and Khakhar 1998, "average density of sites").

The paper reports the lattice density (initial 0.907 +- 0.005, steady
0.590 +- 0.005 in model A and 0.618 +- 0.005 in model B) without saying which
sites it divides by.  Two definitions are offered, and results should be given
for both:

``"below-surface"``
    Occupied sites over all sites at or below the top surface.  The surface
    height of column ``i`` is ``h_i = 1 + (highest occupied row of column i)``
    (``0`` for an empty column), and the density is ``N / sum_i h_i``.  The
    vacancies under overhangs of the surface count as inside the pile.

``"band"`` (default)
    Occupied sites over all sites of the bulk band of every engine,
    :func:`comparison.measure.packing.default_band` (its docstring states the rule: the
    floor layer and one diameter below the lowest surface point are left out,
    for discs and sites alike).  For the lattice that band is the whole rows
    ``1 <= y <= h_min - 2``, ``h_min`` the lowest column height, and the
    density is the number of grains in those rows over ``L * (number of rows)``.
"""

from __future__ import annotations

from typing import Any

from comparison.measure.packing import (
    _heights,
    _site_band_fraction,
    _sites,
    column_heights,
    default_band,
)
from engine_api import Geometry, InputError, Snapshot

__all__ = ["DEFINITIONS", "column_heights", "lattice_density"]

DEFINITIONS = ("band", "below-surface")


def lattice_density(
    snapshot: Snapshot | Geometry,
    *,
    definition: str = "band",
    band: Any = None,
) -> float:
    """Fraction of occupied sites, by one of the two definitions of the module docstring.

    Parameters
    ----------
    snapshot : Snapshot
        A lattice snapshot (``lattice=True``, integer sites, periodic width L).
    definition : {"band", "below-surface"}
        Which sites to divide by (see the module docstring).
    band : (bottom, top) or object with ``bottom`` and ``top``, optional
        An explicit band ``bottom <= y < top`` in site units instead of
        :func:`comparison.measure.packing.default_band` (only with
        ``definition="band"``).  Each site is the unit square centred on it,
        and the density is the covered fraction of the band's area, as
        :func:`comparison.measure.packing.packing_fraction` does for discs:
        ``sum_k |square_k ∩ band| / (L * (top - bottom))``.

    Returns
    -------
    float
        Occupied sites over counted sites (dimensionless, 0 to 1).

    Raises
    ------
    InputError
        Not a lattice snapshot, an unknown definition, or a band with no rows.
    """
    if definition not in DEFINITIONS:
        raise InputError(f"definition must be one of {DEFINITIONS}, got {definition!r}")
    x, y, width = _sites(snapshot)
    if band is not None:
        if definition != "band":
            raise InputError("an explicit band goes with definition='band' only")
        bottom, top = (band.bottom, band.top) if hasattr(band, "bottom") else band
        bottom, top = float(bottom), float(top)
        if not top > bottom:
            raise InputError(f"band top must lie above its bottom, got ({bottom}, {top})")
        return _site_band_fraction(y, width, bottom, top)
    if definition == "below-surface":
        return float(x.shape[0] / _heights(x, y, width).sum())
    return lattice_density(snapshot, band=default_band(snapshot))
