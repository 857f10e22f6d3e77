"""The validation report: every number from the runs, every figure from the data.

Only this module writes figures to files (``plot_*`` functions elsewhere return
Axes).  Every value in the tables is read from the runs of the plan through
:func:`comparison.report.analyze.analyze_run`; nothing is typed in but the paper's own
numbers.
"""

from __future__ import annotations

import json
import math
import os
import platform
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import NamedTuple

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from comparison import paper
from comparison._common import format_value_error
from comparison._version import __version__
from comparison.measure.arches import arch_statistics
from comparison.measure.fits import fit_power_law, straight_part
from comparison.measure.packing import packing_fraction, profile_bulk
from comparison.paper import PaperValue, verdict
from comparison.report.analyze import analyze_run
from comparison.report.compare import engine_cells, pair_cells
from comparison.report.plan import (
    Plan,
    first_snapshot,
    last_snapshot,
    load_series,
    paper_scale_folders,
    today,
)
from comparison.report.plots import plot_arches, plot_collapse, plot_distribution

__all__ = ["write_report"]

DPI = 110

#: The initial deposits hold the grains that cover L x L at the paper's initial packing
#: fraction to two digits (0.82), :data:`comparison.paper.INITIAL_PACKING`.
INITIAL_FILL = round(paper.INITIAL_PACKING.value, 2)


def _figure(width: float = 6.0, height: float = 4.5) -> Figure:
    figure = Figure(figsize=(width, height))
    FigureCanvasAgg(figure)
    return figure


def _save(figure: Figure, path: Path) -> str:
    figure.tight_layout()
    figure.savefig(path, dpi=DPI)
    return path.name


def _steady(result: dict) -> tuple[float | None, float | None]:
    steady = result["packing"]["steady"]
    if not steady:
        return None, None
    return steady["mean"], steady["error"]


def _tau(result: dict, key: str) -> tuple[float | None, float | None]:
    fit = result.get(key)
    if not fit or fit.get("alpha") is None:
        return None, None
    # Block-bootstrap error (correlated events); the Fisher error for results without it.
    error = fit.get("correlated_error")
    return fit["alpha"], error if error is not None else fit["alpha_error"]


def _tau_text(result: dict, key: str) -> str:
    """The fitted exponent for a table, marked when it sits at the edge of the search range."""
    text = format_value_error(*_tau(result, key))
    fit = result.get(key) or {}
    return f"{text} (at the search bound)" if fit.get("at_bound") else text


def _initial_grains(plan: Plan) -> int:
    """Grains of the initial disc deposits: L x L covered at :data:`INITIAL_FILL`."""
    from pseudo.discs import DEFAULT_RADIUS

    width = plan.initial_width
    return int(round(INITIAL_FILL * width * width / (math.pi * DEFAULT_RADIUS**2)))


def _initial_packings(plan: Plan) -> tuple[float, float, int]:
    from pseudo.discs import DiscPile

    width = plan.initial_width
    grains = _initial_grains(plan)
    values = [packing_fraction(DiscPile.deposit(grains=grains, width=width, rng=seed).snapshot())
              for seed in range(plan.initial_seeds)]
    return float(np.mean(values)), float(np.std(values, ddof=1) / np.sqrt(len(values))), grains


def _initial_lattice(plan: Plan) -> tuple[float, float, list[float]]:
    """Initial density of the lattice deposit, mean and standard error over deposits.

    The deposits are those of the plan's model-A run (same L and N) at the seeds
    ``0 .. initial_seeds - 1``, measured in the common bulk band.
    """
    from comparison.runs import engines

    spec = plan.main["lattice-a"]
    values = [packing_fraction(engines.deposit(spec.engine, grains=spec.grains,
                                               width=spec.width, rng=seed).snapshot())
              for seed in range(plan.initial_seeds)]
    return (float(np.mean(values)), float(np.std(values, ddof=1) / np.sqrt(len(values))),
            values)


def _over_seeds(plan: Plan, results: dict, role: str) -> tuple[float | None, float | None, str]:
    """Plateau of ``role`` as the mean over its seeds, its error, and where it comes from.

    The error is the larger of the propagated block errors of the runs and the
    standard error of the mean between seeds (the rule of
    :meth:`comparison.report.distributions.PooledDistributions.steady_packing`).  Runs
    without a plateau are left out and counted.
    """
    specs = plan.seeds_of(role)
    plateaus = [(spec.seed, _steady(results[spec.name])) for spec in specs]
    found = [(seed, mean, error) for seed, (mean, error) in plateaus if mean is not None]
    spec = specs[0]
    where = f"L = {spec.width}, N = {spec.grains}, {spec.events} events"
    if not found:
        return None, None, f"{where}, seeds {_seed_list(specs)}: no plateau"
    means = np.array([mean for _, mean, _ in found])
    errors = np.array([error for _, _, error in found])
    error = float(np.sqrt(np.sum(errors**2)) / means.size)
    if means.size >= 2:
        error = max(error, float(np.std(means, ddof=1) / np.sqrt(means.size)))
    each = ", ".join(f"{mean:.3f}" for _, mean, _ in found)
    where += f"; mean of seeds {', '.join(str(seed) for seed, _, _ in found)} ({each})"
    if len(found) < len(specs):
        where += f"; {len(specs) - len(found)} run(s) without a plateau left out"
    return float(means.mean()), error, where


def _seed_list(specs) -> str:
    return ", ".join(str(spec.seed) for spec in specs)


def _figure1(plan: Plan, path: Path) -> tuple[str, str]:
    """The paper's Fig. 1: a typical avalanche (undisturbed, displaced, removed, replaced)."""
    from pseudo.discs import DiscPile

    width, grains, warmup = plan.figure1
    seed = 1
    pile = DiscPile.deposit(grains=grains, width=width, rng=seed)
    sizes = [pile.avalanche().grains for _ in range(warmup)]
    typical = float(np.median([s for s in sizes if s > 0]))
    extra = 0
    while True:
        before = pile.snapshot()
        event = pile.avalanche()
        extra += 1
        if 0.5 * typical <= event.grains <= 1.5 * typical or extra > 500:
            break
    after = pile.snapshot()
    figure = _figure(6.0, 5.5)
    ax = figure.add_subplot()
    moved = np.zeros(after.n, dtype=bool)
    moved[event.moved] = True
    moved[event.removed] = False
    radius = after.radius
    for k in range(after.n):
        if k == event.removed:
            continue
        ax.add_patch(Circle((after.x[k], after.y[k]), radius, fill=bool(moved[k]),
                            facecolor="tab:blue" if moved[k] else "none",
                            edgecolor="black" if not moved[k] else "tab:blue", lw=0.5))
    ax.add_patch(Circle(event.removed_xy, radius, facecolor="black", edgecolor="black",
                        label="removed"))
    ax.add_patch(Circle(event.replaced_xy, radius, facecolor="tab:orange", edgecolor="black",
                        hatch="///", label="replaced"))
    ax.plot([], [], "o", mfc="none", mec="black", label="undisturbed")
    ax.plot([], [], "o", color="tab:blue", label="displaced")
    ax.set_xlim(0, after.width)
    ax.set_ylim(0, max(after.y.max(), before.y.max()) + 2 * radius)
    ax.set_aspect("equal")
    ax.set_xlabel("x (cells)")
    ax.set_ylabel("y (cells)")
    ax.set_title(f"L = {width}, N = {grains}: {event.grains} grains displaced, "
                 f"{event.size} moves, lifetime {event.lifetime}")
    ax.legend(loc="upper right", fontsize=7, framealpha=0.9)
    _save(figure, path)
    how = (f"`DiscPile.deposit(grains={grains}, width={width}, rng={seed})`, {warmup} avalanches, "
           f"then the next avalanche within half of the median size ({extra} more)")
    return path.name, how


