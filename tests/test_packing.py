"""The common bulk band and the profile reading for discs, on packings with exact answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from comparison.measure.packing import (
    Band,
    default_band,
    density_profile,
    packing_fraction,
    profile_bulk,
)
from engine_api import InputError, Snapshot

R = 1 / math.sqrt(2) + 1e-6


def square_stack(width: int, layers: int, loose: tuple[int, ...] = ()) -> Snapshot:
    """Discs on a square grid (pitch 2R), ``layers`` deep, the ``loose`` layers holding
    every other disc only."""
    xs, ys = [], []
    for layer in range(layers):
        step = 2 if layer in loose else 1
        for column in range(0, int(width / (2 * R)), step):
            xs.append(R + 2 * R * column)
            ys.append(R + 2 * R * layer)
    n = len(xs)
    return Snapshot(x=np.array(xs), y=np.array(ys), radius=R, width=float(width),
                    boundary="periodic", support_left=np.full(n, -3),
                    support_right=np.full(n, -3), source="hand")


def test_band_runs_from_the_top_of_the_floor_layer_to_a_diameter_below_the_surface():
    stack = square_stack(width=20, layers=12)
    band = default_band(stack)
    assert band.bottom == pytest.approx(2 * R)
    # The surface is the top of layer 11 at 24 R, lowest at the column centres that
    # no disc centre sits under (the gaps between discs): 22 R + sqrt(R^2 - dx^2).
    assert band.top == pytest.approx(float(np.min(_surface_by_hand(stack))) - 2 * R)
    # A square packing covers pi / 4 of the plane, in any band of whole layers.
    whole_layers = Band(2 * R, 22 * R)
    columns = int(20 / (2 * R))
    covered = columns * 2 * R / 20  # the stack leaves an empty strip at the right
    assert packing_fraction(stack, whole_layers) == pytest.approx(math.pi / 4 * covered)


def _surface_by_hand(stack: Snapshot) -> np.ndarray:
    heights = []
    for centre in np.arange(int(stack.width)) + 0.5:
        dx = np.abs(stack.x - centre)
        dx = np.minimum(dx, stack.width - dx)
        over = dx < stack.radius
        heights.append(np.max(stack.y[over] + np.sqrt(R**2 - dx[over] ** 2)) if over.any()
                       else 0.0)
    return np.array(heights)


def test_profile_reads_the_middle_half_and_misses_loose_layers_near_the_floor():
    dense = square_stack(width=20, layers=16)
    loose = square_stack(width=20, layers=16, loose=(1, 2, 3))
    # Layers 1-3 (2R to 8R) are inside the band, which starts at 2R, but below the
    # middle half (8R to 24R of a surface at 32R): the profile value is that of the
    # dense stack (0.778), the band value lower (0.693 against 0.779).
    assert profile_bulk(loose) == pytest.approx(profile_bulk(dense))
    assert packing_fraction(loose) < packing_fraction(dense) - 0.05
    profile = density_profile(dense, bin_height=2 * R)
    assert profile.edges[0] == 0.0
    assert np.allclose(profile.phi[1:12], profile.phi[1])


def test_a_pile_too_low_has_no_profile_bulk():
    with pytest.raises(InputError, match="too low"):
        profile_bulk(square_stack(width=20, layers=3))


def test_analyze_reports_the_profile_beside_the_band(tmp_path):
    from comparison.report.analyze import analyze_run
    from comparison.runs.driver import run
    from comparison.runs.io import read_snapshot

    out = run(engine="pseudo", width=12, grains=150, events=60, seed=4, snapshot_every=30,
              out=tmp_path / "run", progress=False)
    result = analyze_run(out)
    snapshots = sorted((out / "snapshots").glob("event-*.npz"))
    assert result["packing"]["profile"] == {
        "initial": pytest.approx(profile_bulk(read_snapshot(snapshots[0]))),
        "last": pytest.approx(profile_bulk(read_snapshot(snapshots[-1]))),
    }
