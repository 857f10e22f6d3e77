"""CI regression: the packing fraction falls from about 0.82 to a plateau.

The paper's central observation (Manna and Khakhar 1998): repeated undermining
lowers the bulk packing fraction of a ballistic deposit from 0.82 to a steady
value.  This runs a small bin (L = 30, N = 600, a pile about 25 cells high) for
2.5 avalanches per grain, enough to reach the plateau, and checks both ends.
"""

from __future__ import annotations

import numpy as np

from comparison.measure.packing import packing_fraction
from pseudo.discs import DiscPile

WIDTH, GRAINS, EVENTS = 30, 600, 1500

#: Initial packing fraction of ballistic deposits with restructuring: the paper's
#: 0.822 at L = 80.  At L = 30 one deposit scatters by about 0.006 around it; 0.015
#: is 2.5 standard deviations.
INITIAL, INITIAL_TOLERANCE = 0.822, 0.015

#: Plateau of this engine at its defaults (delta = 0.1, random sequential order),
#: measured at L = 30 and L = 40 over several seeds (the closing note of the
#: avalanche issue gives the runs): 0.77.  The paper reports 0.748; the report
#: discusses the difference.  The plateau mean of one run of 750 events scatters
#: by about 0.004 between seeds; 0.015 leaves room for that and for the slow drift
#: with system size, while still catching any change of the dynamics that moves
#: the steady state by more than a fifth of the fall from 0.82.
PLATEAU, PLATEAU_TOLERANCE = 0.77, 0.015

#: The plateau is flat: its two halves agree to well within the fall itself.
FLATNESS = 0.01


def test_packing_fraction_falls_from_082_to_the_plateau():
    pile = DiscPile.deposit(grains=GRAINS, width=WIDTH, rng=2024)
    series = [packing_fraction(pile.snapshot())]
    for _ in range(EVENTS):
        pile.avalanche()
        series.append(packing_fraction(pile.snapshot()))
    series = np.array(series)
    assert abs(series[0] - INITIAL) < INITIAL_TOLERANCE
    plateau = series[EVENTS // 2 :]
    assert abs(plateau.mean() - PLATEAU) < PLATEAU_TOLERANCE
    first_half, second_half = np.array_split(plateau, 2)
    assert abs(first_half.mean() - second_half.mean()) < FLATNESS
    # It is a fall, not noise: the plateau lies well below every initial deposit.
    assert series[0] - plateau.mean() > 0.03
