"""Hand-placed checks of three corner rules of the disc kernels.

* A roll over a support beyond contact (``support_gap > 0``) is first pulled onto the
  circle of radius 2R around the support; the discs that can stop it must be sought
  over the pull plus the arc, or the roll ends inside a disc.
* ``update_order="sweep"`` examines the discs of a step bottom to top: by height,
  equal heights by x, then by index.
* A disc balanced exactly on top of its single support rolls to the side of a fair
  coin, the other side if that one is blocked, and stays only if both are.

The coins are recomputed here from the formulas in the kernels' docstrings, in
plain Python integers, so that a change of the draw is caught.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from conftest import min_gap

from pseudo import _disc_kernels
from pseudo.discs import DiscParameters, DiscPile, ballistic_deposit

RADIUS = DiscParameters(grains=1, width=10).radius
DIAMETER = 2 * RADIUS
#: Contact up to rounding: positions placed at contact by a formula land within a few
#: ulps of 2R; an overlap of 1e-12 cells is far above that and far below any real one.
ROUNDING = 1e-12
MASK64 = (1 << 64) - 1


def _mix64(z: int) -> int:
    """splitmix64's output function in plain integers (Steele, Lea and Flood 2014)."""
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK64
    return z ^ (z >> 31)


def _relax_coin_right(step_seed: int, n: int) -> bool:
    key = ((step_seed ^ 0xD1B54A32D192ED03) + (n + 1) * 0x9E3779B97F4A7C15) & MASK64
    return _mix64(key) >> 63 == 0


def _deposition_coin_right(x0: float, steps: int) -> bool:
    bits = int(np.array([x0], dtype=np.float64).view(np.uint64)[0])
    key = ((bits ^ 0x8CB92BA72F3D8DD7) + steps * 0x9E3779B97F4A7C15) & MASK64
    return _mix64(key) >> 63 == 0


def _pile(x, y, width=10, **options) -> DiscPile:
    params = DiscParameters(grains=len(x), width=width, boundary="walls", **options)
    return DiscPile(params, np.array(x, float), np.array(y, float), np.random.default_rng(0))


def _try_move(pile: DiscPile, n: int, step_seed: int = 0):
    p = pile.params
    return _disc_kernels.try_move(n, pile._x, pile._y, pile._cell, p.radius, p.width, p.periodic,
                             p.delta, p.support_gap, step_seed)


def _gap(pile: DiscPile, n: int, xn: float, yn: float) -> float:
    return math.hypot(pile._x[n] - xn, pile._y[n] - yn) - DIAMETER


# -- a roll over a support beyond contact --------------------------------------------


def test_a_roll_pulled_onto_its_support_stops_at_a_disc_beyond_the_arc_margin():
    """Disc 1 rests on disc 0 at a gap of 0.05 and rolls right by theta.  Disc 2 lies
    2R + 0.103 from it, further than the arc (0.1) reaches, but the pull onto the
    circle around disc 0 brings it within reach: the roll must stop on disc 2.  A
    search over the arc alone rolls disc 1 0.01 cells into disc 2."""
    gap, delta = 0.05, 0.1
    theta = delta / DIAMETER
    pivot = np.array([3.0, 2.0])
    start_angle = math.radians(80)
    mover = pivot + (DIAMETER + gap) * np.array([math.cos(start_angle), math.sin(start_angle)])
    free_end = pivot + DIAMETER * np.array([math.cos(start_angle - theta),
                                            math.sin(start_angle - theta)])
    away = (free_end - mover) / np.linalg.norm(free_end - mover)
    blocker = free_end + (DIAMETER - 0.01) * away
    pile = _pile([pivot[0], mover[0], blocker[0]], [pivot[1], mover[1], blocker[1]],
                 delta=delta, support_gap=gap)
    # The configuration is as described: disc 2 is beyond the arc's reach, not a support.
    assert _gap(pile, 2, *mover) > delta + 1e-3
    assert pile.supports()[0][1] == 0 and pile.supports()[1][1] == _disc_kernels.NONE
    moved, xn, yn = _try_move(pile, 1)
    assert moved
    assert _gap(pile, 2, xn, yn) > -ROUNDING, "the roll ended inside disc 2"
    assert abs(_gap(pile, 2, xn, yn)) < ROUNDING and abs(_gap(pile, 0, xn, yn)) < ROUNDING
    # It stopped short of the free end of the arc.
    assert math.hypot(xn - free_end[0], yn - free_end[1]) > 1e-3


