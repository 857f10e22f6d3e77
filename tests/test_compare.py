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
