"""Change detector: the bytes of one 2000-event disc run, pinned.

The expected hashes were taken from the kernel's own output (they are not an
independent truth): a run with L = 30, N = 600, seed 1 and the default options,
made by the kernel that fixed the support-gap roll, the sweep order and the
balanced disc.  Any change of the kernels' arithmetic or rules changes them; such
a change must come with a new ``pseudo.discs.KERNEL_VERSION`` (runs made by
another version cannot be resumed) and a statistical comparison of the two.
"""

from __future__ import annotations

import hashlib

from comparison.driver import run

#: sha256 of avalanches.parquet and of the final snapshot, per kernel version.
EXPECTED = {
    "avalanches.parquet": "a1ba379debbe15da15c201797a55a5801c5150d329a884416ab10e908f9d3eda",
    "snapshots/event-0002000.npz":
        "eff4d2a228a48dbe7277a59dd2f075d1eb062cb703026eb8253ec70da01faf43",
}


def test_a_2000_event_run_keeps_its_bytes(tmp_path):
    out = run(engine="pseudo", width=30, grains=600, events=2000, seed=1,
              out=tmp_path / "run", progress=False)
    for name, digest in EXPECTED.items():
        assert hashlib.sha256((out / name).read_bytes()).hexdigest() == digest, name
