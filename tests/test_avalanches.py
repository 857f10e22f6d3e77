"""Internal avalanches of the disc pseudo-dynamics: invariants, equivalences, runs."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import min_gap
from slow_discs import relax_full_sweep

from engine_api import SUPPORT_FLOOR
from pseudo import _kernels
from pseudo._random import new_state
from pseudo.discs import DiscPile

#: No overlap beyond a relative 1e-9 of a diameter (the deposition's own bound).
OVERLAP = 1e-9 * 2 * (1 / np.sqrt(2))


def _movable(pile: DiscPile) -> np.ndarray:
    p = pile.params
    return _kernels.movable_grains(pile._x, pile._y, pile._cell, p.radius, p.width,
                                   p.periodic, p.delta, p.support_gap)


@pytest.mark.parametrize(("boundary", "order", "delta", "gap"), [
    ("periodic", "random", 0.1, 1e-9), ("walls", "random", 0.1, 1e-9),
    ("periodic", "sweep", 0.1, 1e-9), ("periodic", "random", 0.4, 1e-9),
    ("periodic", "random", 0.1, 0.01),
])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_invariants_after_every_event(boundary, order, delta, gap, seed):
    pile = DiscPile.deposit(grains=220, width=14, rng=seed, boundary=boundary,
                            update_order=order, delta=delta, support_gap=gap)
    radius = pile.params.radius
    for _ in range(25):
        before = pile.snapshot()
        floor_before = np.flatnonzero(before.y == radius)
        event = pile.avalanche()
        after = pile.snapshot()
        assert after.n == before.n
        assert min_gap(after) > -OVERLAP
        assert _movable(pile).size == 0, "a disc could still move after the avalanche"
        # Floor discs never move (the removed one is re-deposited elsewhere).
        kept = floor_before[floor_before != event.removed]
        np.testing.assert_array_equal(after.x[kept], before.x[kept])
        np.testing.assert_array_equal(after.y[kept], before.y[kept])
        assert before.y[event.removed] == radius
        assert event.size >= event.grains == event.moved.size
        assert event.lifetime <= event.size
        assert (event.lifetime == 0) == (event.size == 0)
        # Supports recorded in the snapshot are real contacts.
        for supports in (after.support_left, after.support_right):
            discs = np.flatnonzero(supports >= 0)
            k = supports[discs]
            dx = after.x[k] - after.x[discs]
            if after.periodic:
                dx = (dx + 0.5 * after.width) % after.width - 0.5 * after.width
            gaps = np.hypot(dx, after.y[k] - after.y[discs]) - 2 * radius
            assert np.all(gaps > -OVERLAP) and np.all(gaps <= gap + 1e-12)
        assert np.all(after.support_left[after.y == radius] == SUPPORT_FLOOR)


def test_agenda_relaxation_equals_examining_every_disc_every_step():
    """The kernel visits only discs near a change; the literal rule visits all N."""
    sizes = [_compare_with_full_sweep(seed) for seed in range(8)]
    # A removed disc may hold nothing up once a third contact takes over its role;
    # most removals must give a real avalanche for the comparison to mean anything.
    assert sum(size > 0 for size in sizes) >= 5


def _compare_with_full_sweep(seed: int) -> int:
    pile = DiscPile.deposit(grains=160, width=12, rng=seed)
    for _ in range(seed):  # start from a configuration that has seen avalanches
        pile.avalanche()
    p = pile.params
    # A floor disc that holds something up, so that the avalanche is not empty.
    left, right = pile.supports()
    holders = [k for k in pile.floor_grains() if np.any(left == k) or np.any(right == k)]
    removed = int(holders[seed % len(holders)])
    hole = (float(pile._x[removed]), float(pile._y[removed]))
    _kernels.lift(removed, pile._x, pile._y, pile._cell)
    x_slow, y_slow, cell_slow = pile._x.copy(), pile._y.copy(), pile._cell.copy()
    status, size, lifetime, distinct, _ = _kernels.relax(
        hole[0], hole[1], pile._x, pile._y, pile._cell, p.radius, p.width, p.periodic, p.delta,
        _kernels.ORDER_RANDOM, new_state(seed + 100), np.zeros(p.grains, np.int64), 0,
        np.zeros(p.grains, np.int64), np.empty(p.grains, np.int64))
    assert status == _kernels.OK
    slow = relax_full_sweep(hole[0], hole[1], x_slow, y_slow, cell_slow, p.radius, p.width,
                            p.periodic, p.delta, new_state(seed + 100))
    assert (size, lifetime, distinct) == slow
    np.testing.assert_array_equal(pile._x, x_slow)
    np.testing.assert_array_equal(pile._y, y_slow)
    return size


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
