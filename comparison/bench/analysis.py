"""Speed of the analysis, for ``avalanches bench``: power-law fits and arch detection.

Each entry is a dict ``{"name", "value", "unit"}``.  Inputs are synthetic
and seeded, so the work is the same on every call; only the clock differs.
Timings are wall-clock seconds of one call (best of ``repeats``), on
whatever machine runs them.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from comparison.measure.arches import arch_statistics
from comparison.measure.fits import fit_power_law, straight_part
from engine_api import SUPPORT_FLOOR, SUPPORT_NONE, Snapshot

__all__ = ["benchmarks", "synthetic_disc_snapshot", "synthetic_lattice_snapshot"]


def _best_time(call: Callable[[], object], repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        best = min(best, time.perf_counter() - start)
    return float(best)


def synthetic_disc_snapshot(grains: int, *, width: int = 316, rng=0) -> Snapshot:
    """A disc-like snapshot of ``grains`` grains in rows, with random mutual supports.

    A quarter of the grains with a left grain support have no right support
    recorded.

    Grain ``i`` of a row rests on its left neighbour in the row with
    probability 1/2, otherwise on the grain below-left; likewise on the right.
    Neighbours leaning on each other make arches along the rows, so the arch
    finder has links and chains to follow.  Positions are a square grid with
    spacing 2R; the geometry is not a stable packing, only a timing input.
    """
    generator = np.random.default_rng(rng)
    radius = 1.0 / np.sqrt(2.0) + 1e-6
    index = np.arange(grains)
    row, col = np.divmod(index, width)
    below_left = np.where(row > 0, index - width + (col - 1) % width - col, SUPPORT_FLOOR)
    below_right = np.where(row > 0, index - width + (col + 1) % width - col, SUPPORT_FLOOR)
    left_neighbour = row * width + (col - 1) % width
    right_neighbour = row * width + (col + 1) % width
    # In a part-filled top row the wrapped neighbour may not exist.
    left_neighbour = np.where(left_neighbour < grains, left_neighbour, SUPPORT_NONE)
    right_neighbour = np.where(right_neighbour < grains, right_neighbour, SUPPORT_NONE)
    lean_left = generator.random(grains) < 0.5
    lean_right = generator.random(grains) < 0.5
    support_left = np.where(lean_left, left_neighbour, below_left)
    support_right = np.where(lean_right, right_neighbour, below_right)
    # A quarter of the grains with a grain on the left have nothing recorded on
    # the right, as after pseudo-dynamics avalanches (a blocked roll), so that the
    # contact search of the blocked-roll rule is part of the timing.
    blank = (generator.random(grains) < 0.25) & (support_left >= 0)
    support_right = np.where(blank, SUPPORT_NONE, support_right)
    return Snapshot(
        x=col * 2.0 * radius, y=radius + row * 2.0 * radius, radius=radius,
        width=width * 2.0 * radius, boundary="periodic",
        support_left=support_left, support_right=support_right, source="bench",
    )


def synthetic_lattice_snapshot(grains: int, *, width: int = 316, density: float = 0.6, rng=0) -> Snapshot:
    """A lattice snapshot of ``grains`` grains on random sites at the given density."""
    generator = np.random.default_rng(rng)
    rows = int(np.ceil(grains / (width * density))) + 1
    sites = generator.choice(rows * width, size=grains, replace=False)
    row, col = np.divmod(sites, width)
    none = np.full(grains, SUPPORT_NONE)
    return Snapshot(x=col, y=row, radius=0.5, width=width, boundary="periodic",
                    support_left=none, support_right=none, source="bench", lattice=True)


def benchmarks(quick: bool = False) -> list[dict]:
    """Timings of the analysis.

    Parameters
    ----------
    quick : bool
        Smaller inputs (10^4 and 10^5 events, 10^4 grains) and one repeat, for a smoke run.

    Returns
    -------
    list of dict
        ``{"name": str, "value": float, "unit": str}`` entries: fits per
        second (CSN fit with the xmin scan, 200 bootstrap resamples and the
        likelihood ratio, on Zipf samples of exponent 1.7; with the block
        bootstrap, the default, and resampling single events), seconds per
        straight-part window scan, and seconds per arch detection.
    """
    repeats = 1 if quick else 3
    event_counts = (10_000, 100_000) if quick else (100_000, 1_000_000)
    grain_count = 10_000 if quick else 100_000
    out = []
    rng = np.random.default_rng(0)
    for n in event_counts:
        data = rng.zipf(1.7, n)
        for blocks, label in ((None, "block bootstrap"), (1, "single-event bootstrap")):
            seconds = _best_time(
                lambda data=data, blocks=blocks: fit_power_law(data, bootstrap=200, rng=1,
                                                               block_length=blocks),
                1 if n >= 1_000_000 else repeats)
            out.append({"name": f"fit_power_law, {n:.0e} events (alpha 1.7, 200 {label})",
                        "value": 1.0 / seconds, "unit": "fits/s"})
    bumped = np.concatenate([rng.zipf(1.7, event_counts[0]),
                             rng.integers(3_000, 6_000, event_counts[0] // 5)])
    out.append({"name": f"straight_part, {bumped.size:.0e} events (power law and bump)",
                "value": _best_time(lambda: straight_part(bumped, bootstrap=100), repeats),
                "unit": "s"})
    discs = synthetic_disc_snapshot(grain_count)
    out.append({"name": f"arch_statistics, discs, {grain_count:.0e} grains",
                "value": _best_time(lambda: arch_statistics(discs), repeats), "unit": "s"})
    lattice = synthetic_lattice_snapshot(grain_count)
    out.append({"name": f"arch_statistics, lattice, {grain_count:.0e} grains",
                "value": _best_time(lambda: arch_statistics(lattice), repeats), "unit": "s"})
    return out
