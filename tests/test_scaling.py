"""Finite-size scaling on synthetic avalanches with known tau and D."""

from __future__ import annotations

import numpy as np
import pytest

from comparison.measure.scaling import collapse, moment_analysis
from comparison.report.plots import plot_collapse


def truncated_power_law(tau, cutoff, n, rng):
    """Continuous power law ``s^-tau`` on ``[1, cutoff]`` by inversion: D(s, L) = s^-tau G(s / L^D)
    with G a step at 1."""
    u = rng.random(n)
    a = 1.0 - tau
    return (1.0 + u * (cutoff**a - 1.0)) ** (1.0 / a)


def synthetic(tau, D, widths, n, seed):
    rng = np.random.default_rng(seed)
    return [truncated_power_law(tau, float(w) ** D, n, rng) for w in widths]


def test_moment_analysis_recovers_tau_and_D():
    tau, cutoff_exponent = 1.5, 1.8
    widths = [16, 32, 64, 128]
    samples = synthetic(tau, cutoff_exponent, widths, 50_000, seed=1)
    result = moment_analysis(widths, samples, bootstrap=40, rng=2)
    # sigma(q) = D (q + 1 - tau) exactly for a sharp cutoff, up to corrections
    # ~ cutoff^-(q + 1 - tau) from the lower end (< 1% at L = 16, q = 1.5),
    # and statistical errors of a few 0.01 on high moments: tolerance 0.06 and
    # 4 bootstrap errors.
    assert abs(result.D - cutoff_exponent) < 0.06
    assert result.tau == pytest.approx(tau, abs=0.06)
    assert abs(result.D - cutoff_exponent) < 4 * result.D_error + 0.02
    assert result.D_error > 0
    assert result.tau_error > 0
    assert result.sizes.tolist() == [16, 32, 64, 128]
    np.testing.assert_allclose(result.sigma[result.q >= 1.5][:3],
                               cutoff_exponent * (result.q[result.q >= 1.5][:3] + 1 - tau), atol=0.12)


def test_moment_analysis_is_reproducible_and_sorts_sizes():
    samples = synthetic(1.3, 1.2, [10, 20, 40], 5000, seed=3)
    forward = moment_analysis([10, 20, 40], samples, bootstrap=10, rng=4)
    backward = moment_analysis([40, 20, 10], samples[::-1], bootstrap=10, rng=4)
    assert forward.D == backward.D
    assert forward.tau == backward.tau
    assert forward.D_error == backward.D_error


def test_collapse_with_the_right_exponents_falls_on_one_curve():
    tau, D = 1.5, 1.8
    widths = [16, 32, 64]
    samples = synthetic(tau, D, widths, 200_000, seed=5)
    curves = collapse(widths, samples, tau=tau, D=D, discrete=False, bins_per_decade=5)
    assert [c.size for c in curves] == [16.0, 32.0, 64.0]
    # With G a step, D(s, L) s^tau = (tau - 1) / (1 - L^{D (1 - tau)}): flat in s and
    # the same for every L up to the L-dependent normalisation (< 7% apart here);
    # the wrong tau leaves a slope.
    for curve in curves:
        middle = (curve.x > 2e-3) & (curve.x < 0.5)
        assert np.ptp(np.log(curve.y[middle])) < 0.15
    wrong = collapse(widths, samples, tau=1.2, D=D, discrete=False, bins_per_decade=5)
    middle = (wrong[0].x > 2e-3) & (wrong[0].x < 0.5)
    assert np.ptp(np.log(wrong[0].y[middle])) > 0.5


@pytest.mark.parametrize(
    ("sizes", "samples", "message"),
    [
        ([10], [np.ones(5)], "two system sizes"),
        ([10, 10], [np.ones(5), np.ones(5)], "distinct"),
        ([10, 20], [np.ones(5)], "same length"),
        ([10, 20], [np.ones(5), np.zeros(5)], "positive"),
    ],
)
def test_bad_input_is_a_value_error(sizes, samples, message):
    with pytest.raises(ValueError, match=message):
        moment_analysis(sizes, samples)


def test_plot_collapse_draws_one_curve_per_size():
    widths = [16, 32]
    samples = synthetic(1.5, 1.8, widths, 5000, seed=7)
    curves = collapse(widths, samples, tau=1.5, D=1.8, discrete=False)
    ax = plot_collapse(curves, tau=1.5, D=1.8)
    assert ax.get_xscale() == "log"
    assert ax.get_yscale() == "log"
    assert "1.800" in ax.get_xlabel()
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["L = 16", "L = 32"]
