"""Internal avalanches of the disc pseudo-dynamics: equivalences, runs.

The invariants after every event are in ``test_invariants.py``.
"""

from __future__ import annotations

import numpy as np
import pytest
from slow_discs import relax_all_discs

from pseudo import _disc_kernels
from pseudo._random import new_state
from pseudo.discs import DEFAULT_RADIUS, UPDATE_ORDERS, DiscParameters, DiscPile, max_delta

#: The exact-contact support gap (the engine's default and smallest value).
EXACT_CONTACT = 1e-9


#: Every option the comparison runs: (boundary, update order, delta, support gap).
LARGEST_DELTA = max_delta(DEFAULT_RADIUS)
COMPARED = [
    ("periodic", "random", 0.1, EXACT_CONTACT),
    ("walls", "random", 0.1, EXACT_CONTACT),
    ("periodic", "sweep", 0.1, EXACT_CONTACT),
    ("walls", "sweep", 0.3, EXACT_CONTACT),
    ("periodic", "random", LARGEST_DELTA, EXACT_CONTACT),
    ("walls", "sweep", LARGEST_DELTA, 0.1),
    ("periodic", "random", 0.1, 0.02),
    ("walls", "random", 0.2, 0.1),
    ("periodic", "sweep", 0.05, 0.02),
    ("periodic", "random", LARGEST_DELTA, 0.1),
]
COMPARED_SEEDS = range(6)


@pytest.mark.parametrize(("boundary", "order", "delta", "gap"), COMPARED)
def test_agenda_relaxation_equals_examining_every_disc_every_step(boundary, order, delta, gap):
    """The kernel visits only discs near a change; the literal rule visits all N, all pairs.

    The reference (``slow_discs.relax_all_discs``) shares no code with the package: its
    own supports, falls, rolls, order keys and coin (``disc_rules``).  It computes a
    roll's end with the kernels' floating-point formulas (``disc_rules.disc_stop``)
    and lets a grazed disc stop a roll as they do (``kernel_rounding``), so that the
    configurations can be compared bit for bit: 1e-16 apart, the two would part at
    the first such degeneracy.
    """
    sizes = [_compare_with_all_discs(seed, boundary, order, delta, gap)
             for seed in COMPARED_SEEDS]
    # A removed disc may hold nothing up once a third contact takes over its role;
    # most removals (four of six) must give a real avalanche for the comparison to
    # mean anything.
    assert sum(size > 0 for size in sizes) >= 4, sizes


def _compare_with_all_discs(seed: int, boundary: str, order: str, delta: float,
                            gap: float) -> int:
    grains, width = (60, 8) if seed % 2 == 0 else (100, 10)
    pile = DiscPile.deposit(grains=grains, width=width, rng=seed, boundary=boundary,
                            update_order=order, delta=delta, support_gap=gap)
    for _ in range(3 * seed):  # start from a configuration that has seen avalanches
        pile.avalanche()
    p = pile.params
    # A floor disc that holds something up, so that the avalanche is not empty.
    left, right = pile.supports()
    holders = [k for k in pile.floor_grains() if np.any(left == k) or np.any(right == k)]
    removed = int(holders[seed % len(holders)])
    hole = (float(pile._x[removed]), float(pile._y[removed]))
    _disc_kernels.lift(removed, pile._x, pile._y, pile._cell)
    x_slow, y_slow = pile._x.copy(), pile._y.copy()
    status, size, lifetime, distinct, _ = _disc_kernels.relax(
        hole[0], hole[1], pile._x, pile._y, pile._cell, p.radius, p.width, p.periodic, p.delta,
        UPDATE_ORDERS[order], new_state(seed + 100), np.zeros(p.grains, np.int64), 0,
        np.zeros(p.grains, np.int64), np.empty(p.grains, np.int64), p.support_gap)
    assert status == _disc_kernels.OK
    slow = relax_all_discs(removed, x_slow, y_slow, p.radius, p.width, p.periodic, p.delta,
                           p.support_gap, order == "sweep", seed + 100, kernel_rounding=True)
    assert (size, lifetime, distinct) == slow
    np.testing.assert_array_equal(pile._x, x_slow)
    np.testing.assert_array_equal(pile._y, y_slow)
    return size