def _write_distribution_figure(run_dir: Path, result: dict, path: Path, title: str) -> str:
    table = _events(run_dir, result)
    figure = _figure(10.0, 4.0)
    for index, (column, key, variable) in enumerate((("size", "tau_s", "s"),
                                                     ("lifetime", "tau_t", "t"))):
        ax = figure.add_subplot(1, 2, index + 1)
        values = table[column]
        values = values[values > 0]
        fit = _refit(values, result, key)
        plot_distribution(values, fit=fit, ax=ax, variable=variable, label=title)
        ax.set_title(f"{title}: D({variable})")
    return _save(figure, path)


def _events(run_dir: Path, result: dict) -> dict[str, np.ndarray]:
    from comparison.runs.io import read_run_events

    table, _complete = read_run_events(run_dir)
    start = result["packing"]["steady"]["start_event"] if result["packing"]["steady"] else 0
    return {name: table[name].to_numpy()[start:] for name in ("size", "grains", "lifetime")}


def _refit(values: np.ndarray, result: dict, key: str):
    fit = result.get(key)
    if not fit or fit.get("xmin") is None or values.size == 0:
        return None
    return fit_power_law(values, xmin=fit["xmin"], bootstrap=0)


def _straight_fit(run_dir: Path, result: dict, column: str):
    """(alpha, block-bootstrap error, window, alpha range over the accepted upper ends)."""
    values = _events(run_dir, result)[column]
    part = straight_part(values[values > 0])
    if part.fit is None:
        return None, None, None, None
    fit = part.fit
    return fit.alpha, fit.correlated_error, (fit.xmin, fit.xmax), part.scan.alpha_range()


def _band_text(alphas) -> str:
    return "" if alphas is None else f"; alpha {alphas[0]:.2f}-{alphas[1]:.2f} over accepted upper ends"


@dataclass
class ReportInputs:
    """What every section reads: the report's folder, the plan, and the runs' analyses.

    Attributes
    ----------
    out : Path
        The report's folder; the runs are in ``out/runs/NAME``, the figures go to ``out``.
    plan : Plan
    results : dict
        Run name -> :func:`comparison.report.analyze.analyze_run` of ``out/runs/NAME``.
    command : str
        The command that remakes the report from its folder (printed in the header).
    paper_scale : sequence of PooledDistributions
        Disc runs at the paper's N, one pool per model.
    """

    out: Path
    plan: Plan
    results: dict[str, dict]
    command: str
    paper_scale: tuple = ()
    compares: tuple = ()

    @property
    def runs(self) -> Path:
        return self.out / "runs"

    def of(self, role: str) -> dict:
        """The analysis of the main run of ``role``."""
        return self.results[self.plan.main[role].name]

    def size(self, role: str) -> str:
        spec = self.plan.main[role]
        return f"L = {spec.width}, N = {spec.grains}, {spec.events} events, seed {spec.seed}"

    @cached_property
    def summary(self) -> list[SummaryRow]:
        """The summary table's rows (measured once: the differences section reads them too)."""
        return summary_rows(self)


class SummaryRow(NamedTuple):
    """One row of the summary: the paper's value beside the measured one, and the verdict."""

    quantity: str
    paper: str
    measured: str
    where: str
    verdict: str


def _summary_row(quantity: str, quoted: PaperValue, measured: float | None,
                 error: float | None, where: str, note: str = "") -> SummaryRow:
    return SummaryRow(quantity, str(quoted), format_value_error(measured, error) + note, where,
                      verdict(measured, error, quoted))


def _bound(result: dict, key: str) -> str:
    return " (at the search bound)" if (result.get(key) or {}).get("at_bound") else ""


def summary_rows(inputs: ReportInputs) -> list[SummaryRow]:
    """Every number of the paper beside the value measured from the plan's runs."""
    plan, results, runs = inputs.plan, inputs.results, inputs.runs
    main = plan.main
    discs = inputs.of("discs")
    initial, initial_error, initial_grains = _initial_packings(plan)
    rows = [
        _summary_row("initial packing fraction (discs)", paper.INITIAL_PACKING, initial,
                     initial_error,
                     f"L = {plan.initial_width}, N = {initial_grains}, "
                     f"{plan.initial_seeds} deposits"),
        _summary_row("initial packing fraction, literature (large systems)",
                     paper.INITIAL_PACKING_LITERATURE, initial, initial_error,
                     f"L = {plan.initial_width}, {plan.initial_seeds} deposits"),
        _summary_row("steady packing fraction (discs)", paper.STEADY_PACKING,
                     *_over_seeds(plan, results, "discs")),
        _summary_row("tau_s (discs)", paper.TAU_S, *_tau(discs, "tau_s"), inputs.size("discs"),
                     _bound(discs, "tau_s")),
        _summary_row("tau_t (discs)", paper.TAU_T, *_tau(discs, "tau_t"), inputs.size("discs"),
                     _bound(discs, "tau_t")),
    ]
    for column, key, quoted in (("size", "tau_s", paper.TAU_S),):
        alpha, alpha_error, window, band = _straight_fit(runs / main["discs"].name, discs, column)
        if window is not None:
            rows.append(_summary_row(
                f"{key} (discs), straight part below the system-spanning peak", quoted,
                alpha, alpha_error,
                f"{inputs.size('discs')}; {window[0]:g} <= {column} <= {window[1]:g}"
                f"{_band_text(band)}"))
    for pool in inputs.paper_scale:
        rows += _paper_scale_rows(pool)
    lattice_initial, lattice_initial_error, _ = _initial_lattice(plan)
    lattice_spec = main["lattice-a"]
    model_a, model_b = inputs.of("lattice-a"), inputs.of("lattice-b")
    rows += [
        _summary_row("initial density (lattice)", paper.INITIAL_DENSITY_LATTICE,
                     lattice_initial, lattice_initial_error,
                     f"L = {lattice_spec.width}, N = {lattice_spec.grains}, "
                     f"{plan.initial_seeds} deposits"),
        _summary_row("steady density, model A", paper.STEADY_DENSITY_A,
                     *_over_seeds(plan, results, "lattice-a")),
        _summary_row("steady density, model B", paper.STEADY_DENSITY_B,
                     *_over_seeds(plan, results, "lattice-b")),
        _summary_row("tau_s, model A", paper.TAU_S_A, *_tau(model_a, "tau_s"),
                     inputs.size("lattice-a")),
        _summary_row("tau_t, model A", paper.TAU_T_A, *_tau(model_a, "tau_t"),
                     inputs.size("lattice-a")),
        _summary_row("tau_s, model B", paper.TAU_S_B, *_tau(model_b, "tau_s"),
                     inputs.size("lattice-b")),
        _summary_row("tau_t, model B", paper.TAU_T_B, *_tau(model_b, "tau_t"),
                     inputs.size("lattice-b")),
    ]
    return rows


