"""Numba kernels of the lattice automata A and B (Manna and Khakhar 1998, second half).

The public wrapper is :class:`pseudo.lattice.LatticePile`; these functions
trust their arguments (shapes, dtypes and ranges are checked there).

Lattice
-------
``grid[y, x]`` (int32, shape (H, L)) holds the index of the grain on site
``(x, y)`` or ``VACANT``.  ``x`` is periodic with period ``L``; row ``y = 0``
lies on the sticky floor; sites below the floor (``y = -1``) count as
occupied (the floor is solid) and sites above the top row ``H - 1`` count as
vacant.  ``gx``, ``gy`` (int64, shape (N,)) are the site of each grain.
``heights`` (int64, shape (L,)) is the height of each column, one more than
its highest occupied row (0 for an empty column), and ``row_count`` (int64,
shape (H,)) the number of grains in each row; the avalanche kernels keep both
up to date move by move, so that a re-deposited grain finds the top of its
columns, and the bulk packing fraction is read, in O(H + L) instead of O(N).

Speed
-----
The move loop calls no compiled function that takes an array (each such call
costs atomic reference-count updates of every array it is given, more than a
move): the rules, the candidate lists and the random draws are inlined, and
the splitmix64 state is held in a local integer for the whole avalanche.
The sequential orders (random, queue, sweeps) run ``_relax_sequential``, which
lists candidates by site and keeps its bookkeeping per site, so that a move
touches memory near its site only, and lists neighbours without branches;
``_relax_steps`` is the per-grain loop it replaced (the parallel order still
runs it, and the tests compare the two).

A grain at ``C = (i, j)`` sees the seven sites of the paper's Fig. 3::

    LU(i-1, j+1)             RU(i+1, j+1)
    L (i-1, j  )   C(i, j)   R (i+1, j  )
    LD(i-1, j-1)   D(i, j-1) RD(i+1, j-1)

Rules, as printed in the paper
------------------------------
Fall to ``D`` (only when ``D`` is vacant):

* model A: (i) ``LD, L, LU`` vacant, or (ii) ``RD, R, RU`` vacant, or
  (iii) ``LD`` and ``RD`` vacant;
* model B: (i) ``LD, L`` vacant, or (ii) ``RD, R`` vacant, or
  (iii) ``LD`` and ``RD`` vacant.

Otherwise a grain over a vacant ``D`` stays: in model A it can be held by
two diagonally opposite occupied sites, which is how arches form.

Roll (only when ``D`` is occupied), both models: to ``LD`` if ``LD, L``
vacant and one of ``RD, R`` occupied; to ``RD`` if ``RD, R`` vacant and one
of ``LD, L`` occupied; to ``LD`` or ``RD`` with probability 1/2 each if all
four of ``LD, L, RD, R`` are vacant.  A floor grain never moves (its ``D``
and ``LD``/``RD`` are the floor).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from pseudo._random import _GOLDEN, _S11, _TWO_POW_M53, mix64, uniform01, uniform_index
from pseudo._subscript import at as _at

VACANT = -1

# Move codes returned by ``decide``.
STAY = 0
FALL = 1
ROLL_LEFT = 2
ROLL_RIGHT = 3

# Model codes.
MODEL_A = 0
MODEL_B = 1

# Update orders inside one time step of an avalanche.
ORDER_RANDOM = 0  # random sequential: candidates shuffled, each sees the current lattice
ORDER_SWEEP = 1  # fixed sequential sweep: bottom row first, left to right within a row
ORDER_PARALLEL = 2  # synchronous: all decide on the lattice at the start of the step
ORDER_SWEEP_DOWN = 3  # fixed sequential sweep: top row first, left to right within a row
ORDER_QUEUE = 4  # sequential in the order the candidates were found (first found, first examined)

# Which grains a time step examines.
SCOPE_NEIGHBOURS = 0  # only the grains next to a change made in the previous step
SCOPE_ALL = 1  # every grain, as a sweep over the whole lattice (emulated, see _relax_steps_all)

# Deposition rules.
DEPOSIT_RESTRUCTURING = 0  # fall while D is vacant, then roll down the steepest descent
DEPOSIT_MODEL = 1  # the deposited grain moves by the fall and roll rules of a model

# Removal rules.
REMOVE_FLOOR = 0  # a uniformly random occupied bottom-row site
REMOVE_COLUMN = 1  # the lowest grain of a uniformly random non-empty column


@njit(cache=True, inline="always")
def _occupied(grid, x, y):
    """Occupation of site (x, y); x already wrapped, y may be -1 (floor) or H (air)."""
    if y < 0:
        return True
    if y >= grid.shape[0]:
        return False
    return grid[y, x] != VACANT


@njit(cache=True)
def _rule(model, d, ld, left, lu, rd, right, ru):
    """The rule table: the move of a grain above the floor from the occupation of its
    neighbours (``-1``: the symmetric roll, a fair coin).  ``lu`` and ``ru`` are read
    only by model A over a vacant ``D``.

    Takes no array, so the move loops call it at no reference-counting cost.
    """
    if not d:
        if model == MODEL_A:
            if not ld and not left and not lu:
                return FALL
            if not rd and not right and not ru:
                return FALL
        elif (not ld and not left) or (not rd and not right):
            return FALL
        if not ld and not rd:
            return FALL
        return STAY
    left_free = not ld and not left
    right_free = not rd and not right
    if left_free:
        return -1 if right_free else ROLL_LEFT
    if right_free:
        return ROLL_RIGHT
    return STAY


@njit(cache=True)
def _site_code(grid, x, y, model, height, width):
    """``move_code`` of a grain at (x, y), ``0 <= y < height``.

    The move loops do not call this (it takes the grid): they read the seven
    sites themselves, in these lines, and call ``_rule``.
    """
    if y == 0:
        return STAY
    xl = x - 1 if x > 0 else width - 1
    xr = x + 1 if x < width - 1 else 0
    below = y - 1
    up = y + 1
    d = grid[below, x] != VACANT
    arch = not d and model == MODEL_A and up < height
    return _rule(model, d, grid[below, xl] != VACANT, grid[y, xl] != VACANT,
                 arch and grid[up, xl] != VACANT, grid[below, xr] != VACANT,
                 grid[y, xr] != VACANT, arch and grid[up, xr] != VACANT)


@njit(cache=True, inline="always")
def _uniform(seed):
    """``uniform01`` on a splitmix64 state held in a local: (new state, uniform on [0, 1))."""
    seed = seed + _GOLDEN
    return seed, float(mix64(seed) >> _S11) * _TWO_POW_M53


@njit(cache=True)
def move_code(grid, x, y, model):
    """The move the rules allow a grain at (x, y), with a random roll left undecided.

    Returns ``STAY``, ``FALL``, ``ROLL_LEFT``, ``ROLL_RIGHT`` or ``-1`` for the
    symmetric case (all of ``LD, L, RD, R`` vacant over an occupied ``D``),
    where the rules toss a fair coin.
    """
    return _site_code(grid, x, y, model, grid.shape[0], grid.shape[1])


@njit(cache=True)
def decide(grid, x, y, model, state):
    """``move_code`` with the fair coin of the symmetric roll tossed from ``state``."""
    code = move_code(grid, x, y, model)
    if code == -1:
        return ROLL_LEFT if uniform01(state) < 0.5 else ROLL_RIGHT
    return code


@njit(cache=True)
def _deposition_code(grid, x, y):
    """Ballistic deposition with restructuring: fall while D is vacant, else roll down.

    Same roll rules as the automata (a grain on an occupied ``D`` rolls to a
    side whose ``L``/``LD`` pair is vacant, a fair coin if both are), but a
    grain over a vacant ``D`` always falls: a lone grain moving over the
    surface competes with no other grain, so nothing can hold it over a hole
    (the paper: "no big arch exists" in the initial pattern).
    """
    if y == 0:
        return STAY
    if not _occupied(grid, x, y - 1):
        return FALL
    code = move_code(grid, x, y, MODEL_B)  # D is occupied: only the shared roll rules apply
    return code


@njit(cache=True)
def target_site(x, y, code, width):
    """Site reached by move ``code`` from (x, y)."""
    if code == FALL:
        return x, y - 1
    if code == ROLL_LEFT:
        return (x - 1 if x > 0 else width - 1), y - 1
    return (x + 1 if x < width - 1 else 0), y - 1


@njit(cache=True)
def deposit_grain(grid, gx, gy, heights, row_count, grain, column, model, rule, state):
    """Drop ``grain`` down ``column`` from above the pile and let it come to rest.

    ``DEPOSIT_RESTRUCTURING``: the grain enters at the first site above the
    highest occupied site of the column (it falls vertically until the site
    directly below is occupied or is the floor), then follows
    ``_deposition_code`` with every other grain fixed until it stays.

    ``DEPOSIT_MODEL``: the grain enters at the lowest row above every grain of
    its column and both neighbouring columns (higher up all seven neighbours
    are vacant, so it would fall there under any rule), then moves by the
    fall and roll rules of ``model`` until it stays; it can be held over a
    vacant site on the way down.

    The top of each column is read from ``heights``, and ``heights`` and
    ``row_count`` are updated for the grain's resting site.

    Returns the number of moves it made after landing, or -1 if the column is
    full to the top row (the caller grows the grid before depositing, so this
    does not happen).
    """
    height = grid.shape[0]
    width = grid.shape[1]
    # Restructuring: falls until the site directly below is occupied.  Model
    # rules: enters above its own and both neighbouring columns.
    y = heights[column]
    if rule != DEPOSIT_RESTRUCTURING:
        y = max(y, heights[column - 1 if column > 0 else width - 1],
                heights[column + 1 if column < width - 1 else 0])
    if y >= height - 1:
        return -1
    x = column
    moves = 0
    while True:
        if rule == DEPOSIT_RESTRUCTURING:
            code = _deposition_code(grid, x, y)
            if code == -1:
                code = ROLL_LEFT if uniform01(state) < 0.5 else ROLL_RIGHT
        else:
            code = decide(grid, x, y, model, state)
        if code == STAY:
            break
        x, y = target_site(x, y, code, width)
        moves += 1
    grid[y, x] = grain
    gx[grain] = x
    gy[grain] = y
    _occupy(heights, row_count, x, y)
    return moves


@njit(cache=True)
def deposit_all(grid, gx, gy, heights, row_count, model, rule, state):
    """Deposit grains ``0 .. N-1`` one after another at uniformly random columns.

    ``model`` is the model whose rules a ``DEPOSIT_MODEL`` deposition follows.
    """
    width = grid.shape[1]
    for grain in range(gx.shape[0]):
        column = uniform_index(state, width)
        if deposit_grain(grid, gx, gy, heights, row_count, grain, column, model, rule,
                         state) < 0:
            return grain
    return gx.shape[0]


@njit(cache=True, inline="always")
def _vacate(grid, heights, row_count, x, y):
    """Book the site (x, y) just vacated: its row count, and its column's height
    if it was the column's top (then the new top is found below it)."""
    row_count[y] -= 1
    if heights[x] == y + 1:
        top = y
        while top > 0 and grid[top - 1, x] == VACANT:
            top -= 1
        heights[x] = top


