"""Compiled kernels (numba) and their numpy references; imported lazily by the layers above.

This package's ``__init__`` never imports numba (``import elbowroom`` stays fast and
works without it); :func:`load` imports a kernel module on first use, once, and every
layer that has a ``backend`` argument goes through it: one set of names
(:data:`BACKENDS`), one error message, one warning.

=====================  ===========================================================
module                 kernels
=====================  ===========================================================
:mod:`._jit`           the ``jit`` decorator: numba's on-disk cache keyed also on
                       the IK core's source (see below)
:mod:`.fastik`         the IK core and the pose check compiled, the batch IK loop
:mod:`.fastgeom_numba` the paper step's geometry, margins (``fastgeom`` backend)
:mod:`.fastarcs`       the exact method's feasible sets (``safety.feasible``)
:mod:`.fastdp`         hindsight's recursion, the preview check
:mod:`.fastssm`        the SSM supervisor's separation, limits, path poses, stop plan
:mod:`.fastinputs`     the control step's obstacle range test
=====================  ===========================================================

Compilation and its cache
-------------------------
numba compiles a kernel on its first call and stores the machine code on disk
(``cache=True``), where the next process loads it (about 1/10 of the compile time).
Where: numba's own setting ``NUMBA_CACHE_DIR`` (an environment variable read when
numba is imported) if set, else a ``__pycache__`` folder beside the kernel files if
that is writable, else a user-wide cache folder. A read-only installation therefore
caches in the user's folder; where no folder is writable at all the kernels compile in
memory in every process (:class:`KernelCacheWarning`, once). ``elbowroom warmup``
(or :meth:`~elbowroom.control.avoider.Avoider.warmup`) fills the cache after an
installation.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import warnings

__all__ = [
    "BACKENDS",
    "FallbackWarning",
    "KernelCacheWarning",
    "load",
    "numba_available",
    "warn_fallback",
]

#: Names accepted by every ``backend`` argument: numba when it can be imported
#: (``"auto"``), numba or an ImportError (``"numba"``), the numpy reference (``"numpy"``).
BACKENDS = ("auto", "numba", "numpy")


class FallbackWarning(UserWarning):
    """The control step runs the numpy reference because numba cannot be imported
    (about 15x slower; install numba, a dependency of elbowroom)."""


class KernelCacheWarning(UserWarning):
    """numba found no writable cache folder: the kernels compile in every process."""


_LOADED: dict[str, tuple] = {}  # module name -> (module or None, import error or None)
_WARNED: set[str] = set()


def numba_available() -> bool:
    """True when numba is installed (found without importing it; a broken installation
    still fails in :func:`load`)."""
    if "numba" in sys.modules:
        return sys.modules["numba"] is not None
    return importlib.util.find_spec("numba") is not None


def load(name: str, backend: str = "auto", argument: str = "backend"):
    """The kernel module ``elbowroom._kernels.<name>`` for ``backend``, or None.

    Parameters
    ----------
    name : str
        Module name in this package (``"fastik"``, ``"fastgeom_numba"``, ...).
    backend : {"auto", "numba", "numpy"}
        ``"numpy"`` gives None (the caller runs its numpy reference); ``"auto"`` the
        module, or None when numba cannot be imported; ``"numba"`` the module.
    argument : str
        The caller's argument name, for the error messages.

    Raises
    ------
    InputError
        ``<argument>: expected one of ...`` for an unknown backend.
    ImportError
        For ``"numba"`` when numba (or the module) cannot be imported.
    """
    if not (isinstance(backend, str) and backend in BACKENDS):
        from ..errors import InputError

        raise InputError(f"{argument}: expected one of {BACKENDS}, got {backend!r}")
    if backend == "numpy":
        return None
    if name not in _LOADED:
        try:
            module = importlib.import_module(f"{__name__}.{name}")
        except ImportError as exc:
            _LOADED[name] = (None, exc)
        else:
            _LOADED[name] = (module, None)
    module, exc = _LOADED[name]
    if module is None and backend == "numba":
        raise ImportError(
            f"{argument}: 'numba' needs numba, a dependency of elbowroom: pip install numba"
            f" (import failed: {exc})"
        ) from exc
    return module


def warn_fallback(where: str) -> None:
    """Warn once per ``where`` that the numpy reference runs instead of the kernels."""
    if where in _WARNED:
        return
    _WARNED.add(where)
    warnings.warn(
        f"{where}: numba cannot be imported, the numpy reference runs instead"
        " (about 15x slower; pip install numba)",
        FallbackWarning,
        stacklevel=3,
    )