def _paper_scale_rows(pool) -> list[SummaryRow]:
    """The summary rows of one pool of disc runs at the paper's N."""
    scale = (f"L = {pool.width}, N = {pool.grains}, {pool.n_events} steady avalanches "
             f"pooled from {len(pool.runs)} run{'s' if len(pool.runs) > 1 else ''}")
    which = "paper's N" + (f", {pool.label}" if pool.label else "")
    rows = [_summary_row(f"steady packing fraction (discs, {which})", paper.STEADY_PACKING,
                         *pool.steady_packing(), scale)]
    for column, key, quoted in (("size", "tau_s", paper.TAU_S),
                                ("lifetime", "tau_t", paper.TAU_T)):
        fits = pool.fits(column)
        if fits["ks"] is not None:
            rows.append(_summary_row(f"{key} (discs, {which})", quoted, fits["ks"].alpha,
                                     fits["ks"].correlated_error, scale,
                                     " (at the search bound)" if fits["ks"].at_bound else ""))
        if fits["straight"] is not None:
            window = (f"{fits['straight'].xmin:g} <= {column} <= {fits['straight'].xmax:g}"
                      + _band_text(fits["scan"].alpha_range()))
            rows.append(_summary_row(
                f"{key} (discs, {which}), straight part below the system-spanning peak",
                quoted, fits["straight"].alpha, fits["straight"].correlated_error,
                f"{scale}; {window}"))
    return rows


def header_section(inputs: ReportInputs) -> list[str]:
    """Title, the command that made the report, and the verdict rule."""
    return [
        "# Validation report: internal avalanches (Manna and Khakhar 1998)",
        "",
        f"Produced by `{inputs.command}` (from the report's folder) with internal-avalanches "
        f"{__version__} on {today()} "
        f"({os.cpu_count()} cores, Python {platform.python_version()}), "
        f"plan `{inputs.plan.label}`.",
        "Every number below is read from the runs listed under *Provenance*; each run is "
        "reproduced by the command printed beside it.",
        "",
        "Verdict: *agrees* when the measured value lies within two combined standard errors "
        f"of the paper's (the paper's +- {paper.STEADY_PACKING.error} on densities; "
        f"+- {paper.PAPER_EXPONENT_ERROR} assumed on exponents, "
        "which it quotes as 'approximately'); *no error measured* when the value has no "
        "error, whose difference from the paper is then given without a verdict.",
        "",
    ]


def summary_section(inputs: ReportInputs) -> list[str]:
    """The table of the paper's numbers beside the measured ones."""
    return [
        "## Summary",
        "",
        "| quantity | paper | measured | system | verdict |",
        "|---|---|---|---|---|",
        *[f"| {q} | {p} | {m} | {w} | {v} |" for q, p, m, w, v in inputs.summary],
        "",
    ]


def _end_packing(runs: Path, spec) -> tuple[float, None]:
    """The packing fraction after the last event of ``spec``'s run (one value, no error)."""
    return float(load_series(runs / spec.name)[-1]), None


def _mean_grains(runs: Path, spec) -> tuple[float | None, float | None]:
    """Mean grains displaced per avalanche over every event of the run, and its error.

    The error is the largest block standard error (blocks of 1, 2, 4, ... events,
    :func:`comparison.measure.plateau.block_standard_errors`): successive avalanches
    of one pile are correlated.
    """
    from comparison.measure.plateau import block_standard_errors
    from comparison.runs.io import read_run_events

    grains = read_run_events(runs / spec.name)[0]["grains"].to_numpy(dtype=np.float64)
    if grains.size == 0:
        return None, None
    _, errors = block_standard_errors(grains)
    if errors.size:
        return float(grains.mean()), float(errors.max())
    if grains.size >= 2:
        return float(grains.mean()), float(np.std(grains, ddof=1) / np.sqrt(grains.size))
    return float(grains.mean()), None


def _plateau_text(result: dict, spec) -> str:
    """The plateau of a run, or an honest "no plateau within K events"."""
    steady = result["packing"]["steady"]
    if not steady:
        return f"no plateau within {spec.events} events ({result['packing']['note']})"
    if not steady["reached"]:
        return (f"no plateau within {spec.events} events (the MSER-5 cut, event "
                f"{steady['start_event']}, is at the edge of its range; mean after it "
                f"{steady['mean']:.3f})")
    return (f"{format_value_error(steady['mean'], steady['error'])} from event "
            f"{steady['start_event']}")


def _order_cell(result: dict, key: str) -> str:
    """``first -> last`` of a bond-order field, ``n/a`` where a snapshot has none."""
    values = []
    for which in ("order_initial", "order_final"):
        order = result.get(which)
        values.append("n/a" if not order else f"{order[key]:.3f}")
    return " -> ".join(values)


def reference_section(inputs: ReportInputs) -> list[str]:
    """The rigid-body references (pymunk, LAMMPS) beside the disc engine with walls (same L, N)."""
    main, runs = inputs.plan.main, inputs.runs
    roles = ["reference", *(["reference-lammps"] if "reference-lammps" in main else []),
             "discs-walls-reference-size"]
    headers = {"reference": "reference (pymunk)",
               "reference-lammps": "LAMMPS DEM, walls, sequential pour",
               "discs-walls-reference-size": "disc pseudo-dynamics, walls"}
    rows = []
    for label, get in (("poured / deposited packing fraction",
                        lambda role: (inputs.of(role)["packing"]["initial"], None)),
                       ("packing fraction after the last event",
                        lambda role: _end_packing(runs, main[role])),
                       ("steady packing fraction", lambda role: _steady(inputs.of(role))),
                       ("mean grains displaced per avalanche (every event)",
                        lambda role: _mean_grains(runs, main[role])),
                       ("tau_s", lambda role: _tau(inputs.of(role), "tau_s")),
                       ("tau_t", lambda role: _tau(inputs.of(role), "tau_t"))):
        rows.append([label, *(format_value_error(*get(role)) for role in roles)])
    sizes = "; ".join(f"{headers[role]}: {main[role].events} events, seed {main[role].seed}"
                      for role in roles)
    return [
        "### Rigid-body references beside the disc engine with walls (same L and N)",
        "",
        f"L = {main['reference'].width}, N = {main['reference'].grains}, walls; {sizes}.  "
        "Both references pour one disc at a time.  The mean size is of distinct grains "
        "displaced (more than a tenth of a diameter for the references), its error the "
        "largest block standard error.",
        "",
        "| quantity | " + " | ".join(headers[role] for role in roles) + " |",
        "|---|" + "---|" * len(roles),
        *["| " + " | ".join(row) + " |" for row in rows],
        "",
    ]


#: The disc runs (no lattice) whose bond order the DEM section lists, in this order.
ORDER_ROLES = ("discs", "discs-walls", "dem-discs", "dem", "reference", "reference-lammps",
               "discs-walls-reference-size")


