"""Speed of the lattice automata on one core: the avalanche loop and the per-event overhead.

Used by ``avalanches bench``.  Each size is brought to its steady state first
(avalanches on a fresh deposit), so the timed part is the steady avalanche loop
a run spends its time in.  From that one steady state, the same events are made
twice: by the kernels in use and by the previous ones
(:mod:`pseudo._lattice_kernels_v1`, with the per-event packing fraction measured
from the sites, as the driver did), so that their ratio is measured in one run on
the same events.

Three loops are timed per kernel, each from the same steady state:

* the avalanche loop: ``pile.avalanche()`` per event, as the driver calls it;
* the driver's loop: the same followed by
  :func:`comparison.runs.driver.record_event` (the row written, the packing
  fraction measured); the per-event overhead is its time minus the avalanche
  loop's;
* the same events in one compiled call (``LatticePile.avalanches``), without any
  Python per event;
* for the kernels in use only, the driver's loop as it runs the lattice: the events in
  one compiled call that also measures what the table records
  (``avalanches(events, surface_and_band=True)``), then
  :func:`comparison.runs.driver.record_events`; its per-event overhead is its time
  minus the batch's.

Times are this process's CPU time (``time.process_time``), best of a few repeats:
on a shared machine it is steadier than the wall time, which counts the time the
process waits for a core.  They still depend on the machine and its load; nothing
here asserts a speed.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from comparison.runs.driver import record_event, record_events, surface_mask
from comparison.runs.io import EVENT_COLUMNS
from engine_api import Event
from pseudo import _lattice_kernels_v1
from pseudo.lattice import LatticePile, _seed_from

__all__ = ["benchmarks"]

#: Grains per site of the bin, N = 0.9 L^2, as the report's lattice runs.
GRAINS_PER_SITE = 0.9


class _PreviousKernelPile(LatticePile):
    """A pile relaxed by the previous kernels, its packing fraction measured from the sites.

    ``avalanche`` and ``avalanches`` are the previous ones; without ``band_counts``
    the driver measures the packing fraction from the geometry (O(N)).
    """

    band_counts = None  # type: ignore[assignment]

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
        done = 0
        while done < count:  # in chunks of 256, as the previous code did
            todo = min(256, count - done)
            seeds = self._rng.integers(2**63, size=todo)
            self._ensure_headroom(minimum_height=self._top + todo + 6)
            finished = _lattice_kernels_v1.avalanche_batch(
                self._grid, self._gx, self._gy, *self._perturbation_codes(), seeds, self._work,
                self._times, self._stamps, self._moved, table[done : done + todo])
            if finished != todo:
                raise RuntimeError("no grain could be removed or re-deposited")
            self._top = max(self._top, int(table[done : done + todo, 7].max()))
            self.events += todo
            done += todo
        return {"size": table[:, 3].copy()}


def _steady_state(model: str, grains: int, width: int, seed: int,
                  warm_up: int | None = None) -> dict[str, np.ndarray]:
    """The checkpoint of a fresh deposit after ``warm_up`` avalanches (default 2 N)."""
    pile = LatticePile.deposit(grains=grains, width=width, rng=seed, model=model)
    # Two avalanches per grain reach the density plateau (measured: under one).
    pile.avalanches(2 * grains if warm_up is None else warm_up)
    return pile.checkpoint()


def _avalanche_loop(pile: LatticePile, events: int) -> dict[str, Any]:
    """``pile.avalanche()`` per event, nothing else; CPU seconds of this process."""
    sizes = np.zeros(events, dtype=np.int64)
    cpu = time.process_time()
    for row in range(events):
        sizes[row] = pile.avalanche().size
    return {"seconds": time.process_time() - cpu, "sizes": sizes}


def _driver_loop(pile: LatticePile, events: int) -> dict[str, Any]:
    """The driver's per-event work: the avalanche, the row and its packing fraction."""
    columns = {name: np.zeros(events, dtype=dtype) for name, dtype in EVENT_COLUMNS.items()}
    cpu = time.process_time()
    exposed = surface_mask(pile)
    for row in range(events):
        exposed = record_event(columns, row, pile.avalanche(), pile, exposed)
    return {"seconds": time.process_time() - cpu, "sizes": columns["size"],
            "packing_fraction": columns["packing_fraction"]}


def _driver_batch_loop(pile: LatticePile, events: int) -> dict[str, Any]:
    """The driver's loop for the lattice: one batch, then its rows written."""
    columns = {name: np.zeros(events, dtype=dtype) for name, dtype in EVENT_COLUMNS.items()}
    cpu = time.process_time()
    record_events(columns, 0, pile.avalanches(events, surface_and_band=True), pile.width)
    return {"seconds": time.process_time() - cpu, "sizes": columns["size"],
            "packing_fraction": columns["packing_fraction"]}


def _batch_loop(pile: LatticePile, events: int) -> dict[str, Any]:
    """The events in one compiled call."""
    cpu = time.process_time()
    sizes = pile.avalanches(events)["size"]
    return {"seconds": time.process_time() - cpu, "sizes": sizes}


