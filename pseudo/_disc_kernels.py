"""Numba kernels of the disc pseudo-dynamics (private; see :mod:`pseudo.discs`).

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
* :func:`roll`: how far a disc rolls over a pivot before it meets a disc or a wall
  (by angles, for deposition's long rolls; an avalanche's roll by at most theta is
  :func:`roll_by_theta_among`, the same motion by a precomputed rotation),

and :func:`try_move` combines them into one update (with the rule for a disc
balanced exactly on top of its support, which the paper does not treat).  Each finds
its candidate discs in the grid (:func:`gather`) and applies the rule in its
``*_among`` twin (:func:`supports_among`, :func:`fall_among`, :func:`roll_among`,
:func:`try_move_among`), which takes the candidates as a list.
:func:`try_move_among` is the one place to read the update rule.

:func:`deposit_one` (ballistic deposition with restructuring) is built from those.
:func:`relax_readings` relaxes an avalanche under every reading of the rules the paper
leaves open (the queue and synchronous orders, the support rule, the roll until
contact) and sums the path length; it calls :func:`try_move_among` for each examined
disc, and where :func:`relax` knows the reading (the random and sweep orders, the
support nearest the vertical, either roll) gives its bits; the engine uses
:func:`relax` there unless the path is recorded.
:func:`relax` (an avalanche in time steps) is the hot path: it applies the same
rule, with the same arithmetic, written out in its own body on the discs it
gathered once per examined disc, with scalar helpers (:func:`_blocking_sweep`,
:func:`_wall_sweep`) shared with :func:`roll_among`; its agenda (a bucket queue) is
written out there too.  No array is passed to a compiled function inside its loop:
each such call costs atomic reference-count updates, which took a sixth of the time.
:func:`relax_synchronous`, the hot path of the synchronous order, takes the rule from
:func:`_decide_move`, the same lines as a function inlined into it (inlined into
:func:`relax` it added reference counting that cost 8 % of the speed, so relax keeps
its own copy; their equality is tested through :func:`relax_readings`).  Both gather
from a copy of the cell grid with ghost columns (:func:`ghosted_grid`), without a branch
on a cell's content, which the branch predictor cannot guess.
It gathers only the discs within reach of a move (the cells and discs further away
cannot take part in any rule), and keeps the step's agenda in buckets of the order
key instead of a binary heap, whose sift-down was a fifth of the time; both leave
the bits unchanged.  Its equality with :func:`try_move` applied to every disc is
tested.

Every function here trusts its arguments; the public wrappers check them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from engine_api import SUPPORT_FLOOR, SUPPORT_NONE, SUPPORT_WALL
from pseudo._random import counter_uniform01, next_u64
from pseudo._subscript import at as _at

# The support codes of engine_api, under the short names the kernels use (numba reads
# them as compile-time constants).
FLOOR = SUPPORT_FLOOR
WALL = SUPPORT_WALL
NONE = SUPPORT_NONE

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
        # x lies within one width of the bin: the value of Python's ``xv % width``
        # without its fmod call (xv - width is exact there, xv + width is the rounded
        # sum the modulo returns too, and adding 0.0 turns -0.0 into 0.0 as it does).
        if xv < 0.0:
            xv += width
        elif xv >= width:
            xv -= width
        xv = xv + 0.0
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


#: Columns repeated on each side of the grid of :func:`ghosted_grid`: the widest block of
#: cells a kernel gathers from is 9 x 9 (:func:`gather_half`), four columns each side.
GHOST_COLUMNS = 4


@njit(cache=True)
def ghosted_grid(cell, width, periodic):
    """The cell grid with ``GHOST_COLUMNS`` columns added on each side, as int32.

    Column ``c + GHOST_COLUMNS`` of the result is column ``c`` of ``cell``; the ghost
    columns beyond each side hold the columns they stand for (``c mod width``) in a
    periodic bin and are empty (-1) beside walls.  The block of cells around any
    column is then a contiguous run of each row, with no wrap to decide per cell, and
    gives the cells :func:`neighbour_column` gives in the same order (the bin is at
    least 7 wide and a block reaches 4 columns out, so one wrap suffices there too).
    int32 halves the grid's share of the cache.  :func:`mirror_cell` keeps it equal
    to ``cell`` as discs move.

    The avalanche kernels gather from it without a branch on a cell's content: every
    cell's entry is written to the list and the count advanced by whether it holds a
    disc, then every such disc's separation is written and the count advanced by
    whether it lies within reach.  About half the cells are empty, at random to the
    branch predictor, and its misses cost more than the stores: 1.3x the moves per
    second of :func:`relax` at N = 3000 and 10^4 (the gather was 45 % of its time).
    (:func:`_block_occupants`, inlined into both kernels.  An earlier inlined gather
    taking the arrays, before the own cell was emptied and the rows unrolled, cost 15 %
    in reference counting; this one measured as fast as its lines written out in each
    kernel, 1.003-1.011x ``relax`` at N = 3000 and 10^4.)
    """
    rows = cell.shape[0]
    ghosted = np.empty((rows, width + 2 * GHOST_COLUMNS), dtype=np.int32)
    for r in range(rows):
        for j in range(width + 2 * GHOST_COLUMNS):
            c = j - GHOST_COLUMNS
            if c < 0 or c >= width:
                if not periodic:
                    ghosted[r, j] = -1
                    continue
                c = c % width
            ghosted[r, j] = cell[r, c]
    return ghosted


@njit(cache=True, inline="always")
def mirror_cell(cell, ghosted, r, c, width, periodic):
    """Copy cell ``(r, c)`` of ``cell`` to ``ghosted`` (:func:`ghosted_grid`), ghosts too."""
    value = cell[r, c]
    ghosted[r, c + GHOST_COLUMNS] = value
    if periodic:
        if c < GHOST_COLUMNS:
            ghosted[r, c + width + GHOST_COLUMNS] = value
        if c >= width - GHOST_COLUMNS:
            ghosted[r, c - width + GHOST_COLUMNS] = value


#: Support rules (see :func:`supports_among`).
SUPPORT_VERTICAL = 0
SUPPORT_LOWEST = 1


@njit(cache=True)
def find_supports(n, xn, yn, x, y, cell, radius, width, periodic, support_gap=CONTACT_TOL,
                  support_rule=SUPPORT_VERTICAL):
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
    return supports_among(xn, yn, near, count, x, y, radius, width, periodic, support_gap,
                          support_rule)


@njit(cache=True)
def supports_among(xn, yn, near, count, x, y, radius, width, periodic, support_gap,
                   support_rule=SUPPORT_VERTICAL):
    """:func:`find_supports` among the discs ``near[:count]`` (which must include every
    disc within ``2R + support_gap`` of ``(xn, yn)``; ties go to the earlier one).

    ``support_rule`` picks the support among the contacts below on one side:
    ``SUPPORT_VERTICAL`` (the default) the one of least horizontal offset,
    ``SUPPORT_LOWEST`` the one of lowest centre.  The paper names "the left and right
    supporting grains" without saying which, where a side has two.  The two rules pick
    the same disc whenever no two discs overlap and the gap is below ``(2 sqrt 2 - 2) R``
    (0.59 cells; the gap is at most 0.1): with ``a`` the offset of the contact nearer the
    vertical and ``b`` that of a lower one further out, ``b - a`` has both components
    non-negative and length at least 2R, so ``|b|^2 >= |a|^2 + 4R^2 >= 8R^2``, beyond the
    reach ``2R + gap``.
    """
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
        if support_rule == SUPPORT_LOWEST:
            if dx <= 0.0:
                if dy < left_offset:
                    left_offset = dy
                    left = k
            elif dy < right_offset:
                right_offset = dy
                right = k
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


@njit(cache=True, inline="always")
def _blocking_sweep(phi0, direction, ddx, ddy, diameter):
    """Angle a roll from ``phi0`` turns before it meets a disc at ``(ddx, ddy)`` from the
    pivot (``0`` when it touches it already and moves into it; ``inf`` if never).

    The arc of radius 2R around the pivot lies within 2R of that disc on the angles
    ``psi -+ alpha``, ``psi`` its direction and ``cos(alpha) = d / 4R``.
    """
    d = math.sqrt(ddx * ddx + ddy * ddy)
    if d >= 2.0 * diameter or d < 1e-12:
        return np.inf
    psi = math.atan2(ddy, ddx)
    # Keep psi in [-pi/2, 3pi/2) so that the blocked interval needs no wrapping on the
    # roll range [0, pi].
    if psi < -0.5 * math.pi:
        psi += 2.0 * math.pi
    alpha = math.acos(d / (2.0 * diameter))
    low = psi - alpha
    high = psi + alpha
    if direction > 0:
        if phi0 > high + ANGLE_TOL:
            return phi0 - high
        if phi0 >= low + ANGLE_TOL:
            return 0.0
        return np.inf
    if phi0 < low - ANGLE_TOL:
        return low - phi0
    if phi0 <= high - ANGLE_TOL:
        return 0.0
    return np.inf


@njit(cache=True, inline="always")
def _wall_sweep(phi0, direction, px, radius, width):
    """Angle a roll around a pivot at abscissa ``px`` turns before it meets a wall."""
    diameter = 2.0 * radius
    if direction > 0:
        reach = (width - radius - px) / diameter
        if reach < 1.0:
            phi_wall = math.acos(max(reach, -1.0))
            if phi_wall <= phi0 + ANGLE_TOL:
                return max(phi0 - phi_wall, 0.0)
        return np.inf
    reach = (radius - px) / diameter
    if reach > -1.0:
        phi_wall = math.acos(min(reach, 1.0))
        if phi_wall >= phi0 - ANGLE_TOL:
            return max(phi_wall - phi0, 0.0)
    return np.inf


@njit(cache=True, inline="always")
def _arc_ends(rel_x, rel_y, direction, cos_theta, sin_theta, diameter):
    """Ends of a roll by the angle theta around a pivot, as points relative to it.

    The roll starts from ``u``, the point of the circle of radius 2R around the pivot
    nearest the centre at ``(rel_x, rel_y)`` (the centre itself when it touches the
    pivot; pulled in when the support lies within the support gap), and turns
    clockwise (``direction = +1``, rightwards) or anticlockwise by theta, the
    rotation with the precomputed ``cos_theta``, ``sin_theta``: its free end ``e``.
    Where ``e`` would pass below the horizontal through the pivot, the roll ends
    on it, at ``(direction 2R, 0)`` (``level`` is then true).
    """
    scale = diameter / math.sqrt(rel_x * rel_x + rel_y * rel_y)
    ux = rel_x * scale
    uy = rel_y * scale
    ex = cos_theta * ux + direction * sin_theta * uy
    ey = cos_theta * uy - direction * sin_theta * ux
    level = ey < 0.0
    if level:
        ex = direction * diameter
        ey = 0.0
    return ux, uy, ex, ey, level


@njit(cache=True, inline="always")
def _progress(qx, qy, ux, uy, direction):
    """How far along a roll from ``u`` the point ``q`` of its circle lies:
    ``(2R)^2 sin(angle turned)``, increasing along the roll (arcs below pi/2)."""
    return direction * (qx * uy - qy * ux)


@njit(cache=True, inline="always")
def _disc_stop(ux, uy, qx, qy, direction, diameter):
    """Where a roll from ``u`` first touches the disc whose centre is ``q`` (both
    relative to the pivot), as ``(progress, x, y)``.

    The roll touches it where the circles of radius 2R around the pivot and around
    ``q`` meet, the paper's two-contact point

        q/2 + g perp(q) sqrt(4R^2/|q|^2 - 1/4),   perp(q) = (-q_y, q_x),

    with ``g = direction`` the root the roll reaches first.  A disc that touches
    ``u`` already (gap below ``CONTACT_TOL``) blocks the roll at once (progress 0)
    when the motion, along the tangent ``direction (u_y, -u_x)``, points into it, and
    not otherwise; one it overlaps blocks it at once.  ``progress`` is ``inf`` when
    the roll cannot meet the disc.
    """
    q2 = qx * qx + qy * qy
    four_d2 = 4.0 * diameter * diameter
    if q2 >= four_d2 or q2 < 1e-24:
        return np.inf, 0.0, 0.0
    sx = qx - ux
    sy = qy - uy
    s2 = sx * sx + sy * sy
    touch = diameter + CONTACT_TOL
    if s2 <= touch * touch:
        overlap = diameter - CONTACT_TOL
        if direction * (uy * sx - ux * sy) > 0.0 or s2 < overlap * overlap:
            return 0.0, ux, uy
        return np.inf, 0.0, 0.0
    h = math.sqrt(diameter * diameter / q2 - 0.25)
    cx = 0.5 * qx - direction * h * qy
    cy = 0.5 * qy + direction * h * qx
    if cx * ux + cy * uy <= 0.0:
        return np.inf, 0.0, 0.0
    progress = _progress(cx, cy, ux, uy, direction)
    if progress < 0.0:
        return np.inf, 0.0, 0.0
    return progress, cx, cy


@njit(cache=True, inline="always")
def _wall_stop(ux, uy, px, direction, radius, width, diameter):
    """Where a roll from ``u`` around a pivot at abscissa ``px`` meets the wall it
    moves towards (centre at ``x = L - R`` or ``x = R``), as ``(progress, x, y)``
    relative to the pivot; progress 0 if it is there already, ``inf`` if never."""
    wx = (width - radius - px) if direction > 0 else (radius - px)
    if wx * direction >= diameter:
        return np.inf, 0.0, 0.0
    wy = math.sqrt(max(diameter * diameter - wx * wx, 0.0))
    progress = _progress(wx, wy, ux, uy, direction)
    if progress <= 0.0:
        return 0.0, ux, uy
    return progress, wx, wy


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
        sweep = _blocking_sweep(phi0, direction, wrap_dx(x[t] - px, width, periodic),
                                y[t] - py, diameter)
        if sweep < best:
            best = sweep
            blocker = t
    if not periodic:
        sweep = _wall_sweep(phi0, direction, px, radius, width)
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
def roll_by_theta_among(xn, yn, pivot, direction, cos_theta, sin_theta, delta, near, count,
                        x, y, radius, width, periodic):
    """The avalanche roll of the disc at ``(xn, yn)`` over ``pivot`` by at most theta,
    among the candidate blockers ``near[:count]`` (ties go to the earlier one).

    The same motion as :func:`roll_among` with ``max_angle = theta``, computed
    without angles: the free end is a rotation by theta (:func:`_arc_ends`), a disc
    stops the roll at the two-contact point (:func:`_disc_stop`), a wall where the
    centre reaches it (:func:`_wall_stop`), and the first stop is the one of least
    :func:`_progress`.  Only discs within ``2R + pull + delta`` of ``(xn, yn)`` can
    stop it (the pull onto the circle is at most the support gap).

    Returns ``(x_new, y_new)``; the old centre when the roll is blocked at once.
    """
    diameter = 2.0 * radius
    px = x[pivot]
    py = y[pivot]
    rel_x = wrap_dx(xn - px, width, periodic)
    rel_y = yn - py
    ux, uy, ex, ey, level = _arc_ends(rel_x, rel_y, direction, cos_theta, sin_theta,
                                      diameter)
    pull = max(0.0, math.sqrt(rel_x * rel_x + rel_y * rel_y) - diameter)
    reach = diameter + pull + delta + CONTACT_TOL
    reach2 = reach * reach
    best = _progress(ex, ey, ux, uy, direction)
    stop_x = ex
    stop_y = ey
    stopped = False
    for i in range(count):
        t = near[i]
        if t == pivot:
            continue
        mover_dx = wrap_dx(x[t] - xn, width, periodic)
        mover_dy = y[t] - yn
        if mover_dx * mover_dx + mover_dy * mover_dy > reach2:
            continue
        progress, cx, cy = _disc_stop(ux, uy, wrap_dx(x[t] - px, width, periodic), y[t] - py,
                                      direction, diameter)
        if progress < best:
            best = progress
            stop_x = cx
            stop_y = cy
            stopped = True
    if not periodic:
        progress, cx, cy = _wall_stop(ux, uy, px, direction, radius, width, diameter)
        if progress < best:
            best = progress
            stop_x = cx
            stop_y = cy
            stopped = True
    if stopped and best == 0.0:
        return xn, yn
    x_new = wrap_x(px + stop_x, width, periodic)
    if level and not stopped:
        return x_new, py
    return x_new, py + stop_y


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


#: Roll rules (see :func:`try_move`).
ROLL_THETA = 0
ROLL_UNTIL_CONTACT = 1


@njit(cache=True)
def gather_half(radius, support_gap, delta, roll_mode):
    """Half-width of the block of cells an update of a disc must search.

    The discs a move can meet lie within ``2R + support_gap + delta`` of the disc (the
    5 x 5 cells hold every disc within 2, the 7 x 7 every one within 3).  A roll until
    contact (an arc of at most pi R, see :func:`try_move`) can meet any disc within
    ``2R + support_gap + pi R`` (3.74 cells at most): the 9 x 9 cells hold every disc
    within 4.  In a bin narrower than the block a disc is gathered twice, which changes
    nothing (ties go to the earlier entry, the agenda marks it once).
    """
    if roll_mode == ROLL_UNTIL_CONTACT:
        return 4
    return 2 if 2.0 * radius + support_gap + delta + CONTACT_TOL < 2.0 else 3


#: Most discs the 9 x 9 block of :func:`gather_half` can hold.
MAX_GATHER_WIDE = 81


@njit(cache=True)
def try_move(n, x, y, cell, radius, width, periodic, delta, support_gap=CONTACT_TOL,
             step_seed=0, support_rule=SUPPORT_VERTICAL, roll_mode=ROLL_THETA):
    """One pseudo-dynamics update of disc ``n`` (Manna and Khakhar 1998).

    With ``n_L``, ``n_R`` its supports (:func:`find_supports`, by ``support_rule``):
    (i) no disc support: it falls by at most ``delta``;
    (ii) ``n_L`` only: it rolls over ``n_L`` to the right by at most ``theta = delta/2R``;
    (iii) ``n_R`` only: it rolls over ``n_R`` to the left by at most ``theta``;
    (iv) two supports (discs or a wall), or the floor: it stays.  A wall alone does
    not hold a disc up: the disc slides down it, i.e. falls.

    ``roll_mode`` ``ROLL_THETA`` is the paper's roll (at most theta per step, the
    default); ``ROLL_UNTIL_CONTACT`` lets the roll of (ii), (iii) go on in the one step,
    as a deposition's roll does: until the disc touches another disc or a wall, or its
    centre reaches the horizontal through the pivot's centre (where rolling gives way to
    falling; on a floor pivot that puts it on the floor).  It is the theta roll
    (:func:`roll_by_theta_among`, the same stops and contact tolerance) with the angle
    limit raised to a quarter turn, which always reaches that horizontal.  The paper's
    theta is stated as a maximum per unit time; a roll until contact is the reading in
    which only the fall is slowed down.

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
    near = np.empty(MAX_GATHER_WIDE, dtype=np.int64)
    half = gather_half(radius, support_gap, delta, roll_mode)
    count = gather(x[n], y[n], half, n, cell, width, periodic, near)
    return try_move_among(x[n], y[n], n, np.uint64(step_seed), near, count, x, y, radius,
                          width, periodic, delta, support_gap, support_rule, roll_mode)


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
                   support_gap, support_rule=SUPPORT_VERTICAL, roll_mode=ROLL_THETA):
    """:func:`try_move` of disc ``n`` at ``(xn, yn)`` among the discs ``near[:count]``, which
    must include every disc within ``2R + support_gap + delta`` of it (within 5 for
    ``ROLL_UNTIL_CONTACT``, see :func:`gather_half`)."""
    left, right = supports_among(xn, yn, near, count, x, y, radius, width, periodic,
                                 support_gap, support_rule)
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
    if left_disc:
        pivot = left
        direction = 1
        if x[left] == xn and not balanced_rolls_right(step_seed, n):
            direction = -1
    else:
        pivot = right
        direction = -1
    if roll_mode == ROLL_UNTIL_CONTACT:
        # A single support's roll ends on the horizontal through it within a quarter turn
        # (the disc starts above that horizontal, on its side of the support, or on top),
        # so a rotation by pi/2 is a roll without an angle limit; the arc is at most
        # 2R pi/2 = pi R long.
        cos_theta = 0.0
        sin_theta = 1.0
        arc = math.pi * radius
    else:
        theta = delta / (2.0 * radius)
        cos_theta = math.cos(theta)
        sin_theta = math.sin(theta)
        arc = delta
    x_new, y_new = roll_by_theta_among(xn, yn, pivot, direction, cos_theta, sin_theta, arc,
                                       near, count, x, y, radius, width, periodic)
    if x_new == xn and y_new == yn and x[pivot] == xn:
        # Balanced and blocked that way: the other way.
        x_new, y_new = roll_by_theta_among(xn, yn, pivot, -direction, cos_theta, sin_theta,
                                           arc, near, count, x, y, radius, width, periodic)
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
#: The list order of :func:`relax_readings`, which :func:`relax` also runs.
ORDER_QUEUE = 2
#: The order only :func:`relax_readings` and :func:`relax_synchronous` know.
ORDER_SYNCHRONOUS = 3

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
    return _order_key_of(order, step_seed, n, x[n], y[n])


