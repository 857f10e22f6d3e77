"""Finite-size scaling of avalanche distributions across system sizes.

If avalanches are critical, the size distribution in a system of linear size
``L`` takes the form (simple finite-size scaling)::

    D(s, L) = s^-tau G(s / L^D)

with a cutoff function ``G`` and a cutoff exponent ``D``.  Two consequences
are measured here, independently of the direct fit of :mod:`comparison.measure.fits`:

* Moment analysis (De Menech, Stella and Tebaldi, Phys. Rev. E 58, R2677,
  1998): for ``q > tau - 1`` the moments grow as
  ``<s^q> ~ L^sigma(q)`` with ``sigma(q) = D (q + 1 - tau)``, so the slope of
  ``sigma(q)`` against ``q`` is ``D`` and its intercept ``D (1 - tau)``
  gives ``tau = 1 - intercept / D``.
* Data collapse: ``D(s, L) s^tau`` against ``s / L^D`` falls on one curve
  for all ``L`` when the exponents are right.

``L`` is whatever size the caller passes: the bin width L of the paper's
runs, or the number of grains N.  Errors come from a bootstrap over the
events of each size.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from comparison.measure.fits import log_binned
from engine_api import InputError

__all__ = ["CollapseCurve", "MomentAnalysis", "collapse", "moment_analysis"]

#: Moment orders computed by default.
DEFAULT_Q = np.round(np.arange(0.5, 4.01, 0.25), 2)

#: Orders over which sigma(q) is fitted by a line: above tau - 1 for every
#: exponent the paper reports (tau <= 2.1), below the orders that only the
#: few largest events decide.
DEFAULT_Q_FIT = (1.5, 3.0)


@dataclass(frozen=True)
class MomentAnalysis:
    """Result of :func:`moment_analysis`.

    Attributes
    ----------
    sizes : ndarray, shape (k,)
        System sizes L, increasing.
    n_events : ndarray of int64, shape (k,)
        Events used at each size.
    q : ndarray, shape (m,)
        Moment orders.
    log_moments : ndarray, shape (k, m)
        ``log <s^q>`` at each size and order.
    sigma, sigma_error : ndarray, shape (m,)
        Slope of ``log <s^q>`` against ``log L`` and its bootstrap error.
    D, D_error : float
        Cutoff exponent: slope of ``sigma(q)`` on ``q_fit``.
    tau, tau_error : float
        ``1 - intercept / D`` on ``q_fit``.
    q_fit : tuple of float
        Range of ``q`` fitted for D and tau.
    bootstrap : int
        Number of bootstrap resamples.
    """

    sizes: np.ndarray
    n_events: np.ndarray
    q: np.ndarray
    log_moments: np.ndarray
    sigma: np.ndarray
    sigma_error: np.ndarray
    D: float
    D_error: float
    tau: float
    tau_error: float
    q_fit: tuple[float, float]
    bootstrap: int

    def to_dict(self) -> dict[str, Any]:
        def number(v):
            return float(v) if math.isfinite(v) else None

        return {
            "sizes": [float(v) for v in self.sizes],
            "n_events": [int(v) for v in self.n_events],
            "q": [float(v) for v in self.q],
            "sigma": [number(v) for v in self.sigma],
            "sigma_error": [number(v) for v in self.sigma_error],
            "D": number(self.D),
            "D_error": number(self.D_error),
            "tau": number(self.tau),
            "tau_error": number(self.tau_error),
            "q_fit": [float(self.q_fit[0]), float(self.q_fit[1])],
            "bootstrap": int(self.bootstrap),
        }


def _check_samples(sizes: Sequence[float], samples: Sequence[Any]) -> tuple[np.ndarray, list[np.ndarray]]:
    size_array = np.asarray(sizes, dtype=np.float64)
    if size_array.ndim != 1 or len(size_array) != len(samples):
        raise InputError("sizes and samples must be sequences of the same length")
    if len(size_array) < 2:
        raise InputError("finite-size scaling needs at least two system sizes")
    if not np.all(size_array > 0) or len(np.unique(size_array)) != len(size_array):
        raise InputError("system sizes must be positive and distinct")
    arrays = []
    for sample in samples:
        data = np.asarray(sample, dtype=np.float64)
        if data.ndim != 1 or len(data) == 0:
            raise InputError("each sample must be a non-empty one-dimensional array")
        if not np.all(np.isfinite(data)) or np.any(data <= 0):
            raise InputError("avalanche sizes must be positive and finite (drop zero-size events)")
        arrays.append(data)
    order = np.argsort(size_array)
    return size_array[order], [arrays[i] for i in order]


class _MomentTable:
    """``log <s^q>`` of one sample and of its bootstrap resamples.

    The sample is reduced to its distinct values and their counts, so that a
    resample is one multinomial draw and its moments one matrix product;
    powers are scaled by their largest value (a log-sum-exp) so that large q
    cannot overflow.
    """

    def __init__(self, data: np.ndarray, q: np.ndarray) -> None:
        values, counts = np.unique(data, return_counts=True)
        self.n = len(data)
        self.probabilities = counts / self.n
        exponents = q[:, None] * np.log(values)[None, :]
        self.peak = exponents.max(axis=1)
        self.scaled_powers = np.exp(exponents - self.peak[:, None])
        self.counts = counts

    def log_moments(self, counts: np.ndarray | None = None) -> np.ndarray:
        weights = self.counts if counts is None else counts
        return self.peak + np.log(self.scaled_powers @ weights / self.n)

    def resample(self, generator: np.random.Generator) -> np.ndarray:
        return self.log_moments(generator.multinomial(self.n, self.probabilities))


def _exponents(log_sizes: np.ndarray, log_moments: np.ndarray, q: np.ndarray, fit_mask: np.ndarray):
    slopes = np.polyfit(log_sizes, log_moments, 1)[0]  # one slope per q
    D, intercept = np.polyfit(q[fit_mask], slopes[fit_mask], 1)
    tau = 1.0 - intercept / D if D != 0 else math.nan
    return slopes, float(D), float(tau)


def moment_analysis(
    sizes: Sequence[float],
    samples: Sequence[Any],
    *,
    q: Any = None,
    q_fit: tuple[float, float] = DEFAULT_Q_FIT,
    bootstrap: int = 100,
    rng: Any = None,
) -> MomentAnalysis:
    """Moment analysis ``<s^q> ~ L^{D (q + 1 - tau)}`` over several system sizes.

    Parameters
    ----------
    sizes : sequence of float, length k >= 2
        System size of each sample (L in cell units, or N).
    samples : sequence of array_like
        Avalanche sizes (or lifetimes) at each system size; positive.
    q : array_like, optional
        Moment orders (default 0.5, 0.75, ..., 4).
    q_fit : (float, float)
        Orders fitted by the line ``sigma(q) = D q + D (1 - tau)``; should lie above ``tau - 1``.
    bootstrap : int
        Resamples of each size's events for the errors (0 for none).
    rng : seed or numpy.random.Generator
        Randomness of the bootstrap.

    Returns
    -------
    MomentAnalysis
    """
    size_array, arrays = _check_samples(sizes, samples)
    orders = DEFAULT_Q if q is None else np.asarray(q, dtype=np.float64)
    if orders.ndim != 1 or len(orders) < 2 or np.any(orders <= 0):
        raise InputError("q must hold at least two positive orders")
    fit_mask = (orders >= q_fit[0] - 1e-12) & (orders <= q_fit[1] + 1e-12)
    if fit_mask.sum() < 2:
        raise InputError(f"q_fit {q_fit} must contain at least two of the orders q")
    if not isinstance(bootstrap, int | np.integer) or bootstrap < 0:
        raise InputError(f"bootstrap must be a non-negative integer, got {bootstrap!r}")
    generator = np.random.default_rng(rng)
    log_sizes = np.log(size_array)
    tables = [_MomentTable(data, orders) for data in arrays]
    log_moments = np.array([table.log_moments() for table in tables])
    sigma, D, tau = _exponents(log_sizes, log_moments, orders, fit_mask)

    boot_sigma = np.empty((bootstrap, len(orders)))
    boot_D = np.empty(bootstrap)
    boot_tau = np.empty(bootstrap)
    for b in range(bootstrap):
        resampled = np.array([table.resample(generator) for table in tables])
        boot_sigma[b], boot_D[b], boot_tau[b] = _exponents(log_sizes, resampled, orders, fit_mask)
    if bootstrap > 1:
        sigma_error = boot_sigma.std(axis=0, ddof=1)
        D_error = float(boot_D.std(ddof=1))
        tau_error = float(boot_tau.std(ddof=1))
    else:
        sigma_error = np.full(len(orders), math.nan)
        D_error = tau_error = math.nan
    return MomentAnalysis(
        sizes=size_array,
        n_events=np.array([len(a) for a in arrays], dtype=np.int64),
        q=orders,
        log_moments=log_moments,
        sigma=sigma,
        sigma_error=sigma_error,
        D=D,
        D_error=D_error,
        tau=tau,
        tau_error=tau_error,
        q_fit=(float(q_fit[0]), float(q_fit[1])),
        bootstrap=int(bootstrap),
    )


@dataclass(frozen=True)
class CollapseCurve:
    """One system size of a data collapse.

    Attributes
    ----------
    size : float
        System size L.
    x : ndarray
        Rescaled size ``s / L^D`` at the log-bin centres.
    y : ndarray
        Rescaled distribution ``D(s, L) s^tau``.
    y_error : ndarray
        Poisson error of ``y``.
    """

    size: float
    x: np.ndarray
    y: np.ndarray
    y_error: np.ndarray


def collapse(
    sizes: Sequence[float],
    samples: Sequence[Any],
    *,
    tau: float,
    D: float,
    bins_per_decade: int = 10,
    discrete: bool = True,
) -> list[CollapseCurve]:
    """Data for the collapse plot ``D(s, L) s^tau`` against ``s / L^D``.

    Parameters
    ----------
    sizes : sequence of float
        System sizes L.
    samples : sequence of array_like
        Avalanche sizes at each L (integers >= 1 when ``discrete``).
    tau, D : float
        Exponents to test (from :func:`moment_analysis` or a direct fit).
    bins_per_decade : int
        Log-bins per decade of ``s``.
    discrete : bool
        Integer data (bins count whole integers).

    Returns
    -------
    list of CollapseCurve
        One per size, in increasing size.
    """
    size_array, arrays = _check_samples(sizes, samples)
    if not (math.isfinite(tau) and math.isfinite(D)):
        raise InputError("tau and D must be finite")
    curves = []
    for size, data in zip(size_array, arrays, strict=True):
        binned = log_binned(data, bins_per_decade=bins_per_decade, discrete=discrete)
        scale = binned.centres**tau
        curves.append(CollapseCurve(
            size=float(size),
            x=binned.centres / size**D,
            y=binned.density * scale,
            y_error=binned.error * scale,
        ))
    return curves
