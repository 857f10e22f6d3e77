"""``avalanches analyze``: the paper's measurements on run directories.

For every run directory (written by :mod:`comparison.runs.driver`: ``run.json``,
``avalanches.parquet``, ``snapshots/event-XXXXXXX.npz``) :func:`analyze`
measures, the same way for every source:

* the packing fraction of the deposit and of the steady state
  (:func:`comparison.measure.plateau.steady_state`),
* the exponents ``tau_s`` and ``tau_t`` of the avalanche size and lifetime
  distributions (:func:`comparison.measure.fits.fit_power_law`), and those of the
  other two size measures (distinct grains, and the path length in units of delta
  where the run recorded it), fitted on the events of the steady state only, with
  zero-size (zero-lifetime) events left out,
* the arches (:func:`comparison.measure.arches.arch_statistics`) of the first and of
  the last snapshot,
* the bond-orientational order psi_6 (:func:`comparison.measure.order.bond_order`) of
  the first and of the last snapshot of a disc run,

and, for runs of one engine (same parameters) at two or more widths, the
moment analysis of :mod:`comparison.measure.scaling` next to the direct fits.
:func:`format_text` prints the result; ``--json`` prints the dict itself.
Fits draw bootstrap resamples from ``rng`` (default 0), so the output of a
given set of runs is always the same.  Successive avalanches of one pile are
correlated, so the resamples are blocks of consecutive events at least twice
the measured correlation time long (:func:`comparison.measure.fits.fit_power_law`).

The JSON output (:data:`SCHEMA`, :data:`SCHEMA_VERSION` 1): a top-level object with
``runs`` (one object per directory: engine, size, packing, plateau, fits of
``tau_s`` and ``tau_t``, arches, bond order) and ``scaling`` (the moment analysis per engine
group); every key is set out in ``docs/analyze-json.md``.  Non-finite numbers
are written as null.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from comparison._common import format_value_error, json_ready
from comparison.measure.arches import arch_statistics
from comparison.measure.fits import fit_power_law
from comparison.measure.order import bond_order
from comparison.measure.plateau import MIN_EVENTS, steady_state
from comparison.measure.scaling import moment_analysis
from comparison.runs.io import read_json, read_run_events, read_snapshot, recorded
from engine_api import InputError

__all__ = ["SCHEMA", "SCHEMA_VERSION", "analyze", "analyze_run", "format_text", "snapshot_measures",
           "snapshot_paths"]

SCHEMA = "internal-avalanches/analyze"
SCHEMA_VERSION = 1

#: run.json keys that name the size or the sampling of a run rather than the
#: model; runs differing only in these belong to one finite-size-scaling group.
_NOT_MODEL_KEYS = {"width", "grains", "events", "seed", "snapshot_every", "started", "start_time",
                   "version", "package_version", "out", "resume", "elapsed", "finished"}


def snapshot_paths(directory: Path) -> list[Path]:
    """The run's snapshots in event order."""
    folder = directory / "snapshots"
    if not folder.is_dir():
        return []
    return sorted(folder.glob("event-*.npz"))


def _initial_packing(first_snapshot: Path | None, series: np.ndarray) -> tuple[float, str]:
    if first_snapshot is not None:
        try:
            # comparison.measure.packing belongs to the run driver's side; without it the
            # first event's value stands in for the deposit's.
            from comparison.measure.packing import packing_fraction
        except ImportError:
            packing_fraction = None
        if packing_fraction is not None:
            try:
                return float(packing_fraction(read_snapshot(first_snapshot))), "snapshot"
            except (ValueError, ImportError):
                # A pile too low for a bulk band (InputError, a ValueError), or a source whose
                # density module is not installed: the first event stands in.
                pass
    return float(series[0]), "first_event"


