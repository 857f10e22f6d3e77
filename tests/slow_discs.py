"""Plain-Python versions of the disc rules, written independently of the kernels.

No grid: every disc is checked against every other.  The deposition's roll finds
its stop from the paper's two-contact formula (both roots ``g = +-1``) and a
tangent test for contacts that already touch, rather than the kernels' angular
intervals, so an agreement between the two is a check of the geometry as well as
of the grid search.  The avalanche (:func:`relax_all_discs`) examines every disc
in every step, by the rules of ``disc_rules``.  Slow: for tests on small packings
only.
"""

from __future__ import annotations

import math

import disc_rules
import numpy as np

FLOOR, WALL, NONE = -1, -2, -3
TOL = 1e-9


def _dx(a, b, width, periodic):
    d = a - b
    if periodic:
        d = (d + 0.5 * width) % width - 0.5 * width
    return d


def _fall(xn, yn, xs, ys, radius, width, periodic):
    best, hit = radius, FLOOR
    for k, (xk, yk) in enumerate(zip(xs, ys, strict=True)):
        if yk >= yn:
            continue
        dx = _dx(xk, xn, width, periodic)
        if abs(dx) >= 2 * radius:
            continue
        h = yk + math.sqrt(4 * radius**2 - dx * dx)
        if h > best:
            best, hit = h, k
    return min(best, yn), hit


def _angle_from(px, py, qx, qy):
    return math.atan2(qy - py, qx - px)


def _roll(xn, yn, pivot, direction, xs, ys, radius, width, periodic):
    """Roll until something stops it; returns (x, y, blocker)."""
    d2r = 2 * radius
    px, py = xs[pivot], ys[pivot]
    rel_x = _dx(xn, px, width, periodic)
    phi0 = _angle_from(0.0, 0.0, rel_x, yn - py)
    phi_end = 0.0 if direction > 0 else math.pi
    best_sweep, blocker = abs(phi0 - phi_end), NONE
    # Tangent of the motion: clockwise (direction +1) or anticlockwise around the pivot.
    tangent = (direction * math.sin(phi0), -direction * math.cos(phi0))
    for t, (xt, yt) in enumerate(zip(xs, ys, strict=True)):
        if t == pivot:
            continue
        tx = _dx(xt, px, width, periodic)
        ty = yt - py
        d = math.hypot(tx, ty)
        if d >= 2 * d2r or d == 0.0:
            continue
        gap = math.hypot(tx - rel_x, ty - (yn - py)) - d2r
        if gap <= TOL:
            # Already touching: blocked if the motion points into t.
            if tangent[0] * (tx - rel_x) + tangent[1] * (ty - (yn - py)) > 1e-12 and best_sweep > 0.0:
                best_sweep, blocker = 0.0, t
            continue
        root = math.sqrt(4 * radius**2 / d**2 - 0.25)
        for g in (1.0, -1.0):
            qx = 0.5 * tx + g * ty * root
            qy = 0.5 * ty - g * tx * root
            phi = _angle_from(0.0, 0.0, qx, qy)
            if phi < -0.5 * math.pi:
                phi += 2 * math.pi
            sweep = (phi0 - phi) if direction > 0 else (phi - phi0)
            if -1e-12 <= sweep < best_sweep and 0.0 <= phi <= math.pi:
                best_sweep, blocker = max(sweep, 0.0), t
    if not periodic:
        wall_x = (width - radius) if direction > 0 else radius
        c = (wall_x - px) / d2r
        if -1.0 <= c <= 1.0:
            phi_wall = math.acos(c)
            sweep = (phi0 - phi_wall) if direction > 0 else (phi_wall - phi0)
            if -1e-12 <= sweep < best_sweep:
                best_sweep, blocker = max(sweep, 0.0), WALL
    phi = phi0 - direction * best_sweep
    new_x = px + d2r * math.cos(phi)
    if periodic:
        new_x %= width
    new_y = py if (blocker == NONE) else py + d2r * math.sin(phi)
    return new_x, new_y, blocker


