"""Kernel version 1 of the disc pseudo-dynamics, kept beside :mod:`pseudo._disc_kernels`.

Only the benchmark (``avalanches bench`` times both kernels on the same steady
piles) and the change detector (``tests/test_kernel_hash.py``) use it; the engine
runs :mod:`pseudo._disc_kernels` (version 2).  Delete it once the comparison is no
longer wanted.  Its text below is that of version 1, unchanged.

Numba kernels of the disc pseudo-dynamics (private; see :mod:`pseudo.discs`).

Geometry of hard discs of radius ``R`` on a square cell grid of unit cells,
periodic in x with width ``L`` (or with walls at x = 0 and x = L), with a
sticky floor at y = 0.  ``cell[row, col]`` holds the index of the disc whose
centre lies in that cell, or -1.  With ``R > 1/sqrt(2)`` a cell holds at most
one centre, and every disc within contact distance ``2R < 2`` of a centre lies
in the 5 x 5 block of cells around it (Manna and Khakhar 1998).

The motion rules (the paper's pseudo-dynamics) are in three functions, each
readable on its own:

* :func:`find_supports`: which contacting discs hold a disc up,
* :func:`fall_height`: how far a disc falls before it meets a disc or the floor,
* :func:`roll`: how far a disc rolls over a pivot before it meets a disc or a wall,

and :func:`try_move` combines them into one update (with the rule for a disc
balanced exactly on top of its support, which the paper does not treat).  Each finds its candidate
discs in the grid (:func:`gather`) and applies the rule in its ``*_among``
twin (:func:`supports_among`, :func:`fall_among`, :func:`roll_among`,
:func:`try_move_among`), which takes the candidates as a list: :func:`relax`
gathers once per examined disc and hands the same list to the rule and to its
agenda, which is where most of its speed comes from.

:func:`deposit_one` (ballistic deposition with restructuring) and
:func:`relax` (an avalanche in time steps) are built from those.

Every function here trusts its arguments; the public wrappers check them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from pseudo._random import counter_uniform01, next_u64

FLOOR = -1
WALL = -2
NONE = -3

#: Two discs closer than ``2R + CONTACT_TOL`` are in contact (cell units).  Positions
#: are placed at exact contact by the formulas, so real gaps are either zero up to
#: rounding (1e-15) or macroscopic; 1e-9 separates the two with room to spare.
CONTACT_TOL = 1e-9
#: The same tolerance as an angle on the circle of radius 2R around a pivot.  Seen as a
#: gap, an angle tolerance can exceed CONTACT_TOL (a roll that grazes a disc), which is
#: why the avalanche agenda uses the wider AGENDA_TOL.
ANGLE_TOL = 1e-9
#: Discs closer than ``2R + AGENDA_TOL`` to a disc that moved are re-examined.  It must
#: exceed every gap the motion rules treat as contact (CONTACT_TOL, and ANGLE_TOL times
#: a diameter); 1e-6 does with a wide margin and adds almost no work.
AGENDA_TOL = 1e-6
#: A disc that rolls or falls more than this many times in one deposition is cycling.
MAX_DEPOSITION_STEPS = 100_000

OK = 0
ERROR_CELL_OCCUPIED = 1
ERROR_CYCLING = 2
ERROR_GRID_FULL = 3


@njit(cache=True)
def wrap_dx(dx, width, periodic):
    """Minimum-image horizontal separation."""
    if periodic:
        if dx > 0.5 * width:
            dx -= width
        elif dx < -0.5 * width:
            dx += width
    return dx


@njit(cache=True)
def wrap_x(xv, width, periodic):
    """Put x back into [0, width) in a periodic bin."""
    if periodic:
        xv = xv % width
        if xv >= width:
            xv = 0.0
    return xv


@njit(cache=True)
def cell_column(xv, width):
    col = int(math.floor(xv))
    if col >= width:
        col = width - 1
    elif col < 0:
        col = 0
    return col


@njit(cache=True)
def neighbour_column(col, offset, width, periodic):
    """Column ``col + offset``, wrapped in a periodic bin, or -1 outside a walled one."""
    c = col + offset
    if periodic:
        # |offset| <= 3 < width: one add or subtract wraps it (an integer modulo costs
        # more than the rest of a cell visit).
        if c < 0:
            return c + width
        if c >= width:
            return c - width
        return c
    if c < 0 or c >= width:
        return -1
    return c


#: Most discs the 7 x 7 block of cells around a cell can hold.
MAX_GATHER = 49


@njit(cache=True)
def gather(xc, yc, half, skip, cell, width, periodic, out):
    """Discs with centres in the ``(2 half + 1)^2`` cells around the cell of ``(xc, yc)``.

    Writes their indices into ``out`` (at least ``MAX_GATHER`` long), row by row from
    the bottom and left to right within a row, leaving out ``skip``; returns the count.
    ``half = 2`` holds every disc within 2 of ``(xc, yc)``, ``half = 3`` every disc
    within 3.
    """
    col = cell_column(xc, width)
    row = int(math.floor(yc))
    rows = cell.shape[0]
    count = 0
    for drow in range(-half, half + 1):
        r = row + drow
        if r < 0 or r >= rows:
            continue
        for dcol in range(-half, half + 1):
            c = neighbour_column(col, dcol, width, periodic)
            if c < 0:
                continue
            k = cell[r, c]
            if k >= 0 and k != skip:
                out[count] = k
                count += 1
    return count


@njit(cache=True)
def find_supports(n, xn, yn, x, y, cell, radius, width, periodic, support_gap=CONTACT_TOL):
    """The left and right supports of disc ``n`` placed at ``(xn, yn)``.

    A *support* is a disc in contact (centre distance at most ``2R + support_gap``,
    by default ``CONTACT_TOL``, i.e. exact contact up to rounding)
    whose centre lies strictly below the centre of ``n``.  It is on the left when
    its centre is at or left of ``xn`` and on the right otherwise; where a side has
    several, the one nearest the vertical (smallest horizontal offset) is the
    support, because rolling over it is the motion gravity selects.  A contact
    whose centre lies at or above ``yn`` never supports: it can block a roll
    (see :func:`roll`) but it cannot carry weight.  A disc touching the floor
    (``yn <= R + CONTACT_TOL``) has both supports ``FLOOR``.  With walls, a disc
    touching a wall counts it as the support on that side when that side has no
    disc support.

    Returns
    -------
    (left, right) : tuple of int
        Disc index, or ``FLOOR``, ``WALL``, ``NONE``.
    """
    near = np.empty(MAX_GATHER, dtype=np.int64)
    count = gather(xn, yn, 2, n, cell, width, periodic, near)
    return supports_among(xn, yn, near, count, x, y, radius, width, periodic, support_gap)


@njit(cache=True)
def supports_among(xn, yn, near, count, x, y, radius, width, periodic, support_gap):
    """:func:`find_supports` among the discs ``near[:count]`` (which must include every
    disc within ``2R + support_gap`` of ``(xn, yn)``; ties go to the earlier one)."""
    if yn <= radius + CONTACT_TOL:
        return FLOOR, FLOOR
    reach = 2.0 * radius + support_gap
    reach2 = reach * reach
    left = NONE
    right = NONE
    left_offset = np.inf
    right_offset = np.inf
    for i in range(count):
        k = near[i]
        dy = y[k] - yn
        if dy >= 0.0:
            continue
        dx = wrap_dx(x[k] - xn, width, periodic)
        if dx * dx + dy * dy > reach2:
            continue
        if dx <= 0.0:
            if -dx < left_offset:
                left_offset = -dx
                left = k
        elif dx < right_offset:
            right_offset = dx
            right = k
    if not periodic:
        if left == NONE and xn - radius <= CONTACT_TOL:
            left = WALL
        if right == NONE and xn + radius >= width - CONTACT_TOL:
            right = WALL
    return left, right


@njit(cache=True)
def fall_height(n, xn, yn, limit, x, y, cell, radius, width, periodic):
    """Where disc ``n`` at ``(xn, yn)`` stops falling vertically by at most ``limit``.

    The paper's fall: the disc meets a disc ``r`` at

        y_n' = y_r + sqrt(4 R^2 - (x_n - x_r)^2)     if y_n - y_n' < limit,

    otherwise ``y_n' = y_n - limit``; the floor stops it at ``y = R``.

    Returns
    -------
    (y_new, hit) : tuple
        New height and what stopped it: a disc index, ``FLOOR``, or ``NONE`` when the
        full ``limit`` was fallen.
    """
    diameter = 2.0 * radius
    four_r2 = diameter * diameter
    target = yn - limit
    hit = NONE
    if target <= radius:
        target = radius
        hit = FLOOR
    best = target
    col = cell_column(xn, width)
    rows = cell.shape[0]
    start_row = int(math.floor(yn))
    if start_row >= rows:
        start_row = rows - 1
    lowest_row = int(math.floor(target - diameter))
    if lowest_row < 0:
        lowest_row = 0
    for r in range(start_row, lowest_row - 1, -1):
        # Discs with centres in row r reach at most r + 1 + 2R.
        if best >= r + 1.0 + diameter:
            break
        for dcol in range(-2, 3):
            c = neighbour_column(col, dcol, width, periodic)
            if c < 0:
                continue
            k = cell[r, c]
            if k < 0 or k == n:
                continue
            contact = contact_height(k, xn, yn, x, y, four_r2, width, periodic)
            if contact > best:
                best = contact
                hit = k
    if best > yn:
        best = yn
    return best, hit


@njit(cache=True)
def contact_height(k, xn, yn, x, y, four_r2, width, periodic):
    """Height at which a disc falling from ``(xn, yn)`` would touch disc ``k`` below it,
    ``y_k + sqrt(4 R^2 - (x_n - x_k)^2)``, or ``-inf`` if it would pass it by."""
    if y[k] >= yn:
        return -np.inf
    dx = wrap_dx(x[k] - xn, width, periodic)
    gap2 = four_r2 - dx * dx
    if gap2 <= 0.0:
        return -np.inf
    return y[k] + math.sqrt(gap2)


@njit(cache=True)
def fall_among(xn, yn, limit, near, count, x, y, radius, width, periodic):
    """:func:`fall_height` among the discs ``near[:count]``, which must include every
    disc within ``2R + limit`` of ``(xn, yn)``.  Returns the new height only."""
    diameter = 2.0 * radius
    four_r2 = diameter * diameter
    best = yn - limit
    if best <= radius:
        best = radius
    for i in range(count):
        contact = contact_height(near[i], xn, yn, x, y, four_r2, width, periodic)
        if contact > best:
            best = contact
    if best > yn:
        best = yn
    return best


@njit(cache=True)
def roll(n, xn, yn, pivot, direction, max_angle, x, y, cell, radius, width, periodic):
    """Roll disc ``n`` over ``pivot``, keeping contact, by at most ``max_angle``.

    The centre of ``n`` moves on the circle of radius 2R around the pivot; with
    ``phi`` the angle of ``n`` seen from the pivot, ``direction = +1`` rolls to the
    right (``phi`` decreases towards 0) and ``direction = -1`` to the left (``phi``
    increases towards pi).  The roll ends at the first of:

    * contact with another disc ``t``: the point touching both pivot ``r`` and ``t``
      (the paper's formula, ``g = +-1`` for the two rolls),

          x' = (x_t + x_r)/2 + g (y_t - y_r) sqrt(4R^2/d_rt^2 - 1/4)
          y' = (y_t + y_r)/2 - g (x_t - x_r) sqrt(4R^2/d_rt^2 - 1/4);

      here it is found as the entry angle ``psi + alpha`` (or ``psi - alpha``) of the
      arc into the disc of radius 2R around ``t``, with ``psi`` the direction of
      ``t`` from the pivot and ``cos(alpha) = d_rt / 4R``: the same point;
    * contact with a wall;
    * the horizontal through the pivot (``phi = 0`` or ``pi``), where rolling gives
      way to falling;
    * the angle limit ``max_angle`` (the paper's ``theta = delta / 2R``).

    A disc already touching ``t`` and moving into it is blocked at once (no move).
    The rule itself is :func:`roll_among`; this wrapper finds the candidate discs.

    Returns
    -------
    (x_new, y_new, blocker) : tuple
        New centre and what stopped the roll: a disc index, ``WALL``, or ``NONE``
        (angle limit or horizontal reached).
    """
    diameter = 2.0 * radius
    phi0, phi_end = _roll_range(xn, yn, x[pivot], y[pivot], direction, max_angle, width,
                                periodic)
    # A roll that pulls the centre onto the circle of radius 2R (by ``pull``) and then
    # follows an arc of length ``arc``, with pull + arc at most 2 - 2R, can only meet
    # discs whose centres are within 2 of the moving centre: the 5 x 5 cells around
    # it.  Longer rolls (deposition rolls until something stops them) search the
    # 7 x 7 cells around the pivot, which hold every disc within 4R of it.
    near = np.empty(MAX_GATHER, dtype=np.int64)
    pull = _pull(xn, yn, x[pivot], y[pivot], diameter, width, periodic)
    if diameter * abs(phi_end - phi0) + pull <= 2.0 - diameter:
        count = gather(xn, yn, 2, n, cell, width, periodic, near)
    else:
        count = gather(x[pivot], y[pivot], 3, n, cell, width, periodic, near)
    return roll_among(xn, yn, pivot, direction, max_angle, near, count, x, y, radius, width,
                      periodic)


@njit(cache=True)
def _roll_range(xn, yn, px, py, direction, max_angle, width, periodic):
    """Start angle of a roll around the pivot at ``(px, py)`` and the furthest end angle."""
    phi0 = math.atan2(yn - py, wrap_dx(xn - px, width, periodic))
    if direction > 0:
        phi_end = phi0 - max_angle
        if phi_end < 0.0:
            phi_end = 0.0
    else:
        phi_end = phi0 + max_angle
        if phi_end > math.pi:
            phi_end = math.pi
    return phi0, phi_end


@njit(cache=True)
def _pull(xn, yn, px, py, diameter, width, periodic):
    """How far a roll around the pivot at ``(px, py)`` first pulls the centre ``(xn, yn)``
    inwards: its distance from the pivot minus ``2R`` (at most the support gap), or 0."""
    dx = wrap_dx(xn - px, width, periodic)
    dy = yn - py
    pull = math.sqrt(dx * dx + dy * dy) - diameter
    return max(0.0, pull)


@njit(cache=True)
def roll_among(xn, yn, pivot, direction, max_angle, near, count, x, y, radius, width,
               periodic):
    """:func:`roll` among the candidate blockers ``near[:count]``, which must include
    every disc the roll can meet (ties go to the earlier one).

    A support may lie up to the support gap beyond contact; the roll then starts from
    the point of the circle of radius 2R around the pivot nearest ``(xn, yn)`` (a pull
    towards the pivot by ``_pull``, at most the gap), and every disc within
    ``2R + pull + arc`` of ``(xn, yn)`` can stop it.
    """
    diameter = 2.0 * radius
    px = x[pivot]
    py = y[pivot]
    phi0, phi_end = _roll_range(xn, yn, px, py, direction, max_angle, width, periodic)
    best = abs(phi_end - phi0)
    blocker = NONE
    # Discs further from the mover than the pull plus the arc plus a diameter cannot
    # stop it.
    arc = diameter * best
    margin = arc + _pull(xn, yn, px, py, diameter, width, periodic)
    reach = diameter + margin + CONTACT_TOL if margin <= 2.0 - diameter else 3.0 * diameter
    reach2 = reach * reach
    for i in range(count):
        t = near[i]
        if t == pivot:
            continue
        mover_dx = wrap_dx(x[t] - xn, width, periodic)
        mover_dy = y[t] - yn
        if mover_dx * mover_dx + mover_dy * mover_dy > reach2:
            continue
        ddx = wrap_dx(x[t] - px, width, periodic)
        ddy = y[t] - py
        d = math.sqrt(ddx * ddx + ddy * ddy)
        if d >= 2.0 * diameter or d < 1e-12:
            continue
        psi = math.atan2(ddy, ddx)
        # Keep psi in [-pi/2, 3pi/2) so that the blocked interval needs no wrapping
        # on the roll range [0, pi].
        if psi < -0.5 * math.pi:
            psi += 2.0 * math.pi
        alpha = math.acos(d / (2.0 * diameter))
        low = psi - alpha
        high = psi + alpha
        if direction > 0:
            if phi0 > high + ANGLE_TOL:
                sweep = phi0 - high
            elif phi0 >= low + ANGLE_TOL:
                sweep = 0.0
            else:
                continue
        elif phi0 < low - ANGLE_TOL:
            sweep = low - phi0
        elif phi0 <= high - ANGLE_TOL:
            sweep = 0.0
        else:
            continue
        if sweep < best:
            best = sweep
            blocker = t
    if not periodic:
        if direction > 0:
            reach = (width - radius - px) / diameter
            if reach < 1.0:
                phi_wall = math.acos(max(reach, -1.0))
                if phi_wall <= phi0 + ANGLE_TOL:
                    sweep = max(phi0 - phi_wall, 0.0)
                    if sweep < best:
                        best = sweep
                        blocker = WALL
        else:
            reach = (radius - px) / diameter
            if reach > -1.0:
                phi_wall = math.acos(min(reach, 1.0))
                if phi_wall >= phi0 - ANGLE_TOL:
                    sweep = max(phi_wall - phi0, 0.0)
                    if sweep < best:
                        best = sweep
                        blocker = WALL
    if best == 0.0:
        return xn, yn, blocker
    phi = phi0 - direction * best
    x_new = wrap_x(px + diameter * math.cos(phi), width, periodic)
    if blocker == NONE and (phi <= 0.0 or phi >= math.pi):
        y_new = py
    else:
        y_new = py + diameter * math.sin(phi)
    return x_new, y_new, blocker


@njit(cache=True)
def place(n, xn, yn, x, y, cell):
    """Put disc ``n`` at ``(xn, yn)`` in the grid; ``False`` if its cell is taken."""
    width = cell.shape[1]
    row = int(math.floor(yn))
    col = cell_column(xn, width)
    if row >= cell.shape[0]:
        return False
    if cell[row, col] >= 0 and cell[row, col] != n:
        return False
    cell[row, col] = n
    x[n] = xn
    y[n] = yn
    return True


@njit(cache=True)
def lift(n, x, y, cell):
    """Take disc ``n`` out of the grid (its coordinates are kept)."""
    width = cell.shape[1]
    row = int(math.floor(y[n]))
    col = cell_column(x[n], width)
    if cell[row, col] == n:
        cell[row, col] = -1


@njit(cache=True)
def _deposition_rolls_right(x0, steps):
    """The fair coin of a disc released at ``x0`` and balanced on its pivot at roll ``steps``.

    ``True`` when ``counter_uniform01(k) < 0.5`` with the 64-bit counter
    ``k = (bits(x0) XOR 0x8CB92BA72F3D8DD7) + steps * 0x9E3779B97F4A7C15`` (mod 2^64),
    ``bits(x0)`` the IEEE-754 bit pattern of the float64 ``x0``.  The release abscissa
    is drawn from the run's seed, so the coin is reproducible from it without drawing
    anything from the run's generator (whose stream every other event depends on).
    """
    bits = np.array([x0], dtype=np.float64).view(np.uint64)[0]
    key = (bits ^ DEPOSITION_COIN_SALT) + np.uint64(steps) * _KEY_MIX
    return counter_uniform01(key) < 0.5


@njit(cache=True)
def deposit_one(n, x0, top, x, y, cell, support_left, support_right, radius, width, periodic,
                max_steps=MAX_DEPOSITION_STEPS):
    """Random ballistic deposition with restructuring of disc ``n`` released at ``x0``.

    Visscher and Bolsterli (1972); Jullien, Meakin and Pavlovitch (1993).  The disc
    falls vertically from above the pile (``top`` is the highest centre so far)
    until it touches a disc or the floor.  On the floor it sticks.  On a disc it
    rolls over that disc, away from its centre, keeping contact (steepest descent)
    until one of:

    * it meets a disc on the far side of its own centre, lower than its centre:
      it rests on two supports;
    * it meets a disc on the far side that is higher than its centre: the roll is
      blocked and no contact below carries it on that side (a *jammed* disc,
      support ``NONE`` on that side);
    * it meets a disc on the same side as the pivot: that disc becomes the pivot;
    * it meets a wall: the wall is its support on that side;
    * it reaches the horizontal through the pivot: it falls again.

    A disc balanced on its pivot (the same x, exactly; the literature is silent on
    it) rolls first towards the side of the coin :func:`_deposition_rolls_right`
    (of the release abscissa ``x0`` and the roll count ``steps``, 1 for the first
    roll), and the other way if that roll is blocked at once.

    Returns
    -------
    status : int
        ``OK``, ``ERROR_CELL_OCCUPIED`` (would overlap: a bug), ``ERROR_CYCLING``
        (more than ``max_steps`` rolls, by default ``MAX_DEPOSITION_STEPS``: degenerate
        contacts handing the pivot back and forth), ``ERROR_GRID_FULL``.
    """
    diameter = 2.0 * radius
    xn = x0
    yn = top + diameter + 1.0
    if yn >= cell.shape[0]:
        return ERROR_GRID_FULL
    left = NONE
    right = NONE
    pivot = NONE
    steps = 0
    while True:
        if pivot == NONE:
            yn, hit = fall_height(n, xn, yn, np.inf, x, y, cell, radius, width, periodic)
            if hit == FLOOR:
                yn = radius
                left = FLOOR
                right = FLOOR
                break
            pivot = hit
        steps += 1
        if steps > max_steps:
            return ERROR_CYCLING
        offset = wrap_dx(xn - x[pivot], width, periodic)
        direction = 1 if offset > 0.0 else -1
        balanced = offset == 0.0
        if balanced and _deposition_rolls_right(x0, steps):
            direction = 1
        x_roll, y_roll, blocker = roll(
            n, xn, yn, pivot, direction, np.inf, x, y, cell, radius, width, periodic
        )
        if balanced and x_roll == xn and y_roll == yn:
            # Balanced and blocked that way at once: the other way.
            direction = -direction
            x_roll, y_roll, blocker = roll(
                n, xn, yn, pivot, direction, np.inf, x, y, cell, radius, width, periodic
            )
        xn = x_roll
        yn = y_roll
        if blocker == WALL:
            if direction > 0:
                left, right = pivot, WALL
            else:
                left, right = WALL, pivot
            break
        if blocker >= 0:
            side = wrap_dx(x[blocker] - xn, width, periodic)
            if (direction > 0 and side > 0.0) or (direction < 0 and side < 0.0):
                other = blocker if y[blocker] < yn else NONE
                if direction > 0:
                    left, right = pivot, other
                else:
                    left, right = other, pivot
                break
            pivot = blocker
            continue
        # The horizontal through the pivot: on the floor it sticks, otherwise it falls.
        if yn <= radius + CONTACT_TOL:
            yn = radius
            left = FLOOR
            right = FLOOR
            break
        pivot = NONE
    if not place(n, xn, yn, x, y, cell):
        return ERROR_CELL_OCCUPIED
    # The roll ends on the contacts that stopped it; where the stop touches three discs
    # at once (the equilateral motifs of a deposit make that common up to rounding), the
    # support on each side is the one find_supports names, so that recorded and
    # geometric supports are one and the same.
    left, right = find_supports(n, xn, yn, x, y, cell, radius, width, periodic)
    support_left[n] = left
    support_right[n] = right
    return OK


@njit(cache=True)
def deposit_many(first, x_release, top, x, y, cell, support_left, support_right, radius,
                 width, periodic, max_steps=MAX_DEPOSITION_STEPS):
    """Deposit discs ``first, first+1, ...`` released at ``x_release``, in order.

    Returns ``(status, count_deposited, top)``.
    """
    for i in range(x_release.shape[0]):
        n = first + i
        status = deposit_one(
            n, x_release[i], top, x, y, cell, support_left, support_right, radius, width,
            periodic, max_steps,
        )
        if status != OK:
            return status, i, top
        if y[n] > top:
            top = y[n]
    return OK, x_release.shape[0], top


@njit(cache=True)
def try_move(n, x, y, cell, radius, width, periodic, delta, support_gap=CONTACT_TOL,
             step_seed=0):
    """One pseudo-dynamics update of disc ``n`` (Manna and Khakhar 1998).

    With ``n_L``, ``n_R`` its supports (:func:`find_supports`):
    (i) no disc support: it falls by at most ``delta``;
    (ii) ``n_L`` only: it rolls over ``n_L`` to the right by at most ``theta = delta/2R``;
    (iii) ``n_R`` only: it rolls over ``n_R`` to the left by at most ``theta``;
    (iv) two supports (discs or a wall), or the floor: it stays.  A wall alone does
    not hold a disc up: the disc slides down it, i.e. falls.

    A disc *balanced* on its single disc support (the support's x equals its own,
    exactly) is a case the paper does not treat: :func:`find_supports` calls that
    support "left", but nothing favours rolling right.  Here it rolls towards the
    side given by the fair coin :func:`balanced_rolls_right` of ``(step_seed, n)``;
    if the roll that way is blocked at once (no move), it rolls the other way; it
    stays only if both ways are blocked.

    Returns ``(moved, x_new, y_new)``; the grid is not touched.  The rule itself is
    :func:`try_move_among`; this wrapper finds the discs it can meet.  Whether a disc
    moves does not depend on ``step_seed`` (only the side a balanced disc takes).
    """
    near = np.empty(MAX_GATHER, dtype=np.int64)
    count = gather(x[n], y[n], 2, n, cell, width, periodic, near)
    return try_move_among(x[n], y[n], n, np.uint64(step_seed), near, count, x, y, radius,
                          width, periodic, delta, support_gap)


#: Salt that keys the coin of a balanced disc apart from the update-order keys.
BALANCED_COIN_SALT = np.uint64(0xD1B54A32D192ED03)
#: Salt of the deposition's coin (see :func:`deposit_one`).
DEPOSITION_COIN_SALT = np.uint64(0x8CB92BA72F3D8DD7)


@njit(cache=True)
def balanced_rolls_right(step_seed, n):
    """The fair coin of disc ``n`` balanced on its support in the step ``step_seed``.

    ``True`` (roll right first) when ``counter_uniform01(k) < 0.5`` with the 64-bit
    counter ``k = (step_seed XOR 0xD1B54A32D192ED03) + (n + 1) * 0x9E3779B97F4A7C15``
    (mod 2^64), i.e. when the top bit of ``splitmix64_mix(k)`` is 0.  ``step_seed`` is
    the step's seed of :func:`relax`, the one its order keys (:func:`_random_key`)
    use; the salt keeps the coin apart from those keys.
    """
    key = (step_seed ^ BALANCED_COIN_SALT) + np.uint64(n + 1) * _KEY_MIX
    return counter_uniform01(key) < 0.5


@njit(cache=True)
def try_move_among(xn, yn, n, step_seed, near, count, x, y, radius, width, periodic, delta,
                   support_gap):
    """:func:`try_move` of disc ``n`` at ``(xn, yn)`` among the discs ``near[:count]``, which
    must include every disc within ``2R + support_gap + delta`` of it."""
    left, right = supports_among(xn, yn, near, count, x, y, radius, width, periodic,
                                 support_gap)
    if left == FLOOR:
        return False, xn, yn
    left_disc = left >= 0
    right_disc = right >= 0
    if left != NONE and right != NONE and (left_disc or right_disc):
        return False, xn, yn
    if not left_disc and not right_disc:
        y_new = fall_among(xn, yn, delta, near, count, x, y, radius, width, periodic)
        if y_new <= radius + CONTACT_TOL:
            y_new = radius
        return y_new < yn, xn, y_new
    theta = delta / (2.0 * radius)
    if left_disc:
        pivot = left
        direction = 1
        if x[left] == xn and not balanced_rolls_right(step_seed, n):
            direction = -1
    else:
        pivot = right
        direction = -1
    x_new, y_new, _blocker = roll_among(xn, yn, pivot, direction, theta, near, count, x, y,
                                        radius, width, periodic)
    if x_new == xn and y_new == yn and x[pivot] == xn:
        # Balanced and blocked that way: the other way.
        x_new, y_new, _blocker = roll_among(xn, yn, pivot, -direction, theta, near, count, x,
                                            y, radius, width, periodic)
    if y_new <= radius + CONTACT_TOL:
        y_new = radius
    return (x_new != xn or y_new != yn), x_new, y_new


@njit(cache=True)
def touches(k, xc, yc, x, y, reach2, width, periodic):
    """Whether the centre of disc ``k`` lies within ``sqrt(reach2)`` of ``(xc, yc)``."""
    dx = wrap_dx(x[k] - xc, width, periodic)
    dy = y[k] - yc
    return dx * dx + dy * dy <= reach2


@njit(cache=True)
def list_contacts(xc, yc, x, y, cell, radius, width, periodic, out, count,
                  gap=AGENDA_TOL):
    """Append to ``out`` every disc touching a disc placed at ``(xc, yc)``.

    Only contacts can feel a move: a disc's supports and the discs that block its
    roll all touch it, and a disc at rest is not disturbed by discs it does not touch.
    "Touching" here means a gap below ``gap`` (``AGENDA_TOL`` by default).
    """
    reach = 2.0 * radius + gap
    reach2 = reach * reach
    col = cell_column(xc, width)
    row = int(math.floor(yc))
    rows = cell.shape[0]
    for drow in range(-2, 3):
        r = row + drow
        if r < 0 or r >= rows:
            continue
        for dcol in range(-2, 3):
            c = neighbour_column(col, dcol, width, periodic)
            if c < 0:
                continue
            k = cell[r, c]
            if k < 0:
                continue
            dx = wrap_dx(x[k] - xc, width, periodic)
            dy = y[k] - yc
            if dx * dx + dy * dy > reach2:
                continue
            out[count] = k
            count += 1
    return count


ORDER_RANDOM = 0
ORDER_SWEEP = 1

_KEY_MIX = np.uint64(0x9E3779B97F4A7C15)


@njit(cache=True)
def _random_key(step_seed, n):
    """A uniform key on [0, 1) for disc ``n`` in the step seeded by ``step_seed``.

    The keys of all N discs in one step are a random permutation of the discs,
    drawn without touching the discs that do not matter (counter-based: splitmix64
    of ``step_seed + (n + 1) * golden``).
    """
    return counter_uniform01(step_seed + np.uint64(n + 1) * _KEY_MIX)


@njit(cache=True)
def _order_key(order, step_seed, n, x, y):
    """The primary and secondary order keys of disc ``n`` in a step (ties: lower index).

    ``ORDER_RANDOM``: ``(_random_key(step_seed, n), 0)``.  ``ORDER_SWEEP``: ``(y_n, x_n)``,
    the current centre (x in [0, L) when periodic): bottom to top, discs at exactly
    the same height left to right, and at the same point (impossible without overlap)
    by index.
    """
    if order == ORDER_RANDOM:
        return _random_key(step_seed, n), 0.0
    return y[n], x[n]


@njit(cache=True)
def _precedes(key_a, second_a, item_a, key_b, second_b, item_b):
    """Lexicographic order of ``(key, second, item)`` triples."""
    if key_a != key_b:
        return key_a < key_b
    if second_a != second_b:
        return second_a < second_b
    return item_a < item_b


@njit(cache=True)
def _heap_swap(keys, seconds, items, i, j):
    keys[i], keys[j] = keys[j], keys[i]
    seconds[i], seconds[j] = seconds[j], seconds[i]
    items[i], items[j] = items[j], items[i]


@njit(cache=True)
def _heap_push(keys, seconds, items, size, key, second, item):
    i = size
    keys[i] = key
    seconds[i] = second
    items[i] = item
    while i > 0:
        parent = (i - 1) >> 1
        if not _precedes(keys[i], seconds[i], items[i], keys[parent], seconds[parent],
                         items[parent]):
            break
        _heap_swap(keys, seconds, items, parent, i)
        i = parent
    return size + 1


@njit(cache=True)
def _heap_pop(keys, seconds, items, size):
    key = keys[0]
    second = seconds[0]
    item = items[0]
    size -= 1
    keys[0] = keys[size]
    seconds[0] = seconds[size]
    items[0] = items[size]
    i = 0
    while True:
        left = 2 * i + 1
        if left >= size:
            break
        child = left
        if left + 1 < size and _precedes(keys[left + 1], seconds[left + 1], items[left + 1],
                                         keys[left], seconds[left], items[left]):
            child = left + 1
        if not _precedes(keys[child], seconds[child], items[child], keys[i], seconds[i],
                         items[i]):
            break
        _heap_swap(keys, seconds, items, child, i)
        i = child
    return key, second, item, size


@njit(cache=True)
def relax(hole_x, hole_y, x, y, cell, radius, width, periodic, delta, order, rng_state,
          mark, token, moved_once, moved_list, support_gap=CONTACT_TOL):
    """Relax the pile after the disc at ``(hole_x, hole_y)`` was taken away.

    Time proceeds in steps.  Within a step every disc is examined once, against
    the current configuration, in the order of the step, and moves at most once
    (:func:`try_move`).  ``order`` is ``ORDER_RANDOM`` (a fresh uniformly random
    order of all discs every step: random sequential update) or ``ORDER_SWEEP``
    (bottom to top: increasing ``y``, equal ``y`` by increasing ``x``, equal both by
    increasing index; the keys are taken from the centres when a disc enters the
    step's agenda, see :func:`_order_key`).  A disc's turn in the step is still to
    come when its key follows the key of the disc being examined.

    Each step starts by drawing its seed ``step_seed = next_u64(rng_state)`` (one
    draw per step, whatever the order); the random order keys
    (:func:`_random_key`) and the coin of a disc balanced on its support
    (:func:`balanced_rolls_right`) are counter-based functions of it.

    Only discs that can move are visited, so the cost grows with the avalanche
    and not with N, and the result is that of examining all N discs.  A disc can
    only move if something it touches changed: a move of disc ``n`` in a step
    puts its contacts before and after the move (:func:`touches`) on the
    agenda; those whose turn in this step's order is still to come are examined
    in this step, the others (and ``n`` itself) in the next.  The first step's
    agenda is the contacts of the removed disc.

    ``mark`` (int64, N) and ``token`` (a counter larger than every value in
    ``mark``) de-duplicate the agendas without clearing arrays; ``moved_once``
    (int64, N) marks the discs moved in this avalanche; ``moved_list``
    receives their indices.

    Returns
    -------
    (status, size, lifetime, distinct, token) : tuple of int
        ``size`` counts moves, ``lifetime`` counts steps with at least one move,
        ``distinct`` the discs that moved (the first ``distinct`` entries of
        ``moved_list``).
    """
    n_grains = x.shape[0]
    following = np.empty(n_grains, dtype=np.int64)
    near = np.empty(MAX_GATHER, dtype=np.int64)
    heap_keys = np.empty(n_grains, dtype=np.float64)
    heap_seconds = np.empty(n_grains, dtype=np.float64)
    heap_items = np.empty(n_grains, dtype=np.int64)
    token += 1
    avalanche_token = token
    agenda_gap = AGENDA_TOL + support_gap
    agenda_reach = 2.0 * radius + agenda_gap
    agenda_reach2 = agenda_reach * agenda_reach
    # One gather around a disc before its move must hold its supports (within
    # 2R + support_gap), the discs its move can meet (a fall by delta, or a roll that
    # pulls the centre in by up to support_gap and then follows an arc of delta:
    # within 2R + support_gap + delta) and its contacts after the move, whose centre
    # lies within support_gap + delta of the old one (2R + agenda_gap + support_gap
    # + delta): the 5 x 5 cells hold every disc within 2, the 7 x 7 every one within 3.
    half = 2 if agenda_reach + support_gap + delta < 2.0 else 3
    next_count = list_contacts(hole_x, hole_y, x, y, cell, radius, width, periodic,
                               following, 0, agenda_gap)
    size = 0
    lifetime = 0
    distinct = 0
    while next_count > 0:
        # Three marks per step: on this step's agenda, on the next step's, examined.
        in_agenda = token + 1
        in_next = token + 2
        examined = token + 3
        token += 3
        step_seed = next_u64(rng_state)
        heap_size = 0
        for i in range(next_count):
            k = following[i]
            mark[k] = in_agenda
            k_key, k_second = _order_key(order, step_seed, k, x, y)
            heap_size = _heap_push(heap_keys, heap_seconds, heap_items, heap_size, k_key,
                                   k_second, k)
        next_count = 0
        moved_this_step = False
        while heap_size > 0:
            key, second, n, heap_size = _heap_pop(heap_keys, heap_seconds, heap_items,
                                                  heap_size)
            mark[n] = examined
            x_old = x[n]
            y_old = y[n]
            count = gather(x_old, y_old, half, n, cell, width, periodic, near)
            moved, x_new, y_new = try_move_among(x_old, y_old, n, step_seed, near, count, x,
                                                 y, radius, width, periodic, delta,
                                                 support_gap)
            if not moved:
                continue
            lift(n, x, y, cell)
            if not place(n, x_new, y_new, x, y, cell):
                return ERROR_CELL_OCCUPIED, size, lifetime, distinct, token
            size += 1
            moved_this_step = True
            if moved_once[n] != avalanche_token:
                moved_once[n] = avalanche_token
                moved_list[distinct] = n
                distinct += 1
            mark[n] = in_next
            following[next_count] = n
            next_count += 1
            for i in range(count):
                k = near[i]
                if mark[k] == in_agenda or mark[k] == in_next:
                    continue
                if not (touches(k, x_old, y_old, x, y, agenda_reach2, width, periodic)
                        or touches(k, x_new, y_new, x, y, agenda_reach2, width, periodic)):
                    continue
                # A disc not yet examined whose turn is still to come is examined in
                # this step; one already examined, or whose turn has passed, in the next.
                if mark[k] != examined:
                    k_key, k_second = _order_key(order, step_seed, k, x, y)
                    if _precedes(key, second, n, k_key, k_second, k):
                        mark[k] = in_agenda
                        heap_size = _heap_push(heap_keys, heap_seconds, heap_items,
                                               heap_size, k_key, k_second, k)
                        continue
                mark[k] = in_next
                following[next_count] = k
                next_count += 1
        if moved_this_step:
            lifetime += 1
    return OK, size, lifetime, distinct, token


@njit(cache=True)
def all_supports(x, y, cell, radius, width, periodic, support_left, support_right,
                 support_gap=CONTACT_TOL):
    """:func:`find_supports` for every disc, into the two output arrays."""
    near = np.empty(MAX_GATHER, dtype=np.int64)
    for n in range(x.shape[0]):
        count = gather(x[n], y[n], 2, n, cell, width, periodic, near)
        left, right = supports_among(x[n], y[n], near, count, x, y, radius, width, periodic,
                                     support_gap)
        support_left[n] = left
        support_right[n] = right


@njit(cache=True)
def floor_grains(y, cell, radius):
    """Indices of the discs touching the floor, in column order (they all lie in row 0)."""
    width = cell.shape[1]
    out = np.empty(width, dtype=np.int64)
    count = 0
    for c in range(width):
        k = cell[0, c]
        if k >= 0 and y[k] <= radius + CONTACT_TOL:
            out[count] = k
            count += 1
    return out[:count]


@njit(cache=True)
def build_grid(x, y, cell):
    """Fill an empty grid (all -1) from the centres; returns the first clash or -1."""
    for n in range(x.shape[0]):
        if not place(n, x[n], y[n], x, y, cell):
            return n
    return -1


@njit(cache=True)
def movable_grains(x, y, cell, radius, width, periodic, delta, support_gap=CONTACT_TOL):
    """Indices of the discs that :func:`try_move` would move now (empty at rest)."""
    out = np.empty(x.shape[0], dtype=np.int64)
    count = 0
    for n in range(x.shape[0]):
        moved, _, _ = try_move(n, x, y, cell, radius, width, periodic, delta, support_gap)
        if moved:
            out[count] = n
            count += 1
    return out[:count]
