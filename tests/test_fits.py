"""Power-law fits on synthetic samples of known exponent, and against the powerlaw package."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy import optimize, special

from comparison.measure.fits import (
    _cutoff_log_normaliser,
    block_length_for,
    bump_start,
    fit_power_law,
    hurwitz_zeta,
    integrated_autocorrelation_time,
    log_binned,
    power_law_gof,
    power_sum,
    straight_part,
    straight_part_cutoff,
    straight_part_fit,
)
from comparison.report.plots import plot_distribution


def discrete_power_law(alpha, n, rng, *, xmin=1, xmax=None, cutoff_lambda=0.0):
    """Exact samples of ``p(x) ~ x^-alpha exp(-lambda x)`` on ``xmin <= x (<= xmax)``.

    Without an upper cutoff: numpy's Zipf sampler (exact, xmin = 1) with
    rejection of ``x < xmin`` and, for an exponential cutoff, acceptance with
    probability ``exp(-lambda x)``.  With one: inversion of the exact CDF.
    """
    if xmax is not None:
        support = np.arange(xmin, xmax + 1)
        weights = support ** (-float(alpha)) * np.exp(-cutoff_lambda * support)
        cdf = np.cumsum(weights)
        cdf /= cdf[-1]
        return support[np.searchsorted(cdf, rng.random(n), side="right")]
    out = np.empty(0, dtype=np.int64)
    while len(out) < n:
        draw = rng.zipf(alpha, 2 * n)
        keep = draw >= xmin
        if cutoff_lambda:
            keep &= rng.random(len(draw)) < np.exp(-cutoff_lambda * draw)
        out = np.concatenate([out, draw[keep]])
    return out[:n]


# --------------------------------------------------------------- building blocks


def test_hurwitz_zeta_matches_scipy():
    s = np.linspace(1.01, 12.0, 60)[:, None]
    q = np.concatenate([np.arange(1.0, 40.0), np.geomspace(40.0, 1e8, 80)])[None, :]
    # Tolerance: the first omitted Euler-Maclaurin term is < 1.1e-11 relative at q = 32, s = 12.
    np.testing.assert_allclose(hurwitz_zeta(s, q), special.zeta(s, q), rtol=2e-11)


def test_cutoff_normaliser_against_exact_sums():
    x = np.arange(3, 400_001, dtype=np.float64)
    for alpha, lam in [(1.7, 1e-3), (2.2, 1e-4), (1.5, 0.3), (0.8, 0.01)]:
        exact = np.log(np.sum(x ** -alpha * np.exp(-lam * x)))
        # The exact sum stops at 4e5, where exp(-lam x) < 1e-17: negligible.
        assert _cutoff_log_normaliser(alpha, lam, 3.0, np.inf, True) == pytest.approx(exact, abs=1e-9)
    # lambda -> 0 is the power law: zeta normalisation (tail integral to infinity).
    assert _cutoff_log_normaliser(1.8, 1e-14, 3.0, np.inf, True) == pytest.approx(
        np.log(special.zeta(1.8, 3.0)), abs=1e-8
    )
    # Finite upper cutoff beyond the exact part.
    upper = np.arange(2, 5001, dtype=np.float64)
    exact = np.log(np.sum(upper**-1.6 * np.exp(-1e-3 * upper)))
    assert _cutoff_log_normaliser(1.6, 1e-3, 2.0, 5000.0, True) == pytest.approx(exact, abs=1e-9)


def test_fixed_xmin_mle_is_the_exact_maximum():
    rng = np.random.default_rng(11)
    data = discrete_power_law(1.9, 5000, rng)
    xmin = 4
    tail = data[data >= xmin]

    def negative_log_likelihood(alpha):
        return alpha * np.sum(np.log(tail)) + len(tail) * np.log(special.zeta(alpha, xmin))

    reference = optimize.minimize_scalar(negative_log_likelihood, bounds=(1.01, 5), method="bounded",
                                         options={"xatol": 1e-10}).x
    fit = fit_power_law(data, xmin=xmin, bootstrap=0)
    assert fit.alpha == pytest.approx(reference, abs=1e-7)
    assert fit.n_tail == len(tail)
    assert fit.xmin_fixed
    assert np.isnan(fit.ci_low)


def test_continuous_mle_has_the_closed_form():
    rng = np.random.default_rng(2)
    alpha = 2.5
    data = (1.0 - rng.random(20000)) ** (-1.0 / (alpha - 1.0))  # Pareto with xmin = 1
    fit = fit_power_law(data, discrete=False, xmin=1.0, bootstrap=0)
    closed_form = 1.0 + len(data) / np.sum(np.log(data))  # CSN eq. (3.1)
    # Tolerance: a golden-section search on function values cannot locate a
    # smooth maximum closer than ~sqrt(machine epsilon) ~ 1e-8 relative.
    assert fit.alpha == pytest.approx(closed_form, abs=1e-6)
    # CSN eq. (3.2): sigma = (alpha - 1) / sqrt(n) for the continuous law.
    assert fit.alpha_error == pytest.approx((closed_form - 1.0) / np.sqrt(len(data)), rel=1e-4)


def test_cross_check_against_powerlaw_package_on_fixed_xmin():
    powerlaw = pytest.importorskip("powerlaw")
    rng = np.random.default_rng(5)
    data = discrete_power_law(1.8, 4000, rng)
    for xmin, xmax in [(3, None), (2, 1500)]:
        with warnings.catch_warnings():
            # powerlaw warns when its own parameter search nears its bounds.
            warnings.simplefilter("ignore")
            reference = powerlaw.Fit(data, discrete=True, xmin=xmin, xmax=xmax,
                                     estimate_discrete=False, verbose=0).power_law
            reference_alpha = float(reference.alpha)
            reference_ks = float(reference.D)
        ours = fit_power_law(data, xmin=xmin, xmax=xmax, bootstrap=0)
        # Tolerance: powerlaw's numerical optimiser stops at ~1e-4 relative; both
        # maximise the same discrete zeta likelihood.
        assert ours.alpha == pytest.approx(reference_alpha, abs=2e-4)
        # powerlaw's KS distance is taken at the observed values only, ours at
        # every integer of the tail, so ours can only be larger, and by little.
        assert ours.ks_distance >= reference_ks - 1e-4
        assert ours.ks_distance == pytest.approx(reference_ks, abs=5e-3)


def test_xmin_scan_finds_the_start_of_the_power_law():
    # Below 10 the events are uniform; from 10 on, a power law of exponent 1.6.
    rng = np.random.default_rng(8)
    head = rng.integers(1, 10, 20000)
    tail = discrete_power_law(1.6, 20000, rng, xmin=10)
    data = np.concatenate([head, tail])
    fit = fit_power_law(data, bootstrap=100, rng=1)
    assert 10 <= fit.xmin <= 20
    assert fit.ci_low <= 1.6 <= fit.ci_high
    assert abs(fit.alpha - 1.6) < 3 * fit.alpha_error
    assert fit.n_total == len(data)


def test_coverage_of_the_confidence_interval():
    """Coverage on 6 x 16 fixed-seed samples of 10^4 events, xmin scanned.

    Exponents 1.3, 1.7, 2.2, with and without an upper cutoff at 1000.  The
    nominal coverage is 95%; choosing xmin from the same data and bootstrapping
    at that xmin (``bootstrap_xmin=False``) loses a little (93% measured on
    240 samples while writing this test), so the test asks for 85%, three
    binomial standard deviations below 93% for 96 trials.  The pulls
    ``(alpha_hat - alpha) / alpha_error`` must be standard normal: mean within
    0.35 (3.5 standard errors for 96 pulls) and spread within [0.75, 1.3].
    """
    inside, pulls = 0, []
    for xmax in (None, 1000):
        for alpha in (1.3, 1.7, 2.2):
            for replicate in range(16):
                rng = np.random.default_rng([int(alpha * 10), replicate, xmax or 0])
                data = discrete_power_law(alpha, 10_000, rng, xmax=xmax)
                fit = fit_power_law(data, xmax=xmax, bootstrap=100, rng=replicate)
                inside += fit.ci_low <= alpha <= fit.ci_high
                pulls.append((fit.alpha - alpha) / fit.alpha_error)
    assert inside >= 0.85 * 96
    assert abs(np.mean(pulls)) < 0.35
    assert 0.75 < np.std(pulls) < 1.3


def test_coverage_at_the_true_xmin():
    # With xmin given, the bootstrap interval is the textbook one: 95% nominal;
    # 40 trials, asked for at least 34 (2.9 binomial standard deviations below 38).
    inside = 0
    for alpha in (1.5, 2.0):
        for replicate in range(20):
            rng = np.random.default_rng([7, int(alpha * 10), replicate])
            data = discrete_power_law(alpha, 10_000, rng, xmin=2)
            fit = fit_power_law(data, xmin=2, bootstrap=100, rng=replicate)
            inside += fit.ci_low <= alpha <= fit.ci_high
    assert inside >= 34


@pytest.mark.slow
@pytest.mark.parametrize("n", [100_000, 1_000_000])
@pytest.mark.parametrize("xmax", [None, 5000])
def test_large_samples_recover_the_exponent(n, xmax):
    # Large samples: each of the 4 exponents must lie within 3.5 standard
    # errors (a 1-in-2000 miss per fit for a normal pull), and the interval's
    # width must scale like 1/sqrt(n).
    for alpha in (1.3, 1.5, 1.9, 2.2):
        rng = np.random.default_rng([n, int(alpha * 10), xmax or 0])
        data = discrete_power_law(alpha, n, rng, xmax=xmax)
        fit = fit_power_law(data, xmax=xmax, bootstrap=50, rng=1)
        assert abs(fit.alpha - alpha) < 3.5 * fit.alpha_error
        assert fit.ci_high - fit.ci_low < 10 * fit.alpha_error


def test_upper_cutoff_is_needed_for_a_truncated_law():
    rng = np.random.default_rng(4)
    data = discrete_power_law(1.4, 50_000, rng, xmax=300)
    truncated = fit_power_law(data, xmin=1, xmax=300, bootstrap=0)
    assert abs(truncated.alpha - 1.4) < 3 * truncated.alpha_error
    assert truncated.xmax == 300
    # Ignoring the cutoff biases the exponent upward, far beyond its error.
    untruncated = fit_power_law(data, xmin=1, bootstrap=0)
    assert untruncated.alpha - 1.4 > 10 * untruncated.alpha_error


def test_likelihood_ratio_detects_an_exponential_cutoff():
    rng = np.random.default_rng(6)
    with_cutoff = discrete_power_law(1.5, 20_000, rng, cutoff_lambda=1.0 / 200.0)
    fit = fit_power_law(with_cutoff, xmin=1, bootstrap=0)
    assert fit.lr_R < 0
    assert fit.lr_p < 1e-6
    assert fit.cutoff_lambda == pytest.approx(1.0 / 200.0, rel=0.25)
    assert fit.cutoff_alpha == pytest.approx(1.5, abs=0.05)
    pure = discrete_power_law(1.5, 20_000, rng)
    pure_fit = fit_power_law(pure, xmin=1, bootstrap=0)
    # A pure power law is not rejected (fixed seed; p is uniform-ish under the null).
    assert pure_fit.lr_p > 0.01
    assert pure_fit.lr_R <= 0


def test_same_seed_same_fit_and_different_seed_different_interval():
    data = discrete_power_law(1.7, 5000, np.random.default_rng(1))
    first = fit_power_law(data, bootstrap=50, rng=9).to_dict()
    second = fit_power_law(data, bootstrap=50, rng=9).to_dict()
    other = fit_power_law(data, bootstrap=50, rng=10).to_dict()
    assert first == second
    assert first["ci_low"] != other["ci_low"]
    assert first["alpha"] == other["alpha"]


def test_bootstrap_with_xmin_rescan_matches_the_spread_of_the_whole_procedure():
    # The rescan bootstrap claims to carry the uncertainty of the xmin choice,
    # so its spread must match that of the whole CSN procedure over independent
    # samples of the same law (40 of them: the reference spread has a relative
    # error of 1/sqrt(80) ~ 11%, the bootstrap's ~7% at 100 resamples; the
    # factor 1.4 either way is about three of those combined).
    alphas = [fit_power_law(discrete_power_law(1.8, 5000, np.random.default_rng([replicate, 31])),
                            bootstrap=0).alpha for replicate in range(40)]
    reference_spread = np.std(alphas, ddof=1)
    data = discrete_power_law(1.8, 5000, np.random.default_rng(3))
    fit = fit_power_law(data, bootstrap=100, rng=2, bootstrap_xmin=True)
    assert reference_spread / 1.4 < fit.bootstrap_error < 1.4 * reference_spread
    assert fit.ci_low < fit.alpha < fit.ci_high


@pytest.mark.parametrize(
    ("values", "kwargs", "message"),
    [
        ([], {}, "empty"),
        ([1, 2, 0, 5], {}, "integers >= 1"),
        ([1.5, 2, 3], {}, "integer values"),
        ([1, 2, np.nan], {}, "finite"),
        ([[1, 2], [3, 4]], {}, "one-dimensional"),
        ([1, 2, 3], {"bootstrap": -1}, "bootstrap"),
        ([1, 2, 3], {"xmin": 0}, "xmin must be positive"),
        ([1, 2, 3], {"xmin": 3, "xmax": 2}, "must exceed xmin"),
        ([1, 2, 3, 4], {"min_tail": 100}, "no candidate xmin"),
        ([-1.0, 2.0], {"discrete": False}, "positive"),
    ],
)
def test_bad_input_is_a_value_error(values, kwargs, message):
    with pytest.raises(ValueError, match=message):
        fit_power_law(values, **kwargs)


def test_log_binned_density_is_normalised_and_has_the_slope():
    rng = np.random.default_rng(12)
    data = discrete_power_law(2.0, 200_000, rng)
    binned = log_binned(data, bins_per_decade=5)
    width = binned.upper - binned.lower + 1
    assert np.sum(binned.density * width) == pytest.approx(1.0)
    assert binned.counts.sum() == len(data)
    # Bins hold whole integers without overlap.
    assert np.all(binned.lower[1:] > binned.upper[:-1])
    # Slope over the well-populated bins (>= 100 events): the exponent within 0.05
    # (the bin-centre convention biases a log-log slope by a few hundredths).
    good = binned.counts >= 100
    slope = np.polyfit(np.log(binned.centres[good]), np.log(binned.density[good]), 1)[0]
    assert slope == pytest.approx(-2.0, abs=0.05)
    # The first bins are single integers: exact frequencies.
    assert binned.density[0] == pytest.approx(np.mean(data == 1))


def test_plot_distribution_has_log_axes_points_and_the_fitted_line():
    data = discrete_power_law(1.7, 20_000, np.random.default_rng(13))
    fit = fit_power_law(data, bootstrap=0)
    ax = plot_distribution(data, fit, variable="s")
    assert ax.get_xscale() == "log"
    assert ax.get_yscale() == "log"
    assert ax.get_xlabel() == "$s$"
    assert ax.get_ylabel() == "$D(s)$"
    (line,) = [ln for ln in ax.get_lines() if ln.get_linestyle() == "-"]
    x, y = line.get_data()
    # The line is the fitted pmf scaled by the tail fraction: at xmin it equals
    # (n_tail / n) xmin^-alpha / zeta(alpha, xmin).
    expected = fit.n_tail / fit.n_total * fit.xmin ** -fit.alpha / special.zeta(fit.alpha, fit.xmin)
    assert y[0] == pytest.approx(expected)
    assert x[0] == fit.xmin


def test_a_rising_distribution_is_flagged_at_the_bound():
    # On [1, 20] a rising histogram has its likelihood maximum below alpha = 1.
    rng = np.random.default_rng(14)
    data = rng.integers(1, 21, 5000)
    data = np.maximum(data, rng.integers(1, 21, 5000))  # P(x) grows with x
    fit = fit_power_law(data, xmin=1, xmax=20, bootstrap=0)
    assert fit.at_bound
    proper = fit_power_law(discrete_power_law(1.8, 5000, rng), xmin=1, bootstrap=0)
    assert not proper.at_bound


def test_scan_does_not_drift_to_a_tail_of_a_few_values():
    # A truncated range [1, 30] of a law that is not a power law near 30: without
    # a floor on distinct values the scan would pick xmin = 29 (two values, KS ~ 0).
    rng = np.random.default_rng(15)
    data = np.minimum(rng.geometric(0.08, 50_000), 10_000)
    fit = fit_power_law(data, xmax=30, bootstrap=0)
    assert fit.xmin <= 30 - 9
    # Without the floor (two distinct values allowed) the scan does drift there.
    drifting = fit_power_law(data, xmax=30, bootstrap=0, min_distinct=2)
    assert drifting.xmin >= 28
    with pytest.raises(ValueError, match="min_distinct"):
        fit_power_law(data, min_distinct=1)


# --------------------------------------------- exponents at and below 1 (finite xmax)


def test_power_sum_matches_direct_sums_for_every_exponent():
    import math

    worst = 0.0
    for s in (1e-6, 0.3, 0.8, 1.0 - 1e-9, 1.0, 1.0 + 1e-9, 1.5, 2.5, 7.0, 12.0):
        for a in (1, 2, 5, 31, 32, 33, 100, 1000):
            for b in (a, a + 1, 31, 32, 40, 500, 12_345, 200_000):
                if b < a:
                    continue
                exact = math.fsum((np.arange(a, b + 1, dtype=np.float64) ** -s).tolist())
                worst = max(worst, abs(float(power_sum(s, a, b)) / exact - 1.0))
    # Tolerance: the Euler-Maclaurin remainder is below 1.1e-11 relative (as for hurwitz_zeta).
    assert worst < 2e-11
    # Without an upper end it is the Hurwitz zeta function.
    np.testing.assert_allclose(power_sum(np.array([1.1, 1.7, 3.0]), 4, np.inf),
                               special.zeta(np.array([1.1, 1.7, 3.0]), 4), rtol=2e-11)


def _direct_sum_grid_maximum(tail, xmin, xmax, grid):
    """Argmax over ``grid`` of the discrete log-likelihood with the normaliser summed term by term."""
    support = np.arange(xmin, xmax + 1, dtype=np.float64)
    log_z = np.log(np.exp(-grid[:, None] * np.log(support)[None, :]).sum(axis=1))
    log_likelihood = -grid * np.log(tail).sum() - tail.size * log_z
    return grid[np.argmax(log_likelihood)]


@pytest.mark.parametrize("alpha", [0.8, 1.0])
def test_truncated_law_with_exponent_at_or_below_one_is_recovered(alpha):
    rng = np.random.default_rng([int(alpha * 10), 41])
    xmax = 1000
    data = discrete_power_law(alpha, 20_000, rng, xmax=xmax)  # inverse CDF, seeded
    fixed = fit_power_law(data, xmin=1, xmax=xmax, bootstrap=200, rng=1)
    # 3.5 standard errors: a 1-in-2000 miss for a normal pull.
    assert abs(fixed.alpha - alpha) < 3.5 * fixed.alpha_error
    assert fixed.ci_low < alpha < fixed.ci_high
    assert not fixed.at_bound
    # The maximum is that of the likelihood with the normaliser summed directly
    # (grid step 1e-4: the two agree to within one step).
    grid = np.arange(0.5, 1.5, 1e-4)
    assert fixed.alpha == pytest.approx(_direct_sum_grid_maximum(data, 1, xmax, grid), abs=1.5e-4)
    scanned = fit_power_law(data, xmax=xmax, bootstrap=0)
    tail = data[data >= scanned.xmin]
    assert scanned.alpha == pytest.approx(
        _direct_sum_grid_maximum(tail, int(scanned.xmin), xmax, grid), abs=1.5e-4)
    assert abs(scanned.alpha - alpha) < 3.5 * scanned.alpha_error


def test_continuous_truncated_law_below_one():
    rng = np.random.default_rng(43)
    alpha, xmin, xmax = 0.8, 1.0, 500.0
    u = rng.random(20_000)  # inverse CDF of x^-0.8 on [1, 500]
    data = (xmin ** (1 - alpha) + u * (xmax ** (1 - alpha) - xmin ** (1 - alpha))) ** (1 / (1 - alpha))
    fit = fit_power_law(data, discrete=False, xmin=xmin, xmax=xmax, bootstrap=0)
    grid = np.arange(0.5, 1.2, 1e-4) + 5e-5  # avoid alpha = 1 exactly in the closed form
    log_z = np.log((xmax ** (1 - grid) - xmin ** (1 - grid)) / (1 - grid))
    brute = grid[np.argmax(-grid * np.log(data).sum() - data.size * log_z)]
    assert fit.alpha == pytest.approx(brute, abs=1.5e-4)
    assert abs(fit.alpha - alpha) < 3.5 * fit.alpha_error


# ------------------------------------------------ correlated events: block bootstrap


def ar1_power_law(alpha, n, phi, rng, xmax=10_000):
    """A discrete power law on [1, xmax] whose successive draws are correlated.

    Gaussian copula: an AR(1) series ``z_t = phi z_(t-1) + sqrt(1 - phi^2) e_t``
    (stationary, unit variance) is mapped through the normal CDF and the
    law's inverse CDF, so each draw has exactly the power-law marginal.
    """
    from scipy import signal

    noise = rng.standard_normal(n) * np.sqrt(1.0 - phi**2)
    noise[0] = rng.standard_normal()
    z = signal.lfilter([1.0], [1.0, -phi], noise)
    uniform = special.ndtr(z)
    support = np.arange(1, xmax + 1)
    cdf = np.cumsum(support ** -float(alpha))
    cdf /= cdf[-1]
    return support[np.minimum(np.searchsorted(cdf, uniform, side="right"), xmax - 1)]


def _lag_sum_correlation_time(series, lags):
    """``1/2 + sum_{t=1}^{lags} rho(t)`` by direct products (reference for the FFT estimator)."""
    y = np.asarray(series, dtype=np.float64)
    y = y - y.mean()
    norm = np.dot(y, y)
    return 0.5 + sum(np.dot(y[:-t], y[t:]) / norm for t in range(1, lags + 1))


def test_integrated_autocorrelation_time_of_known_series():
    rng = np.random.default_rng(44)
    phi = 0.8
    from scipy import signal

    z = signal.lfilter([1.0], [1.0, -phi], rng.standard_normal(200_000))
    # AR(1): rho(t) = phi^t, tau_int = 1/2 + phi / (1 - phi) = 4.5.  Statistical
    # error ~ tau sqrt(2 (2M + 1) / n) ~ 2.5% for the window M ~ 27; 10% allowed.
    assert integrated_autocorrelation_time(z) == pytest.approx(4.5, rel=0.1)
    # Independent values: 0.5 (error ~ 0.5 sqrt(2 * 7 / 10^5) ~ 0.006).
    assert integrated_autocorrelation_time(rng.standard_normal(100_000)) == pytest.approx(0.5, abs=0.03)


def test_block_bootstrap_widens_the_error_by_the_correlation():
    alpha, phi, xmax = 1.7, 0.9, 10_000
    # The correlation time of log x (what the exponent averages), from one long
    # series by direct lag sums (phi^300 ~ 1e-14: nothing left beyond).
    long = ar1_power_law(alpha, 1_000_000, phi, np.random.default_rng(45), xmax)
    tau_true = _lag_sum_correlation_time(np.log(long), 300)
    data = ar1_power_law(alpha, 20_000, phi, np.random.default_rng(46), xmax)
    iid = fit_power_law(data, xmin=1, xmax=xmax, bootstrap=400, rng=1, block_length=1)
    blocks = fit_power_law(data, xmin=1, xmax=xmax, bootstrap=400, rng=1)
    assert blocks.correlation_time == pytest.approx(tau_true, rel=0.25)
    assert blocks.block_length >= 2 * blocks.correlation_time
    assert blocks.block_length == block_length_for(blocks.correlation_time, data.size)
    # The variance of a mean of correlated events is 2 tau_int times the iid
    # one, so the error grows by sqrt(2 tau_int) (~4 here).  Tolerance 25%:
    # the block estimate from 20000 / ~85 blocks has a relative error ~10%.
    expected = np.sqrt(2.0 * tau_true)
    assert blocks.bootstrap_error / iid.bootstrap_error == pytest.approx(expected, rel=0.25)
    width_ratio = (blocks.ci_high - blocks.ci_low) / (iid.ci_high - iid.ci_low)
    assert width_ratio == pytest.approx(expected, rel=0.25)
    assert blocks.correlated_error == blocks.bootstrap_error
    # Without resamples the Fisher error is inflated by the same factor instead.
    no_resamples = fit_power_law(data, xmin=1, xmax=xmax, bootstrap=0)
    assert no_resamples.correlated_error == pytest.approx(
        no_resamples.alpha_error * np.sqrt(2.0 * no_resamples.correlation_time))


def test_block_bootstrap_agrees_with_the_iid_one_on_independent_events():
    data = ar1_power_law(1.7, 20_000, 0.0, np.random.default_rng(47))
    iid = fit_power_law(data, xmin=1, xmax=10_000, bootstrap=400, rng=1, block_length=1)
    blocks = fit_power_law(data, xmin=1, xmax=10_000, bootstrap=400, rng=1)
    assert blocks.correlation_time == pytest.approx(0.5, abs=0.05)
    assert blocks.block_length >= 2 * blocks.correlation_time
    # Within 15%: each spread from 400 resamples has a relative error ~3.5%.
    assert blocks.bootstrap_error / iid.bootstrap_error == pytest.approx(1.0, rel=0.15)


def test_block_bootstrap_is_reproducible_and_checks_its_length():
    data = ar1_power_law(1.7, 5000, 0.5, np.random.default_rng(48))
    first = fit_power_law(data, bootstrap=50, rng=9).to_dict()
    assert first == fit_power_law(data, bootstrap=50, rng=9).to_dict()
    assert first["block_length"] > 1
    with pytest.raises(ValueError, match="block_length"):
        fit_power_law(data, block_length=0)
    with pytest.raises(ValueError, match="block_length"):
        fit_power_law(data, block_length=len(data) + 1)


# ------------------------------------------------------------ the straight part


def _power_law_and_bump(rng):
    power = discrete_power_law(1.8, 20_000, rng, xmax=100_000)
    power = power[power < 300]
    bump = rng.integers(3_000, 6_000, 6_000)
    data = np.concatenate([power, bump])
    return data[rng.permutation(data.size)]


def _cutoff_law_and_bump(rng):
    law = discrete_power_law(1.5, 30_000, rng, xmax=100_000, cutoff_lambda=1.0 / 300.0)
    bump = np.round(rng.normal(5_000, 800, 3_000)).astype(np.int64)
    data = np.concatenate([law, bump])
    return data[rng.permutation(data.size)]


def test_straight_part_of_a_power_law_below_a_bump():
    data = _power_law_and_bump(np.random.default_rng(50))
    part = straight_part(data, bootstrap=100, rng=1)
    fit, scan = part.fit, part.scan
    # The bump (uniform from 3000) starts within one log bin (a factor 10^0.1) of 3000.
    assert scan.bump_start is not None and 3_000 / 1.26 <= scan.bump_start <= 3_000 * 1.26
    assert fit.xmax < scan.bump_start
    assert fit.xmax >= 10 * fit.xmin
    assert abs(fit.alpha - 1.8) < 3.5 * fit.correlated_error
    # The chosen window passes the test; the table by upper end holds it.
    assert scan.accepted[scan.chosen]
    assert scan.chosen in scan.by_upper()
    assert np.all(np.diff(scan.upper[scan.by_upper()]) > 0)
    # Every window reaching the empty stretch above 300 is rejected (with 18000
    # events the truncated law expects hundreds there).
    reaching = (scan.upper >= 1_000) & (scan.lower == 1)
    assert np.any(reaching) and not np.any(scan.accepted[reaching])
    low, high = scan.alpha_range()
    assert low <= fit.alpha <= high


def test_straight_part_of_a_plain_exponential_cutoff_without_a_bump():
    rng = np.random.default_rng(51)
    data = discrete_power_law(1.5, 30_000, rng, xmax=100_000, cutoff_lambda=1.0 / 300.0)
    assert bump_start(data) is None
    assert straight_part_cutoff(data) is None  # the former rule had nothing to say
    fit = straight_part_fit(data, bootstrap=0)
    assert fit is not None and fit.xmax >= 10 * fit.xmin
    # On a curved law the local slope at x is alpha + x / 300; a window's
    # exponent lies between the planted alpha (less its error) and the local
    # slope at the window's upper end.
    assert 1.5 - 3.5 * fit.alpha_error < fit.alpha < 1.5 + fit.xmax / 300.0


def test_straight_part_leans_less_steep_than_the_lowest_bin_rule():
    # A power law with an exponential cutoff and a bump beyond it (the shape of
    # the disc engine's D(s)): the former rule ends at the trough before the
    # bump, deep in the cutoff, and leans steep.  Measured when writing this
    # test on these 10 seeds: mean bias +0.088 (former) and +0.025 (this rule).
    old_bias, new_bias = [], []
    for seed in range(10):
        data = _cutoff_law_and_bump(np.random.default_rng([seed, 7]))
        cutoff = straight_part_cutoff(data)
        old_bias.append(fit_power_law(data, xmax=cutoff, bootstrap=0).alpha - 1.5)
        new_bias.append(straight_part_fit(data, bootstrap=0).alpha - 1.5)
    assert np.mean(old_bias) > 0.06
    assert np.mean(new_bias) < np.mean(old_bias) / 2


def test_straight_part_with_too_few_events_or_all_windows_rejected():
    few = straight_part(np.arange(1, 30), bootstrap=0)
    assert few.fit is None and len(few.scan.upper) == 0
    # A geometric law is no power law over any decade with this many events.
    geometric = np.random.default_rng(52).geometric(0.05, 50_000)
    part = straight_part(geometric, bootstrap=0)
    assert part.fit is None and part.scan.chosen is None
    assert len(part.scan.upper) > 0 and not np.any(part.scan.accepted)
    with pytest.raises(ValueError, match="significance"):
        straight_part(geometric, significance=1.5)


def test_power_law_gof_is_uniform_under_the_null_and_rejects_a_cutoff():
    # Under the true law (alpha known) p is uniform: 100 samples, the fraction
    # below 0.05 is 0.05 +- 0.022; at most 0.12 allowed (3 sigma).
    rng = np.random.default_rng(53)
    p_values = [power_law_gof(discrete_power_law(1.7, 3000, rng, xmax=2000), 1.7, 1, 2000)[0]
                for _ in range(100)]
    assert np.mean(np.array(p_values) < 0.05) <= 0.12
    # A cutoff at 100 bends the law by a factor e^-10 at 1000: far below 5% with 10^4 events.
    curved = discrete_power_law(1.7, 10_000, rng, xmax=2000, cutoff_lambda=1.0 / 100.0)
    fit = fit_power_law(curved, xmin=1, xmax=2000, bootstrap=0)
    assert power_law_gof(curved, fit.alpha, 1, 2000)[0] < 1e-3
