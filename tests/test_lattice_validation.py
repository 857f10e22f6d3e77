"""The lattice automata against the paper's numbers (Manna and Khakhar 1998, second half).

Only what this implementation reproduces is asserted: the initial density and
the order of the steady densities (model A, with arches, looser than model B).
The steady values themselves depend on the update order, which the paper does
not state (see the lattice report); they are measured, not asserted.
"""

from __future__ import annotations

import numpy as np
import pytest

from comparison.measure.lattice_density import lattice_density
from pseudo.lattice import LatticePile

#: Paper: initial density 0.907 +- 0.005.  Tolerance: the paper's 0.005 plus
#: 0.005 for the seed-to-seed spread of a 64-wide pile (measured SE 0.003).
PAPER_INITIAL = 0.907
INITIAL_TOLERANCE = 0.010


def test_initial_density_matches_the_paper() -> None:
    width = 64
    grains = int(0.6 * width * width)
    values = [
        lattice_density(LatticePile.deposit(grains=grains, width=width, rng=seed).snapshot())
        for seed in range(4)
    ]
    assert abs(np.mean(values) - PAPER_INITIAL) < INITIAL_TOLERANCE


@pytest.mark.parametrize("order", ["random", "sweep", "parallel", "queue"])
def test_steady_model_a_is_looser_than_model_b(order: str) -> None:
    # The physics the paper leans on: arches (model A) keep the steady pile looser.
    width = 32
    grains = int(0.6 * width * width)
    plateau = {}
    for model in "AB":
        pile = LatticePile.deposit(
            grains=grains, width=width, rng=3, model=model, update_order=order
        )
        pile.avalanches(3 * grains)  # the plateau is reached within about one per grain
        values = []
        for _ in range(20):
            pile.avalanches(grains // 4)
            values.append(lattice_density(pile.snapshot()))
        plateau[model] = np.mean(values)
    assert plateau["A"] < plateau["B"] - 0.02
