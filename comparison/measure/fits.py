"""Power-law fits of avalanche sizes and lifetimes, with honest errors.

The paper reports ``D(s) ~ s^-tau_s`` and ``D(t) ~ t^-tau_t`` from the slope of
a log-log plot (Manna and Khakhar 1998, Fig. 2: ``tau_s ~ 1.7``, ``tau_t ~ 2.1``
for the discs).  Here the exponent is measured by the method of Clauset,
Shalizi and Newman, SIAM Review 51, 661 (2009) (CSN below):

1. For each candidate lower cutoff ``xmin`` the exponent is the maximum
   likelihood estimate on the tail ``xmin <= x (<= xmax)``.  For integer data
   the model is the discrete power law (CSN eq. 2.4 with an optional upper
   cutoff)::

       p(x) = x^-alpha / Z(alpha),  Z = sum_{x=xmin}^{xmax} x^-alpha

   (:func:`power_sum`: the terms below 32 one by one, the rest by its
   Euler-Maclaurin expansion; without an upper cutoff this is the Hurwitz
   zeta function ``zeta(alpha, xmin)``).  For real data it is the continuous
   power law with ``Z = int_xmin^xmax x^-alpha dx``.  Without an upper cutoff
   alpha > 1; with one, every alpha is normalisable and the search runs over
   ``0 < alpha < 12`` (:func:`alpha_bounds`), so a truncated law of slope 1
   or below is measured, not stopped at the bound.
2. ``xmin`` is the candidate with the smallest Kolmogorov-Smirnov distance
   between the empirical and the fitted distribution of the tail (CSN sec. 3.3).
3. The standard error comes from the Fisher information, the bootstrap
   confidence interval from resampling the events (CSN sec. 3.4), and the
   power law is compared with a power law with an exponential cutoff
   ``x^-alpha exp(-lambda x)`` by a likelihood ratio (CSN sec. 5, nested models).
   Successive avalanches of one pile are not independent, so by default the
   resamples are circular blocks of consecutive events, ``BLOCKS_PER_TAU``
   times the measured integrated autocorrelation time long
   (:func:`estimator_correlation_time`, :func:`block_length_for`), and
   ``correlated_error`` is the error to quote.

The straight part of a distribution that ends in a bump, as the paper reads
Fig. 2, is the widest window below the bump over which a chi-square test does
not reject the truncated power law (:func:`straight_part`).

Speed: the scan over ``xmin`` is vectorised.  All candidates are fitted at
once by a golden-section search on the (concave) log-likelihood, and the KS
distances of all candidates are computed on one matrix of tail masses, with
the power sums at large arguments taken from their Euler-Maclaurin
expansion (relative error below 1e-11, tested against direct sums and
``scipy.special.zeta``), which is about ten times cheaper than
``scipy.special.zeta`` per value.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy import integrate, optimize, special, stats

from comparison._common import json_ready
from engine_api import InputError

__all__ = ["LogBinned", "PowerLawFit", "StraightPart", "WindowScan", "alpha_bounds",
           "block_length_for", "bump_start", "estimator_correlation_time", "fit_power_law",
           "hurwitz_zeta", "integrated_autocorrelation_time", "log_binned", "log_normaliser",
           "power_law_gof", "power_sum", "straight_part", "straight_part_cutoff",
           "straight_part_fit"]

#: Smallest and largest exponent the search considers.  A power law without an
#: upper cutoff is normalisable only for alpha > 1; every exponent in the paper
#: lies between 1.3 and 2.2.
ALPHA_BOUNDS = (1.0 + 1e-6, 12.0)

#: The same with a finite upper cutoff, where every exponent is normalisable:
#: down to a flat distribution (alpha = 0).  A rising histogram has its
#: maximum below 0 and is flagged ``at_bound``.
ALPHA_BOUNDS_TRUNCATED = (1e-6, 12.0)

#: An exponent closer than this to an end of its bounds counts as at the bound.
_BOUND_MARGIN = 1e-4

#: Golden-section iterations: the bracket shrinks by 0.618 per step, so 70 steps
#: take the 11-wide bracket below 1e-13, beyond the precision that matters.
_GOLDEN_STEPS = 70

#: Below this argument ``hurwitz_zeta`` calls scipy; above it uses the
#: Euler-Maclaurin expansion, whose first omitted term is below 1e-11 of the
#: value for alpha <= 12 (see ``_euler_maclaurin_zeta``).
_ZETA_ASYMPTOTIC_FROM = 32.0

#: Matrix elements per chunk of the KS scan (memory bound: a few arrays of
#: this many float64 at a time, about 32 MB each).
_KS_CHUNK = 4_000_000


def hurwitz_zeta(s: np.ndarray | float, q: np.ndarray | float) -> np.ndarray:
    """Hurwitz zeta function ``zeta(s, q) = sum_{k>=0} (k + q)^-s`` for ``s > 1, q >= 1``.

    Equal to ``scipy.special.zeta(s, q)`` to a relative 1e-11; for ``q >= 32``
    it uses the Euler-Maclaurin expansion with the Bernoulli terms up to B_8
    (Abramowitz and Stegun 23.1.30), which needs one power per value.
    """
    s, q = np.broadcast_arrays(np.asarray(s, dtype=np.float64), np.asarray(q, dtype=np.float64))
    out = np.empty(s.shape, dtype=np.float64)
    small = q < _ZETA_ASYMPTOTIC_FROM
    if np.any(small):
        out[small] = special.zeta(s[small], q[small])
    large = ~small
    if np.any(large):
        out[large] = _euler_maclaurin_zeta(s[large], q[large])
    return out


def _euler_maclaurin_zeta(s: np.ndarray, q: np.ndarray) -> np.ndarray:
    # zeta(s,q) = q^(1-s)/(s-1) + q^-s/2 + sum_k B_2k/(2k)! (s)_(2k-1) q^(-s-2k+1);
    # B2 = 1/6, B4 = -1/30, B6 = 1/42, B8 = -1/30.  The first omitted term
    # (B10) is below 1e-11 of the leading one for q >= 32 and s <= 12.
    return q ** (1.0 - s) / (s - 1.0) + _em_correction(s, q)


def _em_correction(s: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``zeta(s, q) - q^(1-s)/(s-1)``: the Euler-Maclaurin terms after the integral (q >= 32).

    Valid for every real ``s`` (the expansion is asymptotic in q, not in s), so
    that differences of it give finite power sums for ``s <= 1`` too.
    """
    q_to_minus_s = q ** (-s)
    inv_q2 = 1.0 / (q * q)
    rising = s
    term_sum = (1.0 / 12.0) * rising / q
    rising = rising * (s + 1.0) * (s + 2.0)
    term_sum = term_sum - (1.0 / 720.0) * rising / q * inv_q2
    rising = rising * (s + 3.0) * (s + 4.0)
    term_sum = term_sum + (1.0 / 30240.0) * rising / q * inv_q2 * inv_q2
    rising = rising * (s + 5.0) * (s + 6.0)
    term_sum = term_sum - (1.0 / 1209600.0) * rising / q * inv_q2 * inv_q2 * inv_q2
    return q_to_minus_s * (0.5 + term_sum)


