"""java.util.Random's Gaussian stream, for the one place where sim_lite replays the server's own draws.

The server's fire simulator gives every building its own `java.util.Random(random.seed)` and draws the burn-rate
noise from it (SIMULATION.md §1.4 step 5), so the k-th burning step of every building gets the k-th value of
that one stream. Replaying it lets sim_lite's fires on a kernel seed run as fast or as slow as the kernel's.
The generator is the 48-bit linear congruential one of the Java API documentation, and `nextGaussian` its
polar method, which hands out the second value of each pair on the next call.
"""

from __future__ import annotations

import math

import numpy as np

_MULTIPLIER = 0x5DEECE66D
_ADDEND = 0xB
_MASK = (1 << 48) - 1


def gaussians(seed: int, n: int) -> np.ndarray:
    """The first `n` values of `new java.util.Random(seed).nextGaussian()`."""
    state = (int(seed) ^ _MULTIPLIER) & _MASK

    def bits(k: int) -> int:
        nonlocal state
        state = (state * _MULTIPLIER + _ADDEND) & _MASK
        return state >> (48 - k)

    def next_double() -> float:
        return ((bits(26) << 27) + bits(27)) * (1.0 / (1 << 53))

    out = np.empty(n, dtype=np.float64)
    k = 0
    while k < n:
        while True:
            v1, v2 = 2.0 * next_double() - 1.0, 2.0 * next_double() - 1.0
            s = v1 * v1 + v2 * v2
            if 0.0 < s < 1.0:
                break
        m = math.sqrt(-2.0 * math.log(s) / s)
        out[k] = v1 * m
        if k + 1 < n:
            out[k + 1] = v2 * m
        k += 2
    return out