@njit(cache=True)
def _precedes(key_a, second_a, item_a, key_b, second_b, item_b):
    """Lexicographic order of ``(key, second, item)`` triples."""
    if key_a != key_b:
        return key_a < key_b
    if second_a != second_b:
        return second_a < second_b
    return item_a < item_b


@njit(cache=True, inline="always")
def _order_key_of(order, step_seed, n, xn, yn):
    """:func:`_order_key` of disc ``n`` at ``(xn, yn)`` (scalars only)."""
    if order == ORDER_RANDOM:
        return _random_key(step_seed, n), 0.0
    return yn, xn


@njit(cache=True)
def _gather_half_for(reach):
    """Half-width of the block of cells holding every disc within ``reach`` (< 4) of a
    centre: the 5 x 5 cells hold every disc within 2, the 7 x 7 within 3, the 9 x 9 within 4."""
    return 2 if reach < 2.0 else (3 if reach < 3.0 else 4)


@njit(cache=True, inline="always")
def _block_span(inside, half, reach):
    """The offsets ``(low, high)`` of the rows (or columns) of a block of ``2 half + 1``
    that come within ``reach`` of a centre at ``inside`` (in [0, 1)) of its own cell.

    Offset ``j < 0`` comes within reach when the cell's near edge does,
    ``inside - (j + 1) < reach``, so ``low = floor(inside - reach)``; offset ``j > 0``
    when ``j - inside < reach``, so ``high = ceil(inside + reach) - 1``; both clipped to
    the block.  The margin of 1e-12 keeps a cell whose edge lies at the reach up to
    rounding: the span may hold one cell too many there, never one too few, and a disc
    of a cell too many lies beyond the reach, which every gather filters by distance.
    (In closed form because the loops that stepped in from the block's edges cost 8 %
    of :func:`relax`'s speed.)
    """
    low = max(-half, min(0, int(math.floor(inside - reach - 1e-12))))
    high = min(half, max(0, int(math.ceil(inside + reach + 1e-12)) - 1))
    return low, high


