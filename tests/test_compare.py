"""Engines started from one another's snapshots, and the event-by-event comparison."""

from __future__ import annotations

import numpy as np
import pytest

from comparison.cli import main
from comparison.runs import compare as compare_runs
from comparison.runs.io import write_snapshot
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


# -- the comparison ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def start_walls() -> Snapshot:
    return DiscPile.deposit(grains=120, width=12, rng=4, boundary="walls").snapshot()


def test_an_engine_compared_with_itself_agrees_exactly(start_walls):
    result = compare_runs.compare(["pseudo", "pseudo", "pymunk", "pymunk"], start_walls,
                                  removals=6, seed=2)
    assert result.engines == ("pseudo", "pseudo#2", "pymunk", "pymunk#2")
    for a, b in (("pseudo", "pseudo#2"), ("pymunk", "pymunk#2")):
        metrics = [compare_runs.pair_metrics(x, y)
                   for x, y in zip(result.responses[a], result.responses[b], strict=True)]
        assert all(m["jaccard"] == 1.0 for m in metrics)
        correlations = [m["correlation"] for m in metrics if np.isfinite(m["correlation"])]
        assert all(c == 1.0 for c in correlations)
    # Not vacuous: some pseudo removal displaces enough grains for a correlation.
    assert any(r.size >= 3 for r in result.responses["pseudo"])


def test_the_same_removals_for_every_engine(start_walls):
    result = compare_runs.compare(["pseudo", "pymunk"], start_walls, removals=5, seed=7)
    table = compare_runs.engine_table(result)
    by_engine = {name: [r for r, e in zip(table["removed"], table["engine"], strict=True)
                        if e == name] for name in result.engines}
    assert by_engine["pseudo"] == by_engine["pymunk"] == result.removals.tolist()
    assert len(set(result.removals.tolist())) == 5
    for name in result.engines:
        assert set(result.removals) <= set(compare_runs.floor_of(result.starts[0][name]))
    # The draw is the seed's: the same seed the same grains, another seed others.
    floor = compare_runs.floor_of(start_walls)
    assert np.array_equal(compare_runs.draw_removals(floor, 5, 7), result.removals)
    assert not np.array_equal(compare_runs.draw_removals(floor, 5, 8), result.removals)


def _response(displacement, threshold=0.1):
    displacement = np.asarray(displacement, dtype=float)
    return compare_runs.Response(displacement=displacement,
                                 displaced=np.flatnonzero(displacement > threshold),
                                 packing_change=0.0)


def test_pair_metrics_by_hand():
    # Displaced sets {1, 2, 3} and {2, 3, 4}: 2 shared of 4 -> Jaccard 1/2.
    first = _response([0.0, 0.5, 1.0, 1.5, 0.0])
    second = _response([0.0, 0.0, 1.0, 1.5, 0.5])
    metrics = compare_runs.pair_metrics(first, second)
    assert metrics["jaccard"] == 0.5
    assert metrics["size_ratio"] == 1.0
    assert not metrics["both_quiet"]
    # Pearson over grains 1..4: (0.5, 1, 1.5, 0) against (0, 1, 1.5, 0.5); both have
    # mean 0.75, sum of squared deviations 1.25 and the cross sum 1.0: r = 0.8
    # (tolerance: rounding of the sums).
    assert metrics["correlation"] == pytest.approx(0.8, abs=1e-12)
    quiet = _response(np.zeros(20))
    large = _response(np.r_[np.ones(11), np.zeros(9)])
    assert compare_runs.pair_metrics(quiet, quiet)["jaccard"] == 1.0
    assert compare_runs.pair_metrics(quiet, quiet)["both_quiet"]
    assert compare_runs.pair_metrics(quiet, large)["one_quiet_other_large"]
    assert compare_runs.pair_metrics(quiet, large)["jaccard"] == 0.0


def _run(argv, capsys):
    status = main(argv)
    return status, capsys.readouterr().err


