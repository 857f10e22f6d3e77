"""Arithmetic with the same bits on every machine (private; see :func:`band_area`).

numpy's vectorised ``arcsin`` and ``sum`` pick SIMD code by the CPU, and the C
library's ``asin`` has CPU-specific variants too, so a packing fraction measured with
them can differ in its last bits from one machine to another (seen: a 2000-event disc
run with the same final positions on two machines and different packing-fraction
columns).  The functions here use only IEEE-754 additions, multiplications, divisions
and square roots, in a fixed order (numba does not contract them into fused
multiply-adds without ``fastmath``), so their results are the same everywhere.

:func:`portable_asin` is the arcsine of fdlibm (Sun Microsystems' ``e_asin.c``, the
basis of most C libraries' ``asin``): the same rational approximations and constants,
with the exact split of ``sqrt(t)`` done by Veltkamp's splitting instead of clearing
the low word.  Its error is below one unit in the last place (tested against
``math.asin``).
"""

from __future__ import annotations

import math

from numba import njit

_PIO2_HI = 1.57079632679489655800e00
_PIO2_LO = 6.12323399573676603587e-17
_PIO4_HI = 7.85398163397448278999e-01
_PS0 = 1.66666666666666657415e-01
_PS1 = -3.25565818622400915405e-01
_PS2 = 2.01212532134862925881e-01
_PS3 = -4.00555345006794114027e-02
_PS4 = 7.91534994289814532176e-04
_PS5 = 3.47933107596021167570e-05
_QS1 = -2.40339491173441421878e00
_QS2 = 2.02094576023350569471e00
_QS3 = -6.88283971605453293030e-01
_QS4 = 7.70381505559019352791e-02
#: 2^27 + 1: Veltkamp's splitting of a double into two halves of 26 bits.
_SPLIT = 134217729.0


@njit(cache=True, inline="always")
def _ratio(t):
    """fdlibm's ``R(t) = P(t) / Q(t)``, with ``asin(x) = x + x R(x^2)`` near 0."""
    p = t * (_PS0 + t * (_PS1 + t * (_PS2 + t * (_PS3 + t * (_PS4 + t * _PS5)))))
    q = 1.0 + t * (_QS1 + t * (_QS2 + t * (_QS3 + t * _QS4)))
    return p / q


@njit(cache=True)
def portable_asin(x):
    """The arcsine of ``x`` in [-1, 1] (NaN outside), the same bits on every machine.

    >>> portable_asin(1.0) == math.pi / 2 and portable_asin(-0.5) == -portable_asin(0.5)
    True
    """
    ax = abs(x)
    if ax >= 1.0:
        if ax == 1.0:
            return x * _PIO2_HI + x * _PIO2_LO
        return math.nan
    if ax < 0.5:
        if ax < 7.450580596923828e-09:  # 2^-27: asin(x) = x to the last bit
            return x
        return x + x * _ratio(x * x)
    # asin(x) = pi/2 - 2 asin(sqrt((1 - x) / 2)).
    t = (1.0 - ax) * 0.5
    r = _ratio(t)
    s = math.sqrt(t)
    if ax >= 0.975:
        result = _PIO2_HI - (2.0 * (s + s * r) - _PIO2_LO)
    else:
        scaled = s * _SPLIT
        w = scaled - (scaled - s)  # the upper 26 bits of s: w * w is exact
        c = (t - w * w) / (s + w)
        p = 2.0 * s * r - (_PIO2_LO - 2.0 * c)
        q = _PIO4_HI - 2.0 * w
        result = _PIO4_HI - (p - q)
    return result if x > 0.0 else -result


@njit(cache=True)
def band_area_sum(y, radius, bottom, top):
    """Total area of discs of radii ``radius`` centred at heights ``y`` between the
    heights ``bottom`` and ``top``: the sum, in index order, of each disc's area below
    ``top`` less its area below ``bottom`` (see :func:`segment_area_below`).

    A disc wholly inside the band, or wholly above or below it, has both offsets clipped
    to ``+-r``, so its term depends on its radius alone: it is computed once per run of
    equal radii (the whole disc), or is exactly zero, instead of by two arcsines per
    disc; the same terms in the same order, so the same bits.
    """
    total = 0.0
    last_radius = math.nan
    whole = 0.0
    for k in range(y.shape[0]):
        r = radius[k]
        above_top = top - y[k]
        above_bottom = bottom - y[k]
        if above_top >= r and above_bottom <= -r:
            if r != last_radius:
                whole = segment_area_below(r, r) - segment_area_below(-r, r)
                last_radius = r
            total += whole
        elif above_top <= -r or above_bottom >= r:
            total += 0.0
        else:
            total += (segment_area_below(above_top, r)
                      - segment_area_below(above_bottom, r))
    return total


@njit(cache=True)
def segment_area_below(offset, radius):
    """Area of a disc of radius ``r`` below a line ``offset`` above its centre:
    ``r^2 (pi/2 + asin(h/r)) + h sqrt(r^2 - h^2)``, ``h`` = offset clipped to [-r, r]."""
    h = min(max(offset, -radius), radius)
    r2 = radius * radius
    return r2 * (0.5 * math.pi + portable_asin(h / radius)) + h * math.sqrt(r2 - h * h)