@njit(cache=True)
def _move_reaches(radius, delta, support_gap, roll_mode):
    """The constants of :func:`_decide_move` for an avalanche: ``(support_reach2,
    cos_theta, sin_theta, roll_arc, fall_gather_reach, fall_half, roll_gather_reach,
    roll_half, regather_rolls)``.

    One gather around a disc before its move must hold its supports (within
    ``2R + support_gap``), the discs its move can meet (a fall by delta, or a roll that
    pulls the centre in by up to support_gap and then follows an arc of roll_arc:
    within ``2R + support_gap + roll_arc``) and its contacts after the move, whose centre
    lies within ``support_gap + roll_arc`` of the old one (``2R + agenda_gap + support_gap
    + roll_arc``), with room for rounding: the (2 half + 1)^2 cells hold every disc
    within half (the roll until contact needs half = 4: 2R + 2 gap + pi R < 3.9).
    A fall or a roll by theta moves by at most delta; a roll until contact goes
    further, so a disc that rolls under it is gathered a second time, wider.
    """
    diameter = 2.0 * radius
    if roll_mode == ROLL_UNTIL_CONTACT:
        # The roll of try_move_among without an angle limit: a quarter turn, an arc of
        # at most pi R.
        cos_theta = 0.0
        sin_theta = 1.0
        roll_arc = math.pi * radius
    else:
        theta = delta / diameter
        cos_theta = math.cos(theta)
        sin_theta = math.sin(theta)
        roll_arc = delta
    support_reach = diameter + support_gap
    agenda_reach = diameter + (AGENDA_TOL + support_gap)
    fall_gather_reach = agenda_reach + support_gap + delta + 1e-9
    roll_gather_reach = agenda_reach + support_gap + roll_arc + 1e-9
    return (support_reach * support_reach, cos_theta, sin_theta, roll_arc,
            fall_gather_reach, _gather_half_for(fall_gather_reach), roll_gather_reach,
            _gather_half_for(roll_gather_reach), roll_gather_reach > fall_gather_reach)


@njit(cache=True, inline="always")
def _block_occupants(ghosted, n, row, ghosted_col, col_low, col_high, row_low, row_high,
                     near):
    """The discs of the block of cells ``row + row_low .. row + row_high`` by
    ``ghosted_col + col_low .. ghosted_col + col_high`` of ``ghosted`` (:func:`ghosted_grid`)
    other than ``n`` (in the cell ``(row, ghosted_col)``), row by row from the bottom and
    left to right (the order ties are broken in), into ``near``; returns their number.

    Without a branch on a cell's content (why: :func:`ghosted_grid`): every cell's entry
    is written and the count advanced if it holds a disc, ``n``'s own cell emptied
    meanwhile and put back after.  Rows of 4 columns, the common width at the default
    radius and delta, are unrolled.
    """
    rows = ghosted.shape[0]
    occupied = 0
    own = ghosted[_at(row), _at(ghosted_col)]
    ghosted[_at(row), _at(ghosted_col)] = -1 if own == n else own
    first_col = ghosted_col + col_low
    block_width = col_high - col_low + 1
    for drow in range(row_low, row_high + 1):
        r = row + drow
        if r < 0 or r >= rows:
            continue
        if block_width == 4:
            k0 = ghosted[_at(r), _at(first_col)]
            k1 = ghosted[_at(r), _at(first_col + 1)]
            k2 = ghosted[_at(r), _at(first_col + 2)]
            k3 = ghosted[_at(r), _at(first_col + 3)]
            near[_at(occupied)] = k0
            occupied += k0 >= 0
            near[_at(occupied)] = k1
            occupied += k1 >= 0
            near[_at(occupied)] = k2
            occupied += k2 >= 0
            near[_at(occupied)] = k3
            occupied += k3 >= 0
        else:
            for dcol in range(block_width):
                k = ghosted[_at(r), _at(first_col + dcol)]
                near[_at(occupied)] = k
                occupied += k >= 0
    ghosted[_at(row), _at(ghosted_col)] = own
    return occupied


