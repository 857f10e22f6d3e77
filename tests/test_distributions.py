"""Pooled distributions (the paper's Fig. 2) and reading runs in progress."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_analyze import make_run

from comparison.cli import main
from comparison.report.analyze import analyze
from comparison.report.distributions import pool_runs, write_distributions
from comparison.runs.driver import run
from comparison.runs.io import read_events, read_run_events, write_json
from engine_api import InputError

SMALL = {"engine": "pseudo", "width": 12, "grains": 90, "events": 120}


class _Stop(Exception):
    pass


def _interrupted_run(directory, stop_after, seed=3):
    """A real run stopped after ``stop_after`` events, checkpointing after every event."""

    def stop(done):
        if done == stop_after:
            raise _Stop

    with pytest.raises(_Stop):
        run(**SMALL, seed=seed, out=directory, progress=False, checkpoint_seconds=0.0,
            on_event=stop)
    return directory


def test_a_run_in_progress_reads_as_the_prefix_of_the_whole_run(tmp_path):
    whole = run(**SMALL, seed=3, out=tmp_path / "whole", progress=False)
    partial = _interrupted_run(tmp_path / "partial", stop_after=70)
    assert not (partial / "avalanches.parquet").exists()
    rows, complete = read_run_events(partial)
    assert not complete
    reference, reference_complete = read_run_events(whole)
    assert reference_complete
    # The checkpoint holds every event up to the one before the stop (the stop
    # comes after the checkpoint of event 69 and before that of event 70).
    assert 69 <= len(rows) <= 70
    for column in reference.columns:
        np.testing.assert_array_equal(rows[column].to_numpy(),
                                      reference[column].to_numpy()[: len(rows)])
    result = analyze([str(partial)], bootstrap=0)
    assert result["runs"][0]["complete"] is False
    assert result["runs"][0]["events"] == len(rows)


def test_read_run_events_refuses_a_folder_without_events(tmp_path):
    with pytest.raises(ValueError, match=r"no avalanches\.parquet and no checkpoint"):
        read_run_events(tmp_path)


def test_pooling_two_runs_keeps_exactly_their_steady_events(tmp_path):
    first = make_run(tmp_path / "a", seed=0)
    second = make_run(tmp_path / "b", seed=1)
    pool = pool_runs([str(first), str(second)], bootstrap=0)
    expected = []
    for directory, share in zip((first, second), pool.runs, strict=True):
        # The planted ramp ends at event 500 (see make_run).
        assert 450 <= share.plateau_start <= 600
        assert share.complete
        expected.append(read_events(directory / "avalanches.parquet")["size"]
                        .to_numpy()[share.plateau_start:])
    np.testing.assert_array_equal(pool.values["size"], np.concatenate(expected))
    assert pool.n_events == sum(3000 - share.plateau_start for share in pool.runs)


def test_pooled_fit_finds_the_planted_exponent(tmp_path):
    paths = [str(make_run(tmp_path / f"r{seed}", seed=seed, tau=1.6)) for seed in range(3)]
    pool = pool_runs(paths, bootstrap=0)
    fit = pool.fits("size")["ks"]
    # 7500 pooled zipf(1.6) events: the MLE error is about 0.01; 5 sigma.
    assert fit.alpha == pytest.approx(1.6, abs=0.05)
    # A pure power law has no bump: its straight part may run up to the largest
    # value, and is the planted law (5 sigma, as above).
    fits = pool.fits("size")
    assert fits["scan"].bump_start is None
    straight = fits["straight"]
    assert straight.xmax >= 10 * straight.xmin
    assert straight.xmax <= pool.values["size"].max()
    assert abs(straight.alpha - 1.6) < 5 * straight.correlated_error


def test_runs_of_different_models_are_not_pooled(tmp_path):
    first = make_run(tmp_path / "a", seed=0)
    second = make_run(tmp_path / "b", seed=1)
    meta = json.loads((second / "run.json").read_text())
    meta["parameters"]["delta"] = 0.2
    write_json(second / "run.json", meta)
    with pytest.raises(InputError, match="differs in delta"):
        pool_runs([str(first), str(second)])
    third = make_run(tmp_path / "c", seed=2, width=30)
    with pytest.raises(InputError, match="L, N"):
        pool_runs([str(first), str(third)])


def test_cli_writes_report_json_and_figure(tmp_path, capsys):
    paths = [str(make_run(tmp_path / f"r{seed}", seed=seed)) for seed in range(2)]
    out = tmp_path / "fig2"
    assert main(["distributions", *paths, "--out", str(out)]) == 0
    assert {p.name for p in out.iterdir()} == {"distributions.md", "distributions.json",
                                               "distributions.png"}
    summary = json.loads((out / "distributions.json").read_text())
    assert summary["command"] == " ".join(["avalanches distributions", *paths, "--out", str(out)])
    assert summary["events"] == sum(r["events"] - r["plateau_start"] for r in summary["runs"])
    assert summary["quantities"]["size"]["max"] == max(
        int(read_events(f"{p}/avalanches.parquet")["size"].max()) for p in paths)
    text = (out / "distributions.md").read_text()
    assert summary["command"] in text
    # The table of alpha against the upper end of the straight part, row by row from the JSON.
    windows = summary["quantities"]["size"]["straight_windows"]
    assert windows["significance"] == 0.05
    assert windows["chosen"] is not None
    for row in windows["by_upper"]:
        assert f"| {row['upper']:.0f} | {row['alpha']:.3f} +- {row['alpha_error']:.3f} " in text
    chosen = [row for row in windows["by_upper"] if row["upper"] == windows["chosen"]["upper"]]
    assert len(chosen) == 1 and chosen[0]["accepted"]
    size_fit = summary["quantities"]["size"]["straight_fit"]
    assert size_fit["block_length"] >= 2 * size_fit["correlation_time"]
    assert "Pooled steady-state avalanches" in capsys.readouterr().out


def test_cli_bad_input_exits_2_and_writes_nothing(tmp_path, capsys):
    good = make_run(tmp_path / "a", seed=0)
    out = tmp_path / "fig2"
    assert main(["distributions", str(good), str(tmp_path / "missing"), "--out", str(out)]) == 2
    assert "not a run directory" in capsys.readouterr().err
    assert not out.exists()
    short = _interrupted_run(tmp_path / "short", stop_after=10)
    assert main(["distributions", str(short), "--out", str(out)]) == 2
    assert "too few" in capsys.readouterr().err
    assert not out.exists()
    with pytest.raises(InputError, match="at least one run"):
        write_distributions([], out, command="")
    assert not out.exists()
