"""Event-by-event comparison: one packing, the same removed grains, every engine's response.

From one start snapshot each engine builds its own pile (``from_snapshot``: the start
brought to rest under that engine's rules, the settling displacement of every disc
recorded).  K floor grains are drawn once, by a generator seeded with ``seed``, among
the grains on the floor of every engine's settled pile; each engine then removes each
of them in turn from its own settled state and relaxes once (``removal_response``: no
re-deposition, no chain, every removal from the same state).

Per removal and engine (:class:`Response`): the per-grain displacement from the
engine's own settled state (minimum image), the displaced set (displacement above
``threshold`` diameters, one threshold for every engine), its size, the change of
the packing fraction in the bulk band of the settled state.  Per removal and pair of
engines (:func:`pair_metrics`): the Jaccard overlap ``|A & B| / |A | B|`` of the
displaced sets (1 when both are empty), the Pearson correlation of the per-grain
displacements over the grains displaced in either engine, the size ratio, and whether
both agree that nothing moves.

An engine may be one reading of it, ``pseudo:delta=0.05`` (:func:`parse_engines`), so
that dynamics choices of one engine are compared with each other and with the DEM.

The chained comparison (:func:`chain`): from the same start every engine follows its
own chain of perturbations at the same places (``avalanche_at``: the floor grain
nearest a drawn x removed, re-dropped at a drawn x), and the fraction of grains at the
same place in two chains measures how fast they diverge.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from comparison.measure.packing import default_band, packing_fraction
from comparison.runs.engines import engine_class, fixed_options
from comparison.runs.options import option_value, options_for_engines
from engine_api import Geometry, InputError, Snapshot, check_count, check_number
from engine_api.space import minimum_image

__all__ = [
    "COMPARABLE_ENGINES",
    "DEFAULT_SAME_PLACE",
    "DEFAULT_THRESHOLD",
    "Chain",
    "Comparison",
    "EngineSpec",
    "Response",
    "chain",
    "chain_pair_table",
    "chain_summary",
    "chain_table",
    "combine",
    "compare",
    "compare_deposits",
    "deposit_start",
    "draw_places",
    "draw_removals",
    "floor_of",
    "pair_metrics",
    "parse_engines",
    "reading_options",
    "same_place_fraction",
    "start_piles",
    "summary",
]

#: Engines that can start from a snapshot (disc engines with ``from_snapshot``).
COMPARABLE_ENGINES = ("pseudo", "lammps", "pymunk")
#: Default displacement threshold, in diameters: the engines' own ``move_threshold``.
DEFAULT_THRESHOLD = 0.1
#: A grain counts as on the floor when its centre is this close to ``y = R``.
FLOOR_TOLERANCE = 1e-9
#: "One engine moves nothing, the other more than this many grains."
DISAGREE_SIZE = 10
#: Streams of the seed: the update order of removal k is seeded by
#: ``SeedSequence([seed, REMOVAL_STREAM, k])``, so that a removal's response does not
#: depend on which removals ran before it in the same process (the removals may be
#: spread over Dask workers).
REMOVAL_STREAM = 2
#: Separates an engine from the options of one reading of it: ``pseudo:delta=0.05``,
#: ``pseudo:update_order=sweep:support_gap=0.01``.
VARIANT_SEPARATOR = ":"
#: Options a reading may not set: the common start fixes the geometry.
GEOMETRY_OPTIONS = ("boundary", "radius")


@dataclass(frozen=True)
class Response:
    """What one engine did after one removal.

    Attributes
    ----------
    displacement : ndarray, shape (N,)
        Distance (diameters) each grain moved from the engine's settled state; 0 for
        the removed grain.
    displaced : ndarray of int64
        Grains with ``displacement > threshold``, increasing.
    packing_change : float
        Packing fraction after minus before, in the bulk band of the settled state.
    """

    displacement: np.ndarray
    displaced: np.ndarray
    packing_change: float

    @property
    def size(self) -> int:
        return int(self.displaced.size)


@dataclass
class Comparison:
    """Everything :func:`compare` measured (see the module docstring).

    ``starts`` holds each engine's settled start (one dict per start; :func:`combine`
    joins comparisons from several starts), ``start_index`` the start of each
    removal, ``settling`` the settling displacements (diameters) of every start.
    """

    engines: tuple[str, ...]
    removals: np.ndarray
    removed_xy: np.ndarray
    threshold: float
    seed: int
    responses: dict[str, list[Response]]
    settling: dict[str, np.ndarray]
    starts: list[dict[str, Geometry]]
    start_index: np.ndarray
    options: dict[str, dict[str, Any]] = field(default_factory=dict)


@dataclass(frozen=True)
class EngineSpec:
    """One engine of a comparison: its label, its engine name, the options of this reading.

    ``options`` are the reading's own (``pseudo:delta=0.05`` -> ``{"delta": 0.05}``);
    options given for the whole comparison are added where the engine takes them.
    """

    label: str
    name: str
    options: dict[str, Any] = field(default_factory=dict)


def _option_text(value: Any) -> str:
    return repr(value) if isinstance(value, float) else str(value)


def _parse_engine(text: str) -> tuple[str, dict[str, Any]]:
    """``"pseudo:delta=0.05"`` -> ``("pseudo", {"delta": 0.05})``, every part checked."""
    name, *parts = [part.strip() for part in str(text).split(VARIANT_SEPARATOR)]
    engine_class(name)  # InputError for an unknown name
    if name not in COMPARABLE_ENGINES:
        raise InputError(f"engine {name!r} cannot start from a snapshot; "
                         f"choose among {', '.join(COMPARABLE_ENGINES)}")
    options: dict[str, Any] = {}
    for part in parts:
        key, equals, value = part.partition("=")
        key = key.strip().lstrip("-").replace("-", "_")
        if not equals or not key or not value.strip():
            raise InputError(f"an engine reading is NAME{VARIANT_SEPARATOR}OPTION=VALUE..., "
                             f"got {text!r}")
        if key in GEOMETRY_OPTIONS:
            raise InputError(f"{key} is fixed by the common start, not by one engine "
                             f"({text!r})")
        if key in options:
            raise InputError(f"{key} is given twice in {text!r}")
        options[key] = option_value(key, name, value.strip())
    return name, options


def parse_engines(engines: Sequence[str]) -> list[EngineSpec]:
    """The engines of a comparison, each with its label.

    An engine is a name among :data:`COMPARABLE_ENGINES`, optionally followed by
    options of this reading of it, ``name:OPTION=VALUE:OPTION=VALUE`` (for example
    ``pseudo:delta=0.05``), so that two readings of one engine can be compared.  The
    label is the name with the reading's options in name order; an engine given more
    than once (two independent piles of it from the same start and seed: the check
    that the comparison itself adds nothing) is labelled ``label#k`` for its k-th
    repeat (k >= 2).
    """
    texts = tuple(engines)
    if not texts:
        raise InputError("compare needs at least one engine")
    specs: list[EngineSpec] = []
    for text in texts:
        name, options = _parse_engine(text)
        base = VARIANT_SEPARATOR.join([name, *(f"{key}={_option_text(options[key])}"
                                               for key in sorted(options))])
        repeat = sum(1 for spec in specs if spec.label.split("#", 1)[0] == base)
        specs.append(EngineSpec(base if repeat == 0 else f"{base}#{repeat + 1}", name,
                                options))
    return specs


def _check_engines(engines: Sequence[str]) -> tuple[str, ...]:
    return tuple(spec.label for spec in parse_engines(engines))


def reading_options(specs: Sequence[EngineSpec],
                   common: Mapping[str, Any] | None = None) -> dict[str, dict[str, Any]]:
    """The options each engine of ``specs`` is built with, by label.

    ``common`` are options given for the whole comparison (keyword -> value): each goes
    to every engine that takes it, and is refused only when none does; a reading's own
    options take precedence.
    """
    common = {key: value for key, value in dict(common or {}).items() if value is not None}
    for key in common:
        if key in GEOMETRY_OPTIONS:
            raise InputError(f"{key} is fixed by the common start")
    by_name = options_for_engines(common, [spec.name for spec in specs])
    return {spec.label: {**by_name[spec.name], **spec.options} for spec in specs}


def floor_of(geometry: Geometry | Snapshot) -> np.ndarray:
    """Indices of the grains whose centre is at ``y = R`` (within FLOOR_TOLERANCE)."""
    y = np.asarray(geometry.y)
    return np.flatnonzero(np.abs(y - geometry.radius) <= FLOOR_TOLERANCE)


def draw_removals(candidates: np.ndarray, count: int, seed: int) -> np.ndarray:
    """``count`` distinct grains drawn from ``candidates`` by ``default_rng(seed)``.

    The candidates are sorted first, so the draw depends on the set only.
    """
    candidates = np.sort(np.asarray(candidates, dtype=np.int64))
    count = check_count(count, "removals", 1)
    if count > candidates.size:
        raise InputError(f"{count} removals asked, but only {candidates.size} grains lie on "
                         "the floor of every engine")
    return np.random.default_rng(seed).choice(candidates, size=count, replace=False)


def start_piles(engines: Sequence[str], snapshot: Snapshot, *, seed: int,
                options: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Each engine's pile from ``snapshot`` (``from_snapshot``, generator seeded by ``seed``),
    by label (see :func:`parse_engines`).

    ``options`` are engine options for the whole comparison (see :func:`reading_options`).
    A failure closes the LAMMPS workers already started.
    """
    specs = parse_engines(engines)
    built = reading_options(specs, options)
    piles: dict[str, Any] = {}
    try:
        for spec in specs:
            merged = {**built[spec.label], **fixed_options(spec.name)}
            piles[spec.label] = engine_class(spec.name).from_snapshot(snapshot, rng=seed,
                                                                      **merged)
    except BaseException:
        _close(piles)
        raise
    return piles