def dem_section(inputs: ReportInputs) -> list[str]:
    """The LAMMPS DEM beside the disc pseudo-dynamics (periodic, same L and N), and psi_6.

    Then the bond order (:func:`comparison.measure.order.bond_order`) of the first and
    last snapshots of every main disc run.
    """
    main, runs = inputs.plan.main, inputs.runs
    lines = ["### DEM reference (LAMMPS) beside the disc pseudo-dynamics (periodic, same L and N)",
             ""]
    if "dem" in main and "dem-discs" in main:
        dem, discs = main["dem"], main["dem-discs"]
        roles = ("dem-discs", "dem")
        rows = [
            ("deposit / poured packing fraction",
             *(format_value_error(inputs.of(role)["packing"]["initial"]) for role in roles)),
            ("packing fraction after the last event",
             *(format_value_error(*_end_packing(runs, main[role])) for role in roles)),
            ("plateau of the packing fraction",
             *(_plateau_text(inputs.of(role), main[role]) for role in roles)),
            ("mean grains displaced per avalanche (every event)",
             *(format_value_error(*_mean_grains(runs, main[role])) for role in roles)),
            ("mean modulus of psi_6 in the bulk band, first -> last snapshot",
             *(_order_cell(inputs.of(role), "mean_abs_psi6") for role in roles)),
            ("fraction with six neighbours, first -> last snapshot",
             *(_order_cell(inputs.of(role), "six_neighbour_fraction") for role in roles)),
        ]
        lines += [
            f"L = {dem.width}, N = {dem.grains}, periodic in x, {dem.events} events each, "
            f"seed {dem.seed} (disc pseudo-dynamics: {discs.events} events, seed "
            f"{discs.seed}).  LAMMPS: the engine's defaults (Hookean contacts with tangential "
            "history, mu = 0.5, restitution 0.1, no rolling friction, rain pour; "
            "`reference.lammps`).  The pseudo-dynamics deposits by its own rule; the "
            "LAMMPS pile is poured and relaxed.  Grains displaced: the pseudo-dynamics "
            "counts every disc that moved, LAMMPS every disc whose centre moved more than "
            "a tenth of a diameter.",
            "",
            "| quantity | disc pseudo-dynamics | LAMMPS DEM |",
            "|---|---|---|",
            *[f"| {q} | {a} | {b} |" for q, a, b in rows],
            "",
        ]
    else:
        lines += ["This plan has no periodic DEM run.", ""]
    lines += dem_chains_lines(inputs.out)
    lines += [
        "#### Bond-orientational order of the disc runs",
        "",
        "psi_6(j) = (1/n_j) sum_k exp(6 i theta_jk) over the n_j discs within 1.1 diameters "
        "of disc j (minimum image in x when periodic), over the discs whose centres lie in "
        "the common bulk band (`comparison.measure.order.bond_order`): the mean modulus "
        "of psi_6 is 1 for hexagonal order and about 1/sqrt(n_j) for random bond angles; "
        "the modulus of the mean psi_6 is near 1 only when one crystal orientation fills "
        "the band.  Each "
        "cell: first snapshot -> last snapshot.",
        "",
        "| run | engine | boundary | L, N, events | mean modulus of psi_6 "
        "| modulus of the mean psi_6 | fraction with six neighbours |",
        "|---|---|---|---|---|---|---|",
    ]
    for role in ORDER_ROLES:
        if role not in main:
            continue
        spec, result = main[role], inputs.of(role)
        boundary = first_snapshot(runs / spec.name).boundary  # the engine's default if unset
        lines.append(f"| {spec.name} | {spec.engine} | {boundary} | {spec.width}, "
                     f"{spec.grains}, {spec.events} | "
                     f"{_order_cell(result, 'mean_abs_psi6')} | "
                     f"{_order_cell(result, 'global_psi6')} | "
                     f"{_order_cell(result, 'six_neighbour_fraction')} |")
    lines.append("")
    return lines


def compare_section(inputs: ReportInputs) -> list[str]:
    """The engines' responses to the same removals from the same starts (``compare.json``)."""
    spec = inputs.plan.compare
    if spec is None:
        return []
    document = json.loads((inputs.out / "compare" / spec.name / "compare.json").read_text())
    lines = [
        "### The same removal in every engine (event-by-event comparison)",
        "",
        f"`{spec.command()}`",
        "",
        f"L = {spec.width}, N = {spec.grains}, {spec.boundary}; {document['removals']} floor "
        f"grains drawn from {document['starts']} pseudo-dynamics deposits (seeds "
        f"{spec.seed} to {spec.seed + spec.starts - 1}), each removed in every engine from "
        "that engine's own settling of the same deposit and relaxed once (no "
        f"re-deposition).  Displaced: moved more than {document['threshold_diameters']:g} "
        "diameters, one threshold for every engine.  The median Jaccard overlap of the "
        "displaced sets has a 95 % bootstrap interval (1000 resamples of the removals); "
        "removals where both engines move nothing count as Jaccard 1, so the median "
        "over the removals where something moves is given beside it.",
        "",
        "| pair | median Jaccard [95 %] | where something moves [95 %] | one moves nothing, "
        f"the other > {document['disagree_size']} grains | both nothing | size correlation "
        "(Spearman) |",
        "|---|---|---|---|---|---|",
    ]

    for pair, row in document["pairs"].items():
        lines.append(f"| {pair} | {pair_cells(row)} |")
    lines += ["", "| engine | largest settling of the starts (d) | median settling (d) | "
              "mean displaced | removals with nothing displaced |", "|---|---|---|---|---|"]
    for name, row in document["engines_summary"].items():
        lines.append(f"| {name} | {engine_cells(row)} |")
    lines += ["", f"Figures and tables: `compare/{spec.name}/compare.md`.", ""]
    return lines


def extra_compares_section(inputs: ReportInputs) -> list[str]:
    """Comparisons made beforehand (``validate --compares``): one row per pair, with the
    command of each beside it."""
    if not inputs.compares:
        return []
    lines = ["### The same removals at larger sizes (comparisons made beforehand)", "",
             "Each made by the command below it (run where its folder lies, "
             "`compares/NAME` beside this report); the columns as above.", "",
             "| comparison | start | removals | pair | median Jaccard [95 %] | where something "
             "moves [95 %] | one moves nothing, the other > 10 | both nothing | size "
             "Spearman |", "|---|---|---|---|---|---|---|---|---|"]

    for folder, document in inputs.compares:
        start = document.get("start")
        start_text = (f"snapshot {start['path']} ({start['source']})"
                      if isinstance(start, dict) and start.get("path")
                      else f"{document['starts']} deposit(s)")
        for pair, row in document["pairs"].items():
            lines.append(f"| {folder} | {start_text} | {document['removals']} | {pair} | "
                         f"{pair_cells(row)} |")
    lines.append("")
    starts = []
    for folder, document in inputs.compares:
        lines.append(f"- {folder}: `{document['command']}`")
        if document.get("start_command") and document["start_command"] not in starts:
            starts.append(document["start_command"])
    if starts:
        lines += ["", "The start snapshots come from the runs made by:", "",
                  *[f"- `{command}`" for command in starts]]
    return [*lines, ""]


def figures_heading(inputs: ReportInputs) -> list[str]:  # noqa: ARG001 (a section's signature)
    return ["## Figures", ""]


def figure1_section(inputs: ReportInputs) -> list[str]:
    """The paper's Fig. 1, a typical avalanche, drawn from a new pile."""
    name, how = _figure1(inputs.plan, inputs.out / "fig1-avalanche.png")
    return [
        "### Fig. 1 of the paper: a typical avalanche",
        "",
        f"![a typical avalanche]({name})",
        "",
        f"Open circles: undisturbed grains; blue: displaced; black: the removed grain (at the "
        f"floor); hatched orange: where it was re-deposited.  Made from {how}.",
        "",
    ]


