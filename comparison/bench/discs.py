"""Benchmarks of the disc engine: deposition throughput and avalanche moves per second."""

from __future__ import annotations

import time

import numpy as np

from pseudo.discs import DiscPile


def _best_of(repeats: int, work) -> float:
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        work()
        best = min(best, time.perf_counter() - start)
    return best


def benchmarks(quick: bool = False) -> list[dict]:
    """Deposition (discs/s at two N) and avalanches (moves/s, avalanches/s) on one core."""
    DiscPile.deposit(grains=50, width=10, rng=0).avalanche()  # compile outside the clock
    results = []
    sizes = (2_000, 10_000) if quick else (10_000, 100_000)
    for grains in sizes:
        width = int(round(np.sqrt(grains * 2.0)))
        seconds = _best_of(2 if quick else 3,
                           lambda g=grains, w=width: DiscPile.deposit(grains=g, width=w, rng=1))
        results.append({"name": f"disc deposition N={grains} L={width}",
                        "value": grains / seconds, "unit": "discs/s", "seconds": seconds})
    grains, width, events = (600, 30, 100) if quick else (3_000, 70, 1_000)
    pile = DiscPile.deposit(grains=grains, width=width, rng=2)
    for _ in range(grains // 2):  # walk towards the steady state first
        pile.avalanche()
    start = time.perf_counter()
    moves = 0
    for _ in range(events):
        moves += pile.avalanche().size
    seconds = time.perf_counter() - start
    results.append({"name": f"disc avalanches N={grains} L={width} delta={pile.params.delta}",
                    "value": moves / seconds, "unit": "moves/s", "events": events,
                    "avalanches_per_second": events / seconds, "mean_size": moves / events})
    return results
