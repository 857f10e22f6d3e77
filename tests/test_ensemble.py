"""Ensemble analysis of a sweep folder, on hand-made runs with known answers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from comparison.cli import main
from comparison.measure.packing import packing_fraction
from comparison.report.analyze import analyze_run
from comparison.report.ensemble import (
    analyze_grid,
    analyze_sweep,
    format_grid,
    format_text,
    is_grid_sweep,
    is_sweep,
    plot_ensemble_collapse,
)
from comparison.runs.io import write_events, write_json, write_snapshot
from engine_api import InputError, Snapshot

WIDTHS = (10, 20, 40)
GRAINS = 100
EVENTS = 4000
#: Events of the linear decay 0.82 -> plateau before the steady state.
TRANSIENT = 500
#: Plateau of seed 0 and seed 1: their mean is 0.750, standard error 0.002.
PLATEAUS = (0.748, 0.752)
#: Plateau start, avalanches per grain, of the mean over two seeds: MSER-5 starts at
#: the ramp's last batch (event 495) for most seeds, and over 200 pairs of seeds of
#: these series the two-seed mean lies in 4.95 to 5.53.  A start before the last
#: tenth of the ramp (4.5), or counted in batches of 5 (1.0), falls outside.
START_WINDOW = (4.9, 5.6)
#: Noise on the plateau; the per-seed means differ from PLATEAUS by ~ 1e-3 / sqrt(3500).
PLATEAU_NOISE = 1e-3
TAU_T = 2.0
TAU_S, D_S = 1.5, 1.5
#: One event in ten moves nothing (size and lifetime 0); fits must leave it out.
ZERO_EVERY = 10
#: Statistical tolerance of an exponent fitted on ~ 3000 events (about 3 standard errors).
EXPONENT_TOLERANCE = 0.1


def _discrete_power_law(rng, tau: float, largest: int, n: int) -> np.ndarray:
    """Exact draws of P(k) ~ k^-tau on 1..largest."""
    support = np.arange(1, largest + 1)
    weights = support.astype(np.float64) ** -tau
    return rng.choice(support, size=n, p=weights / weights.sum())


def _square_snapshot(width: int) -> Snapshot:
    radius = 1 / math.sqrt(2) + 1e-6
    x, y = np.meshgrid(np.arange(1.0, width, 2.0), radius + 2.0 * np.arange(width // 2))
    n = x.size
    return Snapshot(x=x.ravel(), y=y.ravel(), radius=radius, width=float(width),
                    boundary="periodic", support_left=np.full(n, -3, dtype=np.int64),
                    support_right=np.full(n, -3, dtype=np.int64), source="by hand",
                    lattice=False)


def _write_run(run_dir, rng, width: int, plateau: float, *, complete: bool = True) -> None:
    (run_dir / "snapshots").mkdir(parents=True)
    write_snapshot(run_dir / "snapshots" / "event-0000000.npz", _square_snapshot(width))
    series = np.concatenate([np.linspace(0.82, plateau, TRANSIENT),
                             plateau + PLATEAU_NOISE * rng.standard_normal(EVENTS - TRANSIENT)])
    sizes = _discrete_power_law(rng, TAU_S, int(width**D_S), EVENTS)
    lifetimes = _discrete_power_law(rng, TAU_T, 100_000, EVENTS)
    sizes[::ZERO_EVERY] = 0
    lifetimes[::ZERO_EVERY] = 0
    write_events(run_dir / "avalanches.parquet", {
        "event": np.arange(EVENTS), "removed": np.zeros(EVENTS, dtype=np.int64),
        "size": sizes, "grains": np.minimum(sizes, GRAINS), "lifetime": lifetimes,
        "packing_fraction": series})
    write_json(run_dir / "run.json", {"status": "complete" if complete else "running"})


@pytest.fixture(scope="module")
def sweep_folder(tmp_path_factory):
    root = tmp_path_factory.mktemp("ensemble")
    rng = np.random.default_rng(7)
    runs = []
    for width in WIDTHS:
        for index, plateau in enumerate(PLATEAUS):
            path = f"L{width:03d}/seed-{index:02d}"
            _write_run(root / path, rng, width, plateau)
            runs.append({"width": width, "index": index, "path": path, "grains": GRAINS})
    # A third seed at L = 10 that has not finished: left out, counted as missing.
    _write_run(root / "L010/seed-02", rng, 10, 0.70, complete=False)
    runs.append({"width": 10, "index": 2, "path": "L010/seed-02", "grains": GRAINS})
    write_json(root / "sweep.json", {"format": 1, "runs": runs, "request": {
        "engine": "pseudo", "widths": list(WIDTHS), "seeds": 3, "events": EVENTS,
        "grains": {str(width): GRAINS for width in WIDTHS}, "snapshot_every": None,
        "options": {}, "root_seed": 1}})
    return root


@pytest.fixture(scope="module")
def result(sweep_folder):
    return analyze_sweep(sweep_folder, bootstrap=20, rng=0)


def test_plateau_is_the_mean_over_seeds_with_its_standard_error(result):
    assert [size.width for size in result.sizes] == list(WIDTHS)
    for size in result.sizes:
        steady = size.packing_steady
        assert steady.n == 2
        assert steady.mean == pytest.approx(np.mean(PLATEAUS), abs=1e-4)
        # std(ddof=1) of (0.748, 0.752) / sqrt(2) = 0.002
        assert steady.error == pytest.approx(0.002, abs=1e-4)
        for value, plateau in zip(steady.values, PLATEAUS, strict=True):
            assert value == pytest.approx(plateau, abs=1e-4)
        # The decay lasts TRANSIENT events; MSER-5 starts the plateau near its end.
        assert START_WINDOW[0] <= size.plateau_start.mean <= START_WINDOW[1]
        assert size.plateau_reached == 2
        expected_initial = packing_fraction(_square_snapshot(size.width))
        assert size.packing_initial.mean == pytest.approx(expected_initial, rel=1e-12)


def test_an_unfinished_run_is_left_out_and_counted(result):
    by_width = {size.width: size for size in result.sizes}
    assert (by_width[10].runs, by_width[10].missing) == (2, 1)
    assert by_width[20].missing == 0


def test_exponents_per_seed_pooled_and_by_moments(result):
    for size in result.sizes:
        assert size.tau_t.n == 2
        assert size.tau_t.mean == pytest.approx(TAU_T, abs=EXPONENT_TOLERANCE)
        pooled = size.pooled_tau_t
        assert pooled["error"] is None
        assert pooled["alpha"] == pytest.approx(TAU_T, abs=EXPONENT_TOLERANCE)
        # Zero-lifetime events of the steady part are counted and left out of the fit.
        start = [round(v * GRAINS) for v in size.plateau_start.values]
        assert pooled["zeros"] == sum(sum(1 for k in range(s, EVENTS) if k % ZERO_EVERY == 0)
                                      for s in start)
        assert pooled["n_total"] == sum(EVENTS - s for s in start) - pooled["zeros"]
    moments = result.size_moments
    assert moments["error"] is None
    assert moments["sizes"] == [float(w) for w in WIDTHS]
    assert moments["D"] == pytest.approx(D_S, abs=EXPONENT_TOLERANCE)
    assert moments["tau"] == pytest.approx(TAU_S, abs=EXPONENT_TOLERANCE)
    assert moments["D_error"] > 0
    assert moments["tau_error"] > 0


def test_same_sweep_same_numbers_and_a_readable_report(sweep_folder, result):
    again = analyze_sweep(sweep_folder, bootstrap=20, rng=0)
    assert again.to_dict() == result.to_dict()
    text = format_text(result)
    assert "L = 10: N = 100, 4000 events per run, 2 seeds, 1 runs incomplete" in text
    assert "steady 0.7500 +- 0.0020 (n = 2)" in text
    assert "finite-size scaling of s (moments, L = 10, 20, 40)" in text


def test_collapse_plot_has_one_curve_per_width(result):
    ax = plot_ensemble_collapse(result, "size")
    assert len(ax.get_legend().get_texts()) == len(WIDTHS)
    with pytest.raises(InputError, match="quantity must be"):
        plot_ensemble_collapse(result, "mass")


def test_not_a_sweep_is_refused(tmp_path):
    assert not is_sweep(tmp_path)
    with pytest.raises(InputError, match="not a sweep folder"):
        analyze_sweep(tmp_path)


# --------------------------------------------------------------------------- grid sweeps

GRID_WIDTHS = (10, 20)
GRID_VARY = {"delta": [0.05, 0.1], "update_order": ["random", "sweep"]}
#: Plateau of each combination, seed 0 and seed 1 (each pair: mean +- 0.002 standard error).
GRID_PLATEAUS = {(0.05, "random"): (0.738, 0.742), (0.05, "sweep"): (0.748, 0.752),
                 (0.1, "random"): (0.758, 0.762), (0.1, "sweep"): (0.768, 0.772)}


@pytest.fixture(scope="module")
def grid_folder(tmp_path_factory):
    root = tmp_path_factory.mktemp("grid")
    rng = np.random.default_rng(8)
    runs = []
    grains = {}
    for (delta, order), plateaus in GRID_PLATEAUS.items():
        combination = f"delta={delta},update_order={order}"
        grains[combination] = {str(width): GRAINS for width in GRID_WIDTHS}
        for width in GRID_WIDTHS:
            for index, plateau in enumerate(plateaus):
                path = f"{combination}/L{width:03d}/seed-{index:02d}"
                _write_run(root / path, rng, width, plateau)
                # What analyze_run reads to find the plateau (the driver writes more).
                write_json(root / path / "run.json", {"status": "complete", "engine": "pseudo",
                                                      "width": width, "grains": GRAINS})
                runs.append({"combination": {"delta": delta, "update_order": order},
                             "width": width, "index": index, "path": path, "grains": GRAINS})
    write_json(root / "sweep.json", {"format": 2, "runs": runs, "request": {
        "engine": "pseudo", "widths": list(GRID_WIDTHS), "seeds": 2, "events": EVENTS,
        "grains": grains, "snapshot_every": None, "options": {}, "vary": GRID_VARY,
        "root_seed": 1}})
    return root


@pytest.fixture(scope="module")
def grid_result(grid_folder):
    return analyze_grid(grid_folder, bootstrap=10, rng=0)


def test_a_grid_gives_one_row_per_combination_and_width(grid_result):
    rows = grid_result.rows()
    assert [(row["combination"]["delta"], row["combination"]["update_order"], row["width"])
            for row in rows] == [(delta, order, width) for delta, order in GRID_PLATEAUS
                                 for width in GRID_WIDTHS]
    for row in rows:
        plateaus = GRID_PLATEAUS[row["combination"]["delta"], row["combination"]["update_order"]]
        steady = row["packing_steady"]
        assert steady["n"] == 2
        assert steady["mean"] == pytest.approx(np.mean(plateaus), abs=1e-4)
        # std(ddof=1) of two plateaus 0.004 apart / sqrt(2) = 0.002
        assert steady["error"] == pytest.approx(0.002, abs=1e-4)
        assert row["tau_t"]["mean"] == pytest.approx(TAU_T, abs=EXPONENT_TOLERANCE)


def test_a_grid_row_is_what_analysing_its_run_folders_gives(grid_folder, grid_result):
    for row in grid_result.rows():
        folders = [grid_folder / row["folder"] / f"L{row['width']:03d}" / f"seed-{index:02d}"
                   for index in range(2)]
        direct = [analyze_run(folder, bootstrap=0) for folder in folders]
        for name, values in (
                ("packing_steady", [run["packing"]["steady"]["mean"] for run in direct]),
                ("tau_s", [run["tau_s"]["alpha"] for run in direct]),
                ("tau_t", [run["tau_t"]["alpha"] for run in direct])):
            estimate = row[name]
            assert estimate["values"] == pytest.approx(values, rel=1e-12), (row["folder"], name)
            assert estimate["mean"] == pytest.approx(np.mean(values), rel=1e-12)
            assert estimate["error"] == pytest.approx(np.std(values, ddof=1) / math.sqrt(2),
                                                      rel=1e-9)


def test_a_grid_table_and_its_json_from_the_command_line(grid_folder, grid_result, capsys):
    assert is_grid_sweep(grid_folder)
    text = format_grid(grid_result)
    lines = text.splitlines()
    assert lines[1].split()[:4] == ["delta", "update_order", "L", "N"]
    # A title, a header and 4 combinations x 2 widths.
    assert len(lines) == 2 + 8
    assert lines[2].split()[:5] == ["0.05", "random", "10", "100", "2/2"]
    assert "0.7400 +- 0.0020" in lines[2]
    assert main(["analyze", str(grid_folder), "--bootstrap", "10", "--seed", "0",
                 "--json"]) == 0
    document = json.loads(capsys.readouterr().out)
    assert document == json.loads(json.dumps(grid_result.to_dict()))
    assert document["schema"] == "internal-avalanches/grid"
    assert len(document["rows"]) == 8
    with pytest.raises(InputError, match="is a grid sweep"):
        analyze_sweep(grid_folder)
