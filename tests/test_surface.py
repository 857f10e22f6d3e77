"""Grains seen from above, and whether an avalanche reached the surface (hand-placed cases)."""

from __future__ import annotations

import numpy as np
import pytest

import comparison
from comparison.measure.surface import exposed_grains, reaches_surface
from comparison.runs.io import (
    CHECKPOINT_ROW_PREFIX,
    checkpoint_rows,
    read_events,
    write_events,
)
from engine_api import Geometry, InputError

R = 0.75


def _stack(width: float, boundary: str) -> Geometry:
    """Three floor discs touching in a row at x = 1, 2.5, 4 and two on top in the pockets."""
    lift = R + np.sqrt((2 * R) ** 2 - R**2)
    return Geometry(x=np.array([1.0, 2.5, 4.0, 1.75, 3.25]),
                    y=np.array([R, R, R, lift, lift]), radius=R, width=width, boundary=boundary)


def test_a_disc_under_two_others_is_hidden_and_the_rest_are_seen():
    assert exposed_grains(_stack(8.0, "walls")).tolist() == [True, False, True, True, True]


def test_a_disc_hidden_only_across_the_periodic_boundary():
    # The same stack shifted so that the hidden floor disc sits at x = 0.1 and its two
    # covering discs lie on either side of x = 0 (one wraps to x near L).
    geometry = _stack(8.0, "periodic")
    x = np.mod(geometry.x - 2.4, 8.0)
    shifted = Geometry(x=x, y=geometry.y, radius=R, width=8.0, boundary="periodic")
    assert exposed_grains(shifted).tolist() == [True, False, True, True, True]
    # With walls the disc near x = L does not reach over x = 0, so the strip
    # 0 <= x < 0.1 of the low disc has nothing above it.
    walled = Geometry(x=x, y=geometry.y, radius=R, width=8.0, boundary="walls")
    assert exposed_grains(walled)[1]


def test_a_lone_disc_far_below_a_high_one_beside_it_is_still_seen():
    geometry = Geometry(x=np.array([1.0, 3.0]), y=np.array([R, 10.0]), radius=R, width=6.0,
                        boundary="walls")
    assert exposed_grains(geometry).tolist() == [True, True]


def test_lattice_sites_on_top_of_their_columns():
    geometry = Geometry(x=np.array([0.0, 0.0, 1.0, 2.0, 2.0, 2.0]),
                        y=np.array([0.0, 1.0, 0.0, 0.0, 2.0, 1.0]), radius=0.5, width=3.0,
                        boundary="periodic", lattice=True)
    assert exposed_grains(geometry).tolist() == [False, True, True, False, True, False]


def test_reaches_surface_needs_a_moved_exposed_grain():
    exposed = np.array([True, False, True])
    assert reaches_surface(exposed, np.array([1, 2]))
    assert not reaches_surface(exposed, np.array([1]))
    assert not reaches_surface(exposed, np.zeros(0, dtype=np.int64))


def test_bad_samples_are_refused():
    with pytest.raises(InputError, match="samples_per_cell"):
        exposed_grains(_stack(8.0, "walls"), samples_per_cell=0)


def test_in_a_single_layer_every_avalanche_that_moves_reaches_the_surface(tmp_path):
    # 18 discs on a floor 30 cells wide (room for 21): one layer, every disc seen from
    # above, so an avalanche reaches the surface exactly when something moves.
    out = comparison.run(engine="pseudo", width=30, grains=18, events=40, seed=3,
                         out=tmp_path / "run", progress=False)
    table = read_events(out / "avalanches.parquet")
    assert (table["grains"] > 0).any()
    assert table["reached_surface"].tolist() == (table["grains"] > 0).astype(int).tolist()


def test_a_tall_pile_has_avalanches_that_stay_inside(tmp_path):
    # 300 discs 10 cells wide: a pile about 40 diameters tall, where some avalanches
    # die inside the bed and some reach the top.
    out = comparison.run(engine="pseudo", width=10, grains=300, events=60, seed=2,
                         out=tmp_path / "run", progress=False)
    reached = read_events(out / "avalanches.parquet")["reached_surface"]
    assert set(reached) == {0, 1}


def test_older_tables_and_checkpoints_read_as_not_measured(tmp_path):
    columns = {"event": np.arange(3), "removed": np.zeros(3, dtype=np.int64),
               "size": np.ones(3, dtype=np.int64), "grains": np.ones(3, dtype=np.int64),
               "lifetime": np.ones(3, dtype=np.int64), "packing_fraction": np.full(3, 0.8)}
    write_events(tmp_path / "avalanches.parquet", columns)
    assert read_events(tmp_path / "avalanches.parquet")["reached_surface"].tolist() == [-1] * 3
    rows = checkpoint_rows({CHECKPOINT_ROW_PREFIX + k: v for k, v in columns.items()}, "old")
    assert rows["reached_surface"].tolist() == [-1] * 3
    del columns["size"]
    with pytest.raises(InputError, match="no rows for size"):
        checkpoint_rows({CHECKPOINT_ROW_PREFIX + k: v for k, v in columns.items()}, "old")


def test_the_lattice_s_own_top_grains_are_the_exposed_sites_event_after_event():
    from comparison.runs.driver import surface_mask
    from comparison.runs.engines import deposit

    pile = deposit("lattice-a", grains=300, width=20, rng=np.random.default_rng(4))
    for _ in range(30):
        assert np.array_equal(surface_mask(pile), exposed_grains(pile.geometry()))
        pile.avalanche()


def test_a_small_disc_in_the_shadow_of_a_large_one_is_hidden():
    # A disc of radius 0.5 just below the top of one of radius 1.5 centred 0.6 away: its
    # whole outline lies under the large one's.  With one radius for both it would show.
    x, y = np.array([2.0, 2.6]), np.array([1.5, 1.9])
    dispersed = Geometry(x=x, y=y, radius=1.0, width=6.0, boundary="walls",
                         radii=np.array([1.5, 0.5]))
    assert exposed_grains(dispersed).tolist() == [True, False]
    same = Geometry(x=x, y=y, radius=1.0, width=6.0, boundary="walls")
    assert exposed_grains(same).tolist() == [True, True]