def _head_sum(s: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``sum_{x=q}^{31} x^-s`` for integer ``q < 32`` (0 for ``q >= 32``), summed term by term."""
    out = np.zeros(s.shape)
    small = q < _ZETA_ASYMPTOTIC_FROM
    if np.any(small):
        s_small, q_small = s[small], q[small]
        total = np.zeros(s_small.shape)
        for k in range(int(_ZETA_ASYMPTOTIC_FROM) - 1):
            x = q_small + k
            total += np.where(x < _ZETA_ASYMPTOTIC_FROM, x ** (-s_small), 0.0)
        out[small] = total
    return out


def _power_integral(s: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``int_a^b x^-s dx = (b^(1-s) - a^(1-s)) / (1-s)``, finite ``b >= a > 0``, smooth through s = 1.

    Written as ``a^(1-s) log(b/a) expm1(z)/z`` with ``z = (1-s) log(b/a)``,
    whose limit at ``z = 0`` is ``a^(1-s) log(b/a)`` (``log(b/a)`` at s = 1).
    """
    u = 1.0 - s
    log_ratio = np.log(b) - np.log(a)
    z = u * log_ratio
    tiny = np.abs(z) < 1e-8
    safe_z = np.where(tiny, 1.0, z)
    factor = np.where(tiny, 1.0 + 0.5 * z, np.expm1(safe_z) / safe_z)
    return a**u * log_ratio * factor


def power_sum(s: Any, a: Any, b: Any) -> np.ndarray:
    """``sum_{x=a}^{b} x^-s`` over the integers ``a <= x <= floor(b)``, for every real ``s``.

    ``a`` is an integer >= 1; ``b`` may be ``inf`` (then ``s > 1`` is needed).
    The terms below 32 are summed one by one; from 32 on the sum is the
    integral plus the Euler-Maclaurin corrections (``_em_correction``, relative
    error below 1e-11 as for ``hurwitz_zeta``), so a wide range costs no more
    than a narrow one.  Unlike a difference of Hurwitz zeta functions from
    scipy, this holds for ``s <= 1``, where only a finite ``b`` makes the sum
    finite.
    """
    s, a, b = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (s, a, b)))
    start = np.maximum(a, _ZETA_ASYMPTOTIC_FROM)
    finite = np.isfinite(b)
    after = np.where(finite, np.floor(b) + 1.0, np.inf)  # first integer beyond the range
    stop = np.maximum(after, _ZETA_ASYMPTOTIC_FROM)
    total = _head_sum(s, a) - _head_sum(s, np.where(finite, after, np.inf))
    tail = np.empty(s.shape)
    if np.any(finite):
        f_s, f_start, f_stop = s[finite], start[finite], stop[finite]
        tail[finite] = (_power_integral(f_s, f_start, f_stop)
                        + _em_correction(f_s, f_start) - _em_correction(f_s, f_stop))
    infinite = ~finite
    if np.any(infinite):
        i_s, i_start = s[infinite], start[infinite]
        tail[infinite] = i_start ** (1.0 - i_s) / (i_s - 1.0) + _em_correction(i_s, i_start)
    return total + tail


def alpha_bounds(xmax: float) -> tuple[float, float]:
    """Exponents the search considers: ``ALPHA_BOUNDS``, or ``ALPHA_BOUNDS_TRUNCATED`` for a finite ``xmax``."""
    return ALPHA_BOUNDS_TRUNCATED if np.all(np.isfinite(xmax)) else ALPHA_BOUNDS


def log_normaliser(alpha: Any, xmin: Any, xmax: Any, discrete: bool) -> np.ndarray:
    """``log Z(alpha)`` of the power law on ``[xmin, xmax]`` (``xmax`` may be inf).

    Discrete: ``Z = sum_{x=xmin}^{xmax} x^-alpha`` (:func:`power_sum`);
    continuous: ``Z = int_xmin^xmax x^-alpha dx``.  Finite for every alpha when
    ``xmax`` is finite, for alpha > 1 otherwise.
    """
    alpha = np.asarray(alpha, dtype=np.float64)
    if discrete:
        return np.log(power_sum(alpha, xmin, xmax))
    alpha, xmin, xmax = np.broadcast_arrays(alpha, np.asarray(xmin, dtype=np.float64),
                                            np.asarray(xmax, dtype=np.float64))
    if np.all(np.isfinite(xmax)):
        return np.log(_power_integral(alpha, xmin, xmax))
    return np.log(xmin ** (1.0 - alpha) / (alpha - 1.0))


def _mle_alpha(mean_log, xmin, xmax, discrete: bool) -> np.ndarray:
    """Maximum-likelihood exponents, vectorised over candidates.

    Maximises ``-alpha * mean_log - log Z(alpha)`` (the log-likelihood per
    event) by golden-section search; the function is concave in alpha (log Z
    is a log-partition function), so the search finds the global maximum in
    :func:`alpha_bounds` (or the bound itself when the maximum lies beyond).
    """
    mean_log = np.asarray(mean_log, dtype=np.float64)
    shape = np.broadcast_shapes(mean_log.shape, np.shape(xmin), np.shape(xmax))
    bounds = alpha_bounds(xmax)
    lo = np.full(shape, bounds[0])
    hi = np.full(shape, bounds[1])
    ratio = (math.sqrt(5.0) - 1.0) / 2.0

    def objective(alpha):
        return -alpha * mean_log - log_normaliser(alpha, xmin, xmax, discrete)

    a = hi - ratio * (hi - lo)
    b = lo + ratio * (hi - lo)
    fa = objective(a)
    fb = objective(b)
    for _ in range(_GOLDEN_STEPS):
        left_better = fa > fb
        # Keep [lo, b] when f(a) > f(b), otherwise [a, hi].
        hi = np.where(left_better, b, hi)
        lo = np.where(left_better, lo, a)
        new_a = np.where(left_better, hi - ratio * (hi - lo), b)
        new_b = np.where(left_better, a, lo + ratio * (hi - lo))
        a, b = new_a, new_b
        fa_new = np.where(left_better, np.nan, fb)
        fb_new = np.where(left_better, fa, np.nan)
        need_a = left_better
        need_b = ~left_better
        if np.any(need_a):
            fa_new = np.where(need_a, objective(a), fa_new)
        if np.any(need_b):
            fb_new = np.where(need_b, objective(b), fb_new)
        fa, fb = fa_new, fb_new
    return 0.5 * (lo + hi)


def _fisher_error(alpha: float, xmin: float, xmax: float, n: int, discrete: bool) -> float:
    """Standard error ``1 / sqrt(n Var(log x))`` of the MLE (Fisher information).

    For ``p(x) ~ x^-alpha`` the Fisher information per event is
    ``d^2 log Z / d alpha^2 = Var(log x)``, taken here by a central second
    difference with step 1e-3 (truncation error ~1e-7 relative).
    """
    step = 1e-3
    alphas = np.array([alpha - step, alpha, alpha + step])
    alphas = np.maximum(alphas, alpha_bounds(xmax)[0] + 1e-9)
    log_z = log_normaliser(alphas, xmin, xmax, discrete)
    h = (alphas[2] - alphas[0]) / 2.0
    curvature = (log_z[2] - 2.0 * log_z[1] + log_z[0]) / (h * h)
    if not curvature > 0:
        return math.nan
    return 1.0 / math.sqrt(n * curvature)


