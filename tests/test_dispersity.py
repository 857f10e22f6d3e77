"""Size dispersity: per-grain radii in snapshots, in the measurements and in both references."""

from __future__ import annotations

import math

import numpy as np
import pytest

from comparison.measure.arches import effective_supports
from comparison.measure.order import local_psi6
from comparison.measure.packing import Band, default_band, packing_fraction
from comparison.runs.io import read_npz, read_snapshot, write_snapshot
from comparison.runs.xyz import extxyz_text
from engine_api import DEFAULT_RADIUS, SUPPORT_FLOOR, SUPPORT_NONE, InputError, Snapshot
from pseudo.discs import DiscPile
from reference.dispersity import BIDISPERSE_RATIO, draw_radii, infer_dispersity, radius_range
from reference.lammps import LammpsPile
from reference.pile import RigidPile

R = DEFAULT_RADIUS


def _snapshot(x, y, radii, *, width=10.0, boundary="periodic", radius=1.0, left=None,
              right=None) -> Snapshot:
    n = len(x)
    return Snapshot(x=x, y=y, radius=radius, width=width, boundary=boundary,
                    support_left=[SUPPORT_NONE] * n if left is None else left,
                    support_right=[SUPPORT_NONE] * n if right is None else right,
                    source="by hand", radii=radii)


def _segment(radius: float, height: float) -> float:
    """Area of the cap of a disc of ``radius`` cut off at ``height`` from its edge."""
    half_angle = math.acos((radius - height) / radius)
    return radius**2 * (half_angle - math.sin(half_angle) * math.cos(half_angle))


def test_band_packing_fraction_of_hand_placed_dispersed_discs_equals_a_hand_computation():
    band = Band(1.5, 5.0)
    snapshot = _snapshot(
        x=[1.0, 3.0, 5.0, 7.0, 9.0],
        # Whole in the band; centre on the top line; centre on the bottom line;
        # wholly below; a cap of height r/2 reaching below the top line.
        y=[3.0, 5.0, 1.5, 0.5, 5.6],
        radii=[1.0, 0.5, 0.8, 0.6, 1.2],
    )
    inside = (math.pi * 1.0**2 + 0.5 * math.pi * 0.5**2 + 0.5 * math.pi * 0.8**2 + 0.0
              + _segment(1.2, 0.6))
    # The cap of height r/2 is r^2 (pi/3 - sqrt(3)/4): the segment formula checked by hand.
    assert _segment(1.2, 0.6) == pytest.approx(1.44 * (math.pi / 3 - math.sqrt(3) / 4), rel=1e-12)
    assert packing_fraction(snapshot, band) == pytest.approx(inside / (10.0 * 3.5), rel=1e-12)
    # With one radius for all the same discs would give another answer: the radii are used.
    mono = _snapshot(x=snapshot.x, y=snapshot.y, radii=None)
    assert packing_fraction(mono, band) != pytest.approx(packing_fraction(snapshot, band))


def test_default_band_of_a_dispersed_pile_uses_the_largest_diameter_at_both_ends():
    # Ten rows of discs r = 0.5 on a square lattice (surface flat at y = 10),
    # one of them inside replaced by a disc of r = 1: the band runs from the top
    # of the largest floor-resting disc, 2 r_max = 2, to 10 - 2 r_max = 8.
    column, row = np.meshgrid(np.arange(10), np.arange(10))
    x, y = column.ravel() + 0.5, row.ravel() + 0.5
    radii = np.full(100, 0.5)
    assert default_band(_snapshot(x=x, y=y, radii=radii.copy(), radius=0.5)) == Band(1.0, 9.0)
    radii[55] = 1.0
    assert default_band(_snapshot(x=x, y=y, radii=radii, radius=0.5)) == Band(2.0, 8.0)


def test_psi6_counts_neighbours_within_the_cutoff_of_their_own_pair():
    # A large disc r = 1.2 ringed by six r = 0.8 at 2.0 (touching), plus two
    # small discs r = 0.3 at 0.9 from each other (1.5 contact distances: no
    # neighbours, though within 1.1 x the largest contact distance).
    angles = np.arange(6) * np.pi / 3
    x = np.concatenate([[10.0], 10.0 + 2.0 * np.cos(angles), [2.0, 2.9]])
    y = np.concatenate([[10.0], 10.0 + 2.0 * np.sin(angles), [10.0, 10.0]])
    radii = np.concatenate([[1.2], np.full(6, 0.8), [0.3, 0.3]])
    snapshot = _snapshot(x=x, y=y, radii=radii, width=30.0, boundary="walls")
    psi6, neighbours = local_psi6(snapshot)
    assert neighbours[0] == 6 and abs(psi6[0]) == pytest.approx(1.0, abs=1e-12)
    assert list(neighbours[7:]) == [0, 0]