def _profile_bulk(snapshot_path: Path | None) -> float | None:
    """The profile reading of the bulk (:func:`comparison.measure.packing.profile_bulk`), or None."""
    if snapshot_path is None:
        return None
    from comparison.measure.packing import profile_bulk

    try:
        return float(profile_bulk(read_snapshot(snapshot_path)))
    except ValueError:
        return None  # a pile too low for the middle half to hold a slab


def _fit(values: np.ndarray, *, bootstrap: int, rng: np.random.Generator,
         discrete: bool = True) -> dict[str, Any]:
    values = np.asarray(values, dtype=np.int64 if discrete else np.float64)
    zeros = int(np.sum(values <= 0))
    positive = values[values > 0]
    try:
        fit = fit_power_law(positive, discrete=discrete, bootstrap=bootstrap, rng=rng)
    except ValueError as error:
        return {"zeros": zeros, "error": str(error)}
    out = fit.to_dict()
    out["zeros"] = zeros
    out["error"] = None
    return out


def _arches(path: Path) -> dict[str, Any]:
    stats = arch_statistics(read_snapshot(path)).to_dict()
    return {"snapshot": path.name, **stats}


def _order(path: Path) -> dict[str, Any] | None:
    """The bond order of a snapshot, or None for lattice sites or a pile too low for a band."""
    snapshot = read_snapshot(path)
    if snapshot.lattice:
        return None
    try:
        return {"snapshot": path.name, **bond_order(snapshot).to_dict()}
    except ValueError:
        return None  # a pile too low for a bulk band, or a band without a disc centre


def snapshot_measures(first: Path | None, last: Path | None,
                      series: np.ndarray) -> dict[str, Any]:
    """What the first and the last snapshot of a run say: the initial packing fraction
    (``series[0]``, the first event's, where the first snapshot has no bulk band), the
    profile's bulk, the arches and the bond order of each (None where there is no snapshot,
    or for the order, no disc band)."""
    initial, initial_from = _initial_packing(first, series)
    return {"initial": initial, "initial_from": initial_from,
            "profile": {"initial": _profile_bulk(first), "last": _profile_bulk(last)},
            "arches_initial": _arches(first) if first else None,
            "arches_final": _arches(last) if last else None,
            "order_initial": _order(first) if first else None,
            "order_final": _order(last) if last else None}


def analyze_run(path: str | os.PathLike[str], *, bootstrap: int = 200, rng: Any = 0,
                plateau_start: int | None = None) -> dict[str, Any]:
    """The *run* object of the JSON schema (module docstring) for one run directory.

    ``plateau_start`` sets the first steady event instead of the MSER-5 rule
    (:func:`comparison.measure.plateau.steady_state`); the exponents are fitted from it.

    Raises
    ------
    InputError
        If the directory or ``run.json`` is missing, there are no events
        (neither ``avalanches.parquet`` nor ``checkpoint.npz``), or the event table
        lacks a column.
    """
    directory = Path(path)
    if not directory.is_dir():
        raise InputError(f"{path}: not a run directory")
    if not (directory / "run.json").is_file():
        raise InputError(f"{path}: no run.json (is this a run directory?)")
    generator = np.random.default_rng(rng)
    meta = read_json(directory / "run.json")
    if not isinstance(meta, dict):
        raise InputError(f"{path}: run.json is not a JSON object")
    events, complete = read_run_events(directory)
    for column in ("size", "lifetime", "packing_fraction"):
        if column not in events.columns:
            raise InputError(f"{path}: avalanches.parquet has no column {column!r}")
    if len(events) == 0:
        raise InputError(f"{path}: avalanches.parquet has no events")
    grains = recorded(meta, "grains")
    width = recorded(meta, "width")
    series = events["packing_fraction"].to_numpy(dtype=np.float64)
    snapshots = snapshot_paths(directory)
    measured = snapshot_measures(snapshots[0] if snapshots else None,
                                 snapshots[-1] if snapshots else None, series)
    initial = measured["initial"]

    steady = None
    start = 0
    note = None
    if len(series) < MIN_EVENTS:
        note = f"fewer than {MIN_EVENTS} events: no plateau"
    elif not np.all(np.isfinite(series)):
        note = f"{int(np.sum(~np.isfinite(series)))} events without a packing fraction: no plateau"
    elif not isinstance(grains, int) or grains <= 0:
        note = "run.json gives no number of grains: no plateau"
    else:
        state = steady_state(series, grains, initial=initial, start=plateau_start)
        steady = state.to_dict()
        start = state.start_event
    kept = events.iloc[start:]
    return json_ready({
        "path": str(path),
        "engine": recorded(meta, "engine"),
        "width": width,
        "grains": grains,
        "seed": recorded(meta, "seed"),
        "events": len(events),
        "complete": complete,
        "packing": {"initial": initial, "initial_from": measured["initial_from"],
                    "steady": steady, "profile": measured["profile"], "note": note},
        "fit_events": len(kept),
        "tau_s": _fit(kept["size"].to_numpy(), bootstrap=bootstrap, rng=generator),
        "tau_t": _fit(kept["lifetime"].to_numpy(), bootstrap=bootstrap, rng=generator),
        # The other two size measures: distinct grains moved, and the path length in units
        # of delta (a continuous variable; only in runs that recorded it).
        "tau_grains": (_fit(kept["grains"].to_numpy(), bootstrap=bootstrap, rng=generator)
                       if "grains" in kept.columns else None),
        "tau_path": (_fit(kept["path"].to_numpy(), bootstrap=bootstrap, rng=generator,
                          discrete=False) if "path" in kept.columns else None),
        **{key: measured[key] for key in ("arches_initial", "arches_final", "order_initial",
                                          "order_final")},
        "_model": _model_key(meta),
    })


