"""Speed of the lattice automata on one core: grain moves, site updates, avalanches per second.

Used by ``avalanches bench``.  Each measurement warms the numba kernels
(compilation or cache load) and brings the pile to its steady state first, so
the timed part is the steady avalanche loop a run spends its time in.  Timings
are wall-clock (``time.perf_counter``) and depend on the machine and its load;
nothing here asserts a speed.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from pseudo.lattice import LatticePile

__all__ = ["benchmarks"]


def _avalanche_loop(model: str, width: int, grains: int, events: int, seed: int) -> list[dict]:
    pile = LatticePile.deposit(grains=grains, width=width, rng=seed, model=model)
    # Two avalanches per grain reach the density plateau (measured: under one).
    for _ in range(2 * grains):
        pile.avalanche()
    updates_before = int(pile._stamps[2])
    moves = 0
    start = time.perf_counter()
    for _ in range(events):
        moves += pile.avalanche().size
    seconds = time.perf_counter() - start
    updates = int(pile._stamps[2]) - updates_before
    # The same steady pile, the same number of events in one kernel call.
    batch_start = time.perf_counter()
    table = pile.avalanches(events)
    batch_seconds = time.perf_counter() - batch_start
    batch_moves = int(table["size"].sum())
    detail: dict[str, Any] = {
        "model": model,
        "width": width,
        "grains": grains,
        "events": events,
        "moves": moves,
        "site_updates": updates,
        "seconds": seconds,
        "seed": seed,
        "loop": "Python loop over LatticePile.avalanche()",
    }
    name = f"lattice-{model.lower()}"
    return [
        {"name": f"{name} grain moves", "value": moves / seconds, "unit": "moves/s", **detail},
        {
            "name": f"{name} site updates",
            "value": updates / seconds,
            "unit": "updates/s",
            **detail,
        },
        {"name": f"{name} avalanches", "value": events / seconds, "unit": "avalanches/s", **detail},
        {
            "name": f"{name} grain moves (batch)",
            "value": batch_moves / batch_seconds,
            "unit": "moves/s",
            **detail,
            "moves": batch_moves,
            "seconds": batch_seconds,
            "loop": "one LatticePile.avalanches(events) call",
        },
        {
            "name": f"{name} avalanches (batch)",
            "value": events / batch_seconds,
            "unit": "avalanches/s",
            **detail,
            "moves": batch_moves,
            "seconds": batch_seconds,
            "loop": "one LatticePile.avalanches(events) call",
        },
    ]


def _free_fall(width: int, rows: int) -> dict:
    """Kernel speed alone: a block of grains with one vacant row under each grain.

    Every grain falls, so the relaxation is one long sequence of moves with
    no per-avalanche overhead (removal, re-deposition, Python call).
    """
    xs = np.tile(np.arange(width), rows)
    ys = np.repeat(2 * np.arange(rows) + 1, width)
    pile = LatticePile.from_sites(xs, ys, width=width, model="B", rng=0)
    pile.relax()  # compile or load the kernel
    pile = LatticePile.from_sites(xs, ys, width=width, model="B", rng=0)
    start = time.perf_counter()
    event = pile.relax()
    seconds = time.perf_counter() - start
    return {
        "name": "lattice kernel grain moves (free fall)",
        "value": event.size / seconds,
        "unit": "moves/s",
        "width": width,
        "rows": rows,
        "moves": event.size,
        "seconds": seconds,
    }


def benchmarks(quick: bool = False) -> list[dict]:
    """Measure the lattice engine on one core.

    Parameters
    ----------
    quick : bool
        Small sizes and short loops (a few seconds) instead of the full set
        (about a minute).

    Returns
    -------
    list of dict
        Each with ``name``, ``value``, ``unit`` and detail keys (sizes, counts,
        seconds, seed).
    """
    if quick:
        width, events, fall = 32, 2000, (256, 64)
    else:
        width, events, fall = 64, 20000, (512, 256)
    grains = int(0.6 * width * width)
    results: list[dict] = []
    for model in ("A", "B"):
        results.extend(_avalanche_loop(model, width, grains, events, seed=2026))
    results.append(_free_fall(*fall))
    _check(results)
    return results


def _check(results: list[dict]) -> None:
    """A benchmark that measured nothing is a bug: unique names, finite positive rates."""
    names = [result["name"] for result in results]
    if len(set(names)) != len(names):
        raise RuntimeError(f"lattice benchmarks share names: {names}")
    for result in results:
        if not (np.isfinite(result["value"]) and result["value"] > 0 and result["seconds"] > 0):
            raise RuntimeError(f"lattice benchmark {result['name']!r} measured nothing: {result}")
