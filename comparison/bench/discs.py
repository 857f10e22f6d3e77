"""Benchmarks of the disc engine: deposition throughput and avalanche moves per second.

Avalanches are timed on steady-state piles (a fresh deposit is denser and its
avalanches differ), made here by running avalanches first.  Each steady pile is
then relaxed from the same state by the avalanche kernel in use, by the
previous one (:mod:`pseudo._disc_kernels_v1`, kept for this comparison), by the
kernel of every reading (:func:`pseudo._disc_kernels.relax_readings`, with the default
rules and the path recorded), and under the synchronous order by its fast kernel
(:func:`pseudo._disc_kernels.relax_synchronous`) and by the readings kernel, so that the
ratios of their speeds are measured in one run on the same events.  Times are
given as wall time and as this process's CPU time: on a shared machine the CPU
time is the steadier of the two.

The events of a small steady pile (the readings map's Fig. 1 height, L = 40, N = 453)
are also timed through the run driver's per-event work
(:func:`comparison.runs.driver.record_event`: the row, the packing fraction, the grains
seen from above), alternated with the bare avalanche loop, for the driver's overhead per
event beside the avalanche's own time: at that size the avalanches are short and the
measurements are a large part of a run.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from comparison.runs.driver import record_event, surface_mask
from comparison.runs.io import EVENT_COLUMNS
from pseudo import _disc_kernels_v1
from pseudo.discs import DiscPile


class _FixedKernelPile(DiscPile):
    """A pile relaxed by the previous avalanche kernel."""

    _relax = staticmethod(_disc_kernels_v1.relax)


def _readings_pile(state: dict) -> DiscPile:
    """A pile from ``state`` relaxed by :func:`pseudo._disc_kernels.relax_readings` (the
    path recorded; the same events as the default kernel, bit for bit)."""
    pile = DiscPile.from_checkpoint(state)
    pile.params = dataclasses.replace(pile.params, record_path="yes")
    return pile


def _synchronous_pile(state: dict, record_path: str) -> DiscPile:
    """A pile from ``state`` under the synchronous order: relaxed by
    :func:`pseudo._disc_kernels.relax_synchronous` (``record_path="no"``) or by
    :func:`pseudo._disc_kernels.relax_readings` (``"yes"``), the same events bit for bit."""
    pile = DiscPile.from_checkpoint(state)
    pile.params = dataclasses.replace(pile.params, update_order="synchronous",
                                      record_path=record_path)
    return pile


def _best_of(repeats: int, work) -> dict:
    """The least CPU time of ``repeats`` calls of ``work``, and the least wall time."""
    best = {"cpu": np.inf, "wall": np.inf}
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        work()
        best["cpu"] = min(best["cpu"], time.process_time() - cpu)
        best["wall"] = min(best["wall"], time.perf_counter() - wall)
    return best


def _steady_pile(grains: int, width: int, warm_up: int) -> DiscPile:
    pile = DiscPile.deposit(grains=grains, width=width, rng=2)
    for _ in range(warm_up):
        pile.avalanche()
    return pile


def _time_avalanches(pile: DiscPile, events: int) -> dict:
    wall, cpu = time.perf_counter(), time.process_time()
    moves = 0
    for _ in range(events):
        moves += pile.avalanche().size
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return {"moves": moves, "wall": wall, "cpu": cpu}


def _driver_events(pile: DiscPile, events: int) -> dict:
    """``events`` avalanches with the driver's per-event work after each."""
    columns = {name: np.zeros(events, dtype=dtype) for name, dtype in EVENT_COLUMNS.items()}
    wall, cpu = time.perf_counter(), time.process_time()
    exposed = surface_mask(pile)
    for row in range(events):
        exposed = record_event(columns, row, pile.avalanche(), pile, exposed)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return {"moves": int(columns["size"].sum()), "wall": wall, "cpu": cpu}


def _driver_overhead(grains: int, width: int, warm_up: int, events: int,
                     repeats: int) -> dict:
    """The events of a steady pile per CPU second through the driver's per-event work,
    and that work's CPU time per event (the driver's loop less the bare avalanche loop,
    best of ``repeats`` alternated rounds of each from the same state)."""
    steady = _steady_pile(grains, width, warm_up).checkpoint()
    best = {"avalanche": np.inf, "driver": np.inf}
    moves = {}
    for _ in range(repeats):
        for loop, timed in (("avalanche", _time_avalanches), ("driver", _driver_events)):
            timing = timed(DiscPile.from_checkpoint(steady), events)
            best[loop] = min(best[loop], timing["cpu"])
            moves[loop] = timing["moves"]
    if moves["avalanche"] != moves["driver"]:
        raise RuntimeError("the driver's loop made other events than the avalanche loop")
    return {"name": f"disc events through the driver N={grains} L={width} steady",
            "value": events / best["driver"], "unit": "events/s (cpu)",
            "events": events, "warm_up": warm_up, "mean_size": moves["driver"] / events,
            "avalanche_microseconds_per_event": 1e6 * best["avalanche"] / events,
            # A difference of two loops' times: within their noise it can come out below 0.
            "driver_overhead_microseconds_per_event":
                1e6 * (best["driver"] - best["avalanche"]) / events,
            "seconds": best["driver"]}


