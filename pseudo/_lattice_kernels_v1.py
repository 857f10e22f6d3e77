"""The lattice kernels as they were before the speed work (kept for ``avalanches bench``).

:mod:`pseudo._lattice_kernels` makes the same events, bit for bit, faster; this
copy lets the benchmark time the two on the same steady piles in one run.  It
keeps no per-row counts, so a pile relaxed by it measures its packing fraction
from the sites (O(N)).

Numba kernels of the lattice automata A and B (Manna and Khakhar 1998, second half).

The public wrapper is :class:`pseudo.lattice.LatticePile`; these functions
trust their arguments (shapes, dtypes and ranges are checked there).

Lattice
-------
``grid[y, x]`` (int32, shape (H, L)) holds the index of the grain on site
``(x, y)`` or ``VACANT``.  ``x`` is periodic with period ``L``; row ``y = 0``
lies on the sticky floor; sites below the floor (``y = -1``) count as
occupied (the floor is solid) and sites above the top row ``H - 1`` count as
vacant.  ``gx``, ``gy`` (int64, shape (N,)) are the site of each grain.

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

from pseudo._random import shuffle, uniform01, uniform_index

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
def move_code(grid, x, y, model):
    """The move the rules allow a grain at (x, y), with a random roll left undecided.

    Returns ``STAY``, ``FALL``, ``ROLL_LEFT``, ``ROLL_RIGHT`` or ``-1`` for the
    symmetric case (all of ``LD, L, RD, R`` vacant over an occupied ``D``),
    where the rules toss a fair coin.
    """
    if y == 0:
        return STAY
    width = grid.shape[1]
    xl = x - 1 if x > 0 else width - 1
    xr = x + 1 if x < width - 1 else 0
    d = _occupied(grid, x, y - 1)
    ld = _occupied(grid, xl, y - 1)
    rd = _occupied(grid, xr, y - 1)
    left = _occupied(grid, xl, y)
    right = _occupied(grid, xr, y)
    if not d:
        if model == MODEL_A:
            lu = _occupied(grid, xl, y + 1)
            ru = _occupied(grid, xr, y + 1)
            fall = (
                (not ld and not left and not lu)
                or (not rd and not right and not ru)
                or (not ld and not rd)
            )
        else:
            fall = (not ld and not left) or (not rd and not right) or (not ld and not rd)
        return FALL if fall else STAY
    left_free = not ld and not left
    right_free = not rd and not right
    if left_free and right_free:
        return -1
    if left_free:
        return ROLL_LEFT
    if right_free:
        return ROLL_RIGHT
    return STAY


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
def deposit_grain(grid, gx, gy, grain, column, model, rule, state):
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

    Returns the number of moves it made after landing, or -1 if the column is
    full to the top row (the caller grows the grid before depositing, so this
    does not happen).
    """
    height = grid.shape[0]
    width = grid.shape[1]
    # Restructuring: falls until the site directly below is occupied.  Model
    # rules: enters above its own and both neighbouring columns.
    span = 0 if rule == DEPOSIT_RESTRUCTURING else 1
    y = 0
    for dx in range(-span, span + 1):
        column_x = (column + dx) % width
        top = height - 1
        while top >= 0 and grid[top, column_x] == VACANT:
            top -= 1
        y = max(y, top + 1)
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
    return moves


@njit(cache=True)
def deposit_all(grid, gx, gy, model, rule, state):
    """Deposit grains ``0 .. N-1`` one after another at uniformly random columns.

    ``model`` is the model whose rules a ``DEPOSIT_MODEL`` deposition follows.
    """
    width = grid.shape[1]
    for grain in range(gx.shape[0]):
        column = uniform_index(state, width)
        if deposit_grain(grid, gx, gy, grain, column, model, rule, state) < 0:
            return grain
    return gx.shape[0]


@njit(cache=True)
def _push(grid, x, y, queue, count, queued, stamp):
    """Put the grain on site (x, y), if any, on the candidate list once per step."""
    if y < 0 or y >= grid.shape[0]:
        return count
    grain = grid[y, x]
    if grain != VACANT and queued[grain] != stamp:
        queued[grain] = stamp
        queue[count] = grain
        count += 1
    return count


