"""The numbers of Manna and Khakhar (1998), and the rule that sets a measurement beside them.

S. S. Manna and D. V. Khakhar, "Internal avalanches in a granular medium" (1998).
Every number the paper quotes is here once, with the sentence it comes from, so
that the report, the distributions and the sweeps quote the same value.

Verdict rule (:func:`verdict`): a measured value *agrees* with the paper when it
lies within two combined standard errors, ``|m - p| <= 2 sqrt(sigma_m^2 + sigma_p^2)``.
The paper quotes its packing fractions and densities with +- 0.005 and its
exponents as "approximately" (:attr:`PaperValue.error` is ``None``); for those,
``sigma_p`` = :data:`PAPER_EXPONENT_ERROR` is assumed.  A value measured without an
error gets no verdict of agreement: its error is unknown, not zero.

>>> str(STEADY_PACKING), str(TAU_S)
('0.748 +- 0.005', '1.7')
>>> verdict(0.751, 0.002, STEADY_PACKING)
'agrees'
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = [
    "FIG1_DISPLACED",
    "FIG1_GRAINS",
    "FIG1_WIDTH",
    "FIG2_AVALANCHES",
    "FIG2_GRAINS",
    "INITIAL_DENSITY_LATTICE",
    "INITIAL_PACKING",
    "INITIAL_PACKING_LITERATURE",
    "INITIAL_PACKING_WIDTH",
    "PAPER_EXPONENT_ERROR",
    "STEADY_DENSITY_A",
    "STEADY_DENSITY_B",
    "STEADY_PACKING",
    "TAU_S",
    "TAU_S_A",
    "TAU_S_B",
    "TAU_T",
    "TAU_T_A",
    "TAU_T_B",
    "PaperValue",
    "verdict",
]

#: The error assumed on an exponent the paper quotes as "approximately" (``tau_s ~ 1.7``):
#: half a unit of the last digit it prints, 0.05 on one decimal.  The paper gives no
#: error on any exponent, so this is an assumption, not a quoted number.
PAPER_EXPONENT_ERROR = 0.05


@dataclass(frozen=True)
class PaperValue:
    """A measured value the paper quotes, with its error and the sentence it comes from.

    Attributes
    ----------
    value : float
        The number as printed.
    error : float or None
        The quoted +- error; ``None`` for a value quoted as "approximately".
    quote : str
        The paper's sentence (LaTeX markup removed).
    """

    value: float
    error: float | None
    quote: str

    @property
    def verdict_error(self) -> float:
        """The error :func:`verdict` uses: the quoted one, else :data:`PAPER_EXPONENT_ERROR`."""
        return PAPER_EXPONENT_ERROR if self.error is None else self.error

    def __str__(self) -> str:
        return f"{self.value}" if self.error is None else f"{self.value} +- {self.error}"


# The disc pseudo-dynamics (section "The model", Figs. 1 and 2).

#: "Using a system of L=80, we compute the packing fraction rho = 0.822 +- 0.005"
INITIAL_PACKING_WIDTH = 80
INITIAL_PACKING = PaperValue(
    0.822, 0.005, "Using a system of L=80, we compute the packing fraction rho = 0.822 +- 0.005")
INITIAL_PACKING_LITERATURE = PaperValue(
    0.8180, 0.0002, "consistent with more precise estimate of 0.8180 +- 0.0002 in [16].")
STEADY_PACKING = PaperValue(
    0.748, 0.005, "decreases with the number of avalanches created and finally reaches a "
                  "steady value of 0.748 +- 0.005.")
TAU_S = PaperValue(1.7, None, "with tau_s ~ 1.7 (Fig. 2) and tau_t ~ 2.1.  (Fig. 2: The "
                              "straight part fits with a slope tau_s = 1.7.)")
TAU_T = PaperValue(2.1, None, "with tau_s ~ 1.7 (Fig. 2) and tau_t ~ 2.1.")

#: Fig. 1: "In a system of size L=30 and number of grains N=340, 97 grains took part
#: in the avalanche."
FIG1_WIDTH = 30
FIG1_GRAINS = 340
FIG1_DISPLACED = 97

#: Fig. 2: "Plot of the avalanche size distribution D(s) vs. s for a system of size
#: N = 10000 and over 70000 avalanches."
FIG2_GRAINS = 10000
FIG2_AVALANCHES = 70000

# The lattice automata A and B (section on the lattice models).

_LATTICE_DENSITIES = ("the average density of sites, starting from an initial value of "
                      "0.907 +- 0.005, decreases to the final stable value of 0.590 +- 0.005 "
                      "in model A and to 0.618 +- 0.005 in model B.")
_LATTICE_EXPONENTS = ("Different exponents are obtained for the two models: tau^A_s ~ 1.48 "
                      "and tau^A_t ~ 1.99 where as tau^B_s ~ 1.34 and tau^B_t ~ 1.50.")
INITIAL_DENSITY_LATTICE = PaperValue(0.907, 0.005, _LATTICE_DENSITIES)
STEADY_DENSITY_A = PaperValue(0.590, 0.005, _LATTICE_DENSITIES)
STEADY_DENSITY_B = PaperValue(0.618, 0.005, _LATTICE_DENSITIES)
TAU_S_A = PaperValue(1.48, None, _LATTICE_EXPONENTS)
TAU_T_A = PaperValue(1.99, None, _LATTICE_EXPONENTS)
TAU_S_B = PaperValue(1.34, None, _LATTICE_EXPONENTS)
TAU_T_B = PaperValue(1.50, None, _LATTICE_EXPONENTS)


def verdict(measured: float | None, error: float | None, paper: float | PaperValue,
            paper_error: float | None = None) -> str:
    """``agrees`` within two combined standard errors, else by how much it differs.

    ``paper`` is a :class:`PaperValue` (its :attr:`~PaperValue.verdict_error` is
    used) or a bare number with its ``paper_error``.  Without an error of the
    measurement there is no verdict, only the difference:

    >>> verdict(0.751, None, STEADY_PACKING)
    'no error measured (difference +0.003)'
    >>> verdict(1.9, 0.02, TAU_S)
    'differs by +0.2 (3.7 sigma)'
    """
    if isinstance(paper, PaperValue):
        paper, paper_error = paper.value, paper.verdict_error
    if paper_error is None:
        # A bug in the caller, not bad input: every paper number has an error to compare with.
        raise TypeError("a bare paper value needs its paper_error")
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
