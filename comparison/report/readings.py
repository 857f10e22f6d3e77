"""The readings map: which reading of the paper's unstated rules gives which of its numbers.

A *reading* is one choice of every engine option the paper leaves open (the update
order, delta, the support gap, ...).  The map gathers the runs of grid sweeps
(``avalanches sweep --vary``), and single runs (``avalanches run``), and measures every
reading alike at each geometry of :data:`GEOMETRIES` it was run at: the paper's Fig. 1
system (L = 30, N = 340, a pile about 15 diameters tall), the same height in a wider
bin (L = 40, N = 453), a pile as tall as wide (L = 40, N = 835), and two larger piles
as tall as wide to see which agreements survive the size: L = 70 (N = 2558) and the
paper's Fig. 2 system (N = 10000, L = 140).  The paper never says how tall its piles
were; the loosening stays within the bottom ten or so diameters, so the band value
depends on the height, and the map shows each.

Measured per reading and geometry, the seeds pooled (:class:`Cell`):

* the plateau packing fraction by the common band rule (MSER-5 start,
  :func:`comparison.measure.plateau.steady_state`); over seeds the mean, with the
  larger of the propagated block errors and the seed-to-seed standard error;
* the bulk value of the last snapshot's density profile (middle half of the pile,
  :func:`comparison.measure.packing.profile_bulk`), mean and standard error over seeds;
* tau_s and tau_t of the pooled steady events, by the KS fit
  (:func:`comparison.measure.fits.fit_power_law`) and by the straight-part fit
  (:func:`comparison.measure.fits.straight_part`, exponents <= 1 allowed), each with
  its block-bootstrap error;
* the fraction of steady avalanches that reach the surface
  (:mod:`comparison.measure.surface`), with its binomial error (the size series is
  uncorrelated from event to event: integrated correlation time about 0.5 events);
* the share of the pile a typical avalanche moves (the median of distinct grains / N
  over the steady events, with a bootstrap error) and the spread of single
  avalanches' shares (interquartile range / 1.349, a robust standard deviation).

Distance to the paper (:func:`distance`), at each height: the z-scores
``z = (m - p) / sqrt(sigma_m^2 + sigma_p^2)`` of

* the plateau against 0.748 +- 0.005,
* tau_s and tau_t (straight part, the paper's reading of its log-log plots) against
  1.7 and 2.1, with the paper's error taken as half a unit of its last digit
  (:data:`comparison.paper.PAPER_EXPONENT_ERROR`),
* the Fig. 1 share at L = 30, N = 340 against 97 / 340, whose sigma_p is the spread of
  single avalanches' shares: the paper shows one avalanche, one draw from that spread;

combined as ``D = sqrt(mean z^2)`` over the terms measured.  A lattice automaton's
readings are measured the same way at the lattice bin (L = 64, N = 3686) against that
model's steady density (0.590 or 0.618 +- 0.005) and exponents (tau_s^A 1.48, tau_t^A
1.99, tau_s^B 1.34, tau_t^B 1.50), without the Fig. 1 term (:data:`TARGETS`), and
ranked among the readings of the same model.  A term *agrees* when
``|z| <= 2`` (the verdict rule of :mod:`comparison.paper`).  The readings are ranked at
the Fig. 1 height by the number of the paper's numbers they reproduce (agreeing terms,
most first), then by D.  A term not measured (a straight part that cannot be found: no
window a decade wide that a power law fits) does not agree: the paper saw one, so a
missing fit must not make a reading look closer, as it would if D alone ranked.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from comparison import paper
from comparison._common import format_value_error, json_ready
from comparison.measure.fits import fit_power_law, straight_part
from comparison.measure.packing import packing_fraction, profile_bulk
from comparison.measure.plateau import MIN_EVENTS, steady_state
from comparison.runs.io import read_json, read_run_events, read_snapshot
from comparison.runs.options import ENGINE_OPTIONS, engine_defaults
from comparison.runs.sweep import sweep_command
from engine_api import InputError

__all__ = [
    "GEOMETRIES",
    "HEIGHTS",
    "Cell",
    "Reading",
    "ReadingsMap",
    "distance",
    "readings_map",
    "write_map",
]

#: Geometry name -> (width L, grains N).  ``fig1`` is the paper's Fig. 1 system; the
#: other two are the two pile heights of the map.
GEOMETRIES: dict[str, tuple[int, int]] = {
    "fig1": (paper.FIG1_WIDTH, paper.FIG1_GRAINS),
    "shallow": (40, 453),
    "tall": (40, 835),
    "L70": (70, 2558),
    "paper": (140, paper.FIG2_GRAINS),
    "lattice": (64, 3686),
}

#: The heights the distance is computed at, with their captions.
HEIGHTS: dict[str, str] = {"shallow": "Fig. 1 height (L = 40, N = 453)",
                           "tall": "as tall as wide (L = 40, N = 835)",
                           "L70": "as tall as wide, L = 70 (N = 2558)",
                           "paper": "the paper's N = 10000 (L = 140, as tall as wide)",
                           "lattice": "the lattice bin of the report (L = 64, N = 3686)"}

#: The geometries of the table that asks whether an agreement survives the size.
SIZE_GEOMETRIES = ("tall", "L70", "paper")

@dataclass(frozen=True)
class Targets:
    """The paper's numbers an engine's readings are measured against, and where.

    ``share`` says whether the Fig. 1 share (discs only) is a term; ``heights`` are
    the geometries a distance is computed at, the first the one readings rank by.
    """

    plateau: paper.PaperValue
    tau_s: paper.PaperValue
    tau_t: paper.PaperValue
    share: bool
    heights: tuple[str, ...]


#: Engine -> its targets: the disc numbers (section "The model", Figs. 1 and 2) and those
#: of the lattice automata A and B (the section on the lattice models).
TARGETS: dict[str, Targets] = {
    "pseudo": Targets(paper.STEADY_PACKING, paper.TAU_S, paper.TAU_T, True,
                      ("shallow", "tall", "L70", "paper")),
    "lattice-a": Targets(paper.STEADY_DENSITY_A, paper.TAU_S_A, paper.TAU_T_A, False,
                         ("lattice",)),
    "lattice-b": Targets(paper.STEADY_DENSITY_B, paper.TAU_S_B, paper.TAU_T_B, False,
                         ("lattice",)),
}

#: Ranking height of the disc readings.
RANK_HEIGHT = TARGETS["pseudo"].heights[0]

#: Single avalanches' shares: interquartile range / this is a standard deviation for a
#: normal distribution, and a robust one otherwise.
_IQR_PER_SIGMA = 1.349


@dataclass(frozen=True)
class Reading:
    """One reading: an engine and the value of every option the map looks at.

    ``options`` holds every option of the engine (defaults filled in) so that the same
    reading from two sweeps is one reading; ``label`` names only the options that
    differ from the engine's defaults.
    """

    engine: str
    options: tuple[tuple[str, Any], ...]
    label: str


def _reading(engine: str, given: Mapping[str, Any]) -> Reading:
    names = [option.name for option in ENGINE_OPTIONS if engine in option.engines]
    defaults = engine_defaults(engine)
    full = {name: given.get(name, defaults.get(name)) for name in names}
    changed = [f"{name}={given[name]}" for name in sorted(given)
               if name in full and given[name] != defaults.get(name)]
    return Reading(engine=engine, options=tuple(sorted(full.items())),
                   label=", ".join(changed) if changed else "default")


@dataclass(frozen=True)
class _RunMeasure:
    plateau: float
    plateau_error: float
    reached: bool
    bulk: float
    steady: dict[str, np.ndarray]
    complete: bool = True


def _measure_run(run_dir: Path, grains: int, *, running: bool = False) -> _RunMeasure | None:
    """A run's plateau, bulk and steady events; None for a run not complete, or with
    ``running`` its events so far (a run given on its own may still be going: its last
    checkpoint's events are measured, and the cell says so)."""
    if not (run_dir / "avalanches.parquet").is_file() and not (
            running and (run_dir / "checkpoint.npz").is_file()):
        return None
    events, complete = read_run_events(run_dir)
    series = events["packing_fraction"].to_numpy(dtype=np.float64)
    if len(series) < MIN_EVENTS or not np.all(np.isfinite(series)):
        return None
    snapshots = sorted((run_dir / "snapshots").glob("event-*.npz"))
    initial = packing_fraction(read_snapshot(snapshots[0]))
    state = steady_state(series, grains, initial=initial)
    kept = events.iloc[state.start_event:]
    return _RunMeasure(
        plateau=state.mean, plateau_error=state.error, reached=state.reached,
        bulk=float(profile_bulk(read_snapshot(snapshots[-1]))),
        steady={name: kept[name].to_numpy(dtype=np.int64)
                for name in ("size", "lifetime", "grains", "reached_surface")},
        complete=complete)


@dataclass(frozen=True)
class Cell:
    """What one reading measures at one geometry (module docstring), seeds pooled.

    Every measured quantity is a ``(value, error)`` pair (None where not measured).
    """

    geometry: str
    width: int
    grains: int
    seeds: int
    steady_events: int
    plateau_reached: int
    plateau: tuple[float, float | None]
    bulk: tuple[float, float | None]
    tau_s_ks: tuple[float, float] | None
    tau_t_ks: tuple[float, float] | None
    tau_s_straight: tuple[float, float] | None
    tau_t_straight: tuple[float, float] | None
    tau_s_window: tuple[float, float] | None
    surface: tuple[float, float] | None
    share: tuple[float, float]
    share_spread: float
    runs: tuple[str, ...] = field(repr=False)
    #: Runs measured to their end; the others (given as run folders while still going)
    #: by their events so far.
    complete_runs: int | None = None

    def to_dict(self) -> dict[str, Any]:
        return json_ready({name: getattr(self, name) for name in self.__dataclass_fields__})


def _seed_mean(values: list[float], errors: list[float] | None = None
               ) -> tuple[float, float | None]:
    mean = float(np.mean(values))
    spread = float(np.std(values, ddof=1) / math.sqrt(len(values))) if len(values) > 1 else None
    if errors is None:
        return mean, spread
    propagated = float(math.sqrt(sum(e * e for e in errors)) / len(errors))
    return mean, propagated if spread is None else max(propagated, spread)


def _ks(values: np.ndarray, bootstrap: int, rng: np.random.Generator):
    positive = values[values > 0]
    try:
        fit = fit_power_law(positive, discrete=True, bootstrap=bootstrap, rng=rng)
    except ValueError:
        return None
    error = fit.correlated_error if fit.correlated_error is not None else fit.alpha_error
    return float(fit.alpha), float(error)


def _straight(values: np.ndarray, bootstrap: int, rng: np.random.Generator):
    positive = values[values > 0]
    try:
        part = straight_part(positive, bootstrap=bootstrap, rng=rng)
    except ValueError:
        return None, None
    if part.fit is None:
        return None, None
    fit = part.fit
    return (float(fit.alpha), float(fit.correlated_error)), (float(fit.xmin), float(fit.xmax))


def _median_with_error(values: np.ndarray, bootstrap: int, rng: np.random.Generator
                       ) -> tuple[float, float]:
    median = float(np.median(values))
    resampled = [np.median(rng.choice(values, values.size)) for _ in range(max(bootstrap, 2))]
    return median, float(np.std(resampled, ddof=1))


def _cell(geometry: str, runs: list[tuple[str, _RunMeasure]], *, bootstrap: int,
          rng: np.random.Generator) -> Cell:
    width, grains = GEOMETRIES[geometry]
    measures = [measure for _, measure in runs]
    pooled = {name: np.concatenate([m.steady[name] for m in measures])
              for name in measures[0].steady}
    straight_s, window = _straight(pooled["size"], bootstrap, rng)
    straight_t, _ = _straight(pooled["lifetime"], bootstrap, rng)
    surface = pooled["reached_surface"]
    surface = surface[surface >= 0]
    surface_fraction = None
    if surface.size:
        p = float(surface.mean())
        surface_fraction = (p, math.sqrt(max(p * (1 - p), 0.0) / surface.size))
    shares = pooled["grains"] / grains
    quartiles = np.percentile(shares, [25, 75])
    return Cell(
        geometry=geometry, width=width, grains=grains, seeds=len(runs),
        steady_events=int(pooled["size"].size),
        plateau_reached=sum(m.reached for m in measures),
        plateau=_seed_mean([m.plateau for m in measures], [m.plateau_error for m in measures]),
        bulk=_seed_mean([m.bulk for m in measures]),
        tau_s_ks=_ks(pooled["size"], bootstrap, rng),
        tau_t_ks=_ks(pooled["lifetime"], bootstrap, rng),
        tau_s_straight=straight_s, tau_t_straight=straight_t, tau_s_window=window,
        surface=surface_fraction,
        share=_median_with_error(shares, bootstrap, rng),
        share_spread=float((quartiles[1] - quartiles[0]) / _IQR_PER_SIGMA),
        runs=tuple(path for path, _ in runs),
        complete_runs=sum(m.complete for m in measures))


def _z(measured: tuple[float, float | None] | None, value: float, error: float) -> float | None:
    if measured is None or measured[1] is None:
        return None
    combined = math.hypot(measured[1], error)
    # A zero combined error is an unknown one, not an infinitely sharp one.
    return None if combined == 0.0 else (measured[0] - value) / combined


def distance(cells: Mapping[str, Cell], height: str, engine: str = "pseudo") -> dict[str, Any]:
    """The distance of a reading of ``engine`` to the paper at one height (module
    docstring).

    Returns ``{"D": float or None, "terms": int, "z": {quantity: z or None}}``.
    """
    targets = TARGETS[engine]
    cell = cells.get(height)
    fig1 = cells.get("fig1")
    z: dict[str, float | None] = {"plateau": None, "tau_s": None, "tau_t": None}
    if targets.share:
        z["share"] = None
    if cell is not None:
        z["plateau"] = _z(cell.plateau, targets.plateau.value, targets.plateau.verdict_error)
        z["tau_s"] = _z(cell.tau_s_straight, targets.tau_s.value, targets.tau_s.verdict_error)
        z["tau_t"] = _z(cell.tau_t_straight, targets.tau_t.value, targets.tau_t.verdict_error)
    if cell is None:
        # No distance at a height the reading was not run at, whatever fig1 says.
        return {"D": None, "terms": 0, "agree": [], "z": z}
    if targets.share and fig1 is not None:
        z["share"] = _z(fig1.share, paper.FIG1_DISPLACED / paper.FIG1_GRAINS, fig1.share_spread)
    known = [value for value in z.values() if value is not None]
    d = float(math.sqrt(np.mean(np.square(known)))) if known else None
    agree = sorted(name for name, value in z.items() if value is not None and abs(value) <= 2)
    return {"D": d, "terms": len(known), "agree": agree, "z": z}


@dataclass(frozen=True)
class ReadingsMap:
    """Every reading found in the sweeps, its cells and its distances, ranked."""

    sweeps: tuple[dict[str, Any], ...]
    entries: tuple[dict[str, Any], ...]
    ignored_runs: int

    def to_dict(self) -> dict[str, Any]:
        return json_ready({
            "schema": "internal-avalanches/readings", "schema_version": 1,
            "geometries": {name: {"width": w, "grains": n} for name, (w, n) in GEOMETRIES.items()},
            "heights": HEIGHTS,
            "rank_height": (TARGETS[self.entries[0]["engine"]].heights[0] if self.entries
                            else RANK_HEIGHT),
            "rank_heights": {engine: t.heights[0] for engine, t in TARGETS.items()},
            "paper": {"plateau": [paper.STEADY_PACKING.value, paper.STEADY_PACKING.verdict_error],
                      "tau_s": [paper.TAU_S.value, paper.TAU_S.verdict_error],
                      "tau_t": [paper.TAU_T.value, paper.TAU_T.verdict_error],
                      "share": paper.FIG1_DISPLACED / paper.FIG1_GRAINS},
            "distance_rule": "D = sqrt(mean z^2), z = (m - p) / sqrt(sigma_m^2 + sigma_p^2) "
                             "over plateau, tau_s and tau_t (straight part) at the height "
                             "and the Fig. 1 share (sigma_p = single avalanches' spread)",
            "sweeps": list(self.sweeps), "ignored_runs": self.ignored_runs,
            "readings": list(self.entries)})


def _rank_key(entry: dict[str, Any]) -> tuple:
    """Readings of one engine together (in the order of :data:`TARGETS`), then by the
    number of agreeing terms at its rank height, then by D."""
    engine = entry.get("engine", "pseudo")
    found = entry["distance"][TARGETS[engine].heights[0]]
    return (list(TARGETS).index(engine), -len(found["agree"]), found["D"] is None,
            found["D"] or 0.0, entry["label"])


def _as_sweep(folder: Path) -> dict[str, Any]:
    """The record of a sweep folder, or of a run folder as a sweep of that one run (its
    ``command`` the run's own)."""
    if (folder / "sweep.json").is_file():
        return read_json(folder / "sweep.json")
    if (folder / "run.json").is_file():
        record = read_json(folder / "run.json")
        request = record.get("request")
        if not isinstance(request, Mapping) or "engine" not in request:
            raise InputError(f"{folder}: run.json records no request (not a run folder)")
        return {"request": {"engine": request["engine"],
                            "options": dict(request.get("options", {}))},
                "command": record.get("command"),
                "runs": [{"width": request["width"], "grains": request["grains"],
                          "path": "."}]}
    raise InputError(f"{folder}: not a sweep or run folder (no sweep.json or run.json)")


def readings_map(sweeps: Sequence[str | os.PathLike[str]], *, bootstrap: int = 100,
                 rng: Any = 0) -> ReadingsMap:
    """Measure every reading of the given grid (or plain) sweep folders and run folders.

    Runs at a (width, grains) not in :data:`GEOMETRIES`, and runs not complete, are
    left out (counted in ``ignored_runs``).  Reading k draws its bootstraps from child k
    of ``rng``, in the order the readings are first met.

    Raises
    ------
    InputError
        If a path is neither a sweep nor a run folder, or no run is at a map geometry.
    """
    if not sweeps:
        raise InputError("give at least one sweep or run folder")
    folders = [Path(path) for path in sweeps]
    recorded = [_as_sweep(folder) for folder in folders]
    by_geometry = {size: name for name, size in GEOMETRIES.items()}
    found: dict[Reading, dict[str, list[tuple[str, _RunMeasure]]]] = {}
    sources: dict[Reading, set[str]] = {}
    ignored = 0
    for folder, record in zip(folders, recorded, strict=True):
        request = record["request"]
        if request["engine"] not in TARGETS:
            raise InputError(f"{folder}: the readings map measures {', '.join(TARGETS)}; "
                             f"this is a {request['engine']} folder")
        for item in record["runs"]:
            geometry = by_geometry.get((item["width"], item["grains"]))
            measure = None
            if geometry is not None:
                measure = _measure_run(folder / item["path"], item["grains"],
                                       running=item["path"] == ".")
            if measure is None:
                ignored += 1
                continue
            reading = _reading(request["engine"],
                               {**request["options"], **item.get("combination", {})})
            name = folder.name if item["path"] == "." else f"{folder.name}/{item['path']}"
            found.setdefault(reading, {}).setdefault(geometry, []).append((name, measure))
            sources.setdefault(reading, set()).add(folder.name)
    if not found:
        raise InputError("no complete run of these sweeps is at a map geometry "
                         f"({', '.join(f'L = {w}, N = {n}' for w, n in GEOMETRIES.values())})")
    generators = np.random.default_rng(rng).spawn(len(found))
    entries = []
    for (reading, geometries), generator in zip(found.items(), generators, strict=True):
        cells = {name: _cell(name, runs, bootstrap=bootstrap, rng=generator)
                 for name, runs in sorted(geometries.items())}
        entries.append({"label": reading.label, "engine": reading.engine,
                        "options": dict(reading.options), "sweeps": sorted(sources[reading]),
                        "cells": {name: cell.to_dict() for name, cell in cells.items()},
                        "distance": {height: distance(cells, height, reading.engine)
                                     for height in TARGETS[reading.engine].heights}})
    entries.sort(key=_rank_key)
    ranks: dict[str, int] = {}
    for entry in entries:
        # A reading not run at its engine's rank height has no rank (None).
        if TARGETS[entry["engine"]].heights[0] not in entry["cells"]:
            entry["rank"] = None
            continue
        ranks[entry["engine"]] = ranks.get(entry["engine"], 0) + 1
        entry["rank"] = ranks[entry["engine"]]
    sweep_records = tuple({"name": folder.name,
                           "command": record.get("command")
                           or sweep_command(record["request"], folder.name)}
                          for folder, record in zip(folders, recorded, strict=True))
    return ReadingsMap(sweeps=sweep_records, entries=tuple(entries), ignored_runs=ignored)


# ----------------------------------------------------------------------------- writing


def _pair(value: Any, digits: int = 4) -> str:
    if value is None:
        return "-"
    mean, error = value
    if error is None:
        return f"{mean:.{digits}f} (no error)"
    return format_value_error(mean, error)


def _d(entry: dict[str, Any], height: str) -> str:
    found = entry["distance"][height]
    if found["D"] is None:
        return "-"
    agree = ", ".join(found["agree"]) or "none"
    return f"{found['D']:.2f} ({found['terms']}; agree: {agree})"


def _cell_of(entry: dict[str, Any], geometry: str) -> dict[str, Any] | None:
    return entry["cells"].get(geometry)


def _field(entry: dict[str, Any], geometry: str, name: str) -> str:
    cell = _cell_of(entry, geometry)
    return "-" if cell is None else _pair(cell[name])


def _varied_grid(sweeps_request: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The request of the grid sweep with the most combinations, or None."""
    grids = [(math.prod(len(values) for values in r["vary"].values()), r)
             for r in sweeps_request if r.get("vary")]
    if not grids:
        return None
    return max(grids, key=lambda pair: pair[0])[1]


def _lookup(entries: list[dict[str, Any]], engine: str, given: Mapping[str, Any]
            ) -> dict[str, Any] | None:
    """The entry of the reading ``given`` (every other option at the engine's default)."""
    wanted = dict(_reading(engine, given).options)
    for entry in entries:
        if entry["engine"] == engine and entry["options"] == wanted:
            return entry
    return None


def _value(entry: dict[str, Any] | None, geometry: str, name: str) -> float:
    if entry is None:
        return math.nan
    cell = entry["cells"].get(geometry)
    if cell is None or cell[name] is None:
        return math.nan
    return float(cell[name][0])


#: The quantities of the heat maps per engine: (cell name, geometry, caption); the
#: first one picks the two options on the axes.
_LATTICE_HEAT = (("plateau", "lattice", "steady density (L = 64)"),
                 ("tau_s_straight", "lattice", "tau_s, straight part (L = 64)"),
                 ("tau_t_straight", "lattice", "tau_t, straight part (L = 64)"))
HEAT_QUANTITIES = {
    "pseudo": (("plateau", "shallow", "plateau packing fraction (Fig. 1 height)"),
               ("tau_s_straight", "shallow", "tau_s, straight part (Fig. 1 height)"),
               ("share", "fig1", "median share of the pile moved (L = 30, N = 340)")),
    "lattice-a": _LATTICE_HEAT,
    "lattice-b": _LATTICE_HEAT,
}


def _strongest_pair(vary: Mapping[str, list[Any]], base: Mapping[str, Any],
                    entries: list[dict[str, Any]], engine: str, geometry: str = "shallow"
                    ) -> tuple[str, str] | None:
    """The two varied options whose values move the plateau at ``geometry`` most: for
    each, the range of the plateau over its values, the others at ``base``."""
    varied = [name for name in sorted(vary) if len(vary[name]) > 1]
    if len(varied) < 2:
        return None
    effect = {}
    for name in varied:
        values = [_value(_lookup(entries, engine, {**base, name: v}), geometry, "plateau")
                  for v in vary[name]]
        finite = [v for v in values if math.isfinite(v)]
        effect[name] = max(finite) - min(finite) if len(finite) > 1 else 0.0
    first, second = sorted(varied, key=lambda n: -effect[n])[:2]
    return first, second


def _heat_maps(result: ReadingsMap, grid: dict[str, Any], out: Path) -> list[str]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    entries = list(result.entries)
    vary = grid["vary"]
    engine = grid["engine"]
    defaults = engine_defaults(engine)
    # Options not on the axes sit at the engine default when the grid has it, else at
    # the grid's first value.
    base = {name: (defaults.get(name) if defaults.get(name) in values else values[0])
            for name, values in vary.items()}
    base.update(grid["options"])
    quantities = HEAT_QUANTITIES[engine]
    if not any(entry["engine"] == engine and quantities[0][1] in entry["cells"]
               for entry in entries):
        return []  # the grid was not run where its heat maps look
    pair = _strongest_pair(vary, base, entries, engine, quantities[0][1])
    if pair is None:
        return []
    rows_name, cols_name = pair
    fixed = {k: v for k, v in base.items() if k not in pair}
    figure = Figure(figsize=(4.2 * len(quantities), 3.8))
    FigureCanvasAgg(figure)
    for k, (name, geometry, caption) in enumerate(quantities):
        ax = figure.add_subplot(1, len(quantities), k + 1)
        grid_values = np.array([[_value(_lookup(entries, engine,
                                                {**fixed, rows_name: r, cols_name: c}),
                                        geometry, name)
                                 for c in vary[cols_name]] for r in vary[rows_name]])
        image = ax.imshow(grid_values, origin="lower", cmap="viridis", aspect="auto")
        for (i, j), value in np.ndenumerate(grid_values):
            if math.isfinite(value):
                ax.text(j, i, f"{value:.3f}", ha="center", va="center", fontsize=8,
                        bbox={"facecolor": "white", "alpha": 0.7, "linewidth": 0})
        ax.set_xticks(range(len(vary[cols_name])), [str(v) for v in vary[cols_name]])
        ax.set_yticks(range(len(vary[rows_name])), [str(v) for v in vary[rows_name]])
        ax.set_xlabel(cols_name)
        ax.set_ylabel(rows_name)
        ax.set_title(caption, fontsize=9)
        figure.colorbar(image, ax=ax, shrink=0.8)
    figure.tight_layout()
    path = out / ("heatmaps.png" if engine == "pseudo" else f"heatmaps-{engine}.png")
    figure.savefig(path, dpi=110)
    fixed_text = ", ".join(f"{k}={v}" for k, v in sorted(fixed.items())) or "none"
    return [f"![heat maps, {engine}]({path.name})", "",
            f"{engine}: heat maps over `{rows_name}` and `{cols_name}` (the two options of "
            f"the largest grid that move the plateau at {HEIGHTS[quantities[0][1]]} most), "
            f"the other options at {fixed_text}; blank cells were not measured.", ""]


def _scatter(result: ReadingsMap, out: Path) -> list[str]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not any(entry["engine"] == "pseudo" and ("shallow" in entry["cells"]
                                                 or "tall" in entry["cells"])
               for entry in result.entries):
        return []  # the plane is the disc numbers' at the map's two heights
    figure = Figure(figsize=(6.5, 5.0))
    FigureCanvasAgg(figure)
    ax = figure.add_subplot(1, 1, 1)
    for geometry, marker, caption in (("shallow", "o", HEIGHTS["shallow"]),
                                      ("tall", "s", HEIGHTS["tall"])):
        xs, ys, xe, ye = [], [], [], []
        for entry in result.entries:
            cell = entry["cells"].get(geometry)
            if cell is None or cell["tau_s_straight"] is None:
                continue
            xs.append(cell["plateau"][0])
            xe.append(cell["plateau"][1] or 0.0)
            ys.append(cell["tau_s_straight"][0])
            ye.append(cell["tau_s_straight"][1])
        if xs:
            ax.errorbar(xs, ys, xerr=xe, yerr=ye, fmt=marker, ms=4, alpha=0.7, label=caption)
    ax.errorbar([paper.STEADY_PACKING.value], [paper.TAU_S.value],
                xerr=[paper.STEADY_PACKING.verdict_error], yerr=[paper.TAU_S.verdict_error],
                fmt="*", ms=14, color="crimson", label="paper (Manna & Khakhar 1998)")
    ax.set_xlabel("plateau packing fraction (common band)")
    ax.set_ylabel("tau_s (straight part)")
    ax.legend(fontsize=8)
    figure.tight_layout()
    path = out / "scatter.png"
    figure.savefig(path, dpi=110)
    return [f"![readings in the (plateau, tau_s) plane]({path.name})", "",
            "Every reading in the (plateau, tau_s) plane at the two heights, with the paper's "
            "point; error bars are one combined standard error.", ""]


def _window_text(cell: dict[str, Any]) -> str:
    """The sizes of the straight part of D(s), in brackets, or nothing."""
    window = cell["tau_s_window"]
    return "" if window is None else f" (s {window[0]:.0f}-{window[1]:.0f})"


def _lattice_tables(result: ReadingsMap) -> list[str]:
    """One ranking table per lattice automaton, at the lattice bin."""
    lines: list[str] = []
    for engine in ("lattice-a", "lattice-b"):
        entries = [entry for entry in result.entries if entry["engine"] == engine]
        if not entries:
            continue
        targets = TARGETS[engine]
        lines += ["", f"## {engine}", "",
                  f"Against the paper's steady density {targets.plateau}, tau_s "
                  f"{targets.tau_s} and tau_t {targets.tau_t}, at "
                  f"{HEIGHTS['lattice']}.", "",
                  "| rank | reading | D (terms; agree) | seeds, steady events | plateau | "
                  "bulk (profile) | tau_s straight (window) | tau_s KS | tau_t straight | "
                  "tau_t KS | reach surface |", "|---|---|---|---|---|---|---|---|---|---|---|"]
        for entry in entries:
            cell = entry["cells"].get("lattice")
            if cell is None:
                continue
            lines.append(" | ".join([
                f"| {entry['rank']}", f"`{entry['label']}`", _d(entry, "lattice"),
                f"{cell['seeds']}, {cell['steady_events']}", _pair(cell["plateau"]),
                _pair(cell["bulk"]), _pair(cell["tau_s_straight"]) + _window_text(cell),
                _pair(cell["tau_s_ks"]), _pair(cell["tau_t_straight"]),
                _pair(cell["tau_t_ks"]), _pair(cell["surface"])]) + " |")
    return lines


def _rank_text(entry: dict[str, Any]) -> str:
    return "-" if entry["rank"] is None else str(entry["rank"])


def _seeds_text(cell: dict[str, Any]) -> str:
    complete = cell.get("complete_runs")
    if complete is None or complete == cell["seeds"]:
        return f"{cell['seeds']}, {cell['steady_events']}"
    return f"{cell['seeds']} ({complete} complete), {cell['steady_events']}"


def _size_table(result: ReadingsMap) -> list[str]:
    """Rows of the readings run in a larger pile: which agreements survive the size."""
    larger = [entry for entry in result.entries if entry["engine"] == "pseudo"
              and any(name in entry["cells"] for name in SIZE_GEOMETRIES[1:])]
    if not larger:
        return []
    lines = ["", "## Which agreements survive the size", "",
             "The readings also run in piles as tall as wide at L = 70 and at the paper's "
             "N = 10000 (its Fig. 2 system): per geometry the plateau, tau_s and tau_t by "
             "the straight part (pooled steady events), and D with the terms that agree (the "
             "Fig. 1 share is that of L = 30 at every size).  A run given on its own while "
             "still going is measured by its events so far (seeds column: runs, of which "
             "complete).", "",
             "| rank | reading | geometry | seeds, steady events | plateau | tau_s straight "
             "(window) | tau_t straight | D (terms; agree) |", "|---|---|---|---|---|---|---|---|"]
    for entry in larger:
        for geometry in SIZE_GEOMETRIES:
            cell = entry["cells"].get(geometry)
            if cell is None:
                continue
            lines.append(" | ".join([
                f"| {_rank_text(entry)}", f"`{entry['label']}`", HEIGHTS[geometry],
                _seeds_text(cell), _pair(cell["plateau"]),
                _pair(cell["tau_s_straight"]) + _window_text(cell),
                _pair(cell["tau_t_straight"]),
                _d(entry, geometry)]) + " |")
    return lines


def format_markdown(result: ReadingsMap, *, command: str, figures: list[str]) -> str:
    """``map.md``: the ranking table, the commands, the figures."""
    lines = ["# The readings map", "",
             "Which reading of the paper's unstated rules gives which of its numbers "
             "(module `comparison.report.readings` states every rule).  Made by", "",
             f"    {command}", "",
             "from the sweep and run folders made by (run in one working folder):", ""]
    for sweep in result.sweeps:
        lines += [f"    {sweep['command']}", ""]
    lines += [f"Runs left out (not complete, or at another geometry): {result.ignored_runs}.",
              "",
              "D is the distance to the paper (root mean square of the z-scores of the plateau, "
              "tau_s and tau_t by the straight part at that height, and, for the discs, the "
              "Fig. 1 share; in brackets the number of terms measured (a missing one is a "
              "fit that found no straight part), and those that agree, |z| <= 2).  Readings "
              "of one engine are ranked at its first height by the number of agreeing "
              "terms, then by D.", ""]
    discs = [entry for entry in result.entries if entry["engine"] == "pseudo"]
    # The first table is of the map's own heights; readings run only in the larger piles
    # are in the size table alone.
    mapped = [entry for entry in discs
              if any(name in entry["cells"] for name in ("fig1", "shallow", "tall"))]
    if mapped:
        lines += ["| rank | reading | D, Fig. 1 height | D, tall | plateau, Fig. 1 height | "
                  "plateau, tall | bulk (profile), tall | tau_s straight | tau_s KS | "
                  "tau_t straight | tau_t KS | reach surface | Fig. 1 share |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for entry in mapped:
        lines.append(" | ".join([
            f"| {_rank_text(entry)}", f"`{entry['label']}`", _d(entry, "shallow"),
            _d(entry, "tall"),
            _field(entry, "shallow", "plateau"), _field(entry, "tall", "plateau"),
            _field(entry, "tall", "bulk"), _field(entry, "shallow", "tau_s_straight"),
            _field(entry, "shallow", "tau_s_ks"), _field(entry, "shallow", "tau_t_straight"),
            _field(entry, "shallow", "tau_t_ks"), _field(entry, "shallow", "surface"),
            _field(entry, "fig1", "share")]) + " |")
    lines += _lattice_tables(result)
    lines += _size_table(result)
    fig1_share = paper.FIG1_DISPLACED / paper.FIG1_GRAINS
    if discs:
        lines += ["", f"Paper (discs): plateau {paper.STEADY_PACKING}, tau_s {paper.TAU_S}, "
                  f"tau_t {paper.TAU_T}, Fig. 1 share {paper.FIG1_DISPLACED}/"
                  f"{paper.FIG1_GRAINS} = {fig1_share:.3f}."
                  + ("  In the first table the exponents and the surface fraction are those "
                     "at the Fig. 1 height." if mapped else "")]
    lines += ["", f"Exponents quoted as approximate carry +- {paper.PAPER_EXPONENT_ERROR} "
              "(half a unit of their last digit); map.json has every cell at every "
              "geometry.", ""]
    lines += figures
    return "\n".join(lines) + "\n"


def write_map(sweeps: Sequence[str | os.PathLike[str]], out: str | os.PathLike[str], *,
              bootstrap: int = 100, rng: int = 0) -> Path:
    """Measure the sweeps and write ``map.json``, ``map.md`` and the figures into ``out``."""
    result = readings_map(sweeps, bootstrap=bootstrap, rng=rng)
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    requests = [_as_sweep(Path(path))["request"] for path in sweeps]
    figures = _scatter(result, folder)
    for engine in reversed(TARGETS):
        grid = _varied_grid([r for r in requests if r["engine"] == engine])
        if grid is not None:
            figures = _heat_maps(result, grid, folder) + figures
    names = " ".join(Path(path).name for path in sweeps)
    command = f"avalanches readings {names} --bootstrap {bootstrap} --seed {rng} --out {folder.name}"
    (folder / "map.json").write_text(json.dumps({**result.to_dict(), "command": command},
                                                indent=2, sort_keys=True) + "\n")
    (folder / "map.md").write_text(format_markdown(result, command=command, figures=figures))
    return folder


# ----------------------------------------------------------------------------- heights


def _pile_height(snapshot) -> float:
    """Mean height of the top surface, in diameters."""
    from comparison.measure.packing import surface_heights

    return float(np.mean(surface_heights(snapshot)) / (2.0 * snapshot.radius))


def plateau_by_size(sweeps: Sequence[str | os.PathLike[str]]) -> list[dict[str, Any]]:
    """The plateau of every reading at every (L, N) of the sweeps, any geometry.

    One row per reading and size: the reading's label, L, N, the initial pile height in
    diameters (mean top surface of the deposits), the plateau (mean over seeds, with the
    larger of the propagated and the seed-to-seed error) and the profile bulk of the
    last snapshots; for the plateau's dependence on pile height at a fixed L and on L at
    a fixed height.
    """
    rows: dict[tuple[Reading, int, int], list[tuple[_RunMeasure, float]]] = {}
    for path in sweeps:
        folder = Path(path)
        record = _as_sweep(folder)
        request = record["request"]
        for item in record["runs"]:
            run_dir = folder / item["path"]
            measure = _measure_run(run_dir, item["grains"])
            if measure is None:
                continue
            reading = _reading(request["engine"],
                               {**request["options"], **item.get("combination", {})})
            first = min((run_dir / "snapshots").glob("event-*.npz"))
            rows.setdefault((reading, item["width"], item["grains"]), []).append(
                (measure, _pile_height(read_snapshot(first))))
    out = []
    for (reading, width, grains), found in sorted(
            rows.items(), key=lambda kv: (kv[0][0].label, kv[0][1], kv[0][2])):
        measures = [m for m, _ in found]
        out.append({"reading": reading.label, "width": width, "grains": grains,
                    "seeds": len(found), "height": float(np.mean([h for _, h in found])),
                    "plateau": _seed_mean([m.plateau for m in measures],
                                          [m.plateau_error for m in measures]),
                    "bulk": _seed_mean([m.bulk for m in measures])})
    return out


def write_heights(sweeps: Sequence[str | os.PathLike[str]], out: str | os.PathLike[str]
                  ) -> Path:
    """``heights.md``/``heights.json`` and ``heights.png``: :func:`plateau_by_size` as a
    table and as the plateau against pile height (one line per reading and width)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = plateau_by_size(sweeps)
    if not rows:
        raise InputError("no complete run in these sweeps")
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    figure = Figure(figsize=(11.0, 4.5))
    FigureCanvasAgg(figure)
    by_height = figure.add_subplot(1, 2, 1)
    by_width = figure.add_subplot(1, 2, 2)
    readings = sorted({row["reading"] for row in rows})
    widths = sorted({row["width"] for row in rows})
    # The wide bin at several heights, and the Fig. 1 height at several widths.
    wide = max(widths, key=lambda w: sum(row["width"] == w for row in rows))
    for reading in readings:
        mine = [row for row in rows if row["reading"] == reading]
        tall_series = sorted((r["height"], r["plateau"]) for r in mine if r["width"] == wide)
        if len(tall_series) > 1:
            by_height.errorbar([h for h, _ in tall_series], [p[0] for _, p in tall_series],
                               yerr=[p[1] or 0.0 for _, p in tall_series], marker="o",
                               capsize=2, label=reading)
        shallow = sorted((r["width"], r["plateau"]) for r in mine
                         if abs(r["grains"] - r["width"] * paper.FIG1_GRAINS / paper.FIG1_WIDTH)
                         <= 1)
        if len(shallow) > 1:
            by_width.errorbar([w for w, _ in shallow], [p[0] for _, p in shallow],
                              yerr=[p[1] or 0.0 for _, p in shallow], marker="s", capsize=2,
                              label=reading)
    for ax in (by_height, by_width):
        ax.axhspan(paper.STEADY_PACKING.value - paper.STEADY_PACKING.error,
                   paper.STEADY_PACKING.value + paper.STEADY_PACKING.error, color="crimson",
                   alpha=0.15, label="paper 0.748 +- 0.005")
        ax.set_ylabel("plateau packing fraction (common band)")
        ax.legend(fontsize=7)
    by_height.set_xlabel(f"initial pile height (diameters), L = {wide}")
    by_width.set_xscale("log")
    by_width.set_xlabel("width L (cells), N = 340 L / 30 (the Fig. 1 height)")
    figure.tight_layout()
    figure.savefig(folder / "heights.png", dpi=110)
    names = " ".join(Path(path).name for path in sweeps)
    command = f"avalanches readings --heights {names} --out {folder.name}"
    lines = ["# The plateau against pile height and width", "", "Made by", "",
             f"    {command}", "", "from the sweeps made by (run in one working folder):", ""]
    for path in sweeps:
        request = read_json(Path(path) / "sweep.json")["request"]
        lines += [f"    {sweep_command(request, Path(path).name)}", ""]
    lines += ["![plateau against height and width](heights.png)", "",
              "| reading | L | N | height (d) | seeds | plateau | bulk (profile) |",
              "|---|---|---|---|---|---|---|"]
    for row in rows:
        lines.append(f"| `{row['reading']}` | {row['width']} | {row['grains']} | "
                     f"{row['height']:.1f} | {row['seeds']} | {_pair(row['plateau'])} | "
                     f"{_pair(row['bulk'])} |")
    (folder / "heights.md").write_text("\n".join(lines) + "\n")
    (folder / "heights.json").write_text(json.dumps(
        json_ready({"command": command, "rows": rows}), indent=2, sort_keys=True) + "\n")
    return folder
