"""Shared fixtures and helpers for the tests."""

from __future__ import annotations

import matplotlib
import numpy as np
import pytest
from hypothesis import settings

# Property tests draw the same examples on every run (and keep no example database), so
# that a test run is reproducible like every other random result here; the slow fuzz
# tests set their own, larger example counts.
settings.register_profile("reproducible", derandomize=True, database=None)
settings.load_profile("reproducible")

from engine_api.space import minimum_image

matplotlib.use("Agg")


def min_gap(snapshot) -> float:
    """Smallest centre distance minus a diameter over all pairs (negative = overlap)."""
    x = np.asarray(snapshot.x)
    y = np.asarray(snapshot.y)
    dx = minimum_image(x[:, None] - x[None, :], snapshot.width, snapshot.periodic)
    distance = np.hypot(dx, y[:, None] - y[None, :])
    np.fill_diagonal(distance, np.inf)
    return float(distance.min() - 2 * snapshot.radius)


@pytest.fixture
def tmp_cwd(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


def pytest_configure(config):
    # Hypothesis's report of a falsifying example imports a module that warns of its own
    # deprecation; with warnings as errors that hides the example behind an INTERNALERROR.
    config.addinivalue_line(
        "filterwarnings", "ignore:mypy_extensions.TypedDict is deprecated:DeprecationWarning")


def error_line(err: str) -> str:
    """The one error line of a refusal: argparse's refusals print the usage before it."""
    lines = err.splitlines()
    usage = [k for k, line in enumerate(lines) if line.startswith("usage: ")]
    body = lines[: usage[0]] + [line for line in lines[usage[0] + 1:]
                                if not line.startswith(" ")] if usage else lines
    assert len(body) == 1, err
    return body[0]


#: The event-table columns an engine decides, all integers, in the order the change
#: detectors hash them.
ENGINE_COLUMNS = ("event", "removed", "size", "grains", "lifetime")
#: Those and the packing fraction, which the driver measures from the engine's state.
KERNEL_COLUMNS = (*ENGINE_COLUMNS, "packing_fraction")


def kernel_columns_digest(table, extra: tuple[str, ...] = (), packing: bool = True) -> str:
    """sha256 of the engine-decided columns of an event table (little-endian int64, float64
    for the packing fraction): what a byte change detector pins, so that the table file
    can gain columns the driver measures (``reached_surface``) without the kernel changing.
    ``extra`` names optional engine columns hashed after them (``path``, float64).

    ``packing=False`` leaves the packing fraction out: for discs it was measured with
    numpy's vectorised arcsin and sum, whose last bits depend on the SIMD code numpy picks
    for the CPU (a 2000-event disc run gave the same final snapshot bytes on two machines
    and packing fractions that differed in their last bits), so the disc detectors pin it
    by :func:`packing_fraction_total` to a tolerance instead.  It is now measured in IEEE
    arithmetic alone (``comparison.measure._portable``), which moved it by a few units in
    its last place and makes it the same on every machine; the tolerance stays, as the
    integer columns and the snapshot already pin the dynamics.  The lattice's is exact
    arithmetic on counts and stays in its hash.
    """
    import hashlib

    digest = hashlib.sha256()
    columns = KERNEL_COLUMNS if packing else ENGINE_COLUMNS
    for name in (*columns, *extra):
        dtype = "<f8" if name in ("packing_fraction", "path") else "<i8"
        digest.update(np.ascontiguousarray(table[name].to_numpy(), dtype=dtype).tobytes())
    return digest.hexdigest()


#: Tolerance of :func:`packing_fraction_total` in the change detectors.  The sums were
#: pinned from numpy's measurement; the portable one (another order of summation over
#: the discs) moved them by 1.4e-11 in the 2000-event runs and 4e-13 in the 300-event
#: ones, and a last-bit difference in each of 2000 fractions near 0.8 moves a sum by at
#: most 2.2e-13.  Any change of the dynamics changes the integer columns or the
#: snapshot, and a single band fraction by far more than this.
PACKING_TOTAL_TOLERANCE = 1e-10


def packing_fraction_total(table) -> float:
    """The exactly rounded sum (``math.fsum``) of an event table's packing fractions."""
    import math

    return math.fsum(table["packing_fraction"].to_numpy().tolist())
