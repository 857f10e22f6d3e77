"""Plateau detection and correlated errors on synthetic series with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from comparison.measure.plateau import block_standard_errors, mser_truncation, steady_state
from comparison.report.plots import plot_packing_series

#: Plateau start of the exponential relaxation (measured range 1955-2450, see the test).
START_WINDOW = (1750, 2750)
#: Largest deviation of a block error from the naive one, in its own standard deviations.
WHITE_NOISE_DEVIATIONS = 4.5
#: Latest plateau start accepted for white noise (99th percentile of 200 seeds: 45).
FLAT_START_LIMIT = 60


def ar1(n, phi, sigma, rng):
    """AR(1) noise x_t = phi x_{t-1} + e_t, stationary start; Var(mean) known exactly."""
    noise = rng.normal(0.0, sigma, n)
    out = np.empty(n)
    out[0] = noise[0] / np.sqrt(1 - phi**2)
    for t in range(1, n):
        out[t] = phi * out[t - 1] + noise[t]
    return out


def test_step_transient_is_cut_where_the_plateau_starts():
    # 300 events at 0.82, then 3000 at 0.75 with small white noise: the plateau starts at 300.
    rng = np.random.default_rng(1)
    series = np.concatenate([np.full(300, 0.82), np.full(3000, 0.75)]) + rng.normal(0, 1e-3, 3300)
    state = steady_state(series, grains=100)
    assert state.start_event == 300
    assert state.avalanches_per_grain == pytest.approx(3.0)
    assert state.mean == pytest.approx(0.75, abs=1e-4)
    assert state.initial == pytest.approx(series[0])
    assert state.reached
    assert state.n_plateau == 3000


def test_exponential_relaxation_reaches_the_plateau_after_the_decay():
    rng = np.random.default_rng(2)
    t = np.arange(20000)
    series = 0.748 + 0.074 * np.exp(-t / 500.0) + rng.normal(0, 2e-3, len(t))
    state = steady_state(series, grains=1000, initial=0.822)
    # The bias 0.074 exp(-t/500) falls below the noise of the mean after about four
    # decay times.  Over seeds 0-199 of this series MSER-5 starts the plateau at
    # 1955 to 2450 events: the window below is that range with 200 to 300 events
    # (half a decay time) to spare.  A start counted in batches instead of events
    # (about 430) or one at the search bound (10000) falls outside.
    assert START_WINDOW[0] <= state.start_event <= START_WINDOW[1]
    assert state.initial == 0.822
    # Over the same seeds (mean - 0.748) / error lies in -0.83 .. 2.58 (the remaining
    # bias is about one error): three errors hold it; no absolute slack.
    assert abs(state.mean - 0.748) < 3 * state.error


def test_drifting_series_is_flagged_as_not_reached():
    series = np.linspace(0.8, 0.7, 1000)
    state = steady_state(series, grains=10)
    assert not state.reached


def test_block_error_matches_the_exact_error_of_correlated_noise():
    # AR(1) with phi = 0.9: Var(mean) -> sigma^2 / (1 - phi)^2 / n; the block
    # estimate must find it (within 20%: the largest-block estimate has ~16+ blocks,
    # so its own relative error is ~ 1/sqrt(2 * 16) = 18% at worst; in the
    # middle lengths it is much better) and the naive error must be ~4.4x too small.
    rng = np.random.default_rng(3)
    n, phi, sigma = 2**16, 0.9, 1.0
    series = 0.75 + 1e-3 * ar1(n, phi, sigma, rng)
    state = steady_state(series, grains=1000)
    exact = 1e-3 * sigma / (1 - phi) / np.sqrt(n - state.start_event)
    assert state.error == pytest.approx(exact, rel=0.2)
    assert state.error / state.naive_error == pytest.approx(np.sqrt((1 + phi) / (1 - phi)), rel=0.2)
    # Integrated autocorrelation time (1 + phi) / (2 (1 - phi)) = 9.5 events.
    assert state.correlation_time == pytest.approx(9.5, rel=0.4)


def test_white_noise_has_block_errors_equal_to_the_naive_one():
    rng = np.random.default_rng(4)
    data = rng.normal(size=4096)
    lengths, errors = block_standard_errors(data)
    assert lengths.tolist() == [1, 2, 4, 8, 16, 32, 64, 128, 256]
    naive = data.std(ddof=1) / np.sqrt(len(data))
    assert errors[0] == pytest.approx(naive)
    # A standard deviation from b blocks scatters by 1 / sqrt(2 (b - 1)) of itself.
    # Over seeds 0-199 the largest deviation, over all nine lengths, is 4.0 of
    # those (median 1.4).  Dividing by the events instead of the blocks (off by
    # sqrt(length)) breaks it from length 2 on.
    blocks = len(data) // lengths
    assert np.all(np.abs(errors / naive - 1) < WHITE_NOISE_DEVIATIONS / np.sqrt(2 * (blocks - 1)))


def test_mser_on_a_flat_series_keeps_everything():
    start, interior = mser_truncation(np.random.default_rng(5).normal(size=2000))
    # White noise has no transient: over seeds 0-199, 99 % of the starts are at or
    # before event 45 (the largest 215); a rule that cut the tenth of the series
    # (200 events) or more without cause fails here.
    assert start <= FLAT_START_LIMIT
    assert interior


@pytest.mark.parametrize(
    ("series", "grains", "message"),
    [
        (np.ones(10), 10, "at least"),
        (np.r_[np.ones(100), np.nan], 10, "finite"),
        (np.ones((50, 2)), 10, "one-dimensional"),
        (np.ones(100), 0, "grains"),
        (np.ones(100), 2.5, "grains"),
    ],
)
def test_bad_input_is_a_value_error(series, grains, message):
    with pytest.raises(ValueError, match=message):
        steady_state(series, grains)


def test_plot_packing_series_marks_the_plateau():
    rng = np.random.default_rng(9)
    series = np.concatenate([np.full(200, 0.82), np.full(2000, 0.75)]) + rng.normal(0, 1e-3, 2200)
    state = steady_state(series, grains=100)
    ax = plot_packing_series(series, 100, state)
    assert ax.get_xlabel() == "avalanches per grain"
    start_line = next(ln for ln in ax.get_lines() if ln.get_linestyle() == "--")
    assert start_line.get_xdata()[0] == pytest.approx(2.0)
