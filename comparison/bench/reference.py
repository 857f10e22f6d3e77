"""Speed of the rigid-body reference: time steps and avalanches per second.

Each benchmark pours a packing with the batch ``pour="rain"`` in about 15
batches (the sequential pour is too slow at these sizes), then times ``events``
avalanches (undermining, relaxation to rest and re-deposition of the removed
disc, all included).  A time step is one step of the reference's lifetime
clock (``time_step`` = 0.01 tau by default, one Chipmunk step per time step
with 20 solver iterations), and the step count includes every step of the
avalanche and of the re-deposition.  Wall-clock times depend on the machine
and its load; they are measured here, never asserted by a test.

In the same run, the disc pseudo-dynamics (:class:`pseudo.discs.DiscPile`,
``boundary="walls"``, same N and L) is timed on its own poured packing, and
the ratio of avalanches per second, discs over reference, is reported: the
two numbers come from one invocation, so the ratio is meaningful on a
shared machine even when the absolute rates are not.
"""

from __future__ import annotations

import json
import sys
import time
from typing import Any

from pseudo.discs import DiscPile
from reference.pile import RigidPile

__all__ = ["benchmarks"]

#: (grains N, width L in cell units): L chosen so that the pile is roughly
#: as tall as it is wide, as in the paper's L = 30, N = 340 picture.
_FULL_SIZES = ((1000, 40.0), (3000, 60.0))
_QUICK_SIZES = ((150, 15.0), (300, 20.0))
_SEED = 20261213
#: Disc-engine avalanches timed per size (its avalanches take milliseconds).
_DISC_EVENTS = 200


def _rain_batch(grains: int) -> int:
    """About 15 batches per pour: the pour is set-up, not what is timed."""
    return max(1, grains // 15)


def _disc_avalanches_per_second(grains: int, width: float, events: int, seed: int) -> float:
    pile = DiscPile.deposit(grains=grains, width=round(width), rng=seed, boundary="walls")
    start = time.perf_counter()
    for _ in range(events):
        pile.avalanche()
    return events / (time.perf_counter() - start)


def _measure(grains: int, width: float, events: int, seed: int) -> list[dict[str, Any]]:
    start = time.perf_counter()
    pile = RigidPile.deposit(
        grains=grains, width=width, rng=seed, pour="rain", rain_batch=_rain_batch(grains)
    )
    deposit_seconds = time.perf_counter() - start
    steps_before = pile.steps_total
    sizes = []
    start = time.perf_counter()
    for _ in range(events):
        sizes.append(pile.avalanche().size)
    seconds = time.perf_counter() - start
    steps = pile.steps_total - steps_before
    details = {
        "engine": "reference",
        "grains": grains,
        "width": width,
        "events": events,
        "steps": steps,
        "seconds": seconds,
        "deposit_seconds": deposit_seconds,
        "pour": "rain",
        "rain_batch": _rain_batch(grains),
        "seed": seed,
        "mean_size": sum(sizes) / len(sizes),
    }
    disc_rate = _disc_avalanches_per_second(grains, width, _DISC_EVENTS, seed)
    reference_rate = events / seconds
    return [
        {
            "name": f"reference steps per second, N={grains}",
            "value": steps / seconds,
            "unit": "steps/s",
            **details,
        },
        {
            "name": f"reference avalanches per second, N={grains}",
            "value": reference_rate,
            "unit": "avalanches/s",
            **details,
        },
        {
            "name": f"disc (walls) over reference avalanches per second, N={grains}",
            "value": disc_rate / reference_rate,
            "unit": "ratio",
            **details,
            "disc_avalanches_per_second": disc_rate,
            "disc_events": _DISC_EVENTS,
        },
    ]


def benchmarks(quick: bool = False) -> list[dict[str, Any]]:
    """Time steps and avalanches per second of the reference.

    Parameters
    ----------
    quick : bool
        Small systems (N = 150 and 300) and 3 avalanches each, for a smoke
        run; otherwise N = 1000 (L = 40) and N = 3000 (L = 60) with 5
        avalanches each (several minutes on one core, mostly the pour).

    Returns
    -------
    list of dict
        Three records per size with keys ``name``, ``value``, ``unit``
        (``"steps/s"``, ``"avalanches/s"``, and ``"ratio"`` for the disc
        engine's avalanches per second over the reference's, with
        ``disc_avalanches_per_second``) and the details ``engine``,
        ``grains``, ``width``, ``events``, ``steps``, ``seconds`` (timed
        avalanches), ``deposit_seconds``, ``pour``, ``rain_batch``, ``seed``,
        ``mean_size``.
    """
    sizes = _QUICK_SIZES if quick else _FULL_SIZES
    events = 3 if quick else 5
    DiscPile.deposit(grains=50, width=10, rng=0, boundary="walls").avalanche()  # compile first
    results: list[dict[str, Any]] = []
    for grains, width in sizes:
        results.extend(_measure(grains, width, events, _SEED))
    return results


if __name__ == "__main__":
    print(json.dumps(benchmarks(quick="--quick" in sys.argv[1:]), indent=2))