def figure2_section(inputs: ReportInputs) -> list[str]:
    """The paper's Fig. 2: D(s) and D(t) of the discs, the lattice, and at the paper's N."""
    out, runs, main = inputs.out, inputs.runs, inputs.plan.main
    discs = _write_distribution_figure(runs / main["discs"].name, inputs.of("discs"),
                                       out / "fig2-distributions-discs.png", "discs")
    lattice = _lattice_distributions(runs, main, {role: inputs.of(role) for role in main},
                                     out / "fig2-distributions-lattice.png")
    lines = [
        "### Fig. 2 of the paper: avalanche size and lifetime distributions",
        "",
        f"![D(s) and D(t), discs]({discs})",
        "",
        f"![D(s) and D(t), lattice A and B]({lattice})",
        "",
        "Log-binned distributions of the steady-state events with the fitted power law "
        "(discrete maximum likelihood, lower cutoff by the Kolmogorov-Smirnov distance).",
        "",
    ]
    for index, pool in enumerate(inputs.paper_scale):
        from comparison.report.distributions import plot_pooled

        name = "fig2-paper-scale.png" if index == 0 else f"fig2-paper-scale-{index + 1}.png"
        plot_pooled(pool, out / name)
        options = f" with {pool.label}" if pool.label else " (default dynamics)"
        lines += [
            f"![D(s), D(t), D(n) at the paper's N{options}]({name})",
            "",
            f"Disc engine at the paper's size{options}: {pool.n_events} steady-state "
            f"avalanches (each run cut at its plateau start) pooled from {len(pool.runs)} "
            "independent run(s); fits as in `avalanches distributions` (the straight part is "
            "the widest window below the first rise of D over which a chi-square test at 5% "
            "does not reject a power law; the band spans alpha over the accepted upper ends; "
            "errors by block bootstrap).  Dashed: the paper's slopes.",
            "",
        ]
    return lines


def figure4_section(inputs: ReportInputs) -> list[str]:
    """The paper's Fig. 4: a steady configuration of model A with its arches, and the discs'."""
    out, runs, main = inputs.out, inputs.runs, inputs.plan.main
    figure = _figure(6.5, 6.5)
    plot_arches(last_snapshot(runs / main["lattice-a"].name), ax=figure.add_subplot())
    lattice = _save(figure, out / "fig4-lattice-a-arches.png")
    figure = _figure(7.0, 6.0)
    plot_arches(last_snapshot(runs / main["discs"].name), ax=figure.add_subplot())
    discs = _save(figure, out / "arches-discs-steady.png")
    return [
        "### Fig. 4 of the paper: a steady configuration of model A, arches highlighted",
        "",
        f"![model A arches]({lattice})",
        "",
        f"![disc arches]({discs})",
        "",
    ]


def packing_series_section(inputs: ReportInputs) -> list[str]:
    """Packing fraction and lattice density against avalanches per grain, every seed."""
    name = _packing_figure(inputs.runs, inputs.plan, inputs.results,
                           inputs.out / "packing-series.png")
    return [
        "### Packing fraction against avalanches per grain",
        "",
        f"![packing fraction series]({name})",
        "",
    ]


def profile_section(inputs: ReportInputs) -> list[str]:
    """phi(y) of the disc runs, and the bulk band beside the profile's middle half."""
    name = _profile_figure(inputs.runs, inputs.plan, inputs.paper_scale,
                           inputs.out / "density-profile.png")
    return [
        "### Where the pile loosens: packing fraction against height",
        "",
        f"![density profile]({name})",
        "",
        "Area fraction in horizontal slabs one diameter high (`comparison.measure.packing."
        "density_profile`), of the deposits and of the last snapshots of every seed of the "
        "main disc run.  The bulk band of every engine (`comparison.measure.packing.default_band`) "
        "runs from the top of the floor layer to one diameter below the lowest point of the "
        "surface; where the profile is not flat, its mean depends on how tall the pile is.  "
        "The profile value (`comparison.measure.packing.profile_bulk`) is the mean of the slabs in "
        "the middle half of the pile, a quarter of its height away from floor and surface.",
        "",
        "| run | state | band (mean over seeds; each seed) | profile, middle half | seeds |",
        "|---|---|---|---|---|",
        *_band_and_profile_rows(inputs.runs, inputs.plan),
        "",
    ]


def arch_sizes_section(inputs: ReportInputs) -> list[str]:
    """Arch size distributions of the steady states."""
    name = _arch_size_figure(inputs.runs, inputs.plan.main, inputs.out / "arch-sizes.png")
    return ["### Arch size distributions", "", f"![arch sizes]({name})", ""]


def scaling_section(inputs: ReportInputs) -> list[str]:
    """Finite-size scaling of model A: the collapse and the moment analysis."""
    name, text = _collapse_figure(inputs.runs, inputs.plan, inputs.results,
                                  inputs.out / "fss-collapse.png")
    return ["### Finite-size scaling", "", f"![collapse]({name})", "", text, ""]


def dynamics_choices_section(inputs: ReportInputs) -> list[str]:
    """One dynamics choice at a time: the steady packing fraction and the exponents."""
    rows, name = _choices(inputs.runs, inputs.plan, inputs.results,
                          inputs.out / "dynamics-choices.png")
    return [
        "## Dynamics choices (one choice at a time, same L, N, events, seed)",
        "",
        "The support gap is the largest gap at which a disc still counts as supported during "
        "avalanches (`--support-gap`); the default is exact contact up to rounding.  The "
        "friction rows are the rigid-body reference (its own, smaller L and N; see Provenance).",
        "",
        "| choice | value | steady packing fraction | tau_s | tau_t |",
        "|---|---|---|---|---|",
        *[f"| {c} | {v} | {p} | {s} | {t} |" for c, v, p, s, t in rows],
        "",
        f"![dynamics choices]({name})",
        "",
    ]


#: The long DEM chains beside the pseudo-dynamics (``avalanches side-by-side``), relative
#: to the report's folder (``reports/validation`` beside ``reports/dem``).
DEM_CHAINS = Path("..") / "dem" / "periodic" / "side-by-side.json"


def dem_chains_lines(out: Path) -> list[str]:
    """The long DEM chains' table, read from ``../dem/periodic/side-by-side.json`` when it
    is there (made beforehand: the chains take CPU-hours)."""
    path = Path(out) / DEM_CHAINS
    if not path.is_file():
        return []
    document = json.loads(path.read_text())
    lines = [f"The long chains, from [`../dem/periodic/side-by-side.md`]"
             f"({DEM_CHAINS.with_suffix('.md').as_posix()}) (made by `{document['command']}`; "
             "the runs' commands are there):", "",
             "| group | runs | steady avalanches | poured | plateau | mean grains displaced | "
             "psi_6, first -> last | six neighbours, first -> last |",
             "|---|---|---|---|---|---|---|---|"]
    for group in document["groups"]:
        if group["deposits"]:
            continue
        events = ", ".join(str(run["events"]) + ("" if run["complete"] else " (running)")
                           for run in group["runs"])
        order = group["order"]

        def first_last(key, order=order):
            return " -> ".join("n/a" if order[when] is None or order[when][key] is None
                               else f"{order[when][key]:.2f}" for when in ("initial", "final"))

        lines.append(
            f"| {group['name']} | {len(group['runs'])} ({events} events) | "
            f"{group['steady_events']} | {format_value_error(group['initial'], group['initial_error'])} | "
            f"{format_value_error(group['steady']['mean'], group['steady']['error'])} | "
            f"{format_value_error(group['mean_grains']['mean'], group['mean_grains']['error'])} | "
            f"{first_last('mean_abs_psi6')} | {first_last('six_neighbour_fraction')} |")
    return [*lines, ""]


#: Where the readings map lies, relative to the report's folder (``reports/validation``
#: beside ``reports/readings``).
READINGS_MAP = Path("..") / "readings" / "map.json"
#: The lattice automata's readings map, beside it.
LATTICE_READINGS_MAP = Path("..") / "readings" / "lattice" / "map.json"
#: Readings shown per lattice automaton.
LATTICE_READINGS_SHOWN = 3

#: Readings of the map shown in the report (the rest are in map.md).
READINGS_SHOWN = 6


