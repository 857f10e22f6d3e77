"""The upper outline of a set of discs at evenly spaced abscissae (private).

The top surface of the packing fraction's band
(:func:`comparison.measure.packing.top_surface`, one sample at each column centre) and
the grains seen from above (:func:`comparison.measure.surface.exposed_grains`, several
samples per cell) are both this outline: at the sample abscissa
``(s + 1/2) / samples_per_cell`` the highest top ``y_i + sqrt(r_i^2 - dx^2)`` of the
discs over it (``dx`` its offset from the disc's centre, ``|dx| < r_i``), and which
disc that is (the first in index order where two tie exactly).
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def upper_outline(x, y, radii, periodic, samples_per_cell, envelope, owner):
    """Fill ``envelope[s]`` with the outline's height over sample ``s`` (``-inf`` where no
    disc lies over it) and ``owner[s]`` with its disc (``-1`` there); the samples are
    ``envelope``'s length, wrapped around when ``periodic``.

    A compiled loop, because the driver measures both after every event (the array code
    of the top surface cost 0.75 ms at N = 10^4).  A disc whose ``y + r`` does not exceed
    the outline found so far at a sample cannot be highest there (rounded,
    ``sqrt(r^2 - dx^2) <= sqrt(r^2) = r``), so its square root is skipped: the same
    outline, bit for bit (in steady piles at N = 3000 and 10^4, 17 % of the covered
    samples of the 8 per cell still take one).
    """
    samples = envelope.shape[0]
    spacing = 1.0 / samples_per_cell
    for sample in range(samples):
        envelope[sample] = -math.inf
        owner[sample] = -1
    for grain in range(x.shape[0]):
        radius = radii[grain]
        # A disc covers the samples within its radius r of its centre: at most
        # 2r / spacing + 1 of them.
        span = int(math.ceil(2.0 * radius / spacing)) + 1
        base = int(math.floor((x[grain] - radius) / spacing))
        for shift in range(span + 1):
            sample = base + shift
            dx = (sample + 0.5) * spacing - x[grain]
            if abs(dx) >= radius:
                continue
            if periodic:
                # The wrap of a sample at most one width out of range, without the
                # integer division of a modulo (most of the loop's time).
                if sample < 0:
                    sample += samples
                elif sample >= samples:
                    sample -= samples
            elif sample < 0 or sample >= samples:
                continue
            if y[grain] + radius <= envelope[sample]:
                continue
            top = y[grain] + math.sqrt(radius * radius - dx * dx)
            if top > envelope[sample]:
                envelope[sample] = top
                owner[sample] = grain
