"""Arches in a packing: which grains lean on each other, for discs and for the lattice.

Manna and Khakhar (1998): an arch is "a chain of grains where the weight of each grain is
balanced by the reaction forces from two neighbouring grains in the chain".

* Discs: grains ``i`` and ``j`` are *mutually stable* when each is one of the two supports
  of the other; an arch is a connected set of mutually stable grains (Arevalo, Maza and
  Pugnaloni, Phys. Rev. E 74, 021303, 2006).  With ``blocked_rolls=True`` the contact
  that blocks a one-sided grain's roll stands in for its missing support.
* Lattice: a grain over a vacant ``D`` held by a diagonal pair (``LD``-``RU`` or
  ``LU``-``RD``) with the other side free (the paper's triangular arches, Fig. 4).

The full definitions, with the blocked-roll rule, the lattice's held grains and the
span of an arch across a periodic bin, are in ``docs/arches.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from engine_api import SUPPORT_NONE, InputError, Snapshot
from engine_api.space import minimum_image

__all__ = [
    "ArchStatistics",
    "arch_links",
    "arch_statistics",
    "arches",
    "effective_supports",
    "lattice_holders",
]

#: Largest gap between two disc surfaces still counted as a contact, in cell
#: units.  The pseudo-dynamics places discs at contact to rounding (1e-15) and
#: calls gaps below 1e-9 contacts; 1e-6 also allows for sources that resolve
#: contacts less finely, and is far below any real gap in a deposit.
CONTACT_TOLERANCE = 1e-6


def _check_supports(snapshot: Snapshot) -> None:
    n = snapshot.n
    for name in ("support_left", "support_right"):
        support = getattr(snapshot, name)
        if support.size and (support.max() >= n or support.min() < SUPPORT_NONE):
            raise InputError(
                f"{name} must hold grain indices below {n} or a support code >= {SUPPORT_NONE}"
            )


def effective_supports(
    snapshot: Snapshot, *, contact_tolerance: float = CONTACT_TOLERANCE
) -> tuple[np.ndarray, np.ndarray]:
    """Supports with every empty side filled by the contact that blocks the roll.

    See "Blocked rolls" in the module docstring.

    Parameters
    ----------
    snapshot : Snapshot
        Disc snapshot (not lattice).
    contact_tolerance : float
        Largest surface gap counted as contact, in cell units.

    Returns
    -------
    support_left, support_right : ndarray of int64, shape (N,)
        The snapshot's supports, except that a ``SUPPORT_NONE`` side of a
        grain resting on one grain support gets the blocking grain, if any.
    """
    if snapshot.lattice:
        raise InputError("effective_supports needs a disc snapshot")
    _check_supports(snapshot)
    if not contact_tolerance >= 0:
        raise InputError(f"contact_tolerance must be non-negative, got {contact_tolerance}")
    left = snapshot.support_left.copy()
    right = snapshot.support_right.copy()
    # Grains resting on one grain with nothing recorded on the other side.
    needs_right = (right == SUPPORT_NONE) & (left >= 0)
    needs_left = (left == SUPPORT_NONE) & (right >= 0)
    if not (needs_left.any() or needs_right.any()):
        return left, right
    x, y, width = snapshot.x, snapshot.y, snapshot.width
    periodic = snapshot.periodic
    radii = snapshot.grain_radii()
    # Contact at the sum of the radii; the tree searches the largest such sum.
    reach = 2.0 * float(radii.max()) + contact_tolerance
    if periodic:
        # Periodic in x only: the y box is too tall for any pair to wrap in y.
        tall = float(np.ptp(y)) * 2.0 + 4.0 * reach + 1.0
        wrapped = np.mod(x, width)
        wrapped[wrapped >= width] = 0.0  # np.mod(-1e-17, L) rounds to L
        points = np.column_stack([wrapped, y - y.min()])
        tree = cKDTree(points, boxsize=[width, tall])
    else:
        tree = cKDTree(np.column_stack([x, y]))
    pairs = tree.query_pairs(reach, output_type="ndarray")
    if len(pairs) == 0:
        return left, right
    grain = np.concatenate([pairs[:, 0], pairs[:, 1]])
    other = np.concatenate([pairs[:, 1], pairs[:, 0]])
    dx = minimum_image(x[other] - x[grain], width, periodic)
    dy = y[other] - y[grain]
    contact = radii[grain] + radii[other]
    if snapshot.dispersed:
        near = np.hypot(dx, dy) <= contact + contact_tolerance
        grain, other, dx, dy, contact = grain[near], other[near], dx[near], dy[near], contact[near]
    for needs, held, side, target in ((needs_right, left, 1.0, right), (needs_left, right, -1.0, left)):
        rows = needs[grain] & ((dx > 0) if side > 0 else (dx <= 0)) & (other != held[grain])
        if not rows.any():
            continue
        g, o = grain[rows], other[rows]
        pivot = held[g]
        # Radius from the pivot to the grain, and the tangent of the roll towards `side`.
        rx = minimum_image(x[g] - x[pivot], width, periodic)
        ry = y[g] - y[pivot]
        tx, ty = side * ry, -side * rx
        along = dx[rows] * tx + dy[rows] * ty
        # A contact straight along the radius (along = 0 up to rounding) is not in the way.
        blocking = along > 1e-9 * reach * reach
        g, o, along = g[blocking], o[blocking], along[blocking]
        if len(g) == 0:
            continue
        # Surface gap, overlaps counted as 0: the disc actually touching blocks,
        # not a near neighbour within the tolerance.
        gap = np.maximum(np.hypot(dx[rows][blocking], dy[rows][blocking])
                         - contact[rows][blocking], 0.0)
        # Per grain: the closest contact, then the one furthest along the roll.
        order = np.lexsort((-along, gap, g))
        g, o = g[order], o[order]
        first = np.ones(len(g), dtype=bool)
        first[1:] = g[1:] != g[:-1]
        target[g[first]] = o[first]
    return left, right


def _mutual_pairs(n: int, support_left: np.ndarray, support_right: np.ndarray):
    """Pairs ``(i, j)``, ``i < j``, of mutually stable grains (each supports the other)."""
    grain = np.arange(n)
    firsts, seconds = [], []
    for support in (support_left, support_right):
        has = support >= 0
        i = grain[has]
        j = support[has]
        back = (support_left[j] == i) | (support_right[j] == i)
        i, j = i[back], j[back]
        firsts.append(np.minimum(i, j))
        seconds.append(np.maximum(i, j))
    first = np.concatenate(firsts)
    second = np.concatenate(seconds)
    # A pair found from both sides appears twice; one int64 code per pair dedupes it.
    codes = np.unique(first * np.int64(n) + second)
    first, second = np.divmod(codes, np.int64(n))
    distinct = first != second
    return first[distinct], second[distinct]


def _lattice_sites(snapshot: Snapshot) -> tuple[np.ndarray, np.ndarray, int]:
    if not np.all(snapshot.x == np.round(snapshot.x)) or not np.all(snapshot.y == np.round(snapshot.y)):
        raise InputError("lattice snapshot coordinates must be integers")
    width = round(snapshot.width)
    if width != snapshot.width:
        raise InputError(f"lattice width must be an integer, got {snapshot.width}")
    col = snapshot.x.astype(np.int64)
    row = snapshot.y.astype(np.int64)
    if snapshot.n and (col.min() < 0 or col.max() >= width):
        raise InputError(f"lattice x must lie in [0, {width - 1}]")
    if snapshot.n and row.min() < 0:
        raise InputError("lattice y must be non-negative (y < 0 is the floor)")
    return col, row, width


def lattice_holders(snapshot: Snapshot) -> tuple[np.ndarray, np.ndarray]:
    """Links ``(held, holder)`` of the lattice arch definition (see module docstring).

    Returns
    -------
    held, holder : ndarray of int64
        Grain indices: ``holder[k]`` is one of the diagonal pair holding
        ``held[k]`` over its vacant site below.
    """
    if not snapshot.lattice:
        raise InputError("lattice_holders needs a lattice snapshot")
    col, row, width = _lattice_sites(snapshot)
    n = snapshot.n
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    height = int(row.max()) + 2
    # Grain index per site, -1 for vacant; one spare row on top so that "up" exists.
    site = np.full((height, width), -1, dtype=np.int64)
    if np.unique(row * width + col).size != n:
        raise InputError("two lattice grains occupy the same site")
    site[row, col] = np.arange(n)
    periodic = snapshot.periodic

    def grain_at(dx: int, dy: int) -> np.ndarray:
        c = col + dx
        r = row + dy
        if periodic:
            c = c % width
            inside = (r >= 0) & (r < height)
        else:
            inside = (r >= 0) & (r < height) & (c >= 0) & (c < width)
        out = np.full(n, -1, dtype=np.int64)
        out[inside] = site[r[inside], c[inside]]
        return out

    below_vacant = (row >= 1) & (grain_at(0, -1) < 0)
    held_parts, holder_parts = [], []
    # (lower diagonal, upper diagonal, the two sites that must be empty on the
    # upper diagonal's side): LD + RU with R, RD vacant; RD + LU with L, LD vacant.
    for lower, upper, empty in (((-1, -1), (1, 1), ((1, 0), (1, -1))),
                                ((1, -1), (-1, 1), ((-1, 0), (-1, -1)))):
        a = grain_at(*lower)
        b = grain_at(*upper)
        side_empty = (grain_at(*empty[0]) < 0) & (grain_at(*empty[1]) < 0)
        held = below_vacant & (a >= 0) & (b >= 0) & side_empty
        index = np.flatnonzero(held)
        held_parts += [index, index]
        holder_parts += [a[held], b[held]]
    return np.concatenate(held_parts), np.concatenate(holder_parts)


def arch_links(
    snapshot: Snapshot, *, blocked_rolls: bool = True, contact_tolerance: float = CONTACT_TOLERANCE
) -> tuple[np.ndarray, np.ndarray]:
    """The links arches are built from, as two arrays of grain indices.

    Discs: the mutually stable pairs ``(i, j)`` with ``i < j``, from the
    snapshot's supports or, with ``blocked_rolls``, from
    :func:`effective_supports`.  Lattice: the ``(held, holder)`` pairs of
    :func:`lattice_holders` (the two options do not apply).
    """
    if snapshot.lattice:
        return lattice_holders(snapshot)
    if blocked_rolls:
        left, right = effective_supports(snapshot, contact_tolerance=contact_tolerance)
    else:
        _check_supports(snapshot)
        left, right = snapshot.support_left, snapshot.support_right
    return _mutual_pairs(snapshot.n, left, right)


def _components(snapshot: Snapshot, first: np.ndarray, second: np.ndarray):
    """Component label per grain and the labels of components with links."""
    n = snapshot.n
    graph = coo_matrix((np.ones(len(first)), (first, second)), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    linked = np.unique(np.concatenate([first, second]))
    return labels, np.unique(labels[linked])


def arches(
    snapshot: Snapshot, *, blocked_rolls: bool = True, contact_tolerance: float = CONTACT_TOLERANCE
) -> list[np.ndarray]:
    """The arches of a snapshot, as arrays of grain indices.

    Parameters
    ----------
    snapshot : engine_api.Snapshot
        Discs (arches from the supports) or lattice (arches from the
        occupancy); see the module docstring for both definitions.
    blocked_rolls : bool
        Discs: fill an empty support side with the contact blocking the roll
        (module docstring, "Blocked rolls").  False uses the supports as stored.
    contact_tolerance : float
        Largest surface gap counted as a contact for ``blocked_rolls``, in cell units.

    Returns
    -------
    list of ndarray of int64
        One sorted index array per arch, ordered by their smallest index.
    """
    first, second = arch_links(snapshot, blocked_rolls=blocked_rolls,
                               contact_tolerance=contact_tolerance)
    if len(first) == 0:
        return []
    labels, arch_labels = _components(snapshot, first, second)
    in_arch = np.isin(labels, arch_labels)
    grains = np.flatnonzero(in_arch)
    order = np.argsort(labels[grains], kind="stable")
    grains = grains[order]
    boundaries = np.flatnonzero(np.diff(labels[grains])) + 1
    groups = np.split(grains, boundaries)
    groups.sort(key=lambda g: int(g[0]))
    return [np.sort(g).astype(np.int64) for g in groups]


@dataclass(frozen=True)
class ArchStatistics:
    """Counts and shapes of the arches of one snapshot.

    Attributes
    ----------
    n_grains : int
        Grains in the snapshot.
    n_arches : int
        Number of arches.
    sizes : ndarray of int64, shape (n_arches,)
        Grains per arch, in the order of :func:`arches`.
    spans : ndarray of float64, shape (n_arches,)
        Horizontal span of each arch (centre to centre, unwrapped across a
        periodic boundary), in the snapshot's length units.
    size_values, size_counts : ndarray of int64
        The arch size distribution: ``size_counts[k]`` arches of ``size_values[k]`` grains.
    grains_in_arches : int
        Grains belonging to some arch.
    fraction_in_arches : float
        ``grains_in_arches / n_grains`` (0 for an empty snapshot).
    mean_size, mean_span : float
        Means over arches (NaN when there are none).
    max_size : int
        Largest arch (0 when there are none).
    lattice : bool
        Lattice snapshot.
    definition : str
        Which arch definition was used: ``"lattice: diagonal holders"``,
        ``"discs: mutual stability, blocked rolls"`` or
        ``"discs: mutual stability, recorded supports"``.
    """

    n_grains: int
    n_arches: int
    sizes: np.ndarray
    spans: np.ndarray
    size_values: np.ndarray
    size_counts: np.ndarray
    grains_in_arches: int
    fraction_in_arches: float
    mean_size: float
    mean_span: float
    max_size: int
    lattice: bool
    definition: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (the per-arch arrays are summarised by the distribution)."""
        return {
            "n_grains": int(self.n_grains),
            "n_arches": int(self.n_arches),
            "grains_in_arches": int(self.grains_in_arches),
            "fraction_in_arches": float(self.fraction_in_arches),
            "mean_size": None if np.isnan(self.mean_size) else float(self.mean_size),
            "max_size": int(self.max_size),
            "mean_span": None if np.isnan(self.mean_span) else float(self.mean_span),
            "size_values": [int(v) for v in self.size_values],
            "size_counts": [int(v) for v in self.size_counts],
            "lattice": bool(self.lattice),
            "definition": self.definition,
        }