def _model_key(meta: dict[str, Any]) -> str:
    """A string naming the engine and every model parameter (not the size or the sampling)."""
    request = meta.get("request") if isinstance(meta.get("request"), dict) else {}
    parameters = meta.get("parameters") if isinstance(meta.get("parameters"), dict) else {}
    model = {k: v for k, v in parameters.items() if k not in _NOT_MODEL_KEYS}
    options = request.get("options", meta.get("options", {}))
    if isinstance(options, dict):
        model.update({f"option:{k}": v for k, v in options.items()})
    engine = request.get("engine", meta.get("engine"))
    return f"{engine}|{sorted((str(k), repr(v)) for k, v in model.items())}"


def _steady_values(path: str, start: int, column: str) -> np.ndarray:
    values = read_run_events(path)[0][column].to_numpy()[start:]
    return values[values > 0].astype(np.float64)


def _scaling(runs: list[dict[str, Any]], *, bootstrap: int, generator) -> list[dict[str, Any]]:
    groups: dict[str, list[int]] = {}
    for index, run in enumerate(runs):
        if run["width"] is not None:
            groups.setdefault(run["_model"], []).append(index)
    out = []
    for members in groups.values():
        widths = sorted({float(runs[i]["width"]) for i in members})
        if len(widths) < 2:
            continue
        entry: dict[str, Any] = {"engine": runs[members[0]]["engine"], "widths": widths, "runs": members}
        for column, key, fit_key in (("size", "size_moments", "tau_s"),
                                     ("lifetime", "lifetime_moments", "tau_t")):
            samples = []
            for width in widths:
                parts = [
                    _steady_values(runs[i]["path"], runs[i]["events"] - runs[i]["fit_events"], column)
                    for i in members if float(runs[i]["width"]) == width
                ]
                samples.append(np.concatenate(parts))
            try:
                entry[key] = moment_analysis(widths, samples, bootstrap=bootstrap, rng=generator).to_dict()
                entry[key]["error"] = None
            except ValueError as error:
                entry[key] = {"error": str(error)}
            entry[f"direct_{fit_key}"] = [
                [float(runs[i]["width"]), runs[i][fit_key].get("alpha"), runs[i][fit_key].get("alpha_error")]
                for i in members
            ]
        out.append(entry)
    return out


