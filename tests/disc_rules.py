"""The avalanche rules of the disc pseudo-dynamics, written again for the tests.

Nothing here comes from :mod:`pseudo`: no grid, no candidate lists, no random
generator of the package (splitmix64 is written again from its documented
algorithm, in Python integers).  Every function looks at every disc (all pairs).
A roll stops at the paper's two-contact point of the first disc it meets
(:func:`disc_stop`), computed in the kernels' floating-point order so that a
roll's end can be compared bit for bit.  The rules are those the
kernels' docstrings state (``find_supports``, ``try_move``, ``roll_among``,
``relax``, ``deposit_one``):

* supports: discs with centres strictly below, within ``2R + support_gap``;
  left when at or left of the centre, right otherwise, the one nearest the
  vertical on each side; the floor when ``y <= R + 1e-9``; a touched wall on a
  side with no disc support;
* the floor, or two supports of which one at least is a disc: stays;
* no disc support: falls by at most ``delta``;
* one disc support: rolls away from it over it, by at most ``delta / 2R``; the
  roll starts from the point of the circle of radius 2R around the support
  nearest the centre (a support up to ``support_gap`` away pulls the disc in
  first), turns by at most ``theta`` (a rotation), and is blocked at once when
  another disc overlaps that start, or touches it (gap below 1e-9) and the motion
  points into it, or the wall it rolls towards is already reached;
* a disc balanced exactly on its single support (the same x) rolls to the side
  of a fair coin (:func:`balanced_rolls_right`) and, if blocked that way, the
  other way; it stays only if both ways are blocked.

:func:`classify` also names two rounding degeneracies in which the kernels keep a
disc at rest that these rules would move (a disc left one rounding above the
horizontal through its only support, a roll held by a disc it only grazes).

The functions are plain Python that numba can also compile
(``register_jitable``): the slow reference relaxation (``slow_discs``) calls them
as Python, the invariant checker (:data:`check_pile`) compiled, so that a fuzz of
a million events stays affordable.
"""

from __future__ import annotations

import math
import struct

import numpy as np
from numba import njit
from numba.extending import register_jitable

FLOOR, WALL, NONE = -1, -2, -3

#: Height below which a disc rests on the floor, the support reach beyond
#: ``2R + support_gap``, and the gap below which a disc touches the start of a roll
#: (the kernels' contact tolerance; positions are placed at contact by closed
#: formulas, so real gaps are 1e-15 or macroscopic).
CONTACT = 1e-9
#: A disc whose centre lies within this of 4R from the pivot can overlap the rolling
#: disc by no more than this anywhere on the roll: it is only grazed (three centres in
#: a line, common in the triangular motifs of a deposit, to rounding; rounding over
#: many moves leaves such centres up to ~1e-14 short of 4R).  By the rules it does not
#: stop the roll; in the kernels it does when rounding tilts the sign of the motion
#: into it (see :func:`classify`).
GRAZE_DEPTH = 1e-12
#: A single support less than this below the centre: the disc sits level with it (to
#: rounding), where the rules say rolling has given way to falling.
LEVEL = 1e-12

#: splitmix64 (Steele, Lea and Flood 2014), as documented in ``pseudo/_random.py``,
#: in Python integers modulo 2**64.
MASK64 = (1 << 64) - 1
GOLDEN = 0x9E3779B97F4A7C15
#: Salt of the balanced disc's coin (documented in ``try_move``).
BALANCED_SALT = 0xD1B54A32D192ED03
#: Salt of the coin of a disc deposited balanced on its pivot (``deposit_one``).
DEPOSITION_SALT = 0x8CB92BA72F3D8DD7


def splitmix64_mix(z: int) -> int:
    """The splitmix64 output function of a 64-bit integer."""
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK64
    return z ^ (z >> 31)


