"""The event-by-event comparison written out: tables, summary, figures and compare.md.

Files in the output folder (which must not exist; it is made whole or not at all):

* ``compare.parquet``: one row per removal and engine (:func:`comparison.runs.compare.engine_table`);
* ``pairs.parquet``: one row per removal and pair of engines (``pair_table``);
* ``compare.json``: the summary (``summary``) with the command, the start and the seed;
* ``compare.md`` with ``sizes.png`` (size against size, log-log, one panel per pair),
  ``jaccard.png`` (the Jaccard distribution per pair) and ``removal.png`` (one
  typical removal drawn side by side per engine, displaced discs coloured by
  displacement, in the style of the paper's Fig. 1).

A chained comparison (:func:`comparison.runs.compare.chain`) adds ``chain.parquet``
(one row per event and engine), ``chain_pairs.parquet`` (one row per event and pair),
its summary under ``chain`` in ``compare.json``, and ``chain.png`` (the fraction of
grains at the same place and the packing fraction against the event number) with its
section in ``compare.md``.  Either part may be given alone.
"""

from __future__ import annotations

import math
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import EllipseCollection
from matplotlib.figure import Figure

from comparison.runs.compare import (
    Chain,
    Comparison,
    chain_pair_table,
    chain_pairs,
    chain_summary,
    chain_table,
    engine_table,
    pair_table,
    pairs,
    summary,
)
from comparison.runs.io import atomic_write_bytes, write_json
from engine_api import InputError

__all__ = ["check_out", "engine_cells", "pair_cells", "parquet_bytes", "typical_removal",
           "write_compare"]

DPI = 110


def check_out(out: str | os.PathLike[str]) -> Path:
    """``out`` as a Path, ``InputError`` if it exists or its parent does not."""
    path = Path(out)
    if path.exists():
        raise InputError(f"output folder {path} exists; choose a new one")
    if not path.parent.is_dir():
        raise InputError(f"the folder {path.parent} for {path.name} does not exist")
    return path