def _ks_distances(values, counts, candidates, alphas, xmax, discrete: bool) -> np.ndarray:
    """KS distance of the fitted power law for each candidate cutoff.

    ``values`` are the sorted unique observations inside ``[min, xmax]`` with
    their ``counts``; candidate ``k`` has ``xmin = values[candidates[k]]`` and
    exponent ``alphas[k]``.  For discrete data the supremum is taken over every
    integer of the tail, not only the observed ones: between two observed
    values the empirical CDF is flat while the model's rises, so the supremum
    on each gap is at one of its two ends.  For continuous data the supremum is
    at the observations, on either side of each step.
    """
    u = len(values)
    tail_counts_ge = np.cumsum(counts[::-1])[::-1].astype(np.float64)  # count of x >= values[j]
    tail_counts_gt = np.append(tail_counts_ge[1:], 0.0)  # count of x > values[j]
    distances = np.empty(len(candidates))
    rows_per_chunk = max(1, _KS_CHUNK // max(u, 1))
    columns = np.arange(u)
    for start in range(0, len(candidates), rows_per_chunk):
        cand = candidates[start : start + rows_per_chunk]
        alpha = alphas[start : start + rows_per_chunk, None]
        xmin = values[cand][:, None]
        in_tail = columns[None, :] >= cand[:, None]
        n_tail = tail_counts_ge[cand][:, None]
        emp_gt = tail_counts_gt[None, :] / n_tail  # empirical P(X > values[j])
        grid = np.where(in_tail, values[None, :], xmin)  # keep the model defined off-tail
        if discrete:
            norm = power_sum(alpha, xmin, xmax)
            mass_ge = power_sum(alpha, grid, xmax) / norm  # model P(X >= values[j])
            mass_gt = mass_ge - grid ** (-alpha) / norm  # model P(X > values[j])
            # Model P(X >= next observed value): the mass just after each gap.
            mass_next = np.append(mass_ge[:, 1:], np.zeros((len(cand), 1)), axis=1)
            gap_start = np.abs(emp_gt - mass_gt)
            gap_end = np.abs(emp_gt - mass_next)
        else:
            if np.isfinite(xmax):
                mass_gt = (_power_integral(alpha, grid, np.full(grid.shape, xmax))
                           / _power_integral(alpha, xmin, np.full(xmin.shape, xmax)))
            else:
                mass_gt = (grid / xmin) ** (1.0 - alpha)
            emp_ge = tail_counts_ge[None, :] / n_tail
            gap_start = np.abs(emp_gt - mass_gt)
            gap_end = np.abs(emp_ge - mass_gt)
        distance = np.where(in_tail, np.maximum(gap_start, gap_end), 0.0)
        distances[start : start + rows_per_chunk] = distance.max(axis=1)
    return distances


# --------------------------------------------------------------------------
# power law with exponential cutoff, for the likelihood-ratio test
# --------------------------------------------------------------------------

#: Terms summed exactly before the Euler-Maclaurin tail of the cutoff
#: normaliser; at x > xmin + 1000 the remainder's correction terms are below
#: 1e-10 of the tail.
_CUTOFF_EXACT_TERMS = 1000


def _tail_integral(alpha: float, lam: float, start: float, stop: float) -> float:
    """``int_start^stop x^-alpha exp(-lam x) dx`` by quadrature in ``u = log x``.

    In ``u`` the integrand ``exp((1 - alpha) u - lam e^u)`` is smooth and has
    no power-law tail to chase.  Quadrature warnings are silenced because the
    caller, an optimiser, only needs the value; accuracy is checked in the
    tests against exact sums.
    """
    upper = math.log(stop) if np.isfinite(stop) else np.inf

    def integrand(u):
        return math.exp((1.0 - alpha) * u - lam * math.exp(u)) if u < 700 else 0.0

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", integrate.IntegrationWarning)
        value, _ = integrate.quad(integrand, math.log(start), upper, limit=200)
    return value


def _cutoff_log_normaliser(alpha: float, lam: float, xmin: float, xmax: float, discrete: bool) -> float:
    """``log C`` with ``C = sum_{x=xmin}^{xmax} x^-alpha exp(-lam x)`` (or the integral)."""

    def density(x):
        return np.exp(-alpha * np.log(x) - lam * x)

    if not discrete:
        return math.log(_tail_integral(alpha, lam, xmin, xmax))
    last_exact = xmin + _CUTOFF_EXACT_TERMS - 1
    if np.isfinite(xmax) and xmax <= last_exact:
        return math.log(float(np.sum(density(np.arange(xmin, xmax + 1.0)))))
    head = float(np.sum(density(np.arange(xmin, last_exact + 1.0))))
    start = last_exact + 1.0
    # Euler-Maclaurin: sum_{x=a}^{b} f = int_a^b f + (f(a) + f(b))/2 + (f'(b) - f'(a))/12 + ...
    f_start = float(density(start))
    tail = _tail_integral(alpha, lam, start, xmax) + 0.5 * f_start
    tail -= f_start * (-alpha / start - lam) / 12.0
    if np.isfinite(xmax):
        f_end = float(density(xmax))
        tail += 0.5 * f_end + f_end * (-alpha / xmax - lam) / 12.0
    return math.log(head + tail)


def _fit_cutoff(sum_log: float, sum_x: float, n: int, xmin: float, xmax: float,
                discrete: bool, alpha_start: float) -> tuple[float, float, float]:
    """MLE of ``x^-alpha exp(-lambda x)`` on the tail: (alpha, lambda, log-likelihood).

    lambda is optimised as ``exp(eta)`` so it stays positive; the power law is
    the limit lambda -> 0, whose log-likelihood is the floor of this one.
    """

    def negative_log_likelihood(params):
        alpha, eta = params
        lam = math.exp(eta)
        if alpha < -5.0 or alpha > ALPHA_BOUNDS[1]:
            return np.inf
        try:
            log_c = _cutoff_log_normaliser(alpha, lam, xmin, xmax, discrete)
        except (OverflowError, ValueError, ZeroDivisionError):
            return np.inf
        value = alpha * sum_log + lam * sum_x + n * log_c
        return value if np.isfinite(value) else np.inf

    mean_x = sum_x / n
    best = None
    # Two starts: a weak cutoff far beyond the data and one at the mean.
    for eta0 in (math.log(0.1 / max(mean_x, xmin) / 10.0), math.log(1.0 / max(mean_x, 1.0))):
        result = optimize.minimize(
            negative_log_likelihood,
            x0=np.array([alpha_start - 0.2, eta0]),
            method="Nelder-Mead",
            options={"xatol": 1e-6, "fatol": 1e-6, "maxiter": 600},
        )
        if best is None or result.fun < best.fun:
            best = result
    alpha, eta = best.x
    return float(alpha), float(math.exp(eta)), float(-best.fun)


# --------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class PowerLawFit:
    """Result of :func:`fit_power_law`.

    Attributes
    ----------
    alpha : float
        Maximum-likelihood exponent (``tau`` in the paper's notation).
    alpha_error : float
        Standard error from the Fisher information, ``1 / sqrt(n_tail Var(log x))``.
    ci_low, ci_high : float
        Bootstrap percentile confidence interval of alpha at ``ci_level``
        (NaN when ``bootstrap == 0``).
    ci_level : float
        Coverage of the interval (0.95).
    bootstrap : int
        Number of bootstrap resamples.
    bootstrap_error : float
        Standard deviation of the bootstrap exponents.
    xmin : float
        Lower cutoff: chosen by the KS distance unless it was given.
    xmax : float
        Upper cutoff (``inf`` for none).
    xmin_fixed : bool
        True when ``xmin`` was given by the caller.
    n_tail, n_total : int
        Events inside ``[xmin, xmax]`` and events in the sample.
    ks_distance : float
        KS distance between the tail and the fitted law.
    log_likelihood : float
        Log-likelihood of the tail under the fitted power law.
    cutoff_alpha, cutoff_lambda : float
        Parameters of the power law with exponential cutoff
        ``x^-alpha exp(-lambda x)`` fitted to the same tail (lambda in 1/units of x).
    lr_R : float
        ``log L(power law) - log L(with cutoff)``; negative favours the cutoff.
    lr_p : float
        p-value of ``lr_R`` for nested models: ``chi2.sf(|2 R|, 1)`` (Wilks;
        CSN sec. 5.1).  Small p means the cutoff is a significantly better fit.
    discrete : bool
        Whether the discrete law was fitted.
    at_bound : bool
        True when the likelihood maximum lies at an end of :func:`alpha_bounds`
        (the data are not a power law with ``1 < alpha < 12``, or ``0 < alpha
        < 12`` with a finite ``xmax``, on this range: a flat or rising
        distribution, or a near-vertical drop); alpha and its errors then mean
        little.
    correlation_time : float
        Integrated autocorrelation time ``tau_int`` (events) of the sample in
        the order given (:func:`estimator_correlation_time`): 0.5 for
        independent events.
    block_length : int
        Events per block of the bootstrap (1: events resampled one by one).
    correlated_error : float
        Standard error of alpha that allows for the correlation: the
        block-bootstrap ``bootstrap_error`` when there are at least two
        resamples, else ``alpha_error * sqrt(max(1, 2 tau_int))`` (the
        variance of a mean of correlated events is ``2 tau_int`` times that
        of independent ones).
    """

    alpha: float
    alpha_error: float
    ci_low: float
    ci_high: float
    ci_level: float
    bootstrap: int
    bootstrap_error: float
    xmin: float
    xmax: float
    xmin_fixed: bool
    n_tail: int
    n_total: int
    ks_distance: float
    log_likelihood: float
    cutoff_alpha: float
    cutoff_lambda: float
    lr_R: float
    lr_p: float
    discrete: bool
    at_bound: bool
    correlation_time: float = 0.5
    block_length: int = 1
    correlated_error: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict; non-finite numbers become ``None``."""
        return {key: json_ready(value) for key, value in asdict(self).items()}


def _check_values(values: Any, discrete: bool) -> np.ndarray:
    data = np.asarray(values)
    if data.ndim != 1:
        raise InputError(f"values must be one-dimensional, got shape {data.shape}")
    if data.size == 0:
        raise InputError("values is empty")
    if not np.issubdtype(data.dtype, np.number) or np.issubdtype(data.dtype, np.complexfloating):
        raise InputError(f"values must be real numbers, got dtype {data.dtype}")
    data = data.astype(np.float64)
    if not np.all(np.isfinite(data)):
        raise InputError("values must be finite")
    if discrete:
        if np.any(data < 1):
            raise InputError("discrete values must be integers >= 1 (drop zero-size events first)")
        if np.any(data != np.round(data)):
            raise InputError("discrete=True needs integer values")
    elif np.any(data <= 0):
        raise InputError("continuous values must be positive")
    return data


def _candidate_indices(tail_counts_ge: np.ndarray, min_tail: int, max_candidates: int,
                       min_distinct: int) -> np.ndarray:
    """Indices of unique values usable as ``xmin``: enough events and values above, log-thinned."""
    usable = np.flatnonzero(tail_counts_ge >= min_tail)
    # A tail of a few distinct values fits some exponent perfectly (KS -> 0)
    # whatever the distribution, so the scan would end up there.
    usable = usable[usable <= len(tail_counts_ge) - min_distinct]
    if len(usable) > max_candidates:
        # Keep every small value (where xmin usually lies), thin the large ones geometrically.
        picks = np.unique(np.round(np.geomspace(1, len(usable), max_candidates)).astype(int) - 1)
        usable = usable[picks]
    return usable


def _select_xmin(values, counts, xmax, discrete, min_tail, max_candidates, min_distinct):
    """CSN scan: (xmin index, alpha, ks distance) over all candidates."""
    tail_counts_ge = np.cumsum(counts[::-1])[::-1]
    candidates = _candidate_indices(tail_counts_ge, min_tail, max_candidates, min_distinct)
    if len(candidates) == 0:
        raise InputError(
            f"no candidate xmin leaves at least {min_tail} events and {min_distinct} distinct "
            "values in the tail"
        )
    log_values = np.log(values)
    tail_sum_log = np.cumsum((counts * log_values)[::-1])[::-1]
    mean_log = tail_sum_log[candidates] / tail_counts_ge[candidates]
    alphas = _mle_alpha(mean_log, values[candidates], xmax, discrete)
    distances = _ks_distances(values, counts, candidates, alphas, xmax, discrete)
    best = int(np.argmin(distances))
    return int(candidates[best]), float(alphas[best]), float(distances[best])


def fit_power_law(
    values: Any,
    *,
    discrete: bool = True,
    xmin: float | None = None,
    xmax: float | None = None,
    bootstrap: int = 200,
    rng: Any = None,
    min_tail: int = 50,
    min_distinct: int = 10,
    max_candidates: int = 200,
    ci_level: float = 0.95,
    bootstrap_xmin: bool = False,
    block_length: int | None = None,
) -> PowerLawFit:
    """Fit ``p(x) ~ x^-alpha`` on ``xmin <= x <= xmax`` (Clauset, Shalizi, Newman 2009).

    Parameters
    ----------
    values : array_like, shape (n,)
        Observations in the order they were made: avalanche sizes or
        lifetimes (integers >= 1 when ``discrete``; zero-size events must be
        dropped first).  The order matters only to the block bootstrap.
    discrete : bool
        Fit the discrete law (Hurwitz zeta normalisation) rather than the continuous one.
    xmin : float, optional
        Lower cutoff.  ``None`` chooses it by the KS distance among the unique
        values leaving at least ``min_tail`` events in the tail (at most
        ``max_candidates`` of them, the large ones thinned geometrically).
    xmax : float, optional
        Upper cutoff; events above it are left out and the law is truncated
        there.  ``None`` means no upper cutoff.
    bootstrap : int
        Number of bootstrap resamples of the whole sample for the confidence
        interval (0 for none).  Resamples are circular block bootstraps
        (Politis and Romano 1992) of ``block_length`` consecutive events.
    rng : seed or numpy.random.Generator
        Randomness of the bootstrap.
    min_tail : int
        Fewest events a candidate tail may have.
    min_distinct : int
        Fewest distinct values a candidate tail may have (a tail of two or
        three values fits some exponent with a KS distance near 0, so
        without this floor the scan drifts to the last few values).
    max_candidates : int
        Most ``xmin`` candidates scanned.
    ci_level : float
        Coverage of the bootstrap interval.
    bootstrap_xmin : bool
        If True each resample repeats the whole CSN procedure, xmin scan
        included, so the interval also carries the uncertainty of xmin (CSN
        sec. 3.4; about ``bootstrap`` times slower).  If False (default) each
        resample refits alpha on the chosen ``[xmin, xmax]``: the interval is
        then conditional on that range.
    block_length : int, optional
        Events per bootstrap block.  ``None`` (default) measures the
        correlation time ``tau_int`` of the sample
        (:func:`estimator_correlation_time`) and uses
        :func:`block_length_for` it; 1 resamples single events (correct only
        for independent events).

    Returns
    -------
    PowerLawFit

    Raises
    ------
    ValueError
        For empty, non-finite, non-positive or (when ``discrete``) non-integer
        values, bad cutoffs, or a tail too small to fit.
    """
    data = _check_values(values, discrete)
    if not isinstance(bootstrap, int | np.integer) or bootstrap < 0:
        raise InputError(f"bootstrap must be a non-negative integer, got {bootstrap!r}")
    if not 0 < ci_level < 1:
        raise InputError(f"ci_level must lie in (0, 1), got {ci_level}")
    if min_tail < 2:
        raise InputError(f"min_tail must be at least 2, got {min_tail}")
    if min_distinct < 2:
        raise InputError(f"min_distinct must be at least 2, got {min_distinct}")
    upper = math.inf if xmax is None else float(xmax)
    if xmin is not None and not float(xmin) > 0:
        raise InputError(f"xmin must be positive, got {xmin}")
    if xmin is not None and discrete and float(xmin) != round(float(xmin)):
        raise InputError(f"xmin must be an integer for discrete data, got {xmin}")
    if xmin is not None and not upper > float(xmin):
        raise InputError(f"xmax ({xmax}) must exceed xmin ({xmin})")
    if block_length is not None and (not isinstance(block_length, int | np.integer)
                                     or not 1 <= block_length <= len(data)):
        raise InputError(f"block_length must be an integer in [1, {len(data)}], got {block_length!r}")
    generator = np.random.default_rng(rng)

    n_total = len(data)
    inside = data[data <= upper]
    values_u, counts = np.unique(inside, return_counts=True)
    if len(values_u) < 2:
        raise InputError("need at least two distinct values below xmax to fit a power law")

    if xmin is None:
        xmin_index, alpha, ks = _select_xmin(values_u, counts, upper, discrete, min_tail,
                                             max_candidates, min_distinct)
        xmin_value = float(values_u[xmin_index])
    else:
        xmin_value = float(xmin)
        xmin_index = int(np.searchsorted(values_u, xmin_value))
        n_in = int(counts[xmin_index:].sum())
        if n_in < 2 or xmin_index >= len(values_u) - 1:
            raise InputError(f"fewer than two distinct values in [{xmin_value}, {upper}]")
        mean_log = float(np.sum(counts[xmin_index:] * np.log(values_u[xmin_index:])) / n_in)
        alpha = float(_mle_alpha(mean_log, xmin_value, upper, discrete))
        # KS distance with the tail starting exactly at the given xmin.
        tail_values = values_u[xmin_index:]
        tail_counts = counts[xmin_index:]
        if tail_values[0] != xmin_value:
            tail_values = np.insert(tail_values, 0, xmin_value)
            tail_counts = np.insert(tail_counts, 0, 0)
        ks = float(_ks_distances(tail_values, tail_counts, np.array([0]), np.array([alpha]),
                                 upper, discrete)[0])

    tail_values = values_u[xmin_index:]
    tail_counts = counts[xmin_index:]
    n_tail = int(tail_counts.sum())
    sum_log = float(np.sum(tail_counts * np.log(tail_values)))
    sum_x = float(np.sum(tail_counts * tail_values))
    log_likelihood = float(-alpha * sum_log - n_tail * log_normaliser(alpha, xmin_value, upper, discrete))
    alpha_error = _fisher_error(alpha, xmin_value, upper, n_tail, discrete)

    # Likelihood ratio against the exponential cutoff on the same tail.
    cutoff_alpha, cutoff_lambda, cutoff_ll = _fit_cutoff(
        sum_log, sum_x, n_tail, xmin_value, upper, discrete, alpha
    )
    if cutoff_ll < log_likelihood:
        # The power law is the lambda -> 0 limit of the cutoff law; an optimiser
        # stopping short of it must not make the wider model look worse.
        cutoff_alpha, cutoff_lambda, cutoff_ll = alpha, 0.0, log_likelihood
    lr_R = log_likelihood - cutoff_ll
    lr_p = float(stats.chi2.sf(abs(2.0 * lr_R), 1))

    correlation_time = estimator_correlation_time(data, xmin_value, upper)
    block = block_length_for(correlation_time, n_total) if block_length is None else int(block_length)
    boot_alphas = _bootstrap_alphas(
        data, upper, discrete, xmin_value, bootstrap, generator, bootstrap_xmin,
        (min_tail, max_candidates, min_distinct), xmin is None, block,
    )
    if len(boot_alphas):
        tail_prob = (1.0 - ci_level) / 2.0
        ci_low, ci_high = (float(v) for v in np.quantile(boot_alphas, [tail_prob, 1.0 - tail_prob]))
        bootstrap_error = float(np.std(boot_alphas, ddof=1)) if len(boot_alphas) > 1 else math.nan
    else:
        ci_low = ci_high = bootstrap_error = math.nan
    if len(boot_alphas) >= 2:
        correlated_error = bootstrap_error
    else:
        correlated_error = alpha_error * math.sqrt(max(1.0, 2.0 * correlation_time))

    return PowerLawFit(
        alpha=float(alpha),
        alpha_error=float(alpha_error),
        ci_low=ci_low,
        ci_high=ci_high,
        ci_level=float(ci_level),
        bootstrap=int(bootstrap),
        bootstrap_error=bootstrap_error,
        xmin=xmin_value,
        xmax=upper,
        xmin_fixed=xmin is not None,
        n_tail=n_tail,
        n_total=int(n_total),
        ks_distance=float(ks),
        log_likelihood=log_likelihood,
        cutoff_alpha=float(cutoff_alpha),
        cutoff_lambda=float(cutoff_lambda),
        lr_R=float(lr_R),
        lr_p=lr_p,
        discrete=bool(discrete),
        at_bound=bool(min(alpha - alpha_bounds(upper)[0], alpha_bounds(upper)[1] - alpha)
                      < _BOUND_MARGIN),
        correlation_time=float(correlation_time),
        block_length=int(block),
        correlated_error=float(correlated_error),
    )


def _bootstrap_alphas(data, upper, discrete, xmin_value, bootstrap, generator, rescan,
                      scan_limits, xmin_free, block) -> np.ndarray:
    """Exponents of ``bootstrap`` resamples of the whole sample (see ``fit_power_law``)."""
    if bootstrap == 0:
        return np.zeros(0)
    if block > 1:
        return _block_bootstrap_alphas(data, upper, discrete, xmin_value, bootstrap, generator,
                                       rescan and xmin_free, scan_limits, block)
    n_total = len(data)
    inside = data[data <= upper]
    values_u, counts = np.unique(inside, return_counts=True)
    if rescan and xmin_free:
        all_values, all_counts = np.unique(data, return_counts=True)
        probabilities = all_counts / n_total
        inside_mask = all_values <= upper
        alphas = np.empty(bootstrap)
        for b in range(bootstrap):
            resampled = generator.multinomial(n_total, probabilities)[inside_mask]
            keep = resampled > 0
            _, alphas[b], _ = _select_xmin(all_values[inside_mask][keep], resampled[keep], upper,
                                           discrete, *scan_limits)
        return alphas
    # Resampling n_total events and keeping the tail is the same as drawing the
    # tail's size from a binomial and its content from a multinomial.
    start = int(np.searchsorted(values_u, xmin_value))
    tail_values = values_u[start:]
    tail_counts = counts[start:]
    n_tail = int(tail_counts.sum())
    tail_sizes = generator.binomial(n_total, n_tail / n_total, size=bootstrap)
    probabilities = tail_counts / n_tail
    log_values = np.log(tail_values)
    mean_logs = np.empty(bootstrap)
    for b in range(bootstrap):
        resampled = generator.multinomial(max(tail_sizes[b], 1), probabilities)
        mean_logs[b] = resampled @ log_values / max(tail_sizes[b], 1)
    return _mle_alpha(mean_logs, xmin_value, upper, discrete)


def _block_starts(n: int, block: int, bootstrap: int, generator) -> np.ndarray:
    """Start events of the blocks of each resample: ``ceil(n / block)`` uniform draws each."""
    return generator.integers(0, n, size=(bootstrap, -(-n // block)))


def _block_bootstrap_alphas(data, upper, discrete, xmin_value, bootstrap, generator, rescan,
                            scan_limits, block) -> np.ndarray:
    """Circular block bootstrap: each resample is ``ceil(n / block)`` runs of ``block``
    consecutive events (wrapping at the end) from uniform starts, cut to ``n`` events."""
    n = len(data)
    starts = _block_starts(n, block, bootstrap, generator)
    if rescan:
        offsets = np.arange(block)
        alphas = np.empty(bootstrap)
        for b in range(bootstrap):
            index = ((starts[b][:, None] + offsets[None, :]) % n).ravel()[:n]
            values_u, counts = np.unique(data[index], return_counts=True)
            inside = values_u <= upper
            _, alphas[b], _ = _select_xmin(values_u[inside], counts[inside], upper, discrete,
                                           *scan_limits)
        return alphas
    # Sums over a block from prefix sums of the series extended by one block (circular).
    in_tail = (data >= xmin_value) & (data <= upper)
    extended = np.concatenate([np.arange(n), np.arange(block)]) % n
    prefix_log = np.concatenate([[0.0], np.cumsum(np.where(in_tail, np.log(data), 0.0)[extended])])
    prefix_count = np.concatenate([[0], np.cumsum(in_tail[extended])])
    last = n - (starts.shape[1] - 1) * block  # events taken from the last block
    lengths = np.full(starts.shape[1], block)
    lengths[-1] = last
    sum_log = np.empty(bootstrap)
    n_tail = np.empty(bootstrap)
    rows_per_chunk = max(1, _KS_CHUNK // starts.shape[1])
    for first in range(0, bootstrap, rows_per_chunk):
        chunk = starts[first : first + rows_per_chunk]
        sum_log[first : first + rows_per_chunk] = (prefix_log[chunk + lengths] - prefix_log[chunk]).sum(1)
        n_tail[first : first + rows_per_chunk] = (prefix_count[chunk + lengths]
                                                  - prefix_count[chunk]).sum(1)
    return _mle_alpha(sum_log / np.maximum(n_tail, 1.0), xmin_value, upper, discrete)


# --------------------------------------------------------------------------
# correlation between successive events
# --------------------------------------------------------------------------

#: Sokal's window constant: the sum of the autocorrelation function stops at
#: the first lag M with M >= SOKAL_WINDOW * tau_int(M) (A. D. Sokal, "Monte
#: Carlo methods in statistical mechanics", Cargese lectures 1996, sec. 3),
#: which for an exponential decay leaves out exp(-SOKAL_WINDOW / 2), under 5%.
SOKAL_WINDOW = 6.0

#: Block length of the bootstrap in units of tau_int: the circular block
#: bootstrap underestimates the variance by about ``sum_t t rho(t) / (block
#: tau_int)``, about 1/BLOCKS_PER_TAU (10%) for an exponential decay.
BLOCKS_PER_TAU = 10.0

#: Fewest blocks a resample should have, when the blocks stay at least twice
#: the correlation time long.
MIN_BOOTSTRAP_BLOCKS = 16


def integrated_autocorrelation_time(series: Any) -> float:
    """``tau_int = 1/2 + sum_{t=1}^{M} rho(t)`` of a series, in steps (Sokal's window).

    ``rho`` is the sample autocorrelation function (by FFT) and M the first
    lag with ``M >= SOKAL_WINDOW * tau_int(M)``.  The convention is that of
    :mod:`comparison.measure.plateau`: 0.5 for independent values, and the variance
    of a mean of n values is ``2 tau_int / n`` times the variance of one.
    When no window closes (the series is shorter than about ``6 tau_int``)
    the largest partial sum is returned, a lower estimate.
    """
    x = np.asarray(series, dtype=np.float64)
    n = x.size
    if n < 2:
        return 0.5
    x = x - x.mean()
    if not np.any(x):
        return 0.5
    spectrum = np.fft.rfft(x, 2 * n)
    autocovariance = np.fft.irfft(spectrum * np.conj(spectrum), 2 * n)[:n]
    rho = autocovariance / autocovariance[0]
    partial = 0.5 + np.cumsum(rho[1:])  # tau_int(M) for M = 1 .. n-1
    lags = np.arange(1, n)
    closed = np.flatnonzero(lags >= SOKAL_WINDOW * partial)
    if len(closed):
        return float(partial[closed[0]])
    return float(partial.max())


def estimator_correlation_time(values: Any, xmin: float, xmax: float = math.inf) -> float:
    """Correlation time (events) that matters for a power-law exponent fitted on ``[xmin, xmax]``.

    The exponent is a function of the mean of ``log x`` over the tail, so the
    series whose correlation sets its variance is each event's contribution
    ``1[xmin <= x <= xmax] (log x - mean log x over the tail)``.  Returned is
    the larger of its :func:`integrated_autocorrelation_time` and that of
    ``log x`` over all events (the size series itself; ``log`` because sizes
    with ``tau < 3`` have no finite variance).
    """
    data = np.asarray(values, dtype=np.float64)
    logs = np.log(data)
    in_tail = (data >= xmin) & (data <= xmax)
    contribution = np.zeros(data.shape)
    if np.any(in_tail):
        contribution[in_tail] = logs[in_tail] - logs[in_tail].mean()
    return max(integrated_autocorrelation_time(logs), integrated_autocorrelation_time(contribution))


def block_length_for(correlation_time: float, n: int) -> int:
    """Bootstrap block length for ``n`` events with the given ``tau_int``.

    ``ceil(BLOCKS_PER_TAU * tau_int)``, shortened to leave ``MIN_BOOTSTRAP_BLOCKS``
    blocks but never below ``2 tau_int`` (the events per independent sample);
    always between 1 and n.
    """
    tau = correlation_time if math.isfinite(correlation_time) else 0.5
    preferred = math.ceil(BLOCKS_PER_TAU * tau)
    floor = math.ceil(2.0 * tau)
    length = max(floor, min(preferred, n // MIN_BOOTSTRAP_BLOCKS))
    return int(min(max(length, 1), n))


@dataclass(frozen=True)
class LogBinned:
    """A distribution estimated on logarithmic bins.

    Attributes
    ----------
    centres : ndarray
        Geometric centre of each bin (for integers: of its first and last integer).
    density : ndarray
        ``D(x)``: fraction of events per unit of x (per integer for discrete
        data), so that ``sum D(x) dx = 1`` over all bins.
    error : ndarray
        Poisson error of ``density``: ``sqrt(count) / (n width)``.
    counts : ndarray of int64
        Events per bin.
    lower, upper : ndarray
        Bin edges (for integers: first and last integer in the bin).
    """

    centres: np.ndarray
    density: np.ndarray
    error: np.ndarray
    counts: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


def log_binned(values: Any, *, bins_per_decade: int = 10, discrete: bool = True) -> LogBinned:
    """``D(x)`` on logarithmic bins (for the paper's log-log plots, Fig. 2).

    Parameters
    ----------
    values : array_like, shape (n,)
        Positive observations (integers >= 1 when ``discrete``).
    bins_per_decade : int
        Bins per factor of ten.
    discrete : bool
        For integers each bin holds whole integers and its width is their
        number, so the density is the probability per integer value.

    Returns
    -------
    LogBinned
        Only non-empty bins.
    """
    data = _check_values(values, discrete)
    if bins_per_decade < 1:
        raise InputError(f"bins_per_decade must be at least 1, got {bins_per_decade}")
    lo, hi = float(data.min()), float(data.max())
    decades = max(math.log10(hi / lo), 1e-9)
    n_bins = max(1, math.ceil(decades * bins_per_decade))
    edges = lo * 10.0 ** (np.arange(n_bins + 1) / bins_per_decade)
    if discrete:
        # Integer k falls in the bin [ceil(e_i), ceil(e_{i+1}) - 1].
        first = np.unique(np.ceil(edges - 1e-9).astype(np.int64))
        if first[-1] <= hi:
            first = np.append(first, int(hi) + 1)
        lower = first[:-1].astype(np.float64)
        upper = (first[1:] - 1).astype(np.float64)
        width = upper - lower + 1.0
        index = np.searchsorted(first, data, side="right") - 1
        counts = np.bincount(index, minlength=len(lower)).astype(np.int64)
        centres = np.sqrt(lower * upper)
    else:
        edges[-1] = np.nextafter(hi, np.inf)
        lower, upper = edges[:-1], edges[1:]
        width = upper - lower
        counts = np.histogram(data, bins=edges)[0].astype(np.int64)
        centres = np.sqrt(lower * upper)
    n = len(data)
    keep = counts > 0
    density = counts / (n * width)
    error = np.sqrt(counts) / (n * width)
    return LogBinned(
        centres=centres[keep],
        density=density[keep],
        error=error[keep],
        counts=counts[keep],
        lower=lower[keep],
        upper=upper[keep],
    )


def _bump_walk(values: np.ndarray) -> tuple[LogBinned, int, int] | None:
    """Log bins of ``values`` and (trough bin, first rising bin) of the first bump, if any.

    Walk up from ``x = 10`` keeping the least non-zero density seen so far; the
    first bin whose density exceeds twice that running minimum by more than the
    Poisson errors of both (so that a noisy bin is not a bump) rises into a bump
    (as the disc engine's system-spanning avalanches make).
    """
    if values.size < 100:
        return None
    binned = log_binned(values)
    trough = None
    for index in np.flatnonzero((binned.centres >= 10) & (binned.density > 0)):
        if trough is None or binned.density[index] < binned.density[trough]:
            trough = index
        elif (binned.density[index] - binned.error[index]
              > 2.0 * (binned.density[trough] + binned.error[trough])):
            return binned, int(trough), int(index)
    return None


def bump_start(values: Any) -> float | None:
    """Lower edge of the first log bin that rises into a bump (see ``_bump_walk``), or None.

    The straight-part windows of :func:`straight_part` end below it.
    """
    values = np.asarray(values)
    found = _bump_walk(values[values > 0])
    if found is None:
        return None
    binned, _, rising = found
    return float(binned.lower[rising])


def straight_part_cutoff(values: Any) -> float | None:
    """The former straight-part rule: the lower edge of the lowest bin before the bump.

    Kept to show its bias: the trough is chosen because its density is low,
    so a fit ending there leans steep (see :func:`straight_part` for the rule
    in use).  None when no bin rises into a bump.
    """
    values = np.asarray(values)
    found = _bump_walk(values[values > 0])
    if found is None:
        return None
    binned, trough, _ = found
    return float(binned.lower[trough])


#: Significance of the goodness-of-fit test of a straight-part window: the
#: window is the largest one over which a power law is not rejected at this level.
STRAIGHT_PART_SIGNIFICANCE = 0.05

#: Fewest expected events per bin of the chi-square test (Cochran's rule).
_MIN_EXPECTED = 5.0


def _gof_sorted(sorted_data: np.ndarray, alpha: float, xmin: float, xmax: float,
                bins_per_decade: int) -> tuple[float, int]:
    """:func:`power_law_gof` on data sorted ascending (counts by binary search)."""
    decades = math.log10(max(xmax, xmin + 1.0) / xmin)
    edges = xmin * 10.0 ** (np.arange(math.ceil(decades * bins_per_decade) + 1) / bins_per_decade)
    first = np.unique(np.ceil(edges - 1e-9))
    first = first[first <= xmax]
    first = np.append(first, math.floor(xmax) + 1.0)
    positions = np.searchsorted(sorted_data, first - 0.5)  # integers: count of values < each edge
    observed = np.diff(positions).astype(np.float64)
    n = float(observed.sum())
    lower, upper = first[:-1], first[1:] - 1.0
    expected = n * power_sum(alpha, lower, upper) / power_sum(alpha, xmin, xmax)
    merged_observed, merged_expected = [], []
    o_sum = e_sum = 0.0
    for o, e in zip(observed, expected, strict=True):
        o_sum += o
        e_sum += e
        if e_sum >= _MIN_EXPECTED:
            merged_observed.append(o_sum)
            merged_expected.append(e_sum)
            o_sum = e_sum = 0.0
    if e_sum > 0 and merged_expected:  # the remainder joins the last full bin
        merged_observed[-1] += o_sum
        merged_expected[-1] += e_sum
    dof = len(merged_expected) - 2
    if dof < 1:
        return math.nan, 0
    o_arr, e_arr = np.asarray(merged_observed), np.asarray(merged_expected)
    statistic = float(np.sum((o_arr - e_arr) ** 2 / e_arr))
    return float(stats.chi2.sf(statistic, dof)), int(dof)


def power_law_gof(values: Any, alpha: float, xmin: float, xmax: float, *,
                  bins_per_decade: int = 10) -> tuple[float, int]:
    """Pearson chi-square test of a discrete power law on ``[xmin, xmax]``: (p-value, degrees of freedom).

    The events in the window are counted in logarithmic bins (``bins_per_decade``
    from ``xmin``), neighbours merged upwards until each expects at least
    ``_MIN_EXPECTED`` events under ``p(x) = x^-alpha / Z`` with the window's
    count; the statistic ``sum (O - E)^2 / E`` is referred to chi-square with
    ``bins - 2`` degrees of freedom (the count and alpha are fitted).
    Returns (nan, 0) when fewer than three bins remain.
    """
    data = np.sort(np.asarray(values, dtype=np.float64))
    return _gof_sorted(data, float(alpha), float(xmin), float(xmax), bins_per_decade)


@dataclass(frozen=True)
class WindowScan:
    """The windows ``[lower, upper]`` that :func:`straight_part` tested, one row each.

    Attributes
    ----------
    lower, upper : ndarray
        Window ends: a lower and an upper edge of the log bins (10 per
        decade), at least a decade apart, ``upper`` below the bump.
    alpha, alpha_error, n_tail : ndarray
        Maximum-likelihood exponent of the power law truncated to the
        window, its Fisher error, and the events in the window.
    p_value : ndarray
        Chi-square goodness of fit (:func:`power_law_gof`); nan when too
        few events for three bins.
    accepted : ndarray of bool
        p-value at least ``significance`` and alpha inside the search bounds.
    chosen : int or None
        Row of the straight part: the accepted window spanning the most
        decades (ties: more events); None if every window is rejected.
    bump_start : float or None
        Lower edge of the bump (:func:`bump_start`); None when there is none.
    significance : float
        Level of the test.
    """

    lower: np.ndarray
    upper: np.ndarray
    alpha: np.ndarray
    alpha_error: np.ndarray
    n_tail: np.ndarray
    p_value: np.ndarray
    accepted: np.ndarray
    chosen: int | None
    bump_start: float | None
    significance: float

    def by_upper(self) -> np.ndarray:
        """Rows with the chosen window's lower end, by increasing upper end: alpha against the upper cutoff."""
        if self.chosen is None:
            return np.zeros(0, dtype=np.int64)
        rows = np.flatnonzero(self.lower == self.lower[self.chosen])
        return rows[np.argsort(self.upper[rows])]

    def alpha_range(self) -> tuple[float, float] | None:
        """Least and largest alpha of the accepted windows with the chosen lower end (the figure's band)."""
        rows = self.by_upper()
        rows = rows[self.accepted[rows]]
        if len(rows) == 0:
            return None
        return float(self.alpha[rows].min()), float(self.alpha[rows].max())

    def to_dict(self) -> dict[str, Any]:
        """JSON-able: the rows with the chosen lower end (alpha against the upper cutoff) and the choice."""
        rows = [{"lower": float(self.lower[k]), "upper": float(self.upper[k]),
                 "alpha": json_ready(float(self.alpha[k])),
                 "alpha_error": json_ready(float(self.alpha_error[k])),
                 "n_tail": int(self.n_tail[k]), "p_value": json_ready(float(self.p_value[k])),
                 "accepted": bool(self.accepted[k])} for k in self.by_upper()]
        chosen = None
        if self.chosen is not None:
            chosen = {"lower": float(self.lower[self.chosen]),
                      "upper": float(self.upper[self.chosen])}
        return {"windows_tested": int(len(self.upper)),
                "windows_accepted": int(np.sum(self.accepted)),
                "chosen": chosen, "by_upper": rows, "bump_start": self.bump_start,
                "significance": self.significance, "alpha_range": json_ready(self.alpha_range())}


@dataclass(frozen=True)
class StraightPart:
    """Result of :func:`straight_part`: the fit on the chosen window (or None) and the scan."""

    fit: PowerLawFit | None
    scan: WindowScan


def straight_part(values: Any, *, significance: float = STRAIGHT_PART_SIGNIFICANCE,
                  bootstrap: int = 100, rng: Any = 0, block_length: int | None = None,
                  min_tail: int = 50) -> StraightPart:
    """The straight part of ``D(x)``, as the paper reads Fig. 2, by a rule that does not aim low.

    Rule: every window ``[lower, upper]`` whose ends are edges of the log bins
    (10 per decade), at least a decade wide (``upper >= 10 lower``), with
    ``upper`` below the start of the bump (:func:`bump_start`; up to the
    largest value when there is no bump, as for a plain cutoff) and at least
    ``min_tail`` events, gets the power law truncated to it fitted by maximum
    likelihood and tested by :func:`power_law_gof`.  The straight part is the
    accepted window (p >= ``significance``, default 0.05) spanning the most
    decades.  The rule looks at the test only, not at the level of the
    density, so a window does not end where the data happen to be low; how
    alpha moves with the upper end is in ``scan.by_upper()``.

    Parameters
    ----------
    values : array_like
        Events in the order they were made (positive integers; zeros dropped).
    significance : float
        Level of the goodness-of-fit test.
    bootstrap, rng, block_length
        Of the final fit (:func:`fit_power_law` with the window's ends; the
        block bootstrap by default).
    min_tail : int
        Fewest events in a window.
    """
    if not 0 < significance < 1:
        raise InputError(f"significance must lie in (0, 1), got {significance}")
    data = np.asarray(values)
    data = data[data > 0].astype(np.float64)
    bump = bump_start(data) if data.size else None
    no_windows = np.zeros(0)
    lowers, uppers = no_windows, no_windows
    if data.size >= min_tail:
        binned = log_binned(data)
        limit = bump - 1.0 if bump is not None else float(data.max())
        lower_edges = binned.lower
        upper_edges = binned.upper[binned.upper <= limit]
        pairs = [(lo, hi) for lo in lower_edges for hi in upper_edges if hi >= 10.0 * lo]
        if pairs:
            lowers, uppers = (np.array(v, dtype=np.float64) for v in zip(*pairs, strict=True))
    sorted_data = np.sort(data)
    prefix_log = np.concatenate([[0.0], np.cumsum(np.log(sorted_data))])
    first = np.searchsorted(sorted_data, lowers - 0.5)
    last = np.searchsorted(sorted_data, uppers + 0.5)
    n_tail = (last - first).astype(np.int64)
    enough = n_tail >= min_tail
    lowers, uppers, first, last, n_tail = (v[enough] for v in (lowers, uppers, first, last, n_tail))
    mean_log = (prefix_log[last] - prefix_log[first]) / np.maximum(n_tail, 1)
    alphas = _mle_alpha(mean_log, lowers, uppers, True) if len(lowers) else no_windows
    errors = np.array([_fisher_error(a, lo, hi, n, True)
                       for a, lo, hi, n in zip(alphas, lowers, uppers, n_tail, strict=True)])
    p_values = np.array([_gof_sorted(sorted_data, a, lo, hi, 10)[0]
                         for a, lo, hi in zip(alphas, lowers, uppers, strict=True)])
    bounds = ALPHA_BOUNDS_TRUNCATED
    inside_bounds = (alphas - bounds[0] >= _BOUND_MARGIN) & (bounds[1] - alphas >= _BOUND_MARGIN)
    accepted = (p_values >= significance) & inside_bounds  # nan p-values compare False
    chosen = None
    if np.any(accepted):
        candidates = np.flatnonzero(accepted)
        span = np.round(np.log10(uppers[candidates] / lowers[candidates]), 9)
        # Widest first, then the most events.
        order = np.lexsort((-n_tail[candidates], -span))
        chosen = int(candidates[order[0]])
    scan = WindowScan(lower=lowers, upper=uppers, alpha=alphas,
                      alpha_error=errors.reshape(len(lowers)), n_tail=n_tail,
                      p_value=p_values.reshape(len(lowers)), accepted=accepted, chosen=chosen,
                      bump_start=bump, significance=float(significance))
    if chosen is None:
        return StraightPart(None, scan)
    fit = fit_power_law(data, xmin=float(lowers[chosen]), xmax=float(uppers[chosen]),
                        bootstrap=bootstrap, rng=rng, block_length=block_length)
    return StraightPart(fit, scan)


def straight_part_fit(values: Any, *, bootstrap: int = 100, rng: Any = 0,
                      block_length: int | None = None,
                      significance: float = STRAIGHT_PART_SIGNIFICANCE) -> PowerLawFit | None:
    """The fit of :func:`straight_part` alone (None when every window is rejected)."""
    return straight_part(values, bootstrap=bootstrap, rng=rng, block_length=block_length,
                         significance=significance).fit
