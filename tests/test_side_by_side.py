"""``avalanches side-by-side``: groups of runs measured alike, on hand-made run directories."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import error_line
from test_analyze import make_run

from comparison.cli import main
from comparison.report.side_by_side import (
    Group,
    _mean_with_error,
    measure_group,
    parse_groups,
    write_side_by_side,
)
from comparison.runs.io import read_events, read_json, write_json
from engine_api import InputError


def _as_lammps(directory, time_step):
    """``make_run``'s directory relabelled as a LAMMPS run with ``time_step`` tau per step."""
    meta = read_json(directory / "run.json")
    meta["engine"] = "lammps"
    meta["parameters"] = {"time_step": time_step}
    write_json(directory / "run.json", meta)
    return directory


def test_group_means_are_those_of_the_steady_events_of_its_runs(tmp_path):
    first = make_run(tmp_path / "a", seed=0, events=2000)
    second = make_run(tmp_path / "b", seed=1, events=2000)
    result = measure_group(Group("hand", (str(first), str(second))), bootstrap=0)
    grains, lifetimes = [], []
    for directory, run in zip((first, second), result["runs"], strict=True):
        # The planted ramp ends at event 500 (make_run): the plateau starts near it.
        assert 450 <= run["plateau_start"] <= 600
        table = read_events(directory / "avalanches.parquet")
        grains.append(table["grains"].to_numpy()[run["plateau_start"]:])
        lifetimes.append(table["lifetime"].to_numpy()[run["plateau_start"]:])
    assert result["steady_events"] == sum(part.size for part in grains)
    assert result["mean_grains"]["mean"] == pytest.approx(np.concatenate(grains).mean(), rel=1e-12)
    assert result["mean_lifetime"]["mean"] == pytest.approx(np.concatenate(lifetimes).mean(),
                                                            rel=1e-12)
    assert result["mean_lifetime"]["unit"] == "steps"
    # The packing fraction of make_run's plateau is 0.75 with noise 1e-3.
    assert result["steady"]["mean"] == pytest.approx(0.75, abs=5e-4)
    # Both runs start from the flat snapshot and end with the bridge: one arch of three.
    assert result["arches"]["initial"]["fraction_in_arches"] == 0.0
    assert result["arches"]["final"]["fraction_in_arches"] == pytest.approx(3 / 5)


def test_reference_lifetimes_are_steps_times_the_time_step(tmp_path):
    steps = make_run(tmp_path / "steps", seed=4, events=1500)
    timed = _as_lammps(make_run(tmp_path / "timed", seed=4, events=1500), time_step=0.025)
    in_steps = measure_group(Group("a", (str(steps),)), bootstrap=0)
    in_tau = measure_group(Group("b", (str(timed),)), bootstrap=0)
    assert in_tau["mean_lifetime"]["unit"] == "tau"
    assert in_tau["mean_lifetime"]["mean"] == pytest.approx(
        0.025 * in_steps["mean_lifetime"]["mean"], rel=1e-12)
    assert in_tau["mean_lifetime"]["error"] == pytest.approx(
        0.025 * in_steps["mean_lifetime"]["error"], rel=1e-9)


def test_the_error_of_two_equal_parts_is_one_parts_over_root_two():
    rng = np.random.default_rng(7)
    part = rng.normal(10.0, 2.0, 4096)
    _, one = _mean_with_error([part])
    _, two = _mean_with_error([part, part.copy()])
    assert two == pytest.approx(one / np.sqrt(2.0), rel=1e-12)
    # Independent normal values: the block error is near sigma / sqrt(n) at every length.
    assert one == pytest.approx(2.0 / np.sqrt(4096), rel=0.35)


def test_too_few_values_for_a_block_error_give_none():
    assert _mean_with_error([np.arange(5.0)]) == (2.0, None)
    assert _mean_with_error([]) == (None, None)


def test_the_report_has_one_column_per_group_in_the_order_given(tmp_path):
    first = make_run(tmp_path / "a", seed=0, events=1500)
    second = make_run(tmp_path / "b", seed=1, events=1500)
    out = tmp_path / "report"
    assert main(["side-by-side", f"second={second}", f"first={first}", "--out", str(out),
                 "--title", "two hand runs"]) == 0
    text = (out / "side-by-side.md").read_text()
    assert text.startswith("# two hand runs\n")
    assert "| quantity | paper | second | first |" in text
    document = json.loads((out / "side-by-side.json").read_text())
    assert [group["name"] for group in document["groups"]] == ["second", "first"]
    assert document["command"] == (f"avalanches side-by-side second={second} first={first} "
                                   f"--out {out} --title 'two hand runs'")
    assert (out / "side-by-side.png").stat().st_size > 10_000


@pytest.mark.parametrize(("spec", "message"), [
    ("no-equals-sign", "is not NAME=RUN"),
    ("=a", "is not NAME=RUN"),
    ("name=", "is not NAME=RUN"),
])
def test_parse_groups_refuses_malformed_groups(spec, message):
    with pytest.raises(InputError, match=message):
        parse_groups([spec])