@njit(cache=True, inline="always")
def _occupy(heights, row_count, x, y):
    """Book the site (x, y) just occupied."""
    row_count[y] += 1
    if heights[x] <= y:
        heights[x] = y + 1


@njit(cache=True, inline="always")
def _enlist_hole(grid, hole_x, hole_y, queued, stamp, queue):
    """First candidates: every grain with the vacated site among its seven neighbours
    (``_VACATED_DX``, ``_VACATED_DY``, in that order); returns their number."""
    height = grid.shape[0]
    width = grid.shape[1]
    count = 0
    for m in range(7):
        x = hole_x + _VACATED_DX[m]
        x = x + width if x < 0 else (x - width if x >= width else x)
        y = hole_y + _VACATED_DY[m]
        if 0 <= y < height:
            grain = grid[y, x]
            if grain != VACANT and queued[grain] != stamp:
                queued[grain] = stamp
                queue[count] = grain
                count += 1
    return count


@njit(cache=True)
def relax(grid, gx, gy, heights, row_count, model, order, scope, hole_x, hole_y, state, work,
          times, stamps, moved, marks):
    """Relax the lattice after site (hole_x, hole_y) was vacated; return the avalanche.

    Time steps: the candidates of a step are the grains next to a change
    made in the previous step (the first step: next to the hole).  Each
    candidate is examined once per step and moves at most once:

    * ``ORDER_RANDOM``: candidates in a fresh random order, each against the
      current lattice (moves earlier in the step are seen);
    * ``ORDER_SWEEP`` / ``ORDER_SWEEP_DOWN``: the same, in a fixed raster
      order, bottom (top) row first and left to right within a row;
    * ``ORDER_QUEUE``: the same, in the order the candidates were found (a
      moved grain first, then the grain above its new site, then the grains
      around its old site: above, above-left, above-right, left, right,
      below-left, below-right), with no randomness in the order;
    * ``ORDER_PARALLEL``: every candidate decides against the lattice at the
      start of the step; two grains aiming at one vacant site are resolved by
      a uniformly random winner, the losers stay and are candidates again.

    ``scope`` says which grains a step examines.  ``SCOPE_NEIGHBOURS``: the
    candidates of a step are the grains next to a change made in the
    previous step; a grain made unstable during a step waits for the next
    one.  ``SCOPE_ALL``: the step is a sweep over every grain of the lattice,
    so a grain made unstable during the step is examined in the same step
    if its turn comes later (see ``_relax_steps_all``; for the parallel
    update the two scopes are the same dynamics).

    Parameters
    ----------
    heights, row_count : int64 arrays, shapes (L,) and (H,)
        Column heights and grains per row (see the module docstring), kept
        up to date.
    work : int64 array, shape (9, N + 1)
        Scratch: current and next candidate lists, per-grain step stamps
        (queued), per-grain avalanche stamp, move targets, sort keys,
        per-grain scheduling stamps and the heap of ``_relax_steps_all``.
    times : float64 array, shape (2, N)
        Scratch for ``_relax_steps_all``: heap times, per-grain turn times.
    stamps : int64 array, shape (3,)
        Running step and avalanche counters (only compared for equality, so
        their values never change results) and the running count of site
        updates (grains examined), for speed measurements.
    moved : int64 array, shape (N,)
        Receives the distinct grains that moved, in order of first move.

    marks : int64 array, 3 per site of ``grid`` and a spare entry
        Scratch of the sequential orders (see ``_relax_sequential``).

    Returns
    -------
    size, grains, lifetime : int
        Total moves, distinct grains moved, steps with at least one move.
    """
    stamps[1] += 1
    stamps[0] += 1
    if scope == SCOPE_NEIGHBOURS and order != ORDER_PARALLEL:
        count = _enlist_hole_sites(grid, hole_x, hole_y, work[0])
        return _relax_sequential(grid, gx, gy, heights, row_count, model, order, count, state,
                                 work, stamps, moved, marks)
    count = _enlist_hole(grid, hole_x, hole_y, work[2], stamps[0], work[0])
    if scope == SCOPE_ALL and order != ORDER_PARALLEL:
        return _relax_steps_all(grid, gx, gy, heights, row_count, model, order, count, state,
                                work, times, stamps, moved)
    return _relax_steps(grid, gx, gy, heights, row_count, model, order, count, state, work,
                        stamps, moved)