def supports(n, xs, ys, radius, width, periodic):
    """Supports by definition: the contact below the centre nearest the vertical, per side."""
    if ys[n] <= radius + TOL:
        return FLOOR, FLOOR
    best = {-1: (math.inf, NONE), 1: (math.inf, NONE)}
    for k in range(len(xs)):
        if k == n or ys[k] >= ys[n]:
            continue
        dx = _dx(xs[k], xs[n], width, periodic)
        if math.hypot(dx, ys[k] - ys[n]) > 2 * radius + TOL:
            continue
        side = -1 if dx <= 0 else 1
        if abs(dx) < best[side][0]:
            best[side] = (abs(dx), k)
    left, right = best[-1][1], best[1][1]
    if not periodic:
        if left == NONE and xs[n] - radius <= TOL:
            left = WALL
        if right == NONE and xs[n] + radius >= width - TOL:
            right = WALL
    return left, right


def deposit(x_release, radius, width, periodic):
    """Random ballistic deposition with restructuring, all pairs, in plain Python."""
    xs, ys, lefts, rights = [], [], [], []
    for x0 in x_release:
        xn, yn = float(x0), math.inf
        pivot = NONE
        rolls = 0
        while True:
            if pivot == NONE:
                yn, hit = _fall(xn, yn, xs, ys, radius, width, periodic)
                if hit == FLOOR:
                    yn, left, right = radius, FLOOR, FLOOR
                    break
                pivot = hit
            rolls += 1
            offset = _dx(xn, xs[pivot], width, periodic)
            direction = 1 if offset > 0 else -1
            if offset == 0.0 and disc_rules.deposition_rolls_right(float(x0), rolls):
                direction = 1
            x_roll, y_roll, blocker = _roll(xn, yn, pivot, direction, xs, ys, radius, width,
                                            periodic)
            if offset == 0.0 and (x_roll, y_roll) == (xn, yn):
                # Balanced and blocked that way at once: the other way.
                direction = -direction
                x_roll, y_roll, blocker = _roll(xn, yn, pivot, direction, xs, ys, radius,
                                                width, periodic)
            xn, yn = x_roll, y_roll
            if blocker == WALL:
                left, right = (pivot, WALL) if direction > 0 else (WALL, pivot)
                break
            if blocker >= 0:
                side = _dx(xs[blocker], xn, width, periodic)
                if side * direction > 0:
                    other = blocker if ys[blocker] < yn else NONE
                    left, right = (pivot, other) if direction > 0 else (other, pivot)
                    break
                pivot = blocker
                continue
            if yn <= radius + TOL:
                yn, left, right = radius, FLOOR, FLOOR
                break
            pivot = NONE
        xs.append(xn)
        ys.append(yn)
        left, right = supports(len(xs) - 1, xs, ys, radius, width, periodic)
        lefts.append(left)
        rights.append(right)
    return xs, ys, lefts, rights