def _close(piles: Mapping[str, Any]) -> None:
    for pile in piles.values():
        close = getattr(pile, "close", None)
        if close is not None:
            close()


def _response(start: Geometry, band: Any, x_after: np.ndarray, y_after: np.ndarray,
              removed: int, threshold: float) -> Response:
    diameter = 2.0 * start.radius
    dx = minimum_image(x_after - start.x, start.width, start.periodic)
    displacement = np.hypot(dx, y_after - start.y) / diameter
    displacement[removed] = 0.0
    present = np.ones(start.n, dtype=bool)
    present[removed] = False
    after = Geometry(x=x_after[present], y=y_after[present], radius=start.radius,
                     width=start.width, boundary=start.boundary)
    change = packing_fraction(after, band) - packing_fraction(start, band)
    return Response(displacement=displacement,
                    displaced=np.flatnonzero(displacement > threshold).astype(np.int64),
                    packing_change=float(change))


def compare(engines: Sequence[str], start: Snapshot, *, removals: int, seed: int,
            threshold: float = DEFAULT_THRESHOLD,
            options: Mapping[str, Any] | None = None, client: Any = None,
            chunks: int | None = None) -> Comparison:
    """Every engine's response to the same K floor removals from one start.

    Parameters
    ----------
    engines : sequence of str
        Names among :data:`COMPARABLE_ENGINES`, each optionally with options of its
        own reading (``pseudo:delta=0.05``, see :func:`parse_engines`); a repeated
        one is a second pile of the same engine, labelled ``label#2``.
    start : Snapshot
        The common start, from any engine (settled by each, see ``from_snapshot``).
    removals : int
        K, at most the number of grains on the floor of every engine's settled pile.
    seed : int
        Seeds the draw of the removed grains and every engine's generator.
    threshold : float
        Displacement (diameters) above which a grain counts as displaced.
    options : mapping, optional
        Engine options for the whole comparison (keyword -> value), each applied to
        the engines that take it (:func:`reading_options`).
    client : dask.distributed.Client, optional
        Spread the removals over the cluster's workers, in ``chunks`` contiguous parts
        (default one per worker); each task settles its own piles from ``start`` (a
        LAMMPS pile is a process of its own) and must find the start the client
        settled.  Every removal's update order has its own seed
        (:func:`removal_seed`), so the responses are the same bytes either way.
    """
    names = _check_engines(engines)
    reading_options(parse_engines(engines), options)  # refused before any pile is built
    removals = check_count(removals, "removals", 1)
    threshold = check_number(threshold, "threshold", positive=True)
    if removals > floor_of(start).size:
        raise InputError(f"{removals} removals asked, but the start has only "
                         f"{floor_of(start).size} grains on the floor")
    piles = start_piles(engines, start, seed=seed, options=options)
    try:
        starts = {name: pile.geometry() for name, pile in piles.items()}
        common = floor_of(starts[names[0]])
        for name in names[1:]:
            common = np.intersect1d(common, floor_of(starts[name]))
        drawn = draw_removals(common, removals, seed)
        settling = {name: np.asarray(pile.settling_displacement) / (2.0 * start.radius)
                    for name, pile in piles.items()}
        used = {name: pile.parameters() for name, pile in piles.items()}
        if client is None:
            responses = _responses(piles, starts, list(enumerate(drawn.tolist())), seed,
                                   threshold)
    finally:
        _close(piles)
    if client is not None:
        responses = _distributed_responses(client, engines, start, starts, drawn, seed,
                                           threshold, options, chunks)
    removed_xy = np.column_stack([start.x[drawn], start.y[drawn]])
    return Comparison(engines=names, removals=drawn, removed_xy=removed_xy,
                      threshold=threshold, seed=int(seed), responses=responses,
                      settling=settling, starts=[starts],
                      start_index=np.zeros(drawn.size, dtype=np.int64), options=used)


