"""A run is resumed only by the disc kernel version that made it."""

from __future__ import annotations

import json

import pytest

from comparison.cli import main
from comparison.runs.driver import run
from comparison.runs.io import read_json, write_json
from pseudo.discs import DiscPile

ARGS = ["run", "--engine", "pseudo", "--width", "12", "--grains", "120", "--events", "30",
        "--seed", "4"]


def _interrupted_run(tmp_path, kernel_version):
    """A run stopped after 10 of its 30 events, recorded as made by ``kernel_version``
    (``None``: a run.json from before kernel versions were recorded)."""
    out = tmp_path / "run"

    def stop(done):
        if done == 10:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run(engine="pseudo", width=12, grains=120, events=30, seed=4, out=out, progress=False,
            checkpoint_seconds=0.0, on_event=stop)
    meta = read_json(out / "run.json")
    assert meta["kernel_version"] == DiscPile.KERNEL_VERSION
    if kernel_version is None:
        del meta["kernel_version"]
    else:
        meta["kernel_version"] = kernel_version
    write_json(out / "run.json", meta)
    return out


@pytest.mark.parametrize("recorded", [1, None])
def test_resume_of_a_run_made_by_another_kernel_is_refused(tmp_path, capsys, recorded):
    out = _interrupted_run(tmp_path, recorded)
    before = {path.name: path.read_bytes() for path in out.rglob("*") if path.is_file()}
    status = main([*ARGS, "--out", str(out), "--resume", "--quiet"])
    assert status == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "kernel version 1" in lines[0]
    assert {path.name: path.read_bytes() for path in out.rglob("*") if path.is_file()} == before


def test_resume_by_the_same_kernel_completes(tmp_path):
    out = _interrupted_run(tmp_path, DiscPile.KERNEL_VERSION)
    assert main([*ARGS, "--out", str(out), "--resume", "--quiet"]) == 0
    assert json.loads((out / "run.json").read_text())["status"] == "complete"
