"""Power-law fits on synthetic samples of known exponent, and against the powerlaw package."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy import optimize, special

from comparison.measure.fits import (
    _cutoff_log_normaliser,
    fit_power_law,
    hurwitz_zeta,
    log_binned,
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


def test_bootstrap_with_xmin_rescan_is_wider_or_equal_in_spirit():
    data = discrete_power_law(1.8, 5000, np.random.default_rng(3))
    fit = fit_power_law(data, bootstrap=30, rng=2, bootstrap_xmin=True)
    assert fit.ci_low < fit.alpha < fit.ci_high
    assert np.isfinite(fit.bootstrap_error)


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
    assert len(np.unique(data[(data >= fit.xmin) & (data <= 30)])) >= 10
    with pytest.raises(ValueError, match="min_distinct"):
        fit_power_law(data, min_distinct=1)
