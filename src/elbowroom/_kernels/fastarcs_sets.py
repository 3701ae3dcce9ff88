"""Compiled interval sets of the exact method's kernels (part of :mod:`.fastarcs`).

The arc-set kernels (``(n, 2)`` arrays of sorted, disjoint, non-touching closed
intervals of :math:`[-\\pi, \\pi]`, the representation of
:class:`~elbowroom.safety.arcs.ArcSet`): merge, intersection, the superlevel sets of
sinusoids and the joint bands built from them; and the constants every part of
:mod:`.fastarcs` shares. References: :mod:`elbowroom.safety.arcs` and
:mod:`elbowroom.safety.joint_limits` (``tests/test_fastarcs.py``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..safety.clearance import _N_COARSE, _SPLIT
from . import fastgeom_numba
from ._jit import DEPENDENCIES, make_jit

#: The reference's 32-way grids as bit counts (clearance._N_COARSE, clearance._SPLIT).
COARSE_BITS = _N_COARSE.bit_length() - 1
SPLIT_BITS = _SPLIT.bit_length() - 1

#: Status codes of :func:`~.fastarcs.clearance` and :func:`~.fastarcs.feasible` beyond
#: the IK's.
BAD_OBSTACLE = -1  # an obstacle coordinate is NaN or Inf (the caller raises)

PI = math.pi
TWO_PI = 2.0 * math.pi

#: Capacity of the interval arrays of the joint-limit sets: 12 sinusoid superlevel
#: sets have at most 24 boundary points, so at most 13 pieces.
JCAP = 64

#: The parts of :mod:`.fastarcs` (one compilation unit: their kernels call each other).
PARTS = ("fastarcs_sets", "fastarcs_joints", "fastarcs_bounds", "fastarcs_refine", "fastarcs")
#: What every part's cache is keyed on (:func:`~._jit.make_jit`): the parts' sources and
#: what they compile in (the IK core, fastik, fastgeom_numba's margins), so an edit of
#: any part recompiles all of them, as when they were one file.
FILES = (
    *DEPENDENCIES,
    *(Path(__file__).with_name(f"{name}.py") for name in PARTS),
    Path(fastgeom_numba.__file__),
)

# The constants are the reference modules' own (one definition each); numba freezes
# them into the machine code, and make_jit keys the cache on their values and FILES.
_jit = make_jit(globals(), FILES)


# --------------------------------------------------------------------------- interval sets


@_jit
def _wrap_low(a):
    """``arcs._wrap_low``: angle wrapped to [-pi, pi)."""
    if -PI <= a < PI:
        return a
    w = np.fmod(a + PI, TWO_PI)
    if w < 0.0:
        w += TWO_PI
    w -= PI
    return -PI if w >= PI else w


@_jit
def merge(iv, n):
    """Sort (stable) and merge overlapping or touching intervals ``iv[:n]`` in place.

    ``arcs._merge``; returns the new count.
    """
    for i in range(1, n):  # insertion sort by start: stable, n is small
        lo, hi = iv[i, 0], iv[i, 1]
        j = i - 1
        while j >= 0 and iv[j, 0] > lo:
            iv[j + 1, 0], iv[j + 1, 1] = iv[j, 0], iv[j, 1]
            j -= 1
        iv[j + 1, 0], iv[j + 1, 1] = lo, hi
    if n <= 1:
        return n
    m = 0
    cur_hi = iv[0, 1]
    for i in range(1, n):
        if iv[i, 0] > cur_hi:
            iv[m, 1] = cur_hi
            m += 1
            iv[m, 0] = iv[i, 0]
            cur_hi = iv[i, 1]
        elif iv[i, 1] > cur_hi:
            cur_hi = iv[i, 1]
    iv[m, 1] = cur_hi
    return m + 1


@_jit
def _grow(iv, need):
    """``iv`` or a copy with room for ``need`` rows."""
    if need <= iv.shape[0]:
        return iv
    out = np.empty((max(need, 2 * iv.shape[0]), 2))
    out[: iv.shape[0]] = iv
    return out


@_jit
def intersect(a, na, b, nb, out):
    """``ArcSet.intersect``: pairwise overlaps of ``a[:na]`` and ``b[:nb]``, merged.

    Writes into ``out`` (which may need ``na * nb`` rows; a grown copy is returned
    when it has fewer) and returns ``(out, count)``.
    """
    if na == 0 or nb == 0:
        return out, 0
    m = 0
    for i in range(na):
        for j in range(nb):
            lo = a[i, 0] if a[i, 0] >= b[j, 0] else b[j, 0]
            hi = a[i, 1] if a[i, 1] <= b[j, 1] else b[j, 1]
            if lo <= hi:
                if m >= out.shape[0]:
                    out = _grow(out, m + 1)
                out[m, 0] = lo
                out[m, 1] = hi
                m += 1
    return out, merge(out, m)


@_jit
def _copy(src, n, dst):
    for i in range(n):
        dst[i, 0] = src[i, 0]
        dst[i, 1] = src[i, 1]
    return n


@_jit
def _set_full(out):
    out[0, 0] = -PI
    out[0, 1] = PI
    return 1


@_jit
def _arc(start, end, out):
    """``ArcSet([(start, end)])`` into ``out``; returns the count (1 or 2)."""
    width = end - start
    if width >= TWO_PI:
        return _set_full(out)
    if width < 0.0:
        width = np.fmod(width, TWO_PI) + TWO_PI
        if width >= TWO_PI:
            width = 0.0
    s = _wrap_low(start)
    e = s + width
    if e <= PI:
        out[0, 0], out[0, 1] = s, e
        return 1
    out[0, 0], out[0, 1] = s, PI
    out[1, 0], out[1, 1] = -PI, min(e - TWO_PI, PI)
    return merge(out, 2)


@_jit
def _superlevel(a, b, c, t, out):
    """``joint_limits._superlevel``: {alpha : a sin + b cos + c >= t} into ``out``."""
    rho = math.hypot(a, b)
    if rho == 0.0:
        return _set_full(out) if c >= t else 0
    k = (t - c) / rho
    if k > 1.0:
        return 0
    if k <= -1.0:
        return _set_full(out)
    phi = math.atan2(a, b)
    half = math.acos(k)
    return _arc(phi - half, phi + half, out)


@_jit
def _cos_band(ca, cb, cc, g, lo, hi, out, s1, s2):
    """``joint_limits._cos_band``: q = g acos(c(alpha)) in [lo, hi]; scratch s1, s2."""
    if g > 0:
        amin, amax = max(lo, 0.0), min(hi, PI)
    else:
        amin, amax = max(-hi, 0.0), min(-lo, PI)
    if amin > amax:
        return 0
    n = _set_full(out)
    if amin > 0.0:
        k = _superlevel(-ca, -cb, -cc, -math.cos(amin), s1)
        s2, m = intersect(out, n, s1, k, s2)
        n = _copy(s2, m, out)
    if amax < PI:
        k = _superlevel(ca, cb, cc, math.cos(amax), s1)
        s2, m = intersect(out, n, s1, k, s2)
        n = _copy(s2, m, out)
    return n


@_jit
def _angle_band(y, x, lo, hi, out, s1, s2):
    """``joint_limits._angle_band``: atan2(Y, X) in [lo, hi]; ``y``, ``x``: (a, b, c)."""
    lo, hi = max(lo, -PI), min(hi, PI)
    if lo > hi:
        return 0
    if hi - lo >= TWO_PI:
        return _set_full(out)
    sl, cl = -math.sin(lo), math.cos(lo)
    sh, ch = math.sin(hi), math.cos(hi)
    n1 = _superlevel(sl * x[0] + cl * y[0], sl * x[1] + cl * y[1], sl * x[2] + cl * y[2], 0.0, s1)
    n2 = _superlevel(sh * x[0] - ch * y[0], sh * x[1] - ch * y[1], sh * x[2] - ch * y[2], 0.0, s2)
    if hi - lo <= PI:
        out, n = intersect(s1, n1, s2, n2, out)
        return n
    n = _copy(s1, n1, out)
    n += _copy(s2, n2, out[n:])
    return merge(out, n)