def test_bad_groups_are_refused_in_one_line_and_nothing_is_written(tmp_path, capsys):
    run = make_run(tmp_path / "a", seed=0, events=1500)
    other = _as_lammps(make_run(tmp_path / "b", seed=1, events=1500), time_step=0.01)
    out = tmp_path / "report"
    cases = [
        ([f"x={run}", f"x={run}"], "group name 'x' given twice"),
        ([f"x={run},{other}"], "not a run of the same model"),
        ([f"x={tmp_path / 'missing'}"], "is not a run directory"),
        (["x"], "is not NAME=RUN"),
    ]
    for groups, message in cases:
        assert main(["side-by-side", *groups, "--out", str(out)]) == 2
        line = error_line(capsys.readouterr().err)
        assert message in line
        assert not out.exists()


def test_an_existing_file_as_the_output_folder_is_refused_untouched(tmp_path):
    run = make_run(tmp_path / "a", seed=0, events=1500)
    target = tmp_path / "report"
    target.write_text("keep")
    with pytest.raises(InputError, match="is not a folder"):
        write_side_by_side([f"x={run}"], target, command="c")
    assert target.read_text() == "keep"


def _deposit(tmp_path, capsys, seed, **options):
    """A pseudo-dynamics deposit file and the packing fraction ``avalanches deposit`` printed."""
    path = tmp_path / f"deposit-{seed}-{len(options)}.npz"
    extra = [item for key, value in options.items() for item in (f"--{key}", str(value))]
    assert main(["deposit", "--engine", "pseudo", "--width", "20", "--grains", "200",
                 "--seed", str(seed), *extra, "--out", str(path)]) == 0
    printed = capsys.readouterr().out
    return path, float(printed.split("packing fraction ")[1].split()[0])


def test_a_group_of_deposits_gives_their_poured_packing_and_nothing_of_undermining(
        tmp_path, capsys):
    first, first_value = _deposit(tmp_path, capsys, seed=1)
    second, second_value = _deposit(tmp_path, capsys, seed=2)
    result = measure_group(Group("poured", (str(first), str(second))))
    assert result["deposits"] is True
    assert [run["seed"] for run in result["runs"]] == ["1", "2"]
    # The deposit command prints four decimals of the same band rule.
    assert result["initial"] == pytest.approx((first_value + second_value) / 2, abs=1e-4)
    assert result["initial_error"] == pytest.approx(abs(first_value - second_value) / 2,
                                                    abs=1e-4)
    assert result["steady"] is None and result["fits"] is None
    assert result["order"]["initial"]["mean_abs_psi6"] is not None


def test_deposits_of_different_models_or_mixed_with_runs_are_refused(tmp_path, capsys):
    first, _ = _deposit(tmp_path, capsys, seed=1)
    other, _ = _deposit(tmp_path, capsys, seed=2, delta=0.2)
    run = make_run(tmp_path / "run", seed=0, events=1500)
    out = tmp_path / "report"
    for group, message in ((f"x={first},{other}", "not a deposit of the same model"),
                           (f"x={first},{run}", "mixes deposit files and run directories")):
        assert main(["side-by-side", group, "--out", str(out)]) == 2
        assert message in error_line(capsys.readouterr().err)
        assert not out.exists()


def test_the_validation_report_shows_the_chains_beside_it_and_nothing_without_them(tmp_path):
    from comparison.report.sections import dem_chains_lines

    report = tmp_path / "reports" / "validation"
    report.mkdir(parents=True)
    assert dem_chains_lines(report) == []
    first = make_run(tmp_path / "a", seed=0, events=1500)
    second = make_run(tmp_path / "b", seed=1, events=1500)
    write_side_by_side([f"hand={first},{second}"], tmp_path / "reports" / "dem" / "periodic",
                       command="avalanches side-by-side hand=a,b --out dem/periodic")
    lines = dem_chains_lines(report)
    document = json.loads((tmp_path / "reports" / "dem" / "periodic" / "side-by-side.json")
                          .read_text())
    (group,) = document["groups"]
    (row,) = [line for line in lines if line.startswith("| hand |")]
    assert row.startswith(f"| hand | 2 (1500, 1500 events) | {group['steady_events']} |")
    # Set down by hand, not by format_value_error: the pooled plateau of make_run's runs.
    assert 0.7495 < group["steady"]["mean"] < 0.7505 and 1e-5 < group["steady"]["error"] < 1e-3
    mean, error = group["steady"]["mean"], group["steady"]["error"]
    digits = 1 - int(np.floor(np.log10(error)))
    assert f"| {mean:.{digits}f} +- {error:.{digits}f} |" in row
    assert "avalanches side-by-side hand=a,b --out dem/periodic" in lines[0]