def _compare(model: str, grains: int, events: int, seed: int, repeats: int) -> list[dict]:
    width = int(round(np.sqrt(grains / GRAINS_PER_SITE)))
    steady = _steady_state(model, grains, width, seed)
    label = f"lattice-{model.lower()} N={grains} L={width} steady"
    detail = {"model": model, "grains": grains, "width": width, "events": events,
              "seed": seed, "warm_up_events": 2 * grains, "repeats": repeats,
              "clock": "process CPU time, best of the repeats"}
    kernels = {"previous kernel": _PreviousKernelPile, "kernel": LatticePile}
    loops = {"avalanche": _avalanche_loop, "driver": _driver_loop, "batch": _batch_loop}
    best: dict[tuple[str, str], dict[str, Any]] = {}
    # Alternate the kernels and the loops so that a change of load hits all of them.
    for _ in range(repeats):
        for kernel, cls in kernels.items():
            kernel_loops = {**loops, "driver batch": _driver_batch_loop} \
                if kernel == "kernel" else loops
            for loop_name, loop in kernel_loops.items():
                timing = loop(cls.from_checkpoint(steady), events)
                key = (kernel, loop_name)
                if key not in best or timing["seconds"] < best[key]["seconds"]:
                    best[key] = timing
    # The comparison is fair only on the same events, measured the same way.
    for loop_name in ("avalanche", "driver", "batch"):
        if not np.array_equal(best["previous kernel", loop_name]["sizes"],
                              best["kernel", loop_name]["sizes"]):
            raise RuntimeError(f"{label}: the two kernels made different events")
    if not np.array_equal(best["previous kernel", "driver"]["packing_fraction"],
                          best["kernel", "driver"]["packing_fraction"], equal_nan=True):
        raise RuntimeError(f"{label}: the two packing fraction measurements differ")
    driver_batch = best["kernel", "driver batch"]
    if not (np.array_equal(driver_batch["sizes"], best["kernel", "batch"]["sizes"])
            and np.array_equal(driver_batch["packing_fraction"],
                               best["kernel", "driver"]["packing_fraction"], equal_nan=True)):
        raise RuntimeError(f"{label}: the driver's batch made other rows than its event loop")
    moves = int(best["kernel", "avalanche"]["sizes"].sum())
    results = []
    seconds: dict[tuple[str, str], float] = {}
    for kernel in kernels:
        avalanche = best[kernel, "avalanche"]["seconds"]
        overhead = max(best[kernel, "driver"]["seconds"] - avalanche, 0.0)
        batch = best[kernel, "batch"]["seconds"]
        seconds[kernel, "avalanche"], seconds[kernel, "overhead"] = avalanche, overhead
        seconds[kernel, "batch"] = batch
        results += [
            {"name": f"{label}, avalanche loop, {kernel}", "value": moves / avalanche,
             "unit": "moves/s", **detail, "moves": moves, "seconds": avalanche,
             "microseconds_per_event": 1e6 * avalanche / events,
             "loop": "LatticePile.avalanche() per event, as the driver calls it"},
            {"name": f"{label}, per-event overhead, {kernel}",
             "value": 1e6 * overhead / events, "unit": "us/event", **detail,
             "seconds": overhead, "overhead_over_avalanche": overhead / avalanche,
             "loop": "the driver's loop (comparison.runs.driver.record_event after each "
                     "avalanche: the row and the packing fraction) minus the avalanche loop"},
            {"name": f"{label}, batch avalanche loop, {kernel}", "value": moves / batch,
             "unit": "moves/s", **detail, "moves": moves, "seconds": batch,
             "microseconds_per_event": 1e6 * batch / events,
             "loop": "one LatticePile.avalanches(events) call"},
        ]
    batch = best["kernel", "batch"]["seconds"]
    in_batches = driver_batch["seconds"]
    results.append(
        {"name": f"{label}, driver loop in batches, kernel", "value": moves / in_batches,
         "unit": "moves/s", **detail, "moves": moves, "seconds": in_batches,
         "microseconds_per_event": 1e6 * in_batches / events,
         # A difference of two loops' times: within their noise it can come out below 0.
         "overhead_microseconds_per_event": 1e6 * (in_batches - batch) / events,
         "overhead_over_avalanche": (in_batches - batch) / batch,
         "loop": "the driver's loop for the lattice: LatticePile.avalanches(events, "
                 "surface_and_band=True) and comparison.runs.driver.record_events"})
    return results + _ratio_rows(label, seconds, detail)


def _ratio_rows(label: str, seconds: dict[tuple[str, str], float],
                detail: dict[str, Any]) -> list[dict]:
    """The previous kernel's seconds over the kernel's, per part of the loop.

    The per-event overhead is the difference of two loops' times, clipped at zero: once
    it is below their noise it is not resolved, and its reduction is left out rather
    than divided by zero.
    """
    rows = []
    for part, name in (("avalanche", "avalanche loop speed-up"),
                       ("overhead", "per-event overhead reduction"),
                       ("batch", "batch speed-up")):
        if seconds["kernel", part] <= 0.0:
            continue
        rows.append({"name": f"{label}, {name}", "unit": "x (cpu)",
                     "value": seconds["previous kernel", part] / seconds["kernel", part],
                     **detail, "seconds": seconds["kernel", part]})
    return rows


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
        for loop in (_avalanche_loop, _driver_loop, _batch_loop):
            loop(cls.from_checkpoint(steady), 2)
    _driver_batch_loop(LatticePile.from_checkpoint(steady), 2)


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
        cases, fall, repeats = [(600, 2000), (3_000, 1000)], (256, 64), 1
    else:
        cases, fall, repeats = [(600, 10_000), (3_000, 5_000), (10_000, 3_000)], (512, 256), 2
    results: list[dict] = []
    for model in ("A", "B"):
        for grains, events in cases:
            results.extend(_compare(model, grains, events, seed=2026, repeats=repeats))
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
