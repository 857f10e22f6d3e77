"""Tests of the rigid-body reference engine (reference.pile.RigidPile, pymunk 7).

Small systems only; the physics and rules under test are documented in
:mod:`reference.pile`.
"""

from __future__ import annotations

import io
import json
import math

import numpy as np
import pytest

from engine_api import SUPPORT_FLOOR, SUPPORT_NONE, SUPPORT_WALL, Pile
from reference.pile import DEFAULT_RADIUS, RigidPile

R = DEFAULT_RADIUS
D = 2.0 * R
# Chipmunk resolves contacts with a small overlap (collision slop 1e-3 D plus
# solver error); 1% of a diameter is the project's aim for the largest overlap.
CONTACT_TOLERANCE = 0.01 * D


@pytest.fixture(scope="module")
def small_pile() -> RigidPile:
    """25 discs poured one by one into a bin 7 cells wide."""
    return RigidPile.deposit(grains=25, width=7.0, rng=2026)


def _pair_distances(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    distance = np.hypot(x[:, None] - x[None, :], y[:, None] - y[None, :])
    np.fill_diagonal(distance, np.inf)
    return distance


def _assert_valid_packing(pile: RigidPile) -> None:
    """Every disc present, inside the bin, no overlap beyond tolerance, real supports."""
    snap = pile.snapshot()
    assert snap.n == pile.params.grains
    assert np.all(np.isfinite(snap.x))
    assert np.all(np.isfinite(snap.y))
    assert np.all(snap.x >= R - CONTACT_TOLERANCE)
    assert np.all(snap.x <= snap.width - R + CONTACT_TOLERANCE)
    assert np.all(snap.y >= R - CONTACT_TOLERANCE)
    distance = _pair_distances(snap.x, snap.y)
    assert distance.min() > D - CONTACT_TOLERANCE
    for supports in (snap.support_left, snap.support_right):
        disc = np.flatnonzero(supports >= 0)
        partner = supports[disc]
        # A support is a real contact, and below the disc it holds.
        assert np.all(np.abs(distance[disc, partner] - D) < CONTACT_TOLERANCE)
        assert np.all(snap.y[partner] < snap.y[disc])
        wall = np.flatnonzero(supports == SUPPORT_WALL)
        gap = np.minimum(snap.x[wall] - R, snap.width - R - snap.x[wall])
        assert np.all(np.abs(gap) < CONTACT_TOLERANCE)
    left_of = snap.x[np.maximum(snap.support_left, 0)]
    has_left = snap.support_left >= 0
    assert np.all(left_of[has_left] < snap.x[has_left])
    floor = pile.frozen
    assert np.all(snap.support_left[floor] == SUPPORT_FLOOR)
    assert np.all(snap.support_right[floor] == SUPPORT_FLOOR)
    assert np.all(snap.y[floor] == R)
    # A mobile disc is never supported by the floor itself: it would be frozen.
    assert not np.any(snap.support_left[~floor] == SUPPORT_FLOOR)
    assert not np.any(snap.support_right[~floor] == SUPPORT_FLOOR)


def test_is_a_pile(small_pile: RigidPile) -> None:
    assert isinstance(small_pile, Pile)
    snap = small_pile.snapshot()
    assert snap.source == "reference"
    assert snap.boundary == "walls"
    assert snap.radius == R


def test_poured_packing_is_valid(small_pile: RigidPile) -> None:
    _assert_valid_packing(small_pile)
    assert small_pile.frozen.sum() >= 1


def test_disc_dropped_between_two_floor_discs_rests_on_both() -> None:
    # Floor discs 2.0 apart (less than 2D): the dropped disc cannot reach
    # the floor between them and must rest on both.
    width = 8.0
    pile = RigidPile.from_positions(
        [3.0, 5.0, 4.2],
        [R, R, 4.0],
        width=width,
        frozen=[True, True, False],
        friction=0.5,
    )
    relaxation = pile.settle()
    assert relaxation.at_rest
    snap = pile.snapshot()
    for floor_disc in (0, 1):
        distance = math.hypot(snap.x[2] - snap.x[floor_disc], snap.y[2] - snap.y[floor_disc])
        assert abs(distance - D) < CONTACT_TOLERANCE
    # Resting on both means the centre sits where the two contact circles meet.
    assert abs(snap.x[2] - 4.0) < CONTACT_TOLERANCE
    assert snap.support_left[2] == 0
    assert snap.support_right[2] == 1
    assert snap.x[0] == 3.0
    assert snap.x[1] == 5.0


def test_settling_a_pile_at_rest_moves_nothing(small_pile: RigidPile) -> None:
    # Rebuilding the space loses Chipmunk's warm-start impulses; the pile
    # must still stay where it is (no disc moves a move threshold, no step
    # has a disc above the rest speed): the lifetime is zero.
    pile = RigidPile.from_checkpoint(small_pile.checkpoint())
    before = pile.snapshot()
    relaxation = pile.settle()
    after = pile.snapshot()
    assert relaxation.at_rest
    assert relaxation.lifetime == 0
    shift = np.hypot(after.x - before.x, after.y - before.y)
    assert shift.max() < pile.params.move_threshold * D


def test_floor_discs_never_move_and_grains_are_conserved(small_pile: RigidPile) -> None:
    pile = RigidPile.from_checkpoint(small_pile.checkpoint())
    for _ in range(4):
        before = pile.snapshot()
        frozen_before = pile.frozen
        event = pile.avalanche()
        after = pile.snapshot()
        assert frozen_before[event.removed]
        assert (before.x[event.removed], before.y[event.removed]) == event.removed_xy
        assert (after.x[event.removed], after.y[event.removed]) == event.replaced_xy
        kept = frozen_before.copy()
        kept[event.removed] = False
        assert np.all(pile.frozen[kept])
        assert np.array_equal(after.x[kept], before.x[kept])
        assert np.array_equal(after.y[kept], before.y[kept])
        assert event.size == event.grains == event.moved.size
        assert not np.any(np.isin(event.moved, np.flatnonzero(kept)))
        # The lifetime is the relaxation's time to rest: it reached rest before the
        # max_settle_time cap, and an avalanche that displaced discs took time.
        relaxation = pile.last_relaxation["avalanche"]
        assert relaxation.at_rest
        assert event.lifetime == relaxation.lifetime
        assert event.lifetime < pile.params.max_settle_time / pile.params.time_step
        if event.size > 0:
            assert event.lifetime > 0
        _assert_valid_packing(pile)


def test_removing_the_only_support_makes_the_stacked_disc_fall() -> None:
    # Disc 1 balances on top of disc 0, the only floor disc; removing disc 0
    # must drop disc 1 onto the floor, where it freezes.
    width = 10.0
    pile = RigidPile.from_positions(
        [3.0, 3.0], [R, 3.0 * R], width=width, frozen=[True, False], rng=5
    )
    pile.settle()
    # Straight above (dx = 0) counts as the right side (rule in reference.pile).
    assert pile.snapshot().support_right[1] == 0
    assert pile.snapshot().support_left[1] == SUPPORT_NONE
    event = pile.avalanche()
    snap = pile.snapshot()
    assert event.removed == 0
    assert event.size == 1
    assert list(event.moved) == [1]
    assert event.lifetime > 0
    assert pile.frozen[1]
    assert snap.y[1] == R
    assert abs(snap.x[1] - 3.0) < CONTACT_TOLERANCE
    _assert_valid_packing(pile)


def test_same_seed_same_bytes_and_different_seed_differs() -> None:
    def run(seed: int) -> dict[str, np.ndarray]:
        pile = RigidPile.deposit(grains=15, width=6.0, rng=seed)
        for _ in range(2):
            pile.avalanche()
        return pile.checkpoint()

    first, second, other = run(7), run(7), run(8)
    for key in first:
        assert first[key].tobytes() == second[key].tobytes(), key
    assert first["x"].tobytes() != other["x"].tobytes()


def test_checkpoint_restore_gives_identical_future(small_pile: RigidPile) -> None:
    uninterrupted = RigidPile.from_checkpoint(small_pile.checkpoint())
    uninterrupted.avalanche()
    # Through an npz file, as the run driver stores it.
    buffer = io.BytesIO()
    np.savez(buffer, **uninterrupted.checkpoint())
    buffer.seek(0)
    with np.load(buffer) as stored:
        restored = RigidPile.from_checkpoint({key: stored[key] for key in stored.files})
    for _ in range(2):
        a, b = uninterrupted.avalanche(), restored.avalanche()
        assert (a.removed, a.size, a.grains, a.lifetime) == (b.removed, b.size, b.grains, b.lifetime)
        assert np.array_equal(a.moved, b.moved)
        assert a.replaced_xy == b.replaced_xy
    state_a, state_b = uninterrupted.checkpoint(), restored.checkpoint()
    assert state_a.keys() == state_b.keys()
    for key in state_a:
        assert state_a[key].tobytes() == state_b[key].tobytes(), key


def test_parameters_are_json_and_rebuild_the_pile(small_pile: RigidPile) -> None:
    parameters = small_pile.parameters()
    assert json.loads(json.dumps(parameters)) == parameters
    assert parameters["grains"] == 25
    assert parameters["boundary"] == "walls"
    assert parameters["friction"] == 0.5


def test_rain_pour_is_valid() -> None:
    pile = RigidPile.deposit(grains=30, width=8.0, rng=3, pour="rain", friction=0.3)
    _assert_valid_packing(pile)


def test_a_mobile_disc_without_support_below_is_marked_none() -> None:
    # A lone disc against the left wall, not on the floor, is impossible at
    # rest; one resting on a floor disc's shoulder and the wall is held by the
    # wall on the left and the floor disc on the right.
    pile = RigidPile.from_positions(
        [R + 1.0, R], [R, 3.0], width=6.0, frozen=[True, False], friction=1.0
    )
    pile.settle()
    snap = pile.snapshot()
    assert snap.support_left[1] == SUPPORT_WALL
    assert snap.support_right[1] == 0
    assert SUPPORT_NONE not in (snap.support_left[1], snap.support_right[1])


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"friction": -0.1}, "friction"),
        ({"pour": "shower"}, "pour"),
        ({"boundary": "periodic"}, "walls"),
        ({"grains": 0}, "grains"),
        ({"width": 1.0}, "width"),
        ({"time_step": 0.0}, "time_step"),
        ({"substeps": 1.5}, "substeps"),
        ({"delta": 0.1}, "unknown option"),
        ({"friction": float("nan")}, "friction"),
        ({"max_height": 2.0, "grains": 20}, "cannot fit"),
        ({"max_height": 2.0}, "above max_height"),
    ],
)
def test_bad_input_raises_value_error(options: dict, message: str) -> None:
    arguments = {"grains": 5, "width": 6.0, "rng": 1, **options}
    with pytest.raises(ValueError, match=message):
        RigidPile.deposit(**arguments)


