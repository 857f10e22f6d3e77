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


#: The event-table columns an engine decides, in the order the change detectors hash them.
KERNEL_COLUMNS = ("event", "removed", "size", "grains", "lifetime", "packing_fraction")


def kernel_columns_digest(table, extra: tuple[str, ...] = ()) -> str:
    """sha256 of the engine-decided columns of an event table (little-endian int64, float64
    for the packing fraction): what a byte change detector pins, so that the table file
    can gain columns the driver measures (``reached_surface``) without the kernel changing.
    ``extra`` names optional engine columns hashed after them (``path``, float64)."""
    import hashlib

    digest = hashlib.sha256()
    for name in (*KERNEL_COLUMNS, *extra):
        dtype = "<f8" if name in ("packing_fraction", "path") else "<i8"
        digest.update(np.ascontiguousarray(table[name].to_numpy(), dtype=dtype).tobytes())
    return digest.hexdigest()