def next_step_seed(state: int) -> tuple[int, int]:
    """``(new_state, output)`` of one splitmix64 draw: the state advances by the golden
    gamma and the output is the mix of the new state."""
    state = (state + GOLDEN) & MASK64
    return state, splitmix64_mix(state)


def random_order_key(step_seed: int, n: int) -> int:
    """The 53-bit order key of disc ``n`` in a step (the top 53 bits of
    ``mix((step_seed + (n + 1) * golden) mod 2**64)``; smaller goes first)."""
    return splitmix64_mix((step_seed + (n + 1) * GOLDEN) & MASK64) >> 11


def balanced_rolls_right(step_seed: int, n: int) -> bool:
    """The fair coin of disc ``n`` balanced on its support: right when the top bit of
    ``mix(((step_seed XOR salt) + (n + 1) * golden) mod 2**64)`` is 0."""
    key = ((step_seed ^ BALANCED_SALT) + (n + 1) * GOLDEN) & MASK64
    return splitmix64_mix(key) >> 63 == 0


def deposition_rolls_right(x_release: float, rolls: int) -> bool:
    """The coin of a disc released at ``x_release`` and balanced on its pivot at its
    ``rolls``-th roll: right when the top bit of ``mix(((bits(x_release) XOR salt) +
    rolls * golden) mod 2**64)`` is 0, ``bits`` the IEEE-754 pattern of the float64."""
    (bits,) = struct.unpack("<Q", struct.pack("<d", x_release))
    key = ((bits ^ DEPOSITION_SALT) + rolls * GOLDEN) & MASK64
    return splitmix64_mix(key) >> 63 == 0


@register_jitable
def separation(x_from, x_to, width, periodic):
    """Horizontal ``x_to - x_from``, by the nearest periodic image when periodic."""
    dx = x_to - x_from
    if periodic:
        dx -= width * math.floor(dx / width + 0.5)
    return dx


@register_jitable
def supports_of(n, x, y, present, radius, width, periodic, support_gap):
    """``(left, right)`` supports of disc ``n`` among the discs flagged ``present``."""
    if y[n] <= radius + CONTACT:
        return FLOOR, FLOOR
    reach = 2.0 * radius + support_gap
    left = NONE
    right = NONE
    left_offset = math.inf
    right_offset = math.inf
    for k in range(x.shape[0]):
        if k == n or not present[k] or y[k] >= y[n]:
            continue
        dx = separation(x[n], x[k], width, periodic)
        if math.hypot(dx, y[k] - y[n]) > reach:
            continue
        if dx <= 0.0:
            if -dx < left_offset:
                left, left_offset = k, -dx
        elif dx < right_offset:
            right, right_offset = k, dx
    if not periodic:
        if left == NONE and x[n] - radius <= CONTACT:
            left = WALL
        if right == NONE and x[n] + radius >= width - CONTACT:
            right = WALL
    return left, right


@register_jitable
def roll_start(n, pivot, x, y, radius, width, periodic):
    """Where a roll of ``n`` over ``pivot`` starts, relative to the pivot: the point of
    the circle of radius 2R around it nearest the centre of ``n`` (the centre itself
    when it touches the pivot, pulled in when the support lies within the gap)."""
    rel_x = separation(x[pivot], x[n], width, periodic)
    rel_y = y[n] - y[pivot]
    scale = 2.0 * radius / math.sqrt(rel_x * rel_x + rel_y * rel_y)
    return rel_x * scale, rel_y * scale


@register_jitable
def progress(qx, qy, ux, uy, direction):
    """How far along a roll from ``u`` (``direction`` +1 clockwise, -1 anticlockwise)
    the point ``q`` of its circle lies: ``(2R)^2 sin(angle turned)``."""
    return direction * (qx * uy - qy * ux)


