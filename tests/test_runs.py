"""Run directories: same seed same bytes, resume after a kill, bad input refused."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import error_line

import comparison
from comparison.cli import main
from comparison.runs.io import read_events, read_json, read_npz

RUN = ["--engine", "pseudo", "--width", "15", "--grains", "300", "--seed", "21",
       "--snapshot-every", "40"]


def _tree_bytes(run_dir: Path) -> dict[str, bytes]:
    """Every file of a run that must be reproducible, by relative path."""
    files = {"avalanches.parquet": (run_dir / "avalanches.parquet").read_bytes()}
    for path in sorted((run_dir / "snapshots").iterdir()):
        files[f"snapshots/{path.name}"] = path.read_bytes()
    return files


def _cli(*args: str, cwd: Path, stderr: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    with open(stderr, "w") as handle:
        return subprocess.Popen([sys.executable, "-m", "comparison.cli", *args], cwd=cwd,
                                env=env, stdout=subprocess.DEVNULL, stderr=handle)


def test_same_seed_same_bytes_and_the_table_follows_the_contract(tmp_path):
    a = comparison.run(engine="pseudo", width=15, grains=300, events=60, seed=4,
                       snapshot_every=25, out=tmp_path / "a", progress=False)
    b = comparison.run(engine="pseudo", width=15, grains=300, events=60, seed=4,
                       snapshot_every=25, out=tmp_path / "b", progress=False)
    c = comparison.run(engine="pseudo", width=15, grains=300, events=60, seed=5,
                       out=tmp_path / "c", progress=False)
    assert _tree_bytes(a) == _tree_bytes(b)
    assert (a / "avalanches.parquet").read_bytes() != (c / "avalanches.parquet").read_bytes()
    table = read_events(a / "avalanches.parquet")
    assert list(table.columns) == ["event", "removed", "size", "grains", "lifetime",
                                   "packing_fraction", "reached_surface"]
    assert table["event"].tolist() == list(range(60))
    assert [str(t) for t in table.dtypes] == ["int64"] * 5 + ["float64", "int64"]
    assert set(table["reached_surface"]) <= {0, 1}
    assert sorted(p.name for p in (a / "snapshots").iterdir()) == [
        "event-0000000.npz", "event-0000025.npz", "event-0000050.npz", "event-0000060.npz"]
    meta = read_json(a / "run.json")
    assert meta["request"]["seed"] == 4 and meta["status"] == "complete"
    assert meta["parameters"]["delta"] == pytest.approx(0.1)


@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGINT])
def test_killed_run_resumes_to_identical_bytes(tmp_path, how):
    events = "400"
    reference = tmp_path / "reference"
    comparison.run(engine="pseudo", width=15, grains=300, events=400, seed=21,
                   snapshot_every=40, out=reference, progress=False)
    out = tmp_path / "killed"
    log = tmp_path / "stderr.txt"
    process = _cli("run", *RUN, "--events", events, "--out", str(out), "--quiet",
                   "--checkpoint-seconds", "0.2", cwd=tmp_path, stderr=log)
    deadline = time.monotonic() + 120
    # Kill it once it has checkpointed at least once and is past the first snapshots.
    while time.monotonic() < deadline:
        if (out / "checkpoint.npz").exists() and (out / "snapshots" /
                                                  "event-0000080.npz").exists():
            break
        if process.poll() is not None:
            pytest.fail(f"run ended before it could be killed: {log.read_text()}")
        time.sleep(0.05)
    process.send_signal(how)
    process.wait(timeout=60)
    assert not (out / "avalanches.parquet").exists(), "an unfinished run wrote its table"
    assert read_json(out / "run.json")["status"] == "running"
    if how == signal.SIGINT:
        assert process.returncode == 130
        assert "--resume" in log.read_text()
    resumed = _cli("run", *RUN, "--events", events, "--out", str(out), "--quiet", "--resume",
                   cwd=tmp_path, stderr=log)
    assert resumed.wait(timeout=300) == 0, log.read_text()
    assert _tree_bytes(out) == _tree_bytes(reference)
    assert not (out / "checkpoint.npz").exists()


class _Killed(BaseException):
    """The process dying: nothing of the driver runs after it."""


# With a checkpoint after every event: the kill in the first write of the second
# snapshot (after the checkpoint of event 39), or in the 30th write of the checkpoint.
@pytest.mark.parametrize(("name", "folder", "kill_at", "checkpointed"), [
    ("event-0000040.npz", "snapshots", 1, 39),
    ("checkpoint.npz", ".", 30, 29),
])
def test_a_run_killed_between_a_write_and_its_rename_resumes_to_identical_bytes(
        tmp_path, monkeypatch, name, folder, kill_at, checkpointed):
    # The kill of test_killed_run_resumes_to_identical_bytes, landed where it can leave
    # a file behind: a file written in full (the temporary file), not yet renamed.
    arguments = {"engine": "pseudo", "width": 15, "grains": 300, "events": 60, "seed": 21,
                 "snapshot_every": 40, "progress": False}
    reference = comparison.run(**arguments, out=tmp_path / "reference")
    out = tmp_path / "killed"
    real_replace = os.replace
    renames = []

    def replace_then_die(source, destination):
        if Path(destination).name == name:
            renames.append(destination)
            if len(renames) == kill_at:
                raise _Killed
        real_replace(source, destination)

    # The run that resumes is another process: another pid, another temporary name.
    monkeypatch.setattr(os, "getpid", lambda: 4_000_000_001)
    monkeypatch.setattr(os, "replace", replace_then_die)
    with pytest.raises(_Killed):
        comparison.run(**arguments, out=out, checkpoint_seconds=0.0)
    monkeypatch.undo()
    hidden = [str(p.relative_to(out)) for p in out.rglob(".*")]
    assert hidden == [str(Path(folder) / f".{name}.tmp-4000000001")]
    assert read_npz(out / "checkpoint.npz")["driver_events_done"] == checkpointed
    comparison.run(**arguments, out=out, resume=True)
    assert _tree_bytes(out) == _tree_bytes(reference)
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in reference.iterdir())


def _listing(folder: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in folder.rglob("*")}


@pytest.mark.parametrize(("extra", "message"), [
    (["--events", "-1"], "events"),
    (["--events", "10", "--delta", "0"], "delta"),
    (["--events", "10", "--delta", "-0.1"], "delta"),
    (["--events", "10", "--delta", "0.9"], "delta"),
    (["--events", "10", "--radius", "0.7"], "radius"),
    (["--events", "10", "--update-order", "sideways"], "update-order"),
    (["--events", "10", "--friction", "0.5"], "friction"),
])
def test_bad_run_input_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, extra, message):
    out = tmp_path / "run"
    status = main(["run", *RUN, *extra, "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert status == 2
    assert message in error_line(err)
    assert not out.exists()


def test_existing_directory_and_mismatched_resume_are_refused_untouched(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", *RUN, "--events", "5", "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    before = _listing(out)
    assert main(["run", *RUN, "--events", "5", "--out", str(out), "--quiet"]) == 2
    assert "already exists" in capsys.readouterr().err
    assert main(["run", *RUN, "--events", "5", "--delta", "0.2", "--out", str(out), "--quiet",
                 "--resume"]) == 2
    err = capsys.readouterr().err
    assert "differ" in err and "options" in err and err.count("\n") == 1
    assert main(["run", *RUN, "--events", "5", "--out", str(tmp_path / "none"), "--resume",
                 "--quiet"]) == 2
    assert _listing(out) == before


@pytest.mark.parametrize("argv", [
    ["deposit", "--engine", "sandpile", "--width", "10", "--grains", "5", "--out", "x.npz"],
    ["deposit", "--engine", "pseudo", "--width", "10", "--grains", "0", "--out", "x.npz"],
    ["deposit", "--engine", "pseudo", "--width", "10", "--grains", "-3", "--out", "x.npz"],
    ["deposit", "--engine", "pseudo", "--width", "10", "--grains", "2.5", "--out", "x.npz"],
    ["deposit", "--engine", "pseudo", "--width", "6", "--grains", "5", "--out", "x.npz"],
    ["deposit", "--engine", "pseudo", "--width", "10", "--grains", "5", "--radius", "0.70",
     "--out", "x.npz"],
    ["deposit", "--engine", "pseudo", "--width", "10", "--grains", "5", "--boundary", "open",
     "--out", "x.npz"],
    ["deposit", "--engine", "pseudo", "--width", "10", "--grains", "500", "--max-height", "10",
     "--out", "x.npz"],
    ["deposit", "--engine", "pseudo", "--width", "10", "--grains", "5",
     "--out", "missing/x.npz"],
    ["run", "--engine", "pseudo", "--width", "10", "--grains", "5", "--events", "3",
     "--out", "r", "--colour", "blue"],
])
def test_bad_deposit_input_is_one_line_exit_2_and_writes_nothing(tmp_cwd, capsys, argv):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "error" in error_line(err)
    assert list(tmp_cwd.iterdir()) == []


@pytest.mark.usefixtures("tmp_cwd")
def test_deposit_writes_a_snapshot_with_its_seed(capsys):
    from comparison.measure.packing import packing_fraction
    from comparison.runs.io import read_npz, read_snapshot

    assert main(["deposit", "--engine", "pseudo", "--width", "20", "--grains", "400",
                 "--seed", "3", "--out", "d.npz"]) == 0
    printed = re.search(r"packing fraction (\d\.\d{4})", capsys.readouterr().out)
    snapshot = read_snapshot("d.npz")
    # The printed value is the saved snapshot's, and a deposit's: seeds 0-19 at this
    # L and N give 0.824 +- 0.014 (one deviation); 0.042 is three deviations.
    assert printed is not None and printed.group(1) == f"{packing_fraction(snapshot):.4f}"
    assert abs(float(printed.group(1)) - 0.824) < 0.042
    assert snapshot.n == 400 and snapshot.source == "pseudo" and not snapshot.lattice
    assert str(read_npz("d.npz")["seed"]) == "3"
    assert main(["deposit", "--engine", "pseudo", "--width", "20", "--grains", "400",
                 "--seed", "3", "--out", "d.npz"]) == 2  # never overwrite
    assert np.all(snapshot.y >= snapshot.radius)


@pytest.mark.parametrize("engine", ["pseudo", "lattice-a", "reference"])
def test_geometry_is_the_snapshot_without_supports_and_a_copy(engine):
    from comparison.measure.packing import packing_fraction
    from comparison.runs import engines

    width, grains = (10, 60) if engine == "reference" else (16, 200)
    pile = engines.deposit(engine, grains=grains, width=width, rng=np.random.default_rng(4))
    geometry, snapshot = pile.geometry(), pile.snapshot()
    for name in ("x", "y", "radius", "width", "boundary", "lattice"):
        assert np.array_equal(getattr(geometry, name), getattr(snapshot, name)), name
    assert packing_fraction(geometry) == packing_fraction(snapshot)
    pile.avalanche()
    assert np.array_equal(geometry.x, snapshot.x)  # the engine moved on, the copy did not


def test_a_bug_is_not_bad_input_and_keeps_its_traceback(monkeypatch, tmp_path):
    import comparison.cli

    def broken(_args):
        raise ValueError("an internal inconsistency")  # not an InputError: a bug

    monkeypatch.setitem(comparison.cli._COMMANDS, "export", broken)
    with pytest.raises(ValueError, match="internal inconsistency"):
        main(["export", str(tmp_path / "s.npz")])


def test_debug_shows_the_traceback_of_an_input_error(tmp_cwd, capsys):
    argv = ["run", "--engine", "pseudo", "--width", "10", "--grains", "0", "--events", "3",
            "--out", "never", "--quiet"]
    assert main(argv) == 2
    assert "Traceback" not in capsys.readouterr().err
    assert main(["--debug", *argv]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and "InputError" in err
    assert err.rstrip().splitlines()[-1] == "avalanches run: error: grains must be at least 1, got 0"
    assert list(tmp_cwd.iterdir()) == []
