"""The machine-independent arithmetic of the packing fraction (``comparison.measure._portable``).

The arcsine is checked against the C library's (correctly rounded to within half a unit
in the last place on this platform) at a bound of 1.5 units: fdlibm's is within one.  Its
portability itself cannot be seen on one machine; what is tested is that it uses no
library function whose bits vary (it agrees with its own plain-Python run, where numba's
compilation plays no part) and that the band area agrees with the vectorised formula.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from comparison.measure import _portable
from comparison.measure._portable import band_area_sum, portable_asin, segment_area_below


def _arguments() -> np.ndarray:
    rng = np.random.default_rng(3)
    return np.concatenate([
        rng.uniform(-1.0, 1.0, 4000),
        rng.uniform(0.97, 1.0, 1000),              # the branch near 1
        rng.uniform(0.49, 0.51, 500),              # either side of 0.5
        1.0 - 10.0 ** -rng.uniform(1.0, 15.0, 500),
        rng.uniform(-1e-8, 1e-8, 100),             # asin(x) = x
        [0.0, -0.0, 0.5, -0.5, 0.975, 1.0, -1.0, np.nextafter(1.0, 0.0)],
    ])


def test_the_arcsine_is_within_one_and_a_half_units_of_the_library_one():
    for x in map(float, _arguments()):
        expected = math.asin(x)
        assert abs(portable_asin(x) - expected) <= 1.5 * math.ulp(expected), x


def test_the_arcsine_is_odd_exact_at_the_ends_and_nan_outside():
    for x in _arguments():
        assert portable_asin(-float(x)) == -portable_asin(float(x))
    assert portable_asin(1.0) == math.pi / 2
    assert math.isnan(portable_asin(1.0 + 1e-15))
    assert math.isnan(portable_asin(-2.0))


def test_the_compiled_arcsine_gives_the_bits_of_its_plain_python_lines(monkeypatch):
    compiled = [portable_asin(x) for x in map(float, _arguments()[::7])]
    # The Python functions behind the compiled ones, the ratio too (IEEE arithmetic in
    # Python floats: no fused multiply-add, no library call but sqrt).
    monkeypatch.setattr(_portable, "_ratio", _portable._ratio.py_func)
    plain = [_portable.portable_asin.py_func(x) for x in map(float, _arguments()[::7])]
    assert compiled == plain


def test_the_band_area_agrees_with_the_vectorised_formula():
    rng = np.random.default_rng(5)
    y = rng.uniform(0.0, 20.0, 3000)
    radius = rng.uniform(0.6, 0.9, 3000)
    bottom, top = 4.3, 15.7
    h_top = np.clip(top - y, -radius, radius)
    h_bottom = np.clip(bottom - y, -radius, radius)

    def below(h):
        return radius**2 * (0.5 * np.pi + np.arcsin(h / radius)) + h * np.sqrt(radius**2 - h**2)

    expected = float(np.sum(below(h_top) - below(h_bottom)))
    assert band_area_sum(y, radius, bottom, top) == pytest.approx(expected, rel=1e-13)


def test_a_disc_cut_by_its_centre_line_has_half_its_area_below():
    for radius in (0.5, 0.7071077811865475, 1.3):
        assert segment_area_below(0.0, radius) == pytest.approx(0.5 * math.pi * radius**2,
                                                                rel=1e-15)
        assert segment_area_below(radius, radius) == pytest.approx(math.pi * radius**2,
                                                                   rel=1e-15)
        assert segment_area_below(-2.0 * radius, radius) == 0.0