def test_blocked_roll_contact_is_at_the_sum_of_the_radii():
    # Disc 2 (r = 1) rests on floor disc 0 (r = 0.5) on its left, its centre at
    # 70 degrees from it; disc 1 lies 1.5 away to its lower right, in the way
    # of its roll.  With r_1 = 0.5 they touch (1.5 = r_1 + r_2); with r_1 = 0.3
    # there is a gap of 0.2 and nothing blocks the roll.
    up, down = math.radians(70.0), math.radians(-20.0)
    x2, y2 = 5.0 + 1.5 * math.cos(up), 0.5 + 1.5 * math.sin(up)
    x = [5.0, x2 + 1.5 * math.cos(down), x2]
    y = [0.5, y2 + 1.5 * math.sin(down), y2]
    supports = {"left": [SUPPORT_FLOOR, SUPPORT_NONE, 0],
                "right": [SUPPORT_FLOOR, SUPPORT_NONE, SUPPORT_NONE]}
    touching = _snapshot(x=x, y=y, radii=[0.5, 0.5, 1.0], width=30.0, boundary="walls",
                         **supports)
    assert effective_supports(touching)[1][2] == 1
    apart = _snapshot(x=x, y=y, radii=[0.5, 0.3, 1.0], width=30.0, boundary="walls",
                      **supports)
    assert effective_supports(apart)[1][2] == SUPPORT_NONE


def test_snapshot_files_gain_radii_only_when_dispersed(tmp_path):
    mono = _snapshot(x=[1.0, 3.0], y=[1.0, 1.0], radii=None)
    write_snapshot(tmp_path / "mono.npz", mono)
    assert "radii" not in read_npz(tmp_path / "mono.npz")
    again = read_snapshot(tmp_path / "mono.npz")
    assert again.radii is None and not again.dispersed
    np.testing.assert_array_equal(again.grain_radii(), [1.0, 1.0])
    dispersed = _snapshot(x=[1.0, 3.0], y=[1.0, 1.0], radii=[0.9, 1.1])
    write_snapshot(tmp_path / "dispersed.npz", dispersed)
    back = read_snapshot(tmp_path / "dispersed.npz")
    np.testing.assert_array_equal(back.radii, [0.9, 1.1])
    assert back.dispersed


@pytest.mark.parametrize(("radii", "message"), [([1.0], "length 2"), ([1.0, -1.0], "positive"),
                                               ([1.0, np.nan], "positive")])
def test_bad_radii_are_refused(radii, message):
    with pytest.raises(InputError, match=message):
        _snapshot(x=[1.0, 3.0], y=[1.0, 1.0], radii=radii)


def test_extxyz_writes_each_grains_radius():
    text = extxyz_text(_snapshot(x=[1.0, 3.0], y=[1.0, 1.5], radii=[0.9, 1.25]))
    rows = [line.split() for line in text.splitlines()[2:]]
    assert [row[4] for row in rows] == ["0.9", "1.25"]
    assert 'Lattice="10 0 0 0 4 0 0 0 1"' in text  # top: 1.5 + 2 x 1.25


def test_the_pseudo_dynamics_refuses_a_dispersed_snapshot():
    snapshot = _snapshot(x=[1.0, 3.0], y=[R, R], radii=[R, 1.05 * R], radius=R,
                         left=[SUPPORT_FLOOR] * 2, right=[SUPPORT_FLOOR] * 2)
    with pytest.raises(InputError, match="several radii"):
        DiscPile.from_snapshot(snapshot)