@njit(cache=True)
def relax(grid, gx, gy, model, order, scope, hole_x, hole_y, state, work, times, stamps, moved):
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
    work : int64 array, shape (9, N)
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

    Returns
    -------
    size, grains, lifetime : int
        Total moves, distinct grains moved, steps with at least one move.
    """
    current = work[0]
    queued = work[2]
    stamps[1] += 1
    stamps[0] += 1
    width = grid.shape[1]
    count = 0
    # First candidates: every grain that has the hole among its seven neighbours.
    for m in range(7):
        px = (hole_x + _VACATED_DX[m]) % width
        count = _push(grid, px, hole_y + _VACATED_DY[m], current, count, queued, stamps[0])
    if scope == SCOPE_ALL and order != ORDER_PARALLEL:
        return _relax_steps_all(
            grid, gx, gy, model, order, count, state, work, times, stamps, moved
        )
    return _relax_steps(grid, gx, gy, model, order, count, state, work, stamps, moved)


@njit(cache=True)
def relax_from_all(grid, gx, gy, model, order, scope, state, work, times, stamps, moved):
    """``relax`` with every grain a candidate in the first step (hand-built lattices)."""
    current = work[0]
    queued = work[2]
    stamps[1] += 1
    stamps[0] += 1
    count = 0
    for grain in range(gx.shape[0]):
        queued[grain] = stamps[0]
        current[count] = grain
        count += 1
    if scope == SCOPE_ALL and order != ORDER_PARALLEL:
        return _relax_steps_all(
            grid, gx, gy, model, order, count, state, work, times, stamps, moved
        )
    return _relax_steps(grid, gx, gy, model, order, count, state, work, stamps, moved)


# Sites whose grain may lose its stability when site (x, y) is vacated, as
# offsets (dx, dy) from it: the grains above it (for which it is D, LD or RD),
# beside it (L or R) and diagonally below it (LU or RU).  Occupying a site can
# only add support, except for the grain directly above it, which goes from
# the fall rules to the roll rules.
_VACATED_DX = (0, -1, 1, -1, 1, -1, 1)
_VACATED_DY = (1, 1, 1, 0, 0, -1, -1)


@njit(cache=True)
def _relax_steps(grid, gx, gy, model, order, count, state, work, stamps, moved):
    """The time steps of ``relax`` from the ``count`` first candidates in ``work[0]``.

    The candidate bookkeeping is written out in the loop rather than called
    as helpers: a numba helper that writes to an array argument costs two
    atomic reference-count updates per call, more than the rest of a move.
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
    size = 0
    distinct = 0
    lifetime = 0
    examined = 0
    parallel = order == ORDER_PARALLEL
    while count > 0:
        stamps[0] += 1
        next_stamp = stamps[0]
        next_count = 0
        moves_this_step = 0
        examined += count
        if order == ORDER_RANDOM or parallel:
            shuffle(current, count, state)
        elif order == ORDER_QUEUE:
            pass  # the list is already in the order the candidates were found
        else:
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
                code = move_code(grid, gx[grain], gy[grain], model)
                if code == -1:
                    code = ROLL_LEFT if uniform01(state) < 0.5 else ROLL_RIGHT
                target[k] = code
        for k in range(count):
            grain = current[k]
            ox = gx[grain]
            oy = gy[grain]
            if parallel:
                code = target[k]
            else:
                code = move_code(grid, ox, oy, model)
                if code == -1:
                    code = ROLL_LEFT if uniform01(state) < 0.5 else ROLL_RIGHT
            if code == STAY:
                continue
            nx, ny = target_site(ox, oy, code, width)
            if grid[ny, nx] != VACANT:
                # Parallel update only: an earlier grain of this shuffled list
                # won the site; this one stays and tries again next step.
                if queued[grain] != next_stamp:
                    queued[grain] = next_stamp
                    upcoming[next_count] = grain
                    next_count += 1
                continue
            grid[oy, ox] = VACANT
            grid[ny, nx] = grain
            gx[grain] = nx
            gy[grain] = ny
            moves_this_step += 1
            if in_avalanche[grain] != avalanche_stamp:
                in_avalanche[grain] = avalanche_stamp
                moved[distinct] = grain
                distinct += 1
            # Next step's candidates: the moved grain, the grain above its new
            # site, and the grains around its old site.
            for m in range(9):
                if m == 0:
                    px = nx
                    py = ny
                elif m == 1:
                    px = nx
                    py = ny + 1
                else:
                    # Offsets m - 2 = 0 .. 6 of _VACATED_DX/_VACATED_DY, written
                    # as arithmetic (numba indexes a global tuple slowly).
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
                if other != VACANT and queued[other] != next_stamp:
                    queued[other] = next_stamp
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
def _relax_steps_all(grid, gx, gy, model, order, count, state, work, times, stamps, moved):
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
            code = move_code(grid, ox, oy, model)
            if code == -1:
                code = ROLL_LEFT if uniform01(state) < 0.5 else ROLL_RIGHT
            if code == STAY:
                continue
            nx, ny = target_site(ox, oy, code, width)
            grid[oy, ox] = VACANT
            grid[ny, nx] = grain
            gx[grain] = nx
            gy[grain] = ny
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
def avalanche(
    grid,
    gx,
    gy,
    model,
    order,
    scope,
    removal,
    deposition,
    deposition_model,
    state,
    work,
    times,
    stamps,
    moved,
    out,
):
    """One perturbation: remove a bottom grain, relax, re-deposit it at a random column.

    ``out`` (int64, shape (8,)) receives: removed grain, hole x, hole y, size,
    distinct grains, lifetime, re-deposited x, re-deposited y.  Returns False
    if nothing could be removed or the grain could not be re-deposited.
    """
    hole_x, hole_y = choose_removal(grid, removal, state)
    if hole_x < 0:
        return False
    grain = grid[hole_y, hole_x]
    grid[hole_y, hole_x] = VACANT
    size, distinct, lifetime = relax(
        grid, gx, gy, model, order, scope, hole_x, hole_y, state, work, times, stamps, moved
    )
    column = uniform_index(state, grid.shape[1])
    if deposit_grain(grid, gx, gy, grain, column, deposition_model, deposition, state) < 0:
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
def avalanche_batch(
    grid,
    gx,
    gy,
    model,
    order,
    scope,
    removal,
    deposition,
    deposition_model,
    seeds,
    work,
    times,
    stamps,
    moved,
    table,
):
    """``avalanche`` once per entry of ``seeds``, each on its own splitmix64 stream.

    Event ``k`` runs on the stream seeded by ``seeds[k]`` and writes the eight
    numbers of ``avalanche``'s ``out`` to ``table[k]``; the results are the
    same as ``len(seeds)`` calls of ``avalanche``.  The caller leaves at least
    ``len(seeds) + 2`` vacant rows above the highest grain (each event can
    raise the top by one row).  Returns the number of events done.
    """
    state = np.zeros(1, dtype=np.uint64)
    for k in range(seeds.shape[0]):
        state[0] = np.uint64(seeds[k])
        if not avalanche(
            grid,
            gx,
            gy,
            model,
            order,
            scope,
            removal,
            deposition,
            deposition_model,
            state,
            work,
            times,
            stamps,
            moved,
            table[k],
        ):
            return k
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
