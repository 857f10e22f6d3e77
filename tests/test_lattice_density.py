"""Lattice density: both definitions on hand-built lattices with exact answers."""

from __future__ import annotations

import numpy as np
import pytest

from comparison.measure.lattice_density import column_heights, lattice_density
from comparison.measure.packing import Band, default_band, packing_fraction, profile_bulk
from engine_api import InputError, Snapshot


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


def test_band_leaves_out_the_floor_row_and_one_row_below_the_lowest_surface_point() -> None:
    # Width 5, height 20; column 4 loses its top site, so h_min = 19 and the
    # band is rows 1 .. 17 (the floor row 0 and row 18 = h_min - 1 are out).
    # Holes in rows 0, 18 and 19 do not count; the three inside the band do.
    holes = {(0, 0), (2, 18), (3, 18), (4, 19), (1, 1), (1, 5), (3, 12)}
    snapshot = block_with_holes(5, 20, holes)
    assert column_heights(snapshot).min() == 19
    assert default_band(snapshot) == Band(0.5, 17.5)
    assert lattice_density(snapshot) == pytest.approx((5 * 17 - 3) / (5 * 17))
    assert packing_fraction(snapshot) == lattice_density(snapshot)


def test_discs_and_sites_leave_out_the_same_layers() -> None:
    # A square stack of discs of diameter 2R and a full lattice block: both bands
    # start at the top of the floor layer and end one diameter below the surface.
    radius = 0.5 + 1e-9
    xs, ys = np.meshgrid(np.arange(0.5, 4.0), radius + 2 * radius * np.arange(10))
    discs = Snapshot(x=xs.ravel(), y=ys.ravel(), radius=radius, width=4.0,
                     boundary="periodic", support_left=np.full(40, -3),
                     support_right=np.full(40, -3), source="hand")
    band = default_band(discs)
    assert band.bottom == pytest.approx(2 * radius)           # one layer up
    assert band.top == pytest.approx(10 * 2 * radius - 2 * radius)  # one layer down
    sites = default_band(block_with_holes(4, 10, set()))
    assert (sites.bottom, sites.top) == (0.5, 8.5)             # rows 1 .. 8 of 0 .. 9
    assert band.height / (2 * radius) == pytest.approx(sites.height)


def test_profile_bulk_reads_the_middle_half() -> None:
    # Holes in rows 2 and 17 are inside the band but outside the middle half
    # (rows 5 .. 14: from -0.5 + 20/4 to -0.5 + 3 * 20/4, the floor at -0.5 and the
    # surface at 19.5); a hole in row 8 is inside both.
    holes = {(0, 2), (1, 2), (2, 17), (3, 8)}
    snapshot = block_with_holes(5, 20, holes)
    assert profile_bulk(snapshot) == pytest.approx(1 - 1 / (5 * 10))
    assert lattice_density(snapshot) == pytest.approx(1 - 4 / (5 * 18))


def test_explicit_band_is_the_covered_area_fraction() -> None:
    holes = {(0, 0), (1, 1), (2, 18), (3, 18), (4, 19), (1, 5), (3, 12)}
    snapshot = block_with_holes(5, 20, holes)
    # Rows 1 .. 17 as the band (0.5, 17.5): the default band of the test above.
    assert lattice_density(snapshot, band=(0.5, 17.5)) == pytest.approx(lattice_density(snapshot))
    # Half rows count half: band (4.0, 6.0) covers half of row 4, row 5, half of row 6;
    # row 5 has one hole, so (2.5 + 4 + 2.5) / 10 of the area is covered.
    assert lattice_density(snapshot, band=(4.0, 6.0)) == pytest.approx(9 / 10)

    class Band:
        bottom, top = 4.0, 6.0

    assert lattice_density(snapshot, band=Band()) == pytest.approx(9 / 10)
    with pytest.raises(InputError, match="above its bottom"):
        lattice_density(snapshot, band=(6.0, 4.0))
    with pytest.raises(InputError, match="explicit band"):
        lattice_density(snapshot, definition="below-surface", band=(4.0, 6.0))


def test_bad_input() -> None:
    thin = lattice_snapshot([0, 1, 2], [0, 0, 0], 3)
    with pytest.raises(InputError, match="band is empty"):
        lattice_density(thin)
    with pytest.raises(InputError, match="definition"):
        lattice_density(thin, definition="bulk")
    with pytest.raises(InputError, match="too low"):
        profile_bulk(thin)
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
    with pytest.raises(InputError, match="lattice snapshot"):
        lattice_density(discs)
    with pytest.raises(InputError, match="integers"):
        lattice_density(lattice_snapshot([0.5], [0.0], 3))