@register_jitable
def touching_stop(ux, uy, qx, qy, direction, radius):
    """Whether a disc centred at ``q`` (relative to the pivot) stops at once a roll that
    starts from ``u``: it overlaps the start, or touches it (gap below ``CONTACT``) and
    the motion, along the tangent ``direction (u_y, -u_x)``, points into it."""
    diameter = 2.0 * radius
    sx = qx - ux
    sy = qy - uy
    gap2 = sx * sx + sy * sy
    touch = diameter + CONTACT
    overlap = diameter - CONTACT
    return gap2 <= touch * touch and (direction * (uy * sx - ux * sy) > 0.0
                                      or gap2 < overlap * overlap)


@register_jitable
def disc_stop(ux, uy, qx, qy, direction, radius):
    """``(progress, x, y)`` where a roll from ``u`` first touches the disc centred at
    ``q`` (both relative to the pivot), ``progress = inf`` if never, 0 if at once.

    It touches it where the circles of radius 2R around the pivot and around ``q``
    meet, the paper's two-contact point ``q/2 + g perp(q) sqrt(4R^2/|q|^2 - 1/4)``,
    ``perp(q) = (-q_y, q_x)``, ``g = direction`` the root the roll reaches first.
    Written in the kernels' floating-point order: a roll's end is compared bit for
    bit, and rounding decides the degenerate cases of :func:`classify`.
    """
    diameter = 2.0 * radius
    q2 = qx * qx + qy * qy
    if q2 >= 4.0 * diameter * diameter or q2 < 1e-24:
        return math.inf, 0.0, 0.0
    sx = qx - ux
    sy = qy - uy
    touch = diameter + CONTACT
    if sx * sx + sy * sy <= touch * touch:
        if touching_stop(ux, uy, qx, qy, direction, radius):
            return 0.0, ux, uy
        return math.inf, 0.0, 0.0
    root = math.sqrt(diameter * diameter / q2 - 0.25)
    cx = 0.5 * qx - direction * root * qy
    cy = 0.5 * qy + direction * root * qx
    if cx * ux + cy * uy <= 0.0:
        return math.inf, 0.0, 0.0
    ahead = progress(cx, cy, ux, uy, direction)
    if ahead < 0.0:
        return math.inf, 0.0, 0.0
    return ahead, cx, cy


@register_jitable
def wall_stop(ux, uy, pivot_x, direction, radius, width):
    """``(progress, x, y)`` where a roll from ``u`` around a pivot at ``pivot_x`` puts the
    centre on the wall it moves towards (``x = L - R`` or ``R``); 0 if it is there
    already, ``inf`` if never (walled bins)."""
    diameter = 2.0 * radius
    wx = (width - radius - pivot_x) if direction > 0 else (radius - pivot_x)
    if wx * direction >= diameter:
        return math.inf, 0.0, 0.0
    wy = math.sqrt(max(diameter * diameter - wx * wx, 0.0))
    ahead = progress(wx, wy, ux, uy, direction)
    if ahead <= 0.0:
        return 0.0, ux, uy
    return ahead, wx, wy


@register_jitable
def grazed(pivot, t, x, y, radius, width, periodic):
    """Whether disc ``t`` lies within ``GRAZE_DEPTH`` of 4R from ``pivot`` (a roll over
    the pivot can overlap it by no more than that)."""
    qx = separation(x[pivot], x[t], width, periodic)
    qy = y[t] - y[pivot]
    return 4.0 * radius - math.sqrt(qx * qx + qy * qy) < GRAZE_DEPTH


@register_jitable
def roll_blocked(n, pivot, direction, x, y, present, radius, width, periodic,
                 grazed_block=False):
    """Whether the roll of ``n`` over ``pivot`` (``direction`` +1 right, -1 left) cannot
    start: a disc overlaps its start point or touches it and is moved into
    (:func:`touching_stop`), or the wall it rolls towards is already reached.
    Grazed discs (:func:`grazed`) count only when ``grazed_block``."""
    ux, uy = roll_start(n, pivot, x, y, radius, width, periodic)
    for t in range(x.shape[0]):
        if t in (n, pivot) or not present[t]:
            continue
        if not grazed_block and grazed(pivot, t, x, y, radius, width, periodic):
            continue
        ahead, _, _ = disc_stop(ux, uy, separation(x[pivot], x[t], width, periodic),
                                y[t] - y[pivot], direction, radius)
        if ahead == 0.0:
            return True
    if not periodic:
        ahead, _, _ = wall_stop(ux, uy, x[pivot], direction, radius, width)
        if ahead == 0.0:
            return True
    return False


