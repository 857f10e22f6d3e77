"""LatticePile as an engine: deposition, invariants after every event, determinism, checkpoints."""

from __future__ import annotations

import numpy as np
import pytest

from comparison.runs import io
from engine_api import Event, Pile, Snapshot
from pseudo.lattice import LatticePile

ORDERS = ["random", "sweep", "sweep-down", "parallel", "queue"]
#: (update_order, examine) pairs exercised by the engine tests.
DYNAMICS = [(order, "neighbours") for order in ORDERS] + [
    ("random", "all"),
    ("sweep", "all"),
    ("sweep-down", "all"),
]


def small_pile(model: str = "A", seed: int = 3, **options) -> LatticePile:
    return LatticePile.deposit(grains=160, width=12, rng=seed, model=model, **options)


def test_is_a_pile_with_a_lattice_snapshot() -> None:
    pile = small_pile()
    assert isinstance(pile, Pile)
    snapshot = pile.snapshot()
    assert isinstance(snapshot, Snapshot)
    assert snapshot.lattice
    assert snapshot.radius == 0.5
    assert snapshot.width == 12.0
    assert snapshot.boundary == "periodic"
    assert snapshot.source == "lattice-a"
    assert snapshot.n == 160
    assert np.array_equal(snapshot.x, np.round(snapshot.x))
    assert np.array_equal(snapshot.y, np.round(snapshot.y))
    assert pile.parameters()["model"] == "A"


@pytest.mark.parametrize("deposition", ["model", "rules-a", "rules-b", "restructuring"])
def test_deposition_is_at_rest_without_overlap(deposition: str) -> None:
    for model in "AB":
        pile = small_pile(model, deposition=deposition)
        x, y = pile.sites()
        assert np.unique(y * 12 + x).size == 160
        assert pile.unstable_count() == 0


def test_initial_pattern_is_the_same_for_both_models() -> None:
    for seed in range(5):
        a = small_pile("A", seed)
        b = small_pile("B", seed)
        assert np.array_equal(a.sites()[0], b.sites()[0])
        assert np.array_equal(a.sites()[1], b.sites()[1])


def test_restructuring_deposition_fills_solid_columns() -> None:
    # Every grain rests on the one below: no vacant site under any grain.
    pile = small_pile(deposition="restructuring")
    occupation = pile.occupation()
    heights = occupation.sum(axis=0)
    for column in range(12):
        assert occupation[: heights[column], column].all()


#: Below-surface density of a model-A deposit, L = 30, N = 1200 (measured, see the test).
MODEL_DEPOSIT_DENSITY, MODEL_DEPOSIT_TOLERANCE = 0.910, 0.04


def test_model_deposition_leaves_holes() -> None:
    pile = LatticePile.deposit(grains=1200, width=30, rng=5, model="A")
    occupation = pile.occupation()
    top = occupation.shape[0] - np.argmax(occupation[::-1], axis=0)
    below = sum(int(occupation[: top[c], c].size) for c in range(30))
    # Seeds 0-39 at this L and N: 0.910 +- 0.009 (one deviation), 0.893 to 0.929;
    # 0.04 is four deviations.  The restructuring deposition (no holes) gives 1.0.
    assert abs(1200 / below - MODEL_DEPOSIT_DENSITY) < MODEL_DEPOSIT_TOLERANCE


def check_supports(pile: LatticePile, snapshot: Snapshot) -> None:
    x, y = pile.sites()
    site = {(int(a), int(b)): k for k, (a, b) in enumerate(zip(x, y, strict=True))}
    for k in range(pile.n):
        if y[k] == 0:
            assert snapshot.support_left[k] == snapshot.support_right[k] == -1
        elif (x[k], y[k] - 1) in site:
            below = site[(x[k], y[k] - 1)]
            assert snapshot.support_left[k] == snapshot.support_right[k] == below
        else:
            for side, dx in ((snapshot.support_left[k], -1), (snapshot.support_right[k], 1)):
                assert side == -3 or side >= 0
                if side >= 0:
                    assert (x[k] - x[side]) % 12 in {(-dx) % 12}
                    assert abs(y[k] - y[side]) <= 1


@pytest.mark.parametrize(("order", "examine"), DYNAMICS)
@pytest.mark.parametrize("model", ["A", "B"])
def test_invariants_after_every_event(model: str, order: str, examine: str) -> None:
    pile = small_pile(model, update_order=order, examine=examine)
    for _ in range(150):
        x_before, y_before = pile.sites()
        event = pile.avalanche()
        x_after, y_after = pile.sites()
        assert isinstance(event, Event)
        # Grain count conserved, one grain per site.
        assert x_after.shape == (160,)
        assert np.unique(y_after * 12 + x_after).size == 160
        # Every grain at rest by its model's rules.
        assert pile.unstable_count() == 0
        # The removed grain came from the floor row; other floor grains stayed.
        assert event.removed_xy[1] == 0.0
        assert y_before[event.removed] == 0
        assert (x_before[event.removed], y_before[event.removed]) == event.removed_xy
        assert (x_after[event.removed], y_after[event.removed]) == event.replaced_xy
        on_floor = (y_before == 0) & (np.arange(160) != event.removed)
        assert np.array_equal(x_after[on_floor], x_before[on_floor])
        assert np.all(y_after[on_floor] == 0)
        # Grains move only down: one site per move.
        others = np.arange(160) != event.removed
        assert np.all(y_after[others] <= y_before[others])
        drop = int(np.sum(y_before[others] - y_after[others]))
        assert drop == event.size
        # Event bookkeeping.
        assert event.grains == event.moved.size == np.unique(event.moved).size
        assert event.grains <= event.size
        assert event.lifetime <= event.size
        assert (event.size == 0) == (event.lifetime == 0)
        moved_mask = np.zeros(160, bool)
        moved_mask[event.moved] = True
        changed = (x_after != x_before) | (y_after != y_before)
        changed[event.removed] = False
        assert np.array_equal(changed & ~moved_mask, np.zeros(160, bool))
    check_supports(pile, pile.snapshot())


