"""CI regression: the packing fraction falls from about 0.82 to a plateau.

Two tests.  The first (below) is the paper's own system, tested against the paper:
the Fig. 1 system (L = 30, N = 340, a pile about 15 diameters tall) under the reading
the readings map ranks closest (``--preset paper``), whose plateau must agree with the
paper's 0.748 +- 0.005 by the report's verdict rule.  The second is a change detector for
the engine's default on a taller pile.

The paper's central observation (Manna and Khakhar 1998): repeated undermining
lowers the bulk packing fraction of a ballistic deposit from 0.82 to a steady
value.  This runs a small bin (L = 30, N = 600, a pile about 25 cells high) for
2.5 avalanches per grain, enough to reach the plateau, finds the plateau with
the detector the analysis uses (:func:`comparison.measure.plateau.steady_state`), and
checks both ends.

The plateau check is a *change detector*: its expected value is this engine's
own plateau, measured over seeds, not the paper's number.  It catches a change
of the dynamics that moves the steady state by more than the seed-to-seed
scatter allows, not a disagreement with the paper (the report measures that).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from comparison import paper
from comparison.measure.packing import packing_fraction
from comparison.measure.plateau import steady_state
from comparison.runs.presets import PRESETS
from pseudo.discs import DiscPile

#: The Fig. 1 system, the seeds and the events of the paper-system test.
FIG1_SEEDS, FIG1_EVENTS = (1, 2, 3, 4), 4000

#: Seed-to-seed standard deviations at the Fig. 1 system under the paper preset
#: (roll = until-contact), measured over seeds 1-10 with this test's procedure
#: (4000 events, ``steady_state``): plateau mean 0.7506, sd 0.0010; initial deposit mean
#: 0.8282, sd 0.0099 (the default reading gives the same deposits and a plateau of
#: 0.7507, sd 0.0012).  The error of a mean over the test's seeds is sd / sqrt(4).
FIG1_PLATEAU_SD, FIG1_INITIAL_SD = 0.0010, 0.0099


@pytest.mark.slow
@pytest.mark.ci_slow
def test_the_fig1_system_falls_from_082_to_the_paper_s_0748_under_the_paper_preset():
    options = PRESETS["paper"].options["pseudo"]
    initial, plateau = [], []
    for seed in FIG1_SEEDS:
        pile = DiscPile.deposit(grains=paper.FIG1_GRAINS, width=paper.FIG1_WIDTH,
                                rng=np.random.default_rng(np.random.SeedSequence(seed)),
                                **options)
        series = np.empty(FIG1_EVENTS)
        initial.append(packing_fraction(pile.snapshot()))
        for event in range(FIG1_EVENTS):
            pile.avalanche()
            series[event] = packing_fraction(pile.geometry())
        state = steady_state(series, paper.FIG1_GRAINS, initial=initial[-1])
        assert state.reached, seed
        plateau.append(state.mean)
    root_n = math.sqrt(len(FIG1_SEEDS))
    # Both ends agree with the paper within two combined errors (comparison.paper.verdict).
    assert paper.verdict(float(np.mean(initial)), FIG1_INITIAL_SD / root_n,
                         paper.INITIAL_PACKING) == "agrees", initial
    assert paper.verdict(float(np.mean(plateau)), FIG1_PLATEAU_SD / root_n,
                         paper.STEADY_PACKING) == "agrees", plateau
    assert np.mean(initial) - np.mean(plateau) > 0.05

WIDTH, GRAINS, EVENTS = 30, 600, 1500

#: Initial packing fraction of ballistic deposits with restructuring: the paper's
#: 0.822 at L = 80.  At L = 30, seeds 1-10 and 2024 give a mean of 0.826 and a
#: standard deviation of 0.010 (three partly crystalline deposits at 0.840-0.843);
#: 0.015 holds every non-crystalline deposit of those seeds (0.816-0.828).
INITIAL, INITIAL_TOLERANCE = 0.822, 0.015

#: Plateau of this engine at its defaults (delta = 0.1, random sequential order),
#: measured with this test's own procedure (L = 30, N = 600, 1500 events,
#: ``steady_state``) at seeds 1-10 and 2024: mean 0.768, standard deviation 0.0020
#: between seeds (seed 2024, the one run here: 0.7644).  The tolerance is three of
#: those standard deviations.  Measured at seed 2024, it catches the sweep update
#: order (plateau 0.748) and a support gap of 0.01 (0.759); it does not catch a
#: delta of 0.05 (0.773) or 0.2 (0.763): the plateau depends only weakly on delta.
PLATEAU, PLATEAU_TOLERANCE = 0.768, 0.006

#: The plateau is flat: the means of its two halves differ by at most 0.007 in
#: the same eleven runs (standard deviation 0.004); 0.01 is 2.5 of those.
FLATNESS = 0.01


def test_packing_fraction_falls_from_082_to_the_plateau():
    pile = DiscPile.deposit(grains=GRAINS, width=WIDTH, rng=2024)
    series = [packing_fraction(pile.snapshot())]
    for _ in range(EVENTS):
        pile.avalanche()
        series.append(packing_fraction(pile.snapshot()))
    series = np.array(series)
    assert abs(series[0] - INITIAL) < INITIAL_TOLERANCE
    steady = steady_state(series, GRAINS)
    assert steady.reached
    assert abs(steady.mean - PLATEAU) < PLATEAU_TOLERANCE
    first_half, second_half = np.array_split(series[steady.start_event:], 2)
    assert abs(first_half.mean() - second_half.mean()) < FLATNESS
    # It is a fall, not noise: the plateau lies well below every initial deposit.
    assert series[0] - steady.mean > 0.03
