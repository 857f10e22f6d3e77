"""Packing fraction of a snapshot: exact area of discs inside a horizontal band.

The bulk packing fraction is measured in a band that keeps away from the two
places where a pile is not bulk: the floor layer (discs stuck where they
landed, looser than the bulk) and the rough top surface.  The area of each
disc inside the band is computed exactly (circle-band intersection), not by
counting pixels.

Default band, for discs of radius R (cell units):

* bottom ``2R``: above the first layer of discs, which touch the floor;
* top ``h_min - 2R``, where ``h_min`` is the lowest point of the top surface.
  The *top surface* is sampled at the centre of every grid column,
  ``x_i = i + 1/2``: ``h(x_i)`` is the highest point of any disc over that
  vertical line, ``max_k [y_k + sqrt(R^2 - (x_i - x_k)^2)]`` over the discs
  with ``|x_i - x_k| < R``; ``h_min = min_i h(x_i)``.  A column that no disc
  covers has ``h = 0``.

For lattice snapshots the measurement is delegated to
:func:`comparison.measure.lattice_density.lattice_density`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from engine_api import Geometry, Snapshot

__all__ = [
    "Band",
    "DensityProfile",
    "band_area",
    "default_band",
    "density_profile",
    "packing_fraction",
    "top_surface",
]


@dataclass(frozen=True)
class Band:
    """A horizontal band ``bottom <= y < top`` (cell units)."""

    bottom: float
    top: float

    def __post_init__(self) -> None:
        if not self.top > self.bottom:
            raise ValueError(
                f"the band is empty (bottom {self.bottom:.4g} >= top {self.top:.4g}); "
                "the pile is too low for a bulk band"
            )

    @property
    def height(self) -> float:
        return self.top - self.bottom


def _area_below(offset: np.ndarray, radius: float) -> np.ndarray:
    """Area of a disc of radius R below a line ``offset`` above its centre."""
    h = np.clip(offset, -radius, radius)
    return radius**2 * (0.5 * np.pi + np.arcsin(h / radius)) + h * np.sqrt(radius**2 - h**2)


def band_area(y: np.ndarray, radius: float, band: Band) -> float:
    """Total area of discs of radius R centred at heights ``y`` inside ``band``."""
    y = np.asarray(y, dtype=np.float64)
    inside = _area_below(band.top - y, radius) - _area_below(band.bottom - y, radius)
    return float(inside.sum())


def top_surface(snapshot: Snapshot | Geometry) -> np.ndarray:
    """Height of the top surface at the centre of each grid column (see module doc).

    Returns
    -------
    ndarray of float64, shape (ceil(width),)
    """
    width = snapshot.width
    columns = int(np.ceil(width))
    radius = snapshot.radius
    heights = np.zeros(columns)
    # Each disc covers the column centres within R of its own centre: at most
    # ceil(2R) + 1 of them.
    span = int(np.ceil(2 * radius)) + 1
    base = np.floor(snapshot.x - radius).astype(np.int64)
    for shift in range(span + 1):
        column = base + shift
        dx = column + 0.5 - snapshot.x
        covered = np.abs(dx) < radius
        if snapshot.periodic:
            column = np.mod(column, columns)
        else:
            covered &= (column >= 0) & (column < columns)
        if not covered.any():
            continue
        top = snapshot.y[covered] + np.sqrt(radius**2 - dx[covered] ** 2)
        np.maximum.at(heights, column[covered], top)
    return heights


def default_band(snapshot: Snapshot | Geometry) -> Band:
    """From ``2R`` above the floor to ``2R`` below the lowest point of the top surface."""
    diameter = 2.0 * snapshot.radius
    return Band(bottom=diameter, top=float(top_surface(snapshot).min()) - diameter)


def packing_fraction(snapshot: Snapshot | Geometry, band: Band | tuple[float, float] | None = None) -> float:
    """Fraction of the band's area covered by discs (exact circle-band intersection).

    Parameters
    ----------
    snapshot : Snapshot or Geometry
    band : Band or (bottom, top), optional
        Defaults to :func:`default_band`.

    Returns
    -------
    float
        ``sum_k |disc_k ∩ band| / (L * (top - bottom))``.
    """
    if snapshot.lattice:
        from comparison.measure.lattice_density import lattice_density

        return lattice_density(snapshot) if band is None else lattice_density(snapshot, band=band)
    if band is None:
        band = default_band(snapshot)
    elif not isinstance(band, Band):
        band = Band(*band)
    return band_area(snapshot.y, snapshot.radius, band) / (snapshot.width * band.height)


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


def density_profile(snapshot: Snapshot | Geometry, bin_height: float | None = None) -> DensityProfile:
    """phi(y) from the floor to the highest disc top, in bins of ``bin_height`` (default R)."""
    if snapshot.lattice:
        raise ValueError("density_profile is for disc snapshots; lattice rows are exact already")
    radius = snapshot.radius
    bin_height = radius if bin_height is None else float(bin_height)
    if not bin_height > 0:
        raise ValueError(f"bin_height must be positive, got {bin_height}")
    top = float(snapshot.y.max() + radius)
    edges = np.arange(0.0, top + bin_height, bin_height)
    below = np.array([_area_below(edge - snapshot.y, radius).sum() for edge in edges])
    phi = np.diff(below) / (snapshot.width * bin_height)
    return DensityProfile(edges=edges, phi=phi)