def _pair_text(value) -> str:
    return "-" if not value else format_value_error(value[0], value[1])


def readings_section(inputs: ReportInputs) -> list[str]:
    """The readings map's ranking, read from ``../readings/map.json`` when it is there."""
    path = inputs.out / READINGS_MAP
    lines = ["## The readings map (every reading of the paper's unstated rules)", ""]
    if not path.is_file():
        return [*lines, "Not made beside this report (no `../readings/map.json`); "
                        "`docs/readings.md` says how to make it.", "",
                *_lattice_readings_lines(inputs)]
    document = json.loads(path.read_text())
    height = document["rank_height"]
    lines += [f"From [`../readings/map.md`]({READINGS_MAP.with_suffix('.md').as_posix()}) "
              f"(made by `{document['command']}`; its sweeps' commands are there).  Ranked "
              f"at the {document['heights'][height]} by the number of the paper's numbers "
              "reproduced within two combined errors (plateau, tau_s and tau_t by the "
              "straight part, the Fig. 1 share), then by the distance D (root mean square "
              "z-score).", "",
              "| rank | reading | agree | D | plateau | tau_s straight | Fig. 1 share |",
              "|---|---|---|---|---|---|---|"]
    ranked = [entry for entry in document["readings"] if entry["rank"] is not None]
    for entry in ranked[:READINGS_SHOWN]:
        found = entry["distance"][height]
        cell = entry["cells"].get(height, {})
        fig1 = entry["cells"].get("fig1", {})

        distance = "-" if found["D"] is None else f"{found['D']:.2f}"
        lines.append(f"| {entry['rank']} | `{entry['label']}` | "
                     f"{', '.join(found['agree']) or 'none'} | {distance} | "
                     f"{_pair_text(cell.get('plateau'))} | "
                     f"{_pair_text(cell.get('tau_s_straight'))} | "
                     f"{_pair_text(fig1.get('share'))} |")
    return [*lines, "", *_lattice_readings_lines(inputs)]


def _lattice_readings_lines(inputs: ReportInputs) -> list[str]:
    """The lattice readings map's first readings per model, when it is there."""
    path = inputs.out / LATTICE_READINGS_MAP
    if not path.is_file():
        return []
    document = json.loads(path.read_text())
    lines = [f"The lattice automata's readings, from "
             f"[`../readings/lattice/map.md`]({LATTICE_READINGS_MAP.with_suffix('.md').as_posix()})"
             f" (made by `{document['command']}`), each model against its own density and "
             "exponents:", "",
             "| model | rank | reading | agree | D | density | tau_s straight | "
             "tau_t straight |", "|---|---|---|---|---|---|---|---|"]
    for entry in document["readings"]:
        if entry["rank"] is None or entry["rank"] > LATTICE_READINGS_SHOWN \
                or entry["engine"] == "pseudo":
            continue
        height = document["rank_heights"][entry["engine"]]
        found = entry["distance"][height]
        cell = entry["cells"].get(height, {})
        distance = "-" if found["D"] is None else f"{found['D']:.2f}"
        lines.append(f"| {entry['engine']} | {entry['rank']} | `{entry['label']}` | "
                     f"{', '.join(found['agree']) or 'none'} | {distance} | "
                     f"{_pair_text(cell.get('plateau'))} | "
                     f"{_pair_text(cell.get('tau_s_straight'))} | "
                     f"{_pair_text(cell.get('tau_t_straight'))} |")
    return [*lines, ""]


def differences_section(inputs: ReportInputs) -> list[str]:
    """The differences from the paper, and what the runs say about them."""
    return [
        "## Where the code differs from the paper",
        "",
        *_differences(inputs.summary, inputs.runs, inputs.plan, inputs.results),
        "",
    ]


def provenance_section(inputs: ReportInputs) -> list[str]:
    """The command of every run, relative to the report's folder, and of the deposits."""
    plan, paper_scale = inputs.plan, inputs.paper_scale
    folders = paper_scale_folders([run.path for pool in paper_scale for run in pool.runs])
    lattice_spec = plan.main["lattice-a"]
    return [
        "## Provenance",
        "",
        "The runs are not kept with the report.  Every command below is run from the "
        "report's folder and remakes its run byte for byte (same seed); the command at the "
        "top then remakes every table and figure from them (it makes the runs of the plan "
        "itself when they are missing, but not the paper-scale runs, which take hours: make "
        "those first with their commands).",
        "",
        "| run | command | seed | events |",
        "|---|---|---|---|",
        *[f"| {spec.name} | `{spec.command()}` | {spec.seed} | {spec.events} |"
          for spec in plan.runs()],
        *([f"| {plan.compare.name} | `{plan.compare.command()}` | {plan.compare.seed} "
           f"| {plan.compare.total_removals} removals |"] if plan.compare else []),
        "",
        *[f"| paper scale{', ' + pool.label if pool.label else ''}, seed {run.seed} "
          f"| `{_relocated(run.command, folders[run.path])}` | {run.seed} | {run.events}"
          f"{'' if run.complete else ' so far (in progress; `--resume` continues it)'} |"
          for pool in paper_scale for run in pool.runs],
        "",
        f"Initial packing fraction: `DiscPile.deposit(grains={_initial_grains(plan)}, "
        f"width={plan.initial_width}, rng=seed)` for seeds 0 to {plan.initial_seeds - 1}.  "
        f"Initial lattice density: `comparison.runs.engines.deposit(\"{lattice_spec.engine}\", "
        f"grains={lattice_spec.grains}, width={lattice_spec.width}, rng=seed)` for seeds 0 "
        f"to {plan.initial_seeds - 1}, in the band of `comparison.measure.packing.default_band`.",
        "Figures and tables: the command at the top, which reuses these runs.",
        "",
    ]


#: The report, section by section, in order.  Each section is a function of the
#: :class:`ReportInputs` that returns its Markdown lines (and writes its figures);
#: a new section is one more function here.
SECTIONS: tuple[Callable[[ReportInputs], list[str]], ...] = (
    header_section,
    summary_section,
    reference_section,
    dem_section,
    compare_section,
    extra_compares_section,
    figures_heading,
    figure1_section,
    figure2_section,
    figure4_section,
    packing_series_section,
    profile_section,
    arch_sizes_section,
    scaling_section,
    dynamics_choices_section,
    readings_section,
    differences_section,
    provenance_section,
)


def write_report(out: Path, plan: Plan, *, command: str, paper_scale=(), compares=()) -> Path:
    """Analyse the plan's runs in ``out/runs`` and write ``out/report.md`` with figures.

    ``paper_scale`` holds :class:`comparison.report.distributions.PooledDistributions` of disc
    runs at the paper's N, one per model: their rows join the summary and their
    distributions get a figure each.  The report is the lines of :data:`SECTIONS`.
    """
    results = {spec.name: analyze_run(out / "runs" / spec.name) for spec in plan.runs()}
    inputs = ReportInputs(out, plan, results, command, tuple(paper_scale), tuple(compares))
    lines = [line for section in SECTIONS for line in section(inputs)]
    (out / "report.md").write_text("\n".join(lines))
    return out / "report.md"


def _relocated(command: str | None, folder: str) -> str:
    """A recorded ``avalanches run`` command with its ``--out`` set to ``folder``."""
    if not command:
        return f"(no command recorded; output folder {folder})"
    parts = command.split()
    if "--out" in parts and parts.index("--out") + 1 < len(parts):
        parts[parts.index("--out") + 1] = folder
    else:
        parts += ["--out", folder]
    return " ".join(parts)