@njit(cache=True)
def relax_from_all(grid, gx, gy, heights, row_count, model, order, scope, state, work, times,
                   stamps, moved, marks):
    """``relax`` with every grain a candidate in the first step (hand-built lattices)."""
    current = work[0]
    queued = work[2]
    stamps[1] += 1
    stamps[0] += 1
    count = 0
    if scope == SCOPE_NEIGHBOURS and order != ORDER_PARALLEL:
        for grain in range(gx.shape[0]):
            current[grain] = gy[grain] * _ROW + gx[grain]
        return _relax_sequential(grid, gx, gy, heights, row_count, model, order, gx.shape[0],
                                 state, work, stamps, moved, marks)
    for grain in range(gx.shape[0]):
        queued[grain] = stamps[0]
        current[count] = grain
        count += 1
    if scope == SCOPE_ALL and order != ORDER_PARALLEL:
        return _relax_steps_all(grid, gx, gy, heights, row_count, model, order, count, state,
                                work, times, stamps, moved)
    return _relax_steps(grid, gx, gy, heights, row_count, model, order, count, state, work,
                        stamps, moved)


# Sites whose grain may lose its stability when site (x, y) is vacated, as
# offsets (dx, dy) from it: the grains above it (for which it is D, LD or RD),
# beside it (L or R) and diagonally below it (LU or RU).  Occupying a site can
# only add support, except for the grain directly above it, which goes from
# the fall rules to the roll rules.  (Written out in ``_enlist_hole`` and the
# move loops, which list the candidates in this order.)
_VACATED_DX = (0, -1, 1, -1, 1, -1, 1)
_VACATED_DY = (1, 1, 1, 0, 0, -1, -1)