def test_a_support_gap_run_never_overlaps():
    """L = 30, N = 600, support gap 0.05 (the quick validation's gap run): no overlap
    above 1e-9 of a diameter in the pile every 100 events over 1500 events."""
    pile = DiscPile.deposit(grains=600, width=30, rng=7, support_gap=0.05)
    worst = np.inf
    for event in range(1500):
        pile.avalanche()
        if event % 100 == 99:
            worst = min(worst, min_gap(pile.geometry()))
    assert worst > -1e-9 * DIAMETER


# -- the sweep order ---------------------------------------------------------------------


def _sweep_order(x, y) -> list[int]:
    """The order in which a sweep step examines the given discs: by the kernels' keys
    under their strict order ``_precedes`` (relax pops its agenda in that order)."""
    x = np.array(x, float)
    y = np.array(y, float)

    def entry(n):
        return (*_disc_kernels._order_key(_disc_kernels.ORDER_SWEEP, np.uint64(0), n, x, y), n)

    def compare(a, b):
        return -1 if _disc_kernels._precedes(*entry(a), *entry(b)) else 1

    return sorted(range(len(x)), key=functools.cmp_to_key(compare))


def test_sweep_examines_bottom_to_top_then_left_to_right_then_by_index():
    # Disc 0 is higher than disc 1 by 0.01 and 1.5 cells left of it: a key
    # y * 4L + x (L = 30) puts it first.  Disc 2 and 3 lie at exactly the same height
    # (the floor), 3 left of 2; disc 4 is across the periodic seam from disc 5,
    # 0.2 higher: the key y * 4L + x puts 5 (x = 29.7) after 4 (x = 0.2).
    x = [10.0, 11.5, 20.0, 4.0, 0.2, 29.7, 12.0]
    y = [5.01, 5.00, RADIUS, RADIUS, 8.2, 8.0, 5.00]
    assert _sweep_order(x, y) == [3, 2, 1, 6, 0, 5, 4]


def test_sweep_ties_in_height_and_x_go_by_index():
    assert _sweep_order([3.0, 3.0, 1.0], [2.0, 2.0, 2.0]) == [2, 0, 1]


# -- a disc balanced on its single support ------------------------------------------

FLOOR_X = 5.0
TOP_Y = RADIUS + DIAMETER  # exactly above the floor disc at (FLOOR_X, RADIUS)


def _balanced_pile(blocked_left: bool, blocked_right: bool) -> DiscPile:
    """Disc 1 balanced on floor disc 0; a disc touching it at its height on each
    blocked side (those cannot carry it: their centres are not below its own)."""
    x, y = [FLOOR_X, FLOOR_X], [RADIUS, TOP_Y]
    if blocked_left:
        x.append(FLOOR_X - DIAMETER)
        y.append(TOP_Y)
    if blocked_right:
        x.append(FLOOR_X + DIAMETER)
        y.append(TOP_Y)
    return _pile(x, y)


SEEDS = range(40)


def test_a_balanced_disc_with_both_sides_free_rolls_to_the_side_of_its_coin():
    pile = _balanced_pile(False, False)
    sides = []
    for seed in SEEDS:
        moved, xn, yn = _try_move(pile, 1, seed)
        assert moved and yn < TOP_Y
        assert abs(_gap(pile, 0, xn, yn)) < ROUNDING  # it rolls, keeping contact
        rolled_right = xn > FLOOR_X
        assert rolled_right == _relax_coin_right(seed, 1)
        sides.append(rolled_right)
    assert 0 < sum(sides) < len(sides), "the coin gave one side for every seed"


@pytest.mark.parametrize("blocked", ["left", "right"])
def test_a_balanced_disc_blocked_on_one_side_rolls_to_the_other(blocked):
    pile = _balanced_pile(blocked == "left", blocked == "right")
    for seed in SEEDS:
        moved, xn, _ = _try_move(pile, 1, seed)
        assert moved
        assert (xn > FLOOR_X) == (blocked == "left")


def test_a_balanced_disc_blocked_on_both_sides_stays():
    pile = _balanced_pile(True, True)
    for seed in SEEDS:
        assert not _try_move(pile, 1, seed)[0]


