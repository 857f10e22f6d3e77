"""``avalanches side-by-side``: groups of runs measured alike, one column each.

A *group* is a name and the run directories (or the deposit files of ``avalanches
deposit``, for poured packings alone) of one model (one engine, one set of
parameters, one L and N) that differ only in their seed, for example the LAMMPS DEM
at L = 52, N = 1000 over two seeds, and the disc pseudo-dynamics at the same L and N.
Every group is measured the same way, so that engines and options can be read across
a row:

* the packing fraction of the deposit or pour (the first snapshot's common band),
  and the plateau under undermining: each run's MSER-5 plateau
  (:func:`comparison.measure.plateau.steady_state`), pooled as in
  :meth:`comparison.report.distributions.PooledDistributions.steady_packing`;
* per steady avalanche: the mean number of distinct grains displaced (the measure
  every engine records alike: any move for the pseudo-dynamics, more than a tenth of
  a diameter for the references), the share of avalanches that moved nothing, and the
  mean lifetime in the engine's own unit (pseudo-dynamics steps; time units tau for
  the references, their integration steps times their ``time_step``);
* the exponents of the pooled steady avalanches: the straight part and the KS fit
  (as ``avalanches distributions``) of the distinct grains, of the engine's own size
  (moves for the pseudo-dynamics) and of the lifetime;
* the arches (:func:`comparison.measure.arches.arch_statistics`) and the
  bond-orientational order (:func:`comparison.measure.order.bond_order`) of each
  run's first and last snapshot, averaged over the group's runs.

The mean grains' error is the largest block standard error of each run
(:func:`comparison.measure.plateau.block_standard_errors`; successive avalanches are
correlated), combined over the runs with their event counts as weights.  A run still
going is read to its last checkpoint (and says so).

:func:`write_side_by_side` writes ``side-by-side.md``, ``side-by-side.json`` and
``side-by-side.png`` (packing fraction against avalanches per grain for every run;
the distributions of distinct grains and of the lifetime over its mean, per group)
into a folder, after every input has been checked.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from comparison._common import format_value_error, json_ready
from comparison.measure.plateau import block_standard_errors
from comparison.paper import INITIAL_PACKING, STEADY_PACKING, TAU_S, TAU_T
from comparison.report.analyze import snapshot_measures, snapshot_paths
from comparison.report.distributions import PooledDistributions, pool_runs
from comparison.runs.io import atomic_write_bytes, read_run_events, write_json
from engine_api import InputError

__all__ = ["Group", "measure_group", "parse_groups", "write_side_by_side"]

#: Engines whose lifetime column counts integration steps of ``time_step`` tau.
_TIMED_ENGINES = ("lammps", "pymunk", "reference")


@dataclass(frozen=True)
class Group:
    """A named set of run directories of one model."""

    name: str
    paths: tuple[str, ...]


def parse_groups(specs: list[str]) -> list[Group]:
    """``NAME=RUN[,RUN...]`` strings as groups, checked: names unique and non-empty, runs given.

    >>> parse_groups(["DEM=a,b", "pseudo=c"])
    [Group(name='DEM', paths=('a', 'b')), Group(name='pseudo', paths=('c',))]
    """
    if not specs:
        raise InputError("give at least one group, NAME=RUN[,RUN...]")
    groups, names = [], set()
    for spec in specs:
        name, equals, runs = spec.partition("=")
        name = name.strip()
        paths = tuple(path for path in runs.split(",") if path)
        if not equals or not name or not paths:
            raise InputError(f"group {spec!r} is not NAME=RUN[,RUN...]")
        if name in names:
            raise InputError(f"group name {name!r} given twice")
        names.add(name)
        groups.append(Group(name, paths))
    return groups


def _mean_with_error(parts: list[np.ndarray]) -> tuple[float | None, float | None]:
    """Mean over every value of ``parts`` and its error: each part's largest block standard
    error, weighted by its share of the values."""
    total = sum(part.size for part in parts)
    if total == 0:
        return None, None
    mean = float(sum(part.sum() for part in parts) / total)
    variance = 0.0
    for part in parts:
        _, errors = block_standard_errors(part)
        if errors.size == 0:
            return mean, None  # a run with too few steady events for a block error
        variance += (part.size / total * float(errors.max())) ** 2
    return mean, math.sqrt(variance)


def _fit_dict(fit) -> dict[str, Any] | None:
    return None if fit is None else fit.to_dict()


def _spread_error(values: list[float]) -> float | None:
    """Standard error of the mean of independent values (runs, deposits), None for one."""
    return float(np.std(values, ddof=1) / math.sqrt(len(values))) if len(values) >= 2 else None


def _average(values: list[float | None]) -> float | None:
    known = [value for value in values if value is not None]
    return float(np.mean(known)) if known else None


def _is_deposit_group(group: Group) -> bool:
    """True for a group of deposit files (``avalanches deposit``), False for run directories."""
    files = [Path(path).suffix == ".npz" and Path(path).is_file() for path in group.paths]
    if any(files) and not all(files):
        raise InputError(f"group {group.name!r} mixes deposit files and run directories")
    return all(files)


def _measure_deposits(group: Group) -> dict[str, Any]:
    """The snapshot measurements of a group of deposit files (no undermining, so no plateau,
    sizes or exponents: those entries are None)."""
    from comparison.runs.io import read_npz, read_snapshot

    runs, model = [], None
    for path in group.paths:
        data = read_npz(path)
        if "seed" not in data or "parameters" not in data:
            raise InputError(f"{path}: not a deposit file of avalanches deposit (no seed or "
                             "parameters)")
        snapshot = read_snapshot(path)
        this = (snapshot.source, json.loads(str(data["parameters"])), snapshot.width, snapshot.n)
        if model is None:
            model = this
        elif this != model:
            raise InputError(f"{path} is not a deposit of the same model and size as "
                             f"{group.paths[0]}; a group differs only in its seed")
        measured = snapshot_measures(Path(path), None, np.array([np.nan]))
        runs.append({"path": str(path), "seed": str(data["seed"]), "deposit": True, **measured})
    engine, parameters, width, grains = model
    return json_ready({
        "name": group.name, "engine": engine, "width": width, "grains": grains,
        "options": {}, "parameters": parameters, "runs": runs, "deposits": True,
        "steady_events": None,
        "initial": _average([run["initial"] for run in runs]),
        "initial_error": _spread_error([run["initial"] for run in runs]),
        "steady": None, "profile_last": None, "mean_grains": None, "empty_fraction": None,
        "mean_lifetime": None, "fits": None,
        "arches": {"initial": {key: _average([run["arches_initial"][key] for run in runs])
                               for key in ("fraction_in_arches", "mean_size")},
                   "final": None},
        "order": {"initial": {key: _average([None if run["order_initial"] is None
                                             else run["order_initial"][key] for run in runs])
                              for key in ("mean_abs_psi6", "six_neighbour_fraction")},
                  "final": None},
    })


def measure_group(group: Group, *, bootstrap: int = 100) -> dict[str, Any]:
    """Every measurement of the module text for one group, as a JSON-able dict.

    Raises
    ------
    InputError
        A path that is not a run, runs of different models or sizes, or a run too
        short for its plateau (:func:`comparison.report.distributions.pool_runs`).
    """
    if _is_deposit_group(group):
        return _measure_deposits(group)
    return _measure(group, pool_runs(list(group.paths), bootstrap=bootstrap), {})


def _measure(group: Group, pool: PooledDistributions,
             series_by_run: dict[str, np.ndarray]) -> dict[str, Any]:
    """:func:`measure_group` of a group of runs pooled in ``pool``; each run's packing
    fraction series goes into ``series_by_run`` (by path) for the figure, so that its
    table is read once here."""
    timed = pool.engine in _TIMED_ENGINES and "time_step" in pool.parameters
    time_step = float(pool.parameters["time_step"]) if timed else 1.0
    grains_parts, lifetime_parts, runs = [], [], []
    for share in pool.runs:
        directory = Path(share.path)
        events, _ = read_run_events(directory)
        series = events["packing_fraction"].to_numpy(dtype=np.float64)
        series_by_run[share.path] = series
        grains_parts.append(events["grains"].to_numpy(dtype=np.float64)[share.plateau_start:])
        lifetime_parts.append(events["lifetime"].to_numpy(dtype=np.float64)
                              [share.plateau_start:] * time_step)
        snapshots = snapshot_paths(directory)
        measured = snapshot_measures(snapshots[0] if snapshots else None,
                                     snapshots[-1] if snapshots else None, series)
        runs.append({**share.__dict__, "deposit": False, **measured})
    steady_mean, steady_error = pool.steady_packing()
    mean_grains, mean_grains_error = _mean_with_error(grains_parts)
    mean_lifetime, mean_lifetime_error = _mean_with_error(lifetime_parts)
    all_grains = np.concatenate(grains_parts)

    def averaged(key: str, field: str) -> float | None:
        return _average([None if run[key] is None else run[key][field] for run in runs])

    fits = {column: {"straight": _fit_dict(pool.fits(column)["straight"]),
                     "ks": _fit_dict(pool.fits(column)["ks"])}
            for column in ("grains", "size", "lifetime")}
    return json_ready({
        "name": group.name,
        "engine": pool.engine,
        "width": pool.width,
        "grains": pool.grains,
        "options": pool.options,
        "parameters": pool.parameters,
        "runs": runs,
        "deposits": False,
        "steady_events": pool.n_events,
        "initial": _average([run["initial"] for run in runs]),
        "initial_error": _spread_error([run["initial"] for run in runs]),
        "steady": {"mean": steady_mean, "error": steady_error},
        "profile_last": _average([run["profile"]["last"] for run in runs]),
        "mean_grains": {"mean": mean_grains, "error": mean_grains_error},
        "empty_fraction": float(np.mean(all_grains <= 0)) if all_grains.size else None,
        "mean_lifetime": {"mean": mean_lifetime, "error": mean_lifetime_error,
                          "unit": "tau" if timed else "steps"},
        "fits": fits,
        "arches": {when: {"fraction_in_arches": averaged(f"arches_{when}", "fraction_in_arches"),
                          "mean_size": averaged(f"arches_{when}", "mean_size")}
                   for when in ("initial", "final")},
        "order": {when: {"mean_abs_psi6": averaged(f"order_{when}", "mean_abs_psi6"),
                         "six_neighbour_fraction": averaged(f"order_{when}",
                                                            "six_neighbour_fraction")}
                  for when in ("initial", "final")},
    })


def _fit_cell(fit: dict[str, Any] | None) -> str:
    if fit is None:
        return "none"
    return (f"{format_value_error(fit['alpha'], fit.get('correlated_error') or fit['alpha_error'])}"
            f" on [{fit['xmin']:g}, {'inf' if fit.get('xmax') is None else format(fit['xmax'], 'g')}]")


def _first_last(first: float | None, last: float | None, digits: int = 3) -> str:
    def text(value):
        return "n/a" if value is None else f"{value:.{digits}f}"

    return f"{text(first)} (poured)" if last is None else f"{text(first)} -> {text(last)}"


def _runs_cell(measured: dict[str, Any]) -> str:
    runs = measured["runs"]
    seeds = ", ".join(str(run["seed"]) for run in runs)
    if measured["deposits"]:
        return f"{len(runs)} deposit(s) (seeds {seeds})"
    events = ", ".join(str(run["events"]) + ("" if run["complete"] else " (running)")
                       for run in runs)
    return f"{len(runs)} (seeds {seeds}; events {events})"


def _model_cell(measured: dict[str, Any], differing: list[str]) -> str:
    """The engine and what sets the group apart: its options, or for deposits the
    parameters in which deposits of the same engine differ."""
    shown = measured["options"] or {key: measured["parameters"].get(key) for key in differing}
    return f"`{measured['engine']}`" + (
        " " + ", ".join(f"{key} {value:.4g}" if isinstance(value, float) else f"{key} {value}"
                        for key, value in sorted(shown.items()))
        if shown else "")


def _differing(measured: list[dict[str, Any]], group: dict[str, Any]) -> list[str]:
    """Parameters of ``group`` that another group of its engine sets otherwise."""
    keys = set()
    for other in measured:
        if other is not group and other["engine"] == group["engine"]:
            keys |= {key for key in set(other["parameters"]) | set(group["parameters"])
                     if other["parameters"].get(key) != group["parameters"].get(key)}
    return sorted(keys - {"grains", "width"})


def _rows(measured: list[dict[str, Any]]) -> list[tuple[str, str, list[str]]]:
    """(quantity, paper, one cell per group) for the table; "-" where a group of deposits
    has no such measurement."""

    def each(function, *, deposits: bool = False):
        return [function(group) if deposits or not group["deposits"] else "-"
                for group in measured]

    def per_run_plateaus(group):
        return ", ".join(f"{run['steady_mean']:.4f}" for run in group["runs"])

    def first_last(kind, key, digits=3):
        def cell(group):
            final = group[kind]["final"]
            return _first_last(group[kind]["initial"][key], None if final is None else final[key],
                               digits)
        return each(cell, deposits=True)

    return [
        ("engine", "", [_model_cell(group, _differing(measured, group)) for group in measured]),
        ("L, N", "", each(lambda g: f"{g['width']:g}, {g['grains']}", deposits=True)),
        ("runs", "", each(_runs_cell, deposits=True)),
        ("steady avalanches pooled", "70000", each(lambda g: str(g["steady_events"]))),
        ("deposit / poured packing fraction", f"{INITIAL_PACKING.value} +- "
         f"{INITIAL_PACKING.error}",
         each(lambda g: format_value_error(g["initial"], g["initial_error"], digits=4),
              deposits=True)),
        ("plateau under undermining (MSER-5, pooled)", f"{STEADY_PACKING.value} +- "
         f"{STEADY_PACKING.error}", each(lambda g: format_value_error(
             g["steady"]["mean"], g["steady"]["error"]) + f" ({per_run_plateaus(g)})")),
        ("bulk packing fraction, last snapshot (profile, middle half)", "",
         each(lambda g: format_value_error(g["profile_last"], None, digits=4))),
        ("mean distinct grains displaced per steady avalanche", "",
         each(lambda g: format_value_error(g["mean_grains"]["mean"], g["mean_grains"]["error"]))),
        ("share of steady avalanches that displaced nothing", "",
         each(lambda g: format_value_error(g["empty_fraction"], None))),
        ("mean lifetime per steady avalanche", "",
         each(lambda g: format_value_error(g["mean_lifetime"]["mean"], g["mean_lifetime"]["error"])
              + f" {g['mean_lifetime']['unit']}")),
        ("distinct grains n: straight part", "",
         each(lambda g: _fit_cell(g["fits"]["grains"]["straight"]))),
        ("size s (the engine's own: moves for the pseudo-dynamics): straight part",
         f"{TAU_S.value}", each(lambda g: _fit_cell(g["fits"]["size"]["straight"]))),
        ("size s: KS power law", f"{TAU_S.value}",
         each(lambda g: _fit_cell(g["fits"]["size"]["ks"]))),
        ("lifetime t (the engine's steps): straight part", f"{TAU_T.value}",
         each(lambda g: _fit_cell(g["fits"]["lifetime"]["straight"]))),
        ("lifetime t (the engine's steps): KS power law", f"{TAU_T.value}",
         each(lambda g: _fit_cell(g["fits"]["lifetime"]["ks"]))),
        ("share of grains in arches, first -> last snapshot", "",
         first_last("arches", "fraction_in_arches")),
        ("mean arch size, first -> last snapshot", "", first_last("arches", "mean_size", 2)),
        ("mean modulus of psi_6 (bulk band), first -> last snapshot", "",
         first_last("order", "mean_abs_psi6")),
        ("share of discs with six neighbours, first -> last snapshot", "",
         first_last("order", "six_neighbour_fraction")),
    ]


def plot_side_by_side(groups: list[Group], measured: list[dict[str, Any]], path: Path,
                      pools: list[PooledDistributions | None],
                      series_by_run: dict[str, np.ndarray]) -> None:
    """Packing fraction against avalanches per grain (every run, its series from
    ``series_by_run``; a group of deposits as its poured values at 0), D(n) and D(t / <t>)
    (per group of runs), to ``path``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from comparison.measure.fits import log_binned

    figure = Figure(figsize=(15.0, 4.5), layout="constrained")
    FigureCanvasAgg(figure)
    series_ax, grains_ax, lifetime_ax = (figure.add_subplot(1, 3, k) for k in (1, 2, 3))
    for index, (group, result, pool) in enumerate(zip(groups, measured, pools, strict=True)):
        colour = f"C{index % 10}"
        if pool is None:
            poured = [run["initial"] for run in result["runs"]]
            series_ax.plot(np.zeros(len(poured)), poured, "D", ms=5, color=colour,
                           label=f"{group.name} (poured)")
            continue
        for number, run in enumerate(result["runs"]):
            series = series_by_run[run["path"]]
            series_ax.plot(np.arange(series.size) / result["grains"], series, lw=0.4,
                           color=colour, label=group.name if number == 0 else None)
        series_ax.axhline(result["steady"]["mean"], color=colour, lw=1.0, ls="--")
        for ax, column, scale in ((grains_ax, "grains", 1.0), (lifetime_ax, "lifetime", None)):
            data = pool.values[column]
            data = data[data > 0].astype(np.float64)
            if data.size < 2:
                continue
            data = data / (data.mean() if scale is None else scale)
            binned = log_binned(data, discrete=column == "grains")
            ax.loglog(binned.centres, binned.density, "o-", ms=3, lw=0.8, color=colour,
                      label=f"{group.name} ({data.size})")
    series_ax.axhline(STEADY_PACKING.value, color="k", lw=0.8, ls=":", label="paper's steady state")
    series_ax.set_xlabel("avalanches per grain")
    series_ax.set_ylabel("packing fraction (common band)")
    series_ax.legend(fontsize=8)
    grains_ax.set_xlabel("distinct grains displaced n")
    grains_ax.set_ylabel("D(n), steady avalanches")
    grains_ax.legend(fontsize=8)
    lifetime_ax.set_xlabel("lifetime over its group's mean, t / <t>")
    lifetime_ax.set_ylabel("D(t / <t>)")
    lifetime_ax.legend(fontsize=8)
    figure.savefig(path, dpi=110, metadata={"Software": None})


