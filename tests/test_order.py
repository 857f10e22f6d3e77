"""The bond-orientational order psi_6 on hand-placed discs with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from comparison.measure.order import bond_order, local_psi6
from engine_api import DEFAULT_RADIUS, SUPPORT_FLOOR, Geometry, InputError, Snapshot

R = DEFAULT_RADIUS
D = 2.0 * R
#: Floating-point rounding of sums of a few unit complex numbers.
EXACT = 1e-12


def discs(x, y, width, boundary="periodic", lattice=False, radius=R) -> Snapshot:
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    codes = np.full(x.size, SUPPORT_FLOOR)
    return Snapshot(x=x, y=y, radius=radius, width=width, boundary=boundary,
                    support_left=codes, support_right=codes, source="hand", lattice=lattice)


def triangular(columns: int, rows: int, x0: float = 0.0):
    """Touching discs in hexagonal rows from the floor up, every other row shifted by d/2."""
    x, y = [], []
    for row in range(rows):
        for column in range(columns):
            x.append(x0 + (column + 0.5 * (row % 2)) * D)
            y.append(R + row * D * math.sqrt(3.0) / 2.0)
    return np.array(x), np.array(y)


def test_a_disc_with_neighbours_at_hand_chosen_angles():
    centre = (10.0, 10.0)

    def psi_of_centre(angles_degrees):
        angles = np.radians(angles_degrees)
        x = np.concatenate([[centre[0]], centre[0] + D * np.cos(angles)])
        y = np.concatenate([[centre[1]], centre[1] + D * np.sin(angles)])
        return local_psi6(discs(x, y, 40.0))[0][0]

    # Three at 120 degrees: every 6 theta a multiple of 2 pi.
    assert psi_of_centre([0, 120, 240]) == pytest.approx(1.0, abs=EXACT)
    # Two 30 degrees apart: exp(0) + exp(i pi) = 0.
    assert abs(psi_of_centre([0, 30])) < EXACT
    # One at 15 degrees: exp(6 i pi/12) = i, the phase follows the bond.
    assert psi_of_centre([15]) == pytest.approx(1j, abs=EXACT)
    # Two at 0 and 90: (1 + exp(3 i pi)) / 2 = 0.
    assert abs(psi_of_centre([0, 90])) < EXACT


def test_hexagonal_patch_interior_is_perfectly_ordered_with_six_neighbours():
    columns, rows = 12, 8
    x, y = triangular(columns, rows)
    snapshot = discs(x, y, columns * D)  # a whole number of diameters: the rows close up
    psi6, neighbours = local_psi6(snapshot)
    row = np.rint((y - R) / (D * math.sqrt(3.0) / 2.0)).astype(int)
    interior = (row > 0) & (row < rows - 1)
    np.testing.assert_allclose(psi6[interior], 1.0, atol=EXACT)
    assert np.all(neighbours[interior] == 6)
    # The bottom and top rows: four neighbours, two in the row, two at +-60 (or 120) degrees.
    assert np.all(neighbours[~interior] == 4)
    np.testing.assert_allclose(np.abs(psi6[~interior]), 1.0, atol=EXACT)
    # The bulk band leaves out the floor row and the top row.
    order = bond_order(snapshot)
    assert order.n_band > 0 and np.all(interior[(y >= order.band_bottom) & (y < order.band_top)])
    assert order.mean_abs_psi6 == pytest.approx(1.0, abs=EXACT)
    assert order.global_psi6 == pytest.approx(1.0, abs=EXACT)
    assert order.six_neighbour_fraction == 1.0
    assert order.mean_neighbours == 6.0


def test_a_rotated_crystal_keeps_its_modulus_and_turns_its_phase_six_times():
    x, y = triangular(7, 7)
    angle = 0.1
    xr = 20.0 + x * math.cos(angle) - y * math.sin(angle)
    yr = 20.0 + x * math.sin(angle) + y * math.cos(angle)
    psi6, neighbours = local_psi6(discs(xr, yr, 80.0, boundary="walls"))
    six = neighbours == 6
    assert six.sum() == 5 * 5  # the interior of a 7 x 7 patch
    np.testing.assert_allclose(psi6[six], np.exp(6j * angle), atol=EXACT)


def test_square_lattice_has_no_hexagonal_order():
    side = 10
    x, y = np.meshgrid(np.arange(side) * D, R + np.arange(side) * D)
    snapshot = discs(x.ravel(), y.ravel(), side * D)
    psi6, neighbours = local_psi6(snapshot)
    bulk = (y.ravel() > R) & (y.ravel() < R + (side - 1) * D - 1e-9)
    # Four neighbours at 0, 90, 180, 270 degrees: exp(6 i k pi / 2) = +1, -1, +1, -1.
    assert np.all(neighbours[bulk] == 4)
    assert np.max(np.abs(psi6[bulk])) < EXACT
    order = bond_order(snapshot, band=(R + 0.5 * D, R + (side - 1.5) * D))
    assert order.mean_abs_psi6 < EXACT and order.six_neighbour_fraction == 0.0


def test_random_gas_has_random_bond_angles():
    rng = np.random.default_rng(7)
    width, height, count = 60.0, 60.0, 4000
    x, y = rng.uniform(0, width, count), rng.uniform(R, height, count)
    snapshot = discs(x, y, width)
    psi6, neighbours = local_psi6(snapshot)
    # Independent uniform bond angles: E |psi_6(j)|^2 = 1 / n_j for a disc with n_j
    # neighbours.  Discs near the top and bottom lose neighbours, not randomness.
    some = neighbours > 0
    expected = float(np.mean(1.0 / neighbours[some]))
    measured = float(np.mean(np.abs(psi6[some]) ** 2))
    # About 3700 discs with |psi_6|^2 of spread ~0.3: a standard error near 0.005.
    assert measured == pytest.approx(expected, abs=0.02)
    order = bond_order(snapshot, band=(10.0, 50.0))
    # The mean of ~2700 random phasors of modulus <= 1: |mean| of order 1/sqrt(2700) = 0.02.
    assert order.global_psi6 < 0.06
    assert order.mean_abs_psi6 < 0.7


def test_periodic_wrap_gives_the_same_order_as_the_unwrapped_patch():
    width = 30.0
    x, y = triangular(6, 6, x0=12.0)
    middle = local_psi6(discs(x, y, width))
    # The same patch shifted so that it straddles x = L (and x = 0).
    wrapped_x = np.mod(x - 15.0, width)
    assert wrapped_x.min() < 2.0 and wrapped_x.max() > width - 2.0
    across = local_psi6(discs(wrapped_x, y, width))
    np.testing.assert_allclose(across[0], middle[0], atol=EXACT)
    np.testing.assert_array_equal(across[1], middle[1])
    # With walls the two halves of the straddling patch do not see each other.
    walled = local_psi6(discs(wrapped_x, y, width, boundary="walls"))
    assert walled[1].sum() < middle[1].sum()


def test_geometry_and_snapshot_agree():
    x, y = triangular(10, 5)
    snapshot = discs(x, y, 10 * D)
    geometry = Geometry(x=x, y=y, radius=R, width=10 * D, boundary="periodic")
    assert bond_order(geometry) == bond_order(snapshot)
    assert set(bond_order(snapshot).to_dict()) == {
        "cutoff", "band_bottom", "band_top", "n_grains", "n_band", "mean_abs_psi6",
        "global_psi6", "six_neighbour_fraction", "mean_neighbours"}


@pytest.mark.parametrize("cutoff", [0.0, -1.0, float("nan"), "1.1", True])
def test_bad_cutoff_is_refused(cutoff):
    x, y = triangular(10, 5)
    with pytest.raises(InputError, match="cutoff"):
        local_psi6(discs(x, y, 10 * D), cutoff)


def test_lattice_a_narrow_bin_and_an_empty_band_are_refused():
    with pytest.raises(InputError, match="lattice"):
        local_psi6(discs([0.0, 1.0], [0.0, 0.0], 4.0, lattice=True, radius=0.5))
    with pytest.raises(InputError, match="too narrow"):
        local_psi6(discs([0.5], [R], 2.5))
    x, y = triangular(10, 5)
    with pytest.raises(InputError, match="no disc centre"):
        bond_order(discs(x, y, 10 * D), band=(100.0, 101.0))
    with pytest.raises(InputError, match="Snapshot"):
        local_psi6("not a snapshot")
