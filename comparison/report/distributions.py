"""Avalanche distributions pooled over runs of one model: the paper's Fig. 2.

Manna and Khakhar (1998), Fig. 2: ``D(s)`` for N = 10000 over 70000 avalanches,
"the straight part fits with a slope tau_s = 1.7"; in the text tau_t ~ 2.1.
:func:`pool_runs` takes run directories that differ only in their seed, cuts each
at the start of its packing-fraction plateau (:func:`comparison.measure.plateau.steady_state`,
so that only steady-state avalanches count), and pools the rest.  Independent
chains of one model sample the same stationary distribution, so two runs of
35000 steady avalanches measure ``D(s)`` as one run of 70000 does (better: their
events are less correlated).  Runs still going are read up to their last
checkpoint (:func:`comparison.runs.io.read_run_events`), so a long run can be looked at
while it runs.

Two fits per quantity (size ``s`` = moves, lifetime ``t`` = steps, and the
number of distinct grains moved):

* the Kolmogorov-Smirnov power law (:func:`comparison.measure.fits.fit_power_law`, lower
  cutoff by KS distance, no upper cutoff);
* the straight part (:func:`comparison.measure.fits.straight_part`): a power law on the
  widest window below the bump that system-spanning avalanches make (or below
  the largest value when there is no bump) over which a chi-square test does not
  reject it at 5%, as the paper's caption reads its figure; with it the table of
  alpha against the window's upper end and, in the figure, the band of alpha
  over the accepted upper ends.

Errors are block-bootstrap standard deviations (``correlated_error``): the
events of one run are correlated, and the blocks are at least twice their
measured correlation time (``correlation_time`` of each fit in
``distributions.json``, in events).  The pool is the runs' events one after the
other, so a block may straddle two runs; that only shortens the correlation it
sees.

:func:`write_distributions` writes ``distributions.md``, ``distributions.json``
and ``distributions.png`` into a folder.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from comparison._common import json_ready
from comparison.measure.fits import PowerLawFit, WindowScan, fit_power_law, straight_part
from comparison.measure.plateau import MIN_EVENTS, steady_state
from comparison.paper import TAU_S, TAU_T
from comparison.runs.io import (
    atomic_write_bytes,
    read_json,
    read_run_events,
    recorded,
    write_json,
)
from engine_api import InputError

__all__ = ["PooledDistributions", "PooledRun", "group_by_model", "plot_pooled", "pool_runs",
           "write_distributions"]

#: The paper's exponents for the disc pseudo-dynamics (text and Fig. 2).
PAPER_EXPONENTS = {"size": TAU_S.value, "lifetime": TAU_T.value}

QUANTITIES = (("size", "s", "avalanche size s (moves)"),
              ("lifetime", "t", "lifetime t (time steps)"),
              ("grains", "n", "distinct grains moved n"))


@dataclass(frozen=True)
class PooledRun:
    """One run's share of the pool."""

    path: str
    seed: Any
    command: str | None
    events: int
    complete: bool
    plateau_start: int
    avalanches_per_grain: float
    steady_mean: float
    steady_error: float
    plateau_reached: bool


