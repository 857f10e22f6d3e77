"""Steady state of a run's packing-fraction series.

The paper (Manna and Khakhar 1998) sees the packing fraction of the discs fall
from the deposit's 0.822 to a steady 0.748 as avalanches are created, and the
lattice density fall from 0.907 to 0.590 (model A) or 0.618 (model B).  This
module finds where that steady state starts, and its mean with an error that
accounts for the correlation between successive avalanches.

Plateau-start rule: MSER-5
--------------------------
The start is chosen by the marginal standard error rule of White (Simulation
69, 323, 1997), in the MSER-5 form of White, Cobb and Spratt (2000): the
series is averaged in consecutive batches of 5 events, and the number ``d`` of
leading batches discarded is the one minimising::

    MSER(d) = sum_{i >= d} (Y_i - mean(Y_d..))^2 / (m - d)^2

over ``0 <= d <= m / 2`` (``m`` batches).  It trades the bias of keeping the
transient against the variance of discarding data.  When the minimum sits at
the largest allowed ``d`` the transient may not be over, and
``SteadyState.reached`` is False.

Error: block averaging
----------------------
On the plateau the events are grouped into blocks of 1, 2, 4, ... events
while at least 16 blocks remain; the standard error of the mean computed from
the block means grows with the block length until the blocks are longer than
the correlation time, then levels off (Flyvbjerg and Petersen, J. Chem. Phys.
91, 461, 1989).  The reported error is the largest of these block estimates,
which is the levelled-off value when the plateau is long enough and an upper
estimate otherwise.  ``correlation_time = (error / naive_error)^2 / 2`` is the
integrated autocorrelation time in events it implies.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from engine_api import InputError

__all__ = ["SteadyState", "block_standard_errors", "mser_truncation", "steady_state"]

#: Events per batch of the MSER-5 rule.
MSER_BATCH = 5

#: Fewest blocks a block length may leave for its standard error to count.
MIN_BLOCKS = 16

#: Shortest series accepted: enough batches for MSER and blocks for the error.
MIN_EVENTS = 2 * MSER_BATCH * 4


@dataclass(frozen=True)
class SteadyState:
    """The plateau of a packing-fraction series.

    Attributes
    ----------
    initial : float
        Value before the steady state: the given initial value, or the first
        entry of the series.
    start_event : int
        First event (0-based row of the series) counted in the plateau.
    avalanches_per_grain : float
        ``start_event / grains``: avalanches per grain needed to reach the plateau.
    mean : float
        Plateau mean.
    error : float
        Standard error of ``mean`` from block averaging (see module docstring).
    naive_error : float
        ``std / sqrt(n)``, the error if the events were independent.
    correlation_time : float
        Integrated autocorrelation time in events, ``(error / naive_error)^2 / 2``.
    n_plateau : int
        Events in the plateau.
    reached : bool
        False when the MSER minimum sits at the edge of its search range, so the
        series may still be drifting.
    rule : str
        Name of the plateau-start rule ("MSER-5").
    """

    initial: float
    start_event: int
    avalanches_per_grain: float
    mean: float
    error: float
    naive_error: float
    correlation_time: float
    n_plateau: int
    reached: bool
    rule: str = "MSER-5"

    def to_dict(self) -> dict[str, Any]:
        out = {}
        for key, value in asdict(self).items():
            finite = not (isinstance(value, float) and not math.isfinite(value))
            out[key] = value if finite else None
        return out


def _check_series(series: Any) -> np.ndarray:
    data = np.asarray(series, dtype=np.float64)
    if data.ndim != 1:
        raise InputError(f"series must be one-dimensional, got shape {data.shape}")
    if len(data) < MIN_EVENTS:
        raise InputError(f"series needs at least {MIN_EVENTS} events, got {len(data)}")
    if not np.all(np.isfinite(data)):
        raise InputError("series must be finite")
    return data


def mser_truncation(series: Any, batch: int = MSER_BATCH) -> tuple[int, bool]:
    """MSER truncation point of ``series``: (first kept event, whether inside the range).

    Parameters
    ----------
    series : array_like, shape (n,)
        The observable per event.
    batch : int
        Events per batch (5 for MSER-5).

    Returns
    -------
    start : int
        First event of the kept part (a multiple of ``batch``).
    interior : bool
        True when the minimum lies strictly before the largest allowed truncation.
    """
    data = _check_series(series)
    m = len(data) // batch
    means = data[: m * batch].reshape(m, batch).mean(axis=1)
    # Suffix sums give the mean and the sum of squares of every tail at once.
    suffix_sum = np.cumsum(means[::-1])[::-1]
    suffix_sq = np.cumsum((means * means)[::-1])[::-1]
    d = np.arange(m // 2 + 1)
    kept = m - d
    tail_mean = suffix_sum[d] / kept
    squares = np.maximum(suffix_sq[d] - kept * tail_mean * tail_mean, 0.0)
    mser = squares / (kept * kept)
    best = int(np.argmin(mser))
    return best * batch, best < d[-1]


def block_standard_errors(values: Any) -> tuple[np.ndarray, np.ndarray]:
    """Standard error of the mean from block means, for block lengths 1, 2, 4, ...

    Only block lengths leaving at least ``MIN_BLOCKS`` blocks are used.

    Returns
    -------
    lengths : ndarray of int64
        Block lengths in events.
    errors : ndarray of float64
        Standard error of the mean at each length.
    """
    data = np.asarray(values, dtype=np.float64)
    lengths, errors = [], []
    length = 1
    while len(data) // length >= MIN_BLOCKS:
        blocks = len(data) // length
        means = data[: blocks * length].reshape(blocks, length).mean(axis=1)
        lengths.append(length)
        errors.append(float(np.std(means, ddof=1) / math.sqrt(blocks)))
        length *= 2
    return np.asarray(lengths, dtype=np.int64), np.asarray(errors)


def steady_state(series: Any, grains: int, *, initial: float | None = None,
                 start: int | None = None) -> SteadyState:
    """Plateau start, mean and error of a per-event series (packing fraction).

    Parameters
    ----------
    series : array_like, shape (n,)
        Packing fraction after each avalanche, in event order (the
        ``packing_fraction`` column of ``avalanches.parquet``); dimensionless.
    grains : int
        Number of grains N, to express the transient in avalanches per grain.
    initial : float, optional
        Packing fraction before the first avalanche (of the deposit); the
        first entry of ``series`` if not given.
    start : int, optional
        First event of the plateau, given by the user instead of found by the MSER-5
        rule (``rule`` then reads ``"given"`` and ``reached`` is True); it must leave
        at least ``MIN_EVENTS`` events.

    Returns
    -------
    SteadyState
    """
    data = _check_series(series)
    if not isinstance(grains, int | np.integer) or grains <= 0:
        raise InputError(f"grains must be a positive integer, got {grains!r}")
    rule = "MSER-5"
    if start is None:
        start, interior = mser_truncation(data)
    else:
        if isinstance(start, bool) or not isinstance(start, int | np.integer) or start < 0:
            raise InputError(f"plateau start must be a non-negative integer, got {start!r}")
        if len(data) - start < MIN_EVENTS:
            raise InputError(f"plateau start {start} leaves {len(data) - start} events; "
                             f"at least {MIN_EVENTS} are needed")
        start, interior, rule = int(start), True, "given"
    plateau = data[start:]
    _, errors = block_standard_errors(plateau)
    naive = float(np.std(plateau, ddof=1) / math.sqrt(len(plateau)))
    error = float(errors.max()) if len(errors) else naive
    correlation = 0.5 * (error / naive) ** 2 if naive > 0 else math.nan
    return SteadyState(
        initial=float(data[0] if initial is None else initial),
        start_event=int(start),
        avalanches_per_grain=start / int(grains),
        mean=float(plateau.mean()),
        error=error,
        naive_error=naive,
        correlation_time=float(correlation),
        n_plateau=len(plateau),
        reached=bool(interior),
        rule=rule,
    )