def avalanche_move(n, x, y, present, radius, width, periodic, delta, support_gap,
                   step_seed, kernel_rounding=False, until_contact=False):
    """Where disc ``n`` goes in one update of an avalanche, or ``None`` if it stays.

    The rules of ``disc_rules`` (its module docstring): supports all pairs, a fall by
    at most ``delta`` to the first contact ``y_k + sqrt(4R^2 - dx^2)``, or a roll by at
    most ``theta = delta / 2R`` over the single support, which stops at the first
    point touching both the pivot and another disc (``disc_rules.disc_stop``), at a
    wall, or on the horizontal through the pivot; a disc already level with its
    single support (``disc_rules.LEVEL``) falls.  ``step_seed`` is the step's seed,
    for the coin of a balanced disc.

    ``until_contact`` lifts the roll's angle limit to a quarter turn (the rotation with
    cosine 0 and sine 1), which takes every roll over a single support to the horizontal
    through it unless a disc or the wall stops it first.

    ``kernel_rounding`` treats a disc the roll only grazes (``disc_rules.grazed``) like
    any other, as the kernels do: whether it stops the roll then rests on the sign
    rounding gives to the motion into it (``disc_rules.classify``).  Without it such
    discs are passed by, as the rules say.
    """
    left, right = disc_rules.supports_of(n, x, y, present, radius, width, periodic,
                                         support_gap)
    if left == FLOOR or (left != NONE and right != NONE and (left >= 0 or right >= 0)):
        return None
    single = left if left >= 0 else right
    level = (not kernel_rounding and (left < 0 or right < 0)
             and y[n] - y[single] < disc_rules.LEVEL)
    if (left < 0 and right < 0) or level:
        # No disc support, or one it sits level with: rolling has given way to falling.
        landing = disc_rules.fall_height(n, delta, x, y, present, radius, width, periodic)
        if landing <= radius + TOL:
            landing = radius
        return (x[n], landing) if landing < y[n] else None
    theta = delta / (2.0 * radius)
    turn = (0.0, 1.0) if until_contact else (math.cos(theta), math.sin(theta))
    if left >= 0:
        pivot, direction = left, 1
        if x[left] == x[n] and not disc_rules.balanced_rolls_right(step_seed, n):
            direction = -1
    else:
        pivot, direction = right, -1
    end = _roll_by(n, pivot, direction, turn, x, y, present, radius, width, periodic,
                   kernel_rounding)
    if end is None and x[pivot] == x[n]:
        end = _roll_by(n, pivot, -direction, turn, x, y, present, radius, width, periodic,
                       kernel_rounding)
    if end is None:
        return None
    x_new, y_new = end
    return x_new, (radius if y_new <= radius + TOL else y_new)


#: A roll's end lies at 2R from its pivot and from the disc that stopped it, up to the
#: rounding of the formulas it is computed from (~1e-15).
TWO_CONTACT = 1e-12


def _roll_by(n, pivot, direction, turn, x, y, present, radius, width, periodic,
             kernel_rounding):
    """End of a roll of ``n`` over ``pivot`` by at most the angle whose cosine and sine
    are ``turn``, or ``None``.

    The start is turned by that angle (a rotation; below the horizontal through
    the pivot it ends on it, at ``(x_r +- 2R, y_r)``), unless a disc or the wall
    stops it first: the stop of least ``disc_rules.progress``.
    """
    d2r = 2.0 * radius
    ux, uy = disc_rules.roll_start(n, pivot, x, y, radius, width, periodic)
    cos_theta, sin_theta = turn
    end_x = cos_theta * ux + direction * sin_theta * uy
    end_y = cos_theta * uy - direction * sin_theta * ux
    level = end_y < 0.0
    if level:
        end_x, end_y = direction * d2r, 0.0
    best = disc_rules.progress(end_x, end_y, ux, uy, direction)
    blocker = NONE
    for t in range(x.shape[0]):
        if t in (n, pivot) or not present[t]:
            continue
        if not kernel_rounding and disc_rules.grazed(pivot, t, x, y, radius, width, periodic):
            continue
        ahead, cx, cy = disc_rules.disc_stop(ux, uy,
                                             disc_rules.separation(x[pivot], x[t], width,
                                                                   periodic),
                                             y[t] - y[pivot], direction, radius)
        if ahead < best:
            best, end_x, end_y, blocker = ahead, cx, cy, t
    if not periodic:
        ahead, cx, cy = disc_rules.wall_stop(ux, uy, x[pivot], direction, radius, width)
        if ahead < best:
            best, end_x, end_y, blocker = ahead, cx, cy, WALL
    if blocker != NONE and best == 0.0:
        return None
    x_new = x[pivot] + end_x
    y_new = y[pivot] if (level and blocker == NONE) else y[pivot] + end_y
    if blocker >= 0:
        # The end is a two-contact point: at 2R from the pivot and from the blocker.
        for k in (pivot, blocker):
            distance = math.hypot(disc_rules.separation(x_new, x[k], width, periodic),
                                  y[k] - y_new)
            assert abs(distance - d2r) < TWO_CONTACT, (n, k, distance - d2r)
    if periodic:
        x_new = x_new % width + 0.0
        if x_new >= width:
            x_new = 0.0
    return x_new, y_new


