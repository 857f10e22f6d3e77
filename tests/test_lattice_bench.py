"""The lattice benchmarks report what they measured (speed itself is never asserted)."""

from __future__ import annotations

import math

from comparison.bench.lattice import benchmarks


def test_quick_benchmarks_have_names_values_units() -> None:
    results = benchmarks(quick=True)
    names = [r["name"] for r in results]
    assert len(set(names)) == len(names) == 11
    for result in results:
        assert {"name", "value", "unit"} <= set(result)
        assert math.isfinite(result["value"])
        assert result["value"] > 0
        assert result["seconds"] > 0
    units = {r["unit"] for r in results}
    assert units == {"moves/s", "updates/s", "avalanches/s"}
