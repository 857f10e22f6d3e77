"""Change detector: the bytes of one 2000-event disc run, pinned per kernel version.

The expected hashes were taken from the kernels' own output (they are not an
independent truth): a run with L = 30, N = 600, seed 1 and the default options.
What is pinned is what the kernel decides: the bytes of the event table's columns
that the engine fills (little-endian int64, float64 for the packing fraction, in
the order of ``conftest.KERNEL_COLUMNS``), and the final snapshot file.  The table file
itself may gain columns measured by the driver (``reached_surface``) without the
kernel changing; its columns were hashed from the same run as the file hashes
that were pinned before (the file of version 2 was
7711f9958e4809035cf9eb64bdea2a44d72b60eaf0f9ba43a7587956eab04cc7).
Version 1 is the kernel that rolls by angles (kept as ``pseudo._disc_kernels_v1``
while the benchmark compares the two), version 2 the one that rolls by a
precomputed rotation.  Any change of a kernel's arithmetic or rules changes its
hashes; such a change must come with a new ``pseudo.discs.KERNEL_VERSION`` (runs
made by another version cannot be resumed) and a statistical comparison.
"""

from __future__ import annotations

import hashlib

import pytest
from conftest import kernel_columns_digest

from comparison.runs.driver import run
from comparison.runs.io import read_events
from pseudo import _disc_kernels_v1
from pseudo.discs import DiscPile

#: sha256 of the kernel columns and of the final snapshot, per kernel version.
EXPECTED = {
    1: {"columns": "ec3c96e0c4b5d862bee1af76cc9ec6a577cd974d9c44392ee5672c4c17c6ebff",
        "snapshots/event-0002000.npz":
        "eff4d2a228a48dbe7277a59dd2f075d1eb062cb703026eb8253ec70da01faf43"},
    2: {"columns": "f2386af6a0a5c3e060bb58547c51a7a85cd4afabc09ac6a2fda2a4dcf58f6942",
        "snapshots/event-0002000.npz":
        "1a036ae8ce911ac61c71e2d56a670c73c5be9190cd1a67366c2bf0943ffb01a3"},
}


@pytest.mark.parametrize("version", sorted(EXPECTED))
def test_a_2000_event_run_keeps_its_bytes(tmp_path, monkeypatch, version):
    if version != DiscPile.KERNEL_VERSION:
        assert version == 1
        monkeypatch.setattr(DiscPile, "_relax", staticmethod(_disc_kernels_v1.relax))
    out = run(engine="pseudo", width=30, grains=600, events=2000, seed=1,
              out=tmp_path / "run", progress=False)
    expected = dict(EXPECTED[version])
    assert kernel_columns_digest(read_events(out / "avalanches.parquet")) == expected.pop("columns")
    for name, digest in expected.items():
        assert hashlib.sha256((out / name).read_bytes()).hexdigest() == digest, name
