"""Ballistic deposition with restructuring: exact hand-built cases and invariants."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import min_gap
from hypothesis import given, settings
from hypothesis import strategies as st
from slow_discs import deposit as slow_deposit

from engine_api import SUPPORT_FLOOR, SUPPORT_NONE, SUPPORT_WALL
from pseudo import _disc_kernels
from pseudo.discs import DEFAULT_RADIUS, DiscParameters, DiscPile, ballistic_deposit

R = DEFAULT_RADIUS
#: Positions come from closed-form contact formulas: rounding is ~1e-15, so agreement
#: to 1e-12 leaves three orders of magnitude for accumulated error.
EXACT = 1e-12
#: No overlap beyond a relative 1e-9 of a diameter: rounding of the exact-contact
#: formulas, far below any physical gap.
OVERLAP = 1e-9 * 2 * R


def test_disc_dropped_on_one_floor_disc_rolls_off_to_the_floor():
    x, y, left, right = ballistic_deposit([5.3], width=10, boundary="walls",
                                          initial_x=[5.0], initial_y=[R])
    # It falls onto the floor disc, rolls over it to the right down to the
    # horizontal through its centre, which is the floor: it sticks beside it.
    assert x[1] == pytest.approx(5.0 + 2 * R, abs=EXACT)
    assert y[1] == R
    assert (left[1], right[1]) == (SUPPORT_FLOOR, SUPPORT_FLOOR)


def test_disc_dropped_onto_a_raised_disc_lands_where_the_fall_formula_says():
    # One disc resting on two floor discs; a disc released right of its top falls
    # onto it: y' = y_r + sqrt(4R^2 - (x_n - x_r)^2) is the first contact.
    floor_x = [4.0, 6.0]
    _, y, _, _ = ballistic_deposit([5.0], width=12, boundary="walls",
                                   initial_x=floor_x, initial_y=[R, R])
    top = y[2]
    assert top == pytest.approx(R + math.sqrt(4 * R**2 - 1.0), abs=EXACT)
    x2, y2, left, right = ballistic_deposit([5.0, 5.2], width=12, boundary="walls",
                                            initial_x=floor_x, initial_y=[R, R])
    # Released at 5.2 it falls onto disc 2 at the fall formula's height ...
    # (checked through its first contact: the roll starts from there) and rolls right
    # over it until it touches floor disc 1 at the apex of the equilateral triangle on
    # discs 2 and 1 (the two-contact formula).  Disc 1 then lies left of its centre,
    # on the same side as the pivot, so disc 1 becomes the pivot and the roll goes on
    # down to the floor at x = 6 + 2R.
    assert (x2[3], y2[3]) == pytest.approx((6.0 + 2 * R, R), abs=EXACT)
    assert (left[3], right[3]) == (SUPPORT_FLOOR, SUPPORT_FLOOR)


def test_disc_dropped_between_two_floor_discs_rests_on_both():
    x, y, left, right = ballistic_deposit([5.1], width=10, boundary="walls",
                                          initial_x=[4.0, 6.0], initial_y=[R, R])
    assert x[2] == pytest.approx(5.0, abs=EXACT)
    assert y[2] == pytest.approx(R + math.sqrt(4 * R**2 - 1.0), abs=EXACT)
    assert (left[2], right[2]) == (0, 1)
    for k in (0, 1):
        assert math.hypot(x[2] - x[k], y[2] - y[k]) == pytest.approx(2 * R, abs=EXACT)


def test_gap_wider_than_two_diameters_lets_the_disc_through_to_the_floor():
    x, y, left, _ = ballistic_deposit([5.0], width=12, boundary="walls",
                                      initial_x=[3.0, 3.0 + 4 * R + 0.01], initial_y=[R, R])
    # Released right of the middle of the gap, it lands on the right disc, rolls
    # left over it down to the floor and sticks touching it.
    assert y[2] == R
    assert left[2] == SUPPORT_FLOOR
    assert x[2] == pytest.approx(3.0 + 4 * R + 0.01 - 2 * R, abs=EXACT)


def test_wall_supports_a_disc_rolling_into_it():
    # A floor disc touching the right wall leaves no room: a disc released on its
    # left... rather, a disc falling on it near the wall rolls right into the wall.
    width = 8
    x, y, left, right = ballistic_deposit([width - R - 0.05], width=width, boundary="walls",
                                          initial_x=[width - 3 * R + 0.2],
                                          initial_y=[R])
    assert right[1] == SUPPORT_WALL
    assert left[1] == 0
    assert x[1] == pytest.approx(width - R, abs=EXACT)
    assert math.hypot(x[1] - x[0], y[1] - y[0]) == pytest.approx(2 * R, abs=EXACT)


def test_periodic_boundary_carries_a_roll_across_the_seam():
    width = 8
    x, y, _left, _right = ballistic_deposit([0.05], width=width,
                                          initial_x=[width - 0.5], initial_y=[R])
    # Released just right of the seam, it lands on the disc just left of it and
    # rolls away from it to the right, onto the floor at x = -0.5 + 2R.
    assert y[1] == R
    assert x[1] == pytest.approx(-0.5 + 2 * R, abs=EXACT)


@pytest.mark.parametrize("boundary", ["periodic", "walls"])
@pytest.mark.parametrize("seed", range(6))
def test_kernel_agrees_with_plain_python_all_pairs_version(boundary, seed):
    width, grains = 9, 70
    rng = np.random.default_rng(seed)
    low, high = (0.0, width) if boundary == "periodic" else (R, width - R)
    release = rng.uniform(low, high, grains)
    x, y, left, right = ballistic_deposit(release, width=width, boundary=boundary)
    xs, ys, lefts, rights = slow_deposit(release, R, width, boundary == "periodic")
    np.testing.assert_allclose(x, xs, rtol=0, atol=1e-9)
    np.testing.assert_allclose(y, ys, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(left, lefts)
    np.testing.assert_array_equal(right, rights)


def _check_packing(pile: DiscPile) -> None:
    snapshot = pile.snapshot()
    assert min_gap(snapshot) > -OVERLAP
    # Every disc is at rest: on the floor, on two supports, or with its one allowed
    # roll blocked (jammed); the pseudo-dynamics would move none of them.
    p = pile.params
    movable = _disc_kernels.movable_grains(snapshot.x, snapshot.y, pile._cell, p.radius, p.width,
                                      p.periodic, p.delta)
    assert movable.size == 0
    # Recorded supports are real contacts, below the centre, on the right sides.
    left, right = pile.deposition_supports()
    for side, supports in ((-1, left), (1, right)):
        discs = np.flatnonzero(supports >= 0)
        k = supports[discs]
        dx = snapshot.x[k] - snapshot.x[discs]
        if snapshot.periodic:
            dx = (dx + 0.5 * p.width) % p.width - 0.5 * p.width
        dy = snapshot.y[k] - snapshot.y[discs]
        np.testing.assert_allclose(np.hypot(dx, dy), 2 * R, atol=1e-9)
        assert np.all(dy < 0)
        assert np.all(dx * side > 0) if side > 0 else np.all(dx <= 0)
    # The recorded supports are the geometric ones.
    geometric_left, geometric_right = pile.supports()
    np.testing.assert_array_equal(geometric_left, left)
    np.testing.assert_array_equal(geometric_right, right)
    on_floor = snapshot.y == p.radius
    assert np.all(left[on_floor] == SUPPORT_FLOOR)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), width=st.integers(7, 24),
       grains=st.integers(1, 300), walls=st.booleans())
def test_random_packings_have_no_overlap_and_every_disc_at_rest(seed, width, grains, walls):
    pile = DiscPile.deposit(grains=grains, width=width, rng=seed,
                            boundary="walls" if walls else "periodic")
    _check_packing(pile)


@pytest.mark.xfail(strict=True, reason="a degeneracy of the contact tolerance: disc 278 rests "
                   "on disc 267 with disc 266 1.23e-9 cells away on the side it would roll "
                   "to, just beyond the contact tolerance (1e-9), so the avalanche rule "
                   "still rolls it (by about 1e-9)")
def test_a_deposition_roll_that_stops_just_beyond_the_contact_tolerance():
    # Found by the property test above with random examples; kept as a known case.
    pile = DiscPile.deposit(grains=279, width=15, rng=587369564, boundary="walls")
    _check_packing(pile)


def test_same_seed_same_bytes_and_different_seeds_differ():
    from comparison.runs.io import npz_bytes, snapshot_arrays

    def snapshot_bytes(seed):
        return npz_bytes(snapshot_arrays(DiscPile.deposit(grains=500, width=20,
                                                          rng=seed).snapshot()))

    assert snapshot_bytes(3) == snapshot_bytes(3)
    assert snapshot_bytes(3) != snapshot_bytes(4)


@pytest.mark.parametrize("radius", [0.7, 1 / math.sqrt(2), 1.0, -1.0])
def test_grid_rejects_radii_that_break_one_disc_per_cell(radius):
    with pytest.raises(ValueError, match="radius"):
        DiscParameters(grains=10, width=10, radius=radius)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"grains": 0}, "grains"), ({"grains": -5}, "grains"), ({"grains": 2.5}, "grains"),
    ({"grains": True}, "grains"), ({"width": 6}, "width"), ({"boundary": "open"}, "boundary"),
    ({"delta": 0.0}, "delta"), ({"delta": -0.1}, "delta"), ({"delta": 0.6}, "delta"),
    ({"update_order": "backwards"}, "update_order"), ({"support_gap": -1e-3}, "support_gap"),
    ({"support_gap": 0.5}, "support_gap"),
])
def test_bad_parameters_are_refused(kwargs, match):
    arguments = {"grains": 10, "width": 10, **kwargs}
    with pytest.raises(ValueError, match=match):
        DiscPile.deposit(**arguments)


def test_more_grains_than_fit_below_max_height_are_refused():
    with pytest.raises(ValueError, match="cannot fit"):
        DiscPile.deposit(grains=200, width=10, max_height=10, rng=0)
    pile = DiscPile.deposit(grains=40, width=10, max_height=20, rng=0)
    assert pile.snapshot().y.max() < 20


def test_jammed_discs_are_rare_in_a_deposit():
    """Discs whose one allowed roll is blocked by a contact above their centre.

    They are at rest (the pseudo-dynamics cannot move them) but have a support on
    one side only.  In ballistic deposits they need a three-disc coincidence:
    deposits of 2000 discs at L = 50, seeds 0-11, hold 1.0 % +- 0.5 % of them
    (0.15 % to 1.8 %); 3 % is the mean plus four deviations.  A deposition that
    stopped discs at their first contact would leave most of them one-sided.
    """
    pile = DiscPile.deposit(grains=2000, width=50, rng=11)
    left, right = pile.supports()
    one_sided = (left == SUPPORT_NONE) | (right == SUPPORT_NONE)
    assert np.mean(one_sided) < 0.03


def test_cycling_guard_raises_instead_of_looping():
    # The disc of the equilateral case above needs two rolls (over disc 2, then over
    # disc 1 as the new pivot); allowing one must raise, not hang or misplace it.
    floor_x = [4.0, 6.0]
    ballistic_deposit([5.0, 5.2], width=12, boundary="walls", initial_x=floor_x,
                      initial_y=[R, R], max_steps=2)
    with pytest.raises(RuntimeError, match="rolled more times than allowed"):
        ballistic_deposit([5.0, 5.2], width=12, boundary="walls", initial_x=floor_x,
                          initial_y=[R, R], max_steps=1)
