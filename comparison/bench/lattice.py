"""Speed of the lattice automata on one core: the avalanche loop and the per-event overhead.

Used by ``avalanches bench``.  Each size is brought to its steady state first
(avalanches on a fresh deposit), so the timed part is the steady avalanche loop
a run spends its time in.  From that one steady state, the same events are made
twice: by the kernels in use and by the previous ones
(:mod:`pseudo._lattice_kernels_v1`, with the per-event packing fraction measured
from the sites, as the driver did), so that their ratio is measured in one run on
the same events.

Three loops are timed per kernel:

* the driver's per-event loop: ``pile.avalanche()`` (the avalanche, timed alone)
  followed by :func:`comparison.runs.driver.record_event` (the row written and the
  packing fraction measured: the per-event overhead, timed alone);
* the same number of events in one compiled call (``LatticePile.avalanches``),
  the avalanche loop without any Python per event.

Timings are wall-clock (``time.perf_counter``) and depend on the machine and its
load; the run's CPU time is reported beside them.  Nothing here asserts a speed.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from comparison.runs.driver import record_event
from comparison.runs.io import EVENT_COLUMNS
from engine_api import Event
from pseudo import _lattice_kernels_v1
from pseudo.lattice import LatticePile, _seed_from

__all__ = ["benchmarks"]

#: Grains per site of the bin, N = 0.9 L^2, as the report's lattice runs.
GRAINS_PER_SITE = 0.9


class _PreviousKernelPile(LatticePile):
    """A pile relaxed by the previous kernels, its packing fraction measured from the sites.

    ``avalanche`` and ``avalanches`` are the previous ones; without ``site_counts``
    the driver measures the packing fraction from the geometry (O(N)).
    """

    site_counts = None  # type: ignore[assignment]

    def avalanche(self) -> Event:
        self._ensure_headroom()
        ok = _lattice_kernels_v1.avalanche(
            self._grid, self._gx, self._gy, *self._perturbation_codes(),
            _seed_from(self._rng), self._work, self._times, self._stamps, self._moved,
            self._out)
        if not ok:
            raise RuntimeError("no grain could be removed or re-deposited")
        out = self._out
        self.events += 1
        self._top = max(self._top, int(out[7]))
        distinct = int(out[4])
        return Event(removed=int(out[0]), size=int(out[3]), grains=distinct,
                     lifetime=int(out[5]), moved=self._moved[:distinct].copy(),
                     removed_xy=(float(out[1]), float(out[2])),
                     replaced_xy=(float(out[6]), float(out[7])))

    def avalanches(self, count: int) -> dict[str, np.ndarray]:
        table = np.zeros((count, 8), dtype=np.int64)
        seeds = self._rng.integers(2**63, size=count)
        self._ensure_headroom(minimum_height=self._top + count + 8)
        finished = _lattice_kernels_v1.avalanche_batch(
            self._grid, self._gx, self._gy, *self._perturbation_codes(), seeds, self._work,
            self._times, self._stamps, self._moved, table)
        if finished != count:
            raise RuntimeError("no grain could be removed or re-deposited")
        self._top = max(self._top, int(table[:, 7].max()))
        self.events += count
        return {"size": table[:, 3].copy()}


def _steady_state(model: str, grains: int, width: int, seed: int) -> dict[str, np.ndarray]:
    pile = LatticePile.deposit(grains=grains, width=width, rng=seed, model=model)
    # Two avalanches per grain reach the density plateau (measured: under one).
    pile.avalanches(2 * grains)
    return pile.checkpoint()


def _driver_loop(pile: LatticePile, events: int) -> dict[str, Any]:
    """The driver's per-event work, the avalanche and the rest timed apart."""
    columns = {name: np.zeros(events, dtype=dtype) for name, dtype in EVENT_COLUMNS.items()}
    avalanche_seconds = 0.0
    overhead_seconds = 0.0
    cpu = time.process_time()
    for row in range(events):
        start = time.perf_counter()
        event = pile.avalanche()
        middle = time.perf_counter()
        record_event(columns, row, event, pile)
        avalanche_seconds += middle - start
        overhead_seconds += time.perf_counter() - middle
    return {"moves": int(columns["size"].sum()), "avalanche_seconds": avalanche_seconds,
            "overhead_seconds": overhead_seconds, "cpu_seconds": time.process_time() - cpu,
            "sizes": columns["size"], "packing_fraction": columns["packing_fraction"]}


