"""The one numba decorator the compiled loop uses, so every kernel is compiled and cached the same way.

Fast-math is enabled except for the assumptions that values are finite (``nnan``, ``ninf``): the loop
relies on ``isfinite`` checks to detect divergence, which those flags would remove. Compiled code is
cached on disk, so only the first run on a machine pays for compilation.

Numba keys a cached kernel on its own source file only, but a kernel also bakes in what it imports from
other modules: state indices (:mod:`sitl.contract.layout`), the plant-row layout, the kernels it calls in
other subpackages. :class:`PackageSourceLocator` therefore stamps every kernel of this package with a
digest of *all* the package's sources: after any change, numba finds the stamp stale and compiles
afresh, overwriting the old entry. Nothing is deleted, at import or ever.
"""

from __future__ import annotations

import hashlib
from functools import lru_cache
from pathlib import Path

from numba import config as numba_config
from numba import njit
from numba.core import caching

FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}
PACKAGE_DIR = Path(__file__).parent
NUMBA_LOCATORS = ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator", "IPythonCacheLocator",
                  "ZipCacheLocator")
"""Numba's own locators, in its order: they keep serving every function that is not this package's."""


def sources_digest(package_dir: Path = PACKAGE_DIR) -> str:
    """SHA-256 over the names and contents of every ``.py`` file below ``package_dir``, in sorted order."""
    digest = hashlib.sha256()
    for source in sorted(package_dir.rglob("*.py")):
        digest.update(source.relative_to(package_dir).as_posix().encode())
        digest.update(source.read_bytes())
    return digest.hexdigest()


@lru_cache(maxsize=1)
def _package_digest() -> str:
    return sources_digest()


class PackageSourceLocator(caching.InTreeCacheLocator):
    """Numba's in-tree cache (``__pycache__`` beside each module), stamped with the whole package's sources."""

    def get_source_stamp(self):
        return (super().get_source_stamp(), _package_digest())

    @classmethod
    def from_function(cls, py_func, py_file):
        try:
            Path(py_file).resolve().relative_to(PACKAGE_DIR.resolve())
        except ValueError:
            return None  # not one of ours: numba's own locators take it
        return super().from_function(py_func, py_file)


def _install_locator() -> None:
    """Put :class:`PackageSourceLocator` first in numba's locator list (``NUMBA_CACHE_LOCATOR_CLASSES``),
    unless the user chose the locators."""
    if not numba_config.CACHE_LOCATOR_CLASSES:
        numba_config.CACHE_LOCATOR_CLASSES = ",".join((f"{__name__}.PackageSourceLocator", *NUMBA_LOCATORS))


_install_locator()


def kernel(func=None, *, parallel: bool = False, allocates: bool = False):
    """``numba.njit`` with the project's caching and fast-math settings.

    The per-tick kernels allocate nothing, so they are compiled without numba's reference counting
    (``_nrt=False``): with it, every array a call passes or a row it takes was counted up and down
    atomically, which cost about 40 % of a closed-loop tick. A kernel that allocates (``np.zeros``, a
    ``copy()``) says so with ``allocates=True`` (a parallel one always counts); one that does not and
    allocates anyway fails to compile, loudly.
    """
    decorate = njit(cache=True, fastmath=FASTMATH, parallel=parallel, _nrt=allocates or parallel)
    return decorate if func is None else decorate(func)