def analyze(paths: list[str], *, bootstrap: int = 200, rng: Any = 0,
            plateau_start: int | None = None) -> dict[str, Any]:
    """Measure packing fractions, exponents and arches of run directories.

    Parameters
    ----------
    paths : list of str
        Run directories written by :func:`comparison.run.run`.
    bootstrap : int
        Bootstrap resamples per power-law fit and per moment analysis.
    rng : seed or numpy.random.Generator
        Randomness of the bootstraps (default 0: the same output every time).

    Returns
    -------
    dict
        JSON-able, following the schema in the module docstring.

    Raises
    ------
    InputError
        For an empty list or a directory that is not a run.
    """
    if isinstance(paths, str | os.PathLike):
        paths = [paths]
    if len(paths) == 0:
        raise InputError("analyze needs at least one run directory")
    generator = np.random.default_rng(rng)
    # One child generator per run: a run's bootstrap draws depend on rng and on
    # its position in the list, not on how many draws the runs before it took.
    children = generator.spawn(len(paths) + 1)
    runs = [analyze_run(path, bootstrap=bootstrap, rng=children[k], plateau_start=plateau_start)
            for k, path in enumerate(paths)]
    scaling_rng = children[-1]
    scaling = _scaling(runs, bootstrap=min(bootstrap, 100), generator=scaling_rng)
    for run in runs:
        run.pop("_model")
    settings = {"bootstrap": bootstrap, "seed": rng if isinstance(rng, int) else None,
                "plateau_start": plateau_start}
    return {"schema": SCHEMA, "schema_version": SCHEMA_VERSION, "settings": settings,
            "runs": runs, "scaling": scaling}


def _number(value: Any, digits: int = 4) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def _fit_line(name: str, fit: dict[str, Any] | None) -> str:
    if not fit or fit.get("error"):
        reason = fit.get("error") if fit else "no data"
        return f"  {name}: no fit ({reason})"
    xmax = "inf" if fit.get("xmax") is None else _number(fit["xmax"], 0)
    return (
        f"  {name} = {format_value_error(fit['alpha'], _quoted_error(fit))}"
        f"  (95% CI {_number(fit['ci_low'], 3)}-{_number(fit['ci_high'], 3)},"
        f" block bootstrap of {fit.get('block_length')} events; correlation time"
        f" {_number(fit.get('correlation_time'), 1)} events;"
        f" Fisher error {_number(fit['alpha_error'], 3)}),"
        f" range [{_number(fit['xmin'], 0)}, {xmax}], n_tail {fit['n_tail']} of {fit['n_total']},"
        f" KS {_number(fit['ks_distance'], 4)}; vs exp. cutoff: R {_number(fit['lr_R'], 2)},"
        f" p {_number(fit['lr_p'], 3)}; zeros left out {fit['zeros']}"
        + _fit_warnings(fit)
    )


def _quoted_error(fit: dict[str, Any]) -> Any:
    """The error allowing for correlated events, or the Fisher error for output without it."""
    error = fit.get("correlated_error")
    return error if error is not None else fit.get("alpha_error")


def _fit_warnings(fit: dict[str, Any]) -> str:
    notes = []
    if fit.get("at_bound"):
        notes.append("exponent at the edge of the search range")
    if fit.get("lr_R") is not None and fit["lr_R"] < 0 and (fit.get("lr_p") or 1.0) < 0.05:
        notes.append("power law rejected in favour of an exponential cutoff (p < 0.05)")
    if fit.get("n_tail") and fit.get("n_total") and fit["n_tail"] < 0.1 * fit["n_total"]:
        notes.append("fitted tail holds under 10% of the events")
    return "".join(f"\n    [{note}]" for note in notes)