#: An avalanche "spans the system" when it displaces at least this fraction of the grains.
SPANNING = 0.1


def _spanning(runs: Path, specs, results: dict) -> tuple[float, float, int]:
    """Over the steady avalanches of ``specs``: the fraction that displace at least
    :data:`SPANNING` of the grains, the median fraction of grains displaced, and how
    many avalanches that is."""
    fractions = []
    for spec in specs:
        grains = _events(runs / spec.name, results[spec.name])["grains"]
        fractions.append(grains / spec.grains)
    fractions = np.concatenate(fractions) if fractions else np.zeros(0)
    if fractions.size == 0:
        return math.nan, math.nan, 0
    return (float(np.mean(fractions >= SPANNING)), float(np.median(fractions)),
            int(fractions.size))


def _differences(rows, runs: Path, plan: Plan, results: dict) -> list[str]:
    """The differences from the paper, and what the runs say about them, from measured values."""
    lines = []
    for quantity, quoted, measured, where, result in rows:
        if result.startswith("differs"):
            lines.append(f"- **{quantity}**: paper {quoted}, measured {measured} ({where}); "
                         f"{result}.")
    unmeasured = [f"{quantity} ({result})" for quantity, *_, result in rows
                  if result.startswith("no error")]
    if not lines:
        lines.append("Every quantity with an error agrees within the verdict rule.")
    if unmeasured:
        lines.append(f"- Without an error, so without a verdict: {'; '.join(unmeasured)}.")
    lines.append("")
    discs = plan.seeds_of("discs")
    spanning, median, count = _spanning(runs, discs, results)
    if count:
        lines.append(
            f"- Disc engine, seeds {_seed_list(discs)}: of {count} steady avalanches "
            f"{spanning:.0%} displace at least {SPANNING:.0%} of the N = {discs[0].grains} "
            f"grains; the median avalanche displaces {median:.1%} of them.  The size "
            "distribution of Fig. 2 is read with that in mind: the paper's single power law "
            "holds only if system-spanning avalanches are rare.")
    gaps = [(value, spec) for choice, value, spec in plan.choices if choice == "support gap"]
    if gaps:
        parts = []
        for value, spec in gaps:
            spanning, _median, count = _spanning(runs, [spec], results)
            phi, phi_error = _steady(results[spec.name])
            parts.append(f"{value}: steady {format_value_error(phi, phi_error)}, "
                         + (f"{spanning:.0%} spanning" if count else "no steady avalanches"))
        lines.append("- Support gap (one run each, seed 1): " + "; ".join(parts)
                     + ".  A disc that stays supported across a gap does not pass the "
                       "smallest displacements on to the discs it carries.")
    # The disc engine's choices only: the reference's friction rows are another engine.
    steady = [(f"{choice} {value}", _steady(results[spec.name])[0])
              for choice, value, spec in plan.choices if spec.engine == plan.main["discs"].engine]
    steady = [(label, phi) for label, phi in steady if phi is not None]
    if steady:
        low, high = min(steady, key=lambda item: item[1]), max(steady, key=lambda item: item[1])
        lines.append(f"- Across the disc engine's dynamics choices (seed 1) the steady packing "
                     f"fraction runs from "
                     f"{low[1]:.3f} ({low[0]}) to {high[1]:.3f} ({high[0]}).")
    return lines


def _lattice_distributions(runs: Path, main: dict, r: dict, path: Path) -> str:
    figure = _figure(10.0, 4.0)
    for index, (column, key, variable) in enumerate((("size", "tau_s", "s"),
                                                     ("lifetime", "tau_t", "t"))):
        ax = figure.add_subplot(1, 2, index + 1)
        for role in ("lattice-a", "lattice-b"):
            values = _events(runs / main[role].name, r[role])[column]
            values = values[values > 0]
            if values.size:
                plot_distribution(values, fit=_refit(values, r[role], key), ax=ax,
                                  variable=variable, label=f"model {role[-1].upper()}")
        ax.set_title(f"lattice A and B: D({variable})")
    return _save(figure, path)


def _packing_figure(runs: Path, plan: Plan, results: dict, path: Path) -> str:
    """Packing fraction (discs) and density (lattice) against avalanches per grain.

    One colour per engine; every seed of the plan is drawn (the main run, seed 1,
    darker), and the dashed line of the same colour is each run's plateau mean
    from :func:`comparison.measure.plateau.steady_state`, drawn from its plateau start on.
    """
    figure = _figure(9.0, 4.5)
    panels = ((("discs", "discs-walls", "reference"), "packing fraction (discs)"),
              (("lattice-a", "lattice-b"), "site density (lattice)"))
    colours = iter(("tab:blue", "tab:orange", "tab:purple", "tab:green", "tab:red"))
    for index, (roles, ylabel) in enumerate(panels):
        ax = figure.add_subplot(1, 2, index + 1)
        for role in roles:
            colour = next(colours)
            specs = plan.seeds_of(role)
            plateaus = []
            for number, spec in enumerate(specs):
                series = load_series(runs / spec.name)
                per_grain = np.arange(1, series.size + 1) / spec.grains
                steady = results[spec.name]["packing"]["steady"]
                ax.plot(per_grain, series, lw=0.6 if number == 0 else 0.4, color=colour,
                        alpha=1.0 if number == 0 else 0.45)
                if steady:
                    plateaus.append(f"{steady['mean']:.3f}")
                    start = steady["start_event"] / spec.grains
                    ax.plot([start, per_grain[-1]], [steady["mean"]] * 2, ls="--",
                            lw=1.2 if number == 0 else 0.8, color=colour)
            spec = specs[0]
            label = (f"{role} (L = {spec.width}, N = {spec.grains}), "
                     f"seed{'s' if len(specs) > 1 else ''} {_seed_list(specs)}")
            if plateaus:
                label += f": {', '.join(plateaus)}"
            ax.plot([], [], color=colour, label=label)
        ax.set_xlabel("avalanches per grain")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=6)
    return _save(figure, path)


def _profile_figure(runs: Path, plan: Plan, paper_scale, path: Path) -> str:
    """phi(y) of the main disc runs' deposits and last snapshots, every seed (and paper scale).

    Thin lines: one seed each; thick: their mean slab by slab (over the heights
    that every seed reaches).
    """
    from comparison.measure.packing import density_profile

    figure = _figure(6.5, 4.5)
    ax = figure.add_subplot()
    specs = plan.seeds_of("discs")
    spec = specs[0]
    seeds = f"seed{'s' if len(specs) > 1 else ''} {_seed_list(specs)}"
    for (label, read), colour in zip(
            ((f"deposits, L = {spec.width}, N = {spec.grains}, {seeds}", first_snapshot),
             (f"last snapshots, L = {spec.width}, N = {spec.grains}, {seeds}", last_snapshot)),
            ("tab:blue", "tab:orange"), strict=True):
        profiles = []
        for one in specs:
            snapshot = read(runs / one.name)
            diameter = 2.0 * snapshot.radius
            profile = density_profile(snapshot, bin_height=diameter)
            profiles.append((profile.centres / diameter, profile.phi))
            ax.plot(*profiles[-1], "-", lw=0.5, alpha=0.5, color=colour)
        shortest = min(phi.size for _, phi in profiles)
        mean = np.mean([phi[:shortest] for _, phi in profiles], axis=0)
        ax.plot(profiles[0][0][:shortest], mean, "-", lw=1.6, color=colour,
                label=f"{label} (thick: mean)")
    for pool in paper_scale:
        for run in pool.runs:
            snapshot = last_snapshot(Path(run.path))
            options = f", {pool.label}" if pool.label else ""
            diameter = 2.0 * snapshot.radius
            profile = density_profile(snapshot, bin_height=diameter)
            ax.plot(profile.centres / diameter, profile.phi, "-", lw=1.0,
                    label=f"paper scale{options}, seed {run.seed}, L = {pool.width}, "
                          f"N = {pool.grains}")
    ax.axhline(paper.STEADY_PACKING.value, color="k", ls=":", lw=1.0,
               label=f"paper, steady {paper.STEADY_PACKING.value}")
    ax.axhline(paper.INITIAL_PACKING.value, color="grey", ls=":", lw=1.0,
               label=f"paper, deposit {paper.INITIAL_PACKING.value}")
    ax.set_ylim(0.5, 0.95)
    ax.set_xlabel("height above the floor (diameters)")
    ax.set_ylabel("packing fraction in a slab")
    ax.legend(fontsize=6)
    return _save(figure, path)


