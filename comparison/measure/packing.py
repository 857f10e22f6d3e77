"""Packing fraction of a snapshot: exact area of grains inside a horizontal band.

The bulk packing fraction of every engine (discs and lattice sites alike) is
measured in one band, :func:`default_band`, whose docstring states the rule;
it keeps away from the two places where a pile is not bulk, the floor layer
and the rough top surface.  The area of each grain inside the band is computed
exactly (circle-band or square-band intersection), not by counting pixels,
with each disc's own radius when the snapshot is size-dispersed
(:meth:`engine_api.Snapshot.grain_radii`).

:func:`profile_bulk` is a second, independent reading of the same bulk: the
mean of the density profile phi(y) over the middle half of the pile, far from
both ends.  Where the profile is flat the two agree; where they differ, the
band value depends on how tall the pile is.

For lattice snapshots the band measurement is
:func:`comparison.measure.lattice_density.lattice_density`, with the same band.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from comparison.measure._outline import upper_outline
from comparison.measure._portable import band_area_sum
from engine_api import Geometry, InputError, Snapshot

__all__ = [
    "Band",
    "DensityProfile",
    "band_area",
    "column_heights",
    "default_band",
    "density_profile",
    "lattice_band_fraction",
    "lattice_band_fractions",
    "lattice_packing_fraction",
    "packing_fraction",
    "profile_bulk",
    "surface_heights",
    "top_surface",
]


@dataclass(frozen=True)
class Band:
    """A horizontal band ``bottom <= y < top`` (cell units)."""

    bottom: float
    top: float

    def __post_init__(self) -> None:
        if not self.top > self.bottom:
            raise InputError(
                f"the band is empty (bottom {self.bottom:.4g} >= top {self.top:.4g}); "
                "the pile is too low for a bulk band"
            )

    @property
    def height(self) -> float:
        return self.top - self.bottom


def _area_below(offset: np.ndarray, radius: float | np.ndarray) -> np.ndarray:
    """Area of a disc of radius r below a line ``offset`` above its centre.

    ``r^2 (pi/2 + arcsin(h/r)) + h sqrt(r^2 - h^2)`` with ``h = offset`` clipped
    to ``[-r, r]`` (the circular segment); ``radius`` may be one per disc.
    """
    radius = np.asarray(radius, dtype=np.float64)
    h = np.clip(offset, -radius, radius)
    return radius**2 * (0.5 * np.pi + np.arcsin(h / radius)) + h * np.sqrt(radius**2 - h**2)


def band_area(y: np.ndarray, radius: float | np.ndarray, band: Band) -> float:
    """Total area inside ``band`` of discs centred at heights ``y``.

    ``radius`` is one radius for every disc or an array of one per disc.  Summed in
    IEEE arithmetic alone, in index order (:mod:`comparison.measure._portable`), so that
    a packing fraction has the same bits on every machine.
    """
    y = np.ascontiguousarray(y, dtype=np.float64)
    radii = np.ascontiguousarray(np.broadcast_to(np.asarray(radius, dtype=np.float64), y.shape))
    return float(band_area_sum(y, radii, float(band.bottom), float(band.top)))


def top_surface(snapshot: Snapshot | Geometry) -> np.ndarray:
    """Height of the top surface at the centre of each grid column (see module doc).

    Returns
    -------
    ndarray of float64, shape (ceil(width),)
    """
    columns = int(np.ceil(snapshot.width))
    if snapshot.n == 0:
        return np.zeros(columns)
    heights = np.empty(columns)
    upper_outline(np.ascontiguousarray(snapshot.x, dtype=np.float64),
                  np.ascontiguousarray(snapshot.y, dtype=np.float64),
                  np.ascontiguousarray(snapshot.grain_radii(), dtype=np.float64),
                  snapshot.periodic, 1, heights, np.empty(columns, dtype=np.int64))
    # A column no disc lies over has height 0 (every top is above the floor).
    return np.maximum(heights, 0.0)


def surface_heights(snapshot: Snapshot | Geometry) -> np.ndarray:
    """Height of the top surface over each grid column, for discs and lattice alike.

    Discs: :func:`top_surface` (the highest point of any disc over the column
    centre).  Lattice: the top edge of the highest occupied site of the column,
    ``h_i - 1/2`` with ``h_i`` of
    :func:`column_heights` (``-1/2`` for an empty
    column), since site ``(x, y)`` is the unit square centred on it.
    """
    if snapshot.lattice:
        return column_heights(snapshot).astype(np.float64) - 0.5
    return top_surface(snapshot)


def _sites(snapshot: Snapshot | Geometry) -> tuple[np.ndarray, np.ndarray, int]:
    if not isinstance(snapshot, Snapshot | Geometry):
        # Bad input is an InputError: one line and exit status 2 on the command line.
        raise InputError(f"expected a Snapshot or a Geometry, got {type(snapshot).__name__}")
    if not snapshot.lattice:
        raise InputError("lattice_density needs a lattice snapshot (snapshot.lattice is False)")
    if snapshot.n == 0:
        raise InputError("the snapshot holds no grains")
    width = round(snapshot.width)
    x = snapshot.x.astype(np.int64)
    y = snapshot.y.astype(np.int64)
    if (
        width != snapshot.width
        or not np.array_equal(x, snapshot.x)
        or not np.array_equal(y, snapshot.y)
        or x.min() < 0
        or x.max() >= width
        or y.min() < 0
    ):
        raise InputError("lattice snapshot sites must be integers with 0 <= x < width, y >= 0")
    return x, y, width


def _heights(x: np.ndarray, y: np.ndarray, width: int) -> np.ndarray:
    """Column heights ``1 + max y`` per column from integer sites (0 if empty)."""
    heights = np.zeros(width, dtype=np.int64)
    np.maximum.at(heights, x, y + 1)
    return heights


def column_heights(snapshot: Snapshot | Geometry) -> np.ndarray:
    """Surface height ``h_i`` of each column (int64, shape (L,)), in sites.

    ``h_i = 1 + (highest occupied row in column i)``, ``0`` for an empty column.
    """
    x, y, width = _sites(snapshot)
    return _heights(x, y, width)


def _site_band_fraction(y: np.ndarray, width: int, bottom: float, top: float) -> float:
    """Covered fraction of the band ``bottom <= y < top`` by the unit squares centred on ``y``."""
    overlap = np.clip(np.minimum(top, y + 0.5) - np.maximum(bottom, y - 0.5), 0.0, 1.0)
    return float(overlap.sum() / (width * (top - bottom)))


def _largest_radius(snapshot: Snapshot | Geometry) -> float:
    """The largest grain radius (``radius`` for a monodisperse snapshot)."""
    if snapshot.radii is None or snapshot.n == 0:
        return snapshot.radius
    return float(snapshot.radii.max())


def _floor_layer_top(snapshot: Snapshot | Geometry) -> float:
    """Top of a grain resting on the floor: ``2R`` for discs, ``1/2`` for lattice sites.

    With size dispersity, the top of the largest disc resting on the floor.
    """
    if snapshot.lattice:
        return snapshot.radius
    return 2.0 * _largest_radius(snapshot)


def default_band(snapshot: Snapshot | Geometry) -> Band:
    """The bulk band of every engine (the one rule; the other measurements refer here).

    With ``d = 2R`` the grain diameter (``2R`` for discs, one site for the
    lattice, whose radius is 1/2):

    * bottom: the top of the floor layer, i.e. of a grain resting on the floor
      (``2R`` for discs, whose centres are at ``y >= R``; ``1/2`` for lattice
      row 0, the unit squares ``-1/2 <= y < 1/2``).  The floor layer is left
      out because its grains stay where they landed (removed and replaced at
      the floor), looser or denser than the bulk depending on the engine;
    * top: ``s_min - d``, one diameter below the lowest point ``s_min`` of the
      top surface (:func:`surface_heights`), so that the band holds no
      vacancy that is open to the surface.

    For the lattice both ends are half-integers, so the band is the whole rows
    ``1 <= y <= h_min - 2`` (``h_min`` the lowest column height).  With size
    dispersity ``d`` is the largest diameter, at both ends.

    Raises
    ------
    InputError
        If the pile is too low for the band to hold anything.
    """
    diameter = 2.0 * _largest_radius(snapshot)
    return Band(bottom=_floor_layer_top(snapshot),
                top=float(surface_heights(snapshot).min()) - diameter)


def packing_fraction(snapshot: Snapshot | Geometry, band: Band | tuple[float, float] | None = None) -> float:
    """Fraction of the band's area covered by grains (exact intersection with the band).

    Parameters
    ----------
    snapshot : Snapshot or Geometry
        Discs, or lattice sites (unit squares centred on the sites).
    band : Band or (bottom, top), optional
        Defaults to :func:`default_band`, the bulk band of every engine.

    Returns
    -------
    float
        ``sum_k |grain_k ∩ band| / (L * (top - bottom))``.
    """
    if band is None:
        band = default_band(snapshot)
    elif not isinstance(band, Band):
        band = Band(*band)
    if snapshot.lattice:
        _, y, width = _sites(snapshot)
        return _site_band_fraction(y, width, band.bottom, band.top)
    return band_area(snapshot.y, snapshot.grain_radii(), band) / (snapshot.width * band.height)


def lattice_packing_fraction(row_counts: np.ndarray, column_heights: np.ndarray) -> float:
    """:func:`packing_fraction` of a lattice pile in :func:`default_band`, from counts.

    Parameters
    ----------
    row_counts : int array
        ``row_counts[y]``: grains in row ``y``, for every row up to at least
        the lowest column height.
    column_heights : int array, shape (L,)
        ``h_i`` of :func:`column_heights` (one more than the highest occupied
        row of column ``i``, 0 if empty).

    Returns
    -------
    float
        The same value, bit for bit, as ``packing_fraction`` of the sites: the
        band's edges are half-integers (``1/2`` and ``h_min - 3/2``), so each
        site inside covers exactly 1 of the band and each site outside 0, and
        the sum of the ones is the exact count of grains in rows
        ``1 .. h_min - 2``.  O(L + h_min) instead of O(N).

    Raises
    ------
    InputError
        If the pile is too low for the band to hold a row (as :func:`default_band`).
    """
    lowest = int(column_heights.min())
    occupied = int(row_counts[1:lowest - 1].sum())
    return lattice_band_fraction(lowest, occupied, column_heights.shape[0])


def lattice_band_fraction(lowest_height: int, grains: int, width: int) -> float:
    """:func:`lattice_packing_fraction` from its two counts: the lowest column height
    ``h_min`` and the ``grains`` in rows ``1 .. h_min - 2`` of a bin ``width`` wide
    (an engine that keeps them, :meth:`pseudo.lattice.LatticePile.band_counts`, gives
    them without the arrays).

    Raises
    ------
    InputError
        If the pile is too low for the band to hold a row (as :func:`default_band`).
    """
    # default_band with radius 1/2: from the floor row's top, 1/2, to one site
    # below the lowest surface point h_min - 1/2.
    bottom, top = 0.5, (lowest_height - 0.5) - 1.0
    if not top > bottom:
        Band(bottom, top)  # raises the band's InputError
    return grains / (width * (top - bottom))


def lattice_band_fractions(lowest_height: np.ndarray, grains: np.ndarray,
                           width: int) -> np.ndarray:
    """:func:`lattice_band_fraction` of many pairs of counts at once (float64), NaN where
    the pile is too low for the band to hold a row (where the scalar function raises);
    the same arithmetic in the same order, so the same bits.

    Examples
    --------
    >>> lattice_band_fractions(np.array([2, 12]), np.array([0, 90]), 10)
    array([nan, 0.9])
    """
    bottom = 0.5
    top = (np.asarray(lowest_height, dtype=np.int64) - 0.5) - 1.0
    fractions = np.full(top.shape, np.nan)
    holds_a_row = top > bottom
    fractions[holds_a_row] = (np.asarray(grains, dtype=np.int64)[holds_a_row]
                              / (width * (top[holds_a_row] - bottom)))
    return fractions


@dataclass(frozen=True)
class DensityProfile:
    """Packing fraction phi(y) in horizontal bins.

    Attributes
    ----------
    edges : ndarray, shape (bins + 1,)
        Bin edges in cell units, from the floor up.
    phi : ndarray, shape (bins,)
        Area fraction covered by discs in each bin.
    """

    edges: np.ndarray
    phi: np.ndarray

    @property
    def centres(self) -> np.ndarray:
        return 0.5 * (self.edges[1:] + self.edges[:-1])


def _area_below_edges(snapshot: Snapshot | Geometry, edges: np.ndarray) -> np.ndarray:
    """Total grain area below each height of ``edges`` (discs: circles; lattice: unit squares)."""
    y = np.asarray(snapshot.y, dtype=np.float64)
    if snapshot.lattice:
        return np.array([np.clip(edge - (y - 0.5), 0.0, 1.0).sum() for edge in edges])
    radius = snapshot.grain_radii()
    return np.array([_area_below(edge - y, radius).sum() for edge in edges])


def density_profile(snapshot: Snapshot | Geometry, bin_height: float | None = None) -> DensityProfile:
    """phi(y) from the floor to the highest grain top, in bins of ``bin_height``.

    The default bin is one radius for discs (the nominal ``radius`` with size
    dispersity) and one row for the lattice.  The bins start at the floor:
    ``y = 0`` for discs, ``y = -1/2`` (the bottom of row 0) for the lattice.
    """
    radius = snapshot.radius
    if bin_height is None:
        bin_height = 1.0 if snapshot.lattice else radius
    bin_height = float(bin_height)
    if not bin_height > 0:
        raise InputError(f"bin_height must be positive, got {bin_height}")
    floor = -0.5 if snapshot.lattice else 0.0
    top = float(np.max(snapshot.y + snapshot.grain_radii()))
    edges = np.arange(floor, top + bin_height, bin_height)
    phi = np.diff(_area_below_edges(snapshot, edges)) / (snapshot.width * bin_height)
    return DensityProfile(edges=edges, phi=phi)


#: The profile's bulk is read between these fractions of the height from the
#: floor to the lowest surface point: the middle half, at least a quarter of the
#: pile away from the floor and from the surface.
PROFILE_BULK_RANGE = (0.25, 0.75)


def profile_bulk(snapshot: Snapshot | Geometry) -> float:
    """Bulk packing fraction read from the density profile, far from floor and surface.

    The mean of :func:`density_profile` (slabs one diameter high, from the
    floor) over the slabs lying wholly between a quarter and three quarters of
    the way from the floor to the lowest surface point ``s_min``
    (:data:`PROFILE_BULK_RANGE`; with size dispersity the slabs are one
    nominal diameter ``2 radius`` high).  Unlike :func:`default_band`, which takes
    everything but one diameter at each end, this leaves out a quarter of the
    pile at each end, so a density gradient near the floor or the surface does
    not enter; the two agree when the profile is flat.

    Raises
    ------
    InputError
        If no whole slab fits in the middle half (a pile under about four
        diameters).
    """
    diameter = 2.0 * snapshot.radius
    floor = -0.5 if snapshot.lattice else 0.0
    profile = density_profile(snapshot, bin_height=diameter)
    surface = float(surface_heights(snapshot).min())
    low, high = (floor + fraction * (surface - floor) for fraction in PROFILE_BULK_RANGE)
    inside = (profile.edges[:-1] >= low) & (profile.edges[1:] <= high)
    if not inside.any():
        raise InputError(f"the pile is too low for a profile bulk (lowest surface point at "
                         f"{surface:.3g}, slabs of {diameter:.3g})")
    return float(profile.phi[inside].mean())
