r"""The ``jit`` decorator of every kernel: numba's cache keyed also on what it inlines.

numba's on-disk cache (``cache=True``) files a compiled kernel under its own source
file and keys it on that file's time stamp and the function's own bytecode. A kernel
that calls the IK core of :mod:`elbowroom.kinematics._ik_core` (another file) has the
core compiled into its machine code, so an edit of the core alone would leave every
cached caller stale. Therefore :func:`make_jit` adds a *digest* to the cache key of
each kernel it decorates: SHA-256 over

* the source of every file in :data:`DEPENDENCIES` (the core, and :mod:`.fastik`,
  whose compiled functions the other kernel files call), and
* the number-valued globals of the decorating module (the constants numba freezes
  into the machine code, including those imported from the reference modules).

A change of any of them misses the cache and recompiles; nothing else does (a
comment in ``safety/volume.py`` recompiles nothing). ``tests/test_kernels.py``
checks this end to end with a kernel that inlines a core from another file.

The digest enters through numba's ``FunctionCache._index_key`` (the key numba
already builds from the bytecode and the closure): the one internal of numba used
here. Where no cache folder is writable the kernels compile in memory
(:class:`~elbowroom._kernels.KernelCacheWarning`, once).
"""

from __future__ import annotations

import hashlib
import pathlib
import warnings

import numba
from numba.core.caching import FunctionCache

from ..kinematics import _ik_core

__all__ = ["DEPENDENCIES", "digest", "make_jit"]

#: Files whose code is compiled into kernels of other files (module docstring).
DEPENDENCIES = (
    pathlib.Path(_ik_core.__file__),
    pathlib.Path(__file__).with_name("fastik.py"),
)

#: Options of every kernel: no fastmath (bitwise stable results, IEEE comparisons),
#: numpy's error model (a division by zero gives inf/nan as in the numpy reference
#: instead of raising; every such value is guarded as there).
OPTIONS = {"fastmath": False, "error_model": "numpy"}


def digest(namespace: dict, files=DEPENDENCIES) -> str:
    """SHA-256 of the ``files``' bytes and of the number-valued entries of ``namespace``."""
    h = hashlib.sha256()
    for path in files:
        h.update(pathlib.Path(path).read_bytes())
    for key in sorted(namespace):
        value = namespace[key]
        if isinstance(value, bool | int | float) and not key.startswith("__"):
            h.update(f"{key}={value!r};".encode())
    return h.hexdigest()


class _DigestCache(FunctionCache):
    """numba's function cache with ``digest`` appended to every index key."""

    def __init__(self, py_func, key: str) -> None:
        super().__init__(py_func)
        self._elbowroom_digest = key

    def _index_key(self, sig, codegen):
        return (*super()._index_key(sig, codegen), self._elbowroom_digest)


_CACHE_WARNED: list[bool] = []


def make_jit(namespace: dict, files=DEPENDENCIES):
    """The decorator ``jit(fn)`` for the kernels of the module whose globals are
    ``namespace`` (call it after the module's imports and constants).

    ``jit(fn)`` is ``numba.njit(**OPTIONS)(fn)`` cached on disk under the key of
    numba plus :func:`digest` (``namespace``, ``files``). ``jit.inline(fn)``, under the
    same key, also compiles ``fn`` into every kernel that calls it (numba's
    ``inline="always"``, at the level of numba's IR) instead of calling it: for the
    small geometry blocks called per obstacle element, whose call costs several times
    their arithmetic (array views passed as structs, reference counts); the results
    are the same operations, bit for bit. Called from Python it is an ordinary kernel.
    """
    key = digest(namespace, files)

    def compile_with(options):
        def decorate(fn):
            dispatcher = numba.njit(**options)(fn)
            try:
                dispatcher._cache = _DigestCache(fn, key)
            except RuntimeError as exc:  # no writable cache folder anywhere
                if not _CACHE_WARNED:
                    from . import KernelCacheWarning

                    _CACHE_WARNED.append(True)
                    warnings.warn(
                        f"numba kernels compile in memory in every process: {exc}"
                        " (set NUMBA_CACHE_DIR to a writable folder)",
                        KernelCacheWarning,
                        stacklevel=2,
                    )
            return dispatcher

        return decorate

    jit = compile_with(OPTIONS)
    jit.inline = compile_with({**OPTIONS, "inline": "always"})
    return jit
