"""numba's on-disk cache for this project's kernels, stamped with every file a kernel compiles in.

numba keys a cached function on its own source file only: a change to a function it calls from
another module, or to a constant it imports (numba freezes globals into the machine code), is
not seen, and the cache keeps serving the old code (numba's documentation, "Notes on Caching",
its limitations; numba/numba#9563, which would have stamped the other files, was closed). The
project's kernels live in one file and compile in others: the arena's step
(``firmware_sim/batch.py``) calls the EMG30's ``accelerations`` and reads the MD25's ramp
period, the offline loop (``components/core/closed_loop.py``) calls the law kernel of
``components/core/compiled.py``. :func:`depend` names those files; the cache of the kernel's
functions is then stamped with the contents of all of them, so editing any one compiles anew.

How (this project's choice): numba finds a function's cache through the locator classes of
``numba.core.caching`` in order; locators of the same kinds (``NUMBA_CACHE_DIR``, the source's
``__pycache__``, the user-wide folder) are put first, answering only for the files given to
:func:`depend`, with a source stamp that is the SHA-256 of the kernel's file and its
dependencies. Everything else numba caches is left to numba's own locators.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from numba.core import caching

__all__ = ["depend"]

#: The kernel file (absolute path) -> the files its compiled functions depend on.
_DEPENDS: dict[str, tuple[str, ...]] = {}


def depend(kernel_file: str, *files: str) -> None:
    """Stamp the cache of the numba functions defined in ``kernel_file`` with ``files`` too.

    Call it before the functions are decorated (``numba.njit(cache=True)``): numba reads the
    stamp when it sets up a function's cache."""
    _DEPENDS[os.path.abspath(kernel_file)] = tuple(os.path.abspath(f) for f in files)


class _Stamped:
    """The part of a locator that answers for the kernel files only, with their whole stamp."""

    _py_file: str

    def get_source_stamp(self) -> str:
        digest = hashlib.sha256()
        path = os.path.abspath(self._py_file)
        for f in (path, *_DEPENDS[path]):
            digest.update(Path(f).read_bytes())
        return digest.hexdigest()

    @classmethod
    def from_function(cls, py_func, py_file):
        if os.path.abspath(py_file) not in _DEPENDS:
            return None
        return super().from_function(py_func, py_file)


class _UserProvided(_Stamped, caching.UserProvidedCacheLocator):
    pass


class _InTree(_Stamped, caching.InTreeCacheLocator):
    pass


class _UserWide(_Stamped, caching.UserWideCacheLocator):
    pass


caching.CacheImpl._locator_classes[:0] = [_UserProvided, _InTree, _UserWide]