def test_removal_column_takes_the_lowest_grain_of_a_column() -> None:
    pile = small_pile("B", removal="column")
    for _ in range(50):
        x_before, y_before = pile.sites()
        event = pile.avalanche()
        column = x_before == event.removed_xy[0]
        assert event.removed_xy[1] == y_before[column].min()
        assert pile.unstable_count() == 0


def events_of(pile: LatticePile, count: int) -> list[tuple]:
    out = []
    for _ in range(count):
        e = pile.avalanche()
        out.append((e.removed, e.size, e.grains, e.lifetime, e.moved.tobytes(), e.replaced_xy))
    return out


@pytest.mark.parametrize("order", ORDERS)
def test_same_seed_same_bytes_and_different_seeds_differ(order: str) -> None:
    first = small_pile("A", 11, update_order=order)
    second = small_pile("A", 11, update_order=order)
    assert events_of(first, 100) == events_of(second, 100)
    assert io.npz_bytes(first.checkpoint()) == io.npz_bytes(second.checkpoint())
    assert io.npz_bytes(io.snapshot_arrays(first.snapshot())) == io.npz_bytes(
        io.snapshot_arrays(second.snapshot())
    )
    other = small_pile("A", 12, update_order=order)
    assert events_of(other, 100) != events_of(small_pile("A", 11, update_order=order), 100)


@pytest.mark.parametrize(("order", "examine"), DYNAMICS)
@pytest.mark.parametrize("model", ["A", "B"])
def test_checkpoint_restores_bit_identical_future(
    tmp_path, model: str, order: str, examine: str
) -> None:
    pile = small_pile(model, 21, update_order=order, examine=examine)
    events_of(pile, 40)
    path = tmp_path / "state.npz"
    io.write_npz(path, pile.checkpoint())
    expected = events_of(pile, 120)
    restored = LatticePile.from_checkpoint(io.read_npz(path))
    assert restored.parameters() == pile.parameters()
    assert events_of(restored, 120) == expected
    assert np.array_equal(restored.sites()[0], pile.sites()[0])
    assert np.array_equal(restored.sites()[1], pile.sites()[1])


def test_bad_input_raises_value_error() -> None:
    with pytest.raises(ValueError, match="model"):
        LatticePile.deposit(grains=10, width=5, model="C")
    with pytest.raises(ValueError, match="update_order"):
        LatticePile.deposit(grains=10, width=5, update_order="chaos")
    with pytest.raises(ValueError, match="boundary"):
        LatticePile.deposit(grains=10, width=5, boundary="walls")
    with pytest.raises(ValueError, match="width"):
        LatticePile.deposit(grains=10, width=2)
    with pytest.raises(ValueError, match="grains"):
        LatticePile.deposit(grains=0, width=5)
    with pytest.raises(ValueError, match="deposition"):
        LatticePile.deposit(grains=10, width=5, deposition="glue")
    with pytest.raises(ValueError, match="examine"):
        LatticePile.deposit(grains=10, width=5, examine="some")
    with pytest.raises(ValueError, match="queue"):
        LatticePile.deposit(grains=10, width=5, update_order="queue", examine="all")
    with pytest.raises(ValueError, match="no option delta"):
        LatticePile.deposit(grains=10, width=5, delta=0.1)
    with pytest.raises(ValueError, match="removal"):
        LatticePile.deposit(grains=10, width=5, removal="top")
    with pytest.raises(ValueError, match="one site"):
        LatticePile.from_sites([0, 0], [0, 0], width=5)
    with pytest.raises(ValueError, match="0 <= x"):
        LatticePile.from_sites([5], [0], width=5)
    with pytest.raises(ValueError, match="checkpoint lacks"):
        LatticePile.from_checkpoint({"x": np.zeros(1)})


def test_grid_grows_without_changing_results() -> None:
    # A tall thin pile: the grid must grow above the highest grain; the
    # events must not depend on the grid height (rows above count as vacant).
    pile = LatticePile.deposit(grains=300, width=3, rng=4, model="A")
    twin = LatticePile.from_checkpoint(pile.checkpoint())
    twin._rebuild_grid(4 * pile._grid.shape[0])
    assert events_of(pile, 200) == events_of(twin, 200)


@pytest.mark.parametrize(("order", "examine"), [("random", "neighbours"), ("sweep", "all")])
@pytest.mark.parametrize("model", ["A", "B"])
def test_batch_of_avalanches_equals_the_event_loop(model: str, order: str, examine: str) -> None:
    looped = small_pile(model, 31, update_order=order, examine=examine)
    batched = small_pile(model, 31, update_order=order, examine=examine)
    events = [looped.avalanche() for _ in range(600)]
    table = batched.avalanches(600)
    assert table["size"].tolist() == [e.size for e in events]
    assert table["grains"].tolist() == [e.grains for e in events]
    assert table["lifetime"].tolist() == [e.lifetime for e in events]
    assert table["removed"].tolist() == [e.removed for e in events]
    assert [
        (float(x), float(y)) for x, y in zip(table["replaced_x"], table["replaced_y"], strict=True)
    ] == [e.replaced_xy for e in events]
    assert np.array_equal(looped.sites()[0], batched.sites()[0])
    assert np.array_equal(looped.sites()[1], batched.sites()[1])
    assert io.npz_bytes(looped.checkpoint()) == io.npz_bytes(batched.checkpoint())
    assert batched.unstable_count() == 0
