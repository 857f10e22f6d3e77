"""The fast paths of the lattice engine give what the plain ones give, bit for bit.

* ``_relax_sequential`` (candidates listed by site, marks carried by the moving
  grain) against ``_relax_steps`` (candidates listed by grain), the per-grain loop
  it replaced for the sequential orders, on random hand-built lattices;
* ``_draw_seed`` (``random_raw() >> 1``) against ``Generator.integers(2**63)``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from pseudo import _lattice_kernels as kernels
from pseudo.lattice import MODELS, UPDATE_ORDERS, LatticePile, _draw_seed, _seed_from

SEQUENTIAL_ORDERS = ["random", "queue", "sweep", "sweep-down"]


def _per_grain_relax(pile: LatticePile, hole: tuple[int, int] | None, seed: int):
    """Relax ``pile`` by the per-grain loop; return (size, grains, lifetime, moved, sites)."""
    state = _seed_from(np.random.default_rng(seed))
    work, stamps = pile._work, pile._stamps
    stamps[1] += 1
    stamps[0] += 1
    if hole is None:
        count = pile.n
        work[0, :count] = np.arange(count)
        work[2, :count] = stamps[0]
    else:
        count = kernels._enlist_hole(pile._grid, hole[0], hole[1], work[2], stamps[0], work[0])
    size, grains, lifetime = kernels._relax_steps(
        pile._grid, pile._gx, pile._gy, pile._heights, pile._row_count, MODELS[pile.model],
        UPDATE_ORDERS[pile.update_order], count, state, work, stamps, pile._moved)
    return size, grains, lifetime, pile._moved[:grains].copy(), pile.sites()


def _site_relax(pile: LatticePile, hole: tuple[int, int] | None, seed: int):
    """The same by ``pile.relax`` (the site-listed loop for the sequential orders)."""
    pile._rng = np.random.default_rng(seed)
    event = pile.relax(hole)
    return event.size, event.grains, event.lifetime, event.moved, pile.sites()


@pytest.mark.parametrize("order", SEQUENTIAL_ORDERS)
@pytest.mark.parametrize("model", ["A", "B"])
def test_the_site_listed_loop_moves_as_the_per_grain_loop(model: str, order: str) -> None:
    rng = np.random.default_rng(2026)
    moved_any = 0
    for trial in range(40):
        width, height = 11, 14
        occupied = rng.random((height, width)) < rng.uniform(0.35, 0.75)
        ys, xs = np.nonzero(occupied)
        hole = None
        if trial % 2:  # after a removal: only the hole's neighbours start
            keep = rng.random(xs.size) < 0.9
            vacant = np.flatnonzero(~keep)
            if vacant.size:
                hole = (int(xs[vacant[0]]), int(ys[vacant[0]]))
            xs, ys = xs[keep], ys[keep]
        seed = 500 + trial
        results = []
        for relax in (_per_grain_relax, _site_relax):
            pile = LatticePile.from_sites(xs, ys, width=width, model=model, update_order=order,
                                          rng=0)
            results.append((*relax(pile, hole, seed), pile._heights.copy(),
                            pile._row_count.copy()))
        (*expected, (ex, ey), eh, er), (*got, (gx, gy), gh, gr) = results
        assert [int(v) for v in got[:3]] == [int(v) for v in expected[:3]], trial
        assert np.array_equal(got[3], expected[3]), trial
        assert np.array_equal(gx, ex) and np.array_equal(gy, ey), trial
        assert np.array_equal(gh, eh) and np.array_equal(gr, er), trial
        moved_any += int(expected[0])
    assert moved_any > 100  # the lattices were unstable enough to test something


@pytest.mark.parametrize("bit_generator", [np.random.PCG64, np.random.PCG64DXSM,
                                           np.random.Philox, np.random.SFC64,
                                           np.random.MT19937])
def test_the_seed_draw_is_integers_below_two_to_the_63(bit_generator) -> None:
    fast = np.random.Generator(bit_generator(31))
    plain = np.random.Generator(bit_generator(31))
    fast.random()  # a float draw first: the word stream must not depend on it
    plain.random()
    drawn = [_draw_seed(fast) for _ in range(2000)]
    expected = [int(plain.integers(2**63)) for _ in range(2000)]
    assert drawn == expected
    assert max(drawn) >= 2**62  # the top bit below 2**63 is drawn
    assert json.dumps(fast.bit_generator.state, default=str) == json.dumps(
        plain.bit_generator.state, default=str)
    assert fast.random() == plain.random()
