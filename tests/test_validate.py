"""The validation report on a tiny plan: every section, every figure, numbers from runs."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from comparison.cli import main
from comparison.paper import verdict
from comparison.report.analyze import analyze_run
from comparison.report.plan import _plan, paper_scale_folders
from comparison.report.validate import validate

SECTIONS = ["## Summary", "### Rigid-body references", "### DEM reference (LAMMPS)",
            "#### Bond-orientational order of the disc runs", "### Fig. 1", "### Fig. 2", "### Fig. 4",
            "| reference friction | 1.0 |",
            "### Packing fraction against avalanches per grain",
            "### Where the pile loosens: packing fraction against height",
            "### Arch size distributions",
            "### Finite-size scaling", "## Dynamics choices", "## Where the code differs",
            "## Provenance"]

QUANTITIES = ["initial packing fraction (discs)", "steady packing fraction (discs)",
              "tau_s (discs)", "tau_t (discs)", "initial density (lattice)",
              "steady density, model A", "steady density, model B", "tau_s, model A",
              "tau_t, model A", "tau_s, model B", "tau_t, model B"]


def _shows(cell: str, value: float) -> bool:
    """Whether a table cell "0.7470 +- 0.0001" shows ``value`` to the digits it prints."""
    shown = cell.split(" +- ", maxsplit=1)[0].split(" ", maxsplit=1)[0]
    return shown == f"{value:.{len(shown.split('.')[1])}f}"


def _verdict_by_hand(paper: str, measured: str) -> str:
    """The verdict rule applied to the printed cells, written out independently.

    Only the kind of verdict is returned ("agrees", "differs +", "differs -",
    "no error measured", "not measured"): the cells are rounded, the report's
    numbers are not.
    """
    if measured.startswith("n/a"):
        return "not measured"
    value, _, error = measured.split(" (", maxsplit=1)[0].partition(" +- ")
    reference, _, reference_error = paper.partition(" +- ")
    difference = float(value) - float(reference)
    if not error:
        return "no error measured"
    combined = math.hypot(float(error), float(reference_error or 0.05))
    if abs(difference) <= 2 * combined:
        return "agrees"
    return f"differs {'+' if difference > 0 else '-'}"


def _kind(verdict_cell: str) -> str:
    """The kind of a printed verdict, as :func:`_verdict_by_hand` gives it."""
    if verdict_cell.startswith("differs by "):
        return f"differs {verdict_cell[len('differs by ')]}"
    return verdict_cell.split(" (", maxsplit=1)[0]


def test_a_value_without_an_error_gets_no_verdict_of_agreement():
    assert verdict(0.907, None, 0.907, 0.005) == "no error measured (difference +0)"
    assert verdict(0.95, float("nan"), 0.907, 0.005).startswith("no error measured")
    assert verdict(0.907, 0.001, 0.907, 0.005) == "agrees"
    assert verdict(0.95, 0.001, 0.907, 0.005).startswith("differs by +0.043")
    assert verdict(None, None, 0.907, 0.005) == "not measured"


def test_paper_scale_folders_are_named_by_their_own_names_whatever_the_order():
    paths = ["/a/runs/s1", "/b/runs/s1", "/c/gap"]
    expected = {"/a/runs/s1": "paper-scale/s1-1", "/b/runs/s1": "paper-scale/s1-2",
                "/c/gap": "paper-scale/gap"}
    assert paper_scale_folders(paths) == expected
    assert paper_scale_folders(paths[::-1]) == expected
    assert list(paper_scale_folders(paths[::-1])) == paths[::-1]


@pytest.fixture(scope="module")
def tiny_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("validation")
    # The LAMMPS runs (walls at L = 8, N = 24; periodic at L = 10, N = 40) take a few
    # seconds each, most of it starting LAMMPS.
    plan = _plan("tiny", (12, 150, 120), (10, 250), (8, 24, 4), (8, 10), 250, dem=(10, 40, 4),
                 compare=(8, 24, 2, 2))
    validate(out, plan=plan, progress=False)
    return out, plan


def test_report_has_every_section_and_non_empty_figures(tiny_report):
    out, _ = tiny_report
    text = (out / "report.md").read_text()
    for section in SECTIONS:
        assert section in text
    figures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert len(figures) >= 9
    for name in figures:
        assert (out / name).stat().st_size > 5_000, f"{name} looks empty"


def test_summary_table_is_complete_and_its_numbers_come_from_the_runs(tiny_report):
    out, plan = tiny_report
    text = (out / "report.md").read_text()
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[1:-1]]
            for line in text.splitlines() if line.startswith("| ") and "|" in line[2:]}
    for quantity in QUANTITIES:
        assert quantity in rows, quantity
        _, paper, measured, _, given = rows[quantity]
        assert _kind(given) == _verdict_by_hand(paper, measured), quantity
    # The lattice deposit's density is measured over deposits, with its error.
    lattice_row = rows["initial density (lattice)"]
    assert " +- " in lattice_row[2] and lattice_row[3].endswith(", 10 deposits")
    # The steady row is the mean over the plan's seeds, each seed's plateau listed.
    specs = plan.seeds_of("discs")
    assert [spec.seed for spec in specs] == [1, 2]
    plateaus = [analyze_run(out / "runs" / spec.name)["packing"]["steady"]["mean"]
                for spec in specs]
    steady_row = rows["steady packing fraction (discs)"]
    assert _shows(steady_row[2], float(np.mean(plateaus)))
    assert f"mean of seeds 1, 2 ({plateaus[0]:.3f}, {plateaus[1]:.3f})" in steady_row[3]
    lattice = analyze_run(out / "runs" / plan.main["lattice-b"].name)
    assert rows["tau_s, model B"][2].startswith(f"{lattice['tau_s']['alpha']:.3f}")


def _table(text: str, heading: str) -> dict[str, list[str]]:
    """The rows of the first table after ``heading``: first cell -> the other cells."""
    lines = text.split(heading, maxsplit=1)[1].splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| "))
    rows = {}
    for line in lines[start + 2:]:
        if not line.startswith("| "):
            break
        cells = [cell.strip() for cell in line.split("|")[1:-1]]
        rows[cells[0]] = cells[1:]
    return rows


def _grains(run_dir):
    from comparison.runs.io import read_events

    return read_events(run_dir / "avalanches.parquet")["grains"].to_numpy()


def test_dem_section_sets_lammps_beside_the_pseudo_dynamics_from_the_runs(tiny_report):
    out, plan = tiny_report
    text = (out / "report.md").read_text()
    rows = _table(text, "### DEM reference (LAMMPS)")
    runs = {role: out / "runs" / plan.main[role].name for role in ("dem-discs", "dem")}
    results = {role: analyze_run(path, bootstrap=0) for role, path in runs.items()}
    for column, role in enumerate(("dem-discs", "dem")):
        result = results[role]
        assert _shows(rows["deposit / poured packing fraction"][column],
                      result["packing"]["initial"])
        # 4 events: too few for a plateau, and the table says so.
        assert rows["plateau of the packing fraction"][column].startswith(
            "no plateau within 4 events")
        assert _shows(rows["mean grains displaced per avalanche (every event)"][column],
                      float(np.mean(_grains(runs[role]))))
        first, last = (result[key]["mean_abs_psi6"] for key in ("order_initial", "order_final"))
        assert rows["mean modulus of psi_6 in the bulk band, first -> last snapshot"][column] \
            == f"{first:.3f} -> {last:.3f}"
    assert "L = 10, N = 40, periodic in x, 4 events each" in text
    # Every main disc run has its bond order, with the boundary it ran with.
    order = _table(text, "#### Bond-orientational order of the disc runs")
    assert set(order) == {spec.name for role, spec in plan.main.items()
                          if not spec.engine.startswith("lattice")}
    assert order["reference"][:2] == ["reference", "walls"]
    assert order["lammps"][:2] == ["lammps", "periodic"]
    final = analyze_run(out / "runs" / "lammps-walls", bootstrap=0)["order_final"]
    assert order["lammps-walls"][-1].endswith(f" -> {final['six_neighbour_fraction']:.3f}")


def test_reference_table_has_lammps_with_walls_beside_pymunk(tiny_report):
    out, plan = tiny_report
    text = (out / "report.md").read_text()
    rows = _table(text, "### Rigid-body references")
    header = next(line for line in text.split("### Rigid-body references")[1].splitlines()
                  if line.startswith("| quantity"))
    assert header.split("|")[2:5] == [" reference (pymunk) ",
                                      " LAMMPS DEM, walls, sequential pour ",
                                      " disc pseudo-dynamics, walls "]
    spec = plan.main["reference-lammps"]
    assert (spec.engine, spec.width, spec.grains, spec.options) == (
        "lammps", 8, 24, {"boundary": "walls", "pour": "sequential"})
    lammps = analyze_run(out / "runs" / spec.name, bootstrap=0)
    assert _shows(rows["poured / deposited packing fraction"][1], lammps["packing"]["initial"])
    from comparison.report.plan import load_series

    assert _shows(rows["packing fraction after the last event"][1],
                  float(load_series(out / "runs" / spec.name)[-1]))
    # Its command is in the provenance.
    assert ("| lammps-walls | `avalanches run --engine lammps --width 8 --grains 24 --events 4 "
            "--seed 1 --boundary walls --pour sequential --snapshot-every 4 "
            "--out runs/lammps-walls` |") in text


def test_dem_section_says_when_a_plan_has_no_dem_run(tiny_report):
    from dataclasses import replace

    from comparison.report.sections import ReportInputs, dem_section

    out, plan = tiny_report
    main = {role: spec for role, spec in plan.main.items() if role not in ("dem", "dem-discs")}
    smaller = replace(plan, main=main)
    results = {spec.name: analyze_run(out / "runs" / spec.name, bootstrap=0)
               for spec in main.values()}
    lines = dem_section(ReportInputs(out, smaller, results, "x"))
    assert "This plan has no periodic DEM run." in lines
    assert not any(line.startswith("| lammps |") for line in lines)
    assert any(line.startswith("| lammps-walls |") for line in lines)


def test_the_plans_hold_the_dem_runs():
    from comparison.report.plan import PLANS

    quick, full = PLANS["quick"](), PLANS["full"]()
    for plan, size in ((quick, (22, 300, 40)), (full, (52, 1000, 300))):
        dem, discs = plan.main["dem"], plan.main["dem-discs"]
        assert (dem.engine, discs.engine) == ("lammps", "pseudo")
        for spec in (dem, discs):
            assert (spec.width, spec.grains, spec.events) == size
            assert "boundary" not in spec.options  # periodic, both engines' default
    assert (full.main["reference-lammps"].width, full.main["reference-lammps"].grains) == (12, 80)


def test_second_validate_reuses_the_runs(tiny_report):
    out, plan = tiny_report
    table = out / "runs" / plan.main["discs"].name / "avalanches.parquet"
    compared = out / "compare" / plan.compare.name / "compare.parquet"
    stamps = table.stat().st_mtime_ns, compared.stat().st_mtime_ns
    validate(out, plan=plan, progress=False)
    assert (table.stat().st_mtime_ns, compared.stat().st_mtime_ns) == stamps


def test_two_reports_of_the_same_runs_are_the_same_bytes(tiny_report):
    out, plan = tiny_report
    validate(out, plan=plan, progress=False)
    first = (out / "report.md").read_bytes()
    validate(out, plan=plan, progress=False)
    assert (out / "report.md").read_bytes() == first
    # The moment analysis, whose bootstrap errors made two reports differ, is in it.
    assert b"Moment analysis of model A at L = 8, 10: D = " in first


def test_paper_scale_runs_join_the_summary_the_figures_and_the_provenance(tiny_report,
                                                                         tmp_path):
    from comparison.report.distributions import pool_runs
    from comparison.runs.driver import run

    out, plan = tiny_report
    paths = [str(run(engine="pseudo", width=12, grains=90, events=120, seed=seed,
                     out=tmp_path / f"big-{seed}", progress=False)) for seed in (5, 6)]
    other = str(run(engine="pseudo", width=12, grains=90, events=120, seed=7, delta=0.2,
                    out=tmp_path / "big-delta", progress=False))
    validate(out, plan=plan, progress=False, paper_scale=[paths[0], other, paths[1]])
    text = (out / "report.md").read_text()
    # Named by their folders' names under paper-scale/, not by this machine's paths.
    assert ("--out . --paper-scale paper-scale/big-5 paper-scale/big-delta "
            "paper-scale/big-6") in text
    assert str(tmp_path) not in text and str(out) not in text
    assert "--seed 5 --out paper-scale/big-5`" in text
    assert (out / "fig2-paper-scale.png").stat().st_size > 5_000
    assert (out / "fig2-paper-scale-2.png").stat().st_size > 5_000
    (alone,) = [line for line in text.splitlines()
                if line.startswith("| steady packing fraction (discs, paper's N, delta 0.2) |")]
    assert "pooled from 1 run |" in alone
    assert "| paper scale, delta 0.2, seed 7 |" in text
    pool = pool_runs(paths)
    mean, _error = pool.steady_packing()
    row = next(line for line in text.splitlines()
               if line.startswith("| steady packing fraction (discs, paper's N) |"))
    assert _shows(row.split("|")[3].strip(), mean)
    assert f"{pool.n_events} steady avalanches pooled from 2 runs" in row
    for seed in (5, 6):
        assert f"| paper scale, seed {seed} |" in text


def test_validate_refuses_a_folder_that_holds_something_else(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    assert main(["validate", "--quick", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "something other" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]
    assert main(["validate", "--quick", "--jobs", "0", "--out", str(tmp_path / "new")]) == 2
    assert not (tmp_path / "new").exists()
    assert main(["validate", "--fast"]) == 2
    assert main(["validate", "--quick", "--out", str(tmp_path / "new"),
                 "--paper-scale", str(tmp_path / "no-such-run")]) == 2
    assert not (tmp_path / "new").exists()


def test_straight_part_cutoff_finds_the_trough_before_a_bump_and_nothing_without_one():
    import numpy as np

    from comparison.measure.fits import straight_part_cutoff

    rng = np.random.default_rng(0)
    power = np.floor(rng.pareto(0.8, 20_000) + 1).astype(np.int64)  # tau = 1.8
    power = power[power < 300]
    bump = rng.integers(3_000, 6_000, 6_000)
    cutoff = straight_part_cutoff(np.concatenate([power, bump]))
    # The window must hold none of the bump and nearly all of the power law.  On
    # this sample a cutoff at 100 keeps 98.6 % of the power law, at 150 99.2 %, at
    # 252 (a log-bin edge below its end at 297) 99.8 %: 99 % allows a cutoff at a
    # bin edge near the end but not one that drops the top third of its decade.
    assert cutoff is not None and cutoff < bump.min()
    assert np.mean(power <= cutoff) >= 0.99
    assert straight_part_cutoff(np.floor(rng.pareto(0.8, 20_000) + 1).astype(np.int64)) is None


def test_compare_section_reports_the_comparison_and_its_command_remakes_it(tiny_report,
                                                                          capsys, monkeypatch):
    import json
    import shlex

    from comparison.cli import main

    out, plan = tiny_report
    text = (out / "report.md").read_text()
    section = text.split("### The same removal in every engine", 1)[1].split("\n## ", 1)[0]
    assert f"`{plan.compare.command()}`" in section
    document = json.loads((out / "compare" / "compare" / "compare.json").read_text())
    assert set(document["pairs"]) == {"pseudo-pymunk", "pseudo-lammps", "pymunk-lammps"}
    assert document["removals"] == 4
    for pair, row in document["pairs"].items():
        low, high = row["median_jaccard_interval"]
        cells = f"| {pair} | {row['median_jaccard']:.3g} [{low:.3g}, {high:.3g}] |"
        assert cells in section
        spearman = row["size_spearman"]
        assert section.split(f"| {pair} |", 1)[1].split("\n", 1)[0].rstrip().endswith(
            f"| {'n/a' if spearman is None else f'{spearman:.3g}'} |")
    assert plan.compare.name in text.split("## Provenance", 1)[1]
    # The printed command, run from the report's folder into another folder, makes the
    # same table.  LAMMPS rows are left out: a LAMMPS pile restored from its restart
    # file has been seen to relax to positions differing by ~5e-4 cells from one worker
    # process to another (reference.lammps.LammpsPile.removal_response; the pseudo and
    # pymunk rows must agree exactly).
    import pandas as pd

    monkeypatch.chdir(out)
    argv = shlex.split(plan.compare.command(out="again"))[1:]
    assert main(argv) == 0
    capsys.readouterr()
    again = pd.read_parquet(out / "again" / "compare.parquet")
    made = pd.read_parquet(out / "compare" / "compare" / "compare.parquet")
    assert again["engine"].tolist() == made["engine"].tolist()
    exact = (made["engine"] != "lammps").to_numpy()
    for column in ("removed", "size", "packing_change", "displacement"):
        assert [np.asarray(v).tolist() for v in again[column][exact]] == \
            [np.asarray(v).tolist() for v in made[column][exact]], column


def test_the_quick_plan_compares_the_three_disc_engines_on_a_small_walled_bin():
    from comparison.report.plan import PLANS

    quick = PLANS["quick"]().compare
    assert quick.engines == ("pseudo", "pymunk", "lammps")
    assert (quick.width, quick.grains, quick.boundary, quick.total_removals) == \
        (12, 60, "walls", 10)
