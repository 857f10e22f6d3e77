"""Where a disc dropped on a pile comes to rest by falling and rolling, hard-disc geometry.

The re-deposition of ballistic deposition with restructuring (Manna and Khakhar
1998, after Jullien and Meakin): a disc released above the pile at ``x0`` falls
vertically until it touches a disc (or the floor), then rolls over that disc, away
from the side its centre is on, until it touches a second one; it stays if its
centre lies between the two supports, and otherwise rolls on over the second.  A
disc that rolls down to the height of its pivot's centre falls vertically again.
The floor (``y = r``) and side walls (``x = r``, ``x = L - r``) stop it.

This is a purely geometric rule, used by the DEM reference (:mod:`reference.lammps`,
``redeposit="notch"``) to place the re-dropped disc just above the notch it would
roll into, instead of simulating its roll over the surface: frictional discs
without rolling resistance roll and rock on a pile for several tau, most of the
time of an avalanche cycle.  Contacts are at the sum of the radii; the pile's discs
may overlap slightly (soft discs at rest), which changes nothing here: only the
dropped disc's contacts are computed.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["REDEPOSITS", "landing_position"]

#: How the references put an undermined disc back: just above the notch this module
#: finds, or released above the first contact below and left to roll.
REDEPOSITS = ("notch", "release")

#: Rolls examined before giving up (a disc rolls over a few discs at most on a pile).
MAX_ROLLS = 10_000
#: Relative tolerance of contact distances (rounding of the positions).
CONTACT_TOL = 1e-12


def _wrap(dx: np.ndarray | float, period: float | None):
    if period is None:
        return dx
    return dx - period * np.round(np.asarray(dx) / period)


def _fall(x: np.ndarray, y: np.ndarray, reach: np.ndarray, x0: float, top: float,
          period: float | None, radius: float, left: int = -1) -> tuple[float, int]:
    """Height of the first contact of a disc falling at ``x0`` from ``top``, and whom
    (-1: the floor); disc ``left`` (the one it just rolled off) is not met again."""
    dx = _wrap(x - x0, period)
    below = (np.abs(dx) < reach) & (y < top + reach)
    if left >= 0:
        below[left] = False
    best_y, best = radius, -1
    if below.any():
        candidates = np.flatnonzero(below)
        heights = y[candidates] + np.sqrt(reach[candidates] ** 2 - dx[candidates] ** 2)
        # A disc touched right where the fall starts (up to rounding) is met at once.
        heights = np.where(heights <= top + CONTACT_TOL * reach[candidates], heights, -np.inf)
        k = int(np.argmax(heights))
        if heights[k] > best_y:
            best_y, best = float(heights[k]), int(candidates[k])
    return best_y, best


def landing_position(x: np.ndarray, y: np.ndarray, radii: np.ndarray, x0: float,
                     radius: float, *, width: float, periodic: bool,
                     top: float = math.inf) -> tuple[float, float]:
    """Rest position ``(x, y)`` of a disc of ``radius`` dropped at ``x0`` (module docstring).

    Parameters
    ----------
    x, y, radii : arrays
        The pile's disc centres and radii (the dropped disc not among them).
    x0 : float
        Release abscissa (with walls, clipped to ``[r, L - r]``).
    radius : float
        The dropped disc's radius.
    width : float
        Bin width L.
    periodic : bool
        Periodic in x (minimum images, the result folded into ``[0, L)``), or walls.
    top : float
        Release height of the centre (default: above everything).

    Examples
    --------
    A disc dropped just right of the top of a disc standing on the floor rolls
    down its right side to the floor:

    >>> import numpy as np
    >>> x, y = landing_position(np.array([5.0]), np.array([1.0]), np.array([1.0]),
    ...                         5.1, 1.0, width=20.0, periodic=False)
    >>> round(x, 6), round(y, 6)
    (7.0, 1.0)
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    reach = radius + np.asarray(radii, dtype=np.float64)
    period = width if periodic else None
    # Between walls a centre cannot be nearer a wall than its radius.
    cx = float(x0) if periodic else min(max(float(x0), radius), width - radius)
    cy, pivot = _fall(x, y, reach, cx, top, period, radius)
    for _ in range(MAX_ROLLS):
        if pivot < 0:
            break  # on the floor
        px = cx - float(_wrap(cx - x[pivot], period))  # the pivot's image near the disc
        py = float(y[pivot])
        direction = 1.0 if cx >= px else -1.0
        angle = math.atan2(cy - py, cx - px)
        # Rolling away from the top lowers the angle towards 0 (direction +1) or
        # raises it towards pi (direction -1); it ends at the pivot's height.
        end = 0.0 if direction > 0 else math.pi
        distance = float(reach[pivot])
        best_travel, best = abs(end - angle), -2  # -2: off the pivot's side
        floor_angle = None
        if py - distance < radius:  # the arc meets the floor above the pivot's height?
            sine = (radius - py) / distance
            if sine > -1.0:
                floor_angle = math.asin(max(-1.0, min(1.0, sine)))
                if direction < 0:
                    floor_angle = math.pi - floor_angle
                travel = direction * (angle - floor_angle)
                if 0.0 <= travel < best_travel:
                    best_travel, best = travel, -1
        if not periodic:
            for wall in (radius, width - radius):
                offset = (wall - px) / distance
                if abs(offset) < 1.0 and (wall - px) * direction > 0:
                    wall_angle = math.acos(offset)  # in [0, pi], upper half
                    travel = direction * (angle - wall_angle)
                    if 0.0 <= travel < best_travel:
                        best_travel, best = travel, -3
        dx = _wrap(x - px, period)
        dy = y - py
        gap = np.hypot(dx, dy)
        near = np.flatnonzero((gap < distance + reach) & (gap > 0.0))
        # The direction the centre moves in at the start of the roll.
        move_x, move_y = direction * math.sin(angle), -direction * math.cos(angle)
        for k in near.tolist():
            if k == pivot:
                continue
            touching = math.hypot(float(dx[k]) - (cx - px), float(dy[k]) - (cy - py)) <= \
                reach[k] * (1.0 + 1e-9)
            if touching and move_x * (float(dx[k]) - (cx - px)) + \
                    move_y * (float(dy[k]) - (cy - py)) <= 0.0:
                continue  # a contact the roll leaves behind
            # Intersections of the circle of radius `distance` about the pivot with
            # the circle of radius reach[k] about disc k.
            d = float(gap[k])
            along = (distance * distance - reach[k] * reach[k] + d * d) / (2.0 * d)
            if abs(along) > distance:
                continue
            base = math.atan2(float(dy[k]), float(dx[k]))
            spread = math.acos(max(-1.0, min(1.0, along / distance)))
            for contact in (base - spread, base + spread):
                travel = direction * (angle - contact)
                travel = travel % (2.0 * math.pi)
                if travel > 2.0 * math.pi - 1e-12:
                    travel = 0.0
                # A disc met exactly where the roll would leave the pivot is met.
                if travel < best_travel or (best == -2 and travel <= best_travel):
                    best_travel, best = travel, k
        final = angle - direction * best_travel
        cx, cy = px + distance * math.cos(final), py + distance * math.sin(final)
        if best == -1:
            cy = radius
            break
        if best == -3:
            break
        if best == -2:
            # Rolled down to the pivot's height: falls vertically again.
            cy, pivot = _fall(x, y, reach, cx, cy, period, radius, left=pivot)
            continue
        second_x = cx - float(_wrap(cx - x[best], period))
        if min(px, second_x) <= cx <= max(px, second_x):
            break
        pivot = best
    else:
        raise RuntimeError(f"a dropped disc did not come to rest within {MAX_ROLLS} rolls")
    if periodic:
        cx = cx % width
        if cx >= width:
            cx = 0.0
    return cx, cy
