"""The lattice bench's ratios: a per-event overhead too small to resolve is not divided by."""

from __future__ import annotations

from comparison.bench.lattice import _ratio_rows


def _seconds(kernel_overhead: float) -> dict[tuple[str, str], float]:
    return {("previous kernel", "avalanche"): 3.0, ("kernel", "avalanche"): 2.0,
            ("previous kernel", "overhead"): 4.0, ("kernel", "overhead"): kernel_overhead,
            ("previous kernel", "batch"): 1.0, ("kernel", "batch"): 0.5}


def test_every_part_has_its_ratio_when_the_overhead_is_resolved():
    rows = _ratio_rows("lattice", _seconds(0.5), {})
    assert [(row["name"], row["value"]) for row in rows] == [
        ("lattice, avalanche loop speed-up", 1.5),
        ("lattice, per-event overhead reduction", 8.0),
        ("lattice, batch speed-up", 2.0)]


def test_an_overhead_below_the_noise_leaves_out_its_reduction_alone():
    # The driver's loop measured no slower than the avalanche loop: overhead clipped to 0.
    rows = _ratio_rows("lattice", _seconds(0.0), {})
    assert [row["name"] for row in rows] == ["lattice, avalanche loop speed-up",
                                             "lattice, batch speed-up"]
