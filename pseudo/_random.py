"""A small counter-based random generator for numba kernels (splitmix64).

Kernels draw from an explicit state (a ``np.uint64`` array of length 1) that
the public wrapper seeds from a ``numpy.random.Generator``.  Nothing depends
on numba's hidden global generator, so a kernel's output is a function of its
arguments alone, which is what makes checkpoints exact.

splitmix64 is Steele, Lea and Flood (2014), "Fast splittable pseudorandom
number generators"; it passes BigCrush and is more than enough to shuffle an
update order or toss the lattice's coin.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from engine_api import InputError

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_TWO_POW_M53 = 1.0 / 9007199254740992.0


def new_state(seed: int) -> np.ndarray:
    """A generator state from a non-negative integer seed below 2**64."""
    if not 0 <= int(seed) < 2**64:
        raise InputError(f"seed must be in [0, 2**64), got {seed}")
    return np.array([int(seed)], dtype=np.uint64)


@njit(cache=True)
def mix64(z):
    """The splitmix64 output function: 64 well-mixed bits from a 64-bit counter."""
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


@njit(cache=True)
def next_u64(state):
    """Advance ``state`` and return 64 random bits."""
    state[0] += _GOLDEN
    return mix64(state[0])


@njit(cache=True)
def counter_uniform01(key):
    """A float64 uniform on [0, 1) from the counter ``key`` (no state; same key, same value)."""
    return float(mix64(key) >> _S11) * _TWO_POW_M53


@njit(cache=True)
def uniform01(state):
    """A float64 uniform on [0, 1) with 53 random bits."""
    return float(next_u64(state) >> _S11) * _TWO_POW_M53


@njit(cache=True)
def uniform_index(state, n):
    """An integer uniform on ``0 .. n-1`` (bias below 2**-53 n, negligible here)."""
    return int(uniform01(state) * n)


@njit(cache=True)
def shuffle(values, count, state):
    """Fisher-Yates shuffle of ``values[:count]`` in place."""
    for i in range(count - 1, 0, -1):
        j = uniform_index(state, i + 1)
        tmp = values[i]
        values[i] = values[j]
        values[j] = tmp