def test_radius_distributions_keep_the_mean_radius():
    rng = np.random.default_rng(5)
    bidisperse = draw_radii("bidisperse", 101, 1.0, rng)
    small, large = radius_range("bidisperse", 1.0)
    assert large / small == pytest.approx(BIDISPERSE_RATIO, rel=1e-15)
    assert (small + large) / 2 == pytest.approx(1.0, rel=1e-15)
    assert np.sum(bidisperse == large) == 50 and np.sum(bidisperse == small) == 51
    uniform = draw_radii("uniform", 20000, 1.0, rng)
    assert uniform.min() >= 0.9 and uniform.max() <= 1.1
    # Mean of 20000 uniform draws on [0.9, 1.1]: standard error 0.2 / sqrt(12 * 20000).
    assert abs(uniform.mean() - 1.0) < 5 * 0.2 / math.sqrt(12 * 20000)
    assert draw_radii("none", 10, 1.0, rng) is None
    assert infer_dispersity(bidisperse, 1.0) == "bidisperse"
    assert infer_dispersity(uniform, 1.0) == "uniform"
    with pytest.raises(InputError, match="fit no dispersity"):
        infer_dispersity(np.array([0.5, 1.0]), 1.0)


def _lammps_bytes(seed: int, dispersity: str):
    with LammpsPile.deposit(grains=50, width=9, rng=seed, dispersity=dispersity) as pile:
        event = pile.avalanche()
        snapshot = pile.snapshot()
        overlap = pile.max_overlap()
    return ((event.removed, event.size, event.lifetime),
            snapshot.x.tobytes() + snapshot.y.tobytes() + snapshot.radii.tobytes(),
            snapshot, overlap)


def test_a_dispersed_lammps_pour_is_reproducible_and_has_the_requested_radii():
    first, second = _lammps_bytes(4, "bidisperse"), _lammps_bytes(4, "bidisperse")
    assert first[:2] == second[:2]
    snapshot = first[2]
    small, large = radius_range("bidisperse", R)
    np.testing.assert_array_equal(np.sort(snapshot.radii), [small] * 25 + [large] * 25)
    assert first[3] < 0.01
    # Frozen floor discs sit at their own radius.
    on_floor = snapshot.support_left == SUPPORT_FLOOR
    np.testing.assert_array_equal(snapshot.y[on_floor], snapshot.radii[on_floor])
    uniform = _lammps_bytes(4, "uniform")[2]
    low, high = radius_range("uniform", R)
    assert uniform.radii.min() >= low and uniform.radii.max() <= high
    assert np.unique(uniform.radii).size == 50


def test_a_dispersed_lammps_checkpoint_continues_bit_for_bit():
    with LammpsPile.deposit(grains=40, width=9, rng=2, dispersity="uniform") as pile:
        state = pile.checkpoint()
        expected = pile.avalanche()
        final = pile.snapshot()
    with LammpsPile.from_checkpoint(state) as restored:
        got = restored.avalanche()
        again = restored.snapshot()
    assert (got.removed, got.size, got.lifetime) == (expected.removed, expected.size,
                                                     expected.lifetime)
    assert again.x.tobytes() == final.x.tobytes()
    assert again.radii.tobytes() == final.radii.tobytes()


def test_a_dispersed_pymunk_pour_is_reproducible_and_resumes_bit_for_bit():
    def pour(seed):
        return RigidPile.deposit(grains=40, width=10.0, rng=seed, pour="rain",
                                 dispersity="bidisperse")

    pile, twin = pour(6), pour(6)
    snapshot = pile.snapshot()
    assert snapshot.x.tobytes() == twin.snapshot().x.tobytes()
    small, large = radius_range("bidisperse", R)
    np.testing.assert_array_equal(np.sort(snapshot.radii), [small] * 20 + [large] * 20)
    on_floor = snapshot.support_left == SUPPORT_FLOOR
    np.testing.assert_array_equal(snapshot.y[on_floor], snapshot.radii[on_floor])
    state = pile.checkpoint()
    expected = pile.avalanche()
    got = RigidPile.from_checkpoint(state).avalanche()
    assert (got.removed, got.size, got.lifetime) == (expected.removed, expected.size,
                                                     expected.lifetime)


def test_references_start_from_a_dispersed_snapshot_and_keep_its_radii():
    with LammpsPile.deposit(grains=30, width=9, rng=1, dispersity="bidisperse") as pile:
        snapshot = pile.snapshot()
    with LammpsPile.from_snapshot(snapshot, rng=0) as again:
        np.testing.assert_array_equal(again.snapshot().radii, snapshot.radii)
        assert again.params.dispersity == "bidisperse"
