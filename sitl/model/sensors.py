"""Seeded noise for the compiled loop: measurement noise on the full state and process disturbance.

Every vehicle owns one 64-bit generator state (SplitMix64, Steele et al. 2014) so that its noise does
not depend on how a batch is split across threads: vehicle ``i`` of a batch draws exactly what a single
run with the same seed draws, bit for bit. Normals come from Marsaglia's polar method. Seeds are expanded
with NumPy's ``SeedSequence`` so that neighbouring seeds give unrelated streams.
"""

from __future__ import annotations

import numpy as np

from sitl.contract.layout import N_STATES
from sitl.jit import kernel

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)


SENSOR_STREAM, AIR_STREAM, GROUND_STREAM = 0, 1, 2
"""A vehicle's independent streams of one seed: its sensors and process noise in flight, its air's
turbulence, and its sensors while the motors are off (so that turning turbulence on or up, or standing
longer before arming, leaves every other draw as it was: common random numbers)."""


def rng_states(seeds, stream: int = SENSOR_STREAM) -> np.ndarray:
    """Generator states (uint64) for an iterable of integer seeds, for one of a seed's ``stream``s."""
    spawn = () if stream == SENSOR_STREAM else (int(stream),)
    return np.array(
        [np.random.SeedSequence(int(s), spawn_key=spawn).generate_state(1, dtype=np.uint64)[0] for s in seeds],
        dtype=np.uint64,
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
def normal_pair(state, i):
    """Two independent N(0, 1) draws (Marsaglia's polar method: no trigonometry)."""
    while True:
        a = 2.0 * _next_uniform(state, i) - 1.0
        b = 2.0 * _next_uniform(state, i) - 1.0
        s = a * a + b * b
        if 0.0 < s < 1.0:
            scale = np.sqrt(-2.0 * np.log(s) / s)
            return a * scale, b * scale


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
        first, second = normal_pair(state, i)
        out[pending] = std[pending] * first
        out[k] = std[k] * second
        pending = -1
    if pending >= 0:
        out[pending] = std[pending] * normal_pair(state, i)[0]


def sample_normal(state: np.ndarray, std: np.ndarray, i: int = 0) -> np.ndarray:
    """One draw of the (12,) noise vector with standard deviations ``std``, advancing ``state[i]``."""
    out = np.empty(N_STATES)
    fill_normal(state, i, np.asarray(std, float), out)
    return out
