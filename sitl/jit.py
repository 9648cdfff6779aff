"""The one numba decorator the compiled loop uses, so every kernel is compiled the same way.

Fast-math is enabled except for the assumptions that values are finite (``nnan``, ``ninf``): the loop
relies on ``isfinite`` checks to detect divergence, which those flags would remove. Compiled code is
cached on disk, so only the first import on a machine pays for compilation.

Numba's cache is keyed on each kernel's own source file, but a kernel also bakes in the constants it
imports from other modules (state indices, plant-row layout). :func:`drop_stale_cache` therefore keys
the whole cache on the source of every module of the package and empties it when any of them changes.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from numba import njit

FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}
PACKAGE_DIR = Path(__file__).parent
CACHE_DIR = PACKAGE_DIR / "__pycache__"
STAMP_NAME = "numba-sources.sha256"


def drop_stale_cache(package_dir: Path = PACKAGE_DIR, cache_dir: Path = CACHE_DIR) -> bool:
    """Delete cached kernels compiled from other sources than the package's current ones.

    Returns True when files were deleted. Silently does nothing where the cache is not writable
    (numba then compiles without caching, or uses its own fallback directory).
    """
    digest = hashlib.sha256()
    for source in sorted(package_dir.glob("*.py")):
        digest.update(source.name.encode())
        digest.update(source.read_bytes())
    stamp = cache_dir / STAMP_NAME
    current = digest.hexdigest()
    try:
        if stamp.is_file() and stamp.read_text() == current:
            return False
        stale = [*cache_dir.glob("*.nbi"), *cache_dir.glob("*.nbc")] if cache_dir.is_dir() else []
        for path in stale:
            path.unlink(missing_ok=True)
        cache_dir.mkdir(exist_ok=True)
        stamp.write_text(current)
        return bool(stale)
    except OSError:
        return False


drop_stale_cache()


def kernel(func=None, *, parallel: bool = False):
    """``numba.njit`` with the project's caching and fast-math settings."""
    decorate = njit(cache=True, fastmath=FASTMATH, parallel=parallel)
    return decorate if func is None else decorate(func)