_ROW = 1 << 32  # a candidate key is (y << 32) | x: one row up is + _ROW
_COLUMN_BITS = _ROW - 1


@njit(cache=True, inline="always")
def _mirrored_key(key, height):
    """The key of the site in row ``height - 1 - y``, same column (an involution)."""
    return (height - 1 - (key >> 32)) * _ROW + (key & _COLUMN_BITS)


@njit(cache=True)
def _enlist_hole_sites(grid, hole_x, hole_y, keys):
    """``_enlist_hole`` for ``_relax_sequential``: the keys of the grains next to the
    vacated site, in the same order; returns their number."""
    height = grid.shape[0]
    width = grid.shape[1]
    count = 0
    for m in range(7):
        x = hole_x + _VACATED_DX[m]
        x = x + width if x < 0 else (x - width if x >= width else x)
        y = hole_y + _VACATED_DY[m]
        if 0 <= y < height and grid[y, x] != VACANT:
            keys[count] = y * _ROW + x
            count += 1
    return count


@njit(cache=True)
def _relax_sequential(grid, gx, gy, heights, row_count, model, order, count, state, work,
                      stamps, moved, marks):
    """``_relax_steps`` for the sequential orders (random, queue, sweep, sweep down),
    with candidates listed by site instead of by grain.

    The same steps, random draws and candidate lists, in the same order, as
    the per-grain loop of ``_relax_steps`` (the tests compare the two); what
    differs is the bookkeeping, so that a move touches memory near its site
    only:

    * a candidate is the key ``(y << 32) | x`` of its grain's site, so its
      neighbourhood is read without looking up the grain's coordinates;
    * ``marks`` (int64, 3 per site of the flattened grid, and at least one
      spare entry after them) holds, for the grain on a site, the step stamp of the next step's list and its slot
      in that list, and the avalanche stamp of the moved list.  A moving
      grain carries them to its new site, and a listed grain that moves has
      its entry rewritten to its new site (no grain moves between being
      examined and the end of its step, so every entry names its grain's
      site when the entry is read);
    * the grid is read through one flat index with unsigned subscripts.

    The first ``count`` entries of ``work[0]`` are the first step's
    candidate keys; ``work`` has N + 1 columns (a list entry is written one
    past the N grains before it is known whether it counts).  Stale marks never equal a fresh stamp (stamps only
    grow), so ``marks`` needs no clearing between avalanches.
    """
    height = grid.shape[0]
    width = grid.shape[1]
    cells = grid.reshape(grid.size)
    mark = marks.reshape(marks.size)
    spare = marks.size - 1  # written to instead of a slot that must be kept, never read
    current = work[0]
    upcoming = work[1]
    avalanche_stamp = stamps[1]
    step_stamp = stamps[0]
    seed = state[0]
    size = 0
    distinct = 0
    lifetime = 0
    examined = 0
    while count > 0:
        step_stamp += 1
        next_count = 0
        moves_this_step = 0
        examined += count
        if order == ORDER_RANDOM:
            for i in range(count - 1, 0, -1):
                seed, u = _uniform(seed)
                j = int(u * (i + 1))
                swap = current[_at(i)]
                current[_at(i)] = current[_at(j)]
                current[_at(j)] = swap
        elif order == ORDER_SWEEP:
            current[:count].sort()  # keys in raster order: bottom row first
        elif order == ORDER_SWEEP_DOWN:
            # Top row first: sorted on the key of the site mirrored top to bottom.
            for k in range(count):
                current[k] = _mirrored_key(current[k], height)
            current[:count].sort()
            for k in range(count):
                current[k] = _mirrored_key(current[k], height)
        for k in range(count):
            key = current[_at(k)]
            oy = key >> 32
            if oy == 0:
                continue  # a floor grain never moves
            ox = key & _COLUMN_BITS
            site = oy * width + ox
            # Flat offsets of the left and right columns (periodic in x).
            dl = -1 if ox > 0 else width - 1
            dr = 1 if ox < width - 1 else 1 - width
            below = site - width
            d = cells[_at(below)] != VACANT
            ld = cells[_at(below + dl)] != VACANT
            left = cells[_at(site + dl)] != VACANT
            rd = cells[_at(below + dr)] != VACANT
            right = cells[_at(site + dr)] != VACANT
            lu = False
            ru = False
            if model == MODEL_A and not d and oy < height - 1:
                lu = cells[_at(site + width + dl)] != VACANT
                ru = cells[_at(site + width + dr)] != VACANT
            code = _rule(model, d, ld, left, lu, rd, right, ru)
            if code == STAY:
                continue
            if code == -1:
                seed, u = _uniform(seed)
                code = ROLL_LEFT if u < 0.5 else ROLL_RIGHT
            dx = dl if code == ROLL_LEFT else (dr if code == ROLL_RIGHT else 0)
            target = below + dx
            nx = ox + dx
            ny = oy - 1
            grain = cells[_at(site)]
            cells[_at(site)] = VACANT
            cells[_at(target)] = grain
            gx[_at(grain)] = nx
            gy[_at(grain)] = ny
            # Book the move (see _vacate and _occupy, written out here).
            row_count[_at(oy)] -= 1
            row_count[_at(ny)] += 1
            if heights[_at(ox)] == oy + 1:
                # The grain was its column's top; D is occupied now (a roll needs it
                # occupied, a fall fills it), so the column's top is D.
                heights[_at(ox)] = oy
            if heights[_at(nx)] < oy:
                heights[_at(nx)] = oy
            moves_this_step += 1
            if mark[_at(3 * site + 2)] != avalanche_stamp:
                moved[_at(distinct)] = grain
                distinct += 1
            mark[_at(3 * target + 2)] = avalanche_stamp
            # Next step's candidates: the moved grain (its entry rewritten if
            # listed already), the grain above its new site (always vacant: its
            # old site, or the L or R a roll needs vacant, so not looked at),
            # the grains around its old site (_VACATED_DX/DY order).
            if mark[_at(3 * site)] == step_stamp:
                slot = mark[_at(3 * site + 1)]
            else:
                slot = next_count
                next_count += 1
            upcoming[_at(slot)] = key - _ROW + dx
            mark[_at(3 * target)] = step_stamp
            mark[_at(3 * target + 1)] = slot
            # The neighbours are listed without branches: whether a site is
            # occupied and not yet listed is as likely as not, so branches on it
            # are mispredicted about once per neighbour.  Every neighbour gets
            # the step stamp and a list entry at ``next_count``, which only
            # counts if it is occupied and was not listed (a vacant site's marks
            # are rewritten by the next grain that moves there, and the entry is
            # overwritten by the next one listed); a fresh site gets its slot,
            # a listed one keeps it (the write goes to ``spare``).  L, R, LD, RD
            # were read above; the mover now on LD or RD is listed already.
            ld = ld and code != ROLL_LEFT
            rd = rd and code != ROLL_RIGHT
            up_row = oy < height - 1  # else nothing above: offset 0 and not occupied
            for m in range(2, 9):
                if m == 2:
                    offset = width if up_row else 0
                    key_offset = _ROW
                    occupied = up_row and cells[_at(site + offset)] != VACANT
                elif m == 3:
                    offset = width + dl if up_row else 0
                    key_offset = _ROW + dl
                    occupied = up_row and cells[_at(site + offset)] != VACANT
                elif m == 4:
                    offset = width + dr if up_row else 0
                    key_offset = _ROW + dr
                    occupied = up_row and cells[_at(site + offset)] != VACANT
                elif m == 5:
                    offset = dl
                    key_offset = dl
                    occupied = left
                elif m == 6:
                    offset = dr
                    key_offset = dr
                    occupied = right
                elif m == 7:
                    offset = dl - width
                    key_offset = dl - _ROW
                    occupied = ld
                else:
                    offset = dr - width
                    key_offset = dr - _ROW
                    occupied = rd
                other = site + offset
                fresh = mark[_at(3 * other)] != step_stamp
                mark[_at(3 * other + 1 if fresh else spare)] = next_count
                mark[_at(3 * other)] = step_stamp
                upcoming[_at(next_count)] = key + key_offset
                next_count += occupied & fresh
        if moves_this_step > 0:
            lifetime += 1
            size += moves_this_step
        current, upcoming = upcoming, current
        count = next_count
    state[0] = seed
    stamps[0] = step_stamp
    stamps[2] += examined
    return size, distinct, lifetime