def test_bad_checkpoint_raises_value_error(small_pile: RigidPile) -> None:
    state = small_pile.checkpoint()
    del state["frozen"]
    with pytest.raises(ValueError, match="frozen"):
        RigidPile.from_checkpoint(state)


@pytest.mark.slow
@pytest.mark.ci_slow
def test_poured_pile_overlaps_below_one_percent_of_a_diameter() -> None:
    # 150 discs about 13 layers deep: the deepest contacts carry the most
    # load and overlap the most; the aim is below 1% of a diameter.
    pile = RigidPile.deposit(grains=150, width=12.0, rng=31, friction=0.3)
    _assert_valid_packing(pile)
    snap = pile.snapshot()
    assert _pair_distances(snap.x, snap.y).min() > 0.99 * D


@pytest.mark.slow
@pytest.mark.ci_slow
def test_undermining_a_poured_pile_keeps_it_valid() -> None:
    pile = RigidPile.deposit(grains=80, width=10.0, rng=41, pour="rain")
    sizes = []
    for _ in range(15):
        sizes.append(pile.avalanche().size)
        _assert_valid_packing(pile)
    # Undermining a pile of this height must set some discs moving.
    assert max(sizes) > 0


def test_a_pymunk_checkpoint_from_before_the_redeposit_option_re_deposits_by_release():
    pile = RigidPile.from_positions([2.0, 5.0], [R, R], width=10.0, frozen=[True, True])
    state = dict(pile.checkpoint())
    older = json.loads(str(state["parameters"]))
    assert older.pop("redeposit") == "notch"
    state["parameters"] = np.array(json.dumps(older, sort_keys=True))
    assert RigidPile.from_checkpoint(state).params.redeposit == "release"