def _stack(width: int = 10) -> DiscPile:
    """Disc 1 exactly on top of floor disc 0 and disc 2 exactly on top of disc 1."""
    x = [5.0, 5.0, 5.0]
    y = [DEFAULT_RADIUS, 3 * DEFAULT_RADIUS, 5 * DEFAULT_RADIUS]
    return DiscPile(DiscParameters(grains=3, width=width), np.array(x), np.array(y),
                    np.random.default_rng(0))


def test_a_balanced_disc_rolls_to_the_same_side_in_the_kernel_and_the_reference():
    """Take the top disc off a column of three: the middle one, balanced on the floor
    disc, rolls to the side of its coin, drawn from the step's seed."""
    sides = []
    for seed in range(16):
        pile = _stack()
        p = pile.params
        _disc_kernels.lift(2, pile._x, pile._y, pile._cell)
        x_slow, y_slow = pile._x.copy(), pile._y.copy()
        status, size, lifetime, distinct, _ = _disc_kernels.relax(
            5.0, 5 * DEFAULT_RADIUS, pile._x, pile._y, pile._cell, p.radius, p.width,
            p.periodic, p.delta, _disc_kernels.ORDER_RANDOM, new_state(seed), np.zeros(3, np.int64),
            0, np.zeros(3, np.int64), np.empty(3, np.int64), p.support_gap)
        slow = relax_all_discs(2, x_slow, y_slow, p.radius, p.width, p.periodic, p.delta,
                               p.support_gap, False, seed)
        assert status == _disc_kernels.OK and (size, lifetime, distinct) == slow
        np.testing.assert_array_equal(pile._x, x_slow)
        np.testing.assert_array_equal(pile._y, y_slow)
        assert pile._y[1] == DEFAULT_RADIUS  # it rolled down to the floor
        sides.append(bool(pile._x[1] > 5.0))
    assert 0 < sum(sides) < len(sides), "the coin gave one side for every seed"


def test_same_seed_same_events_different_seeds_differ():
    def sizes(seed):
        pile = DiscPile.deposit(grains=300, width=15, rng=seed)
        return [(e.removed, e.size, e.lifetime, e.grains) for e in
                (pile.avalanche() for _ in range(30))], pile.snapshot()

    first, snap_a = sizes(5)
    second, snap_b = sizes(5)
    third, _ = sizes(6)
    assert first == second
    np.testing.assert_array_equal(snap_a.x, snap_b.x)
    assert first != third


def test_checkpoint_restores_a_pile_that_continues_identically():
    pile = DiscPile.deposit(grains=300, width=15, rng=9)
    for _ in range(10):
        pile.avalanche()
    restored = DiscPile.from_checkpoint(pile.checkpoint())
    for _ in range(15):
        a, b = pile.avalanche(), restored.avalanche()
        assert (a.removed, a.size, a.lifetime, a.grains) == (b.removed, b.size, b.lifetime,
                                                               b.grains)
    np.testing.assert_array_equal(pile.snapshot().x, restored.snapshot().x)
    np.testing.assert_array_equal(pile.snapshot().y, restored.snapshot().y)


def test_removing_the_only_floor_disc_under_a_stack_makes_it_fall():
    # Three floor discs spaced wider than a diameter, a disc resting on two of them:
    # remove one of its two floor supports and it must roll down onto the floor.
    from pseudo.discs import DiscParameters, ballistic_deposit

    radius = DiscParameters(grains=1, width=10).radius
    x, y, _, _ = ballistic_deposit([5.0], width=10, boundary="walls",
                                   initial_x=[4.0, 6.0], initial_y=[radius, radius])
    params = DiscParameters(grains=3, width=10, boundary="walls")
    pile = DiscPile(params, x, y, np.random.default_rng(0))
    # Both floor discs are candidates; whichever goes, the top disc falls to the floor.
    event = pile.avalanche()
    assert event.size > 0 and event.grains == 1
    assert event.moved.tolist() == [2]
    snap = pile.snapshot()
    assert snap.y[2] == radius
