"""Plots of the comparison: distributions with their fits, arches, collapses, packing series.

Every function draws on the ``ax`` it is given, or on a new Agg figure
(no window, no global pyplot state), and returns the Axes; none writes a
file (only the validation report does).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import EllipseCollection, LineCollection
from matplotlib.figure import Figure

from comparison.measure.arches import arch_links, arches
from comparison.measure.fits import PowerLawFit, log_binned, log_normaliser
from comparison.measure.plateau import SteadyState
from comparison.measure.scaling import CollapseCurve
from engine_api import Snapshot

__all__ = ["plot_arches", "plot_collapse", "plot_distribution", "plot_packing_series"]


def _new_axes(ax: Axes | None, size: tuple[float, float] = (5.0, 4.0)) -> Axes:
    if ax is not None:
        return ax
    figure = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(figure)
    return figure.add_subplot()


def plot_distribution(
    values: Any,
    fit: PowerLawFit | None = None,
    ax: Axes | None = None,
    *,
    label: str | None = None,
    variable: str = "s",
    bins_per_decade: int = 10,
    discrete: bool = True,
) -> Axes:
    """Log-binned ``D(x)`` on log-log axes, with the fitted power law if given (paper Fig. 2).

    Parameters
    ----------
    values : array_like
        Avalanche sizes or lifetimes (positive; integers when ``discrete``).
    fit : PowerLawFit, optional
        Drawn over ``[xmin, min(xmax, max(values))]``, normalised to the
        fraction of events in the fitted tail so that it sits on the points;
        the legend gives its ``correlated_error``.
    ax : matplotlib Axes, optional
    label : str, optional
        Legend label of the points.
    variable : str
        Name of the variable for the axis labels ("s" for size, "t" for lifetime).
    bins_per_decade : int
        Log-bins per decade.
    discrete : bool
        Integer data.
    """
    ax = _new_axes(ax)
    binned = log_binned(values, bins_per_decade=bins_per_decade, discrete=discrete)
    ax.errorbar(binned.centres, binned.density, yerr=binned.error, fmt="o", ms=3,
                label=label or "data")
    if fit is not None:
        top = min(fit.xmax, float(np.max(values)))
        x = np.geomspace(fit.xmin, max(top, fit.xmin * 1.0001), 200)
        norm = float(np.exp(log_normaliser(fit.alpha, fit.xmin, fit.xmax, fit.discrete)))
        weight = fit.n_tail / fit.n_total
        error = fit.correlated_error if np.isfinite(fit.correlated_error) else fit.alpha_error
        ax.plot(x, weight * x ** (-fit.alpha) / norm, "-",
                label=rf"$\tau = {fit.alpha:.3f} \pm {error:.3f}$")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(f"${variable}$")
    ax.set_ylabel(f"$D({variable})$")
    ax.legend()
    return ax


def plot_arches(snapshot: Snapshot, ax: Axes | None = None) -> Axes:
    """Draw a packing with its arches highlighted (one colour per arch, links as lines).

    Discs are drawn at their own radius; lattice grains as unit squares on their
    sites.  Grains in no arch are light grey.
    """
    ax = _new_axes(ax, size=(6.0, 6.0))
    groups = arches(snapshot)
    colour = np.tile(np.array([[0.85, 0.85, 0.85, 1.0]]), (snapshot.n, 1))
    palette = _palette()
    for k, group in enumerate(groups):
        colour[group] = palette(k % palette.N)
    diameter = 2.0 * snapshot.grain_radii()
    if snapshot.lattice:
        ax.scatter(snapshot.x, snapshot.y, c=colour, marker="s", s=(72.0 * 4.0 / max(snapshot.width, 1.0)) ** 2,
                   edgecolors="none")
    else:
        circles = EllipseCollection(
            widths=diameter, heights=diameter, angles=0.0, units="xy",
            offsets=np.column_stack([snapshot.x, snapshot.y]),
            offset_transform=ax.transData, facecolors=colour, edgecolors="0.4", linewidths=0.3,
        )
        ax.add_collection(circles)
    first, second = arch_links(snapshot)
    if len(first):
        start = np.column_stack([snapshot.x[first], snapshot.y[first]])
        end = np.column_stack([snapshot.x[second], snapshot.y[second]])
        # Links across a periodic boundary would cross the whole picture; skip them.
        short = np.abs(start[:, 0] - end[:, 0]) <= snapshot.width / 2
        ax.add_collection(LineCollection(np.stack([start[short], end[short]], axis=1),
                                         colors="k", linewidths=0.6))
    pad = snapshot.radius
    ax.set_xlim(-pad, snapshot.width + pad)
    top = float(snapshot.y.max()) if snapshot.n else 1.0
    ax.set_ylim(-pad, top + 2 * pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (cell units)" if not snapshot.lattice else "x (sites)")
    ax.set_ylabel("y (cell units)" if not snapshot.lattice else "y (sites)")
    ax.set_title(f"{snapshot.source}: {len(groups)} arches")
    return ax


def _palette():
    return colormaps["tab20"]


def plot_collapse(
    curves: Sequence[CollapseCurve],
    ax: Axes | None = None,
    *,
    tau: float | None = None,
    D: float | None = None,
    variable: str = "s",
) -> Axes:
    """Data collapse ``D(s, L) s^tau`` against ``s / L^D``, one curve per size L."""
    ax = _new_axes(ax)
    for curve in curves:
        ax.errorbar(curve.x, curve.y, yerr=curve.y_error, fmt="o-", ms=3, lw=0.8,
                    label=f"L = {curve.size:g}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    tau_text = rf"{tau:.3f}" if tau is not None else r"\tau"
    d_text = rf"{D:.3f}" if D is not None else "D"
    ax.set_xlabel(rf"${variable} / L^{{{d_text}}}$")
    ax.set_ylabel(rf"$D({variable}, L)\, {variable}^{{{tau_text}}}$")
    ax.legend()
    return ax


def plot_packing_series(
    series: Any,
    grains: int,
    steady: SteadyState | None = None,
    ax: Axes | None = None,
    *,
    label: str | None = None,
) -> Axes:
    """Packing fraction against avalanches per grain, with the plateau if given."""
    ax = _new_axes(ax)
    data = np.asarray(series, dtype=np.float64)
    per_grain = np.arange(len(data)) / grains
    ax.plot(per_grain, data, lw=0.5, label=label or "packing fraction")
    if steady is not None:
        start = steady.avalanches_per_grain
        ax.axvline(start, color="k", ls="--", lw=0.8, label="plateau start")
        ax.axhspan(steady.mean - steady.error, steady.mean + steady.error, color="C1", alpha=0.3)
        ax.axhline(steady.mean, color="C1", lw=1.0,
                   label=rf"$\rho = {steady.mean:.4f} \pm {steady.error:.4f}$")
    ax.set_xlabel("avalanches per grain")
    ax.set_ylabel(r"packing fraction $\rho$")
    ax.legend()
    return ax
