"""Seeded noise for the compiled loop: measurement noise on the full state and process disturbance.

Every vehicle owns one 64-bit generator state (SplitMix64, Steele et al. 2014) so that its noise does
not depend on how a batch is split across threads: vehicle ``i`` of a batch draws exactly what a single
run with the same seed draws, bit for bit. Normals come from the Box-Muller transform. Seeds are expanded
with NumPy's ``SeedSequence`` so that neighbouring seeds give unrelated streams.
"""

from __future__ import annotations

import numpy as np

from .frames import N_STATES
from .jit import kernel

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_TWO_PI = 2.0 * np.pi


def rng_states(seeds) -> np.ndarray:
    """Generator states (uint64) for an iterable of integer seeds."""
    return np.array(
        [np.random.SeedSequence(int(s)).generate_state(1, dtype=np.uint64)[0] for s in seeds], dtype=np.uint64
    )


@kernel
def _next_uniform(state, i):
    """A uniform draw in (0, 1) from generator ``state[i]``."""
    state[i] += _GOLDEN
    z = state[i]
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    z = z ^ (z >> _S31)
    return ((z >> _S11) + 0.5) * (1.0 / 9007199254740992.0)


@kernel
def fill_normal(state, i, std, out):
    """``out[k] = std[k] * N(0, 1)`` from generator ``state[i]``, drawing only where ``std[k] != 0``."""
    pending = -1
    for k in range(out.shape[0]):
        out[k] = 0.0
        if std[k] == 0.0:
            continue
        if pending < 0:
            pending = k
            continue
        r = np.sqrt(-2.0 * np.log(_next_uniform(state, i)))
        a = _TWO_PI * _next_uniform(state, i)
        out[pending] = std[pending] * r * np.cos(a)
        out[k] = std[k] * r * np.sin(a)
        pending = -1
    if pending >= 0:
        r = np.sqrt(-2.0 * np.log(_next_uniform(state, i)))
        out[pending] = std[pending] * r * np.cos(_TWO_PI * _next_uniform(state, i))


def sample_normal(state: np.ndarray, std: np.ndarray, i: int = 0) -> np.ndarray:
    """One draw of the (12,) noise vector with standard deviations ``std``, advancing ``state[i]``."""
    out = np.empty(N_STATES)
    fill_normal(state, i, np.asarray(std, float), out)
    return out
