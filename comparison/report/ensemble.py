"""Ensemble analysis of a sweep folder: errors over seeds, pooled fits, finite-size scaling.

A sweep (:mod:`comparison.runs.sweep`) holds independent runs at several bin widths
L.  For each L this module measures, from the complete runs:

* the packing fraction of the deposit and of the steady state, each as the mean
  over seeds +- its standard error ``std(ddof=1) / sqrt(n_seeds)`` (the plateau of
  each run by :func:`comparison.measure.plateau.steady_state`: MSER-5 start, block
  errors), and the number of avalanches per grain the transient took;
* the exponents ``tau_s`` (avalanche size s, total grain moves) and ``tau_t``
  (lifetime t, time steps with a move) of ``D(s) ~ s^-tau_s`` and
  ``D(t) ~ t^-tau_t`` (paper: tau_s ~ 1.7, tau_t ~ 2.1 for the discs), fitted on
  each run's steady events by :func:`comparison.measure.fits.fit_power_law` (discrete
  maximum likelihood, xmin by the KS distance; zero-size events left out), as
  mean over seeds +- standard error;
* the *pooled* fit: one fit of the steady events of all seeds together, with
  its Fisher and bootstrap errors.

Over the widths, the finite-size-scaling estimates: the moment analysis
``<s^q> ~ L^{D (q + 1 - tau)}`` of :func:`comparison.measure.scaling.moment_analysis`
on the pooled steady events of each width (bootstrap errors), for sizes and for
lifetimes, and the data collapse ``D(s, L) s^tau`` against ``s / L^D``
(:func:`plot_ensemble_collapse`).

Seeds are independent (``comparison.runs.sweep`` spawns one ``SeedSequence`` child
per run), so the scatter over seeds is an honest error of the per-size means.
Bootstraps draw from ``rng`` (default 0): the same sweep always gives the same
numbers.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from comparison._common import format_value_error
from comparison.measure.fits import fit_power_law
from comparison.measure.packing import packing_fraction
from comparison.measure.plateau import MIN_EVENTS, steady_state
from comparison.measure.scaling import collapse, moment_analysis
from comparison.runs.io import read_events, read_json, read_snapshot
from engine_api import InputError

__all__ = [
    "Combination",
    "EnsembleAnalysis",
    "Estimate",
    "GridAnalysis",
    "SizeEnsemble",
    "analyze_grid",
    "analyze_sweep",
    "format_grid",
    "format_text",
    "is_grid_sweep",
    "is_sweep",
    "plot_ensemble_collapse",
]

#: The columns fitted, by the name of their exponent.
QUANTITIES = {"tau_s": "size", "tau_t": "lifetime"}


def _finite_or_none(value: Any) -> Any:
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    return value


@dataclass(frozen=True)
class Estimate:
    """Mean over seeds of a per-run value, with its standard error.

    Attributes
    ----------
    mean : float
        Mean over the runs that have a value (NaN if none).
    error : float
        ``std(ddof=1) / sqrt(n)``; NaN for fewer than two values.
    n : int
        Runs that have a value.
    values : tuple of float
        The per-run values, in seed order (NaN where a run has none).
    """

    mean: float
    error: float
    n: int
    values: tuple[float, ...]

    @classmethod
    def of(cls, values: list[float]) -> Estimate:
        data = np.asarray(values, dtype=np.float64)
        kept = data[np.isfinite(data)]
        mean = float(kept.mean()) if len(kept) else math.nan
        error = float(kept.std(ddof=1) / math.sqrt(len(kept))) if len(kept) > 1 else math.nan
        return cls(mean=mean, error=error, n=len(kept), values=tuple(float(v) for v in data))

    def to_dict(self) -> dict[str, Any]:
        return {"mean": _finite_or_none(self.mean), "error": _finite_or_none(self.error),
                "n": self.n, "values": [_finite_or_none(v) for v in self.values]}


@dataclass(frozen=True)
class SizeEnsemble:
    """Everything measured at one bin width of a sweep.

    Attributes
    ----------
    width : int
        Bin width L in cells.
    grains : int
        Grains N per run.
    events : int
        Events per run.
    runs : int
        Complete runs analysed (seeds).
    missing : int
        Runs of this width not complete (not analysed).
    packing_initial : Estimate
        Packing fraction of the deposit (first snapshot).
    packing_steady : Estimate
        Plateau packing fraction.
    plateau_start : Estimate
        Avalanches per grain before the plateau (MSER-5 start / N).
    plateau_reached : int
        Runs whose plateau start lies inside the MSER search range.
    tau_s, tau_t : Estimate
        Per-run exponents over seeds.
    pooled_tau_s, pooled_tau_t : dict
        :class:`comparison.measure.fits.PowerLawFit` fields of the fit of all seeds' steady
        events, plus ``zeros`` and ``error`` (null, or why there is no fit).
    notes : tuple of str
        Why a run has no plateau or no fit.
    """

    width: int
    grains: int
    events: int
    runs: int
    missing: int
    packing_initial: Estimate
    packing_steady: Estimate
    plateau_start: Estimate
    plateau_reached: int
    tau_s: Estimate
    tau_t: Estimate
    pooled_tau_s: dict[str, Any]
    pooled_tau_t: dict[str, Any]
    notes: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"width": self.width, "grains": self.grains,
                               "events": self.events, "runs": self.runs,
                               "missing": self.missing, "plateau_reached": self.plateau_reached,
                               "pooled_tau_s": self.pooled_tau_s,
                               "pooled_tau_t": self.pooled_tau_t, "notes": list(self.notes)}
        for name in ("packing_initial", "packing_steady", "plateau_start", "tau_s", "tau_t"):
            out[name] = getattr(self, name).to_dict()
        return out


@dataclass(frozen=True)
class EnsembleAnalysis:
    """The ensemble analysis of one sweep folder (see the module docstring).

    Attributes
    ----------
    path : str
        The sweep folder.
    engine : str
        Engine of the sweep.
    options : dict
        Its engine options.
    sizes : tuple of SizeEnsemble
        One per width, increasing.
    size_moments, lifetime_moments : dict
        :class:`comparison.measure.scaling.MomentAnalysis` fields over the widths (``D``,
        ``tau`` and their bootstrap errors, ...), plus ``error`` (null, or why
        there is none, e.g. a single width).
    samples : dict
        ``{"size": [...], "lifetime": [...]}``: the pooled positive steady values of
        each width (int64 arrays), for plots; not part of :meth:`to_dict`.
    """

    path: str
    engine: str
    options: dict[str, Any]
    sizes: tuple[SizeEnsemble, ...]
    size_moments: dict[str, Any]
    lifetime_moments: dict[str, Any]
    samples: dict[str, list[np.ndarray]] = field(repr=False, compare=False)

    def to_dict(self) -> dict[str, Any]:
        return {"schema": "internal-avalanches/ensemble", "schema_version": 1,
                "path": self.path, "engine": self.engine, "options": self.options,
                "sizes": [size.to_dict() for size in self.sizes],
                "size_moments": self.size_moments, "lifetime_moments": self.lifetime_moments}


def is_sweep(path: str | os.PathLike[str]) -> bool:
    """True when ``path`` is a sweep folder (holds ``sweep.json``)."""
    return (Path(path) / "sweep.json").is_file()


@dataclass(frozen=True)
class _RunMeasurement:
    initial: float
    steady: float
    start_per_grain: float
    reached: bool
    alpha: dict[str, float]
    steady_values: dict[str, np.ndarray]
    notes: tuple[str, ...]


def _measure_run(run_dir: Path, grains: int) -> _RunMeasurement:
    """Plateau and per-run exponents of one complete run (fits without bootstrap)."""
    events = read_events(run_dir / "avalanches.parquet")
    series = events["packing_fraction"].to_numpy(dtype=np.float64)
    notes: list[str] = []
    try:
        initial = packing_fraction(read_snapshot(run_dir / "snapshots" / "event-0000000.npz"))
    except (ValueError, FileNotFoundError) as error:
        initial = math.nan
        notes.append(f"{run_dir.name}: no initial packing fraction ({error})")
    start = 0
    steady = start_per_grain = math.nan
    reached = False
    if len(series) >= MIN_EVENTS and np.all(np.isfinite(series)):
        state = steady_state(series, grains, initial=initial if math.isfinite(initial) else None)
        start, steady, start_per_grain = state.start_event, state.mean, state.avalanches_per_grain
        reached = state.reached
    else:
        notes.append(f"{run_dir.name}: no plateau ({len(series)} events, "
                     f"{int(np.sum(~np.isfinite(series)))} without a packing fraction); "
                     "fits use every event")
    alpha: dict[str, float] = {}
    steady_values: dict[str, np.ndarray] = {}
    for name, column in QUANTITIES.items():
        values = events[column].to_numpy(dtype=np.int64)[start:]
        steady_values[column] = values
        positive = values[values > 0]
        try:
            alpha[name] = fit_power_law(positive, discrete=True, bootstrap=0).alpha
        except ValueError as error:
            alpha[name] = math.nan
            notes.append(f"{run_dir.name}: no {name} fit ({error})")
    return _RunMeasurement(initial=float(initial), steady=float(steady),
                           start_per_grain=float(start_per_grain), reached=reached, alpha=alpha,
                           steady_values=steady_values, notes=tuple(notes))


def _pooled_fit(values: np.ndarray, *, bootstrap: int, rng: np.random.Generator) -> dict[str, Any]:
    zeros = int(np.sum(values <= 0))
    positive = values[values > 0]
    if len(positive) == 0:
        return {"zeros": zeros, "error": "no event with a positive value"}
    try:
        fit = fit_power_law(positive, discrete=True, bootstrap=bootstrap, rng=rng)
    except ValueError as error:
        return {"zeros": zeros, "error": str(error)}
    return {**fit.to_dict(), "zeros": zeros, "error": None}


def _check_bootstrap(bootstrap: Any) -> None:
    if not isinstance(bootstrap, int | np.integer) or bootstrap < 0:
        raise InputError(f"bootstrap must be a non-negative integer, got {bootstrap!r}")


def _ensemble(folder: Path, path: str, request: dict[str, Any], runs: list[dict[str, Any]],
              options: dict[str, Any], *, bootstrap: int,
              rng: Any) -> EnsembleAnalysis | None:
    """The ensemble analysis of one set of runs (one model) over its widths; None if no run
    is complete."""
    widths = sorted(int(width) for width in request["widths"])
    # One generator per width for its pooled fits and one for the moment analyses:
    # a width's numbers do not depend on how many draws the others took.
    generators = np.random.default_rng(rng).spawn(len(widths) + 1)

    sizes = []
    samples: dict[str, list[np.ndarray]] = {"size": [], "lifetime": []}
    scaling_widths = []
    for width, generator in zip(widths, generators[:-1], strict=True):
        of_width = [item for item in runs if int(item["width"]) == width]
        if not of_width:
            continue
        grains = int(of_width[0]["grains"])
        measured = []
        for item in sorted(of_width, key=lambda item: item["index"]):
            run_dir = folder / item["path"]
            meta_path = run_dir / "run.json"
            if meta_path.is_file() and read_json(meta_path).get("status") == "complete":
                measured.append(_measure_run(run_dir, grains))
        if not measured:
            continue
        pooled = {column: np.concatenate([m.steady_values[column] for m in measured])
                  for column in QUANTITIES.values()}
        notes = tuple(note for m in measured for note in m.notes)
        sizes.append(SizeEnsemble(
            width=width, grains=grains, events=int(request["events"]), runs=len(measured),
            missing=len(of_width) - len(measured),
            packing_initial=Estimate.of([m.initial for m in measured]),
            packing_steady=Estimate.of([m.steady for m in measured]),
            plateau_start=Estimate.of([m.start_per_grain for m in measured]),
            plateau_reached=sum(m.reached for m in measured),
            tau_s=Estimate.of([m.alpha["tau_s"] for m in measured]),
            tau_t=Estimate.of([m.alpha["tau_t"] for m in measured]),
            pooled_tau_s=_pooled_fit(pooled["size"], bootstrap=bootstrap, rng=generator),
            pooled_tau_t=_pooled_fit(pooled["lifetime"], bootstrap=bootstrap, rng=generator),
            notes=notes,
        ))
        for column, pooled_values in pooled.items():
            samples[column].append(pooled_values[pooled_values > 0])
        scaling_widths.append(width)
    if not sizes:
        return None

    moments = {}
    scaling_rng = generators[-1]
    for column in ("size", "lifetime"):
        if len(scaling_widths) < 2:
            moments[column] = {"error": "finite-size scaling needs at least two widths"}
            continue
        try:
            analysis = moment_analysis(scaling_widths, samples[column], bootstrap=bootstrap,
                                       rng=scaling_rng)
            moments[column] = {**analysis.to_dict(), "error": None}
        except ValueError as error:
            moments[column] = {"error": str(error)}
    return EnsembleAnalysis(path=path, engine=str(request["engine"]), options=options,
                            sizes=tuple(sizes), size_moments=moments["size"],
                            lifetime_moments=moments["lifetime"], samples=samples)


def analyze_sweep(path: str | os.PathLike[str], *, bootstrap: int = 200,
                  rng: Any = 0) -> EnsembleAnalysis:
    """Ensemble estimates of a sweep folder, per width and over widths.

    Parameters
    ----------
    path : path
        Sweep folder written by :func:`comparison.runs.sweep.sweep` without ``vary``
        (a grid sweep: :func:`analyze_grid`).
    bootstrap : int
        Bootstrap resamples of each pooled fit and of each moment analysis.
    rng : seed or numpy.random.Generator
        Randomness of the bootstraps (default 0: the same numbers every time).

    Returns
    -------
    EnsembleAnalysis

    Raises
    ------
    InputError
        If ``path`` is not a sweep folder, is a grid sweep, or none of its runs is complete.
    """
    folder = Path(path)
    if not is_sweep(folder):
        raise InputError(f"{path} is not a sweep folder (no sweep.json)")
    _check_bootstrap(bootstrap)
    recorded = read_json(folder / "sweep.json")
    request = recorded["request"]
    if "vary" in request:
        raise InputError(f"{path} is a grid sweep (vary): analyse it with analyze_grid")
    result = _ensemble(folder, str(path), request, recorded["runs"], dict(request["options"]),
                       bootstrap=bootstrap, rng=rng)
    if result is None:
        raise InputError(f"{path}: no run of the sweep is complete yet")
    return result


def is_grid_sweep(path: str | os.PathLike[str]) -> bool:
    """True when ``path`` is a grid sweep folder (its request varies engine options)."""
    return is_sweep(path) and "vary" in read_json(Path(path) / "sweep.json")["request"]


@dataclass(frozen=True)
class Combination:
    """The ensemble analysis of one combination of a grid sweep.

    Attributes
    ----------
    values : dict
        The varied options and their values in this combination.
    folder : str
        Its folder inside the sweep (``delta=0.05,update_order=sweep``).
    analysis : EnsembleAnalysis or None
        Per width and over widths, as for a plain sweep (its ``options`` are the fixed
        and the varied ones together); None when no run of the combination is complete.
    """

    values: dict[str, Any]
    folder: str
    analysis: EnsembleAnalysis | None


@dataclass(frozen=True)
class GridAnalysis:
    """The analysis of a grid sweep: one :class:`Combination` per combination, in grid order.

    Attributes
    ----------
    path : str
    engine : str
    options : dict
        The fixed engine options.
    vary : dict
        The grid: option -> values.
    combinations : tuple of Combination
    """

    path: str
    engine: str
    options: dict[str, Any]
    vary: dict[str, list[Any]]
    combinations: tuple[Combination, ...]

    def rows(self) -> list[dict[str, Any]]:
        """One row per combination and width: the combination and the width's measurements
        (:meth:`SizeEnsemble.to_dict`)."""
        return [{"combination": dict(combination.values), "folder": combination.folder,
                 **size.to_dict()}
                for combination in self.combinations if combination.analysis is not None
                for size in combination.analysis.sizes]

    def to_dict(self) -> dict[str, Any]:
        return {"schema": "internal-avalanches/grid", "schema_version": 1, "path": self.path,
                "engine": self.engine, "options": self.options, "vary": self.vary,
                "rows": self.rows(),
                "scaling": [{"combination": dict(c.values), "folder": c.folder,
                             "size_moments": c.analysis.size_moments if c.analysis else None,
                             "lifetime_moments": (c.analysis.lifetime_moments if c.analysis
                                                  else None)}
                            for c in self.combinations],
                "incomplete": [c.folder for c in self.combinations if c.analysis is None]}


def analyze_grid(path: str | os.PathLike[str], *, bootstrap: int = 200,
                 rng: Any = 0) -> GridAnalysis:
    """Ensemble estimates of every combination of a grid sweep, per width and over widths.

    Each combination is analysed as :func:`analyze_sweep` analyses a plain sweep.

    Parameters
    ----------
    path : path
        Grid sweep folder (:func:`comparison.runs.sweep.sweep` with ``vary``).
    bootstrap : int
        Bootstrap resamples of each pooled fit and of each moment analysis.
    rng : seed or numpy.random.Generator
        Randomness of the bootstraps (default 0); combination k draws from child k of
        it, so its numbers do not depend on the other combinations.

    Returns
    -------
    GridAnalysis

    Raises
    ------
    InputError
        If ``path`` is not a grid sweep folder or none of its runs is complete.
    """
    folder = Path(path)
    if not is_sweep(folder):
        raise InputError(f"{path} is not a sweep folder (no sweep.json)")
    _check_bootstrap(bootstrap)
    recorded = read_json(folder / "sweep.json")
    request = recorded["request"]
    if "vary" not in request:
        raise InputError(f"{path} is not a grid sweep (no vary): analyse it with analyze_sweep")
    # The combinations in the order the sweep lists its runs (the grid's order).
    by_folder: dict[str, dict[str, Any]] = {}
    runs_of: dict[str, list[dict[str, Any]]] = {}
    for item in recorded["runs"]:
        name = item["path"].split("/", 1)[0]
        by_folder.setdefault(name, item["combination"])
        runs_of.setdefault(name, []).append(item)
    generators = np.random.default_rng(rng).spawn(len(by_folder))
    combinations = []
    for (name, values), generator in zip(by_folder.items(), generators, strict=True):
        analysis = _ensemble(folder, str(path), request, runs_of[name],
                             {**request["options"], **values}, bootstrap=bootstrap,
                             rng=generator)
        combinations.append(Combination(values=dict(values), folder=name, analysis=analysis))
    if all(c.analysis is None for c in combinations):
        raise InputError(f"{path}: no run of the sweep is complete yet")
    return GridAnalysis(path=str(path), engine=str(request["engine"]),
                        options=dict(request["options"]), vary=dict(request["vary"]),
                        combinations=tuple(combinations))


def _estimate(estimate: Estimate) -> str:
    return f"{format_value_error(estimate.mean, estimate.error)} (n = {estimate.n})"


def _number(value: Any, digits: int) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def _pooled(fit: dict[str, Any], variable: str) -> str:
    """One line of a pooled fit: exponent, range, tail size, and the test against a cutoff."""
    if fit.get("error"):
        return f"no fit ({fit['error']})"
    # The range and the likelihood ratio against an exponential cutoff tell whether
    # the exponent describes a scaling range or only the tail beyond the cutoff.
    return (f"{format_value_error(fit['alpha'], fit['alpha_error'])}"
            f" (bootstrap sd {_number(fit.get('bootstrap_error'), 3)};"
            f" {variable} >= {fit['xmin']:g}, {fit['n_tail']} of {fit['n_total']} events;"
            f" vs exp. cutoff R {_number(fit.get('lr_R'), 2)}, p {_number(fit.get('lr_p'), 3)})")


def format_text(result: EnsembleAnalysis) -> str:
    """Plain-text report of :func:`analyze_sweep`."""
    lines = [f"sweep {result.path}: engine {result.engine}"
             + (f", options {result.options}" if result.options else "")]
    for size in result.sizes:
        missing = f", {size.missing} runs incomplete (left out)" if size.missing else ""
        lines.append(f"L = {size.width}: N = {size.grains}, {size.events} events per run, "
                     f"{size.runs} seeds{missing}")
        lines.append(f"  packing fraction: initial {_estimate(size.packing_initial)}, "
                     f"steady {_estimate(size.packing_steady)}")
        lines.append(f"  plateau from {_estimate(size.plateau_start)} avalanches per grain; "
                     f"reached in {size.plateau_reached} of {size.runs} runs")
        lines.append(f"  tau_s over seeds {_estimate(size.tau_s)}; pooled "
                     f"{_pooled(size.pooled_tau_s, 's')}")
        lines.append(f"  tau_t over seeds {_estimate(size.tau_t)}; pooled "
                     f"{_pooled(size.pooled_tau_t, 't')}")
        lines.extend(f"  note: {note}" for note in size.notes)
    for name, moments in (("s", result.size_moments), ("t", result.lifetime_moments)):
        if moments.get("error"):
            lines.append(f"finite-size scaling of {name}: {moments['error']}")
            continue
        widths = ", ".join(f"{w:g}" for w in moments["sizes"])
        lines.append(f"finite-size scaling of {name} (moments, L = {widths}): "
                     f"D = {format_value_error(moments['D'], moments['D_error'])}, "
                     f"tau = {format_value_error(moments['tau'], moments['tau_error'])} "
                     f"(q in {moments['q_fit'][0]:g}-{moments['q_fit'][1]:g})")
    return "\n".join(lines) + "\n"


def _cell(estimate: Estimate) -> str:
    return format_value_error(estimate.mean, estimate.error, digits=4)


def format_grid(result: GridAnalysis) -> str:
    """Plain-text table of :func:`analyze_grid`: one row per combination and width.

    Each measurement is the mean over seeds +- its standard error; ``runs`` counts the
    complete runs of the row (and, after a slash, the runs it has).
    """
    names = list(result.vary)
    header = [*names, "L", "N", "runs", "phi_steady", "tau_s", "tau_t",
              "pooled tau_s", "pooled tau_t"]
    table = [header]
    for combination in result.combinations:
        if combination.analysis is None:
            continue
        for size in combination.analysis.sizes:
            pooled = [format_value_error(fit["alpha"], fit["alpha_error"])
                      if not fit.get("error") else "n/a"
                      for fit in (size.pooled_tau_s, size.pooled_tau_t)]
            table.append([*(_value_text(combination.values[name]) for name in names),
                          str(size.width), str(size.grains),
                          f"{size.runs}/{size.runs + size.missing}",
                          *(_cell(estimate) for estimate in (size.packing_steady, size.tau_s,
                                                             size.tau_t)), *pooled])
    widths = [max(len(line[column]) for line in table) for column in range(len(header))]
    lines = [f"grid sweep {result.path}: engine {result.engine}"
             + (f", options {result.options}" if result.options else "")
             + f"; varied {', '.join(names)}; mean over seeds +- standard error"]
    lines.extend("  ".join(cell.ljust(width) for cell, width in zip(line, widths, strict=True))
                 .rstrip() for line in table)
    incomplete = [c.folder for c in result.combinations if c.analysis is None]
    if incomplete:
        lines.append(f"no complete run yet: {', '.join(incomplete)}")
    return "\n".join(lines) + "\n"


def _value_text(value: Any) -> str:
    return repr(value) if isinstance(value, float) else str(value)


def plot_ensemble_collapse(result: EnsembleAnalysis, quantity: str = "size", ax=None):
    """Collapse ``D(x, L) x^tau`` against ``x / L^D`` of a sweep, x = size or lifetime.

    The exponents are those of the moment analysis of ``result``.

    Parameters
    ----------
    result : EnsembleAnalysis
    quantity : {"size", "lifetime"}
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib.axes.Axes

    Raises
    ------
    InputError
        For another quantity, or when the moment analysis gave no exponents.
    """
    # matplotlib is imported only when a figure is asked for.
    from comparison.report.plots import plot_collapse

    if quantity not in ("size", "lifetime"):
        raise InputError(f"quantity must be 'size' or 'lifetime', got {quantity!r}")
    moments = result.size_moments if quantity == "size" else result.lifetime_moments
    if moments.get("error") or moments.get("tau") is None or moments.get("D") is None:
        raise InputError(f"no finite-size scaling of the {quantity}: "
                         f"{moments.get('error') or 'exponents not finite'}")
    curves = collapse(moments["sizes"], result.samples[quantity], tau=moments["tau"],
                      D=moments["D"])
    return plot_collapse(curves, ax, tau=moments["tau"], D=moments["D"],
                         variable="s" if quantity == "size" else "t")