@njit(cache=True)
def _relax_steps(grid, gx, gy, heights, row_count, model, order, count, state, work, stamps,
                 moved):
    """The time steps of ``relax`` from the ``count`` first candidates in ``work[0]``.

    Random draws come from ``state`` in this order: per step, the shuffle of
    the candidates (random and parallel orders, Fisher-Yates from the last
    entry down), then the coin of each symmetric roll as its grain is
    examined (in the parallel order, as its grain decides).
    """
    height = grid.shape[0]
    width = grid.shape[1]
    current = work[0]
    upcoming = work[1]
    queued = work[2]
    in_avalanche = work[3]
    target = work[4]
    keys = work[5]
    avalanche_stamp = stamps[1]
    step_stamp = stamps[0]
    seed = state[0]
    size = 0
    distinct = 0
    lifetime = 0
    examined = 0
    parallel = order == ORDER_PARALLEL
    while count > 0:
        step_stamp += 1
        next_count = 0
        moves_this_step = 0
        examined += count
        if order == ORDER_RANDOM or parallel:
            for i in range(count - 1, 0, -1):
                seed, u = _uniform(seed)
                j = int(u * (i + 1))
                swap = current[i]
                current[i] = current[j]
                current[j] = swap
        elif order != ORDER_QUEUE:  # the queue is already in the order the candidates were found
            for k in range(count):
                row = gy[current[k]] if order == ORDER_SWEEP else height - 1 - gy[current[k]]
                keys[k] = row * width + gx[current[k]]
            ranks = np.argsort(keys[:count], kind="mergesort")
            for k in range(count):
                target[k] = current[ranks[k]]
            for k in range(count):
                current[k] = target[k]
        if parallel:
            # Every candidate decides against the lattice at the start of the step.
            for k in range(count):
                grain = current[k]
                x = gx[grain]
                y = gy[grain]
                code = STAY
                if y > 0:
                    left = x - 1 if x > 0 else width - 1
                    right = x + 1 if x < width - 1 else 0
                    below = y - 1
                    up = y + 1
                    d = grid[below, x] != VACANT
                    arch = not d and model == MODEL_A and up < height
                    code = _rule(model, d, grid[below, left] != VACANT,
                                 grid[y, left] != VACANT, arch and grid[up, left] != VACANT,
                                 grid[below, right] != VACANT, grid[y, right] != VACANT,
                                 arch and grid[up, right] != VACANT)
                    if code == -1:
                        seed, u = _uniform(seed)
                        code = ROLL_LEFT if u < 0.5 else ROLL_RIGHT
                target[k] = code
        for k in range(count):
            grain = current[k]
            ox = gx[grain]
            oy = gy[grain]
            if oy == 0:
                continue  # a floor grain never moves
            left = ox - 1 if ox > 0 else width - 1
            right = ox + 1 if ox < width - 1 else 0
            ny = oy - 1
            up = oy + 1
            if parallel:
                code = target[k]
            else:
                d = grid[ny, ox] != VACANT
                arch = not d and model == MODEL_A and up < height
                code = _rule(model, d, grid[ny, left] != VACANT, grid[oy, left] != VACANT,
                             arch and grid[up, left] != VACANT, grid[ny, right] != VACANT,
                             grid[oy, right] != VACANT, arch and grid[up, right] != VACANT)
                if code == -1:
                    seed, u = _uniform(seed)
                    code = ROLL_LEFT if u < 0.5 else ROLL_RIGHT
            if code == STAY:
                continue
            nx = left if code == ROLL_LEFT else (right if code == ROLL_RIGHT else ox)
            if grid[ny, nx] != VACANT:
                # Parallel update only: an earlier grain of this shuffled list
                # won the site; this one stays and tries again next step.
                if queued[grain] != step_stamp:
                    queued[grain] = step_stamp
                    upcoming[next_count] = grain
                    next_count += 1
                continue
            grid[oy, ox] = VACANT
            grid[ny, nx] = grain
            gx[grain] = nx
            gy[grain] = ny
            # Book the move (see _vacate and _occupy, written out here).
            row_count[oy] -= 1
            row_count[ny] += 1
            if heights[ox] == up:
                top = oy
                while top > 0 and grid[top - 1, ox] == VACANT:
                    top -= 1
                heights[ox] = top
            if heights[nx] <= ny:
                heights[nx] = oy
            moves_this_step += 1
            if in_avalanche[grain] != avalanche_stamp:
                in_avalanche[grain] = avalanche_stamp
                moved[distinct] = grain
                distinct += 1
            # Next step's candidates: the moved grain, the grain above its new
            # site, and the grains around its old site (_VACATED_DX/DY order).
            for m in range(9):
                if m == 0:
                    px = nx
                    py = ny
                elif m == 1:
                    px = nx
                    py = oy
                elif m <= 4:
                    px = ox if m == 2 else (left if m == 3 else right)
                    py = up
                else:
                    px = left if m % 2 == 1 else right
                    py = oy if m <= 6 else ny
                if py >= height:
                    continue
                other = grid[py, px]
                if other != VACANT and queued[other] != step_stamp:
                    queued[other] = step_stamp
                    upcoming[next_count] = other
                    next_count += 1
        if moves_this_step > 0:
            lifetime += 1
            size += moves_this_step
        for k in range(next_count):
            current[k] = upcoming[k]
        count = next_count
    state[0] = seed
    stamps[0] = step_stamp
    stamps[2] += examined
    return size, distinct, lifetime


