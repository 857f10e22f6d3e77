"""The fall-and-roll landing of a re-dropped disc (reference.landing), on hand-placed piles
whose answers follow from the geometry, and its invariants on random piles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from reference.landing import landing_position

R = 1.0 / math.sqrt(2.0) + 1e-6


def _land(discs, x0, *, width=20.0, periodic=False, radius=R, radii=None):
    discs = np.asarray(discs, dtype=np.float64).reshape(-1, 2)
    radii = np.full(len(discs), R) if radii is None else np.asarray(radii, dtype=np.float64)
    return landing_position(discs[:, 0], discs[:, 1], radii, x0, radius, width=width,
                            periodic=periodic)


def test_an_empty_bin_puts_the_disc_on_the_floor_below_the_drop():
    assert _land(np.zeros((0, 2)), 7.25) == (7.25, R)


@pytest.mark.parametrize(("x0", "side"), [(5.2, 1.0), (4.8, -1.0)])
def test_a_disc_dropped_off_the_top_of_a_floor_disc_rolls_down_that_side(x0, side):
    x, y = _land([(5.0, R)], x0)
    assert x == pytest.approx(5.0 + side * 2.0 * R, abs=1e-12)
    assert y == pytest.approx(R, abs=1e-12)


@pytest.mark.parametrize("x0", [5.05, 5.4, 5.95, 6.3, 6.7])
def test_every_drop_over_the_inner_halves_of_two_floor_discs_ends_in_their_notch(x0):
    left, right = 5.0, 5.0 + 2.5 * R  # a gap narrower than a disc
    x, y = _land([(left, R), (right, R)], x0)
    half = 0.5 * (right - left)
    assert x == pytest.approx(0.5 * (left + right), abs=1e-12)
    assert y == pytest.approx(R + math.sqrt(4.0 * R * R - half * half), abs=1e-12)


def test_a_gap_wider_than_a_disc_lets_it_reach_the_floor_against_the_disc_it_rolled_off():
    left, right = 5.0, 5.0 + 4.5 * R
    x, y = _land([(left, R), (right, R)], left + 0.3)
    assert (x, y) == (pytest.approx(left + 2.0 * R, abs=1e-12), pytest.approx(R, abs=1e-12))


def test_a_disc_rolling_off_a_disc_falls_and_rolls_on_over_the_next():
    # A disc held high (placed by hand) and a floor disc to its right: the dropped disc
    # rolls off the high one's right side, falls onto the floor disc left of its top and
    # rolls down that disc's left side to the floor.
    high, low = (5.0, 5.0), (5.0 + 2.0 * R + 0.5, R)
    x, y = _land([high, low], 5.1)
    assert (x, y) == (pytest.approx(low[0] - 2.0 * R, abs=1e-12), pytest.approx(R, abs=1e-12))


def test_a_side_wall_stops_a_disc_rolling_towards_it():
    x, y = _land([(1.5, R)], 1.4)
    assert x == pytest.approx(R, abs=1e-12)
    assert math.hypot(x - 1.5, y - R) == pytest.approx(2.0 * R, abs=1e-12)


def test_a_periodic_bin_finds_the_notch_across_its_edge():
    width = 20.0
    x, y = _land([(0.4, R), (width - 1.0, R)], width - 0.2, width=width, periodic=True)
    centre = 0.5 * (0.4 + width + width - 1.0) % width
    assert x == pytest.approx(centre, abs=1e-12)
    assert 0.0 <= x < width
    half = 0.5 * 1.4
    assert y == pytest.approx(R + math.sqrt(4.0 * R * R - half * half), abs=1e-12)


def test_a_larger_disc_touches_at_the_sum_of_the_radii():
    x, y = _land([(5.0, R), (5.0 + 2.5 * R, R)], 6.0, radius=1.2 * R)
    for px in (5.0, 5.0 + 2.5 * R):
        assert math.hypot(x - px, y - R) == pytest.approx(2.2 * R, abs=1e-12)


def _random_pile(rng, width, count, periodic):
    """A hard-disc pile built by the same landing rule (each disc dropped at random x)."""
    xs, ys = [], []
    for _ in range(count):
        x, y = landing_position(np.array(xs), np.array(ys), np.full(len(xs), R),
                                float(rng.uniform(0.0, width)), R, width=width,
                                periodic=periodic)
        xs.append(x)
        ys.append(y)
    return np.array(xs), np.array(ys)


def _images(dx, width, periodic):
    return dx - width * np.round(dx / width) if periodic else dx


def _balanced_by_two(normals: list[np.ndarray]) -> bool:
    """Whether two of the unit contact normals (pointing at the disc) can carry its
    weight without friction: ``a n_i + b n_j = (0, 1)`` with ``a, b >= 0``."""
    for i in range(len(normals)):
        for j in range(i + 1, len(normals)):
            matrix = np.column_stack([normals[i], normals[j]])
            if abs(np.linalg.det(matrix)) < 1e-12:
                continue
            a, b = np.linalg.solve(matrix, [0.0, 1.0])
            if a >= -1e-9 and b >= -1e-9:
                return True
    return False


@pytest.mark.parametrize("periodic", [True, False])
def test_on_random_piles_every_landing_is_free_of_overlap_and_at_rest(periodic):
    rng = np.random.default_rng(3)
    width = 13.0
    xs, ys = _random_pile(rng, width, 150, periodic)
    for k in range(len(xs)):
        # Only the discs placed before it were there when it landed.
        dx = _images(xs[:k] - xs[k], width, periodic)
        dy = ys[:k] - ys[k]
        distance = np.hypot(dx, dy)
        assert distance.min(initial=np.inf) >= 2.0 * R - 1e-9, k
        if ys[k] <= R + 1e-12:
            continue  # on the floor
        touching = np.flatnonzero(distance <= 2.0 * R + 1e-9)
        normals = [np.array([-dx[j], -dy[j]]) / distance[j] for j in touching]
        if not periodic:
            normals += [np.array([1.0, 0.0])] * bool(abs(xs[k] - R) < 1e-9)
            normals += [np.array([-1.0, 0.0])] * bool(abs(xs[k] - (width - R)) < 1e-9)
        assert _balanced_by_two(normals), (k, xs[k], ys[k], touching)
    # The pile is a pile: it fills the bin's width and grows in height.
    assert ys.max() > 8.0 * R
