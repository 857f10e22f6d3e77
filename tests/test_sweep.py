"""Sweeps on Dask: a killed worker, a killed sweep, bad input, seeds and sizes."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from distributed import Client, LocalCluster

import comparison
from comparison.cli import main
from comparison.runs.io import read_npz
from comparison.runs.sweep import (
    default_grains,
    run_seed,
    sweep,
)

# A small sweep: 4 runs of about a second each on one core, long enough to be
# caught in the middle (checkpoints every 0.2 s) and short enough for the default suite.
SWEEP = {"engine": "pseudo", "widths": [8, 10], "seeds": 2, "events": 1500, "grains": 120,
         "seed": 11}
CHECKPOINT_SECONDS = 0.2


def _tree_bytes(run_dir: Path) -> dict[str, bytes]:
    """The files of a run that must be reproducible, by relative path."""
    files = {"avalanches.parquet": (run_dir / "avalanches.parquet").read_bytes()}
    for path in sorted((run_dir / "snapshots").glob("*.npz")):
        files[f"snapshots/{path.name}"] = path.read_bytes()
    return files


def _run_dirs(root: Path) -> list[Path]:
    return sorted(root.glob("L*/seed-*"))


#: A run counts as caught in the middle when its checkpoint holds at most this many
#: events: a third of the run (about 0.2 s here) is still ahead, so a kill lands
#: before it ends.
MIDDLE = 1000


def _in_the_middle(run_dir: Path) -> bool:
    """Whether a run has checkpointed at most MIDDLE events and not finished."""
    if (run_dir / "avalanches.parquet").exists():
        return False
    try:
        done = int(read_npz(run_dir / "checkpoint.npz")["driver_events_done"])
    except FileNotFoundError:  # no checkpoint yet, or the run just finished
        return False
    return done <= MIDDLE


@pytest.fixture(scope="module")
def serial_reference(tmp_path_factory) -> Path:
    """The same runs one after another with the driver, seeds derived by hand."""
    root = tmp_path_factory.mktemp("serial")
    for width in SWEEP["widths"]:
        for index in range(SWEEP["seeds"]):
            child = np.random.SeedSequence(SWEEP["seed"]).spawn(width + 1)[width].spawn(
                SWEEP["seeds"])[index]
            seed = int(child.generate_state(1, np.uint64)[0] % np.uint64(2**63))
            comparison.run(engine=SWEEP["engine"], width=width, grains=SWEEP["grains"],
                           events=SWEEP["events"], seed=seed,
                           out=root / f"L{width:03d}" / f"seed-{index:02d}", progress=False)
    return root


def _assert_same_as_serial(out: Path, reference: Path) -> None:
    expected = [path.relative_to(reference) for path in _run_dirs(reference)]
    assert [path.relative_to(out) for path in _run_dirs(out)] == expected
    for relative in expected:
        run_dir = out / relative
        meta = json.loads((run_dir / "run.json").read_text())
        assert meta["status"] == "complete", relative
        assert not (run_dir / "checkpoint.npz").exists(), relative
        assert _tree_bytes(run_dir) == _tree_bytes(reference / relative), relative


def test_run_seeds_are_spawned_children_of_the_root():
    for width, index in [(8, 0), (8, 1), (40, 7)]:
        child = np.random.SeedSequence(123).spawn(width + 1)[width].spawn(index + 1)[index]
        expected = int(child.generate_state(1, np.uint64)[0] % np.uint64(2**63))
        assert run_seed(123, width, index) == expected
    seeds = {run_seed(123, width, index) for width in (8, 10) for index in range(4)}
    assert len(seeds) == 8, "runs share a seed"


def test_default_grains_make_a_pile_as_tall_as_wide():
    # round(0.82 L^2 / (pi R^2)) with R = 1/sqrt(2) + 1e-6: 0.82 * 1600 / 1.570800 = 835.2
    assert default_grains("pseudo", 40) == 835
    assert default_grains("pseudo", 10) == 52
    # R = 0.9: 0.82 * 1600 / (pi * 0.81) = 515.58
    assert default_grains("pseudo", 40, radius=0.9) == 516


def test_a_killed_worker_changes_nothing(tmp_path, serial_reference):
    out = tmp_path / "sweep"
    killed: dict[str, object] = {}
    states = []
    stop = threading.Event()

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None, scheduler_kwargs={"dashboard_address": ":0"},
                      ) as cluster, Client(cluster) as client:

        def kill_a_worker_in_the_middle_of_a_run() -> None:
            # Wait for a run that has checkpointed but not finished, find the worker
            # executing it, and kill that worker process outright.
            while not stop.is_set():
                for run_dir in _run_dirs(out):
                    if not _in_the_middle(run_dir):
                        continue
                    suffix = f"{run_dir.parent.name}-{run_dir.name}"
                    executing = client.call_stack()
                    pids = client.run(os.getpid, on_error="ignore")
                    for address, keys in executing.items():
                        if any(key.endswith(suffix) for key in keys) and address in pids:
                            os.kill(pids[address], signal.SIGKILL)
                            killed.update(run=run_dir, pid=pids[address])
                            return
                time.sleep(0.02)

        killer = threading.Thread(target=kill_a_worker_in_the_middle_of_a_run)
        killer.start()
        try:
            sweep(**SWEEP, out=out, scheduler=cluster.scheduler_address,
                  checkpoint_seconds=CHECKPOINT_SECONDS, progress=states.append)
        finally:
            stop.set()
            killer.join()

    assert killed, "no worker was caught in the middle of a run"
    _assert_same_as_serial(out, serial_reference)
    assert (states[-1].done, states[-1].running, states[-1].left) == (4, 0, 0)
    assert max(state.running for state in states) >= 1
    assert all(state.done + state.running + state.left == 4 for state in states)
    recorded = json.loads((out / "sweep.json").read_text())
    assert recorded["request"]["root_seed"] == SWEEP["seed"]
    assert [run["seed"] for run in recorded["runs"]] == [
        run_seed(SWEEP["seed"], width, index) for width in (8, 10) for index in range(2)]


# Two cluster start-ups and a Python start-up: 15-30 s on 2 shared cores.
@pytest.mark.slow
@pytest.mark.ci_slow
def test_a_killed_sweep_resumes_to_identical_runs(tmp_path, serial_reference):
    out = tmp_path / "sweep"
    script = (
        "from comparison.runs.sweep import sweep\n"
        f"sweep(**{SWEEP!r}, out={str(out)!r}, workers=1, progress=False, "
        f"checkpoint_seconds={CHECKPOINT_SECONDS})\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    # Its own session, so that killing its process group kills the sweep and its
    # cluster (scheduler, nannies, workers) together, as a crash of the machine would.
    process = subprocess.Popen([sys.executable, "-c", script], env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            runs = _run_dirs(out)
            complete = [r for r in runs if (r / "avalanches.parquet").exists()]
            if complete and any(_in_the_middle(r) for r in runs):
                break
            if process.poll() is not None:
                pytest.fail("the sweep ended before it could be killed")
            time.sleep(0.02)
        else:
            pytest.fail("the sweep made no progress in 120 s")
    finally:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait(timeout=60)

    unfinished = [r for r in _run_dirs(out) if not (r / "avalanches.parquet").exists()]
    assert unfinished, "every run finished before the kill"
    assert any((r / "checkpoint.npz").exists() for r in unfinished)
    finished = {r: (r / "avalanches.parquet").stat().st_mtime_ns
                for r in _run_dirs(out) if (r / "avalanches.parquet").exists()}

    sweep(**SWEEP, out=out, workers=1, progress=False, checkpoint_seconds=CHECKPOINT_SECONDS)

    _assert_same_as_serial(out, serial_reference)
    for run_dir, mtime in finished.items():
        assert (run_dir / "avalanches.parquet").stat().st_mtime_ns == mtime, \
            f"finished run {run_dir} was run again"


@pytest.mark.parametrize(("changes", "message"), [
    ({"engine": "sand"}, "unknown engine 'sand'"),
    ({"widths": []}, "widths is empty"),
    ({"widths": [8, 8]}, "widths repeat"),
    ({"seeds": 0}, "seeds must be at least 1"),
    ({"events": -1}, "events must be at least 0"),
    ({"grains": {8: 100}}, "grains gives widths [8]"),
    ({"grains": lambda width: width - 8}, "grains(8) must be at least 1"),
    ({"grains": 2.5}, "grains must be an integer"),
    ({"widths": [5]}, "width"),
    ({"delta": 5.0}, "delta"),
    ({"scheduler": "tcp://127.0.0.1:1", "workers": 2}, "workers applies to the local cluster"),
])
def test_bad_input_writes_nothing(tmp_path, changes, message):
    arguments = {**SWEEP, **changes}
    out = tmp_path / "sweep"
    with pytest.raises(ValueError, match=re.escape(message)):
        sweep(**arguments, out=out, progress=False)
    assert not out.exists()


def test_a_different_sweep_in_the_folder_is_refused(tmp_path):
    out = tmp_path / "sweep"
    out.mkdir()
    other = {"format": 1, "request": {**SWEEP, "events": 999, "root_seed": 11}}
    (out / "sweep.json").write_text(json.dumps(other))
    before = (out / "sweep.json").read_bytes()
    with pytest.raises(ValueError, match="holds a different sweep") as error:
        sweep(**SWEEP, out=out, progress=False)
    assert "events" in str(error.value)
    assert sorted(p.name for p in out.iterdir()) == ["sweep.json"]
    assert (out / "sweep.json").read_bytes() == before


def test_a_folder_that_is_not_a_sweep_is_refused(tmp_path):
    out = tmp_path / "sweep"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match=r"holds no sweep\.json"):
        sweep(**SWEEP, out=out, progress=False)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


def test_command_line_arguments_reach_the_sweep(tmp_path, capsys):
    base = ["sweep", "--engine", "pseudo", "--seeds", "2", "--events", "10",
            "--out", str(tmp_path / "s")]
    assert main([*base, "--widths", "8,x"]) == 2
    assert "--widths must be integers" in capsys.readouterr().err
    assert main([*base[:3], "--seeds", "0", *base[5:], "--widths", "8,10",
                 "--grains", "8:90,10:120"]) == 2
    assert "seeds must be at least 1" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()


# --------------------------------------------------------------------------- grid sweeps

#: A small grid: 2 x 2 combinations x 2 widths x 2 seeds = 16 runs of a fraction of a
#: second.  The values are given out of order: the sweep sorts them.
GRID = {"engine": "pseudo", "widths": [8, 10], "seeds": 2, "events": 120, "grains": 60,
        "seed": 11}
VARY = {"update_order": ["sweep", "random"], "delta": [0.1, 0.05]}
COMBINATIONS = ["delta=0.05,update_order=random", "delta=0.05,update_order=sweep",
                "delta=0.1,update_order=random", "delta=0.1,update_order=sweep"]


@pytest.fixture(scope="module")
def grid_sweep(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("grid") / "sweep"
    sweep(**GRID, vary=VARY, out=out, workers=1, progress=False)
    return out


def _grid_run_dirs(root: Path) -> list[str]:
    return sorted(str(path.relative_to(root)) for path in root.glob("*/L*/seed-*"))


def test_a_grid_runs_every_combination_at_every_width_and_seed(grid_sweep):
    expected = sorted(f"{combination}/L{width:03d}/seed-{index:02d}"
                      for combination in COMBINATIONS for width in (8, 10) for index in (0, 1))
    assert _grid_run_dirs(grid_sweep) == expected
    recorded = json.loads((grid_sweep / "sweep.json").read_text())
    assert recorded["format"] == 2
    assert recorded["request"]["vary"] == {"delta": [0.05, 0.1],
                                           "update_order": ["random", "sweep"]}
    assert sorted(run["path"] for run in recorded["runs"]) == expected
    for run in recorded["runs"]:
        meta = json.loads((grid_sweep / run["path"] / "run.json").read_text())
        assert meta["status"] == "complete"
        # The combination reached the engine: the pile's own parameters record it.
        for name, value in run["combination"].items():
            assert meta["parameters"][name] == value, (run["path"], name)


def test_every_combination_has_the_same_seeds_and_deposits(grid_sweep, tmp_path):
    recorded = json.loads((grid_sweep / "sweep.json").read_text())
    for run in recorded["runs"]:
        assert run["seed"] == run_seed(GRID["seed"], run["width"], run["index"])
        meta = json.loads((grid_sweep / run["path"] / "run.json").read_text())
        assert meta["request"]["seed"] == run["seed"]
    # Neither delta nor the update order enters the deposition: the same seed gives every
    # combination the same deposit ...
    for width, index in [(8, 0), (10, 1)]:
        name = f"L{width:03d}/seed-{index:02d}/snapshots/event-0000000.npz"
        deposits = [read_npz(grid_sweep / combination / name) for combination in COMBINATIONS]
        for deposit in deposits[1:]:
            np.testing.assert_array_equal(deposit["x"], deposits[0]["x"])
            np.testing.assert_array_equal(deposit["y"], deposits[0]["y"])
    # ... and different avalanches, since the rules differ.
    events = {combination: (grid_sweep / combination / "L010/seed-01/avalanches.parquet")
              .read_bytes() for combination in COMBINATIONS}
    assert len(set(events.values())) == len(COMBINATIONS)
    # One run of the grid is byte-identical to the driver run with that seed and those options.
    seed = run_seed(GRID["seed"], 10, 1)
    comparison.run(engine="pseudo", width=10, grains=GRID["grains"], events=GRID["events"],
                   seed=seed, out=tmp_path / "alone", progress=False, delta=0.05,
                   update_order="sweep")
    assert _tree_bytes(grid_sweep / "delta=0.05,update_order=sweep/L010/seed-01") == \
        _tree_bytes(tmp_path / "alone")


def test_a_grid_sweep_continues_where_it_stopped(grid_sweep, tmp_path):
    out = tmp_path / "sweep"
    shutil.copytree(grid_sweep, out)
    lost = out / "delta=0.1,update_order=random/L008/seed-01"
    shutil.rmtree(lost)
    kept = {path: (out / path / "avalanches.parquet").stat().st_mtime_ns
            for path in _grid_run_dirs(out)}
    # The same grid with its options and values in another order is the same sweep.
    again = {"delta": [0.05, 0.1], "update_order": ["random", "sweep"]}
    sweep(**GRID, vary=again, out=out, workers=1, progress=False)
    assert _grid_run_dirs(out) == _grid_run_dirs(grid_sweep)
    relative = lost.relative_to(out)
    assert _tree_bytes(lost) == _tree_bytes(grid_sweep / relative)
    for path, mtime in kept.items():
        assert (out / path / "avalanches.parquet").stat().st_mtime_ns == mtime, path


def _one_line_exit_2(capsys, arguments: list[str]) -> str:
    assert main(arguments) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert captured.out == ""
    return lines[0]


@pytest.mark.parametrize(("arguments", "message"), [
    (["--vary", "colour=red,blue"], "unknown engine option 'colour'"),
    (["--engine", "lattice-a", "--vary", "delta=0.05,0.1"],
     "vary: delta applies to pseudo, not to lattice-a"),
    (["--vary", "update_order=random,spiral"], "update_order=spiral is not one of random, sweep"),
    (["--vary", "delta=0.05,5.0"], "vary: delta=5.0: delta must be positive and at most"),
    (["--vary", "radius=0.9,0.5"], "vary: radius=0.5: radius must exceed"),
    (["--vary", "delta=0.05,abc"], "delta takes numbers, got 'abc'"),
    (["--vary", "delta=0.05,0.050"], "vary: delta repeats 0.05"),
    (["--vary", "update_order=sweep,sweep"], "vary: update_order repeats sweep"),
    (["--delta", "0.1", "--vary", "delta=0.05,0.2"], "delta is also given as a fixed option"),
    (["--vary", "delta=0.05", "--vary", "delta=0.1"], "--vary delta is given twice"),
    (["--vary", "delta"], "--vary must be NAME=V1,V2,..."),
    (["--vary", "delta="], "--vary must be NAME=V1,V2,..."),
])
def test_a_bad_grid_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, arguments,
                                                          message):
    out = tmp_path / "grid"
    base = ["sweep", "--widths", "8", "--seeds", "1", "--events", "5", "--out", str(out)]
    if "--engine" not in arguments:
        base += ["--engine", "pseudo"]
    line = _one_line_exit_2(capsys, [*base, *arguments])
    assert message in line
    assert line.startswith("avalanches sweep: error:")
    assert not out.exists()


def test_a_changed_grid_is_refused_and_the_folder_left_alone(grid_sweep, tmp_path, capsys):
    out = tmp_path / "grid"
    out.mkdir()
    shutil.copy(grid_sweep / "sweep.json", out / "sweep.json")
    before = (out / "sweep.json").read_bytes()
    base = ["sweep", "--engine", "pseudo", "--widths", "8,10", "--seeds", "2", "--events",
            "120", "--grains", "60", "--out", str(out)]
    changed = _one_line_exit_2(capsys, [*base, "--vary", "update_order=random,sweep",
                                        "--vary", "delta=0.05,0.2"])
    assert "holds a different sweep" in changed and "vary" in changed
    # The plain sweep of the same sizes is not the grid either.
    plain = _one_line_exit_2(capsys, base)
    assert "holds a different sweep" in plain and "vary" in plain
    assert sorted(p.name for p in out.iterdir()) == ["sweep.json"]
    assert (out / "sweep.json").read_bytes() == before


# Two cluster start-ups and a Python start-up: 15-30 s on 2 shared cores.
@pytest.mark.slow
@pytest.mark.ci_slow
def test_a_killed_grid_sweep_resumes_to_identical_runs(tmp_path):
    killed_grid = {**SWEEP, "widths": [8], "seeds": 1}
    vary = {"update_order": ["random", "sweep"], "delta": [0.1, 0.05]}
    reference = tmp_path / "serial"
    for delta in (0.05, 0.1):
        for order in ("random", "sweep"):
            comparison.run(engine="pseudo", width=8, grains=SWEEP["grains"],
                           events=SWEEP["events"], seed=run_seed(SWEEP["seed"], 8, 0),
                           out=reference / f"delta={delta},update_order={order}/L008/seed-00",
                           progress=False, delta=delta, update_order=order)
    out = tmp_path / "sweep"
    script = (
        "from comparison.runs.sweep import sweep\n"
        f"sweep(**{killed_grid!r}, vary={vary!r}, out={str(out)!r}, workers=1, "
        f"progress=False, checkpoint_seconds={CHECKPOINT_SECONDS})\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    process = subprocess.Popen([sys.executable, "-c", script], env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            runs = sorted(out.glob("*/L*/seed-*"))
            complete = [r for r in runs if (r / "avalanches.parquet").exists()]
            if complete and any(_in_the_middle(r) for r in runs):
                break
            if process.poll() is not None:
                pytest.fail("the sweep ended before it could be killed")
            time.sleep(0.02)
        else:
            pytest.fail("the sweep made no progress in 120 s")
    finally:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait(timeout=60)

    runs = sorted(out.glob("*/L*/seed-*"))
    unfinished = [r for r in runs if not (r / "avalanches.parquet").exists()]
    assert unfinished, "every run finished before the kill"
    finished = {r: (r / "avalanches.parquet").stat().st_mtime_ns
                for r in runs if (r / "avalanches.parquet").exists()}

    sweep(**killed_grid, vary=vary, out=out, workers=1, progress=False,
          checkpoint_seconds=CHECKPOINT_SECONDS)

    assert _grid_run_dirs(out) == _grid_run_dirs(reference) and len(_grid_run_dirs(out)) == 4
    for relative in _grid_run_dirs(reference):
        assert json.loads((out / relative / "run.json").read_text())["status"] == "complete"
        assert _tree_bytes(out / relative) == _tree_bytes(reference / relative), relative
    for run_dir, mtime in finished.items():
        assert (run_dir / "avalanches.parquet").stat().st_mtime_ns == mtime, \
            f"finished run {run_dir} was run again"


def test_analyze_of_a_grid_sweep_matches_its_run_folders(grid_sweep, capsys):
    from comparison.report.analyze import analyze_run
    from comparison.report.ensemble import analyze_grid

    rows = analyze_grid(grid_sweep, bootstrap=0).rows()
    assert [(row["folder"], row["width"]) for row in rows] == [
        (combination, width) for combination in COMBINATIONS for width in (8, 10)]
    for row in rows:
        direct = [analyze_run(grid_sweep / row["folder"] / f"L{row['width']:03d}"
                              / f"seed-{index:02d}", bootstrap=0) for index in (0, 1)]
        steady = [run["packing"]["steady"]["mean"] for run in direct]
        assert row["packing_steady"]["values"] == pytest.approx(steady, rel=1e-12)
        assert row["runs"] == 2 and row["missing"] == 0
    assert main(["analyze", str(grid_sweep), "--bootstrap", "0"]) == 0
    table = capsys.readouterr().out.splitlines()
    assert len(table) == 2 + len(rows)
