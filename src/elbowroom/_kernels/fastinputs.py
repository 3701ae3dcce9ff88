"""The control step's input checks compiled (numba): the obstacle range test.

:func:`in_range` is the loop of :meth:`elbowroom.control.inputs.InputReader._in_range`
over the per-element test :func:`elbowroom.control.inputs.element_kept`, compiled as it
is (one source: the same function object, so the same comparisons;
``tests/test_avoider_glue.py`` checks both on NaN, Inf, out-of-range and origin
elements). A few elements cost ~4 us in plain floats, ~0.3 us here.

Imported lazily by :class:`~elbowroom.control.inputs.InputReader` (numba installed);
``import elbowroom`` never imports it.
"""

from __future__ import annotations

from pathlib import Path

from ..control import inputs as _inputs
from ._jit import DEPENDENCIES, make_jit

__all__ = ["in_range"]

# The cache key covers the source compiled in (control/inputs.py's element_kept).
_jit = make_jit(globals(), (*DEPENDENCIES, Path(_inputs.__file__)))

element_kept = _jit(_inputs.element_kept)


@_jit
def in_range(segs, limit, drop_origin, keep):  # pragma: no cover - compiled
    """:func:`element_kept` of every element of ``segs`` (K, 2, 3) into ``keep`` (K,)
    bool; returns how many are not kept."""
    bad = 0
    for k in range(segs.shape[0]):
        ok = element_kept(
            segs[k, 0, 0], segs[k, 0, 1], segs[k, 0, 2], segs[k, 1, 0], segs[k, 1, 1],
            segs[k, 1, 2], limit, drop_origin,
        )  # fmt: skip
        keep[k] = ok
        if not ok:
            bad += 1
    return bad
