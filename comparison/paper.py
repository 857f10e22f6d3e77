"""The numbers of Manna and Khakhar (1998), and the rule that sets a measurement beside them."""

from __future__ import annotations

import math

__all__ = ["PAPER_EXPONENT_ERROR", "verdict"]

PAPER_EXPONENT_ERROR = 0.05


def verdict(measured: float | None, error: float | None, paper: float,
            paper_error: float) -> str:
    """``agrees`` within two combined standard errors, else by how much it differs.

    Without an error of the measurement there is no verdict, only the difference:
    ``no error measured (difference +0.003)``.
    """
    if measured is None or not math.isfinite(measured):
        return "not measured"
    difference = measured - paper
    if error is None or not math.isfinite(error):
        return f"no error measured (difference {difference:+.3g})"
    combined = math.hypot(error, paper_error)
    if abs(difference) <= 2 * combined:
        return "agrees"
    sigmas = abs(difference) / combined if combined > 0 else math.inf
    return f"differs by {difference:+.3g} ({sigmas:.1f} sigma)"
