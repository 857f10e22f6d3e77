"""The compiled per-event measurements give the bits of their plain definitions.

The driver measures the top surface, the band area and the grains seen from above after
every event, so each is a compiled loop that skips work which cannot change its result
(a disc whose ``y + r`` is not above the outline so far; a disc wholly inside or outside
the band).  Each is checked here against its definition written plainly (every disc,
every column or sample, in index order), for equality of the bits: on steady piles, with
walls and periodic, with size dispersity, and on hand-placed cases at the edges.
"""

from __future__ import annotations

import numpy as np
import pytest

from comparison.measure._portable import band_area_sum, segment_area_below
from comparison.measure.packing import top_surface
from comparison.measure.surface import DEFAULT_SAMPLES_PER_CELL, exposed_grains
from engine_api import Geometry
from pseudo.discs import DiscPile


def _piles() -> list[Geometry]:
    piles = []
    for boundary, seed in (("periodic", 1), ("walls", 2)):
        pile = DiscPile.deposit(grains=400, width=24, rng=seed, boundary=boundary)
        for _ in range(30):
            pile.avalanche()
        piles.append(pile.geometry())
    rng = np.random.default_rng(9)
    base = piles[0]
    radii = rng.uniform(0.4, 0.7, base.n)  # not a packing, but every formula applies
    piles.append(Geometry(x=base.x, y=base.y, radius=0.7, width=base.width,
                          boundary="periodic", radii=radii))
    # A thin layer of overlapping discs (not a packing; the definitions hold for any
    # discs): every column and sample is contested by discs of nearly the same top,
    # many of them across the periodic edge; once in random order, once from the
    # lowest up, so that each disc in turn must win where it is higher.
    x = rng.uniform(0.0, 24.0, 800)
    y = rng.uniform(5.0, 5.3, 800)
    piles.append(Geometry(x=x, y=y, radius=0.7, width=24.0, boundary="periodic"))
    rising = np.argsort(y)
    piles.append(Geometry(x=x[rising], y=y[rising], radius=0.7, width=24.0,
                          boundary="periodic"))
    # The only disc over column 0 is the one across the periodic edge.
    piles.append(Geometry(x=np.array([23.9, 12.0]), y=np.array([3.0, 1.0]), radius=0.7,
                          width=24.0, boundary="periodic"))
    # Two discs level with each other at exactly the same height over one column (a tie).
    piles.append(Geometry(x=np.array([2.5, 2.5, 5.0]), y=np.array([3.0, 3.0, 1.0]),
                          radius=0.7, width=8.0, boundary="walls"))
    return piles


def _plain_top_surface(geometry: Geometry) -> np.ndarray:
    """Every disc against every column centre: the highest ``y + sqrt(r^2 - dx^2)``."""
    columns = int(np.ceil(geometry.width))
    heights = np.zeros(columns)
    radii = geometry.grain_radii()
    for column in range(columns):
        for shift in (-geometry.width, 0.0, geometry.width) if geometry.periodic else (0.0,):
            # The column centre's images within one width: the same dx the kernel forms
            # from the disc's side (column + 0.5 - x, the column unwrapped).
            for k in range(geometry.n):
                unwrapped = column + (shift if shift else 0.0)
                dx = (unwrapped + 0.5) - geometry.x[k]
                if abs(dx) < radii[k]:
                    heights[column] = max(heights[column],
                                          geometry.y[k] + np.sqrt(radii[k] ** 2 - dx * dx))
    return heights


def _plain_exposed(geometry: Geometry, samples_per_cell: int) -> np.ndarray:
    """Every disc against every sample; the first highest disc in index order owns it."""
    spacing = 1.0 / samples_per_cell
    samples = int(np.ceil(geometry.width * samples_per_cell))
    radii = geometry.grain_radii()
    envelope = np.full(samples, -np.inf)
    owner = np.full(samples, -1)
    for k in range(geometry.n):
        r = radii[k]
        base = int(np.floor((geometry.x[k] - r) / spacing))
        for shift in range(int(np.ceil(2.0 * r / spacing)) + 2):
            sample = base + shift
            dx = (sample + 0.5) * spacing - geometry.x[k]
            if abs(dx) >= r:
                continue
            if geometry.periodic:
                sample %= samples
            elif not 0 <= sample < samples:
                continue
            top = geometry.y[k] + np.sqrt(r * r - dx * dx)
            if top > envelope[sample]:
                envelope[sample] = top
                owner[sample] = k
    exposed = np.zeros(geometry.n, dtype=bool)
    exposed[owner[owner >= 0]] = True
    return exposed


@pytest.mark.parametrize("index", range(7))
def test_the_top_surface_is_its_plain_definition_bit_for_bit(index):
    geometry = _piles()[index]
    assert np.array_equal(top_surface(geometry), _plain_top_surface(geometry))


@pytest.mark.parametrize("index", range(7))
def test_the_grains_seen_from_above_are_those_of_the_plain_loop(index):
    geometry = _piles()[index]
    for samples_per_cell in (DEFAULT_SAMPLES_PER_CELL, 3):
        expected = _plain_exposed(geometry, samples_per_cell)
        assert 0 < expected.sum() < geometry.n or geometry.n <= 3
        assert np.array_equal(exposed_grains(geometry, samples_per_cell=samples_per_cell),
                              expected)


def test_the_band_area_is_the_plain_sum_of_its_terms_bit_for_bit():
    rng = np.random.default_rng(5)
    y = rng.uniform(0.0, 20.0, 3000)
    bottom, top = 4.3, 15.7
    # One radius, then runs of two radii, then one per disc; and discs exactly one
    # radius from an edge of the band (wholly inside by the clip, from either side).
    exact = np.array([bottom + 0.7, top - 0.7, bottom - 0.7, top + 0.7, bottom, top])
    for radius in (np.full(3006, 0.7), np.repeat([0.6, 0.9, 0.6], 1002),
                   np.concatenate([rng.uniform(0.6, 0.9, 3000), np.full(6, 0.7)])):
        centres = np.concatenate([y, exact])
        plain = 0.0
        for k in range(centres.shape[0]):
            plain += (segment_area_below(top - centres[k], radius[k])
                      - segment_area_below(bottom - centres[k], radius[k]))
        assert band_area_sum(centres, radius, bottom, top) == plain