@dataclass(frozen=True)
class PooledDistributions:
    """Steady-state events of several runs of one model, pooled.

    ``values[column]`` holds the pooled steady-state events of ``size``,
    ``lifetime`` and ``grains`` (zeros included: an avalanche in which nothing
    moved).  The fits are computed on the positive values on first access.
    """

    engine: str
    width: Any
    grains: Any
    parameters: dict[str, Any]
    options: dict[str, Any]
    runs: tuple[PooledRun, ...]
    values: dict[str, np.ndarray]
    bootstrap: int = 100
    _fits: dict[str, dict[str, Any]] = field(default_factory=dict, repr=False)

    @property
    def n_events(self) -> int:
        return int(self.values["size"].shape[0])

    @property
    def label(self) -> str:
        """The engine options the runs were given (``"support_gap 0.05"``), or ``""``."""
        return ", ".join(f"{key} {value}" for key, value in sorted(self.options.items()))

    def steady_packing(self) -> tuple[float, float]:
        """Mean of the runs' plateau means and its error.

        The error is the larger of the propagated block errors and, with two or more
        runs, the standard error of the mean between runs.
        """
        means = np.array([run.steady_mean for run in self.runs])
        errors = np.array([run.steady_error for run in self.runs])
        error = float(np.sqrt(np.sum(errors**2)) / means.size)
        if means.size >= 2:
            error = max(error, float(np.std(means, ddof=1) / np.sqrt(means.size)))
        return float(means.mean()), error

    def fits(self, column: str) -> dict[str, Any]:
        """``{"ks": PowerLawFit, "straight": PowerLawFit, "scan": WindowScan}`` for ``column``.

        The fits are None where there is none (for "straight": every window
        rejected, or too few events).
        """
        if column not in self._fits:
            positive = self.values[column][self.values[column] > 0]
            try:
                ks = fit_power_law(positive, discrete=True, bootstrap=self.bootstrap, rng=0)
            except ValueError:
                ks = None
            part = straight_part(positive, bootstrap=self.bootstrap, rng=0)
            self._fits[column] = {"ks": ks, "straight": part.fit, "scan": part.scan}
        return self._fits[column]

    def summary(self) -> dict[str, Any]:
        """JSON-able description: runs, ranges and fits."""
        quantities = {}
        for column, _, _ in QUANTITIES:
            data = self.values[column]
            fits = self.fits(column)
            quantities[column] = {
                "min": int(data.min()) if data.size else None,
                "max": int(data.max()) if data.size else None,
                "mean": float(data.mean()) if data.size else None,
                "zeros": int(np.sum(data <= 0)),
                "ks_fit": fits["ks"].to_dict() if fits["ks"] else None,
                "straight_fit": fits["straight"].to_dict() if fits["straight"] else None,
                "straight_windows": fits["scan"].to_dict(),
            }
        return json_ready({
            "engine": self.engine,
            "options": self.options,
            "width": self.width,
            "grains": self.grains,
            "parameters": self.parameters,
            "events": self.n_events,
            "runs": [run.__dict__ for run in self.runs],
            "quantities": quantities,
            "paper_exponents": PAPER_EXPONENTS,
        })


def _run_meta(path: str) -> dict[str, Any]:
    if not (Path(path) / "run.json").is_file():
        raise InputError(f"{path} is not a run directory (no run.json)")
    return read_json(Path(path) / "run.json")


