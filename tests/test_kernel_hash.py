"""Change detector: the bytes of one 2000-event disc run, pinned per kernel version.

The expected hashes were taken from the kernels' own output (they are not an
independent truth): a run with L = 30, N = 600, seed 1 and the default options.
Version 1 is the kernel that rolls by angles (kept as ``pseudo._disc_kernels_v1``
while the benchmark compares the two), version 2 the one that rolls by a
precomputed rotation.  Any change of a kernel's arithmetic or rules changes its
hashes; such a change must come with a new ``pseudo.discs.KERNEL_VERSION`` (runs
made by another version cannot be resumed) and a statistical comparison.
"""

from __future__ import annotations

import hashlib

import pytest

from comparison.runs.driver import run
from pseudo import _disc_kernels_v1
from pseudo.discs import DiscPile

#: sha256 of avalanches.parquet and of the final snapshot, per kernel version.
EXPECTED = {
    1: {"avalanches.parquet":
        "a1ba379debbe15da15c201797a55a5801c5150d329a884416ab10e908f9d3eda",
        "snapshots/event-0002000.npz":
        "eff4d2a228a48dbe7277a59dd2f075d1eb062cb703026eb8253ec70da01faf43"},
    2: {"avalanches.parquet":
        "7711f9958e4809035cf9eb64bdea2a44d72b60eaf0f9ba43a7587956eab04cc7",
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
    for name, digest in EXPECTED[version].items():
        assert hashlib.sha256((out / name).read_bytes()).hexdigest() == digest, name