def _batch_loop(pile: LatticePile, events: int) -> dict[str, Any]:
    start = time.perf_counter()
    sizes = pile.avalanches(events)["size"]
    return {"moves": int(sizes.sum()), "seconds": time.perf_counter() - start, "sizes": sizes}


def _compare(model: str, grains: int, events: int, seed: int) -> list[dict]:
    width = int(round(np.sqrt(grains / GRAINS_PER_SITE)))
    steady = _steady_state(model, grains, width, seed)
    label = f"lattice-{model.lower()} N={grains} L={width} steady"
    detail = {"model": model, "grains": grains, "width": width, "events": events,
              "seed": seed, "warm_up_events": 2 * grains}
    loops: dict[str, dict[str, Any]] = {}
    for kernel, cls in (("previous kernel", _PreviousKernelPile), ("kernel", LatticePile)):
        loop = _driver_loop(cls.from_checkpoint(steady), events)
        loop["batch"] = _batch_loop(cls.from_checkpoint(steady), events)
        loops[kernel] = loop
    old, new = loops["previous kernel"], loops["kernel"]
    # The comparison is fair only on the same events, measured the same way.
    if not (np.array_equal(old["sizes"], new["sizes"])
            and np.array_equal(old["batch"]["sizes"], new["batch"]["sizes"])
            and np.array_equal(old["packing_fraction"], new["packing_fraction"],
                               equal_nan=True)):
        raise RuntimeError(f"{label}: the two kernels made different events")
    results = []
    for kernel, loop in loops.items():
        per_event = loop["avalanche_seconds"] / events
        overhead = loop["overhead_seconds"] / events
        results += [
            {"name": f"{label}, avalanche loop, {kernel}",
             "value": loop["moves"] / loop["avalanche_seconds"], "unit": "moves/s", **detail,
             "moves": loop["moves"], "seconds": loop["avalanche_seconds"],
             "microseconds_per_event": 1e6 * per_event,
             "loop": "LatticePile.avalanche() per event, as the driver calls it"},
            {"name": f"{label}, per-event overhead, {kernel}",
             "value": 1e6 * overhead, "unit": "us/event", **detail,
             "seconds": loop["overhead_seconds"], "overhead_over_avalanche": overhead / per_event,
             "cpu_seconds_whole_loop": loop["cpu_seconds"],
             "loop": "comparison.runs.driver.record_event: the row and the packing fraction"},
            {"name": f"{label}, batch avalanche loop, {kernel}",
             "value": loop["batch"]["moves"] / loop["batch"]["seconds"], "unit": "moves/s",
             **detail, "moves": loop["batch"]["moves"], "seconds": loop["batch"]["seconds"],
             "loop": "one LatticePile.avalanches(events) call"},
        ]
    results += [
        {"name": f"{label}, avalanche loop speed-up", "unit": "x",
         "value": old["avalanche_seconds"] / new["avalanche_seconds"], **detail,
         "seconds": new["avalanche_seconds"]},
        {"name": f"{label}, per-event overhead reduction", "unit": "x",
         "value": old["overhead_seconds"] / new["overhead_seconds"], **detail,
         "seconds": new["overhead_seconds"]},
        {"name": f"{label}, batch speed-up", "unit": "x",
         "value": old["batch"]["seconds"] / new["batch"]["seconds"], **detail,
         "seconds": new["batch"]["seconds"]},
    ]
    return results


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


def _compile() -> None:
    steady = _steady_state("A", 60, 8, 0)
    for cls in (_PreviousKernelPile, LatticePile):
        _driver_loop(cls.from_checkpoint(steady), 2)
        _batch_loop(cls.from_checkpoint(steady), 2)


def benchmarks(quick: bool = False) -> list[dict]:
    """Measure the lattice engine on one core, the kernels in use beside the previous ones.

    Parameters
    ----------
    quick : bool
        N = 600 and 3000 with short loops (a few seconds) instead of
        N = 600, 3000 and 10^4 (about a minute).

    Returns
    -------
    list of dict
        Each with ``name``, ``value``, ``unit`` and detail keys (sizes, counts,
        seconds, seed).
    """
    _compile()
    if quick:
        cases, fall = [(600, 2000), (3_000, 1000)], (256, 64)
    else:
        cases, fall = [(600, 20_000), (3_000, 10_000), (10_000, 5_000)], (512, 256)
    results: list[dict] = []
    for model in ("A", "B"):
        for grains, events in cases:
            results.extend(_compare(model, grains, events, seed=2026))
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
