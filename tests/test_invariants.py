"""Invariants of the disc pseudo-dynamics after every event, over the whole option matrix.

After every avalanche (and on the deposit itself) a pile must have: no overlap beyond
1e-9 of a diameter; every disc at rest by the rules (``disc_rules.is_stable``: on the
floor, on two supports, or with its fall or its roll blocked), checked all pairs by the
tests' own code, and by the kernel's own ``movable_grains``; two rounding
degeneracies in which the kernel keeps at rest a disc the rules would move
(``disc_rules.classify``) are counted, not failed on, and the fuzz prints how often
they occur; every disc still in the bin and in the grid exactly once; the floor
discs not moved (but the removed one); the recorded supports real contacts within the
support gap, the ones the rules name.  Hypothesis draws the options: delta from 0.02 to
its largest value, the support gap from exact contact to 0.1, both update orders, both
boundaries, widths 7 to 12, 4 to 12 discs per column, any seed; and, in a smaller test,
the readings beside the default (the queue and synchronous orders, the lowest-contact
support rule, the roll until contact, the gap as a fraction of delta).
"""

from __future__ import annotations

import time

import disc_rules
import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from slow_discs import avalanche_move

from engine_api import BOUNDARIES
from pseudo import _disc_kernels
from pseudo.discs import (
    DEFAULT_RADIUS,
    ROLLS,
    SUPPORT_RULES,
    UPDATE_ORDERS,
    DiscParameters,
    DiscPile,
    max_delta,
)

#: The acceptance bound: no overlap beyond a relative 1e-9 of a diameter.
OVERLAP = 1e-9 * 2 * DEFAULT_RADIUS
#: The exact-contact support gap (the engine's default and smallest value).
EXACT_CONTACT = 1e-9


@st.composite
def pile_options(draw):
    width = draw(st.integers(7, 12))
    return {
        "grains": draw(st.integers(4 * width, 12 * width)),
        "width": width,
        "boundary": draw(st.sampled_from(BOUNDARIES)),
        "update_order": draw(st.sampled_from(["random", "sweep"])),
        "delta": draw(st.floats(0.02, max_delta(DEFAULT_RADIUS))),
        "support_gap": draw(st.one_of(st.just(EXACT_CONTACT),
                                      st.floats(EXACT_CONTACT, 0.1))),
        "rng": draw(st.integers(0, 2**32 - 1)),
    }


@st.composite
def reading_options(draw):
    """Small piles under every reading added beside the default: all four orders, both
    support rules, both rolls, and the gap as an absolute value or a fraction of delta."""
    width = draw(st.integers(7, 10))
    delta = draw(st.floats(0.02, max_delta(DEFAULT_RADIUS)))
    options = {
        "grains": draw(st.integers(4 * width, 8 * width)),
        "width": width,
        "boundary": draw(st.sampled_from(BOUNDARIES)),
        "update_order": draw(st.sampled_from(list(UPDATE_ORDERS))),
        "support_rule": draw(st.sampled_from(list(SUPPORT_RULES))),
        "roll": draw(st.sampled_from(list(ROLLS))),
        "record_path": "yes",
        "delta": delta,
        "rng": draw(st.integers(0, 2**32 - 1)),
    }
    if draw(st.booleans()):
        options["support_gap_per_delta"] = draw(st.floats(1e-8 / delta, 0.1 / delta))
    else:
        options["support_gap"] = draw(st.one_of(st.just(EXACT_CONTACT),
                                                st.floats(EXACT_CONTACT, 0.1)))
    return options