def _model(meta: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    return str(recorded(meta, "engine")), dict(meta.get("parameters", {}))


def pool_runs(paths: list[str], *, bootstrap: int = 100) -> PooledDistributions:
    """Pool the steady-state events of run directories of one model (see the module text).

    Raises
    ------
    InputError
        No paths, a path that is not a run, runs of different models (engine or
        any parameter), or a run too short to find its plateau.
    """
    if len(paths) == 0:
        raise InputError("need at least one run directory")
    runs = []
    parts: dict[str, list[np.ndarray]] = {column: [] for column, _, _ in QUANTITIES}
    model = None
    for path in paths:
        directory = Path(path)
        meta = _run_meta(path)
        this_model = _model(meta)
        this_size = (recorded(meta, "width"), recorded(meta, "grains"))
        if model is None:
            model = this_model
            size = this_size
            options = dict(meta.get("request", {}).get("options", {}))
        elif this_model != model:
            differing = sorted(key for key in set(model[1]) | set(this_model[1])
                               if model[1].get(key) != this_model[1].get(key))
            what = ", ".join(differing) if this_model[0] == model[0] else "engine"
            raise InputError(f"{path} is not a run of the same model as {paths[0]} "
                             f"(differs in {what}); pool only runs that differ in their seed")
        if this_size != size:
            raise InputError(f"{path} has L, N = {this_size}, {paths[0]} has {size}; "
                             "pool only runs that differ in their seed")
        events, complete = read_run_events(directory)
        series = events["packing_fraction"].to_numpy(dtype=np.float64)
        if series.shape[0] < MIN_EVENTS or not np.all(np.isfinite(series)):
            raise InputError(f"{path}: {series.shape[0]} events, too few (or without a "
                             f"packing fraction) to find the plateau; at least {MIN_EVENTS}")
        grains = recorded(meta, "grains")
        if not isinstance(grains, int) or grains <= 0:
            raise InputError(f"{path}: run.json gives no number of grains")
        steady = steady_state(series, grains)
        start = steady.start_event
        for column, _, _ in QUANTITIES:
            parts[column].append(events[column].to_numpy(dtype=np.int64)[start:])
        runs.append(PooledRun(path=str(path), seed=recorded(meta, "seed"),
                              command=meta.get("command"),
                              events=int(series.shape[0]), complete=complete,
                              plateau_start=int(start),
                              avalanches_per_grain=float(steady.avalanches_per_grain),
                              steady_mean=float(steady.mean), steady_error=float(steady.error),
                              plateau_reached=bool(steady.reached)))
    values = {column: np.concatenate(chunks) for column, chunks in parts.items()}
    return PooledDistributions(engine=model[0], width=size[0], grains=size[1],
                               parameters=model[1], options=options, runs=tuple(runs),
                               values=values, bootstrap=bootstrap)


def group_by_model(paths: list[str]) -> list[list[str]]:
    """``paths`` split into groups of one model each (:func:`pool_runs` can pool a group),
    in the order each model first appears."""
    groups: dict[str, list[str]] = {}
    for path in paths:
        meta = _run_meta(path)
        engine, parameters = _model(meta)
        key = json.dumps([engine, parameters, recorded(meta, "width"), recorded(meta, "grains")],
                         sort_keys=True, default=str)
        groups.setdefault(key, []).append(str(path))
    return list(groups.values())


def _fit_text(fit: PowerLawFit | None) -> str:
    if fit is None:
        return "none"
    upper = "inf" if not math.isfinite(fit.xmax) else f"{fit.xmax:.0f}"
    return (f"{fit.alpha:.3f} +- {fit.correlated_error:.3f} on [{fit.xmin:.0f}, {upper}] "
            f"({fit.n_tail} of {fit.n_total} events; correlation time "
            f"{fit.correlation_time:.1f} events, blocks of {fit.block_length})")


def _window_lines(label: str, scan: WindowScan) -> list[str]:
    """Markdown table of alpha against the upper end, at the straight part's lower end."""
    rows = scan.by_upper()
    if len(rows) == 0:
        return [f"{label}: no window at least a decade wide passes the test "
                f"({len(scan.upper)} tested), so no straight part.", ""]
    lower = scan.lower[scan.chosen]
    lines = [f"{label}: alpha against the upper end of the window, lower end {lower:.0f} "
             f"(chi-square test at {scan.significance:g}; {int(scan.accepted.sum())} of "
             f"{len(scan.upper)} windows accepted"
             + (f"; bump from {scan.bump_start:.0f}" if scan.bump_start is not None else
                "; no bump") + ")", "",
             "| upper end | alpha +- Fisher error | events | p | |", "|---|---|---|---|---|"]
    for k in rows:
        mark = "straight part" if k == scan.chosen else ("accepted" if scan.accepted[k]
                                                          else "rejected")
        lines.append(f"| {scan.upper[k]:.0f} | {scan.alpha[k]:.3f} +- {scan.alpha_error[k]:.3f} "
                     f"| {scan.n_tail[k]} | {scan.p_value[k]:.3g} | {mark} |")
    return [*lines, ""]


def _draw_band(ax, fit: PowerLawFit | None, scan: WindowScan) -> None:
    """Shade the power laws between the least and largest alpha of the accepted upper ends.

    Each slope is drawn through the straight-part line at its lower end, over
    the straight part's window.
    """
    alphas = scan.alpha_range()
    if fit is None or alphas is None or alphas[0] == alphas[1]:
        return
    from comparison.measure.fits import log_normaliser

    x = np.geomspace(fit.xmin, fit.xmax, 50)
    start = fit.n_tail / fit.n_total * fit.xmin ** -fit.alpha / float(
        np.exp(log_normaliser(fit.alpha, fit.xmin, fit.xmax, True)))
    low, high = (start * (x / fit.xmin) ** -a for a in alphas)
    ax.fill_between(x, np.minimum(low, high), np.maximum(low, high), color="C1", alpha=0.25,
                    label=f"accepted upper ends: alpha {alphas[0]:.2f}-{alphas[1]:.2f}")
    ax.legend()


def plot_pooled(pool: PooledDistributions, path: Path) -> None:
    """D(s), D(t) and D(n) of the pool with their fits and the paper's slopes, to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from comparison.measure.fits import log_binned
    from comparison.report.plots import plot_distribution

    figure = Figure(figsize=(15.0, 4.5), layout="constrained")
    for index, (column, symbol, label) in enumerate(QUANTITIES):
        ax = figure.add_subplot(1, 3, index + 1)
        data = pool.values[column]
        data = data[data > 0]
        if data.size == 0:
            ax.set_title(f"{label}: no events")
            continue
        fits = pool.fits(column)
        plot_distribution(data, fit=fits["straight"] or fits["ks"], ax=ax, variable=symbol,
                          label=f"{data.size} steady avalanches")
        _draw_band(ax, fits["straight"], fits["scan"])
        paper = PAPER_EXPONENTS.get(column)
        if paper is not None:
            # The paper's slope, drawn through the data at the start of the fitted range.
            binned = log_binned(data)
            anchor = fits["straight"].xmin if fits["straight"] else 10.0
            near = int(np.argmin(np.abs(np.log(binned.centres) - math.log(anchor))))
            x = np.geomspace(binned.centres[near], binned.centres[near] * 100.0, 20)
            ax.plot(x, binned.density[near] * (x / x[0]) ** (-paper), "k--",
                    label=f"paper: slope {paper}")
            ax.legend()
        ax.set_title(label)
    figure.suptitle(f"{pool.engine}, L = {pool.width}, N = {pool.grains}: {pool.n_events} steady-state "
                    f"avalanches from {len(pool.runs)} run(s)")
    figure.savefig(path, dpi=110, metadata={"Software": None})


def write_distributions(paths: list[str], out: str | Path, *, command: str,
                        bootstrap: int = 100) -> Path:
    """Pool ``paths`` and write ``distributions.{md,json,png}`` into ``out``.

    Everything is checked before the folder is touched: bad input writes nothing.
    """
    pool = pool_runs(paths, bootstrap=bootstrap)
    summary = pool.summary()
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out} exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    plot_pooled(pool, out / "distributions.png")
    summary["command"] = command
    write_json(out / "distributions.json", summary)
    lines = [
        f"# Avalanche distributions: {pool.engine}, L = {pool.width}, N = {pool.grains}",
        "",
        f"Reproduce: `{command}`",
        "",
        f"Model parameters: `{json.dumps(pool.parameters, sort_keys=True)}`",
        "",
        "| run | seed | events | complete | plateau from event (avalanches per grain) "
        "| steady packing fraction |",
        "|---|---|---|---|---|---|",
    ]
    for run in pool.runs:
        reached = "" if run.plateau_reached else " (plateau not clearly reached)"
        lines.append(f"| `{run.path}` | {run.seed} | {run.events} | "
                     f"{'yes' if run.complete else 'no, rows to its last checkpoint'} | "
                     f"{run.plateau_start} ({run.avalanches_per_grain:.2f}){reached} | "
                     f"{run.steady_mean:.4f} +- {run.steady_error:.4f} |")
    commands = [f"- `{run.command}`" for run in pool.runs if run.command]
    if commands:
        lines += ["", "The runs (a run still going continues with `--resume` added):", "",
                  *commands]
    lines += ["", f"Pooled steady-state avalanches: {pool.n_events}.", "",
              "| quantity | range | mean | empty | KS power law | straight part | paper |",
              "|---|---|---|---|---|---|---|"]
    for column, _, label in QUANTITIES:
        q = summary["quantities"][column]
        fits = pool.fits(column)
        paper = PAPER_EXPONENTS.get(column)
        lines.append(f"| {label} | {q['min']}-{q['max']} | {q['mean']:.1f} | {q['zeros']} | "
                     f"{_fit_text(fits['ks'])} | {_fit_text(fits['straight'])} | "
                     f"{paper if paper is not None else '-'} |")
    lines += ["", "![D(s), D(t) and D(n)](distributions.png)", "",
              "KS power law: lower cutoff by the Kolmogorov-Smirnov distance, no upper cutoff. "
              "Straight part: the widest window, at least a decade wide and below the first "
              "rise of the log-binned D (the bump of system-spanning avalanches; the largest "
              "value when there is none), over which a chi-square test does not reject the "
              "truncated power law at 5% (`comparison.measure.fits.straight_part`); the shaded band "
              "spans alpha over the accepted upper ends. Errors are block-bootstrap standard "
              "deviations, blocks of at least twice the measured correlation time; they do "
              "not include the choice of range, which the tables below show.", ""]
    for column, _, label in QUANTITIES:
        lines += _window_lines(label, pool.fits(column)["scan"])
    atomic_write_bytes(out / "distributions.md", "\n".join(lines).encode())
    return out