def removal_seed(seed: int, k: int) -> int:
    """The update-order seed of removal ``k`` (see :data:`REMOVAL_STREAM`)."""
    state = np.random.SeedSequence([int(seed), REMOVAL_STREAM, int(k)]).generate_state(
        1, np.uint64)
    return int(state[0] >> np.uint64(1))


def _responses(piles: Mapping[str, Any], starts: Mapping[str, Geometry],
               removals: Sequence[tuple[int, int]], seed: int,
               threshold: float) -> dict[str, list[Response]]:
    """Every engine's response to each ``(k, grain)`` of ``removals``, by label."""
    bands = {name: default_band(geometry) for name, geometry in starts.items()}
    responses: dict[str, list[Response]] = {name: [] for name in piles}
    for k, removed in removals:
        for name, pile in piles.items():
            x_after, y_after = pile.removal_response(int(removed),
                                                     update_seed=removal_seed(seed, k))
            responses[name].append(_response(starts[name], bands[name], x_after, y_after,
                                             int(removed), threshold))
    return responses


def _respond_chunk(engines: Sequence[str], start: Snapshot, starts: Mapping[str, Geometry],
                   removals: Sequence[tuple[int, int]], seed: int, threshold: float,
                   options: Mapping[str, Any] | None) -> dict[str, list[Response]]:
    """One Dask task: the piles settled afresh from ``start``, then their responses.

    The settled state must be the one the client measured (settling draws no random
    number); a difference is a bug (an engine whose settling is not reproducible), not
    something to average over.
    """
    piles = start_piles(engines, start, seed=seed, options=options)
    try:
        for name, pile in piles.items():
            here = pile.geometry()
            if not (np.array_equal(here.x, starts[name].x)
                    and np.array_equal(here.y, starts[name].y)):
                raise RuntimeError(f"{name}: the start settled differently in a Dask worker")
        return _responses(piles, starts, removals, seed, threshold)
    finally:
        _close(piles)