def test_a_balanced_disc_in_an_avalanche_uses_the_step_seed():
    """The same disc in relax: its first step's seed is the first draw of the state."""
    from pseudo._random import new_state, next_u64

    for seed in range(8):
        pile = _balanced_pile(False, False)
        p = pile.params
        state = new_state(seed)
        step_seed = int(next_u64(new_state(seed)))
        # The "removed" disc is a far-away point whose contacts are disc 1 alone.
        hole = (FLOOR_X, TOP_Y + DIAMETER)
        _disc_kernels.relax(hole[0], hole[1], pile._x, pile._y, pile._cell, p.radius, p.width,
                       p.periodic, p.delta, _disc_kernels.ORDER_RANDOM, state,
                       np.zeros(3, np.int64), 0, np.zeros(3, np.int64), np.empty(3, np.int64))
        assert (pile._x[1] > FLOOR_X) == _relax_coin_right(step_seed, 1)
        assert pile._y[1] == RADIUS  # it rolled all the way down to the floor


def _deposit_on_balanced(x0: float, blocked_left: bool, blocked_right: bool):
    initial_x, initial_y = [x0], [RADIUS]
    if blocked_left:
        initial_x.append(x0 - DIAMETER)
        initial_y.append(TOP_Y)
    if blocked_right:
        initial_x.append(x0 + DIAMETER)
        initial_y.append(TOP_Y)
    x, y, _, _ = ballistic_deposit([x0], width=10, boundary="walls", initial_x=initial_x,
                                   initial_y=initial_y)
    return x[-1], y[-1]


#: Release points on top of a floor disc (the coin depends on the release x).
RELEASES = [4.0 + 0.05 * i for i in range(30)]


def test_a_disc_deposited_exactly_on_top_of_another_rolls_to_the_side_of_its_coin():
    sides = []
    for x0 in RELEASES:
        xn, yn = _deposit_on_balanced(x0, False, False)
        assert yn == RADIUS
        assert (xn > x0) == _deposition_coin_right(x0, 1)
        sides.append(xn > x0)
    assert 0 < sum(sides) < len(sides)


@pytest.mark.parametrize("blocked", ["left", "right"])
def test_a_deposited_balanced_disc_blocked_on_one_side_rolls_to_the_other(blocked):
    # Releases whose coin points at the blocked side: a deposit that ignored the
    # other side would jam there.
    towards_block = [x0 for x0 in RELEASES if _deposition_coin_right(x0, 1) == (blocked == "right")]
    assert towards_block
    for x0 in towards_block:
        xn, yn = _deposit_on_balanced(x0, blocked == "left", blocked == "right")
        assert yn == RADIUS and (xn > x0) == (blocked == "left")


def test_a_deposited_balanced_disc_blocked_on_both_sides_stays_on_top():
    xn, yn = _deposit_on_balanced(5.0, True, True)
    assert xn == 5.0 and abs(yn - TOP_Y) < ROUNDING


# -- the avalanche roll by rotation against the roll by angles --------------------------

#: The two rolls decide contact with different tolerances (1e-9 cells as a gap, 1e-9
#: rad as an angle) and round differently; where they agree on the stop they agree to
#: rounding, far below this.
ROLL_AGREEMENT = 1e-9


def test_the_rotation_roll_ends_where_the_angle_roll_ends():
    """Random hand-free configurations: a disc on one support (touching it or within a
    gap), other discs around it placed without overlap; both rolls of kernel version
    2 (``roll_by_theta_among``) and 1 (``roll_among`` with max_angle theta) end at the
    same point, and in particular stop on the same discs."""
    rng = np.random.default_rng(5)
    width, delta = 12, 0.3
    theta = delta / DIAMETER
    compared = stopped = 0
    for _ in range(3000):
        gap = rng.choice([0.0, rng.uniform(0.0, 0.05)])
        pivot = np.array([6.0, 3.0])
        angle = rng.uniform(0.05, np.pi - 0.05)
        mover = pivot + (DIAMETER + gap) * np.array([np.cos(angle), np.sin(angle)])
        xs, ys = [pivot[0], mover[0]], [pivot[1], mover[1]]
        for _ in range(6):
            candidate = mover + rng.uniform(-2.2, 2.2, size=2)
            if all(math.hypot(candidate[0] - a, candidate[1] - b) > DIAMETER
                   for a, b in zip(xs, ys, strict=True)):
                xs.append(candidate[0])
                ys.append(candidate[1])
        x, y = np.array(xs), np.array(ys)
        near = np.arange(len(xs), dtype=np.int64)
        near = near[near != 1]
        direction = 1 if mover[0] >= pivot[0] else -1
        by_angle = _disc_kernels.roll_among(x[1], y[1], 0, direction, theta, near, near.size, x, y,
                                       RADIUS, width, True)
        by_rotation = _disc_kernels.roll_by_theta_among(x[1], y[1], 0, direction, math.cos(theta),
                                                   math.sin(theta), delta, near, near.size,
                                                   x, y, RADIUS, width, True)
        assert math.hypot(by_angle[0] - by_rotation[0], by_angle[1] - by_rotation[1]) \
            < ROLL_AGREEMENT
        compared += 1
        stopped += by_angle[2] >= 0
    # Enough of the rolls were stopped by a disc for the comparison to test the stops.
    assert stopped > compared // 10