@njit(cache=True, inline="always")
def _decide_move(n, x_old, y_old, step_seed, x, y, ghosted, near, near_dx, near_dy, radius,
                 width, periodic, delta, rule):
    """The move of disc ``n`` at ``(x_old, y_old)`` by the rule of :func:`try_move_among`
    (the support nearest the vertical; the roll by ``cos_theta``, ``sin_theta`` over an
    arc of at most ``roll_arc``), written out on the discs it gathers, for
    :func:`relax_synchronous`: the lines of the rule in :func:`relax`, with a return for
    each ``continue`` there.  ``rule`` is :func:`_move_reaches`.

    Fills ``near[:count]`` with the discs within the gather reach and ``near_dx``,
    ``near_dy`` with their separations from the disc (minimum image).  Returns
    ``(count, x_new, y_new)``; the disc stays when ``(x_new, y_new)`` is its old centre.
    The discs are gathered from ``ghosted`` (:func:`ghosted_grid`).  Only the arrays are
    read; the grids are not touched.
    """
    (support_reach2, cos_theta, sin_theta, roll_arc, fall_gather_reach, fall_half,
     roll_gather_reach, roll_half, regather_rolls) = rule
    diameter = 2.0 * radius
    four_r2 = diameter * diameter
    x_new = x_old
    y_new = y_old
    if y_old <= radius + CONTACT_TOL:
        return 0, x_old, y_old  # on the floor
    gather_reach = fall_gather_reach
    half = fall_half
    for gather_pass in range(2):
        gather_reach2 = gather_reach * gather_reach
        # Gather the discs within gather_reach of it from the (2 half + 1)^2 cells
        # around it, row by row from the bottom, left to right (the order ties are
        # broken in), with their separations from it.
        col = cell_column(x_old, width)
        row = int(math.floor(y_old))
        col_low, col_high = _block_span(x_old - col, half, gather_reach)
        row_low, row_high = _block_span(y_old - row, half, gather_reach)
        occupied = _block_occupants(ghosted, n, row, col + GHOST_COLUMNS, col_low,
                                    col_high, row_low, row_high, near)
        count = 0
        for i in range(occupied):
            k = near[i]
            dx = wrap_dx(x[_at(k)] - x_old, width, periodic)
            dy = y[_at(k)] - y_old
            near[_at(count)] = k
            near_dx[_at(count)] = dx
            near_dy[_at(count)] = dy
            count += dx * dx + dy * dy <= gather_reach2

        # --- the rule of try_move_among, written out on the gathered discs ---
        left = NONE
        right = NONE
        left_offset = np.inf
        right_offset = np.inf
        for i in range(count):
            dy = near_dy[i]
            if dy >= 0.0:
                continue
            dx = near_dx[i]
            if dx * dx + dy * dy > support_reach2:
                continue
            if dx <= 0.0:
                if -dx < left_offset:
                    left_offset = -dx
                    left = near[i]
            elif dx < right_offset:
                right_offset = dx
                right = near[i]
        if not periodic:
            if left == NONE and x_old - radius <= CONTACT_TOL:
                left = WALL
            if right == NONE and x_old + radius >= width - CONTACT_TOL:
                right = WALL
        left_disc = left >= 0
        right_disc = right >= 0
        rolls = (left_disc or right_disc) and not (left != NONE and right != NONE)
        if not (rolls and regather_rolls and gather_pass == 0):
            break
        gather_reach = roll_gather_reach
        half = roll_half
    if left != NONE and right != NONE and (left_disc or right_disc):
        return count, x_old, y_old  # two supports
    if not left_disc and not right_disc:
        # (i) no disc support: fall by at most delta.
        best = y_old - delta
        if best <= radius:
            best = radius
        # Without a branch on which discs lie below and overlap its path (as likely
        # as not, so mispredicted): every contact height is taken, the others with a
        # zero root, and kept only where it counts (as in relax; 1.01x here at N = 10^4).
        for i in range(count):
            gap2 = four_r2 - near_dx[i] * near_dx[i]
            contact = y[_at(near[i])] + math.sqrt(max(gap2, 0.0))
            higher = (near_dy[i] < 0.0) & (gap2 > 0.0) & (contact > best)
            best = contact if higher else best
        if best > y_old:
            best = y_old
        y_new = best
        if y_new <= radius + CONTACT_TOL:
            y_new = radius
        if not y_new < y_old:
            return count, x_old, y_old
    else:
        # (ii), (iii) one disc support: roll over it by at most theta, away from
        # it; balanced exactly on it, to the side of the coin, then the other.
        if left_disc:
            pivot = left
            direction = 1
            if x[left] == x_old and not balanced_rolls_right(step_seed, n):
                direction = -1
        else:
            pivot = right
            direction = -1
        px = x[pivot]
        py = y[pivot]
        balanced = px == x_old
        rel_x = wrap_dx(x_old - px, width, periodic)
        rel_y = y_old - py
        pull = max(0.0, math.sqrt(rel_x * rel_x + rel_y * rel_y) - diameter)
        roll_reach = diameter + pull + roll_arc + CONTACT_TOL
        roll_reach2 = roll_reach * roll_reach
        for attempt in range(2 if balanced else 1):
            if attempt == 1:
                direction = -direction
            # roll_by_theta_among, written out.
            ux, uy, ex, ey, level = _arc_ends(rel_x, rel_y, direction, cos_theta,
                                              sin_theta, diameter)
            best = _progress(ex, ey, ux, uy, direction)
            stop_x = ex
            stop_y = ey
            stopped = False
            for i in range(count):
                t = near[i]
                if t == pivot:
                    continue
                if near_dx[i] * near_dx[i] + near_dy[i] * near_dy[i] > roll_reach2:
                    continue
                progress, cx, cy = _disc_stop(ux, uy,
                                              wrap_dx(x[t] - px, width, periodic),
                                              y[t] - py, direction, diameter)
                if progress < best:
                    best = progress
                    stop_x = cx
                    stop_y = cy
                    stopped = True
            if not periodic:
                progress, cx, cy = _wall_stop(ux, uy, px, direction, radius, width,
                                              diameter)
                if progress < best:
                    best = progress
                    stop_x = cx
                    stop_y = cy
                    stopped = True
            if stopped and best == 0.0:
                x_new = x_old  # blocked at once
                y_new = y_old
            else:
                x_new = wrap_x(px + stop_x, width, periodic)
                y_new = py if (level and not stopped) else py + stop_y
            if x_new != x_old or y_new != y_old:
                break
        if y_new <= radius + CONTACT_TOL:
            y_new = radius
    return count, x_new, y_new