def _distributed_responses(client: Any, engines: Sequence[str], start: Snapshot,
                           starts: Mapping[str, Geometry], drawn: np.ndarray, seed: int,
                           threshold: float, options: Mapping[str, Any] | None,
                           chunks: int | None) -> dict[str, list[Response]]:
    """The removals in ``chunks`` contiguous parts (default: one per worker), one task each."""
    removals = list(enumerate(drawn.tolist()))
    if chunks is None:
        chunks = max(1, len(client.scheduler_info().get("workers", {})))
    chunks = max(1, min(int(chunks), len(removals)))
    parts = [list(part) for part in np.array_split(np.arange(len(removals)), chunks)]
    futures = [client.submit(_respond_chunk, list(engines), start, dict(starts),
                             [removals[k] for k in part], seed, threshold,
                             dict(options or {}), pure=False) for part in parts]
    results = client.gather(futures)
    responses: dict[str, list[Response]] = {name: [] for name in starts}
    for result in results:  # in submission order, which is removal order
        for name, part in result.items():
            responses[name].extend(part)
    return responses


def deposit_start(engine: str, *, grains: int, width: int, boundary: str,
                  seed: int) -> Snapshot:
    """A start deposited by ``engine`` with its defaults (generator seeded by ``seed``).

    pymunk has walls only and takes no ``boundary``; the others are given it.
    """
    from comparison.runs.engines import deposit

    options = {} if engine in ("pymunk", "reference") else {"boundary": boundary}
    pile = deposit(engine, grains=grains, width=width, rng=seed, **options)
    try:
        return pile.snapshot()
    finally:
        if hasattr(pile, "close"):
            pile.close()


def compare_deposits(engines: Sequence[str], *, grains: int, width: int, boundary: str,
                     removals: int, seed: int, starts: int = 1, deposit_engine: str = "pseudo",
                     threshold: float = DEFAULT_THRESHOLD,
                     options: Mapping[str, Any] | None = None,
                     client: Any = None) -> tuple[Comparison, Snapshot]:
    """:func:`compare` from ``starts`` deposits (seeds ``seed``, ``seed + 1``, ...), each
    with ``removals`` removals drawn by its own seed, joined by :func:`combine`.

    What ``avalanches compare --grains`` does; returns the comparison and the last start.
    """
    starts = check_count(starts, "starts", 1)
    specs = parse_engines(engines)
    reading_options(specs, options)
    if any(spec.name == "pymunk" for spec in specs) and boundary != "walls":
        raise InputError("pymunk has side walls only: compare it with --boundary walls")
    comparisons = []
    for offset in range(starts):
        snapshot = deposit_start(deposit_engine, grains=grains, width=width,
                                 boundary=boundary, seed=seed + offset)
        comparisons.append(compare(engines, snapshot, removals=removals, seed=seed + offset,
                                   threshold=threshold, options=options, client=client))
    return combine(comparisons), snapshot