def _spans(snapshot: Snapshot, labels: np.ndarray, arch_labels: np.ndarray,
           first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """Horizontal span per arch label (see the module docstring for the rule)."""
    x = snapshot.x
    width = snapshot.width
    label_index = np.full(labels.max() + 1, -1, dtype=np.int64)
    label_index[arch_labels] = np.arange(len(arch_labels))
    member = label_index[labels] >= 0
    grains = np.flatnonzero(member)
    arch_of = label_index[labels[grains]]
    order = np.lexsort((x[grains], arch_of))
    arch_sorted = arch_of[order]
    x_sorted = x[grains][order]
    n_arch = len(arch_labels)
    starts = np.searchsorted(arch_sorted, np.arange(n_arch), side="left")
    ends = np.searchsorted(arch_sorted, np.arange(n_arch), side="right") - 1
    extent = x_sorted[ends] - x_sorted[starts]
    if not snapshot.periodic:
        return extent
    # Widest gap on the circle: the interior gaps and the wrap-around one.
    gaps = np.diff(x_sorted)
    same_arch = arch_sorted[1:] == arch_sorted[:-1]
    interior = np.zeros(n_arch)
    if len(gaps):
        np.maximum.at(interior, arch_sorted[1:][same_arch], gaps[same_arch])
    wrap = width - extent
    widest = np.maximum(interior, wrap)
    # Longest link of each arch, by minimum image.
    dx = np.abs(x[first] - x[second])
    dx = np.minimum(dx, width - dx)
    longest = np.zeros(n_arch)
    np.maximum.at(longest, label_index[labels[first]], dx)
    spans = width - widest
    winds = widest <= longest
    spans[winds] = width
    return spans


def arch_statistics(
    snapshot: Snapshot, *, blocked_rolls: bool = True, contact_tolerance: float = CONTACT_TOLERANCE
) -> ArchStatistics:
    """Number, sizes, spans and grain fraction of the arches of ``snapshot``.

    Parameters
    ----------
    snapshot : engine_api.Snapshot
        Discs or lattice; see the module docstring.
    blocked_rolls, contact_tolerance
        As for :func:`arches`.

    Returns
    -------
    ArchStatistics
    """
    first, second = arch_links(snapshot, blocked_rolls=blocked_rolls,
                               contact_tolerance=contact_tolerance)
    n = snapshot.n
    if snapshot.lattice:
        definition = "lattice: diagonal holders"
    elif blocked_rolls:
        definition = "discs: mutual stability, blocked rolls"
    else:
        definition = "discs: mutual stability, recorded supports"
    if len(first) == 0:
        empty_i = np.zeros(0, dtype=np.int64)
        return ArchStatistics(
            n_grains=n, n_arches=0, sizes=empty_i, spans=np.zeros(0), size_values=empty_i,
            size_counts=empty_i, grains_in_arches=0, fraction_in_arches=0.0,
            mean_size=float("nan"), mean_span=float("nan"), max_size=0,
            lattice=snapshot.lattice, definition=definition,
        )
    labels, arch_labels = _components(snapshot, first, second)
    # Order arches as arches() does: by their smallest grain index.
    smallest = np.full(labels.max() + 1, n, dtype=np.int64)
    np.minimum.at(smallest, labels, np.arange(n))
    arch_labels = arch_labels[np.argsort(smallest[arch_labels], kind="stable")]
    sizes = np.bincount(labels, minlength=labels.max() + 1)[arch_labels].astype(np.int64)
    spans = _spans(snapshot, labels, arch_labels, first, second)
    size_values, size_counts = np.unique(sizes, return_counts=True)
    in_arches = int(sizes.sum())
    return ArchStatistics(
        n_grains=n,
        n_arches=len(arch_labels),
        sizes=sizes,
        spans=spans,
        size_values=size_values.astype(np.int64),
        size_counts=size_counts.astype(np.int64),
        grains_in_arches=in_arches,
        fraction_in_arches=in_arches / n,
        mean_size=float(sizes.mean()),
        mean_span=float(spans.mean()),
        max_size=int(sizes.max()),
        lattice=snapshot.lattice,
        definition=definition,
    )