def _compile() -> None:
    state = DiscPile.deposit(grains=50, width=10, rng=0).checkpoint()
    for build in (DiscPile.from_checkpoint, _FixedKernelPile.from_checkpoint, _readings_pile,
                  lambda state: _synchronous_pile(state, "no"),
                  lambda state: _synchronous_pile(state, "yes")):
        build(state).avalanche()
    _driver_events(DiscPile.from_checkpoint(state), 2)


def _speed_ratio(faster: dict, slower: dict, clock: str) -> float:
    """Moves per second of ``faster`` over those of ``slower`` by ``clock`` (cpu or wall)."""
    return (faster["moves"] / faster[clock]) / (slower["moves"] / slower[clock])


def benchmarks(quick: bool = False) -> list[dict]:
    """Deposition (discs/s at two N) and avalanches (moves/s) on steady piles, on one core.

    Full: N = 600, 3000 and 10^4 (L = 30, 70, 140) after 1500, 2000 and 2000
    avalanches, timed over 400, 60 and 15 avalanches by both kernels, and a
    1000-avalanche steady run at N = 10^4 by the current kernel.  Quick: N = 600 and
    3000 only, after fewer avalanches.
    """
    _compile()
    results = []
    sizes = (2_000, 10_000) if quick else (10_000, 100_000)
    for grains in sizes:
        width = int(round(np.sqrt(grains * 2.0)))
        best = _best_of(2 if quick else 3,
                        lambda g=grains, w=width: DiscPile.deposit(grains=g, width=w, rng=1))
        results.append({"name": f"disc deposition N={grains} L={width}",
                        "value": grains / best["cpu"], "unit": "discs/s (cpu)",
                        "discs_per_wall_second": grains / best["wall"],
                        "seconds": best["cpu"]})
    cases = ([(600, 30, 600, 200), (3_000, 70, 500, 30)] if quick else
             [(600, 30, 1_500, 400), (3_000, 70, 2_000, 60), (10_000, 140, 2_000, 15)])
    for grains, width, warm_up, events in cases:
        steady = _steady_pile(grains, width, warm_up).checkpoint()
        timings = {}
        for label, build in (("fixed kernel", _FixedKernelPile.from_checkpoint),
                             ("kernel", DiscPile.from_checkpoint),
                             ("readings kernel", _readings_pile),
                             ("synchronous kernel", lambda state: _synchronous_pile(state, "no")),
                             ("synchronous readings kernel",
                              lambda state: _synchronous_pile(state, "yes"))):
            timings[label] = _time_avalanches(build(steady), events)
        for label, timing in timings.items():
            results.append({
                "name": f"disc avalanches N={grains} L={width} steady, {label}",
                "value": timing["moves"] / timing["cpu"], "unit": "moves/s (cpu)",
                "moves_per_wall_second": timing["moves"] / timing["wall"],
                "events": events, "warm_up": warm_up, "mean_size": timing["moves"] / events,
            })
        results.append({
            "name": f"disc avalanches N={grains} speed-up over the fixed kernel",
            "value": (timings["fixed kernel"]["cpu"] / timings["kernel"]["cpu"]
                      * timings["kernel"]["moves"] / timings["fixed kernel"]["moves"]),
            "unit": "x (cpu)",
            "wall_ratio": (timings["fixed kernel"]["wall"] / timings["kernel"]["wall"]
                           * timings["kernel"]["moves"] / timings["fixed kernel"]["moves"]),
        })
        results.append({
            "name": f"disc avalanches N={grains} readings kernel (default rules, path "
                    "recorded) over the kernel",
            "value": (timings["kernel"]["cpu"] / timings["readings kernel"]["cpu"]
                      * timings["readings kernel"]["moves"] / timings["kernel"]["moves"]),
            "unit": "x (cpu)",
            "wall_ratio": (timings["kernel"]["wall"] / timings["readings kernel"]["wall"]
                           * timings["readings kernel"]["moves"] / timings["kernel"]["moves"]),
        })
        results.append({
            "name": f"disc avalanches N={grains} synchronous kernel over the readings kernel "
                    "(synchronous order, path recorded)",
            "value": _speed_ratio(timings["synchronous kernel"],
                                  timings["synchronous readings kernel"], "cpu"),
            "unit": "x (cpu)",
            "wall_ratio": _speed_ratio(timings["synchronous kernel"],
                                       timings["synchronous readings kernel"], "wall"),
        })
        if grains == 10_000:
            timing = _time_avalanches(DiscPile.from_checkpoint(steady), 1_000)
            results.append({"name": "disc 1000-avalanche steady run N=10000 L=140, kernel",
                            "value": timing["wall"], "unit": "s (wall)",
                            "cpu_seconds": timing["cpu"], "moves": timing["moves"]})
    results.append(_driver_overhead(453, 40, 200 if quick else 400, 100 if quick else 400,
                                    1 if quick else 3))
    return results
