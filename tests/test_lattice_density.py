"""Lattice density: both definitions on hand-built lattices with exact answers."""

from __future__ import annotations

import numpy as np
import pytest

from comparison.measure.lattice_density import column_heights, lattice_density
from engine_api import Snapshot


def lattice_snapshot(xs, ys, width) -> Snapshot:
    n = len(xs)
    return Snapshot(
        x=np.asarray(xs, float),
        y=np.asarray(ys, float),
        radius=0.5,
        width=float(width),
        boundary="periodic",
        support_left=np.full(n, -3),
        support_right=np.full(n, -3),
        source="hand",
        lattice=True,
    )


def block_with_holes(width: int, height: int, holes: set[tuple[int, int]]) -> Snapshot:
    sites = [(x, y) for y in range(height) for x in range(width) if (x, y) not in holes]
    xs, ys = zip(*sites, strict=True)
    return lattice_snapshot(xs, ys, width)


def test_full_block_has_density_one() -> None:
    snapshot = block_with_holes(4, 20, set())
    assert lattice_density(snapshot) == 1.0
    assert lattice_density(snapshot, definition="below-surface") == 1.0


def test_below_surface_counts_every_site_under_each_column_top() -> None:
    # Columns of heights 3, 1, 2 with one hole at (0, 1): 5 grains over 6 sites.
    snapshot = lattice_snapshot([0, 0, 1, 2, 2], [0, 2, 0, 0, 1], 3)
    assert column_heights(snapshot).tolist() == [3, 1, 2]
    assert lattice_density(snapshot, definition="below-surface") == pytest.approx(5 / 6)


def test_band_leaves_out_floor_and_surface_rows() -> None:
    # Width 5, height 20: margin ceil(0.1 * 20) = 2 rows at each end, band = rows 2..17.
    # Holes in rows 0, 1 and 18, 19 do not count; two holes inside the band do.
    holes = {(0, 0), (1, 1), (2, 18), (3, 18), (4, 19), (1, 5), (3, 12)}
    snapshot = block_with_holes(5, 20, holes)
    # Column 4 loses its top site, so h_min = 19 and the band is rows 2 .. 16.
    assert column_heights(snapshot).min() == 19
    assert lattice_density(snapshot) == pytest.approx((5 * 15 - 2) / (5 * 15))


def test_explicit_band_is_the_covered_area_fraction() -> None:
    holes = {(0, 0), (1, 1), (2, 18), (3, 18), (4, 19), (1, 5), (3, 12)}
    snapshot = block_with_holes(5, 20, holes)
    # Rows 2 .. 16 as the band (1.5, 16.5): the default band of the test above.
    assert lattice_density(snapshot, band=(1.5, 16.5)) == pytest.approx(lattice_density(snapshot))
    # Half rows count half: band (4.0, 6.0) covers half of row 4, row 5, half of row 6;
    # row 5 has one hole, so (2.5 + 4 + 2.5) / 10 of the area is covered.
    assert lattice_density(snapshot, band=(4.0, 6.0)) == pytest.approx(9 / 10)

    class Band:
        bottom, top = 4.0, 6.0

    assert lattice_density(snapshot, band=Band()) == pytest.approx(9 / 10)
    with pytest.raises(ValueError, match="above its bottom"):
        lattice_density(snapshot, band=(6.0, 4.0))
    with pytest.raises(ValueError, match="explicit band"):
        lattice_density(snapshot, definition="below-surface", band=(4.0, 6.0))


def test_bad_input() -> None:
    thin = lattice_snapshot([0, 1, 2], [0, 0, 0], 3)
    with pytest.raises(ValueError, match="band is empty"):
        lattice_density(thin)
    with pytest.raises(ValueError, match="definition"):
        lattice_density(thin, definition="bulk")
    with pytest.raises(ValueError, match="margin"):
        lattice_density(thin, margin=0.6)
    discs = Snapshot(
        x=np.array([0.5]),
        y=np.array([0.7]),
        radius=0.7,
        width=3.0,
        boundary="periodic",
        support_left=np.array([-1]),
        support_right=np.array([-1]),
        source="pseudo",
    )
    with pytest.raises(ValueError, match="lattice snapshot"):
        lattice_density(discs)
    with pytest.raises(ValueError, match="integers"):
        lattice_density(lattice_snapshot([0.5], [0.0], 3))
