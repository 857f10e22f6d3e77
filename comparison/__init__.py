"""One measurement for every source: packing fractions, arches, power-law fits, runs, reports, CLI."""

__version__ = "0.1.0"