def _arch_line(name: str, stats: dict[str, Any] | None) -> str:
    if not stats:
        return f"  {name}: no snapshot"
    return (
        f"  {name} ({stats['snapshot']}): {stats['n_arches']} arches,"
        f" {100 * stats['fraction_in_arches']:.1f}% of {stats['n_grains']} grains,"
        f" mean size {_number(stats['mean_size'], 2)}, max {stats['max_size']},"
        f" mean span {_number(stats['mean_span'], 2)}"
    )


def _order_line(name: str, order: dict[str, Any] | None) -> str:
    if not order:
        return f"  {name}: none (no snapshot, lattice sites, or no bulk band)"
    return (
        f"  {name} ({order['snapshot']}): mean |psi_6| {_number(order['mean_abs_psi6'], 3)},"
        f" |<psi_6>| {_number(order['global_psi6'], 3)},"
        f" {100 * order['six_neighbour_fraction']:.1f}% with six neighbours"
        f" ({order['n_band']} discs in the band, cutoff {order['cutoff']:g} d)"
    )


def format_text(result: dict[str, Any]) -> str:
    """Plain-text report of an :func:`analyze` result (no trailing newline, for ``print``)."""
    lines = []
    for run in result["runs"]:
        lines.append(
            f"{run['path']}: engine {run['engine']}, L = {run['width']}, N = {run['grains']},"
            f" seed {run['seed']}, {run['events']} events"
            + ("" if run["complete"] else " so far (in progress: rows up to its last checkpoint)")
        )
        packing = run["packing"]
        lines.append(f"  packing fraction: initial {_number(packing['initial'])} ({packing['initial_from']})")
        profile = packing["profile"]
        lines.append(f"  from the density profile (middle half of the pile): first snapshot "
                     f"{_number(profile['initial'])}, last snapshot {_number(profile['last'])}")
        steady = packing["steady"]
        if steady:
            flag = "" if steady["reached"] else "  [plateau not clearly reached]"
            lines.append(
                f"  steady {format_value_error(steady['mean'], steady['error'])}"
                f" from event {steady['start_event']}"
                f" ({_number(steady['avalanches_per_grain'], 2)} avalanches per grain, {steady['rule']}),"
                f" correlation time {_number(steady['correlation_time'], 1)} events{flag}"
            )
        else:
            lines.append(f"  steady: {packing['note']}; fits use all events")
        lines.append(f"  fits on {run['fit_events']} events:")
        lines.append(_fit_line("tau_s", run["tau_s"]))
        lines.append(_fit_line("tau_t", run["tau_t"]))
        if run.get("tau_grains") is not None:
            lines.append(_fit_line("tau of distinct grains", run["tau_grains"]))
        if run.get("tau_path") is not None:
            lines.append(_fit_line("tau of path / delta", run["tau_path"]))
        lines.append(_arch_line("arches, first snapshot", run["arches_initial"]))
        lines.append(_arch_line("arches, last snapshot", run["arches_final"]))
        lines.append(_order_line("bond order, first snapshot", run["order_initial"]))
        lines.append(_order_line("bond order, last snapshot", run["order_final"]))
    for group in result["scaling"]:
        widths = ", ".join(f"{w:g}" for w in group["widths"])
        lines.append(f"finite-size scaling, engine {group['engine']}, L = {widths}:")
        for key, name in (("size_moments", "s"), ("lifetime_moments", "t")):
            moments = group[key]
            if moments.get("error"):
                lines.append(f"  {name}: {moments['error']}")
                continue
            lines.append(
                f"  {name}: D = {format_value_error(moments['D'], moments['D_error'])},"
                f" tau = {format_value_error(moments['tau'], moments['tau_error'])}"
                f" (moments q in {moments['q_fit'][0]}-{moments['q_fit'][1]})"
            )
        for key, name in (("direct_tau_s", "tau_s"), ("direct_tau_t", "tau_t")):
            pairs = "; ".join(f"L={w:g}: {format_value_error(a, e)}" for w, a, e in group[key])
            lines.append(f"  direct {name}: {pairs}")
    return "\n".join(lines)
