"""Change detector: the bytes of one 2000-event disc run, pinned per kernel version.

The expected values were taken from the kernels' own output (they are not an
independent truth): a run with L = 30, N = 600, seed 1 and the default options.
What is pinned is what the kernel decides: the bytes of the event table's integer
columns (little-endian int64, in the order of ``conftest.ENGINE_COLUMNS``) and of the
final snapshot file, and the sum of the packing fractions the driver measured, to
``conftest.PACKING_TOTAL_TOLERANCE``.  The packing fraction left the hash because its
last bits depend on the CPU (numpy's vectorised arcsin and sum): on a machine without
AVX-512 the version-2 run's table hashed to 39bc6cd1... with the packing fraction in
it, against f2386af6... where it was pinned first, while its final snapshot had the
bytes pinned there (1a036ae8..., below).  The integer hashes and the sums were taken on
the second machine from the runs whose snapshots match.  Earlier pins of the same runs:
the table file of version 2, 7711f9958e4809035cf9eb64bdea2a44d72b60eaf0f9ba43a7587956eab04cc7;
the columns with the packing fraction, ec3c96e0... (version 1) and f2386af6... (version 2).
Version 1 is the kernel that rolls by angles (kept as ``pseudo._disc_kernels_v1``
while the benchmark compares the two), version 2 the one that rolls by a
precomputed rotation.  Any change of a kernel's arithmetic or rules changes its
hashes; such a change must come with a new ``pseudo.discs.KERNEL_VERSION`` (runs
made by another version cannot be resumed) and a statistical comparison.
"""

from __future__ import annotations

import hashlib

import pytest
from conftest import PACKING_TOTAL_TOLERANCE, kernel_columns_digest, packing_fraction_total

from comparison.runs.driver import run
from comparison.runs.io import read_events
from pseudo import _disc_kernels_v1
from pseudo.discs import DiscPile

#: sha256 of the integer columns and of the final snapshot, and the sum of the packing
#: fractions, per kernel version.
EXPECTED = {
    1: {"columns": "20b43dd18805f167508d50570aaeaeba08e68cc266dd402a66a382919353eb88",
        "packing_total": 1542.1479713490216,
        "snapshots/event-0002000.npz":
        "eff4d2a228a48dbe7277a59dd2f075d1eb062cb703026eb8253ec70da01faf43"},
    2: {"columns": "fce7607c0c4dc7ed73216e1f77d0c1f6fcc72d23c966364dc95d2626103248a5",
        "packing_total": 1540.1439878109961,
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
    table = read_events(out / "avalanches.parquet")
    assert kernel_columns_digest(table, packing=False) == expected.pop("columns")
    assert packing_fraction_total(table) == pytest.approx(expected.pop("packing_total"),
                                                          rel=0, abs=PACKING_TOTAL_TOLERANCE)
    for name, digest in expected.items():
        assert hashlib.sha256((out / name).read_bytes()).hexdigest() == digest, name