# -- the grid with ghost columns of the avalanche kernels ---------------------------------

def _numbered_grid(rows: int, width: int) -> np.ndarray:
    cell = np.arange(rows * width, dtype=np.int64).reshape(rows, width)
    cell[0, 2] = -1  # an empty cell among them
    return cell


@pytest.mark.parametrize("width", [7, 11])
def test_the_ghost_columns_of_a_periodic_bin_repeat_the_columns_across_the_seam(width):
    cell = _numbered_grid(3, width)
    ghosted = _disc_kernels.ghosted_grid(cell, width, True)
    ghosts = _disc_kernels.GHOST_COLUMNS
    assert ghosted.dtype == np.int32 and ghosted.shape == (3, width + 2 * ghosts)
    for j in range(width + 2 * ghosts):
        np.testing.assert_array_equal(ghosted[:, j], cell[:, (j - ghosts) % width])


def test_the_ghost_columns_beside_walls_are_empty():
    cell = _numbered_grid(3, 9)
    ghosted = _disc_kernels.ghosted_grid(cell, 9, False)
    ghosts = _disc_kernels.GHOST_COLUMNS
    assert np.all(ghosted[:, :ghosts] == -1) and np.all(ghosted[:, -ghosts:] == -1)
    np.testing.assert_array_equal(ghosted[:, ghosts:-ghosts], cell)


@pytest.mark.parametrize("periodic", [True, False])
def test_mirror_cell_copies_a_changed_cell_to_its_ghosts(periodic):
    width = 7
    for column in range(width):
        cell = _numbered_grid(2, width)
        ghosted = _disc_kernels.ghosted_grid(cell, width, periodic)
        cell[1, column] = -1
        _disc_kernels.mirror_cell(cell, ghosted, 1, column, width, periodic)
        np.testing.assert_array_equal(ghosted,
                                      _disc_kernels.ghosted_grid(cell, width, periodic))


@pytest.mark.parametrize("count", [0, 1, 2, 7, 64, 1000])
def test_the_synchronous_order_sort_is_by_key_then_item(count):
    rng = np.random.default_rng(count)
    # Few distinct keys, so that many are equal and the items decide.
    keys = rng.integers(0, max(count // 4, 1), size=count + 3).astype(np.float64) / 7.0
    items = rng.permutation(count + 3).astype(np.int64)
    order = np.lexsort((items[:count], keys[:count]))
    expected_keys, expected_items = keys[:count][order], items[:count][order]
    beyond = keys[count:].copy(), items[count:].copy()
    _disc_kernels.sort_by_key_then_item(keys, items, count, np.empty_like(keys),
                                        np.empty_like(items))
    np.testing.assert_array_equal(keys[:count], expected_keys)
    np.testing.assert_array_equal(items[:count], expected_items)
    np.testing.assert_array_equal(keys[count:], beyond[0])  # the rest left alone
    np.testing.assert_array_equal(items[count:], beyond[1])


def _cell_distance(inside: float, offset: int) -> float:
    """How far the cell ``offset`` cells along lies from a centre at ``inside`` of its own."""
    return inside - (offset + 1) if offset < 0 else (offset - inside if offset > 0 else 0.0)


def test_the_block_span_holds_every_cell_within_reach_and_at_most_a_grazing_one_more():
    rng = np.random.default_rng(4)
    trials = [(rng.random(), int(rng.integers(2, 5)), rng.uniform(0.3, 4.0))
              for _ in range(20_000)]
    # Edges exactly at the reach, and a hair inside or outside it: dyadic insides and
    # reaches, give or take 1e-13.
    trials += [(i / 8, half, r / 8 + hair) for i in range(8) for half in (2, 4)
               for r in range(3, 32) for hair in (-1e-13, 0.0, 1e-13)]
    for inside, half, reach in trials:
        low, high = _disc_kernels._block_span(inside, half, reach)
        within = [j for j in range(-half, half + 1) if _cell_distance(inside, j) < reach]
        assert low <= min(within) and high >= max(within)
        for extra in [*range(low, min(within)), *range(max(within) + 1, high + 1)]:
            assert _cell_distance(inside, extra) < reach + 1e-9