def test_same_seed_same_bytes(tmp_path, capsys):
    argv = ["compare", "--engines", "pseudo,pymunk", "--grains", "120", "--width", "12",
            "--seed", "3", "--removals", "4"]
    assert _run([*argv, "--out", str(tmp_path / "a")], capsys)[0] == 0
    assert _run([*argv, "--out", str(tmp_path / "b")], capsys)[0] == 0
    for name in ("compare.parquet", "pairs.parquet"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    import pandas as pd

    table = pd.read_parquet(tmp_path / "a" / "compare.parquet")
    assert len(table) == 8 and set(table["engine"]) == {"pseudo", "pymunk"}
    assert all(len(d) == 120 for d in table["displacement"])


def test_several_starts_pool_their_removals(tmp_path, capsys):
    argv = ["compare", "--engines", "pseudo,pymunk", "--grains", "120", "--width", "12",
            "--seed", "3", "--removals", "3", "--starts", "2", "--out", str(tmp_path / "two")]
    assert _run(argv, capsys)[0] == 0
    import pandas as pd

    table = pd.read_parquet(tmp_path / "two" / "compare.parquet")
    assert table["start"].tolist() == [0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1]
    # The second start is the deposit of seed 4 and its draw is seed 4's.
    second = DiscPile.deposit(grains=120, width=12, rng=4, boundary="walls").snapshot()
    drawn = table[(table["start"] == 1) & (table["engine"] == "pseudo")]["removed"].tolist()
    result = compare_runs.compare(["pseudo", "pymunk"], second, removals=3, seed=4)
    assert drawn == result.removals.tolist()


@pytest.fixture
def snapshot_file(tmp_path, start_walls):
    path = tmp_path / "start.npz"
    write_snapshot(path, start_walls)
    return path


@pytest.mark.parametrize(("extra", "message"), [
    (["--engines", "pseudo,nonesuch"], "unknown engine"),
    (["--engines", "pseudo,lattice-a"], "cannot start from a snapshot"),
    (["--engines", "pseudo", "--width", "13"], "wide"),
    (["--engines", "pseudo", "--boundary", "periodic"], "sides"),
    (["--engines", "pseudo", "--removals", "500"], "floor"),
])
def test_bad_input_one_line_exit_2_nothing_written(tmp_path, capsys, snapshot_file, extra,
                                                   message):
    argv = ["compare", "--from", str(snapshot_file), "--removals", "2",
            "--out", str(tmp_path / "out"), *extra]
    status, err = _run(argv, capsys)
    assert status == 2
    assert message in err and err.count("\n") == 1
    assert not (tmp_path / "out").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["start.npz"]


def test_existing_output_folder_is_refused_untouched(tmp_path, capsys, snapshot_file):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    status, err = _run(["compare", "--from", str(snapshot_file), "--engines", "pseudo",
                        "--removals", "2", "--out", str(out)], capsys)
    assert status == 2 and "exists" in err and err.count("\n") == 1
    assert [p.name for p in out.iterdir()] == ["keep.txt"]


def test_pymunk_with_a_periodic_start_is_refused(tmp_path, capsys):
    status, err = _run(["compare", "--engines", "pseudo,pymunk", "--grains", "60",
                        "--width", "8", "--boundary", "periodic", "--removals", "2",
                        "--out", str(tmp_path / "out")], capsys)
    assert status == 2 and "walls" in err
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_lammps_compared_with_itself_and_with_pseudo():
    start = DiscPile.deposit(grains=60, width=8, rng=5).snapshot()
    result = compare_runs.compare(["lammps", "lammps", "pseudo"], start, removals=3, seed=1)
    for x, y in zip(result.responses["lammps"], result.responses["lammps#2"], strict=True):
        assert np.array_equal(x.displacement, y.displacement)
        assert compare_runs.pair_metrics(x, y)["jaccard"] == 1.0
    document = compare_runs.summary(result)
    assert set(document["pairs"]) == {"lammps-lammps#2", "lammps-pseudo", "lammps#2-pseudo"}
    # Settling a pseudo packing into LAMMPS loads its springs (overlaps ~ mg/k_n): far
    # below the 0.1 d at which a grain would count as displaced.
    assert document["engines_summary"]["lammps"]["settling_largest"] < 0.1


def test_summary_by_hand():
    quiet = _response(np.zeros(5))
    first = _response([0.0, 0.5, 1.0, 1.5, 0.0])
    second = _response([0.0, 0.0, 1.0, 1.5, 0.5])
    result = compare_runs.Comparison(
        engines=("a", "b"), removals=np.array([0, 4]), removed_xy=np.zeros((2, 2)),
        threshold=0.1, seed=0, responses={"a": [quiet, first], "b": [quiet, second]},
        settling={"a": np.array([0.0, 0.2, 0.4]), "b": np.zeros(3)}, starts=[],
        start_index=np.zeros(2, dtype=np.int64))
    document = compare_runs.summary(result, resamples=50)
    pair = document["pairs"]["a-b"]
    # Jaccard 1 (both quiet) and 1/2: median 3/4; over the moving removal only, 1/2.
    assert pair["median_jaccard"] == 0.75
    assert pair["median_jaccard_moving"] == 0.5
    assert pair["both_quiet_fraction"] == 0.5
    assert document["engines_summary"]["a"]["settling_largest"] == 0.4
    assert document["engines_summary"]["a"]["settling_median"] == 0.2


# -- engine options and readings of one engine ------------------------------------------


def test_a_reading_at_the_default_value_is_the_engine_itself(start_walls):
    result = compare_runs.compare(["pseudo", "pseudo:delta=0.1", "pseudo:delta=0.05"],
                                  start_walls, removals=6, seed=2)
    assert result.engines == ("pseudo", "pseudo:delta=0.1", "pseudo:delta=0.05")
    assert result.options["pseudo:delta=0.05"]["delta"] == 0.05
    assert result.options["pseudo:delta=0.1"] == result.options["pseudo"]
    for a, b in zip(result.responses["pseudo"], result.responses["pseudo:delta=0.1"],
                    strict=True):
        assert np.array_equal(a.displacement, b.displacement)
    # Not vacuous: the other step length is another dynamics, and it shows.
    assert any(not np.array_equal(a.displacement, b.displacement)
               for a, b in zip(result.responses["pseudo"],
                               result.responses["pseudo:delta=0.05"], strict=True))


def test_common_options_go_to_the_engines_that_take_them(tmp_path, capsys, snapshot_file):
    import json

    out = tmp_path / "out"
    status, _ = _run(["compare", "--from", str(snapshot_file), "--engines",
                      "pseudo,pymunk,pymunk:friction=0.9", "--removals", "2",
                      "--friction", "0.2", "--delta", "0.05", "--out", str(out)], capsys)
    assert status == 0
    document = json.loads((out / "compare.json").read_text())
    assert document["options"]["pseudo"]["delta"] == 0.05
    assert "friction" not in document["options"]["pseudo"]
    assert document["options"]["pymunk"]["friction"] == 0.2
    assert document["options"]["pymunk:friction=0.9"]["friction"] == 0.9  # its own wins
    assert "--friction 0.2" in document["command"] and "--delta 0.05" in document["command"]


@pytest.mark.parametrize(("engines", "extra", "message"), [
    ("pseudo,pymunk", ["--stiffness", "3e4"], "none of the engines"),
    ("pseudo:friction=0.5", [], "not to pseudo"),
    ("pseudo:colour=red", [], "unknown engine option"),
    ("pseudo:delta", [], "OPTION=VALUE"),
    ("pseudo:delta=fast", [], "takes a number"),
    ("pseudo:update_order=upwards", [], "not one of"),
    ("pseudo:boundary=periodic", [], "fixed by the common start"),
    ("pseudo:delta=0.9", [], "delta"),
])
def test_bad_engine_options_one_line_exit_2_nothing_written(tmp_path, capsys, snapshot_file,
                                                            engines, extra, message):
    argv = ["compare", "--from", str(snapshot_file), "--engines", engines, "--removals", "2",
            "--out", str(tmp_path / "out"), *extra]
    status, err = _run(argv, capsys)
    assert status == 2
    assert message in err and err.count("\n") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["start.npz"]


# -- the chained comparison --------------------------------------------------------------


@pytest.mark.parametrize("boundary", ["periodic", "walls"])
def test_avalanche_at_removes_the_nearest_floor_grain_and_drops_it_there(boundary):
    pile = DiscPile.deposit(grains=120, width=12, rng=6, boundary=boundary)
    floor = pile.floor_grains()
    x = pile.geometry().x
    target = int(floor[len(floor) // 2])
    event = pile.avalanche_at(float(x[target]) + 0.01, 5.5)
    assert event.removed == target
    # Dropped at x = 5.5, it lands where it rolls to: within a few diameters of it.
    assert abs(pile.geometry().x[target] - 5.5) < 4 * 2 * pile.params.radius
    # Across the periodic seam the nearest floor grain is found by the minimum image.
    if boundary == "periodic":
        floor = pile.floor_grains()
        x = pile.geometry().x
        lowest = int(floor[np.argmin(x[floor])])
        highest = int(floor[np.argmax(x[floor])])
        expected = lowest if x[lowest] < 12.0 - x[highest] else highest
        assert pile.avalanche_at(0.0, 3.0).removed == expected


def test_nearest_floor_grain_and_drop_position_by_hand():
    from engine_api import drop_position, nearest_floor_grain

    x = np.array([0.5, 3.0, 9.8, 5.0])
    assert nearest_floor_grain(np.array([0, 1, 2]), x, 9.9, 10.0, periodic=True) == 2
    # At 0.2: 0.3 from 0.5 and 0.4 from 9.8 across the seam; at 0.1: 0.4 and 0.3.
    assert nearest_floor_grain(np.array([0, 1, 2]), x, 0.2, 10.0, periodic=True) == 0
    assert nearest_floor_grain(np.array([0, 1, 2]), x, 0.1, 10.0, periodic=True) == 2
    # 0.1 from grain 2 (9.8) across the seam, 0.4 from grain 0 (0.5).
    assert nearest_floor_grain(np.array([0, 2]), x, 9.9 + 10.0, 10.0, periodic=True) == 2
    assert nearest_floor_grain(np.array([0, 2]), x, 9.95, 10.0, periodic=False) == 2
    # Equal distances go to the lower index: 4.0 is 1 from grains 1 and 3.
    assert nearest_floor_grain(np.array([3, 1]), x, 4.0, 10.0, periodic=False) == 1
    assert drop_position(10.25, 10.0, 0.7, periodic=True) == pytest.approx(0.25, abs=1e-12)
    assert drop_position(-0.5, 10.0, 0.7, periodic=True) == 9.5
    assert drop_position(9.9, 10.0, 0.7, periodic=False) == 9.3
    assert drop_position(0.0, 10.0, 0.7, periodic=False) == 0.7


def test_a_chain_of_an_engine_with_itself_is_identical_at_every_event(start_walls):
    result = compare_runs.chain(["pseudo", "pseudo", "pymunk", "pymunk"], start_walls,
                                events=8, seed=3)
    for a, b in (("pseudo", "pseudo#2"), ("pymunk", "pymunk#2")):
        assert np.array_equal(result.positions[a], result.positions[b])
        assert np.array_equal(result.removed[a], result.removed[b])
        assert np.all(compare_runs.same_place_fraction(result, a, b) == 1.0)
    # Not vacuous: the chains do move, and the two engines' states part.
    assert sum(d.size for d in result.displaced["pseudo"]) > 0
    assert compare_runs.same_place_fraction(result, "pseudo", "pymunk")[-1] < 1.0


def test_every_engine_is_given_the_same_places(start_walls, monkeypatch):
    seen: dict[str, list[tuple[float, float]]] = {}
    for cls in (DiscPile, RigidPile):
        original = cls.avalanche_at

        def spy(self, remove_x, drop_x, original=original):
            seen.setdefault(type(self).__name__, []).append((remove_x, drop_x))
            return original(self, remove_x, drop_x)

        monkeypatch.setattr(cls, "avalanche_at", spy)
    result = compare_runs.chain(["pseudo", "pymunk"], start_walls, events=5, seed=9)
    expected = list(zip(result.remove_x.tolist(), result.drop_x.tolist(), strict=True))
    assert seen["DiscPile"] == seen["RigidPile"] == expected
    # The places are the seed's: uniform in [R, L - R] for walls, another seed others.
    again = compare_runs.draw_places(5, 9, start_walls.width, start_walls.radius, False)
    assert np.array_equal(again[0], result.remove_x) and np.array_equal(again[1], result.drop_x)
    assert np.all((result.remove_x >= start_walls.radius)
                  & (result.remove_x <= start_walls.width - start_walls.radius))
    other = compare_runs.draw_places(5, 10, start_walls.width, start_walls.radius, False)
    assert not np.array_equal(other[0], result.remove_x)


def test_chain_same_place_and_jaccard_by_hand():
    # Two grains; after event 0 grain 1 is 0.05 d apart (same place), after event 1 it
    # is 0.5 d apart: fractions 1, 1, 1/2.  Displaced sets {1} and {1}, then {0} and {}.
    d = 2.0
    positions_a = np.array([[[1.0, 1.0], [3.0, 1.0]]] * 3)
    positions_b = positions_a.copy()
    positions_b[1, 1, 0] += 0.05 * d
    positions_b[2, 1, 0] += 0.5 * d
    result = compare_runs.Chain(
        engines=("a", "b"), remove_x=np.zeros(2), drop_x=np.zeros(2), threshold=0.1,
        same_place=0.1, seed=0, width=10.0, radius=1.0, periodic=False,
        removed={"a": np.array([0, 0]), "b": np.array([0, 1])},
        displaced={"a": [np.array([1]), np.array([0])], "b": [np.array([1]), np.array([])]},
        packing={"a": np.zeros(3), "b": np.zeros(3)},
        positions={"a": positions_a, "b": positions_b})
    assert compare_runs.same_place_fraction(result, "a", "b").tolist() == [1.0, 1.0, 0.5]
    rows = compare_runs.chain_pair_table(result)
    assert rows["jaccard"] == [1.0, 0.0]
    assert rows["same_removed"] == [True, False]
    pair = compare_runs.chain_summary(result)["pairs"]["a-b"]
    assert pair["events_to_below_half"] is None  # 1/2 is not below one half
    assert pair["same_removed_fraction"] == 0.5


def test_chain_on_the_command_line_writes_its_table_and_section(tmp_path, capsys,
                                                                snapshot_file):
    import json

    import pandas as pd

    out = tmp_path / "out"
    status, _ = _run(["compare", "--from", str(snapshot_file), "--engines", "pseudo,pymunk",
                      "--chain", "4", "--out", str(out)], capsys)
    assert status == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "chain.parquet", "chain.png", "chain_pairs.parquet", "compare.json", "compare.md"]
    table = pd.read_parquet(out / "chain.parquet")
    assert table["event"].tolist() == [0, 0, 1, 1, 2, 2, 3, 3]
    document = json.loads((out / "compare.json").read_text())
    assert set(document["chain"]["pairs"]) == {"pseudo-pymunk"}
    assert "## Chained comparison" in (out / "compare.md").read_text()
    again = tmp_path / "again"
    assert _run(["compare", "--from", str(snapshot_file), "--engines", "pseudo,pymunk",
                 "--chain", "4", "--out", str(again)], capsys)[0] == 0
    for name in ("chain.parquet", "chain_pairs.parquet"):
        assert (out / name).read_bytes() == (again / name).read_bytes()


@pytest.mark.parametrize(("extra", "message"), [
    (["--chain", "0"], "--chain"),
    (["--chain", "3", "--same-place", "0"], "--same-place"),
    ([], "--removals K, --chain EVENTS"),
])
def test_bad_chain_input_one_line_exit_2_nothing_written(tmp_path, capsys, snapshot_file,
                                                         extra, message):
    argv = ["compare", "--from", str(snapshot_file), "--engines", "pseudo",
            "--out", str(tmp_path / "out"), *extra]
    status, err = _run(argv, capsys)
    assert status == 2
    assert message in err and err.count("\n") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["start.npz"]


@pytest.mark.slow
def test_lammps_avalanche_at_and_a_chain_with_itself():
    from reference.lammps import LammpsPile

    start = DiscPile.deposit(grains=60, width=8, rng=5).snapshot()
    result = compare_runs.chain(["lammps", "lammps"], start, events=3, seed=2)
    assert np.array_equal(result.positions["lammps"], result.positions["lammps#2"])
    with LammpsPile.from_snapshot(start, rng=1) as pile:
        floor = np.flatnonzero(pile.frozen)
        x = pile.geometry().x
        target = int(floor[0])
        assert pile.avalanche_at(float(x[target]), 4.0).removed == target


# -- the removals on Dask ----------------------------------------------------------------


def test_removals_on_dask_are_the_same_bytes_as_in_one_process(start_walls):
    from comparison.report.compare import parquet_bytes
    from comparison.runs.sweep import dask_client

    alone = compare_runs.compare(["pseudo", "pymunk"], start_walls, removals=6, seed=2)
    with dask_client(None, 2) as client:
        spread = compare_runs.compare(["pseudo", "pymunk"], start_walls, removals=6, seed=2,
                                      client=client, chunks=3)
    assert np.array_equal(alone.removals, spread.removals)
    assert parquet_bytes(compare_runs.engine_table(alone)) == \
        parquet_bytes(compare_runs.engine_table(spread))
    # A removal's response is a function of its own update-order seed only: removal k
    # alone on a fresh pile gives the same field, and another seed another field for
    # some k (so the seed, not the order the removals ran in, is what matters).
    pile = DiscPile.from_snapshot(start_walls, rng=99)
    start = pile.geometry()
    differs = False
    for k, removed in enumerate(alone.removals.tolist()):
        x, y = pile.removal_response(removed, update_seed=compare_runs.removal_seed(2, k))
        dx = np.hypot(x - start.x, y - start.y) / (2 * start.radius)
        dx[removed] = 0.0
        assert np.array_equal(dx, alone.responses["pseudo"][k].displacement)
        x, y = pile.removal_response(removed, update_seed=compare_runs.removal_seed(3, k))
        other = np.hypot(x - start.x, y - start.y) / (2 * start.radius)
        other[removed] = 0.0
        differs |= not np.array_equal(other, dx)
    assert differs


def test_events_to_below_half_counts_events_not_states():
    # Fractions 1 at the start, then 1, 0.25: below one half after 2 events.
    d = 2.0
    positions = np.array([[[1.0, 1.0], [3.0, 1.0], [5.0, 1.0], [7.0, 1.0]]] * 3)
    moved = positions.copy()
    moved[2, 1:, 0] += 0.5 * d
    empty = [np.array([], dtype=np.int64)] * 2
    result = compare_runs.Chain(
        engines=("a", "b"), remove_x=np.zeros(2), drop_x=np.zeros(2), threshold=0.1,
        same_place=0.1, seed=0, width=10.0, radius=1.0, periodic=False,
        removed={"a": np.zeros(2, np.int64), "b": np.zeros(2, np.int64)},
        displaced={"a": empty, "b": empty}, packing={"a": np.zeros(3), "b": np.zeros(3)},
        positions={"a": positions, "b": moved})
    assert compare_runs.chain_summary(result)["pairs"]["a-b"]["events_to_below_half"] == 2


def test_a_relative_start_is_recorded_as_given_so_the_command_reruns(tmp_path, monkeypatch):
    import json

    monkeypatch.chdir(tmp_path)
    (tmp_path / "chain" / "snapshots").mkdir(parents=True)
    pile = DiscPile.deposit(grains=60, width=12, rng=np.random.default_rng(3))
    write_snapshot(tmp_path / "chain" / "snapshots" / "event-0000010.npz", pile.snapshot())
    assert main(["compare", "--engines", "pseudo,pseudo:delta=0.05", "--from",
                 "chain/snapshots/event-0000010.npz", "--removals", "2", "--out", "c"]) == 0
    command = json.loads((tmp_path / "c" / "compare.json").read_text())["command"]
    assert "--from chain/snapshots/event-0000010.npz " in command
