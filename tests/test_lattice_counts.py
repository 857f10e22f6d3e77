"""The lattice's grains per row and column heights, kept move by move, and the packing
fraction read from them: equal to the O(N) measurement from the sites, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from comparison.measure.packing import (
    lattice_band_fraction,
    lattice_packing_fraction,
    packing_fraction,
)
from engine_api import InputError
from pseudo.lattice import LatticePile

#: Every (update_order, examine) pair the engine accepts.
DYNAMICS = [(order, "neighbours") for order in ("random", "sweep", "sweep-down", "parallel",
                                                 "queue")] + [
    (order, "all") for order in ("random", "sweep", "sweep-down", "parallel")]


def counts_from_sites(pile: LatticePile) -> tuple[np.ndarray, np.ndarray]:
    """Grains per row and column heights recounted from the sites (O(N))."""
    x, y = pile.sites()
    rows = np.bincount(y, minlength=int(y.max()) + 2)
    heights = np.zeros(pile.width, dtype=np.int64)
    np.maximum.at(heights, x, y + 1)
    return rows, heights


def band_fraction_from_sites(pile: LatticePile) -> float | None:
    """``packing_fraction`` of the sites, or None when the pile is too low for a band."""
    try:
        return packing_fraction(pile.geometry())
    except InputError:
        return None


def band_fraction_from_counts(pile: LatticePile) -> float | None:
    try:
        return lattice_packing_fraction(*pile.site_counts())
    except InputError:
        return None


def surface_from_sites(pile: LatticePile) -> np.ndarray:
    """The top grain of every non-empty column, as a mask, from the sites (O(N))."""
    x, y = pile.sites()
    mask = np.zeros(x.shape[0], dtype=bool)
    for column in np.unique(x):
        in_column = np.flatnonzero(x == column)
        mask[in_column[np.argmax(y[in_column])]] = True
    return mask


def assert_counts_match(pile: LatticePile) -> None:
    rows, heights = pile.site_counts()
    expected_rows, expected_heights = counts_from_sites(pile)
    assert np.array_equal(heights, expected_heights)
    assert np.array_equal(rows[: expected_rows.shape[0]], expected_rows)
    assert not rows[expected_rows.shape[0]:].any()
    assert band_fraction_from_counts(pile) == band_fraction_from_sites(pile)
    lowest = int(expected_heights.min())
    assert pile.band_counts() == (lowest, int(expected_rows[1:max(lowest - 1, 1)].sum()))
    np.testing.assert_array_equal(pile.surface_mask(), surface_from_sites(pile))


def test_hand_placed_pile_counts_and_band():
    # Width 4.  Rows 0-4 (x marks a grain):
    #   row 4:  x . . .
    #   row 3:  x x x x
    #   row 2:  x . x x
    #   row 1:  x x . x
    #   row 0:  x x x x
    # Heights 5, 4, 4, 4: h_min = 4, so the band is rows 1 and 2 (the floor row and
    # one row under the lowest surface point are left out): 6 grains of 8 sites.
    sites = [(x, 0) for x in range(4)] + [(0, 1), (1, 1), (3, 1), (0, 2), (2, 2), (3, 2)]
    sites += [(x, 3) for x in range(4)] + [(0, 4)]
    x, y = np.array(sites).T
    pile = LatticePile.from_sites(x, y, width=4)
    rows, heights = pile.site_counts()
    assert heights.tolist() == [5, 4, 4, 4]
    assert rows[:6].tolist() == [4, 3, 3, 4, 1, 0]
    assert lattice_packing_fraction(rows, heights) == 6 / 8
    assert packing_fraction(pile.geometry()) == 6 / 8
    assert pile.band_counts() == (4, 6)
    assert lattice_band_fraction(*pile.band_counts(), 4) == 6 / 8
    # Seen from above: the grain in row 4 of column 0 (the last placed, 14) and those in
    # row 3 of columns 1-3 (11, 12, 13).
    assert np.flatnonzero(pile.surface_mask()).tolist() == [11, 12, 13, 14]


def test_a_pile_too_low_for_a_band_is_refused_by_both():
    # Heights 2, 2, 1: h_min = 1 leaves no row between the floor row and the surface.
    pile = LatticePile.from_sites([0, 0, 1, 1, 2], [0, 1, 0, 1, 0], width=3)
    with pytest.raises(InputError, match="too low"):
        lattice_packing_fraction(*pile.site_counts())
    with pytest.raises(InputError, match="too low"):
        packing_fraction(pile.geometry())
    with pytest.raises(InputError, match="too low"):
        lattice_band_fraction(*pile.band_counts(), 3)


def test_counts_follow_a_hand_placed_fall_and_roll():
    # A grain at (1, 3) over two vacant rows falls to (1, 1), onto the grain at (1, 0)...
    # then nothing else can move; column 1 goes from height 4 to height 2.
    pile = LatticePile.from_sites([0, 1, 2, 1], [0, 0, 0, 3], width=5, model="B")
    assert pile.site_counts()[1].tolist() == [1, 4, 1, 0, 0]
    event = pile.relax()
    assert event.size == 2
    assert pile.sites()[1].tolist() == [0, 0, 0, 1]
    rows, heights = pile.site_counts()
    assert heights.tolist() == [1, 2, 1, 0, 0]
    assert rows[:4].tolist() == [3, 1, 0, 0]
    # A grain on top of (1, 1) rolls down to a side whose L/LD pair is vacant.
    pile = LatticePile.from_sites([0, 1, 2, 1], [0, 0, 0, 1], width=5, model="A")
    pile.relax()
    assert_counts_match(pile)


@pytest.mark.parametrize(("order", "examine"), DYNAMICS)
@pytest.mark.parametrize("model", ["A", "B"])
@pytest.mark.parametrize(("removal", "deposition"),
                         [("floor", "model"), ("column", "restructuring"), ("floor", "rules-a")])
def test_counts_equal_the_sites_after_every_event(model, order, examine, removal, deposition):
    pile = LatticePile.deposit(grains=150, width=10, rng=5, model=model, update_order=order,
                               examine=examine, removal=removal, deposition=deposition)
    assert_counts_match(pile)
    fractions = []
    for _ in range(150):
        pile.avalanche()
        assert_counts_match(pile)
        fractions.append(band_fraction_from_counts(pile))
    # The band moved with the pile: the check compared more than one value.
    assert len(set(fractions)) > 1
    pile.avalanches(200)
    assert_counts_match(pile)


@pytest.mark.parametrize(("order", "examine"), DYNAMICS)
def test_counts_equal_the_sites_after_relaxing_a_hand_built_pile(order, examine):
    rng = np.random.default_rng(8)
    # A random scatter of grains in a 12 x 30 box, most of them unsupported.
    sites = rng.choice(12 * 30, size=150, replace=False)
    pile = LatticePile.from_sites(sites % 12, sites // 12, width=12, rng=1, update_order=order,
                                  examine=examine)
    event = pile.relax()
    assert event.size > 0
    assert pile.unstable_count() == 0
    assert_counts_match(pile)
