"""A run's events can be raised after the fact: ``--resume`` with a larger ``--events``.

The extended run must be the run asked for the larger number from the start, byte for
byte (its table and every one of its snapshots), whether it was complete or still
going, and whether the extension itself was interrupted.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import error_line

import comparison
from comparison.cli import main
from comparison.runs.driver import FINAL_STATE
from comparison.runs.io import read_json

ENGINES = {
    "pseudo": {"width": 15, "grains": 300},
    "lattice-a": {"width": 16, "grains": 200},
}


def _run(engine: str, out: Path, events: int, **keywords):
    return comparison.run(engine=engine, events=events, seed=8, snapshot_every=20, out=out,
                          progress=False, **ENGINES[engine], **keywords)


def _same_run(extended: Path, direct: Path) -> None:
    assert (extended / "avalanches.parquet").read_bytes() == \
        (direct / "avalanches.parquet").read_bytes()
    for snapshot in (direct / "snapshots").iterdir():
        assert (extended / "snapshots" / snapshot.name).read_bytes() == snapshot.read_bytes()
    assert (extended / FINAL_STATE).is_file()
    assert not (extended / "checkpoint.npz").exists()


class _StopAt:
    """Interrupt a run (as a crash would) once it has done ``events`` events."""

    def __init__(self, events: int) -> None:
        self.events = events

    def __call__(self, done: int) -> None:
        if done == self.events:
            raise RuntimeError("stopped by the test")


@pytest.mark.parametrize("engine", ENGINES)
def test_a_complete_run_extended_is_the_longer_run(tmp_path, engine):
    direct = _run(engine, tmp_path / "direct", 70)
    extended = _run(engine, tmp_path / "extended", 30)
    assert (extended / FINAL_STATE).is_file()
    _run(engine, extended, 70, resume=True)
    _same_run(extended, direct)
    # The old last snapshot stays beside the longer run's.
    names = {path.name for path in (extended / "snapshots").iterdir()}
    assert names == {path.name for path in (direct / "snapshots").iterdir()} | \
        {"event-0000030.npz"}
    meta = read_json(extended / "run.json")
    assert meta["status"] == "complete" and meta["request"]["events"] == 70
    assert "--events 70" in meta["command"]
    assert [(step["from_events"], step["to_events"]) for step in meta["extended"]] == [(30, 70)]


def test_a_run_stopped_and_resumed_with_more_events_is_the_longer_run(tmp_path):
    direct = _run("pseudo", tmp_path / "direct", 50)
    out = tmp_path / "grown"
    with pytest.raises(RuntimeError, match="stopped by the test"):
        _run("pseudo", out, 30, checkpoint_seconds=0.0, on_event=_StopAt(17))
    assert read_json(out / "run.json")["status"] == "running"
    _run("pseudo", out, 50, resume=True)
    _same_run(out, direct)
    # Stopped before its old end, the grown run never wrote the old end's snapshot.
    assert {path.name for path in (out / "snapshots").iterdir()} == \
        {path.name for path in (direct / "snapshots").iterdir()}


def test_an_extension_stopped_midway_resumes_to_the_longer_run(tmp_path):
    direct = _run("pseudo", tmp_path / "direct", 70)
    out = _run("pseudo", tmp_path / "twice", 30)
    with pytest.raises(RuntimeError, match="stopped by the test"):
        _run("pseudo", out, 70, resume=True, checkpoint_seconds=0.0, on_event=_StopAt(52))
    # Mid-extension the folder is a run in progress: no table of fewer events, no final state.
    assert read_json(out / "run.json")["status"] == "running"
    assert not (out / "avalanches.parquet").exists()
    assert not (out / FINAL_STATE).exists()
    _run("pseudo", out, 70, resume=True)
    _same_run(out, direct)


def _listing(folder: Path) -> dict[str, tuple[int, int]]:
    return {str(path.relative_to(folder)): (path.stat().st_size, path.stat().st_mtime_ns)
            for path in folder.rglob("*")}


RUN = ["run", "--engine", "pseudo", "--width", "15", "--grains", "300", "--seed", "8",
       "--quiet"]


def test_fewer_events_or_a_run_without_its_final_state_is_refused_untouched(tmp_path, capsys):
    out = tmp_path / "run"
    assert main([*RUN, "--events", "12", "--out", str(out)]) == 0
    capsys.readouterr()
    before = _listing(out)
    assert main([*RUN, "--events", "8", "--out", str(out), "--resume"]) == 2
    assert "grow but not shrink" in error_line(capsys.readouterr().err)
    assert main([*RUN, "--events", "20", "--delta", "0.2", "--out", str(out), "--resume"]) == 2
    assert "differ" in error_line(capsys.readouterr().err)
    assert _listing(out) == before
    # A run completed before final states were kept cannot be carried on.
    (out / FINAL_STATE).unlink()
    before = _listing(out)
    assert main([*RUN, "--events", "20", "--out", str(out), "--resume"]) == 2
    assert f"holds no {FINAL_STATE}" in error_line(capsys.readouterr().err)
    assert _listing(out) == before