@njit(cache=True)
def _heap_push(heap_time, heap_grain, size, time, grain):
    """Push (time, grain) on the binary min-heap of the first ``size`` entries."""
    i = size
    while i > 0:
        parent = (i - 1) // 2
        if heap_time[parent] <= time:
            break
        heap_time[i] = heap_time[parent]
        heap_grain[i] = heap_grain[parent]
        i = parent
    heap_time[i] = time
    heap_grain[i] = grain
    return size + 1


@njit(cache=True)
def _heap_pop(heap_time, heap_grain, size):
    """Remove the earliest entry; return (time, grain, new size)."""
    time = heap_time[0]
    grain = heap_grain[0]
    size -= 1
    last_time = heap_time[size]
    last_grain = heap_grain[size]
    i = 0
    while True:
        child = 2 * i + 1
        if child >= size:
            break
        if child + 1 < size and heap_time[child + 1] < heap_time[child]:
            child += 1
        if heap_time[child] >= last_time:
            break
        heap_time[i] = heap_time[child]
        heap_grain[i] = heap_grain[child]
        i = child
    if size > 0:
        heap_time[i] = last_time
        heap_grain[i] = last_grain
    return time, grain, size


@njit(cache=True)
def _turn(order, x, y, height, width, state):
    """When, within a step in [0, 1), a sweep over the lattice reaches a grain."""
    if order == ORDER_RANDOM:
        return uniform01(state)
    if order == ORDER_SWEEP:
        return (y * width + x) / (height * width)
    return ((height - 1 - y) * width + x) / (height * width)