def combine(comparisons: Sequence[Comparison]) -> Comparison:
    """Comparisons of the same engines from several starts, as one.

    A start has at most one removal per floor grain (about ``L / 2R`` of them), so
    hundreds of removals at one width need several starts.  The seed recorded is
    the first one's (it seeds the summary's bootstrap).
    """
    first = comparisons[0]
    for other in comparisons[1:]:
        if other.engines != first.engines or other.threshold != first.threshold:
            raise InputError("only comparisons of the same engines and threshold combine")
    offsets = np.cumsum([0] + [len(c.starts) for c in comparisons[:-1]])
    return Comparison(
        engines=first.engines,
        removals=np.concatenate([c.removals for c in comparisons]),
        removed_xy=np.concatenate([c.removed_xy for c in comparisons]),
        threshold=first.threshold,
        seed=first.seed,
        responses={name: [r for c in comparisons for r in c.responses[name]]
                   for name in first.engines},
        settling={name: np.concatenate([c.settling[name] for c in comparisons])
                  for name in first.engines},
        starts=[start for c in comparisons for start in c.starts],
        start_index=np.concatenate([c.start_index + offset
                                    for c, offset in zip(comparisons, offsets, strict=True)]),
        options=first.options,
    )


def pair_metrics(first: Response, second: Response) -> dict[str, float | bool]:
    """Jaccard, displacement correlation, size ratio and agreement on quiet of one removal.

    ``correlation`` is Pearson's over the grains displaced in either engine (NaN with
    fewer than 3 such grains or a constant field); identical fields give exactly 1
    (computed sums would round).  ``size_ratio`` is first / second, NaN if second is 0.
    """
    union = np.union1d(first.displaced, second.displaced)
    common = np.intersect1d(first.displaced, second.displaced)
    jaccard = 1.0 if union.size == 0 else common.size / union.size
    a = first.displacement[union]
    b = second.displacement[union]
    if union.size >= 3 and np.array_equal(a, b) and np.ptp(a) > 0:
        correlation = 1.0
    elif union.size >= 3 and np.ptp(a) > 0 and np.ptp(b) > 0:
        correlation = float(np.corrcoef(a, b)[0, 1])
    else:
        correlation = math.nan
    return {
        "jaccard": float(jaccard),
        "correlation": correlation,
        "size_ratio": first.size / second.size if second.size else math.nan,
        "both_quiet": first.size == 0 and second.size == 0,
        "one_quiet_other_large": (first.size == 0 and second.size > DISAGREE_SIZE)
        or (second.size == 0 and first.size > DISAGREE_SIZE),
    }


def pairs(comparison: Comparison) -> list[tuple[str, str]]:
    return list(itertools.combinations(comparison.engines, 2))


def pair_table(comparison: Comparison) -> dict[str, list[Any]]:
    """One row per removal and pair of engines (columns as lists)."""
    rows: dict[str, list[Any]] = {"removal": [], "start": [], "removed": [], "first": [],
                                  "second": [], "size_first": [], "size_second": []}
    for first, second in pairs(comparison):
        for k, removed in enumerate(comparison.removals):
            a = comparison.responses[first][k]
            b = comparison.responses[second][k]
            metrics = pair_metrics(a, b)
            rows["removal"].append(k)
            rows["start"].append(int(comparison.start_index[k]))
            rows["removed"].append(int(removed))
            rows["first"].append(first)
            rows["second"].append(second)
            rows["size_first"].append(a.size)
            rows["size_second"].append(b.size)
            for key, value in metrics.items():
                rows.setdefault(key, []).append(value)
    return rows


def _bootstrap_median(values: np.ndarray, seed: int, resamples: int = 1000,
                      level: float = 0.95) -> tuple[float, float]:
    values = values[np.isfinite(values)]
    if values.size == 0:
        return (math.nan, math.nan)
    rng = np.random.default_rng(seed)
    medians = np.median(rng.choice(values, size=(resamples, values.size)), axis=1)
    tail = (1.0 - level) / 2.0
    return (float(np.quantile(medians, tail)), float(np.quantile(medians, 1.0 - tail)))


def _spearman(a: np.ndarray, b: np.ndarray) -> float:
    from scipy.stats import spearmanr

    if a.size < 3 or np.ptp(a) == 0 or np.ptp(b) == 0:
        return math.nan
    return float(spearmanr(a, b).statistic)


