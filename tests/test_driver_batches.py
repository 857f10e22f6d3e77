"""The run driver's batches of lattice events: the bytes of one event at a time.

The driver runs an engine that gives every column of the event table from its compiled
batch (the lattice) many events per call.  Which events form a batch must change no
byte of the run, including a run killed inside a batch and resumed.
"""

from __future__ import annotations

import math
import os
import signal
from pathlib import Path

import numpy as np
import pytest

import comparison
from comparison.measure.packing import lattice_band_fraction, lattice_band_fractions
from comparison.measure.surface import reaches_surface
from comparison.runs import driver
from engine_api import InputError
from pseudo.lattice import LatticePile


def _tree_bytes(run_dir: Path) -> dict[str, bytes]:
    files = {name: (run_dir / name).read_bytes()
             for name in ("avalanches.parquet", "final-state.npz")}
    for path in sorted((run_dir / "snapshots").iterdir()):
        files[f"snapshots/{path.name}"] = path.read_bytes()
    return files


def _run(out: Path, engine: str = "lattice-a", **options) -> Path:
    return comparison.run(engine=engine, width=12, grains=200, events=300, seed=7,
                          snapshot_every=70, out=out, progress=False, **options)


def _one_at_a_time(monkeypatch, out: Path, engine: str = "lattice-a", **options) -> Path:
    with monkeypatch.context() as patched:
        patched.setattr(driver, "_advances_in_batches", lambda *_: False)
        return _run(out, engine, **options)


class _Lengths:
    """A stand-in for ``driver.next_batch``: batches of the given lengths in turn; the
    ``act`` of call ``at`` runs before it returns."""

    def __init__(self, lengths: list[int], at: int = 0, act=None) -> None:
        self.lengths = lengths
        self.calls = 0
        self.at = at
        self.act = act

    def __call__(self, _done: int, _seconds: float) -> int:
        self.calls += 1
        if self.calls == self.at:
            self.act()
        return self.lengths[(self.calls - 1) % len(self.lengths)]


@pytest.mark.parametrize(("engine", "options"), [
    ("lattice-a", {}),
    ("lattice-b", {"removal": "column", "update_order": "sweep-down"}),
])
def test_batches_of_events_write_the_bytes_of_one_event_at_a_time(tmp_path, monkeypatch,
                                                                  engine, options):
    one_by_one = _one_at_a_time(monkeypatch, tmp_path / "one", engine, **options)
    # Uneven lengths, cut by the snapshots every 70 events.
    lengths = _Lengths([5, 33, 2, 64, 1])
    monkeypatch.setattr(driver, "next_batch", lengths)
    batched = _run(tmp_path / "batched", engine, **options)
    assert lengths.calls >= 8  # the batches ran: 300 events in pieces of at most 64
    assert _tree_bytes(batched) == _tree_bytes(one_by_one)


def test_a_run_killed_inside_a_batch_resumes_to_the_bytes_of_one_never_killed(tmp_path,
                                                                             monkeypatch):
    reference = _one_at_a_time(monkeypatch, tmp_path / "reference")

    def crash() -> None:
        raise RuntimeError("killed inside a batch")

    # Batches of 1 (the first), 17, 17, then a crash once the fourth batch's rows are in
    # the table but before they are counted: the last checkpoint holds 35 events.
    monkeypatch.setattr(driver, "next_batch", _Lengths([17], at=4, act=crash))
    out = tmp_path / "killed"
    with pytest.raises(RuntimeError, match="killed inside a batch"):
        _run(out, checkpoint_seconds=0.0)
    assert int(np.load(out / "checkpoint.npz")["driver_events_done"]) == 35
    assert not (out / "avalanches.parquet").exists()
    monkeypatch.setattr(driver, "next_batch", _Lengths([40]))
    _run(out, resume=True)
    assert _tree_bytes(out) == _tree_bytes(reference)


def test_ctrl_c_inside_a_batch_checkpoints_after_it_and_resumes(tmp_path, monkeypatch):
    reference = _one_at_a_time(monkeypatch, tmp_path / "reference")
    interrupt = _Lengths([17], at=3, act=lambda: os.kill(os.getpid(), signal.SIGINT))
    monkeypatch.setattr(driver, "next_batch", interrupt)
    out = tmp_path / "interrupted"
    with pytest.raises(KeyboardInterrupt):
        _run(out, checkpoint_seconds=1e9)
    # Held until the third batch (1 + 17 + 17 events) was whole, then checkpointed.
    assert int(np.load(out / "checkpoint.npz")["driver_events_done"]) == 35
    monkeypatch.setattr(driver, "next_batch", _Lengths([64]))
    _run(out, resume=True)
    assert _tree_bytes(out) == _tree_bytes(reference)


def test_a_run_with_on_event_goes_one_event_at_a_time(tmp_path, monkeypatch):
    seen = []
    monkeypatch.setattr(driver, "next_batch", _Lengths([50]))
    comparison.run(engine="lattice-a", width=12, grains=200, events=30, seed=7, progress=False,
                   out=tmp_path / "run", on_event=seen.append)
    assert seen == list(range(1, 31))


def test_next_batch_aims_at_its_seconds_within_its_bounds():
    assert driver.next_batch(1000, 2 * driver.BATCH_SECONDS) == 500
    assert driver.next_batch(1000, driver.BATCH_SECONDS / 4) == 4000
    assert driver.next_batch(1000, driver.BATCH_SECONDS / 100) == 8000  # at most 8x
    assert driver.next_batch(10**6, 1e-9) == driver.MAX_BATCH
    assert driver.next_batch(3, 1e3) == 1


def test_band_fractions_are_the_scalar_fractions_bit_for_bit():
    lowest = np.array([0, 1, 2, 3, 4, 17, 105, 333])
    grains = np.array([0, 0, 0, 5, 11, 1500, 10_000, 31_111])
    fractions = lattice_band_fractions(lowest, grains, 105)
    for h_min, count, value in zip(lowest, grains, fractions, strict=True):
        try:
            expected = lattice_band_fraction(int(h_min), int(count), 105)
        except InputError:
            assert math.isnan(value)
        else:
            assert value == expected  # the same bits, not approximately
    assert np.isnan(fractions[:3]).all() and not np.isnan(fractions[3:]).any()


@pytest.mark.parametrize("model", ["A", "B"])
def test_a_batch_reports_the_surface_and_band_of_every_event(model):
    looped = LatticePile.deposit(grains=72, width=12, rng=5, model=model)
    batched = LatticePile.from_checkpoint(looped.checkpoint())
    reached, lowest, band = [], [], []
    for _ in range(400):
        exposed = looped.surface_mask()
        reached.append(int(reaches_surface(exposed, looped.avalanche().moved)))
        h_min, grains = looped.band_counts()
        lowest.append(h_min)
        band.append(grains)
    table = batched.avalanches(400, surface_and_band=True)
    assert 10 < sum(reached) < 390  # both answers occur
    assert table["reached_surface"].tolist() == reached
    assert table["band_lowest"].tolist() == lowest
    assert table["band_grains"].tolist() == band
    assert sorted(table) == sorted(["removed", "removed_x", "removed_y", "size", "grains",
                                    "lifetime", "replaced_x", "replaced_y",
                                    "reached_surface", "band_lowest", "band_grains"])