@njit(cache=True)
def _relax_steps_all(grid, gx, gy, heights, row_count, model, order, count, state, work, times,
                     stamps, moved):
    """Time steps that each sweep over every grain, at the cost of the grains that matter.

    A sequential sweep over the whole lattice examines every grain once per
    step, at its turn: a fresh uniform random time in [0, 1) for the random
    order, its raster position for a fixed sweep.  A grain that is stable
    when its turn comes does nothing, so only the turns of unstable grains
    matter.  They are kept on a heap: the candidates carried over from the
    previous step get their turns at the start; when a move makes a
    neighbour possibly unstable, that neighbour is examined later in the
    same step if its turn is still to come, else (its turn has passed, or it
    already moved this step) it is a candidate of the next step.  This is
    exactly the full sweep, with a cost that grows with the avalanche.
    """
    height = grid.shape[0]
    width = grid.shape[1]
    current = work[0]
    upcoming = work[1]
    queued = work[2]
    in_avalanche = work[3]
    moved_step = work[8]
    turn_stamp = work[6]
    heap_grain = work[7]
    heap_time = times[0]
    turn_time = times[1]
    avalanche_stamp = stamps[1]
    size = 0
    distinct = 0
    lifetime = 0
    examined = 0
    while count > 0:
        stamps[0] += 1
        step = stamps[0]  # also the stamp of next step's candidate list
        heap_size = 0
        for k in range(count):
            grain = current[k]
            turn = _turn(order, gx[grain], gy[grain], height, width, state)
            turn_stamp[grain] = step
            turn_time[grain] = turn
            heap_size = _heap_push(heap_time, heap_grain, heap_size, turn, grain)
        next_count = 0
        moves_this_step = 0
        while heap_size > 0:
            now, grain, heap_size = _heap_pop(heap_time, heap_grain, heap_size)
            examined += 1
            ox = gx[grain]
            oy = gy[grain]
            if oy == 0:
                continue  # a floor grain never moves
            xl = ox - 1 if ox > 0 else width - 1
            xr = ox + 1 if ox < width - 1 else 0
            ny = oy - 1
            up = oy + 1
            d = grid[ny, ox] != VACANT
            arch = not d and model == MODEL_A and up < height
            code = _rule(model, d, grid[ny, xl] != VACANT, grid[oy, xl] != VACANT,
                         arch and grid[up, xl] != VACANT, grid[ny, xr] != VACANT,
                         grid[oy, xr] != VACANT, arch and grid[up, xr] != VACANT)
            if code == -1:
                code = ROLL_LEFT if uniform01(state) < 0.5 else ROLL_RIGHT
            if code == STAY:
                continue
            nx = xl if code == ROLL_LEFT else (xr if code == ROLL_RIGHT else ox)
            grid[oy, ox] = VACANT
            grid[ny, nx] = grain
            gx[grain] = nx
            gy[grain] = ny
            # Book the move (see _vacate and _occupy, written out here).
            row_count[oy] -= 1
            row_count[ny] += 1
            if heights[ox] == up:
                top = oy
                while top > 0 and grid[top - 1, ox] == VACANT:
                    top -= 1
                heights[ox] = top
            if heights[nx] <= ny:
                heights[nx] = oy
            moved_step[grain] = step
            moves_this_step += 1
            if in_avalanche[grain] != avalanche_stamp:
                in_avalanche[grain] = avalanche_stamp
                moved[distinct] = grain
                distinct += 1
            for m in range(9):
                if m == 0:
                    px = nx
                    py = ny
                elif m == 1:
                    px = nx
                    py = ny + 1
                else:
                    j = m - 2
                    px = ox + (0 if j == 0 else (-1 if j % 2 == 1 else 1))
                    py = oy + (1 if j <= 2 else (0 if j <= 4 else -1))
                    if px < 0:
                        px += width
                    elif px >= width:
                        px -= width
                if py < 0 or py >= height:
                    continue
                other = grid[py, px]
                if other == VACANT:
                    continue
                if moved_step[other] != step:
                    if turn_stamp[other] != step:
                        # Its turn in this step's sweep, drawn now.
                        turn_stamp[other] = step
                        turn_time[other] = _turn(order, px, py, height, width, state)
                        if turn_time[other] > now:
                            heap_size = _heap_push(
                                heap_time, heap_grain, heap_size, turn_time[other], other
                            )
                            continue
                    elif turn_time[other] > now:
                        continue  # already on the heap, examined later this step
                if queued[other] != step:
                    queued[other] = step
                    upcoming[next_count] = other
                    next_count += 1
        if moves_this_step > 0:
            lifetime += 1
            size += moves_this_step
        for k in range(next_count):
            current[k] = upcoming[k]
        count = next_count
    stamps[2] += examined
    return size, distinct, lifetime


@njit(cache=True)
def choose_removal(grid, rule, state):
    """Site (x, y) of the grain to take out, or (-1, -1) if the lattice is empty.

    ``REMOVE_FLOOR``: uniform over the occupied sites of row 0.
    ``REMOVE_COLUMN``: a uniformly random column among those holding a grain,
    and its lowest grain.
    """
    width = grid.shape[1]
    height = grid.shape[0]
    if rule == REMOVE_FLOOR:
        occupied = 0
        for x in range(width):
            if grid[0, x] != VACANT:
                occupied += 1
        if occupied == 0:
            return -1, -1
        pick = uniform_index(state, occupied)
        for x in range(width):
            if grid[0, x] != VACANT:
                if pick == 0:
                    return x, 0
                pick -= 1
        return -1, -1
    lowest = np.full(width, -1, dtype=np.int64)
    nonempty = 0
    for x in range(width):
        for y in range(height):
            if grid[y, x] != VACANT:
                lowest[x] = y
                nonempty += 1
                break
    if nonempty == 0:
        return -1, -1
    pick = uniform_index(state, nonempty)
    for x in range(width):
        if lowest[x] >= 0:
            if pick == 0:
                return x, lowest[x]
            pick -= 1
    return -1, -1


@njit(cache=True)
def avalanche(grid, gx, gy, heights, row_count, model, order, scope, removal, deposition,
              deposition_model, state, work, times, stamps, moved, marks, out):
    """One perturbation: remove a bottom grain, relax, re-deposit it at a random column.

    ``out`` (int64, shape (8,)) receives: removed grain, hole x, hole y, size,
    distinct grains, lifetime, re-deposited x, re-deposited y.  Returns False
    if nothing could be removed or the grain could not be re-deposited.

    Random draws from ``state``, in this order: the removal, the relaxation
    (``relax``), the column of the re-deposition, the coins of its rolls
    (``deposit_grain``).
    """
    width = grid.shape[1]
    seed = state[0]
    if removal == REMOVE_FLOOR:
        occupied = row_count[0]
        if occupied == 0:
            return False
        seed, u = _uniform(seed)
        pick = int(u * occupied)
        hole_x = 0
        for x in range(width):
            if grid[0, x] != VACANT:
                if pick == 0:
                    hole_x = x
                    break
                pick -= 1
        hole_y = 0
    else:
        state[0] = seed
        hole_x, hole_y = choose_removal(grid, removal, state)
        seed = state[0]
        if hole_x < 0:
            return False
    grain = grid[hole_y, hole_x]
    grid[hole_y, hole_x] = VACANT
    _vacate(grid, heights, row_count, hole_x, hole_y)
    state[0] = seed
    size, distinct, lifetime = relax(grid, gx, gy, heights, row_count, model, order, scope,
                                     hole_x, hole_y, state, work, times, stamps, moved, marks)
    column = uniform_index(state, width)
    if deposit_grain(grid, gx, gy, heights, row_count, grain, column, deposition_model,
                     deposition, state) < 0:
        return False
    out[0] = grain
    out[1] = hole_x
    out[2] = hole_y
    out[3] = size
    out[4] = distinct
    out[5] = lifetime
    out[6] = gx[grain]
    out[7] = gy[grain]
    return True


