"""One measurement for every source: packing fractions, arches, power-law fits, runs, reports, CLI.

The Python API mirrors the command line: :func:`run` is ``avalanches run``.
"""

from __future__ import annotations

from comparison._version import __version__

__all__ = ["__version__", "run"]


def run(**kwargs):
    """Run perturbations and keep every event on disk; see :func:`comparison.runs.driver.run`."""
    from comparison.runs.driver import run as _run

    return _run(**kwargs)