def relax_all_discs(removed, x, y, radius, width, periodic, delta, support_gap, sweep_order,
                    seed, kernel_rounding=False, until_contact=False):
    """An avalanche with every disc examined in every step, in the step's order.

    This is the literal reading of the rule: each time step visits all discs (but
    ``removed``, already taken out) once, each against the current configuration, in
    a uniformly random order (``sweep_order`` false) or bottom to top (increasing y,
    then x, then index, from the centres at the start of the step), and the
    avalanche ends after a step in which nothing moved.  ``x`` and ``y`` are updated
    in place.  The step seeds are splitmix64 draws from the integer ``seed``
    (``disc_rules.next_step_seed``), the random order sorts the discs by
    ``disc_rules.random_order_key``.  The kernel visits only discs that can move; it
    must give the same configuration, size, lifetime and number of discs moved.
    ``kernel_rounding``, ``until_contact``: see :func:`avalanche_move`.

    Returns
    -------
    (size, lifetime, distinct) : tuple of int
    """
    present = np.ones(x.shape[0], dtype=bool)
    present[removed] = False
    discs = [n for n in range(x.shape[0]) if present[n]]
    state = seed
    size = lifetime = 0
    moved_discs = set()
    while True:
        state, step_seed = disc_rules.next_step_seed(state)
        if sweep_order:
            order = sorted(discs, key=lambda n: (y[n], x[n], n))
        else:
            order = sorted(discs, key=lambda n: (disc_rules.random_order_key(step_seed, n), n))
        moved_this_step = False
        for n in order:
            end = avalanche_move(n, x, y, present, radius, width, periodic, delta,
                                 support_gap, step_seed, kernel_rounding, until_contact)
            if end is not None:
                x[n], y[n] = end
                size += 1
                moved_discs.add(n)
                moved_this_step = True
        if not moved_this_step:
            return size, lifetime, len(moved_discs)
        lifetime += 1


#: Discs closer than ``2R + AGENDA_GAP + support_gap`` to a disc that moved are on the next
#: list (the kernels' agenda tolerance, ``relax``'s docstring).
AGENDA_GAP = 1e-6


def _cell_of(xk, yk, width):
    return int(math.floor(yk)), min(max(int(math.floor(xk)), 0), width - 1)


def scan_ordered_contacts(points, centre, half, reach, x, y, present, width, periodic,
                          skip=-1):
    """The discs within ``reach`` of any of ``points``, in the order the kernels scan the
    cells of the ``(2 half + 1)^2`` block around the cell of ``centre``: row by row from
    the bottom, left to right (column offsets -half..half, wrapped when periodic).

    All pairs: every present disc is measured; the block order only sorts them.  The
    block must hold them all (``half`` is the kernels' search half-width) and the bin be
    at least ``2 half + 1`` wide, so that each column offset is one column.
    """
    row, col = _cell_of(centre[0], centre[1], width)
    found = []
    for k in range(x.shape[0]):
        if k == skip or not present[k]:
            continue
        if not any(math.hypot(_dx(x[k], px, width, periodic), y[k] - py) <= reach
                   for px, py in points):
            continue
        k_row, k_col = _cell_of(x[k], y[k], width)
        offset = k_col - col
        if periodic:
            offset = (offset + half) % width - half
        assert abs(k_row - row) <= half and abs(offset) <= half, (k, "outside the block")
        found.append(((k_row - row, offset), k))
    return [k for _, k in sorted(found)]