def summary(comparison: Comparison, *, resamples: int = 1000) -> dict[str, Any]:
    """The JSON summary: per pair the median Jaccard with a bootstrap 95 % interval
    (``resamples`` resamples of the removals, generator seeded by the comparison's
    seed), the same over the removals where at least one engine moves, the fraction of removals where one engine moves nothing and the other
    more than :data:`DISAGREE_SIZE` grains, the fraction where both move nothing,
    the Spearman correlation of the sizes; per engine the settling displacements
    (largest and median, diameters) and the sizes."""
    per_engine = {}
    for name in comparison.engines:
        sizes = np.array([r.size for r in comparison.responses[name]])
        settling = comparison.settling[name]
        per_engine[name] = {
            "settling_largest": float(settling.max()),
            "settling_median": float(np.median(settling)),
            "mean_size": float(sizes.mean()),
            "median_size": float(np.median(sizes)),
            "quiet_fraction": float(np.mean(sizes == 0)),
        }
    per_pair = {}
    for first, second in pairs(comparison):
        metrics = [pair_metrics(a, b) for a, b in zip(comparison.responses[first],
                                                      comparison.responses[second],
                                                      strict=True)]
        jaccard = np.array([m["jaccard"] for m in metrics])
        correlation = np.array([m["correlation"] for m in metrics])
        sizes_a = np.array([r.size for r in comparison.responses[first]], dtype=float)
        sizes_b = np.array([r.size for r in comparison.responses[second]], dtype=float)
        low, high = _bootstrap_median(jaccard, comparison.seed, resamples)
        # Removals where both engines move nothing have Jaccard 1 by definition; the
        # median over the others says how alike the avalanches that happen are.
        moving = jaccard[~np.array([m["both_quiet"] for m in metrics], dtype=bool)]
        moving_low, moving_high = _bootstrap_median(moving, comparison.seed, resamples)
        per_pair[f"{first}-{second}"] = {
            "median_jaccard": float(np.median(jaccard)),
            "median_jaccard_interval": [low, high],
            "median_jaccard_moving": float(np.median(moving)) if moving.size else math.nan,
            "median_jaccard_moving_interval": [moving_low, moving_high],
            "median_correlation": float(np.nanmedian(correlation))
            if np.isfinite(correlation).any() else math.nan,
            "one_quiet_other_large_fraction": float(np.mean(
                [m["one_quiet_other_large"] for m in metrics])),
            "both_quiet_fraction": float(np.mean([m["both_quiet"] for m in metrics])),
            "size_spearman": _spearman(sizes_a, sizes_b),
        }
    return {
        "engines": list(comparison.engines),
        "removals": int(comparison.removals.size),
        "starts": len(comparison.starts),
        "seed": comparison.seed,
        "threshold_diameters": comparison.threshold,
        "disagree_size": DISAGREE_SIZE,
        "bootstrap": {"resamples": resamples, "level": 0.95, "statistic": "median jaccard"},
        "engines_summary": per_engine,
        "pairs": per_pair,
        "options": comparison.options,
    }


def engine_table(comparison: Comparison) -> dict[str, Any]:
    """One row per removal and engine (columns), displacements as lists of float32."""
    rows: dict[str, list[Any]] = {name: [] for name in (
        "removal", "start", "removed", "removed_x", "removed_y", "engine", "size", "packing_change",
        "largest_displacement", "displaced", "displacement")}
    for k, removed in enumerate(comparison.removals):
        for name in comparison.engines:
            response = comparison.responses[name][k]
            rows["removal"].append(k)
            rows["start"].append(int(comparison.start_index[k]))
            rows["removed"].append(int(removed))
            rows["removed_x"].append(float(comparison.removed_xy[k, 0]))
            rows["removed_y"].append(float(comparison.removed_xy[k, 1]))
            rows["engine"].append(name)
            rows["size"].append(response.size)
            rows["packing_change"].append(response.packing_change)
            rows["largest_displacement"].append(float(response.displacement.max()))
            rows["displaced"].append(response.displaced.tolist())
            rows["displacement"].append(response.displacement.astype(np.float32).tolist())
    return rows


# -- the chained comparison ------------------------------------------------------------

#: Default distance (diameters) within which a grain is "at the same place" in two
#: engines' chains: the displacement threshold, so that a grain two engines agree did
#: not move counts as at the same place.
DEFAULT_SAME_PLACE = DEFAULT_THRESHOLD
#: Draws of the chain's places come from their own stream of the seed, so that they do
#: not depend on how many draws the independent removals made.
CHAIN_STREAM = 1