def parquet_bytes(columns: dict[str, list[Any]]) -> bytes:
    """A parquet table of ``columns``; the same columns give the same bytes."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table({name: pa.array(values) for name, values in columns.items()})
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, compression="zstd")
    return sink.getvalue().to_pybytes()


def typical_removal(comparison: Comparison) -> int:
    """The removal whose first-engine size is the median of the non-zero sizes (0 if none)."""
    sizes = np.array([r.size for r in comparison.responses[comparison.engines[0]]])
    moving = np.flatnonzero(sizes > 0)
    if moving.size == 0:
        return 0
    order = moving[np.argsort(sizes[moving], kind="stable")]
    return int(order[(order.size - 1) // 2])


def _save(figure: Figure, path: Path) -> None:
    figure.savefig(path, dpi=DPI, metadata={"Software": None})


def _plot_sizes(comparison: Comparison, path: Path) -> None:
    pair_list = pairs(comparison)
    figure = Figure(figsize=(4.0 * max(1, len(pair_list)), 4.0), layout="constrained")
    FigureCanvasAgg(figure)
    for k, (first, second) in enumerate(pair_list):
        ax = figure.add_subplot(1, len(pair_list), k + 1)
        a = np.array([r.size for r in comparison.responses[first]], dtype=float)
        b = np.array([r.size for r in comparison.responses[second]], dtype=float)
        # Sizes plus one, so that removals where nothing moves stay on the axes.
        ax.scatter(a + 1, b + 1, s=12, alpha=0.6)
        top = max(a.max(initial=0), b.max(initial=0)) + 2
        ax.plot([1, top], [1, top], color="0.5", linewidth=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(f"{first}: displaced grains + 1")
        ax.set_ylabel(f"{second}: displaced grains + 1")
        ax.set_aspect("equal")
    _save(figure, path)


def _plot_jaccard(comparison: Comparison, rows: dict[str, list[Any]], path: Path) -> None:
    figure = Figure(figsize=(5.0, 3.6), layout="constrained")
    FigureCanvasAgg(figure)
    ax = figure.add_subplot()
    first = np.array(rows["first"])
    second = np.array(rows["second"])
    jaccard = np.array(rows["jaccard"], dtype=float)
    edges = np.linspace(0.0, 1.0, 21)
    for a, b in pairs(comparison):
        chosen = (first == a) & (second == b)
        ax.hist(jaccard[chosen], bins=edges, histtype="step", label=f"{a} vs {b}")
    ax.set_xlabel("Jaccard overlap of the displaced sets")
    ax.set_ylabel("removals")
    if pairs(comparison):
        ax.legend(fontsize=8)
    _save(figure, path)


def _plot_removal(comparison: Comparison, k: int, path: Path) -> None:
    names = comparison.engines
    starts = comparison.starts[int(comparison.start_index[k])]
    start = starts[names[0]]
    height = float(np.max(start.y)) + 2 * start.radius
    panel = (max(3.0, 3.0 * start.width / height), 3.0) if height > 0 else (3.0, 3.0)
    figure = Figure(figsize=(panel[0] * len(names) + 1.0, panel[1] + 0.6), layout="constrained")
    FigureCanvasAgg(figure)
    removed = int(comparison.removals[k])
    largest = max(float(comparison.responses[n][k].displacement.max()) for n in names)
    scale = max(largest, 2 * comparison.threshold)
    from matplotlib import colormaps

    cmap = colormaps["viridis"]
    for j, name in enumerate(names):
        geometry = starts[name]
        response = comparison.responses[name][k]
        ax = figure.add_subplot(1, len(names), j + 1)
        colour = np.tile(np.array([[0.88, 0.88, 0.88, 1.0]]), (geometry.n, 1))
        colour[response.displaced] = cmap(response.displacement[response.displaced] / scale)
        colour[removed] = (0.85, 0.1, 0.1, 1.0)
        diameter = 2.0 * geometry.radius
        ax.add_collection(EllipseCollection(
            widths=diameter, heights=diameter, angles=0.0, units="xy",
            offsets=np.column_stack([geometry.x, geometry.y]), offset_transform=ax.transData,
            facecolors=colour, edgecolors="0.5", linewidths=0.2))
        ax.set_xlim(-geometry.radius, geometry.width + geometry.radius)
        ax.set_ylim(0.0, height)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"{name}: {response.size} displaced", fontsize=9)
    figure.suptitle(f"removal {k}: grain {removed} (red); colour: displacement / "
                    f"{scale:.2g} d", fontsize=9)
    _save(figure, path)


def _finite(value: Any) -> Any:
    """``value`` with every NaN float replaced by None (JSON has no NaN)."""
    if isinstance(value, dict):
        return {key: _finite(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(item) for item in value]
    if isinstance(value, float) and math.isnan(value):
        return None
    return value


def _number(value: float) -> str:
    return "n/a" if value is None or (isinstance(value, float) and math.isnan(value)) \
        else f"{value:.3g}"


def pair_cells(row: dict[str, Any], *, correlation: bool = False) -> str:
    """The cells of one engine pair's row of a comparison table, from ``compare.json``'s
    ``pairs``: median Jaccard [95 %], the same where something moves [95 %], (the median
    displacement correlation,) one quiet and the other large, both quiet, size Spearman."""
    low, high = row["median_jaccard_interval"]
    moving_low, moving_high = row["median_jaccard_moving_interval"]
    cells = [f"{_number(row['median_jaccard'])} [{_number(low)}, {_number(high)}]",
             f"{_number(row['median_jaccard_moving'])} [{_number(moving_low)}, "
             f"{_number(moving_high)}]"]
    if correlation:
        cells.append(_number(row["median_correlation"]))
    cells += [_number(row[key]) for key in ("one_quiet_other_large_fraction",
                                            "both_quiet_fraction", "size_spearman")]
    return " | ".join(cells)


def engine_cells(row: dict[str, Any]) -> str:
    """The cells of one engine's row, from ``compare.json``'s ``engines_summary``: largest
    and median settling, mean size, fraction of removals with nothing displaced."""
    return " | ".join(_number(row[key]) for key in ("settling_largest", "settling_median",
                                                   "mean_size", "quiet_fraction"))


def _markdown(comparison: Comparison, document: dict[str, Any], typical: int,
              command: str) -> str:
    lines = [
        "# Event-by-event comparison",
        "",
        f"Command: `{command}`",
        "",
        f"Start: {document['start']['source']} snapshot, N = {document['start']['grains']}, "
        f"L = {document['start']['width']:g}, {document['start']['boundary']}; "
        f"{document['removals']} floor grains drawn from {document['starts']} start(s) "
        f"(first seed {document['seed']}), the same for every engine; each removal from the same settled state of each engine, "
        "relaxed once, no re-deposition.  A grain is displaced when it moved more than "
        f"{document['threshold_diameters']:g} diameters.",
        "",
        "## Settling of the common start",
        "",
        "| engine | largest settling (d) | median settling (d) | mean size | "
        "removals with nothing displaced |",
        "|---|---|---|---|---|",
    ]
    for name, row in document["engines_summary"].items():
        lines.append(f"| {name} | {engine_cells(row)} |")
    lines += [
        "",
        "## Pairs",
        "",
        "| pair | median Jaccard [95 % bootstrap] | the same where something moves | "
        "median displacement correlation | "
        f"one nothing, other > {document['disagree_size']} | both nothing | "
        "size Spearman |",
        "|---|---|---|---|---|---|---|",
    ]
    for pair, row in document["pairs"].items():
        lines.append(f"| {pair} | {pair_cells(row, correlation=True)} |")
    lines += [
        "",
        "The displacement correlation is Pearson's over the grains displaced in either "
        "engine, taken where at least 3 are; the Jaccard overlap is 1 when neither "
        "engine displaces anything.",
        "",
        "![sizes](sizes.png)",
        "",
        "Sizes (displaced grains + 1) of one engine against another, one point per removal.",
        "",
        "![jaccard](jaccard.png)",
        "",
        "![removal](removal.png)",
        "",
        f"Removal {typical} (the median size among the removals that move something in "
        f"{comparison.engines[0]}), drawn on each engine's settled start.",
        "",
    ]
    return "\n".join(lines)


def _plot_chain(chain: Chain, path: Path) -> None:
    from comparison.runs.compare import same_place_fraction

    figure = Figure(figsize=(9.0, 3.6), layout="constrained")
    FigureCanvasAgg(figure)
    same_ax = figure.add_subplot(1, 2, 1)
    events = np.arange(chain.remove_x.size + 1)
    for first, second in chain_pairs(chain):
        same_ax.plot(events, same_place_fraction(chain, first, second),
                     label=f"{first} vs {second}", linewidth=1.0)
    same_ax.set_xlabel("events")
    same_ax.set_ylabel(f"fraction of grains within {chain.same_place:g} d")
    same_ax.set_ylim(-0.02, 1.02)
    if chain_pairs(chain):
        same_ax.legend(fontsize=7)
    packing_ax = figure.add_subplot(1, 2, 2)
    for name in chain.engines:
        packing_ax.plot(events, chain.packing[name], label=name, linewidth=1.0)
    packing_ax.set_xlabel("events")
    packing_ax.set_ylabel("packing fraction (bulk band)")
    packing_ax.legend(fontsize=7)
    _save(figure, path)


def _chain_markdown(document: dict[str, Any]) -> list[str]:
    lines = [
        "## Chained comparison",
        "",
        f"From the same start, {document['events']} events in every engine at the same "
        "places: event k removes the floor grain nearest a drawn x (each engine its own "
        "nearest floor grain) and re-drops it at a drawn x, the draws the same for "
        f"every engine (seed {document['seed']}); each engine follows its own chain.  "
        f"A grain is at the same place in two chains when its centres lie within "
        f"{document['same_place_diameters']:g} diameters; an event's displaced set is "
        f"the grains (other than the removed one) that moved more than "
        f"{document['threshold_diameters']:g} diameters in the event.",
        "",
        "| engine | packing fraction at the start | after the last event | mean displaced "
        "per event |",
        "|---|---|---|---|",
    ]
    for name, row in document["engines_summary"].items():
        lines.append(f"| {name} | {_number(row['packing_start'])} | "
                     f"{_number(row['packing_end'])} | {_number(row['mean_displaced'])} |")
    lines += [
        "",
        "| pair | same place at the start | at the end | events until below one half | "
        "same grain removed | median Jaccard of the events | where something moves |",
        "|---|---|---|---|---|---|---|",
    ]
    for pair, row in document["pairs"].items():
        below = row["events_to_below_half"]
        lines.append(f"| {pair} | {_number(row['same_place_start'])} | "
                     f"{_number(row['same_place_end'])} | "
                     f"{'never' if below is None else below} | "
                     f"{_number(row['same_removed_fraction'])} | "
                     f"{_number(row['median_jaccard'])} | "
                     f"{_number(row['median_jaccard_moving'])} |")
    lines += [
        "",
        "![chain](chain.png)",
        "",
        "Left: the fraction of grains at the same place in two chains against the number "
        "of events (1 at the start, once every engine has settled it, if the settlings "
        "agree).  Right: each chain's bulk packing fraction.",
        "",
    ]
    return lines


def write_compare(comparison: Comparison | None, out: str | os.PathLike[str], *,
                  command: str, start: dict[str, Any], chain: Chain | None = None) -> Path:
    """Write every file of the comparison (and of the chain, if any) into the new
    folder ``out``.

    ``start`` describes the common start (``source``, ``grains``, ``width``,
    ``boundary`` and, if read from a file, ``path``).  Files are written into a
    temporary sibling folder renamed into place at the end.
    """
    if comparison is None and chain is None:
        raise ValueError("nothing to write: neither a comparison nor a chain")
    out = check_out(out)
    staging = out.with_name(f".{out.name}.tmp-{os.getpid()}")
    staging.mkdir()
    try:
        document: dict[str, Any] = {"command": command, "start": start}
        markdown: list[str] = []
        if comparison is not None:
            rows = pair_table(comparison)
            atomic_write_bytes(staging / "compare.parquet",
                               parquet_bytes(engine_table(comparison)))
            atomic_write_bytes(staging / "pairs.parquet", parquet_bytes(rows))
            document = _finite({**summary(comparison), **document})
            typical = typical_removal(comparison)
            _plot_sizes(comparison, staging / "sizes.png")
            _plot_jaccard(comparison, rows, staging / "jaccard.png")
            _plot_removal(comparison, typical, staging / "removal.png")
            markdown.append(_markdown(comparison, document, typical, command))
        else:
            markdown.append("\n".join([
                "# Event-by-event comparison", "", f"Command: `{command}`", "",
                f"Start: {start['source']} snapshot, N = {start['grains']}, "
                f"L = {start['width']:g}, {start['boundary']}.", ""]))
        if chain is not None:
            atomic_write_bytes(staging / "chain.parquet", parquet_bytes(chain_table(chain)))
            atomic_write_bytes(staging / "chain_pairs.parquet",
                               parquet_bytes(chain_pair_table(chain)))
            document["chain"] = _finite(chain_summary(chain))
            _plot_chain(chain, staging / "chain.png")
            markdown.append("\n".join(_chain_markdown(document["chain"])))
        write_json(staging / "compare.json", document)
        (staging / "compare.md").write_text("\n".join(markdown))
        os.replace(staging, out)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return out