@njit(cache=True)
def relax(hole_x, hole_y, x, y, cell, radius, width, periodic, delta, order, rng_state,
          mark, token, moved_once, moved_list, support_gap=CONTACT_TOL, roll_mode=ROLL_THETA):
    """Relax the pile after the disc at ``(hole_x, hole_y)`` was taken away.

    Time proceeds in steps.  Within a step every disc is examined once, against
    the current configuration, in the order of the step, and moves at most once
    by the rule of :func:`try_move` (with its ``roll_mode``, the paper's roll by theta
    or the roll until contact; the support rule nearest the vertical).  ``order`` is
    ``ORDER_RANDOM`` (a fresh
    uniformly random order of all discs every step: random sequential update) or
    ``ORDER_SWEEP`` (bottom to top: increasing ``y``, equal ``y`` by increasing
    ``x``, equal both by increasing index; the keys are taken from the centres when
    a disc enters the step's agenda, see :func:`_order_key`).  A disc's turn in the
    step is still to come when its key follows the key of the disc being examined.
    ``ORDER_QUEUE`` is the list order of :func:`relax_readings` (first found, first
    examined; every disc a move finds waits for the next step), with its bits.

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

    The body is :func:`try_move_among` (the rule) and the agenda written out in one
    function, with the same arithmetic in the same order, so that both give the same
    bits: every array is touched here and only scalars go down to the helpers
    (passing an array to a compiled function costs two atomic reference-count
    updates, which dominated the time when each rule was its own function).  The
    equality with the rule applied to all discs is tested (``tests/test_avalanches``).

    Two choices of the code, not of the rule, keep it fast.  The step's agenda is a
    bucket queue: the keys' range at the start of the step cut into about as many
    buckets as entries, each a linked list; the next disc is the least, by the strict
    total order :func:`_precedes`, of the first non-empty bucket, so the order is the
    order of the keys exactly, at O(1) a disc where a binary heap paid O(log n)
    unpredictable comparisons.  (A disc entering in mid-step follows the disc being
    examined, so it never lands in a bucket already passed.)  And a disc's gather keeps
    only the discs within ``2R + 2 support_gap + delta + AGENDA_TOL`` of it, from the
    cells that reach that far: the furthest a disc that can stop its move, support it
    or feel its move can lie (a fall meets a disc within ``2R + delta``; a roll pulls
    in by at most the support gap, then turns through an arc of delta; the contacts
    after the move are within the agenda reach of the new centre).  Every rule filters
    its candidates by a smaller distance, so the discs left out change nothing.  Under
    the roll until contact the roll's arc (up to pi R) takes the place of delta, so a
    disc found to roll is gathered again with that reach (up to the 9 x 9 cells).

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
    rows = cell.shape[0]
    diameter = 2.0 * radius
    four_r2 = diameter * diameter
    (support_reach2, cos_theta, sin_theta, roll_arc, fall_gather_reach, fall_half,
     roll_gather_reach, roll_half, regather_rolls) = _move_reaches(radius, delta, support_gap,
                                                                   roll_mode)
    following = np.empty(n_grains, dtype=np.int64)
    near = np.empty(MAX_GATHER_WIDE, dtype=np.int64)
    # Separations of the gathered discs from the examined one (minimum image).
    near_dx = np.empty(MAX_GATHER_WIDE, dtype=np.float64)
    near_dy = np.empty(MAX_GATHER_WIDE, dtype=np.float64)
    entry_keys = np.empty(n_grains, dtype=np.float64)
    entry_seconds = np.empty(n_grains, dtype=np.float64)
    entry_items = np.empty(n_grains, dtype=np.int64)
    entry_next = np.empty(n_grains, dtype=np.int64)
    bucket_head = np.empty(2 * n_grains + 2, dtype=np.int64)
    ghosted = ghosted_grid(cell, width, periodic)
    token += 1
    avalanche_token = token
    agenda_gap = AGENDA_TOL + support_gap
    agenda_reach = diameter + agenda_gap
    agenda_reach2 = agenda_reach * agenda_reach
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
        if order == ORDER_QUEUE:
            # The step's list in the order its discs were found; none joins it in
            # mid-step, so the entries are popped in turn (the bucket queue's names
            # are set only to be defined).
            for i in range(next_count):
                k = following[i]
                mark[k] = in_agenda
                entry_items[i] = k
            low_key = 0.0
            bucket_scale = 0.0
            last_bucket = 0
        else:
            # The step's agenda as a bucket queue: entries in linked lists, one per bucket
            # of the key's range, the buckets in key order; a pop takes the least entry of
            # the first non-empty bucket (by _precedes), so the order is exactly the
            # strict total order of _precedes.
            low_key = np.inf
            high_key = -np.inf
            for i in range(next_count):
                k = following[i]
                mark[k] = in_agenda
                k_key, k_second = _order_key_of(order, step_seed, k, x[k], y[k])
                entry_keys[i] = k_key
                entry_seconds[i] = k_second
                entry_items[i] = k
                if k_key < low_key:
                    low_key = k_key
                if k_key > high_key:
                    high_key = k_key
            buckets = 1
            while buckets < next_count:
                buckets *= 2
            bucket_scale = buckets / (high_key - low_key) if high_key > low_key else 0.0
            last_bucket = buckets - 1
            for b in range(buckets):
                bucket_head[b] = -1
            for i in range(next_count):
                position = (entry_keys[i] - low_key) * bucket_scale
                b = last_bucket if position >= last_bucket else int(position)
                entry_next[i] = bucket_head[b]
                bucket_head[b] = i
        entries = next_count
        queued = next_count
        current_bucket = 0
        next_count = 0
        moved_this_step = False
        while queued > 0:
            if order == ORDER_QUEUE:
                best_entry = entries - queued
                key = 0.0
                second = 0.0
            else:
                while bucket_head[_at(current_bucket)] < 0:
                    current_bucket += 1
                best_entry = bucket_head[_at(current_bucket)]
                best_before = -1
                before = best_entry
                e = entry_next[_at(best_entry)]
                while e >= 0:
                    if _precedes(entry_keys[_at(e)], entry_seconds[_at(e)],
                                 entry_items[_at(e)], entry_keys[_at(best_entry)],
                                 entry_seconds[_at(best_entry)], entry_items[_at(best_entry)]):
                        best_entry = e
                        best_before = before
                    before = e
                    e = entry_next[_at(e)]
                if best_before < 0:
                    bucket_head[_at(current_bucket)] = entry_next[_at(best_entry)]
                else:
                    entry_next[_at(best_before)] = entry_next[_at(best_entry)]
                key = entry_keys[_at(best_entry)]
                second = entry_seconds[_at(best_entry)]
            queued -= 1
            n = entry_items[_at(best_entry)]

            mark[_at(n)] = examined
            x_old = x[_at(n)]
            y_old = y[_at(n)]
            x_new = x_old
            y_new = y_old
            if y_old <= radius + CONTACT_TOL:
                continue  # on the floor
            gather_reach = fall_gather_reach
            half = fall_half
            for gather_pass in range(2):
                gather_reach2 = gather_reach * gather_reach
                # Gather the discs within gather_reach of it from the (2 half + 1)^2 cells
                # around it, row by row from the bottom, left to right (the order ties are
                # broken in), with their separations from it.
                col = cell_column(x_old, width)
                row = int(math.floor(y_old))
                col_low, col_high = _block_span(x_old - col, half, gather_reach)
                row_low, row_high = _block_span(y_old - row, half, gather_reach)
                # The discs of the block, then those within reach with their
                # separations (both without a branch on a cell's content).
                occupied = _block_occupants(ghosted, n, row, col + GHOST_COLUMNS, col_low,
                                            col_high, row_low, row_high, near)
                count = 0
                for i in range(occupied):
                    k = near[i]
                    dx = wrap_dx(x[_at(k)] - x_old, width, periodic)
                    dy = y[_at(k)] - y_old
                    near[_at(count)] = k
                    near_dx[_at(count)] = dx
                    near_dy[_at(count)] = dy
                    count += dx * dx + dy * dy <= gather_reach2

                # --- the rule of try_move_among, written out on the gathered discs ---
                left = NONE
                right = NONE
                left_offset = np.inf
                right_offset = np.inf
                for i in range(count):
                    dy = near_dy[i]
                    if dy >= 0.0:
                        continue
                    dx = near_dx[i]
                    if dx * dx + dy * dy > support_reach2:
                        continue
                    if dx <= 0.0:
                        if -dx < left_offset:
                            left_offset = -dx
                            left = near[i]
                    elif dx < right_offset:
                        right_offset = dx
                        right = near[i]
                if not periodic:
                    if left == NONE and x_old - radius <= CONTACT_TOL:
                        left = WALL
                    if right == NONE and x_old + radius >= width - CONTACT_TOL:
                        right = WALL
                left_disc = left >= 0
                right_disc = right >= 0
                rolls = (left_disc or right_disc) and not (left != NONE and right != NONE)
                if not (rolls and regather_rolls and gather_pass == 0):
                    break
                gather_reach = roll_gather_reach
                half = roll_half
            if left != NONE and right != NONE and (left_disc or right_disc):
                continue  # two supports
            if not left_disc and not right_disc:
                # (i) no disc support: fall by at most delta.
                best = y_old - delta
                if best <= radius:
                    best = radius
                # Without a branch on which discs lie below and overlap its path (as likely
                # as not, so mispredicted): every contact height is taken, the others with a
                # zero root, and kept only where it counts (1.03x at N = 10^4).
                for i in range(count):
                    gap2 = four_r2 - near_dx[i] * near_dx[i]
                    contact = y[_at(near[i])] + math.sqrt(max(gap2, 0.0))
                    higher = (near_dy[i] < 0.0) & (gap2 > 0.0) & (contact > best)
                    best = contact if higher else best
                if best > y_old:
                    best = y_old
                y_new = best
                if y_new <= radius + CONTACT_TOL:
                    y_new = radius
                if not y_new < y_old:
                    continue
            else:
                # (ii), (iii) one disc support: roll over it by at most theta, away from
                # it; balanced exactly on it, to the side of the coin, then the other.
                if left_disc:
                    pivot = left
                    direction = 1
                    if x[left] == x_old and not balanced_rolls_right(step_seed, n):
                        direction = -1
                else:
                    pivot = right
                    direction = -1
                px = x[pivot]
                py = y[pivot]
                balanced = px == x_old
                rel_x = wrap_dx(x_old - px, width, periodic)
                rel_y = y_old - py
                pull = max(0.0, math.sqrt(rel_x * rel_x + rel_y * rel_y) - diameter)
                roll_reach = diameter + pull + roll_arc + CONTACT_TOL
                roll_reach2 = roll_reach * roll_reach
                for attempt in range(2 if balanced else 1):
                    if attempt == 1:
                        direction = -direction
                    # roll_by_theta_among, written out.
                    ux, uy, ex, ey, level = _arc_ends(rel_x, rel_y, direction, cos_theta,
                                                      sin_theta, diameter)
                    best = _progress(ex, ey, ux, uy, direction)
                    stop_x = ex
                    stop_y = ey
                    stopped = False
                    for i in range(count):
                        t = near[i]
                        if t == pivot:
                            continue
                        if near_dx[i] * near_dx[i] + near_dy[i] * near_dy[i] > roll_reach2:
                            continue
                        progress, cx, cy = _disc_stop(ux, uy,
                                                      wrap_dx(x[t] - px, width, periodic),
                                                      y[t] - py, direction, diameter)
                        if progress < best:
                            best = progress
                            stop_x = cx
                            stop_y = cy
                            stopped = True
                    if not periodic:
                        progress, cx, cy = _wall_stop(ux, uy, px, direction, radius, width,
                                                      diameter)
                        if progress < best:
                            best = progress
                            stop_x = cx
                            stop_y = cy
                            stopped = True
                    if stopped and best == 0.0:
                        x_new = x_old  # blocked at once
                        y_new = y_old
                    else:
                        x_new = wrap_x(px + stop_x, width, periodic)
                        y_new = py if (level and not stopped) else py + stop_y
                    if x_new != x_old or y_new != y_old:
                        break
                if y_new <= radius + CONTACT_TOL:
                    y_new = radius
                if x_new == x_old and y_new == y_old:
                    continue
            # --- the move ---
            old_col = cell_column(x_old, width)
            old_row = int(math.floor(y_old))
            if cell[old_row, old_col] == n:
                cell[old_row, old_col] = -1
                mirror_cell(cell, ghosted, old_row, old_col, width, periodic)
            new_row = int(math.floor(y_new))
            new_col = cell_column(x_new, width)
            if new_row >= rows or (cell[new_row, new_col] >= 0
                                   and cell[new_row, new_col] != n):
                return ERROR_CELL_OCCUPIED, size, lifetime, distinct, token
            cell[new_row, new_col] = n
            mirror_cell(cell, ghosted, new_row, new_col, width, periodic)
            x[n] = x_new
            y[n] = y_new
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
                if mark[_at(k)] == in_agenda or mark[_at(k)] == in_next:
                    continue
                if near_dx[i] * near_dx[i] + near_dy[i] * near_dy[i] > agenda_reach2:
                    dx = wrap_dx(x[_at(k)] - x_new, width, periodic)
                    dy = y[_at(k)] - y_new
                    if dx * dx + dy * dy > agenda_reach2:
                        continue
                # A disc not yet examined whose turn is still to come is examined in
                # this step; one already examined, or whose turn has passed, in the next
                # (and in the queue order every disc found).
                if order != ORDER_QUEUE and mark[_at(k)] != examined:
                    k_key, k_second = _order_key_of(order, step_seed, k, x[_at(k)], y[_at(k)])
                    if _precedes(key, second, n, k_key, k_second, k):
                        mark[_at(k)] = in_agenda
                        position = (k_key - low_key) * bucket_scale
                        b = last_bucket if position >= last_bucket else int(position)
                        entry_keys[_at(entries)] = k_key
                        entry_seconds[_at(entries)] = k_second
                        entry_items[_at(entries)] = k
                        entry_next[_at(entries)] = bucket_head[_at(b)]
                        bucket_head[_at(b)] = entries
                        entries += 1
                        queued += 1
                        continue
                mark[_at(k)] = in_next
                following[_at(next_count)] = k
                next_count += 1
        if moved_this_step:
            lifetime += 1
    return OK, size, lifetime, distinct, token


@njit(cache=True, inline="always")
def _append_contacts(xc, yc, skip, x, y, cell, reach2, width, periodic, mark, in_next,
                     following, next_count):
    """:func:`list_contacts` of a point (reach ``sqrt(reach2)``) appended to
    ``following[next_count:]``, leaving out ``skip`` and the discs marked ``in_next``,
    which it marks; returns the new count (scalars and arrays, for inlining)."""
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
            if k < 0 or k == skip or mark[k] == in_next:
                continue
            dx = wrap_dx(x[k] - xc, width, periodic)
            dy = y[k] - yc
            if dx * dx + dy * dy > reach2:
                continue
            mark[k] = in_next
            following[next_count] = k
            next_count += 1
    return next_count


@njit(cache=True, inline="always")
def _scan_synchronous_move(n, x_old, y_old, x_new, y_new, x, y, ghosted, width, periodic,
                           moved_step, step_index, closest2, reach2, mark, in_next,
                           candidates):
    """One scan of the cells around both ends of a decided move of disc ``n`` when they
    lie in neighbouring cells (or one): whether a disc moved in this step (``moved_step``)
    lies closer than ``sqrt(closest2)`` to the end (then ``-2``: not free), else the
    number of discs within ``sqrt(reach2)`` of either end not marked ``in_next``, written
    to ``candidates`` (a disc may appear twice in a narrow periodic bin).  ``-1`` when
    the ends lie further apart; the caller then scans around each end.  The discs and
    distances are those of the 5 x 5 scans around each end, in one pass.  The cells are
    read from ``ghosted`` (:func:`ghosted_grid`), the discs in them listed first without
    a branch on a cell's content, in ``candidates``, which the scan then overwrites."""
    rows = ghosted.shape[0]
    row_old = int(math.floor(y_old))
    row_new = int(math.floor(y_new))
    col_old = cell_column(x_old, width)
    col_shift = cell_column(x_new, width) - col_old
    if periodic:
        if col_shift > width // 2:
            col_shift -= width
        elif col_shift < -(width // 2):
            col_shift += width
    if abs(row_new - row_old) > 1 or abs(col_shift) > 1:
        return -1
    occupied = 0
    ghosted_col = col_old + GHOST_COLUMNS
    for r in range(min(row_old, row_new) - 2, max(row_old, row_new) + 3):
        if r < 0 or r >= rows:
            continue
        for offset in range(min(0, col_shift) - 2, max(0, col_shift) + 3):
            k = ghosted[_at(r), _at(ghosted_col + offset)]
            candidates[_at(occupied)] = k
            occupied += (k >= 0) & (k != n)
    count = 0
    for i in range(occupied):
        k = candidates[i]
        dx = wrap_dx(x[_at(k)] - x_new, width, periodic)
        dy = y[_at(k)] - y_new
        distance2 = dx * dx + dy * dy
        if distance2 < closest2 and moved_step[_at(k)] == step_index:
            return -2
        if mark[_at(k)] == in_next:
            continue
        if distance2 > reach2:
            dx = wrap_dx(x[_at(k)] - x_old, width, periodic)
            dy = y[_at(k)] - y_old
            if dx * dx + dy * dy > reach2:
                continue
        candidates[_at(count)] = k
        count += 1
    return count


@njit(cache=True)
def sort_by_key_then_item(keys, items, count, spare_keys, spare_items):
    """Sort ``keys[:count]`` and ``items[:count]`` together by key, equal keys by item.

    A bottom-up merge sort through ``spare_keys``, ``spare_items`` (as long): the order
    of ``np.argsort(keys, kind="mergesort")`` after a sort by item, without the arrays
    those calls allocate at every step of :func:`relax_synchronous`.
    """
    source_keys, source_items = keys, items
    target_keys, target_items = spare_keys, spare_items
    run = 1
    while run < count:
        for start in range(0, count, 2 * run):
            middle = min(start + run, count)
            end = min(start + 2 * run, count)
            a = start
            b = middle
            for t in range(start, end):
                take_b = b < end and (a >= middle or source_keys[b] < source_keys[a]
                                      or (source_keys[b] == source_keys[a]
                                          and source_items[b] < source_items[a]))
                if take_b:
                    target_keys[t] = source_keys[b]
                    target_items[t] = source_items[b]
                    b += 1
                else:
                    target_keys[t] = source_keys[a]
                    target_items[t] = source_items[a]
                    a += 1
        source_keys, target_keys = target_keys, source_keys
        source_items, target_items = target_items, source_items
        run *= 2
    if source_keys is not keys:
        for t in range(count):
            keys[t] = source_keys[t]
            items[t] = source_items[t]


@njit(cache=True)
def relax_synchronous(hole_x, hole_y, x, y, cell, radius, width, periodic, delta, rng_state,
                      mark, token, moved_once, moved_list, support_gap=CONTACT_TOL,
                      roll_mode=ROLL_THETA):
    """:func:`relax_readings` under ``ORDER_SYNCHRONOUS`` with the support nearest the
    vertical (either roll), without the path: the same bits at the cost of :func:`relax`.

    A step decides the move of every disc on its list on the configuration at the start
    of the step (:func:`_decide_move`, the rule :func:`relax` writes out), then applies
    the moves in the order of the keys :func:`_random_key` of the step's seed, ties by
    index; a move is dropped when its end would come closer than ``2R - CONTACT_TOL`` to
    a disc already moved in the step (the disc stays and is on the next step's list).  A
    disc that moved puts itself and its contacts before and after the move
    (:func:`list_contacts`) on the next step's list.  Neither the decisions nor the order
    of application depend on the order of a list, only on the set of discs on it, so the
    lists are kept in any order.  Arguments and returns as :func:`relax` (no ``order``).
    """
    n_grains = x.shape[0]
    diameter = 2.0 * radius
    rule = _move_reaches(radius, delta, support_gap, roll_mode)
    near = np.empty(MAX_GATHER_WIDE, dtype=np.int64)
    near_dx = np.empty(MAX_GATHER_WIDE, dtype=np.float64)
    near_dy = np.empty(MAX_GATHER_WIDE, dtype=np.float64)
    current = np.empty(n_grains, dtype=np.int64)
    following = np.empty(n_grains, dtype=np.int64)
    decided = np.empty(n_grains, dtype=np.int64)
    decided_keys = np.empty(n_grains, dtype=np.float64)
    spare_items = np.empty(n_grains, dtype=np.int64)
    spare_keys = np.empty(n_grains, dtype=np.float64)
    # The decided end of each disc's move, by disc.
    target_x = np.empty(n_grains, dtype=np.float64)
    target_y = np.empty(n_grains, dtype=np.float64)
    moved_step = np.full(n_grains, -1, dtype=np.int64)
    # The discs of one scan around both ends of a move (6 x 6 cells at most).
    candidates = np.empty(36, dtype=np.int64)
    ghosted = ghosted_grid(cell, width, periodic)
    token += 1
    avalanche_token = token
    agenda_gap = AGENDA_TOL + support_gap
    agenda_reach = 2.0 * radius + agenda_gap
    agenda_reach2 = agenda_reach * agenda_reach
    closest = diameter - CONTACT_TOL
    closest2 = closest * closest
    rows = cell.shape[0]
    next_count = list_contacts(hole_x, hole_y, x, y, cell, radius, width, periodic,
                               following, 0, agenda_gap)
    size = 0
    lifetime = 0
    distinct = 0
    step_index = 0
    while next_count > 0:
        # The marks of relax_readings' steps (on this list, on the next, examined): only
        # "on the next" is read here.
        in_next = token + 2
        token += 3
        step_index += 1
        step_seed = next_u64(rng_state)
        count_now = next_count
        for i in range(count_now):
            current[i] = following[i]
        next_count = 0
        moved_this_step = False
        n_decided = 0
        for i in range(count_now):
            n = current[i]
            x_old = x[n]
            y_old = y[n]
            _, x_new, y_new = _decide_move(
                n, x_old, y_old, step_seed, x, y, ghosted, near, near_dx, near_dy, radius,
                width, periodic, delta, rule)
            if x_new == x_old and y_new == y_old:
                continue
            decided[n_decided] = n
            decided_keys[n_decided] = _random_key(step_seed, n)
            target_x[n] = x_new
            target_y[n] = y_new
            n_decided += 1
        # The order of application: random keys of the step, ties by index.
        sort_by_key_then_item(decided_keys, decided, n_decided, spare_keys, spare_items)
        for j in range(n_decided):
            n = decided[j]
            x_new = target_x[n]
            y_new = target_y[n]
            x_old = x[n]
            y_old = y[n]
            # Free unless a disc moved in this step lies closer than 2R - CONTACT_TOL to
            # the end (all such discs are in the 5 x 5 cells around it); the contacts of
            # both ends found in the same pass where the ends are neighbours.
            found = _scan_synchronous_move(n, x_old, y_old, x_new, y_new, x, y, ghosted,
                                           width, periodic, moved_step, step_index, closest2,
                                           agenda_reach2, mark, in_next, candidates)
            free = found != -2
            if found == -1:
                col = cell_column(x_new, width)
                row = int(math.floor(y_new))
                for drow in range(-2, 3):
                    r = row + drow
                    if r < 0 or r >= rows or not free:
                        continue
                    for dcol in range(-2, 3):
                        c = neighbour_column(col, dcol, width, periodic)
                        if c < 0:
                            continue
                        k = cell[r, c]
                        if k < 0 or k == n or moved_step[k] != step_index:
                            continue
                        dx = wrap_dx(x[k] - x_new, width, periodic)
                        dy = y[k] - y_new
                        if dx * dx + dy * dy < closest2:
                            free = False
                            break
            if not free:
                if mark[n] != in_next:
                    mark[n] = in_next
                    following[next_count] = n
                    next_count += 1
                continue
            if not _move_in_grid(n, x_old, y_old, x_new, y_new, x, y, cell, width):
                return ERROR_CELL_OCCUPIED, size, lifetime, distinct, token
            mirror_cell(cell, ghosted, int(math.floor(y_old)), cell_column(x_old, width), width,
                        periodic)
            mirror_cell(cell, ghosted, int(math.floor(y_new)), cell_column(x_new, width), width,
                        periodic)
            moved_step[n] = step_index
            size += 1
            moved_this_step = True
            if moved_once[n] != avalanche_token:
                moved_once[n] = avalanche_token
                moved_list[distinct] = n
                distinct += 1
            if mark[n] != in_next:
                mark[n] = in_next
                following[next_count] = n
                next_count += 1
            if found >= 0:
                for i in range(found):
                    k = candidates[i]
                    if mark[k] != in_next:
                        mark[k] = in_next
                        following[next_count] = k
                        next_count += 1
            else:
                next_count = _append_contacts(x_old, y_old, n, x, y, cell, agenda_reach2,
                                              width, periodic, mark, in_next, following,
                                              next_count)
                next_count = _append_contacts(x_new, y_new, n, x, y, cell, agenda_reach2,
                                              width, periodic, mark, in_next, following,
                                              next_count)
        if moved_this_step:
            lifetime += 1
    return OK, size, lifetime, distinct, token


@njit(cache=True, inline="always")
def _heap_push(heap_keys, heap_seconds, heap_items, heap_size, k_key, k_second, k):
    """Push ``(k_key, k_second, k)`` on the heap of :func:`relax`; returns the new size."""
    j = heap_size
    while j > 0:
        parent = (j - 1) >> 1
        if not _precedes(k_key, k_second, k, heap_keys[parent], heap_seconds[parent],
                         heap_items[parent]):
            break
        heap_keys[j] = heap_keys[parent]
        heap_seconds[j] = heap_seconds[parent]
        heap_items[j] = heap_items[parent]
        j = parent
    heap_keys[j] = k_key
    heap_seconds[j] = k_second
    heap_items[j] = k
    return heap_size + 1


@njit(cache=True, inline="always")
def _heap_pop(heap_keys, heap_seconds, heap_items, heap_size):
    """Pop the root of the heap of :func:`relax`: ``(key, second, item, new_size)``."""
    key = heap_keys[0]
    second = heap_seconds[0]
    item = heap_items[0]
    heap_size -= 1
    last_key = heap_keys[heap_size]
    last_second = heap_seconds[heap_size]
    last_item = heap_items[heap_size]
    j = 0
    while True:
        child = 2 * j + 1
        if child >= heap_size:
            break
        if child + 1 < heap_size and _precedes(
                heap_keys[child + 1], heap_seconds[child + 1], heap_items[child + 1],
                heap_keys[child], heap_seconds[child], heap_items[child]):
            child += 1
        if not _precedes(heap_keys[child], heap_seconds[child], heap_items[child],
                         last_key, last_second, last_item):
            break
        heap_keys[j] = heap_keys[child]
        heap_seconds[j] = heap_seconds[child]
        heap_items[j] = heap_items[child]
        j = child
    heap_keys[j] = last_key
    heap_seconds[j] = last_second
    heap_items[j] = last_item
    return key, second, item, heap_size


@njit(cache=True)
def move_length(x_old, y_old, x_new, y_new, pivot, x, y, radius, width, periodic):
    """Length of the path of one move from ``(x_old, y_old)`` to ``(x_new, y_new)``.

    A fall (``pivot`` ``NONE``) travels ``y_old - y_new``.  A roll over ``pivot`` first
    pulls the centre onto the circle of radius 2R around it (by at most the support gap)
    and then follows the arc: ``pull + 2R phi``, ``phi`` the angle turned.  A roll by the
    full theta travels ``delta`` (plus the pull).
    """
    if pivot < 0:
        return y_old - y_new
    diameter = 2.0 * radius
    rel_x = wrap_dx(x_old - x[pivot], width, periodic)
    rel_y = y_old - y[pivot]
    end_x = wrap_dx(x_new - x[pivot], width, periodic)
    end_y = y_new - y[pivot]
    distance = math.sqrt(rel_x * rel_x + rel_y * rel_y)
    turned = math.atan2(abs(rel_x * end_y - rel_y * end_x), rel_x * end_x + rel_y * end_y)
    return max(0.0, distance - diameter) + diameter * turned


@njit(cache=True)
def relax_readings(hole_x, hole_y, x, y, cell, radius, width, periodic, delta, order,
                   rng_state, mark, token, moved_once, moved_list, support_gap,
                   support_rule, roll_mode):
    """:func:`relax` for every reading of the rules, and the path length of the avalanche.

    The update of a disc is :func:`try_move_among` with ``support_rule`` and
    ``roll_mode``; ``order`` is one of:

    ``ORDER_RANDOM``, ``ORDER_SWEEP``
        as in :func:`relax` (with the default rules the two give the same bits);
    ``ORDER_QUEUE``
        an avalanche list, first in first out: the discs of a step are examined in the
        order of its list, each against the current configuration.  The first step's
        list is the contacts of the removed disc in the order of the cells of the 5 x 5
        block around its cell (row by row from the bottom, left to right; the order of
        :func:`list_contacts`).  When a disc moves, it and then its contacts before and
        after the move (in the order of the block of cells gathered around it, the same
        scan) are appended to the next step's list, except those already on it and
        those still waiting their turn in this step's list (they are examined after the
        move anyway); a disc is on a list at most once, at its first entry;
    ``ORDER_SYNCHRONOUS``
        every disc of the step's list is examined on the configuration at the start of
        the step; the moves found are then applied in the random order of
        :func:`_random_key` of the step's seed (ties by index), and a move is dropped
        when its end would overlap (closer than ``2R - CONTACT_TOL``) a disc already
        moved in this step.  A dropped disc stays where it was and is examined again in
        the next step; a disc that moved puts itself and its contacts before and after
        the move on the next step's list.  The paper's steps are "unit time", which
        reads as parallel; the drop is the simplest exclusion of two discs claiming one
        place.

    The lists hold exactly the discs that can move (as in :func:`relax`): a disc none of
    whose contacts moved since it was last examined is at rest.

    Returns
    -------
    (status, size, lifetime, distinct, token, path) : tuple
        As :func:`relax`, and ``path`` the summed :func:`move_length` of every move
        (cell units).
    """
    n_grains = x.shape[0]
    diameter = 2.0 * radius
    half = gather_half(radius, support_gap, delta, roll_mode)
    near = np.empty(MAX_GATHER_WIDE, dtype=np.int64)
    contacts = np.empty(MAX_GATHER, dtype=np.int64)
    current = np.empty(n_grains, dtype=np.int64)
    following = np.empty(n_grains, dtype=np.int64)
    heap_keys = np.empty(n_grains, dtype=np.float64)
    heap_seconds = np.empty(n_grains, dtype=np.float64)
    heap_items = np.empty(n_grains, dtype=np.int64)
    decided = np.empty(n_grains, dtype=np.int64)
    decided_x = np.empty(n_grains, dtype=np.float64)
    decided_y = np.empty(n_grains, dtype=np.float64)
    decided_length = np.empty(n_grains, dtype=np.float64)
    decided_keys = np.empty(n_grains, dtype=np.float64)
    moved_step = np.full(n_grains, -1, dtype=np.int64)
    token += 1
    avalanche_token = token
    agenda_gap = AGENDA_TOL + support_gap
    agenda_reach = diameter + agenda_gap
    agenda_reach2 = agenda_reach * agenda_reach
    closest = diameter - CONTACT_TOL
    closest2 = closest * closest
    next_count = list_contacts(hole_x, hole_y, x, y, cell, radius, width, periodic,
                               following, 0, agenda_gap)
    size = 0
    lifetime = 0
    distinct = 0
    path = 0.0
    step_index = 0
    while next_count > 0:
        in_agenda = token + 1
        in_next = token + 2
        examined = token + 3
        token += 3
        step_index += 1
        step_seed = next_u64(rng_state)
        count_now = next_count
        for i in range(count_now):
            current[i] = following[i]
            mark[following[i]] = in_agenda
        next_count = 0
        moved_this_step = False
        if order == ORDER_SYNCHRONOUS:
            n_decided = 0
            for i in range(count_now):
                n = current[i]
                mark[n] = examined
                count = gather(x[n], y[n], half, n, cell, width, periodic, near)
                moved, x_new, y_new = try_move_among(x[n], y[n], n, step_seed, near, count, x,
                                                     y, radius, width, periodic, delta,
                                                     support_gap, support_rule, roll_mode)
                if not moved:
                    continue
                left, right = supports_among(x[n], y[n], near, count, x, y, radius, width,
                                             periodic, support_gap, support_rule)
                pivot = left if left >= 0 else right
                decided[n_decided] = n
                decided_x[n_decided] = x_new
                decided_y[n_decided] = y_new
                decided_length[n_decided] = move_length(x[n], y[n], x_new, y_new, pivot, x, y,
                                                        radius, width, periodic)
                n_decided += 1
            # The order of application: random keys of the step, ties by index.
            by_index = np.argsort(decided[:n_decided], kind="mergesort")
            for j in range(n_decided):
                decided_keys[j] = _random_key(step_seed, decided[by_index[j]])
            sequence = by_index[np.argsort(decided_keys[:n_decided], kind="mergesort")]
            for j in sequence:
                n = decided[j]
                x_new = decided_x[j]
                y_new = decided_y[j]
                free = True
                count = gather(x_new, y_new, 2, n, cell, width, periodic, contacts)
                for i in range(count):
                    k = contacts[i]
                    if moved_step[k] != step_index:
                        continue
                    dx = wrap_dx(x[k] - x_new, width, periodic)
                    dy = y[k] - y_new
                    if dx * dx + dy * dy < closest2:
                        free = False
                        break
                if not free:
                    if mark[n] != in_next:
                        mark[n] = in_next
                        following[next_count] = n
                        next_count += 1
                    continue
                x_old = x[n]
                y_old = y[n]
                if not _move_in_grid(n, x_old, y_old, x_new, y_new, x, y, cell, width):
                    return ERROR_CELL_OCCUPIED, size, lifetime, distinct, token, path
                moved_step[n] = step_index
                size += 1
                path += decided_length[j]
                moved_this_step = True
                if moved_once[n] != avalanche_token:
                    moved_once[n] = avalanche_token
                    moved_list[distinct] = n
                    distinct += 1
                if mark[n] != in_next:
                    mark[n] = in_next
                    following[next_count] = n
                    next_count += 1
                for xc, yc in ((x_old, y_old), (x_new, y_new)):
                    count = list_contacts(xc, yc, x, y, cell, radius, width, periodic,
                                          contacts, 0, agenda_gap)
                    for i in range(count):
                        k = contacts[i]
                        if k != n and mark[k] != in_next:
                            mark[k] = in_next
                            following[next_count] = k
                            next_count += 1
            if moved_this_step:
                lifetime += 1
            continue

        heap_size = 0
        if order != ORDER_QUEUE:
            for i in range(count_now):
                k = current[i]
                k_key, k_second = _order_key_of(order, step_seed, k, x[k], y[k])
                heap_size = _heap_push(heap_keys, heap_seconds, heap_items, heap_size, k_key,
                                       k_second, k)
        position = 0
        while True:
            if order == ORDER_QUEUE:
                if position >= count_now:
                    break
                n = current[position]
                position += 1
                key = 0.0
                second = 0.0
            else:
                if heap_size == 0:
                    break
                key, second, n, heap_size = _heap_pop(heap_keys, heap_seconds, heap_items,
                                                      heap_size)
            mark[n] = examined
            x_old = x[n]
            y_old = y[n]
            count = gather(x_old, y_old, half, n, cell, width, periodic, near)
            moved, x_new, y_new = try_move_among(x_old, y_old, n, step_seed, near, count, x, y,
                                                 radius, width, periodic, delta, support_gap,
                                                 support_rule, roll_mode)
            if not moved:
                continue
            left, right = supports_among(x_old, y_old, near, count, x, y, radius, width,
                                         periodic, support_gap, support_rule)
            pivot = left if left >= 0 else right
            path += move_length(x_old, y_old, x_new, y_new, pivot, x, y, radius, width,
                                periodic)
            if not _move_in_grid(n, x_old, y_old, x_new, y_new, x, y, cell, width):
                return ERROR_CELL_OCCUPIED, size, lifetime, distinct, token, path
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
                dx = wrap_dx(x[k] - x_old, width, periodic)
                dy = y[k] - y_old
                if dx * dx + dy * dy > agenda_reach2:
                    dx = wrap_dx(x[k] - x_new, width, periodic)
                    dy = y[k] - y_new
                    if dx * dx + dy * dy > agenda_reach2:
                        continue
                if order != ORDER_QUEUE and mark[k] != examined:
                    k_key, k_second = _order_key_of(order, step_seed, k, x[k], y[k])
                    if _precedes(key, second, n, k_key, k_second, k):
                        mark[k] = in_agenda
                        heap_size = _heap_push(heap_keys, heap_seconds, heap_items, heap_size,
                                               k_key, k_second, k)
                        continue
                mark[k] = in_next
                following[next_count] = k
                next_count += 1
        if moved_this_step:
            lifetime += 1
    return OK, size, lifetime, distinct, token, path


@njit(cache=True, inline="always")
def _move_in_grid(n, x_old, y_old, x_new, y_new, x, y, cell, width):
    """Move disc ``n`` from its cell to the cell of ``(x_new, y_new)``; ``False`` (and
    nothing placed) if that cell holds another disc or lies above the grid."""
    old_col = cell_column(x_old, width)
    old_row = int(math.floor(y_old))
    if cell[old_row, old_col] == n:
        cell[old_row, old_col] = -1
    new_row = int(math.floor(y_new))
    new_col = cell_column(x_new, width)
    if new_row >= cell.shape[0] or (cell[new_row, new_col] >= 0
                                    and cell[new_row, new_col] != n):
        return False
    cell[new_row, new_col] = n
    x[n] = x_new
    y[n] = y_new
    return True


@njit(cache=True)
def all_supports(x, y, cell, radius, width, periodic, support_left, support_right,
                 support_gap=CONTACT_TOL, support_rule=SUPPORT_VERTICAL):
    """:func:`find_supports` for every disc, into the two output arrays."""
    near = np.empty(MAX_GATHER, dtype=np.int64)
    for n in range(x.shape[0]):
        count = gather(x[n], y[n], 2, n, cell, width, periodic, near)
        left, right = supports_among(x[n], y[n], near, count, x, y, radius, width, periodic,
                                     support_gap, support_rule)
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
def movable_grains(x, y, cell, radius, width, periodic, delta, support_gap=CONTACT_TOL,
                   support_rule=SUPPORT_VERTICAL, roll_mode=ROLL_THETA):
    """Indices of the discs that :func:`try_move` would move now (empty at rest)."""
    out = np.empty(x.shape[0], dtype=np.int64)
    count = 0
    for n in range(x.shape[0]):
        moved, _, _ = try_move(n, x, y, cell, radius, width, periodic, delta, support_gap, 0,
                               support_rule, roll_mode)
        if moved:
            out[count] = n
            count += 1
    return out[:count]