@register_jitable
def fall_height(n, delta, x, y, present, radius, width, periodic):
    """Height after a fall of ``n`` by at most ``delta``: the paper's first contact
    ``y_k + sqrt(4R^2 - dx^2)`` with a disc below, the floor, or ``y - delta``."""
    diameter = 2.0 * radius
    landing = max(y[n] - delta, radius)
    for k in range(x.shape[0]):
        if k == n or not present[k] or y[k] >= y[n]:
            continue
        dx = separation(x[n], x[k], width, periodic)
        if abs(dx) < diameter:
            landing = max(landing, y[k] + math.sqrt(diameter * diameter - dx * dx))
    return min(landing, y[n])


@register_jitable
def is_stable(n, x, y, present, radius, width, periodic, delta, support_gap,
              grazed_block=False):
    """Whether disc ``n`` stays where it is under the avalanche rules (module docstring):
    on the floor, on two supports, or with its only possible motion blocked."""
    left, right = supports_of(n, x, y, present, radius, width, periodic, support_gap)
    if left == FLOOR:
        return True
    if left != NONE and right != NONE and (left >= 0 or right >= 0):
        return True
    if left < 0 and right < 0:
        return fall_height(n, delta, x, y, present, radius, width, periodic) >= y[n]
    if left >= 0:
        if x[left] == x[n]:  # balanced: either way is open to it
            return (roll_blocked(n, left, 1, x, y, present, radius, width, periodic, grazed_block)
                    and roll_blocked(n, left, -1, x, y, present, radius, width, periodic,
                                     grazed_block))
        return roll_blocked(n, left, 1, x, y, present, radius, width, periodic, grazed_block)
    return roll_blocked(n, right, -1, x, y, present, radius, width, periodic, grazed_block)


#: What :func:`classify` finds.
AT_REST, MOVES, LEVEL_WITH_SUPPORT, GRAZED_ONLY = 0, 1, 2, 3


@register_jitable
def classify(n, x, y, present, radius, width, periodic, delta, support_gap):
    """``AT_REST`` or ``MOVES`` by :func:`is_stable`, or one of two rounding degeneracies
    of a disc that moves by the rules but that the kernels keep at rest:

    ``LEVEL_WITH_SUPPORT``
        its single support lies less than ``LEVEL`` below its centre: level with it to
        rounding, where the rules say it falls (the kernels see a support and a roll
        with nowhere to go);
    ``GRAZED_ONLY``
        its roll is held only by discs it grazes (see ``GRAZE_DEPTH``): the kernels stop
        a roll at a touching disc whenever the motion points into it, however nearly
        tangent, so that rounding decides.
    """
    if is_stable(n, x, y, present, radius, width, periodic, delta, support_gap):
        return AT_REST
    left, right = supports_of(n, x, y, present, radius, width, periodic, support_gap)
    single = left if left >= 0 else right
    if single >= 0 and (left < 0 or right < 0) and y[n] - y[single] < LEVEL:
        return LEVEL_WITH_SUPPORT
    if is_stable(n, x, y, present, radius, width, periodic, delta, support_gap, True):
        return GRAZED_ONLY
    return MOVES


OK, OVERLAP_FOUND, UNSTABLE, BAD_SUPPORT, OUTSIDE, LEVEL_FOUND, GRAZED_FOUND = range(7)


