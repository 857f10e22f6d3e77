"""Engines started from one another's snapshots, and the event-by-event comparison."""

from __future__ import annotations

import numpy as np
import pytest

from engine_api import InputError, Snapshot
from pseudo.discs import DiscPile
from reference.pile import RigidPile

#: A pseudo-dynamics pile has exact contacts: separations at least 2R up to rounding.
EXACT_CONTACT = 1e-9
#: The DEM engines are soft or slop-limited: overlaps of order mg/k_n or the slop
#: (1e-3 d), far below 1 % of a diameter in a pile a few rows deep.
DEM_OVERLAP = 0.01


def _largest_overlap(pile) -> float:
    """Largest overlap of two discs, in diameters (0 if none), by all pairs."""
    g = pile.geometry()
    dx = g.x[:, None] - g.x[None, :]
    if g.periodic:
        dx -= g.width * np.round(dx / g.width)
    distance = np.hypot(dx, g.y[:, None] - g.y[None, :])
    np.fill_diagonal(distance, np.inf)
    return max(0.0, float(2 * g.radius - distance.min()) / (2 * g.radius))


@pytest.fixture(scope="module")
def pseudo_walls() -> Snapshot:
    return DiscPile.deposit(grains=40, width=8, rng=3, boundary="walls").snapshot()


@pytest.fixture(scope="module")
def pymunk_walls() -> Snapshot:
    return RigidPile.deposit(grains=40, width=8, rng=3).snapshot()


def test_pseudo_resettles_its_own_packing_in_place(pseudo_walls):
    pile = DiscPile.from_snapshot(pseudo_walls, rng=1)
    assert pile.settling_displacement.max() < EXACT_CONTACT
    assert _largest_overlap(pile) < EXACT_CONTACT


def test_pymunk_snapshot_comes_to_rest_in_pseudo(pymunk_walls):
    pile = DiscPile.from_snapshot(pymunk_walls, rng=1, boundary="walls")
    assert _largest_overlap(pile) < EXACT_CONTACT
    # Every disc held on at least one side (jammed discs have no support on the
    # other), and the settled state is a fixed point: loading it again moves nothing.
    left, right = pile.supports()
    assert not np.any((left == -3) & (right == -3))
    again = DiscPile.from_snapshot(pile.snapshot(), rng=1)
    assert again.settling_displacement.max() == 0.0
    assert pile.settling_displacement.shape == (40,)


def test_pseudo_snapshot_comes_to_rest_in_pymunk(pseudo_walls):
    pile = RigidPile.from_snapshot(pseudo_walls, rng=1)
    assert pile.last_relaxation["settle"].at_rest
    assert _largest_overlap(pile) < DEM_OVERLAP
    # The floor discs stay frozen where they were.
    on_floor = pseudo_walls.y <= pseudo_walls.radius + 1e-9
    assert np.array_equal(pile.frozen, on_floor)


def test_pymunk_resettles_its_own_packing_nearly_in_place(pymunk_walls):
    pile = RigidPile.from_snapshot(pymunk_walls, rng=1)
    # Rebuilding the space loses the warm-start impulses only: well below the 0.1 d
    # threshold at which a disc counts as displaced.
    assert pile.settling_displacement.max() / (2 * pymunk_walls.radius) < 0.02


@pytest.mark.parametrize("asked", [{"width": 9}, {"boundary": "periodic"}])
def test_other_width_or_boundary_is_refused(pseudo_walls, asked):
    with pytest.raises(InputError, match="asked for"):
        DiscPile.from_snapshot(pseudo_walls, **asked)
    with pytest.raises(InputError, match="asked for"):
        RigidPile.from_snapshot(pseudo_walls, **asked)


def test_periodic_snapshot_cannot_start_pymunk():
    periodic = DiscPile.deposit(grains=20, width=8, rng=1).snapshot()
    with pytest.raises(InputError, match="walls only"):
        RigidPile.from_snapshot(periodic)


def test_removal_response_leaves_the_pile_unchanged(pseudo_walls):
    pile = DiscPile.from_snapshot(pseudo_walls, rng=1)
    before = pile.geometry()
    falls = []
    for removed in pile.floor_grains():
        x, y = pile.removal_response(int(removed))
        assert np.isnan(x[removed]) and np.isnan(y[removed])
        assert np.array_equal(pile.geometry().x, before.x)
        assert np.array_equal(pile.geometry().y, before.y)
        falls.append(np.nanmax(before.y - y))
    # Some floor disc carries others, which fall when it goes (and none rises).
    assert max(falls) > 0.1
    assert min(falls) >= 0.0


@pytest.mark.slow
@pytest.mark.parametrize("boundary", ["periodic", "walls"])
def test_lammps_loads_each_engine_and_each_loads_lammps(boundary):
    from reference.lammps import LammpsPile

    pseudo = DiscPile.deposit(grains=40, width=8, rng=3, boundary=boundary).snapshot()
    with LammpsPile.deposit(grains=40, width=8, rng=3, boundary=boundary) as source:
        lammps = source.snapshot()
    sources = [pseudo, lammps]
    if boundary == "walls":
        sources.append(RigidPile.deposit(grains=40, width=8, rng=3).snapshot())
    for snapshot in sources:
        with LammpsPile.from_snapshot(snapshot, rng=1) as pile:
            assert pile.last_relaxation["settle"].at_rest
            assert pile.max_overlap() < DEM_OVERLAP
            assert np.array_equal(pile.frozen, snapshot.y <= snapshot.radius + 1e-9)
    assert _largest_overlap(DiscPile.from_snapshot(lammps, rng=1)) < EXACT_CONTACT
    if boundary == "walls":
        pile = RigidPile.from_snapshot(lammps, rng=1)
        assert pile.last_relaxation["settle"].at_rest
        assert _largest_overlap(pile) < DEM_OVERLAP


@pytest.mark.slow
def test_lammps_removal_response_starts_from_the_same_state():
    from reference.lammps import LammpsPile

    with LammpsPile.deposit(grains=40, width=8, rng=3) as pile:
        floor = np.flatnonzero(pile.frozen)
        first = pile.removal_response(int(floor[0]))
        pile.removal_response(int(floor[1]))
        again = pile.removal_response(int(floor[0]))
        assert np.array_equal(first[0], again[0], equal_nan=True)
        assert np.array_equal(first[1], again[1], equal_nan=True)
