"""Size dispersity of the references' discs: how per-disc radii are drawn.

Manna and Khakhar (1998) use monodisperse discs, and so does the default here
(``"none"``).  Monodisperse discs crystallise into hexagonal patches; a little
dispersity frustrates that order, so that loosening and ordering under
undermining can be told apart.  The nominal radius ``R`` (the engines'
``radius``, the unit of ``g = 2R`` and ``tau = 1``) is kept as the *mean*
radius, so that a dispersed pile of N discs has nearly the height of a
monodisperse one and its mean diameter is still ``2R``:

* ``"bidisperse"``: a 50:50 mixture of radii in ratio 1.2,
  ``R_small = R / 1.1`` and ``R_large = 1.2 R / 1.1`` (mean exactly ``R``);
  ``floor(N/2)`` large discs and the rest small, assigned to the disc indices
  by a random permutation;
* ``"uniform"``: each radius drawn independently and uniformly from
  ``[0.9 R, 1.1 R]`` (a 10 % spread about ``R``).

Discs have a uniform areal density: mass ``m_i = (r_i / R)^2`` (1 for a disc
of radius ``R``).  The radii are drawn from the pile's generator before the pour
(nothing is drawn for ``"none"``, so monodisperse piles keep their random
stream), which makes them part of "same seed, same bytes".
"""

from __future__ import annotations

from typing import Any

import numpy as np

from engine_api import InputError

__all__ = ["BIDISPERSE_RATIO", "DISPERSITIES", "UNIFORM_SPREAD", "check_dispersity",
           "disc_masses", "draw_radii", "infer_dispersity", "radius_range"]

DISPERSITIES = ("none", "bidisperse", "uniform")

#: Large over small radius of the bidisperse mixture.
BIDISPERSE_RATIO = 1.2
#: Half-width of the uniform radius distribution, as a fraction of R.
UNIFORM_SPREAD = 0.1


def check_dispersity(value: Any) -> str:
    if value not in DISPERSITIES:
        raise InputError(f"dispersity must be one of {DISPERSITIES}, got {value!r}")
    return str(value)


def radius_range(dispersity: str, radius: float) -> tuple[float, float]:
    """Smallest and largest radius ``dispersity`` can draw around the mean ``radius``."""
    check_dispersity(dispersity)
    if dispersity == "bidisperse":
        small = 2.0 * radius / (1.0 + BIDISPERSE_RATIO)
        return small, BIDISPERSE_RATIO * small
    if dispersity == "uniform":
        return (1.0 - UNIFORM_SPREAD) * radius, (1.0 + UNIFORM_SPREAD) * radius
    return radius, radius


def draw_radii(dispersity: str, grains: int, radius: float,
               rng: np.random.Generator) -> np.ndarray | None:
    """Per-disc radii for ``dispersity`` (module docstring); None for ``"none"``."""
    check_dispersity(dispersity)
    if dispersity == "none":
        return None
    small, large = radius_range(dispersity, radius)
    if dispersity == "bidisperse":
        radii = np.full(grains, small)
        radii[: grains // 2] = large
        return radii[rng.permutation(grains)]
    return rng.uniform(small, large, size=grains)


def disc_masses(radii: np.ndarray, radius: float) -> np.ndarray:
    """Masses ``(r_i / R)^2`` (uniform areal density, 1 at the nominal radius)."""
    return (np.asarray(radii, dtype=np.float64) / radius) ** 2


def infer_dispersity(radii: np.ndarray | None, radius: float) -> str:
    """The dispersity whose radii ``radii`` can be: ``"none"`` for None or all ``radius``,
    ``"bidisperse"`` for the mixture's two radii, ``"uniform"`` within its range;
    :class:`InputError` otherwise."""
    if radii is None:
        return "none"
    radii = np.asarray(radii, dtype=np.float64)
    if np.all(radii == radius):
        return "none"
    tolerance = 1e-12 * radius
    small, large = radius_range("bidisperse", radius)
    if np.all((np.abs(radii - small) <= tolerance) | (np.abs(radii - large) <= tolerance)):
        return "bidisperse"
    low, high = radius_range("uniform", radius)
    if np.all((radii >= low - tolerance) & (radii <= high + tolerance)):
        return "uniform"
    raise InputError(f"radii from {radii.min():.6g} to {radii.max():.6g} fit no dispersity "
                     f"about R = {radius:.6g} (bidisperse {small:.6g}, {large:.6g}; uniform "
                     f"{low:.6g} to {high:.6g})")
