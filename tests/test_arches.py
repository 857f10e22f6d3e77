"""Arches on hand-built packings with known answers, for discs and for the lattice."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.axes import Axes

from comparison.measure.arches import arch_statistics, arches, effective_supports, lattice_holders
from comparison.report.plots import plot_arches
from engine_api import SUPPORT_FLOOR, SUPPORT_NONE, SUPPORT_WALL, Snapshot

F = SUPPORT_FLOOR
R = 1.0 / np.sqrt(2.0) + 1e-6


def discs(x, y, left, right, *, width=20.0, boundary="periodic"):
    return Snapshot(x=x, y=y, radius=R, width=width, boundary=boundary,
                    support_left=left, support_right=right, source="hand")


def lattice(sites, *, width=10, boundary="periodic"):
    sites = np.asarray(sites, dtype=np.float64).reshape(-1, 2)
    n = len(sites)
    none = np.full(n, SUPPORT_NONE)
    return Snapshot(x=sites[:, 0], y=sites[:, 1], radius=0.5, width=width, boundary=boundary,
                    support_left=none, support_right=none, source="hand", lattice=True)


def as_sets(groups):
    return sorted(tuple(int(i) for i in g) for g in groups)


# ---------------------------------------------------------------- discs


def three_grain_arch():
    """Grains 0 and 4 on the floor, 1-2-3 a bridge over the hole between them.

    Grain 1 rests on 0 and 2, grain 2 on 1 and 3, grain 3 on 2 and 4: the
    pairs (1, 2) and (2, 3) are mutually stable, (0, 1) and (3, 4) are not
    (0 and 4 rest on the floor).  Positions only matter for the span.
    """
    x = np.array([1.0, 2.2, 3.5, 4.8, 6.0])
    y = np.array([R, 2.0, 2.6, 2.0, R])
    left = np.array([F, 0, 1, 2, F])
    right = np.array([F, 2, 3, 4, F])
    return discs(x, y, left, right)


def test_three_grain_arch_over_a_hole():
    snap = three_grain_arch()
    assert as_sets(arches(snap)) == [(1, 2, 3)]
    stats = arch_statistics(snap)
    assert stats.n_arches == 1
    assert stats.sizes.tolist() == [3]
    assert stats.grains_in_arches == 3
    assert stats.fraction_in_arches == pytest.approx(3 / 5)
    assert stats.spans.tolist() == pytest.approx([4.8 - 2.2])
    assert stats.size_values.tolist() == [3]
    assert stats.size_counts.tolist() == [1]


def test_two_separate_arches():
    # Arch A: 1-2 (a pair); arch B: 5-6-7.  Grain 8 rests on 7 and the floor
    # but 7 rests on 6 and 9, so (7, 8) is not mutual.
    x = np.array([0.0, 1.0, 2.0, 3.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0])
    y = np.full(10, 3.0)
    left = np.array([F, 0, 1, F, F, 4, 5, 6, 7, F])
    right = np.array([F, 2, 3, F, F, 6, 7, 9, F, F])
    snap = discs(x, y, left, right)
    assert as_sets(arches(snap)) == [(1, 2), (5, 6, 7)]
    stats = arch_statistics(snap)
    assert stats.n_arches == 2
    assert stats.sizes.tolist() == [2, 3]
    assert stats.spans.tolist() == pytest.approx([1.0, 2.0])
    assert stats.size_values.tolist() == [2, 3]
    assert stats.size_counts.tolist() == [1, 1]
    assert stats.fraction_in_arches == pytest.approx(0.5)
    assert stats.mean_size == pytest.approx(2.5)
    assert stats.max_size == 3


def test_chain_that_is_not_mutually_stable_is_no_arch():
    # A staircase: each grain rests on its left neighbour and on the floor
    # or a wall; no grain is supported by a grain it supports.
    x = np.arange(5.0)
    y = 1.0 + np.arange(5.0)
    left = np.array([F, 0, 1, 2, 3])
    right = np.array([F, SUPPORT_WALL, F, SUPPORT_NONE, F])
    snap = discs(x, y, left, right)
    assert arches(snap) == []
    stats = arch_statistics(snap)
    assert stats.n_arches == 0
    assert stats.fraction_in_arches == 0.0
    assert np.isnan(stats.mean_size)
    assert stats.max_size == 0


def test_one_sided_support_is_not_mutual():
    # 1 rests on 2 but 2 rests on 3 and 4: 1 -> 2 without 2 -> 1.
    x = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    y = np.array([R, 2.0, 3.0, R, R])
    left = np.array([F, 0, 3, F, F])
    right = np.array([F, 2, 4, F, F])
    assert arches(discs(x, y, left, right)) == []


def test_arch_across_the_periodic_boundary():
    # Bin of width 20: grains at x = 19.0, 19.9 and 0.8 form one chain across x = 0.
    x = np.array([18.0, 19.0, 19.9, 0.8, 1.8])
    y = np.array([R, 2.0, 2.5, 2.0, R])
    left = np.array([F, 0, 1, 2, F])
    right = np.array([F, 2, 3, 4, F])
    stats = arch_statistics(discs(x, y, left, right, width=20.0))
    assert as_sets(arches(discs(x, y, left, right, width=20.0))) == [(1, 2, 3)]
    # Unwrapped: 19.0 to 20.8, span 1.8, not the 18.2 of the raw coordinates.
    assert stats.spans.tolist() == pytest.approx([1.8])
    # With walls the same coordinates are far apart: the raw extent.
    walls = arch_statistics(discs(x, y, left, right, width=20.0, boundary="walls"))
    assert walls.spans.tolist() == pytest.approx([19.9 - 0.8])


def test_ring_round_the_whole_bin_spans_the_width():
    # Four grains each resting on both neighbours round a bin of width 4.
    x = np.array([0.5, 1.5, 2.5, 3.5])
    y = np.full(4, 3.0)
    left = np.array([3, 0, 1, 2])
    right = np.array([1, 2, 3, 0])
    stats = arch_statistics(discs(x, y, left, right, width=4.0))
    assert stats.sizes.tolist() == [4]
    assert stats.spans.tolist() == pytest.approx([4.0])


def test_bad_support_index_is_rejected():
    x = np.array([0.0, 1.0])
    with pytest.raises(ValueError, match="support_left"):
        arches(discs(x, x, np.array([F, 5]), np.array([F, F])))


# ---------------------------------------------------------------- lattice


def filled_rows(width, rows):
    return [(i, j) for j in range(rows) for i in range(width)]


def test_lattice_triangular_arch_over_a_void():
    # Floor row (y = 0) with a gap at x = 1..3 under a triangle (1,1), (2,2), (3,1).
    sites = [(0, 0), (4, 0), (1, 1), (2, 2), (3, 1)]
    snap = lattice(sites, width=10)
    held, holder = lattice_holders(snap)
    links = sorted(zip(held.tolist(), holder.tolist(), strict=True))
    # (1,1) = grain 2 held by (0,0) = 0 and (2,2) = 3; (3,1) = 4 held by 3 and (4,0) = 1.
    assert links == [(2, 0), (2, 3), (4, 1), (4, 3)]
    assert as_sets(arches(snap)) == [(0, 1, 2, 3, 4)]
    stats = arch_statistics(snap)
    assert stats.sizes.tolist() == [5]
    assert stats.spans.tolist() == [4.0]
    assert stats.fraction_in_arches == 1.0


def test_lattice_three_grain_arch():
    # (1,1) over the vacant (1,0), held by LD (0,0) and RU (2,2), with R (2,1)
    # and RD (2,0) vacant.  (2,2) rests on (1,1) and (3,1): a holder, not held.
    snap = lattice([(0, 0), (1, 1), (2, 2), (3, 2), (3, 1), (3, 0)], width=10)
    assert as_sets(arches(snap)) == [(0, 1, 2)]
    stats = arch_statistics(snap)
    assert stats.fraction_in_arches == pytest.approx(3 / 6)
    assert stats.spans.tolist() == [2.0]
    assert stats.definition == "lattice: diagonal holders"


def test_lattice_grain_resting_on_a_side_neighbour_or_both_lower_diagonals_is_no_arch():
    # Stable in model B as well, so not an arch: (1,1) over a vacant (1,0) with
    # LD and RU occupied but also R (2,1) ...
    assert arches(lattice([(0, 0), (1, 1), (2, 2), (2, 1), (2, 0)], width=10)) == []
    # ... or also RD (2,0): it sits on both lower diagonals over a one-site hole.
    assert arches(lattice([(0, 0), (2, 0), (1, 1), (2, 2), (2, 1)], width=10)) == []


def test_lattice_two_separate_arches():
    left_arch = [(0, 0), (1, 1), (2, 2)]  # held by LD and RU
    right_arch = [(6, 2), (7, 1), (8, 0)]  # (7,1) held by LU (6,2) and RD (8,0)
    snap = lattice(left_arch + right_arch, width=12, boundary="walls")
    assert as_sets(arches(snap)) == [(0, 1, 2), (3, 4, 5)]
    stats = arch_statistics(snap)
    assert stats.n_arches == 2
    assert stats.size_values.tolist() == [3]
    assert stats.size_counts.tolist() == [2]


def test_lattice_dense_block_and_diagonal_without_holders_have_no_arch():
    # A full block: every D is occupied, so nothing is held.
    assert arches(lattice(filled_rows(6, 4), width=6)) == []
    # A diagonal staircase over vacant sites but held on one side only:
    # (1,1) has LD (0,0) but neither RU (2,2) nor the LU-RD pair.
    assert arches(lattice([(0, 0), (1, 1), (3, 0)], width=10)) == []
    # D occupied: (1,1) sits on (1,0) even though LD and RU are present.
    assert arches(lattice([(0, 0), (1, 0), (1, 1), (2, 2), (2, 1), (2, 0)], width=10)) == []


def test_lattice_arch_across_the_periodic_boundary():
    # Width 6: (0,1) held by LD (5,0) (wrapped) and RU (1,2); R (1,1), RD (1,0) vacant.
    sites = [(5, 0), (0, 1), (1, 2), (2, 1), (2, 0)]
    snap = lattice(sites, width=6)
    assert as_sets(arches(snap)) == [(0, 1, 2)]
    assert arch_statistics(snap).spans.tolist() == [2.0]
    # With walls, (5,0) is not the LD of (0,1): no arch.
    assert arches(lattice(sites, width=6, boundary="walls")) == []


def test_lattice_bottom_row_is_never_held():
    # (1,0) rests on the floor; the "holders" (0,-1) do not exist.
    assert arches(lattice([(0, 1), (1, 0), (2, 1)], width=10)) == []


def test_lattice_rejects_bad_sites():
    with pytest.raises(ValueError, match="same site"):
        arches(lattice([(1, 1), (1, 1)], width=4))
    with pytest.raises(ValueError, match="integers"):
        arches(lattice([(0.5, 1)], width=4))
    with pytest.raises(ValueError, match=r"lattice x"):
        arches(lattice([(4, 1)], width=4))


def test_arch_statistics_agrees_with_arches_on_a_random_lattice():
    # Cross-check the vectorised statistics with the list of arches.
    rng = np.random.default_rng(3)
    occupied = rng.random((30, 40)) < 0.6
    rows, cols = np.nonzero(occupied)
    snap = lattice(np.column_stack([cols, rows]), width=40)
    groups = arches(snap)
    stats = arch_statistics(snap)
    assert stats.n_arches == len(groups) > 0
    assert stats.sizes.tolist() == [len(g) for g in groups]
    assert stats.grains_in_arches == sum(len(g) for g in groups)
    assert np.all(stats.spans >= 2.0)
    assert np.all(stats.spans <= 40)


def test_plot_arches_draws_discs_and_lattice_sites():
    ax = plot_arches(three_grain_arch())
    assert isinstance(ax, Axes)
    assert ax.get_title() == "hand: 1 arches"
    # One collection of discs, one of arch links (two links: 1-2 and 2-3).
    assert len(ax.collections) == 2
    assert len(ax.collections[1].get_segments()) == 2
    assert ax.get_xlabel().startswith("x")
    lattice_ax = plot_arches(lattice([(0, 0), (4, 0), (1, 1), (2, 2), (3, 1)], width=10))
    assert lattice_ax.get_title() == "hand: 1 arches"
    # Grain colours: the five arch grains are not the grey of free grains.
    colours = lattice_ax.collections[0].get_facecolors()
    assert len(colours) == 5
    assert not np.allclose(colours[:, :3], 0.85)


def blocked_roll_pair():
    """Grain 1 rests on grain 0 (below-left) and has no recorded right support.

    Its roll to the right over 0 is blocked by grain 2, touching it 20 degrees
    above its centre line; grain 2 rests on 1 (below-left) and on 3 (below-right).
    Positions are at exact contact, so the contacts are found geometrically.
    """
    d = 2.0 * R
    p0 = np.array([0.0, R])
    p1 = p0 + d * np.array([np.cos(np.pi / 3), np.sin(np.pi / 3)])
    p2 = p1 + d * np.array([np.cos(np.radians(20)), np.sin(np.radians(20))])
    p3 = p2 + d * np.array([np.cos(-np.pi / 3), np.sin(-np.pi / 3)])
    xy = np.array([p0, p1, p2, p3]) + np.array([5.0, 0.0])
    left = np.array([F, 0, 1, F])
    right = np.array([F, SUPPORT_NONE, 3, F])
    return discs(xy[:, 0], xy[:, 1], left, right)


def test_blocked_roll_makes_a_mutually_stable_pair():
    snap = blocked_roll_pair()
    left, right = effective_supports(snap)
    assert right.tolist() == [F, 2, 3, F]
    assert left.tolist() == snap.support_left.tolist()
    assert as_sets(arches(snap)) == [(1, 2)]
    stats = arch_statistics(snap)
    assert stats.definition == "discs: mutual stability, blocked rolls"
    assert stats.spans.tolist() == pytest.approx([2 * R * np.cos(np.radians(20))])
    # With the supports as recorded, 2 rests on 1 but not 1 on 2: no arch.
    assert arches(snap, blocked_rolls=False) == []
    assert arch_statistics(snap, blocked_rolls=False).definition.endswith("recorded supports")


def test_blocked_roll_across_the_periodic_boundary():
    base = blocked_roll_pair()
    # Shift so that the pair straddles x = 0 of a bin 8 wide.
    x = np.mod(base.x - base.x[1] - 0.5, 8.0)
    snap = discs(x, base.y, base.support_left, base.support_right, width=8.0)
    assert as_sets(arches(snap)) == [(1, 2)]


def test_a_contact_not_in_the_way_of_the_roll_does_not_block():
    base = blocked_roll_pair()
    # Move grain 2 to touch 1 along the roll's radius (straight out from 0 through 1):
    # the roll turns away from it, so it does not block.
    p0 = np.array([base.x[0], base.y[0]])
    p1 = np.array([base.x[1], base.y[1]])
    p2 = p1 + (p1 - p0)
    x = base.x.copy()
    y = base.y.copy()
    x[2], y[2] = p2
    x[3], y[3] = p2 + np.array([10.0, 0.0])
    snap = discs(x, y, base.support_left, base.support_right)
    _, right = effective_supports(snap)
    assert right[1] == SUPPORT_NONE
    assert arches(snap) == []


def test_lattice_model_b_piles_have_no_arches_and_model_a_piles_do():
    # Model B drops every grain whose upper diagonal alone holds one side, so by
    # the definition here its piles at rest never hold an arch; model A keeps them.
    from pseudo.lattice import LatticePile

    found = {}
    for model in ("A", "B"):
        pile = LatticePile.deposit(grains=150, width=12, rng=3, model=model)
        assert arch_statistics(pile.snapshot()).n_arches == 0  # deposits: no arches
        total = 0
        for _ in range(6):
            for _ in range(50):
                pile.avalanche()
            total += arch_statistics(pile.snapshot()).n_arches
        found[model] = total
    assert found["B"] == 0
    assert found["A"] > 0


def test_the_touching_disc_blocks_not_a_near_one_further_along_the_roll():
    base = blocked_roll_pair()
    p0 = np.array([base.x[0], base.y[0]])
    p1 = np.array([base.x[1], base.y[1]])
    radial = (p1 - p0) / np.linalg.norm(p1 - p0)
    tangent = np.array([radial[1], -radial[0]])  # the roll to the right over grain 0
    # Grain 4 sits straight ahead of the roll, 0.01 beyond contact.
    p4 = p1 + (2 * R + 0.01) * tangent
    snap = discs(np.append(base.x, p4[0]), np.append(base.y, p4[1]),
                 np.append(base.support_left, F), np.append(base.support_right, F))
    _, right = effective_supports(snap, contact_tolerance=0.05)
    assert right[1] == 2
    _, right_tight = effective_supports(snap)
    assert right_tight[1] == 2
