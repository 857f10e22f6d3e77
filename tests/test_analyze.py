"""analyze() on tiny run directories written here with comparison.runs.io."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from comparison.bench.analysis import synthetic_disc_snapshot, synthetic_lattice_snapshot
from comparison.measure.arches import arch_statistics
from comparison.report.analyze import SCHEMA, SCHEMA_VERSION, analyze, format_text
from comparison.runs.io import write_events, write_json, write_snapshot
from engine_api import SUPPORT_FLOOR, InputError, Snapshot

F = SUPPORT_FLOOR
R = 1.0 / np.sqrt(2.0) + 1e-6


def bridge_snapshot(width=20.0):
    """Five grains: 0 and 4 on the floor, the arch 1-2-3 over the hole between them."""
    return Snapshot(
        x=np.array([1.0, 2.2, 3.5, 4.8, 6.0]), y=np.array([R, 2.0, 2.6, 2.0, R]), radius=R,
        width=width, boundary="periodic", support_left=np.array([F, 0, 1, 2, F]),
        support_right=np.array([F, 2, 3, 4, F]), source="hand",
    )


def flat_snapshot(width=20.0):
    """Five grains on the floor: no arch."""
    return Snapshot(
        x=np.arange(5.0) * 2 * R, y=np.full(5, R), radius=R, width=width, boundary="periodic",
        support_left=np.full(5, F), support_right=np.full(5, F), source="hand",
    )


def hexagonal_snapshot(columns=10, rows=6):
    """Touching discs in hexagonal rows, periodic over a whole number of diameters."""
    diameter = 2 * R
    x = np.array([(c + 0.5 * (r % 2)) * diameter for r in range(rows) for c in range(columns)])
    y = np.array([R + r * diameter * np.sqrt(3) / 2 for r in range(rows) for c in range(columns)])
    codes = np.full(x.size, F)
    return Snapshot(x=x, y=y, radius=R, width=columns * diameter, boundary="periodic",
                    support_left=codes, support_right=codes, source="hand")


def make_run(directory, *, width=20, grains=5, events=3000, tau=1.6, seed=0, cutoff=None,
             sizes=None, final=None):
    """A run directory with a power-law size column of exponent ``tau`` and lifetimes of 1.9.

    The packing fraction relaxes from 0.82 to 0.75 over the first 500 events.
    ``sizes`` replaces the size column; ``final`` the last snapshot (default: a bridge).
    """
    rng = np.random.default_rng(seed)
    directory.mkdir(parents=True)
    (directory / "snapshots").mkdir()
    sizes = rng.zipf(tau, events) if sizes is None else np.array(sizes, dtype=np.int64)
    if cutoff is not None:
        while np.any(sizes > cutoff):
            big = sizes > cutoff
            sizes[big] = rng.zipf(tau, int(big.sum()))
    sizes[:5] = 0  # a few events where nothing moved
    lifetimes = rng.zipf(1.9, events)
    lifetimes[:5] = 0
    t = np.arange(events)
    packing = np.where(t < 500, 0.82 - 0.07 * t / 500, 0.75) + rng.normal(0, 1e-3, events)
    write_events(directory / "avalanches.parquet", {
        "event": t, "removed": rng.integers(0, grains, events), "size": sizes,
        "grains": np.minimum(sizes, grains), "lifetime": lifetimes, "packing_fraction": packing,
    })
    write_json(directory / "run.json", {"engine": "hand", "width": width, "grains": grains,
                                        "events": events, "seed": seed, "parameters": {"delta": 0.1}})
    write_snapshot(directory / "snapshots" / "event-0000000.npz", flat_snapshot(width))
    write_snapshot(directory / "snapshots" / f"event-{events:07d}.npz",
                   bridge_snapshot(width) if final is None else final)
    return directory


def test_analyze_one_run(tmp_path):
    run = make_run(tmp_path / "run")
    result = analyze([str(run)], bootstrap=50)
    assert result["schema"] == SCHEMA
    assert result["schema_version"] == SCHEMA_VERSION
    assert result["scaling"] == []
    (entry,) = result["runs"]
    assert entry["engine"] == "hand"
    assert entry["width"] == 20
    assert entry["grains"] == 5
    assert entry["events"] == 3000
    steady = entry["packing"]["steady"]
    # The ramp ends at event 500; MSER cuts within a few batches of it.
    assert 450 <= steady["start_event"] <= 600
    assert steady["mean"] == pytest.approx(0.75, abs=5e-4)
    assert entry["fit_events"] == 3000 - steady["start_event"]
    # The zero-size events are all in the transient, so none reach the fit.
    assert entry["tau_s"]["zeros"] == 0
    assert entry["tau_s"]["n_total"] == entry["fit_events"]
    for key, alpha in (("tau_s", 1.6), ("tau_t", 1.9)):
        fit = entry[key]
        assert fit["error"] is None
        assert abs(fit["alpha"] - alpha) < 4 * fit["alpha_error"]
        assert fit["ci_low"] < fit["alpha"] < fit["ci_high"]
    assert entry["arches_initial"]["n_arches"] == 0
    final = entry["arches_final"]
    assert final["snapshot"] == "event-0003000.npz"
    assert final["n_arches"] == 1
    assert final["size_values"] == [3]
    assert final["fraction_in_arches"] == pytest.approx(0.6)
    # The JSON form is strict JSON (no NaN) and round-trips.
    text = json.dumps(result, allow_nan=False)
    assert json.loads(text) == result
    report = format_text(result)
    assert "tau_s = " in report
    # Error to two significant figures, the mean to the same decimals.
    assert re.search(r"steady 0\.7[45]\d{4} \+- 0\.0000\d\d from event", report)
    assert "tau_s = 1.6" in report
    assert "1 arches, 60.0% of 5 grains" in report


def test_analyze_is_reproducible(tmp_path):
    run = make_run(tmp_path / "run")
    assert analyze([str(run)], bootstrap=20, rng=3) == analyze([str(run)], bootstrap=20, rng=3)
    assert analyze([str(run)], bootstrap=20, rng=3) != analyze([str(run)], bootstrap=20, rng=4)


def test_analyze_several_widths_gives_finite_size_scaling(tmp_path):
    # Cutoff growing as L^2: the moment analysis must see D ~ 2.
    runs = [make_run(tmp_path / f"L{w}", width=w, seed=w, events=4000, tau=1.5, cutoff=w**2)
            for w in (8, 16, 32)]
    result = analyze([str(r) for r in runs], bootstrap=20)
    (group,) = result["scaling"]
    assert group["widths"] == [8.0, 16.0, 32.0]
    assert group["runs"] == [0, 1, 2]
    moments = group["size_moments"]
    assert moments["error"] is None
    assert moments["D"] == pytest.approx(2.0, abs=0.3)
    assert len(group["direct_tau_s"]) == 3
    assert "finite-size scaling, engine hand" in format_text(result)
    json.dumps(result, allow_nan=False)


def _names(value) -> set[str]:
    """The name of every key of a JSON value, at any depth."""
    if isinstance(value, dict):
        return set(value).union(*(_names(inner) for inner in value.values()))
    if isinstance(value, list):
        return set().union(*(_names(inner) for inner in value))
    return set()


def test_every_key_of_the_json_output_is_documented(tmp_path):
    from pathlib import Path

    page = (Path(__file__).resolve().parents[1] / "docs" / "analyze-json.md").read_text()
    words = {word for span in re.findall(r"`([^`]+)`", page)
             for word in re.findall(r"[A-Za-z_][A-Za-z_0-9.]*", span)}
    documented = words | {part for word in words for part in word.split(".")}
    runs = [make_run(tmp_path / f"L{w}", width=w, seed=w, events=1500, tau=1.5, cutoff=w**2,
                     final=hexagonal_snapshot())
            for w in (8, 16)]
    result = analyze([str(r) for r in runs], bootstrap=5)
    assert result["scaling"], "the two widths must give a scaling object to check"
    assert result["runs"][0]["order_final"], "a bond order must be there to check its keys"
    assert sorted(_names(result) - documented) == []
    # The run object's packing keys are set out by their paths.
    packing = {f"packing.{key}" for key in result["runs"][0]["packing"]}
    assert sorted(packing - documented) == []


def test_bond_order_of_the_first_and_last_snapshots(tmp_path):
    run = make_run(tmp_path / "run", events=300, final=hexagonal_snapshot())
    (entry,) = analyze([str(run)], bootstrap=5)["runs"]
    # Five discs on the floor have no bulk band: no order parameter, said as null.
    assert entry["order_initial"] is None
    final = entry["order_final"]
    assert final["snapshot"] == "event-0000300.npz"
    # The hexagonal crystal's bulk rows: every disc ordered, six neighbours each.
    assert final["mean_abs_psi6"] == pytest.approx(1.0, abs=1e-12)
    assert final["six_neighbour_fraction"] == 1.0
    assert final["n_grains"] == 60 and 0 < final["n_band"] <= 40
    text = format_text(analyze([str(run)], bootstrap=5))
    assert "bond order, first snapshot: none" in text
    assert "bond order, last snapshot (event-0000300.npz): mean |psi_6| 1.000" in text
    assert "100.0% with six neighbours" in text


def test_analyze_rejects_what_is_not_a_run(tmp_path):
    with pytest.raises(InputError, match="not a run directory"):
        analyze([str(tmp_path / "missing")])
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match=r"no run\.json"):
        analyze([str(tmp_path / "empty")])
    with pytest.raises(InputError, match="at least one"):
        analyze([])


def test_bench_snapshots_have_arches():
    assert arch_statistics(synthetic_disc_snapshot(2000, width=50)).n_arches > 0
    assert arch_statistics(synthetic_lattice_snapshot(2000, width=50)).n_arches > 0


def test_analyze_measures_the_correlation_of_the_sizes_and_widens_the_error(tmp_path):
    from test_fits import _lag_sum_correlation_time, ar1_power_law

    phi = 0.9
    sizes = ar1_power_law(1.6, 8000, phi, np.random.default_rng(60), xmax=5000)
    correlated = make_run(tmp_path / "correlated", events=8000, sizes=sizes)
    independent = make_run(tmp_path / "independent", events=8000,
                           sizes=np.random.default_rng(61).permutation(sizes))
    result = analyze([str(correlated), str(independent)], bootstrap=200)
    fit, shuffled = result["runs"][0]["tau_s"], result["runs"][1]["tau_s"]
    start = result["runs"][0]["events"] - result["runs"][0]["fit_events"]
    steady = sizes[start:]
    in_tail = steady >= fit["xmin"]
    contribution = np.where(in_tail, np.log(steady) - np.log(steady[in_tail]).mean(), 0.0)
    # The measured time is of the fitted series (log s, and each event's
    # contribution to the exponent); the reference sums their lags directly
    # (150 lags: phi^150 ~ 1e-7).  25%: the estimate's own error from ~7500
    # events at tau ~ 8 is about 10%.
    reference = max(_lag_sum_correlation_time(np.log(steady), 150),
                    _lag_sum_correlation_time(contribution, 150))
    assert fit["correlation_time"] == pytest.approx(reference, rel=0.25)
    assert fit["block_length"] >= 2 * fit["correlation_time"]
    assert fit["correlated_error"] == fit["bootstrap_error"]
    # Shuffled, the same sizes are independent: tau ~ 0.5, and the correlated
    # run's error is larger by about sqrt(2 tau) (~4; more than 2 asked).
    assert shuffled["correlation_time"] == pytest.approx(0.5, abs=0.07)
    assert fit["correlated_error"] > 2 * shuffled["correlated_error"]
    assert "correlation time" in format_text(result)


def test_command_line_bootstrap_seed_and_plateau_start(tmp_path, capsys):
    from comparison.cli import main

    run = make_run(tmp_path / "r", events=1500)

    def output(*flags):
        assert main(["analyze", str(run), "--json", *flags]) == 0
        return json.loads(capsys.readouterr().out)

    default = output()
    given = output("--plateau-start", "800", "--bootstrap", "20", "--seed", "3")
    assert given["settings"] == {"bootstrap": 20, "seed": 3, "plateau_start": 800}
    steady = given["runs"][0]["packing"]["steady"]
    assert (steady["start_event"], steady["rule"], steady["n_plateau"]) == (800, "given", 700)
    assert given["runs"][0]["fit_events"] == 700
    # The MSER-5 start of this series lies near the end of the planted 500-event ramp,
    # not at 800: the flag, not the detector, set the start above.
    assert 400 <= default["runs"][0]["packing"]["steady"]["start_event"] <= 650
    assert default["runs"][0]["packing"]["steady"]["rule"] == "MSER-5"
    # Same seed, same bytes; another seed, other bootstrap intervals.
    again = output("--plateau-start", "800", "--bootstrap", "20", "--seed", "3")
    other = output("--plateau-start", "800", "--bootstrap", "20", "--seed", "4")
    assert again == given
    assert other["runs"][0]["tau_s"]["ci_low"] != given["runs"][0]["tau_s"]["ci_low"]
    assert other["runs"][0]["tau_s"]["alpha"] == given["runs"][0]["tau_s"]["alpha"]


@pytest.mark.parametrize(("flags", "message"), [
    (["--plateau-start", "1490"], "leaves 10 events"),
    (["--plateau-start", "-1"], "non-negative integer"),
    (["--bootstrap", "-2"], "non-negative"),
])
def test_command_line_refuses_a_bad_plateau_start_or_bootstrap(tmp_path, capsys, flags, message):
    from comparison.cli import main

    run = make_run(tmp_path / "r", events=1500)
    assert main(["analyze", str(run), *flags]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
