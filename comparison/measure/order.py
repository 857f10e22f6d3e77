"""Bond-orientational order of a disc packing: whether a pile has crystallised.

Monodisperse discs pack into hexagonal patches easily, and a denser packing
under repeated undermining may be an ordered one rather than a jammed random
one.  The local bond-orientational order parameter of disc ``j`` is

    psi_6(j) = (1 / n_j) sum_{k in N(j)} exp(6 i theta_jk),

where ``N(j)`` are the ``n_j`` discs whose centres lie within ``cutoff``
diameters of ``j``'s (``cutoff * (r_j + r_k)`` for a size-dispersed packing:
the cutoff is in units of the contact distance of the pair; separations along x by the minimum image in a periodic
bin, :func:`engine_api.space.minimum_image`) and ``theta_jk`` is the angle of
the bond from ``j`` to ``k`` to the x axis.  ``|psi_6(j)| = 1`` when the
neighbours sit at multiples of 60 degrees (hexagonal order, any number of
them); a disc without neighbours has ``psi_6 = 0``.  Four neighbours of a
square lattice give 0; random bond angles give ``E |psi_6(j)|^2 = 1 / n_j``.

The summaries are taken over the discs whose centres lie in the common bulk
band (:func:`comparison.measure.packing.default_band`), away from the floor
layer (frozen where it landed) and the surface (fewer neighbours):

* ``mean_abs_psi6``: the mean of ``|psi_6(j)|``, local order;
* ``global_psi6``: ``|<psi_6(j)>|``, the modulus of the mean, which is near 1
  only if one crystal orientation fills the band;
* ``six_neighbour_fraction``: the fraction with at least six neighbours
  within the cutoff (with discs no closer than 0.99 d, at most six fit
  within 1.1 d).

The default cutoff, 1.1 diameters, takes the touching neighbours (and those
a tenth of a diameter short of contact) and leaves out the second shell of a
hexagonal packing (at ``sqrt(3) d``) and the diagonals of a square one
(``sqrt(2) d``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from comparison.measure.packing import Band, default_band
from engine_api import Geometry, InputError, Snapshot
from engine_api.space import minimum_image

__all__ = ["DEFAULT_CUTOFF", "BondOrder", "bond_order", "local_psi6"]

#: Neighbour cutoff in diameters (module docstring).
DEFAULT_CUTOFF = 1.1


@dataclass(frozen=True)
class BondOrder:
    """The bond-orientational order of a snapshot's bulk band (module docstring).

    Attributes
    ----------
    cutoff : float
        Neighbour cutoff, in diameters.
    band_bottom, band_top : float
        The band (cell units) whose discs the summaries are over.
    n_grains : int
        Discs in the snapshot.
    n_band : int
        Discs whose centre lies in the band.
    mean_abs_psi6 : float
        Mean of ``|psi_6(j)|`` over the band's discs.
    global_psi6 : float
        ``|mean of psi_6(j)|`` over the band's discs.
    six_neighbour_fraction : float
        Fraction of the band's discs with at least six neighbours.
    mean_neighbours : float
        Mean number of neighbours of the band's discs.
    """

    cutoff: float
    band_bottom: float
    band_top: float
    n_grains: int
    n_band: int
    mean_abs_psi6: float
    global_psi6: float
    six_neighbour_fraction: float
    mean_neighbours: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _check(snapshot: Any, cutoff: Any) -> float:
    if not isinstance(snapshot, Snapshot | Geometry):
        raise InputError(f"expected a Snapshot or a Geometry, got {type(snapshot).__name__}")
    if snapshot.lattice:
        raise InputError("the bond order psi_6 is for discs: the lattice automata's sites sit "
                         "on a square lattice by construction")
    if snapshot.n == 0:
        raise InputError("the snapshot holds no grains")
    if isinstance(cutoff, bool) or not isinstance(cutoff, int | float | np.integer | np.floating):
        raise InputError(f"cutoff must be a number of diameters, got {cutoff!r}")
    cutoff = float(cutoff)
    if not (math.isfinite(cutoff) and cutoff > 0):
        raise InputError(f"cutoff must be a positive number of diameters, got {cutoff!r}")
    reach = cutoff * 2.0 * float(np.max(snapshot.grain_radii()))
    if snapshot.periodic and not snapshot.width > 2.0 * reach:
        # Beyond L/2 the minimum image would count one neighbour twice.
        raise InputError(f"a periodic bin of width {snapshot.width:g} is too narrow for a "
                         f"cutoff of {cutoff:g} diameters (it must exceed twice the cutoff)")
    return cutoff


def local_psi6(snapshot: Snapshot | Geometry,
               cutoff: float = DEFAULT_CUTOFF) -> tuple[np.ndarray, np.ndarray]:
    """``psi_6(j)`` of every disc and its number of neighbours ``n_j`` (module docstring).

    Returns
    -------
    psi6 : ndarray of complex128, shape (N,)
        0 for a disc without neighbours.
    neighbours : ndarray of int64, shape (N,)
    """
    cutoff = _check(snapshot, cutoff)
    radii = snapshot.grain_radii()
    reach = cutoff * 2.0 * float(np.max(radii))
    x = np.asarray(snapshot.x, dtype=np.float64)
    y = np.asarray(snapshot.y, dtype=np.float64)
    if snapshot.periodic:
        width = snapshot.width
        folded = np.mod(x, width)
        folded[folded >= width] = 0.0  # np.mod of a tiny negative number gives width itself
        # Periodic in x only: a y box taller than twice the pile never wraps a pair.
        height = 2.0 * (float(np.max(np.abs(y))) + reach) + 1.0
        tree = cKDTree(np.column_stack([folded, y - float(np.min(y))]),
                       boxsize=[width, height])
    else:
        tree = cKDTree(np.column_stack([x, y]))
    pairs = tree.query_pairs(reach, output_type="ndarray")
    first, second = pairs[:, 0], pairs[:, 1]
    dx = minimum_image(x[second] - x[first], snapshot.width, snapshot.periodic)
    dy = y[second] - y[first]
    if snapshot.dispersed:
        # The tree found pairs within the largest contact distance; keep those
        # within the cutoff of their own.
        near = np.hypot(dx, dy) <= cutoff * (radii[first] + radii[second])
        first, second, dx, dy = first[near], second[near], dx[near], dy[near]
    # The bond k -> j points the other way: its angle differs by pi, 6 pi in psi_6.
    bond = np.exp(6j * np.arctan2(dy, dx))
    total = np.zeros(snapshot.n, dtype=np.complex128)
    np.add.at(total, first, bond)
    np.add.at(total, second, bond)
    neighbours = np.bincount(first, minlength=snapshot.n) + np.bincount(second,
                                                                       minlength=snapshot.n)
    psi6 = np.divide(total, neighbours, out=np.zeros_like(total), where=neighbours > 0)
    return psi6, neighbours.astype(np.int64)


def bond_order(snapshot: Snapshot | Geometry, cutoff: float = DEFAULT_CUTOFF,
               band: Band | tuple[float, float] | None = None) -> BondOrder:
    """The bond-orientational order of the discs in ``band`` (default: the bulk band).

    Neighbours are counted among all discs of the snapshot, in the band or not.

    Raises
    ------
    InputError
        For a lattice snapshot, a bad cutoff, a pile too low for a bulk band, or a
        band that holds no disc centre.
    """
    psi6, neighbours = local_psi6(snapshot, cutoff)
    if band is None:
        band = default_band(snapshot)
    elif not isinstance(band, Band):
        band = Band(*band)
    inside = (snapshot.y >= band.bottom) & (snapshot.y < band.top)
    if not inside.any():
        raise InputError(f"no disc centre lies in the band {band.bottom:.4g} <= y < "
                         f"{band.top:.4g}")
    return BondOrder(
        cutoff=float(cutoff), band_bottom=band.bottom, band_top=band.top, n_grains=snapshot.n,
        n_band=int(inside.sum()),
        mean_abs_psi6=float(np.mean(np.abs(psi6[inside]))),
        global_psi6=float(np.abs(np.mean(psi6[inside]))),
        six_neighbour_fraction=float(np.mean(neighbours[inside] >= 6)),
        mean_neighbours=float(np.mean(neighbours[inside])),
    )