@njit(cache=True)
def avalanche_batch(grid, gx, gy, heights, row_count, model, order, scope, removal, deposition,
                    deposition_model, seeds, work, times, stamps, moved, marks, table,
                    record_surface_and_band, surface_mask, tops):
    """``avalanche`` once per entry of ``seeds``, each on its own splitmix64 stream.

    Event ``k`` runs on the stream seeded by ``seeds[k]`` and writes the eight
    numbers of ``avalanche``'s ``out`` to ``table[k, :8]``; the results are the
    same as ``len(seeds)`` calls of ``avalanche``.  The caller leaves at least
    ``len(seeds) + 2`` vacant rows above the highest grain (each event can
    raise the top by one row).  Returns the number of events done.

    With ``record_surface_and_band`` it also writes what the run driver records of
    each event (``table`` then has 11 columns): ``table[k, 8]`` is 1 if a grain seen
    from above before the event (the highest of its column, :func:`mark_surface`) is
    among the grains it moved, else 0; ``table[k, 9:11]`` are :func:`band_counts`
    after it.  ``surface_mask`` (bool, N) must be all False and is left so;
    ``tops`` (int64, L) is scratch.
    """
    state = np.zeros(1, dtype=np.uint64)
    for k in range(seeds.shape[0]):
        state[0] = np.uint64(seeds[k])
        exposed = 0
        if record_surface_and_band:
            exposed = surface_grains(grid, heights, tops)
            for i in range(exposed):
                surface_mask[tops[i]] = True
        if not avalanche(grid, gx, gy, heights, row_count, model, order, scope, removal,
                         deposition, deposition_model, state, work, times, stamps, moved,
                         marks, table[k]):
            for i in range(exposed):
                surface_mask[tops[i]] = False
            return k
        if record_surface_and_band:
            reached = 0
            for i in range(table[k, 4]):
                if surface_mask[moved[i]]:
                    reached = 1
                    break
            for i in range(exposed):
                surface_mask[tops[i]] = False
            lowest, grains = band_counts(row_count, heights)
            table[k, 8] = reached
            table[k, 9] = lowest
            table[k, 10] = grains
    return seeds.shape[0]


@njit(cache=True)
def count_unstable(grid, gx, gy, model):
    """Number of grains the rules of ``model`` would move (the coin aside)."""
    unstable = 0
    for grain in range(gx.shape[0]):
        if move_code(grid, gx[grain], gy[grain], model) != STAY:
            unstable += 1
    return unstable


@njit(cache=True)
def surface_grains(grid, heights, out):
    """The highest grain of each non-empty column, left to right, into ``out``; returns
    their number (one compiled pass over the L columns: the driver asks after every
    event, and the NumPy expression of it cost more than a lattice avalanche)."""
    count = 0
    for x in range(heights.shape[0]):
        if heights[x] > 0:
            out[count] = grid[heights[x] - 1, x]
            count += 1
    return count


@njit(cache=True)
def mark_surface(grid, heights, mask):
    """Set ``mask[g]`` for the highest grain ``g`` of each non-empty column (the grains
    :func:`surface_grains` lists), in one pass over the L columns."""
    for x in range(heights.shape[0]):
        if heights[x] > 0:
            mask[grid[heights[x] - 1, x]] = True


@njit(cache=True)
def band_counts(row_count, heights):
    """``(h_min, grains)``: the lowest column height and the grains in rows
    ``1 .. h_min - 2``, the two numbers the bulk band of the packing fraction reads
    (:func:`comparison.measure.packing.lattice_packing_fraction`), in O(L + h_min)."""
    lowest = heights[0]
    for x in range(1, heights.shape[0]):
        lowest = min(lowest, heights[x])
    grains = 0
    for y in range(1, lowest - 1):
        grains += row_count[y]
    return lowest, grains


@njit(cache=True)
def supports(grid, gx, gy, out_left, out_right):
    """Supporting grains on each side (see :meth:`pseudo.lattice.LatticePile.snapshot`)."""
    width = grid.shape[1]
    for grain in range(gx.shape[0]):
        x = gx[grain]
        y = gy[grain]
        if y == 0:
            out_left[grain] = -1
            out_right[grain] = -1
            continue
        below = grid[y - 1, x]
        if below != VACANT:
            out_left[grain] = below
            out_right[grain] = below
            continue
        xl = x - 1 if x > 0 else width - 1
        xr = x + 1 if x < width - 1 else 0
        left = -3
        right = -3
        for dy in (-1, 0, 1):
            yy = y + dy
            if left == -3 and 0 <= yy < grid.shape[0] and grid[yy, xl] != VACANT:
                left = grid[yy, xl]
            if right == -3 and 0 <= yy < grid.shape[0] and grid[yy, xr] != VACANT:
                right = grid[yy, xr]
        out_left[grain] = left
        out_right[grain] = right
