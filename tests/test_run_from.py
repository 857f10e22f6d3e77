"""``avalanches run --from SNAPSHOT``: a chain started from any engine's snapshot."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
from conftest import error_line

import comparison
from comparison.cli import main
from comparison.runs.io import read_json, read_snapshot, write_snapshot
from pseudo.discs import DiscPile
from reference.pile import RigidPile


def _tree_bytes(run_dir: Path) -> dict[str, bytes]:
    files = {"avalanches.parquet": (run_dir / "avalanches.parquet").read_bytes()}
    for path in sorted((run_dir / "snapshots").iterdir()):
        files[f"snapshots/{path.name}"] = path.read_bytes()
    return files


@pytest.fixture(scope="module")
def walls_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("start") / "pymunk-walls.npz"
    write_snapshot(path, RigidPile.deposit(grains=60, width=10, rng=3).snapshot())
    return path


@pytest.fixture(scope="module")
def periodic_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("start") / "pseudo-periodic.npz"
    write_snapshot(path, DiscPile.deposit(grains=200, width=15, rng=3).snapshot())
    return path


def test_a_run_starts_from_the_settled_snapshot_and_records_it(tmp_path, walls_file):
    out = comparison.run(engine="pseudo", start=walls_file, events=20, seed=4,
                         out=tmp_path / "run", progress=False)
    meta = read_json(out / "run.json")
    start = meta["start"]
    assert start["sha256"] == hashlib.sha256(walls_file.read_bytes()).hexdigest()
    assert meta["request"]["start_sha256"] == start["sha256"]
    assert start["source"] == "reference"
    assert meta["request"]["width"] == 10 and meta["request"]["grains"] == 60
    assert meta["parameters"]["boundary"] == "walls"
    assert "--from" in meta["command"]
    # The recorded settling is the engine's own: event 0 is the settled pile, and
    # its distance from the file is what run.json says (in diameters).
    given = read_snapshot(walls_file)
    settled = read_snapshot(out / "snapshots" / "event-0000000.npz")
    moved = np.hypot(settled.x - given.x, settled.y - given.y) / (2 * given.radius)
    assert start["settling_largest_diameters"] == pytest.approx(moved.max(), rel=1e-12)
    assert start["settling_median_diameters"] == pytest.approx(np.median(moved), rel=1e-12)
    # A pymunk packing has gaps and overlaps: the pseudo-dynamics moves its discs a little.
    assert start["settling_largest_diameters"] > 0.0


@pytest.mark.parametrize("engine", ["pseudo", "pymunk",
                                    pytest.param("lammps", marks=pytest.mark.slow)])
def test_a_run_from_a_snapshot_resumes_to_identical_bytes(tmp_path, walls_file, engine):
    reference = comparison.run(engine=engine, start=walls_file, events=12, seed=5,
                               snapshot_every=4, out=tmp_path / "reference", progress=False)
    out = tmp_path / "interrupted"

    def stop(done: int) -> None:
        if done == 7:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        comparison.run(engine=engine, start=walls_file, events=12, seed=5, snapshot_every=4,
                       out=out, progress=False, checkpoint_seconds=0.0, on_event=stop)
    assert (out / "checkpoint.npz").is_file()
    assert not (out / "avalanches.parquet").exists()
    comparison.run(engine=engine, start=walls_file, events=12, seed=5, snapshot_every=4,
                   out=out, progress=False, resume=True)
    assert _tree_bytes(out) == _tree_bytes(reference)
    # Killed before its first checkpoint, it starts again from the file, settled afresh.
    again = tmp_path / "early"
    with pytest.raises(KeyboardInterrupt):
        comparison.run(engine=engine, start=walls_file, events=12, seed=5, snapshot_every=4,
                       out=again, progress=False, checkpoint_seconds=1e9, on_event=stop)
    assert not (again / "checkpoint.npz").exists()
    comparison.run(engine=engine, start=walls_file, events=12, seed=5, snapshot_every=4,
                   out=again, progress=False, resume=True)
    assert _tree_bytes(again) == _tree_bytes(reference)


def test_resume_with_another_file_or_none_is_refused(tmp_path, capsys, walls_file):
    out = tmp_path / "run"
    assert main(["run", "--engine", "pseudo", "--from", str(walls_file), "--events", "3",
                 "--seed", "1", "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    before = {p.name: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    other = tmp_path / "other.npz"
    write_snapshot(other, RigidPile.deposit(grains=60, width=10, rng=4).snapshot())
    for start in (["--from", str(other)], ["--width", "10", "--grains", "60"]):
        status = main(["run", "--engine", "pseudo", *start, "--events", "3", "--seed", "1",
                       "--out", str(out), "--quiet", "--resume"])
        assert status == 2
        assert "start_sha256" in error_line(capsys.readouterr().err)
    assert {p.name: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


@pytest.mark.parametrize(("extra", "message"), [
    (["--width", "11"], "asked for 11 wide"),
    (["--boundary", "periodic"], "with periodic sides"),
    (["--grains", "61"], "holds 60 grains"),
    (["--engine", "lattice-a"], "cannot start from a snapshot"),
])
def test_a_snapshot_other_than_asked_is_refused_and_nothing_written(tmp_path, capsys,
                                                                    walls_file, extra, message):
    argv = ["run", "--engine", "pseudo", "--from", str(walls_file), "--events", "3",
            "--out", str(tmp_path / "run"), "--quiet", *extra]
    assert main(argv) == 2
    assert message in error_line(capsys.readouterr().err)
    assert list(tmp_path.iterdir()) == []


def test_a_periodic_snapshot_cannot_start_pymunk_and_a_missing_file_is_refused(
        tmp_path, capsys, periodic_file):
    assert main(["run", "--engine", "pymunk", "--from", str(periodic_file), "--events", "3",
                 "--out", str(tmp_path / "run"), "--quiet"]) == 2
    assert "walls only" in error_line(capsys.readouterr().err)
    assert main(["run", "--engine", "pseudo", "--from", str(tmp_path / "none.npz"),
                 "--events", "3", "--out", str(tmp_path / "run"), "--quiet"]) == 2
    assert "not a file" in error_line(capsys.readouterr().err)
    assert main(["run", "--engine", "pseudo", "--events", "3", "--out",
                 str(tmp_path / "run"), "--quiet"]) == 2
    assert "--width and --grains" in error_line(capsys.readouterr().err)
    assert list(tmp_path.iterdir()) == []