def relax_queue(removed, hole, x, y, radius, width, periodic, delta, support_gap, seed,
                half=2, kernel_rounding=True):
    """The avalanche under the queue order, in plain Python (all pairs, no grid).

    The list of the first step is the contacts of the removed disc (at ``hole``) in the
    block order of :func:`scan_ordered_contacts`; each step examines its list in order,
    each disc against the current configuration (``avalanche_move``); a disc that moves
    is appended to the next list, then its contacts before and after the move in the
    block order around its old cell, except discs already on the next list and discs
    still waiting on this step's list.  ``half`` is the kernels' search half-width
    (``gather_half``).  Returns ``(size, lifetime, distinct, path)`` with ``path`` in
    cells; ``x``, ``y`` are updated in place.
    """
    present = np.ones(x.shape[0], dtype=bool)
    present[removed] = False
    reach = 2 * radius + AGENDA_GAP + support_gap
    current = scan_ordered_contacts([hole], hole, 2, reach, x, y, present, width, periodic)
    state = seed
    size = lifetime = 0
    path = 0.0
    moved_discs = set()
    while current:
        state, step_seed = disc_rules.next_step_seed(state)
        following = []
        waiting = set(current)
        moved_this_step = False
        for n in current:
            waiting.discard(n)
            end = avalanche_move(n, x, y, present, radius, width, periodic, delta,
                                 support_gap, step_seed, kernel_rounding)
            if end is None:
                continue
            old = (float(x[n]), float(y[n]))
            path += _path_of_move(n, old, end, x, y, present, radius, width, periodic,
                                  support_gap)
            contacts = scan_ordered_contacts([old, end], old, half, reach, x, y, present,
                                             width, periodic, skip=n)
            x[n], y[n] = end
            size += 1
            moved_discs.add(n)
            moved_this_step = True
            for k in [n, *contacts]:
                if k not in waiting and k not in following:
                    following.append(k)
        lifetime += moved_this_step
        current = following
    return size, lifetime, len(moved_discs), path


def relax_synchronous(removed, x, y, radius, width, periodic, delta, support_gap, seed,
                      kernel_rounding=True):
    """The avalanche under synchronous steps, literally, in plain Python.

    Every step examines every disc on the configuration at the start of the step
    (``avalanche_move`` on a frozen copy), then applies the moves in the order of
    ``disc_rules.random_order_key`` of the step's seed (ties by index), dropping a move
    whose end lies closer than ``2R - 1e-9`` to a disc already moved in this step; the
    avalanche ends after a step with no move.  Returns ``(size, lifetime, distinct,
    path)``; ``x``, ``y`` updated in place.
    """
    present = np.ones(x.shape[0], dtype=bool)
    present[removed] = False
    state = seed
    size = lifetime = 0
    path = 0.0
    moved_discs = set()
    closest = 2 * radius - TOL
    while True:
        state, step_seed = disc_rules.next_step_seed(state)
        x_start, y_start = x.copy(), y.copy()
        decided = {}
        for n in range(x.shape[0]):
            if present[n]:
                end = avalanche_move(n, x_start, y_start, present, radius, width, periodic,
                                     delta, support_gap, step_seed, kernel_rounding)
                if end is not None:
                    decided[n] = end
        if not decided:
            return size, lifetime, len(moved_discs), path
        moved_now = []
        for n in sorted(decided, key=lambda k: (disc_rules.random_order_key(step_seed, k), k)):
            end = decided[n]
            if any(math.hypot(_dx(x[k], end[0], width, periodic), y[k] - end[1]) < closest
                   for k in moved_now):
                continue
            path += _path_of_move(n, (x_start[n], y_start[n]), end, x_start, y_start, present,
                                  radius, width, periodic, support_gap)
            x[n], y[n] = end
            moved_now.append(n)
            moved_discs.add(n)
            size += 1
        lifetime += 1


def _path_of_move(n, old, end, x, y, present, radius, width, periodic, support_gap):
    """Length of the move of ``n`` from ``old`` to ``end`` (``x``, ``y`` as before it):
    the drop of a fall; for a roll over its single support, the pull onto the circle of
    radius 2R around it plus the arc, ``2R`` times the angle between the two radii."""
    left, right = disc_rules.supports_of(n, x, y, present, radius, width, periodic,
                                         support_gap)
    pivot = left if left >= 0 else right
    if pivot < 0:
        return old[1] - end[1]
    start = (_dx(old[0], x[pivot], width, periodic), old[1] - y[pivot])
    stop = (_dx(end[0], x[pivot], width, periodic), end[1] - y[pivot])
    angle = abs(math.atan2(stop[1], stop[0]) - math.atan2(start[1], start[0]))
    return max(0.0, math.hypot(*start) - 2 * radius) + 2 * radius * angle
