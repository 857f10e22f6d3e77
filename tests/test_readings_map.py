"""The readings map on hand-made sweep folders whose every measured number is known."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from comparison import paper
from comparison.cli import main
from comparison.report.readings import (
    GEOMETRIES,
    Cell,
    _reading,
    distance,
    readings_map,
    write_map,
)
from comparison.runs.io import write_events, write_json, write_snapshot
from engine_api import InputError
from pseudo.discs import DiscPile

EVENTS = 1200
#: The geometries the hand-made sweeps are run at (the two larger piles of the map are
#: given as single run folders, see ``test_runs_in_larger_piles_...``).
SWEPT = ("fig1", "shallow", "tall")


@pytest.fixture(scope="module")
def snapshots():
    """A real deposit at each map geometry (the band and profile need a real pile)."""
    return {name: DiscPile.deposit(grains=grains, width=width,
                                   rng=np.random.default_rng(1)).snapshot()
            for name, (width, grains) in GEOMETRIES.items() if name in (*SWEPT, "L70")}


def _write_run(directory, snapshot, *, plateau, moved, reached):
    """A run whose packing fraction alternates plateau +- 0.01 and whose every event moves
    ``moved`` distinct grains; ``reached`` says which events reach the surface."""
    (directory / "snapshots").mkdir(parents=True)
    series = plateau + 0.01 * (-1.0) ** np.arange(EVENTS)
    sizes = 1 + np.arange(EVENTS) % 50
    write_events(directory / "avalanches.parquet", {
        "event": np.arange(EVENTS), "removed": np.zeros(EVENTS, dtype=np.int64),
        "size": sizes, "grains": np.full(EVENTS, moved), "lifetime": sizes,
        "packing_fraction": series, "reached_surface": reached})
    write_snapshot(directory / "snapshots" / "event-0000000.npz", snapshot)
    write_snapshot(directory / "snapshots" / f"event-{EVENTS:07d}.npz", snapshot)
    write_json(directory / "run.json", {"status": "complete"})


def _write_sweep(folder, snapshots, vary, values_of, *, extra_run=False):
    runs = []
    names = sorted(vary)
    for combination in values_of:
        name = ",".join(f"{k}={combination[k]}" for k in names)
        for geometry in SWEPT:
            width, grains = GEOMETRIES[geometry]
            for index in range(2):
                path = f"{name}/L{width:03d}-{grains}/seed-{index:02d}"
                plateau, moved, reached = combination["_truth"][geometry]
                _write_run(folder / path, snapshots[geometry], plateau=plateau, moved=moved,
                           reached=reached)
                runs.append({"combination": {k: combination[k] for k in names},
                             "width": width, "grains": grains, "path": path, "index": index})
    if extra_run:  # a run at a geometry the map does not use
        runs.append({"combination": {k: values_of[0][k] for k in names}, "width": 50,
                     "grains": 400, "path": "elsewhere", "index": 0})
    request = {"engine": "pseudo", "widths": [30, 40], "seeds": 2, "events": EVENTS,
               "grains": {"a": {"30": 340, "40": 453}}, "snapshot_every": None,
               "options": {}, "vary": vary, "root_seed": 3}
    write_json(folder / "sweep.json", {"format": 2, "request": request, "runs": runs})
    return folder


def _truth(plateau, moved_fig1, reached_every):
    reached = (np.arange(EVENTS) % reached_every == 0).astype(np.int64)
    return {"fig1": (plateau, moved_fig1, reached), "shallow": (plateau, 100, reached),
            "tall": (plateau + 0.02, 200, reached)}


@pytest.fixture(scope="module")
def two_sweeps(tmp_path_factory, snapshots):
    root = tmp_path_factory.mktemp("readings")
    first = _write_sweep(root / "gaps", snapshots, {"support_gap": [1e-9, 0.01]}, [
        {"support_gap": 1e-9, "_truth": _truth(0.75, 97, 4)},
        {"support_gap": 0.01, "_truth": _truth(0.70, 170, 2)}], extra_run=True)
    # The default reading again, given explicitly through another option's default.
    second = _write_sweep(root / "deltas", snapshots, {"delta": [0.1, 0.2]}, [
        {"delta": 0.1, "_truth": _truth(0.75, 97, 4)},
        {"delta": 0.2, "_truth": _truth(0.80, 50, 1)}])
    return first, second


def test_the_same_reading_from_two_sweeps_is_one_reading():
    assert _reading("pseudo", {}) == _reading("pseudo", {"support_gap": 1e-9, "delta": 0.1})
    assert _reading("pseudo", {}).label == "default"
    assert _reading("pseudo", {"delta": 0.2}).label == "delta=0.2"


def test_known_plateaus_shares_and_surface_fractions_come_back(two_sweeps):
    result = readings_map(list(two_sweeps), bootstrap=10)
    by_label = {entry["label"]: entry for entry in result.entries}
    assert sorted(by_label) == ["default", "delta=0.2", "support_gap=0.01"]
    default = by_label["default"]
    assert default["sweeps"] == ["deltas", "gaps"]
    # Four runs per geometry (two seeds from each sweep) of the default reading.
    assert default["cells"]["shallow"]["seeds"] == 4
    # The alternating series has mean 0.75 over any even number of events (MSER may
    # start anywhere; an odd count shifts the mean by at most 0.01 / n_plateau).
    assert default["cells"]["shallow"]["plateau"][0] == pytest.approx(0.75, abs=2e-5)
    assert default["cells"]["tall"]["plateau"][0] == pytest.approx(0.77, abs=2e-5)
    assert default["cells"]["fig1"]["share"][0] == pytest.approx(97 / 340)
    assert default["cells"]["shallow"]["share"][0] == pytest.approx(100 / 453)
    surface = default["cells"]["shallow"]["surface"]
    assert surface[0] == pytest.approx(0.25, abs=0.002)
    n = default["cells"]["shallow"]["steady_events"]
    assert surface[1] == pytest.approx(math.sqrt(surface[0] * (1 - surface[0]) / n))
    assert by_label["delta=0.2"]["cells"]["shallow"]["surface"][0] == 1.0
    assert result.ignored_runs == 1


def test_the_distance_is_the_rms_of_the_z_scores_by_hand():
    def cell(geometry, plateau, tau_s, tau_t, share, spread):
        return Cell(geometry=geometry, width=40, grains=453, seeds=2, steady_events=100,
                    plateau_reached=2, plateau=plateau, bulk=(0.8, 0.01), tau_s_ks=None,
                    tau_t_ks=None, tau_s_straight=tau_s, tau_t_straight=tau_t,
                    tau_s_window=None, surface=None, share=share, share_spread=spread, runs=())
    cells = {"shallow": cell("shallow", (0.7585, 0.0), (1.75, 0.0), (2.1, 0.05), (0.3, 0.01),
                             0.1),
             "fig1": cell("fig1", (0.7, 0.01), None, None, (0.385, 0.0), 0.1)}
    found = distance(cells, "shallow")
    share = paper.FIG1_DISPLACED / paper.FIG1_GRAINS
    z = [(0.7585 - 0.748) / 0.005, (1.75 - 1.7) / 0.05, 0.0, (0.385 - share) / 0.1]
    assert found["terms"] == 4
    assert found["z"]["plateau"] == pytest.approx(2.1)
    assert found["z"]["tau_s"] == pytest.approx(1.0)
    # |z| <= 2 agrees: all but the plateau.
    assert found["agree"] == ["share", "tau_s", "tau_t"]
    assert found["D"] == pytest.approx(math.sqrt(sum(v * v for v in z) / 4))
    # No cell at a height, no distance there (the Fig. 1 share alone is not one).
    assert distance(cells, "tall") == {"D": None, "terms": 0, "agree": [],
                                       "z": {"plateau": None, "tau_s": None, "tau_t": None,
                                             "share": None}}


def test_the_map_ranks_the_reading_closest_to_the_paper_first(two_sweeps, tmp_path):
    out = write_map(list(two_sweeps), tmp_path / "map", bootstrap=10)
    document = json.loads((out / "map.json").read_text())
    ranks = [(entry["rank"], entry["distance"]["shallow"]["D"]) for entry in document["readings"]]
    distances = [d for _, d in ranks if d is not None]
    assert distances == sorted(distances)
    text = (out / "map.md").read_text()
    assert "avalanches sweep --engine pseudo --widths 30,40 --grains 30:340,40:453" in text
    assert "--vary support_gap=1e-09,0.01 --out gaps" in text
    assert (out / "scatter.png").is_file()


def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path, capsys):
    out = tmp_path / "map"
    assert main(["readings", str(tmp_path / "missing"), "--out", str(out)]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "not a sweep or run folder" in error[0]
    assert not out.exists()
    with pytest.raises(InputError, match="at least one sweep"):
        readings_map([])


def test_readings_rank_by_agreeing_terms_then_by_distance():
    from comparison.report.readings import _rank_key

    def entry(label, d, agree):
        return {"label": label, "distance": {"shallow": {"D": d, "agree": agree}}}
    entries = [entry("close, one number", 0.3, ["plateau"]),
               entry("far, two numbers", 9.0, ["plateau", "share"]),
               entry("unmeasured", None, []), entry("closer, two numbers", 1.0,
                                                    ["share", "tau_s"])]
    assert [e["label"] for e in sorted(entries, key=_rank_key)] == [
        "closer, two numbers", "far, two numbers", "close, one number", "unmeasured"]


def test_plateau_by_size_gives_each_reading_at_each_size(two_sweeps, tmp_path):
    from comparison.report.readings import plateau_by_size, write_heights

    rows = plateau_by_size(list(two_sweeps))
    default = {(r["width"], r["grains"]): r for r in rows if r["reading"] == "default"}
    assert sorted(default) == [(30, 340), (40, 453), (40, 835)]
    assert default[(40, 835)]["plateau"][0] == pytest.approx(0.77, abs=2e-5)
    assert default[(40, 835)]["seeds"] == 4
    # The deposits are real piles: about N pi R^2 / (0.82 L) cells, over 2R per diameter.
    radius = 1 / math.sqrt(2) + 1e-6
    for (width, grains), row in default.items():
        expected = grains * math.pi * radius**2 / (0.82 * width) / (2 * radius)
        assert row["height"] == pytest.approx(expected, rel=0.1)
    out = write_heights(list(two_sweeps), tmp_path / "heights")
    assert "| `default` | 40 | 835 |" in (out / "heights.md").read_text()
    assert (out / "heights.png").is_file()


def test_the_validation_report_shows_the_ranking_of_the_map_beside_it(two_sweeps, tmp_path):
    from comparison.report.sections import ReportInputs, readings_section

    report = tmp_path / "validation"
    report.mkdir()
    inputs = ReportInputs(out=report, plan=None, results={}, command="")
    assert "Not made beside this report" in "\n".join(readings_section(inputs))
    write_map(list(two_sweeps), tmp_path / "readings", bootstrap=10)
    document = json.loads((tmp_path / "readings" / "map.json").read_text())
    lines = readings_section(inputs)
    first = document["readings"][0]
    assert any(line.startswith(f"| 1 | `{first['label']}` |") for line in lines)
    assert sum(line.startswith("| ") and "`" in line for line in lines) == len(document["readings"])


def test_a_heat_map_cell_is_the_reading_with_every_other_option_at_its_default():
    from comparison.report.readings import _lookup

    rolled = _reading("pseudo", {"roll": "until-contact"})
    default = _reading("pseudo", {})
    entries = [{"engine": "pseudo", "options": dict(r.options), "label": r.label}
               for r in (rolled, default)]
    # The rolled reading comes first and matches every option the grid names; it must
    # not stand in for the default.
    assert _lookup(entries, "pseudo", {"update_order": "random"})["label"] == "default"
    assert _lookup(entries, "pseudo", {"roll": "until-contact"})["label"] == "roll=until-contact"
    assert _lookup(entries, "pseudo", {"delta": 0.2}) is None


def test_comparisons_made_beforehand_get_a_row_per_pair_and_their_command(tmp_path):
    from comparison.report.sections import ReportInputs, extra_compares_section

    row = {"median_jaccard": 0.5, "median_jaccard_interval": [0.25, 0.75],
           "median_jaccard_moving": 0.125, "median_jaccard_moving_interval": [0.0, 0.5],
           "one_quiet_other_large_fraction": 0.0625, "both_quiet_fraction": 0.25,
           "size_spearman": 0.875}
    document = {"pairs": {"pseudo-lammps": row, "pymunk-lammps": row}, "removals": 200,
                "starts": 20, "start": {"deposit_seeds": [1, 2]},
                "command": "avalanches compare --engines pseudo,lammps --out big"}
    inputs = ReportInputs(out=tmp_path, plan=None, results={}, command="",
                          compares=(("compares/big", document),))
    lines = extra_compares_section(inputs)
    assert ("| compares/big | 20 deposit(s) | 200 | pseudo-lammps | 0.5 [0.25, 0.75] | "
            "0.125 [0, 0.5] | 0.0625 | 0.25 | 0.875 |") in lines
    assert "- compares/big: `avalanches compare --engines pseudo,lammps --out big`" in lines
    assert extra_compares_section(ReportInputs(out=tmp_path, plan=None, results={},
                                               command="")) == []


def test_validate_refuses_a_compare_folder_without_compare_json(tmp_path, capsys):
    out = tmp_path / "report"
    assert main(["validate", "--quick", "--out", str(out), "--compares",
                 str(tmp_path / "nothing")]) == 2
    assert "not an avalanches compare folder" in capsys.readouterr().err
    assert not out.exists()


def test_a_compare_started_from_a_run_s_snapshot_names_the_run_that_made_it(tmp_path):
    from comparison.report.validate import _read_compare

    (tmp_path / "chain").mkdir()
    write_json(tmp_path / "chain" / "run.json", {"command": "avalanches run --out chain"})
    (tmp_path / "c").mkdir()
    write_json(tmp_path / "c" / "compare.json", {
        "command": "avalanches compare --engines pseudo,lammps --from "
                   "chain/snapshots/event-0000010.npz --out c"})
    assert _read_compare(str(tmp_path / "c"))["start_command"] == "avalanches run --out chain"


def test_too_few_bootstrap_resamples_are_refused_before_anything_is_written(tmp_path, capsys):
    out = tmp_path / "map"
    assert main(["readings", str(tmp_path), "--bootstrap", "1", "--out", str(out)]) == 2
    assert "--bootstrap must be at least 2" in capsys.readouterr().err
    assert not out.exists()


def _write_single_run(folder, snapshot, *, width, grains, plateau, options):
    """A run folder as ``avalanches run`` leaves it, its run.json with the request."""
    _write_run(folder, snapshot, plateau=plateau, moved=300, reached=np.ones(EVENTS, np.int64))
    write_json(folder / "run.json", {
        "status": "complete", "command": f"avalanches run --width {width} --out {folder.name}",
        "request": {"engine": "pseudo", "width": width, "grains": grains, "events": EVENTS,
                    "seed": 1, "options": options}})
    return folder


def test_runs_in_larger_piles_join_their_reading_and_get_the_size_table(two_sweeps, snapshots,
                                                                        tmp_path):
    width, grains = GEOMETRIES["L70"]
    default_run = _write_single_run(tmp_path / "L70-default", snapshots["L70"], width=width,
                                    grains=grains, plateau=0.78, options={})
    gap_run = _write_single_run(tmp_path / "L70-gap", snapshots["L70"], width=width,
                                grains=grains, plateau=0.76, options={"support_gap": 0.01})
    # A run at no map geometry is left out, like a sweep's.
    elsewhere = _write_single_run(tmp_path / "elsewhere", snapshots["tall"], width=50,
                                  grains=400, plateau=0.7, options={})
    out = write_map([*two_sweeps, default_run, gap_run, elsewhere], tmp_path / "map",
                    bootstrap=10)
    document = json.loads((out / "map.json").read_text())
    by_label = {entry["label"]: entry for entry in document["readings"]}
    default = by_label["default"]
    assert default["cells"]["L70"]["seeds"] == 1
    assert default["cells"]["L70"]["plateau"][0] == pytest.approx(0.78, abs=2e-5)
    assert by_label["support_gap=0.01"]["cells"]["L70"]["plateau"][0] == pytest.approx(
        0.76, abs=2e-5)
    assert "L70" not in by_label["delta=0.2"]["cells"]
    # The distance at L = 70: the plateau's z against 0.748 +- 0.005 (no exponent fits on
    # these made-up sizes, the Fig. 1 share from L = 30).
    z = default["distance"]["L70"]["z"]["plateau"]
    error = default["cells"]["L70"]["plateau"][1] or 0.0
    assert z == pytest.approx((0.78 - 0.748) / math.hypot(error, 0.005))
    assert document["ignored_runs"] == 2  # the sweep's extra run and the one at L = 50
    text = (out / "map.md").read_text()
    assert "## Which agreements survive the size" in text
    rows = [line for line in text.splitlines() if line.startswith(f"| {default['rank']} |")]
    assert [row.split(" | ")[2] for row in rows if "survive" not in row][-2:] == [
        "as tall as wide (L = 40, N = 835)", "as tall as wide, L = 70 (N = 2558)"]
    assert "avalanches run --width 70 --out L70-default" in text


def test_a_folder_that_is_neither_sweep_nor_run_is_refused(tmp_path, capsys):
    (tmp_path / "run").mkdir()
    write_json(tmp_path / "run" / "run.json", {"status": "complete"})
    with pytest.raises(InputError, match="records no request"):
        readings_map([tmp_path / "run"])
    assert main(["readings", str(tmp_path / "run"), "--out", str(tmp_path / "map")]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "run.json records no request" in error[0]
    assert not (tmp_path / "map").exists()


def test_lattice_readings_are_ranked_against_their_own_model_s_numbers(tmp_path):
    from comparison.runs.engines import deposit

    width, grains = GEOMETRIES["lattice"]
    lattice = deposit("lattice-a", grains=grains, width=width, rng=1).snapshot()
    folder = tmp_path / "lattice-a-orders"
    runs = []
    # The queue order lands on model A's 0.590, the random order 0.04 above it.
    for order, plateau in (("random", 0.63), ("queue", 0.59)):
        for index in range(2):
            path = f"update_order={order}/L064-{grains}/seed-{index:02d}"
            _write_run(folder / path, lattice, plateau=plateau, moved=500,
                       reached=np.zeros(EVENTS, np.int64))
            runs.append({"combination": {"update_order": order}, "width": width,
                         "grains": grains, "path": path, "index": index})
    write_json(folder / "sweep.json", {"format": 2, "runs": runs, "request": {
        "engine": "lattice-a", "widths": [width], "seeds": 2, "events": EVENTS,
        "grains": {f"update_order={order}": {str(width): grains} for order in ("random", "queue")},
        "snapshot_every": None, "options": {},
        "vary": {"update_order": ["random", "queue"]}, "root_seed": 5}})
    out = write_map([folder], tmp_path / "readings" / "lattice", bootstrap=10)
    document = json.loads((out / "map.json").read_text())
    assert document["rank_height"] == "lattice"
    first, second = document["readings"]
    assert (first["engine"], first["rank"], first["label"]) == ("lattice-a", 1,
                                                                "update_order=queue")
    assert second["rank"] == 2
    assert first["cells"]["lattice"]["plateau"][0] == pytest.approx(0.59, abs=2e-5)
    # Model A's density is the target, and the Fig. 1 share is no term for a lattice.
    z = second["distance"]["lattice"]["z"]
    assert "share" not in z
    error = second["cells"]["lattice"]["plateau"][1] or 0.0
    assert z["plateau"] == pytest.approx((0.63 - 0.590) / math.hypot(error, 0.005))
    assert second["distance"]["lattice"]["agree"] == []
    assert first["distance"]["lattice"]["agree"] == ["plateau"]
    text = (out / "map.md").read_text()
    assert "## lattice-a" in text and "| 1 | `update_order=queue` |" in text
    # No disc reading, no disc table or (plateau, tau_s) plane.
    assert "D, Fig. 1 height" not in text and not (out / "scatter.png").exists()
    # The validation report beside it shows the lattice ranking.
    from comparison.report.sections import ReportInputs, readings_section

    (tmp_path / "validation").mkdir()
    lines = readings_section(ReportInputs(out=tmp_path / "validation", plan=None, results={},
                                          command=""))
    rows = [line for line in lines if line.startswith("| lattice-a |")]
    assert [row.split(" | ")[2] for row in rows] == ["`update_order=queue`", "`default`"]


def test_an_engine_without_paper_numbers_is_refused(tmp_path, capsys):
    folder = tmp_path / "lammps-run"
    folder.mkdir()
    write_json(folder / "run.json", {"status": "complete", "request": {
        "engine": "lammps", "width": 12, "grains": 80, "options": {}}})
    assert main(["readings", str(folder), "--out", str(tmp_path / "map")]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "this is a lammps folder" in error[0]
    assert not (tmp_path / "map").exists()


def test_a_run_still_going_is_measured_by_its_events_so_far_and_says_so(snapshots, tmp_path):
    from comparison.runs.io import CHECKPOINT_ROW_PREFIX, read_events

    width, grains = GEOMETRIES["L70"]
    done = _write_single_run(tmp_path / "done", snapshots["L70"], width=width, grains=grains,
                             plateau=0.78, options={})
    going = _write_single_run(tmp_path / "going", snapshots["L70"], width=width, grains=grains,
                              plateau=0.74, options={})
    # The second run is still going: its rows so far are in checkpoint.npz only.
    table = read_events(going / "avalanches.parquet")
    (going / "avalanches.parquet").unlink()
    np.savez(going / "checkpoint.npz", **{CHECKPOINT_ROW_PREFIX + name: table[name].to_numpy()
                                          for name in table.columns})
    write_json(going / "run.json", {**json.loads((going / "run.json").read_text()),
                                    "status": "running"})
    out = write_map([done, going], tmp_path / "map", bootstrap=10)
    entry = json.loads((out / "map.json").read_text())["readings"][0]
    cell = entry["cells"]["L70"]
    assert (cell["seeds"], cell["complete_runs"]) == (2, 1)
    assert cell["plateau"][0] == pytest.approx(0.76, abs=2e-5)
    text = (out / "map.md").read_text()
    assert "| 2 (1 complete), " in text
    # Not run at the rank height: no rank, and no figure of the Fig. 1 height.
    assert entry["rank"] is None
    assert "| - | `default` | as tall as wide, L = 70 (N = 2558) |" in text
    assert not (out / "scatter.png").exists()