def check_events(options: dict, events: int, degeneracies: np.ndarray) -> None:
    """Deposit a pile with ``options`` and check it, then after each of ``events`` events.

    The two rounding degeneracies of the kernels (``disc_rules.classify``) are counted
    into ``degeneracies`` rather than failed on; every other violation fails.
    """
    pile = DiscPile.deposit(**options)
    p = pile.params
    _check(pile, options, -1, degeneracies)
    for index in range(events):
        x_before, y_before = pile._x.copy(), pile._y.copy()
        on_floor = np.flatnonzero(y_before == p.radius)
        event = pile.avalanche()
        where = f"event {index} of {options}"
        assert y_before[event.removed] == p.radius, where
        kept = on_floor[on_floor != event.removed]
        np.testing.assert_array_equal(pile._x[kept], x_before[kept], err_msg=where)
        np.testing.assert_array_equal(pile._y[kept], y_before[kept], err_msg=where)
        assert event.size >= event.grains == event.moved.size, where
        assert (event.lifetime == 0) == (event.size == 0), where
        assert event.lifetime <= event.size, where
        if event.path is not None:
            # Every move travels a positive distance; a fall by at most delta and a roll by
            # at most theta at most delta, plus the pull onto the pivot's circle.
            assert (event.path > 0) == (event.size > 0), where
            if p.roll == "theta":
                assert event.path <= event.size * (1 + p.gap / p.delta) + 1e-9, where
        # Every displaced disc is reported as moved (or is the re-deposited one).
        displaced = np.flatnonzero((pile._x != x_before) | (pile._y != y_before))
        assert set(displaced) <= set(event.moved) | {event.removed}, where
        _check(pile, options, index, degeneracies)


def _check(pile: DiscPile, options: dict, index: int, degeneracies: np.ndarray) -> None:
    p = pile.params
    where = f"event {index} of {options}"
    assert pile._x.shape == pile._y.shape == (p.grains,), where
    # Every disc in the grid exactly once, nothing else there.
    in_grid = np.sort(pile._cell[pile._cell >= 0])
    np.testing.assert_array_equal(in_grid, np.arange(p.grains), err_msg=where)
    # The kernel's own view: nothing it would move.
    movable = _disc_kernels.movable_grains(pile._x, pile._y, pile._cell, p.radius, p.width,
                                           p.periodic, p.delta, p.gap,
                                           SUPPORT_RULES[p.support_rule], ROLLS[p.roll])
    assert movable.size == 0, f"{where}: the kernel would still move {movable}"
    # The supports by the pile's own rule, checked against the tests' nearest-the-vertical
    # supports: the lowest contact must be the same disc (pseudo._disc_kernels.supports_among).
    left, right = pile.supports()
    result = disc_rules.check_pile(pile._x, pile._y, left, right, p.radius, p.width,
                                   p.periodic, p.delta, p.gap, OVERLAP, degeneracies)
    assert result[0] == disc_rules.OK, f"{where}: {disc_rules.describe(result)}"