@dataclass
class Chain:
    """A chained comparison: every engine follows the same places from one start.

    Event ``k`` removes, in each engine, the floor grain nearest ``remove_x[k]`` and
    re-deposits it at ``drop_x[k]`` (``avalanche_at``).  Per engine and event:
    ``removed`` the grain that engine removed, ``displaced`` the grains (other than
    the removed one) that moved more than ``threshold`` diameters in the whole event
    (avalanche and re-deposition), ``packing`` the bulk packing fraction after the
    event (the common band rule, :func:`comparison.measure.packing.default_band`,
    NaN when the pile is too low for a band), ``positions`` the centres after the event
    (shape (events + 1, N, 2), the settled start first).
    """

    engines: tuple[str, ...]
    remove_x: np.ndarray
    drop_x: np.ndarray
    threshold: float
    same_place: float
    seed: int
    width: float
    radius: float
    periodic: bool
    removed: dict[str, np.ndarray]
    displaced: dict[str, list[np.ndarray]]
    packing: dict[str, np.ndarray]
    positions: dict[str, np.ndarray]
    options: dict[str, dict[str, Any]] = field(default_factory=dict)


def draw_places(events: int, seed: int, width: float, radius: float,
                periodic: bool) -> tuple[np.ndarray, np.ndarray]:
    """The removal and drop abscissae of a chain of ``events``: uniform on ``[0, L)``
    (periodic) or ``[R, L - R]`` (walls), from ``default_rng([seed, CHAIN_STREAM])``,
    removal then drop for each event."""
    low, high = (0.0, width) if periodic else (radius, width - radius)
    places = np.random.default_rng([int(seed), CHAIN_STREAM]).uniform(low, high,
                                                                       size=(events, 2))
    return places[:, 0].copy(), places[:, 1].copy()


def _safe_packing(geometry: Geometry) -> float:
    try:
        return float(packing_fraction(geometry))
    except ValueError:
        return math.nan


def chain(engines: Sequence[str], start: Snapshot, *, events: int, seed: int,
          threshold: float = DEFAULT_THRESHOLD, same_place: float = DEFAULT_SAME_PLACE,
          options: Mapping[str, Any] | None = None) -> Chain:
    """Every engine's own chain of ``events`` perturbations at the same places.

    Parameters are those of :func:`compare` (``events`` instead of ``removals``) and
    ``same_place``, the distance (diameters) within which a grain counts as at the same
    place in two chains (:func:`chain_pair_table`).
    """
    names = _check_engines(engines)
    reading_options(parse_engines(engines), options)
    events = check_count(events, "chain events", 1)
    threshold = check_number(threshold, "threshold", positive=True)
    same_place = check_number(same_place, "same_place", positive=True)
    remove_x, drop_x = draw_places(events, seed, start.width, start.radius, start.periodic)
    piles = start_piles(engines, start, seed=seed, options=options)
    diameter = 2.0 * start.radius
    try:
        removed = {name: np.zeros(events, dtype=np.int64) for name in names}
        displaced: dict[str, list[np.ndarray]] = {name: [] for name in names}
        packing = {name: np.zeros(events + 1) for name in names}
        positions = {name: np.zeros((events + 1, start.n, 2)) for name in names}
        for name, pile in piles.items():
            geometry = pile.geometry()
            positions[name][0] = np.column_stack([geometry.x, geometry.y])
            packing[name][0] = _safe_packing(geometry)
        for k in range(events):
            for name, pile in piles.items():
                before = positions[name][k]
                event = pile.avalanche_at(float(remove_x[k]), float(drop_x[k]))
                geometry = pile.geometry()
                after = np.column_stack([geometry.x, geometry.y])
                dx = minimum_image(after[:, 0] - before[:, 0], start.width, start.periodic)
                moved = np.hypot(dx, after[:, 1] - before[:, 1]) / diameter
                moved[event.removed] = 0.0
                removed[name][k] = event.removed
                displaced[name].append(np.flatnonzero(moved > threshold).astype(np.int64))
                positions[name][k + 1] = after
                packing[name][k + 1] = _safe_packing(geometry)
        used = {name: pile.parameters() for name, pile in piles.items()}
    finally:
        _close(piles)
    return Chain(engines=names, remove_x=remove_x, drop_x=drop_x, threshold=threshold,
                 same_place=same_place, seed=int(seed), width=start.width,
                 radius=start.radius, periodic=start.periodic, removed=removed,
                 displaced=displaced, packing=packing, positions=positions, options=used)


