"""Reporting: analyses of run directories and sweeps, pooled distributions, plots, and
the validation report.  Uses ``comparison.runs`` and ``comparison.measure``."""
