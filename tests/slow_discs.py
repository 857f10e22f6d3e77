"""Plain-Python versions of the disc rules, written independently of the kernels.

No grid: every disc is checked against every other.  The roll finds its stop from
the paper's two-contact formula (both roots ``g = +-1``) and a tangent test for
contacts that already touch, rather than the kernels' angular intervals, so an
agreement between the two is a check of the geometry as well as of the grid
search.  Slow: for tests on small packings only.
"""

from __future__ import annotations

import math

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
        while True:
            if pivot == NONE:
                yn, hit = _fall(xn, yn, xs, ys, radius, width, periodic)
                if hit == FLOOR:
                    yn, left, right = radius, FLOOR, FLOOR
                    break
                pivot = hit
            direction = 1 if _dx(xn, xs[pivot], width, periodic) >= 0 else -1
            xn, yn, blocker = _roll(xn, yn, pivot, direction, xs, ys, radius, width, periodic)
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


def relax_full_sweep(hole_x, hole_y, x, y, cell, radius, width, periodic, delta, rng_state):
    """An avalanche with every disc examined in every step, in the step's random order.

    This is the literal reading of the rule: each time step visits all N discs in a
    uniformly random order (the order keys of :func:`pseudo._kernels._random_key`),
    each against the current configuration, and the avalanche ends after a step in
    which nothing moved.  The kernel visits only discs that can move; it must give
    the same configuration, size and lifetime.
    """
    from pseudo import _kernels

    del hole_x, hole_y  # every disc is visited anyway
    n_grains = x.shape[0]
    in_grid = [bool(_in_grid(n, x, y, cell)) for n in range(n_grains)]
    size = lifetime = 0
    moved_discs = set()
    while True:
        step_seed = np.uint64(_kernels.next_u64(rng_state))
        order = sorted((n for n in range(n_grains) if in_grid[n]),
                       key=lambda n: _kernels._random_key(step_seed, n))
        moved_this_step = False
        for n in order:
            moved, x_new, y_new = _kernels.try_move(n, x, y, cell, radius, width, periodic,
                                                    delta)
            if moved:
                _kernels.lift(n, x, y, cell)
                assert _kernels.place(n, x_new, y_new, x, y, cell)
                size += 1
                moved_discs.add(n)
                moved_this_step = True
        if not moved_this_step:
            return size, lifetime, len(moved_discs)
        lifetime += 1


def _in_grid(n, x, y, cell):
    return cell[int(math.floor(y[n])), min(int(math.floor(x[n])), cell.shape[1] - 1)] == n