def _band_and_profile_rows(runs: Path, plan: Plan) -> list[str]:
    """Table rows: bulk packing in the common band beside the profile's middle half.

    For each role with seeds, of the deposits (first snapshots) and of the last
    snapshots: mean +- standard error over the seeds, and the seed values.
    """
    rows = []
    for role in ("discs", "lattice-a", "lattice-b"):
        specs = plan.seeds_of(role)
        for state, read in (("deposit", first_snapshot), ("last snapshot", last_snapshot)):
            band, profile = [], []
            for spec in specs:
                snapshot = read(runs / spec.name)
                try:
                    band.append(packing_fraction(snapshot))
                    profile.append(profile_bulk(snapshot))
                except ValueError:
                    continue  # a pile too low for a bulk band: left out of both
            cells = [_seed_mean(values) for values in (band, profile)]
            rows.append(f"| {role} | {state} | {cells[0]} | {cells[1]} | "
                        f"{_seed_list(specs)} |")
    return rows


def _seed_mean(values: list[float]) -> str:
    if not values:
        return "n/a"
    if len(values) == 1:
        return f"{values[0]:.3f} (one seed)"
    error = float(np.std(values, ddof=1) / np.sqrt(len(values)))
    return f"{format_value_error(float(np.mean(values)), error)} ({', '.join(f'{v:.3f}' for v in values)})"


def _arch_size_figure(runs: Path, main: dict, path: Path) -> str:
    figure = _figure(6.0, 4.5)
    ax = figure.add_subplot()
    for role in ("discs", "lattice-a", "reference"):
        stats = arch_statistics(last_snapshot(runs / main[role].name))
        if stats.n_arches:
            values = np.asarray(stats.size_values)
            counts = np.asarray(stats.size_counts, dtype=float)
            ax.plot(values, counts / counts.sum(), "o-",
                    label=f"{role}, last snapshot of seed {main[role].seed}: "
                          f"{stats.fraction_in_arches:.0%} of grains in arches")
    first = arch_statistics(first_snapshot(runs / main["discs"].name))
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("arch size (grains)")
    ax.set_ylabel("fraction of arches")
    ax.set_title(f"steady states (disc deposit, seed {main['discs'].seed}: "
                 f"{first.n_arches} arches)")
    ax.legend(fontsize=7)
    return _save(figure, path)


#: Resamples and seed of the moment analysis's bootstrap errors: fixed, so that two
#: reports of the same runs print the same errors (the seed is printed with them).
MOMENT_BOOTSTRAP = 100
MOMENT_BOOTSTRAP_SEED = 0


def _collapse_figure(runs: Path, plan: Plan, results: dict, path: Path) -> tuple[str, str]:
    from comparison.measure.scaling import collapse, moment_analysis

    widths, samples = [], []
    for spec in plan.scaling:
        table = _events(runs / spec.name, results[spec.name])["size"]
        widths.append(spec.width)
        samples.append(table[table > 0])
    figure = _figure(6.0, 4.5)
    ax = figure.add_subplot()
    try:
        moments = moment_analysis(widths, samples, bootstrap=MOMENT_BOOTSTRAP,
                                  rng=MOMENT_BOOTSTRAP_SEED)
        tau, dimension = moments.tau, moments.D
        text = (f"Moment analysis of model A at L = {', '.join(map(str, widths))}: "
                f"D = {format_value_error(moments.D, moments.D_error)}, tau_s = "
                f"{format_value_error(moments.tau, moments.tau_error)} (errors from "
                f"{MOMENT_BOOTSTRAP} bootstrap resamples, seed {MOMENT_BOOTSTRAP_SEED}); "
                "direct fits at the same sizes: "
                + ", ".join(f"L = {s.width}: {format_value_error(*_tau(results[s.name], 'tau_s'))}"
                            for s in plan.scaling) + ".")
    except ValueError as error:
        tau, dimension = 1.5, 2.0
        text = f"Moment analysis failed ({error}); the collapse uses tau = 1.5, D = 2."
    plot_collapse(collapse(widths, samples, tau=tau, D=dimension), ax=ax, tau=tau, D=dimension)
    ax.set_title("model A: D(s, L) s^tau against s / L^D")
    return _save(figure, path), text


def _choices(runs: Path, plan: Plan, results: dict, path: Path):
    rows = []
    labels, phis, phi_errors, taus, tau_errors = [], [], [], [], []
    for choice, value, spec in plan.choices:
        result = results[spec.name]
        phi, phi_error = _steady(result)
        tau_s, tau_s_error = _tau(result, "tau_s")
        rows.append((choice, value, format_value_error(phi, phi_error), _tau_text(result, "tau_s"),
                     _tau_text(result, "tau_t")))
        labels.append(f"{choice}: {value}")
        phis.append(phi if phi is not None else np.nan)
        phi_errors.append(phi_error or 0.0)
        taus.append(tau_s if tau_s is not None else np.nan)
        tau_errors.append(tau_s_error or 0.0)
    # Size defined as distinct grains instead of moves, on the default run.
    base = plan.main["discs"]
    grains = _events(runs / base.name, results[base.name])["grains"]
    grains = grains[grains > 0]
    fit = fit_power_law(grains, bootstrap=0) if grains.size > 10 else None
    rows.append(("size definition", "moves (default)", "same run",
                 _tau_text(results[base.name], "tau_s"), "-"))
    rows.append(("size definition", "distinct grains", "same run",
                 (format_value_error(fit.alpha, fit.correlated_error)
                  + (" (at the search bound)" if fit.at_bound else "")) if fit else "n/a", "-"))
    figure = _figure(9.0, 4.0)
    positions = np.arange(len(labels))
    ax = figure.add_subplot(1, 2, 1)
    ax.errorbar(phis, positions, xerr=phi_errors, fmt="o")
    ax.axvline(paper.STEADY_PACKING.value, color="grey", ls="--",
               label=f"paper {paper.STEADY_PACKING.value}")
    ax.set_yticks(positions, labels, fontsize=7)
    ax.set_xlabel("steady packing fraction")
    ax.legend(fontsize=7)
    ax = figure.add_subplot(1, 2, 2)
    ax.errorbar(taus, positions, xerr=tau_errors, fmt="o")
    ax.axvline(paper.TAU_S.value, color="grey", ls="--", label=f"paper {paper.TAU_S.value}")
    ax.set_yticks(positions, [])
    ax.set_xlabel("tau_s (moves)")
    ax.legend(fontsize=7)
    return rows, _save(figure, path)