def same_place_fraction(chain_result: Chain, first: str, second: str) -> np.ndarray:
    """Per state (the settled start, then after each event) the fraction of grains whose
    centres in the two chains lie within ``same_place`` diameters (minimum image)."""
    a = chain_result.positions[first]
    b = chain_result.positions[second]
    dx = minimum_image(a[:, :, 0] - b[:, :, 0], chain_result.width, chain_result.periodic)
    distance = np.hypot(dx, a[:, :, 1] - b[:, :, 1]) / (2.0 * chain_result.radius)
    return np.mean(distance <= chain_result.same_place, axis=1)


def chain_pairs(chain_result: Chain) -> list[tuple[str, str]]:
    return list(itertools.combinations(chain_result.engines, 2))


def _jaccard(a: np.ndarray, b: np.ndarray) -> float:
    union = np.union1d(a, b)
    return 1.0 if union.size == 0 else np.intersect1d(a, b).size / union.size


def chain_table(chain_result: Chain) -> dict[str, list[Any]]:
    """One row per event and engine (the packing fraction after the event)."""
    rows: dict[str, list[Any]] = {name: [] for name in (
        "event", "engine", "remove_x", "drop_x", "removed", "displaced_count",
        "packing_fraction", "displaced")}
    for k in range(chain_result.remove_x.size):
        for name in chain_result.engines:
            rows["event"].append(k)
            rows["engine"].append(name)
            rows["remove_x"].append(float(chain_result.remove_x[k]))
            rows["drop_x"].append(float(chain_result.drop_x[k]))
            rows["removed"].append(int(chain_result.removed[name][k]))
            rows["displaced_count"].append(int(chain_result.displaced[name][k].size))
            rows["packing_fraction"].append(float(chain_result.packing[name][k + 1]))
            rows["displaced"].append(chain_result.displaced[name][k].tolist())
    return rows


def chain_pair_table(chain_result: Chain) -> dict[str, list[Any]]:
    """One row per event and pair: the fraction of grains at the same place after the
    event, the Jaccard overlap of the event's displaced sets, whether both removed the
    same grain."""
    rows: dict[str, list[Any]] = {name: [] for name in (
        "event", "first", "second", "same_place_fraction", "jaccard", "same_removed")}
    for first, second in chain_pairs(chain_result):
        same = same_place_fraction(chain_result, first, second)
        for k in range(chain_result.remove_x.size):
            rows["event"].append(k)
            rows["first"].append(first)
            rows["second"].append(second)
            rows["same_place_fraction"].append(float(same[k + 1]))
            rows["jaccard"].append(_jaccard(chain_result.displaced[first][k],
                                            chain_result.displaced[second][k]))
            rows["same_removed"].append(bool(chain_result.removed[first][k]
                                             == chain_result.removed[second][k]))
    return rows


def chain_summary(chain_result: Chain) -> dict[str, Any]:
    """The JSON summary of a chain: per engine the packing fraction at the start and
    after the last event; per pair the same-place fraction at the start and at the
    end, the number of events after which it is first below one half (None if never), the
    fraction of events that removed the same grain, and the median Jaccard of the
    events' displaced sets (all events, and those where something moved)."""
    per_engine = {name: {"packing_start": float(chain_result.packing[name][0]),
                         "packing_end": float(chain_result.packing[name][-1]),
                         "mean_displaced": float(np.mean([d.size for d in
                                                          chain_result.displaced[name]]))}
                  for name in chain_result.engines}
    per_pair = {}
    for first, second in chain_pairs(chain_result):
        same = same_place_fraction(chain_result, first, second)
        below = np.flatnonzero(same[1:] < 0.5)
        jaccard = np.array([_jaccard(a, b) for a, b in zip(
            chain_result.displaced[first], chain_result.displaced[second], strict=True)])
        moving = np.array([a.size + b.size > 0 for a, b in zip(
            chain_result.displaced[first], chain_result.displaced[second], strict=True)])
        per_pair[f"{first}-{second}"] = {
            "same_place_start": float(same[0]),
            "same_place_end": float(same[-1]),
            "events_to_below_half": int(below[0]) + 1 if below.size else None,
            "same_removed_fraction": float(np.mean(chain_result.removed[first]
                                                   == chain_result.removed[second])),
            "median_jaccard": float(np.median(jaccard)),
            "median_jaccard_moving": float(np.median(jaccard[moving])) if moving.any()
            else math.nan,
        }
    return {"engines": list(chain_result.engines), "events": int(chain_result.remove_x.size),
            "seed": chain_result.seed, "threshold_diameters": chain_result.threshold,
            "same_place_diameters": chain_result.same_place, "engines_summary": per_engine,
            "pairs": per_pair, "options": chain_result.options}
