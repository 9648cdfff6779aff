"""The one numba decorator the compiled loop uses, so every kernel is compiled the same way.

Fast-math is enabled except for the assumptions that values are finite (``nnan``, ``ninf``): the loop
relies on ``isfinite`` checks to detect divergence, which those flags would remove. Compiled code is
cached on disk, so only the first import on a machine pays for compilation.
"""

from numba import njit

FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}


def kernel(func=None, *, parallel: bool = False):
    """``numba.njit`` with the project's caching and fast-math settings."""
    decorate = njit(cache=True, fastmath=FASTMATH, parallel=parallel)
    return decorate if func is None else decorate(func)