def write_side_by_side(specs: list[str], out: str | Path, *, command: str,
                       title: str | None = None, bootstrap: int = 100) -> Path:
    """Measure every group of ``specs`` (``NAME=RUN[,RUN...]``) and write the three files
    into ``out``.  Everything is read and measured before the folder is touched: bad
    input writes nothing."""
    groups = parse_groups(specs)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out} exists and is not a folder")
    pools = [None if _is_deposit_group(group) else pool_runs(list(group.paths),
                                                              bootstrap=bootstrap)
             for group in groups]
    series_by_run: dict[str, np.ndarray] = {}
    measured = [_measure_deposits(group) if pool is None
                else _measure(group, pool, series_by_run)
                for group, pool in zip(groups, pools, strict=True)]
    out.mkdir(parents=True, exist_ok=True)
    plot_side_by_side(groups, measured, out / "side-by-side.png", pools, series_by_run)
    write_json(out / "side-by-side.json", {"command": command, "groups": measured})
    names = [group.name for group in groups]
    lines = [f"# {title or 'Runs side by side'}", "", f"Reproduce: `{command}`", "",
             "Every column is measured alike (`comparison.report.side_by_side`); the paper's "
             "numbers are for its disc pseudo-dynamics (N = 10000).", "",
             "| quantity | paper | " + " | ".join(names) + " |",
             "|---|---|" + "---|" * len(names)]
    for quantity, paper, cells in _rows(measured):
        lines.append(f"| {quantity} | {paper} | " + " | ".join(cells) + " |")
    lines += ["", "![packing fraction, D(n) and D(t / <t>)](side-by-side.png)", "",
              "Fits: the straight part is the widest window, at least a decade wide, below "
              "the first rise of the log-binned distribution, that a chi-square test does not "
              "reject at 5 %; the KS power law has its lower cutoff by the Kolmogorov-Smirnov "
              "distance (`avalanches distributions` shows the windows).  Errors are "
              "block-bootstrap standard deviations for exponents and the largest block "
              "standard error for means; the plateau error is the larger of the runs' "
              "propagated errors and their spread.  Lifetimes of the references are their "
              "integration steps times the time step, in tau = sqrt(2R/g).", "",
              "The runs (a run still going continues with its command and `--resume`) and "
              "deposits:", ""]
    for result in measured:
        for run in result["runs"]:
            made = (f"deposit file `{run['path']}`, seed {run['seed']}" if run["deposit"]
                    else f"`{run['command']}`")
            lines.append(f"- {result['name']}: {made}")
    atomic_write_bytes(out / "side-by-side.md", ("\n".join(lines) + "\n").encode())
    return out