def _check_pile(x, y, support_left, support_right, radius, width, periodic, delta,
                support_gap, overlap, tally):
    """First violated invariant of a pile at rest, as ``(code, disc, other, value)``.

    Codes: ``OVERLAP_FOUND`` (discs ``disc``, ``other`` closer than ``2R - overlap``,
    ``value`` their gap), ``OUTSIDE`` (a centre outside the bin), ``UNSTABLE`` (a disc
    :func:`classify` says moves), ``BAD_SUPPORT`` (``support_left`` or
    ``support_right``, the engine's record, names a disc that is not the support of
    :func:`supports_of`, and not a tie with it); ``OK`` when none.

    ``tally`` (int64, 2) decides the two degeneracies of :func:`classify`: when
    ``tally[0] < 0`` they are violations (``LEVEL_FOUND``, ``GRAZED_FOUND``);
    otherwise they are counted, ``LEVEL_WITH_SUPPORT`` in ``tally[0]`` and
    ``GRAZED_ONLY`` in ``tally[1]``.
    """
    count = x.shape[0]
    present = np.ones(count, dtype=np.bool_)
    diameter = 2.0 * radius
    for n in range(count):
        low = 0.0 if periodic else radius - CONTACT
        high = width if periodic else width - radius + CONTACT
        if not (low <= x[n] <= high) or not (y[n] >= radius - CONTACT):
            return OUTSIDE, n, n, x[n]
        if periodic and x[n] == width:
            return OUTSIDE, n, n, x[n]
    for i in range(count):
        for j in range(i + 1, count):
            gap = math.hypot(separation(x[i], x[j], width, periodic), y[j] - y[i]) - diameter
            if gap < -overlap:
                return OVERLAP_FOUND, i, j, gap
    strict = tally[0] < 0
    for n in range(count):
        state = classify(n, x, y, present, radius, width, periodic, delta, support_gap)
        if state == MOVES:
            return UNSTABLE, n, n, 0.0
        if state == LEVEL_WITH_SUPPORT:
            if strict:
                return LEVEL_FOUND, n, n, 0.0
            tally[0] += 1
        if state == GRAZED_ONLY:
            if strict:
                return GRAZED_FOUND, n, n, 0.0
            tally[1] += 1
    for n in range(count):
        left, right = supports_of(n, x, y, present, radius, width, periodic, support_gap)
        for side in range(2):
            recorded = support_left[n] if side == 0 else support_right[n]
            own = left if side == 0 else right
            if recorded == own:
                continue
            if recorded < 0 or own < 0:
                return BAD_SUPPORT, n, recorded, 0.0
            # Two discs equally near the vertical on one side: either is the support,
            # provided it really is in contact, below, on that side.
            dx_recorded = abs(separation(x[n], x[recorded], width, periodic))
            dx_own = abs(separation(x[n], x[own], width, periodic))
            distance = math.hypot(separation(x[n], x[recorded], width, periodic),
                                  y[recorded] - y[n])
            if (dx_recorded != dx_own or y[recorded] >= y[n]
                    or distance > diameter + support_gap + CONTACT):
                return BAD_SUPPORT, n, recorded, dx_recorded - dx_own
    return OK, -1, -1, 0.0


#: :func:`_check_pile` compiled (all pairs, so O(N^2) per call).
check_pile = njit(_check_pile)

MESSAGES = {
    OVERLAP_FOUND: "discs {disc} and {other} overlap: gap {value:.3e}",
    OUTSIDE: "disc {disc} lies outside the bin (x = {value!r})",
    UNSTABLE: "disc {disc} is not at rest under the avalanche rules",
    BAD_SUPPORT: "disc {disc}: recorded support {other} is not its support",
    LEVEL_FOUND: "disc {disc} sits level with its single support, kept from falling",
    GRAZED_FOUND: "disc {disc} is held only by a disc it grazes",
}


def describe(result) -> str:
    """The message of a :func:`check_pile` result (empty when ``OK``)."""
    code, disc, other, value = result
    if code == OK:
        return ""
    return MESSAGES[code].format(disc=disc, other=other, value=value)