@settings(max_examples=50, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(options=pile_options())
def test_invariants_hold_after_every_event(options):
    check_events(options, events=12, degeneracies=np.zeros(2, dtype=np.int64))


def _reading(update_order, roll, boundary, support_rule, width, delta, rng, **gap):
    return {"grains": 6 * width, "width": width, "boundary": boundary,
            "update_order": update_order, "support_rule": support_rule, "roll": roll,
            "record_path": "yes", "delta": delta, "rng": rng, **gap}


# Every order with both rolls at least once (a few draws would leave some out), beside
# the drawn examples.
@settings(max_examples=16, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(options=reading_options())
@example(_reading("queue", "theta", "periodic", "lowest", 8, 0.1, 1, support_gap=0.02))
@example(_reading("queue", "until-contact", "walls", "vertical", 9, 0.3, 2))
@example(_reading("synchronous", "theta", "walls", "vertical", 7, 0.05, 3,
                  support_gap_per_delta=0.2))
@example(_reading("synchronous", "until-contact", "periodic", "lowest", 10, 0.5, 4,
                  support_gap=0.1))
@example(_reading("random", "until-contact", "periodic", "vertical", 8, 0.1, 5,
                  support_gap_per_delta=0.1))
@example(_reading("sweep", "until-contact", "walls", "lowest", 9, 0.2, 6))
@example(_reading("random", "theta", "walls", "lowest", 7, 0.58, 7, support_gap=0.05))
@example(_reading("sweep", "theta", "periodic", "vertical", 10, 0.1, 8,
                  support_gap_per_delta=0.5))
def test_invariants_hold_after_every_event_under_every_reading(options):
    check_events(options, events=6, degeneracies=np.zeros(2, dtype=np.int64))


#: The fuzz: examples times events per example, at least a million events in all.
FUZZ_EXAMPLES = 1000
FUZZ_EVENTS = 1000


@pytest.mark.slow
def test_fuzz_a_million_events():
    events = [0]
    degeneracies = np.zeros(2, dtype=np.int64)

    @settings(max_examples=FUZZ_EXAMPLES, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(options=pile_options())
    def fuzz(options):
        check_events(options, FUZZ_EVENTS, degeneracies)
        events[0] += FUZZ_EVENTS

    start = time.perf_counter()
    fuzz()
    print(f"\nfuzz: {events[0]} events in {time.perf_counter() - start:.0f} s; discs kept at "
          f"rest level with their support {degeneracies[0]} times, held by a grazed disc "
          f"{degeneracies[1]} times (summed over events)")
    assert events[0] >= 10**6


# -- the two rounding degeneracies the invariant test counts instead of failing on ------

DIAMETER = 2 * DEFAULT_RADIUS


def _hand_built(x: list[float], y: list[float]) -> DiscPile:
    return DiscPile(DiscParameters(grains=len(x), width=10), np.array(x), np.array(y),
                    np.random.default_rng(0))


def _kernel_moves(pile: DiscPile, n: int) -> bool:
    p = pile.params
    return bool(_disc_kernels.try_move(n, pile._x, pile._y, pile._cell, p.radius, p.width,
                                  p.periodic, p.delta, p.support_gap)[0])


def _state(pile: DiscPile, n: int) -> int:
    p = pile.params
    return disc_rules.classify(n, pile._x, pile._y, np.ones(p.grains, dtype=np.bool_),
                               p.radius, p.width, p.periodic, p.delta, p.support_gap)


def _level_pile() -> DiscPile:
    """Disc 1 beside disc 0, one ulp higher: what a left roll ending at pi - 1 ulp leaves."""
    return _hand_built([5.0, 5.0 - DIAMETER], [3.0, float(np.nextafter(3.0, 4.0))])


def _grazed_pile(ahead: float) -> DiscPile:
    """Disc 1 on disc 0 at 120 degrees; disc 2 touching it, 4R (1 - 1e-15) from disc 0,
    at 120 degrees plus ``ahead`` (radians, positive: where the left roll goes)."""
    angle = 2 * np.pi / 3
    far = 2 * DIAMETER * (1 - 1e-15)
    return _hand_built([5.0, 5.0 + DIAMETER * np.cos(angle), 5.0 + far * np.cos(angle + ahead)],
                       [3.0, 3.0 + DIAMETER * np.sin(angle), 3.0 + far * np.sin(angle + ahead)])


def test_the_two_degeneracies_are_recognised_and_move_by_the_rules():
    assert _state(_level_pile(), 1) == disc_rules.LEVEL_WITH_SUPPORT
    assert _state(_grazed_pile(1e-9), 1) == disc_rules.GRAZED_ONLY
    for pile in (_level_pile(), _grazed_pile(1e-9)):
        p = pile.params
        present = np.ones(p.grains, dtype=np.bool_)
        end = avalanche_move(1, pile._x, pile._y, present, p.radius, p.width, p.periodic,
                             p.delta, p.support_gap, 0)
        assert end is not None and end[1] < pile._y[1]


def test_a_disc_level_with_its_only_support_falls():
    assert _kernel_moves(_level_pile(), 1)


def test_a_roll_moving_away_from_a_grazed_disc_goes_on():
    assert _state(_grazed_pile(-1e-9), 1) == disc_rules.MOVES
    assert _kernel_moves(_grazed_pile(-1e-9), 1)


def test_the_kernel_stops_a_roll_at_a_grazed_disc_it_moves_into():
    """The kernels' rule (a touching disc the motion points into stops the roll) holds
    for a grazed disc too, which the roll could overlap by 3e-15 at most: the case the
    invariant test counts as ``GRAZED_ONLY`` instead of failing on."""
    assert not _kernel_moves(_grazed_pile(1e-9), 1)
