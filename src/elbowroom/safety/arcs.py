r"""Unions of closed arcs on the circle of arm angles.

An :class:`ArcSet` is a finite union of closed arcs of the circle
:math:`S^1 = \mathbb{R} / 2\pi`, used for the sets of feasible arm angles.
Angles are returned in :math:`(-\pi, \pi]`; any real angle is accepted.

Representation: a sorted array of disjoint, non-touching closed intervals
``[lo, hi]`` of the line segment :math:`[-\pi, \pi]`, where the end points
:math:`-\pi` and :math:`\pi` are the same point of the circle. An arc that crosses
:math:`\pi` is stored as the two pieces ``[a, pi]`` and ``[-pi, b]``; every method
treats them as one arc (the circle arc from ``a`` to ``b + 2 pi``).

The complement of a closed set is open; :meth:`ArcSet.complement` returns its
closure (boundary points belong to both a set and its complement), so the
complement of a set of isolated points is the full circle.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from .._checks import finite_scalar
from ..errors import InputError

__all__ = ["TWO_PI", "ArcSet", "circular_distance", "wrap_angle"]

TWO_PI = 2.0 * math.pi
_PI = math.pi


def wrap_angle(angle):
    """Angle(s) wrapped to (-pi, pi], rad (float in, float out; arrays elementwise).

    >>> wrap_angle(3 * np.pi / 2)
    -1.5707963267948966
    >>> wrap_angle(-np.pi)
    3.141592653589793
    """
    if isinstance(angle, float):  # plain-float path, the same arithmetic
        return _wrap(float(angle))
    a = np.asarray(angle, dtype=float)
    w = np.remainder(a + _PI, TWO_PI) - _PI  # [-pi, pi] (pi only by rounding)
    w = np.where(w <= -_PI, _PI, w)
    w = np.where((a > -_PI) & (a <= _PI), a, w)  # exact for angles already in range
    return float(w) if w.ndim == 0 else w


def _finite(value, name: str) -> float:
    """:func:`~elbowroom._checks.finite_scalar`, a finite float unchanged without the call."""
    if type(value) is float and value - value == 0.0:
        return value
    return finite_scalar(value, name)


def _wrap(a: float) -> float:
    """:func:`wrap_angle` of one float (Python's ``%`` is numpy's ``remainder``)."""
    if -_PI < a <= _PI:
        return a
    w = (a + _PI) % TWO_PI - _PI
    return _PI if w <= -_PI else w


def _wrap_low(a: float) -> float:
    """Scalar angle wrapped to [-pi, pi) (unchanged if already there)."""
    if -_PI <= a < _PI:
        return a
    w = math.fmod(a + _PI, TWO_PI)
    if w < 0.0:
        w += TWO_PI
    w -= _PI
    return -_PI if w >= _PI else w


def circular_distance(a, b):
    """Distance on the circle, |wrap(a - b)| in [0, pi], rad.

    >>> round(circular_distance(3.0, -3.0), 12)
    0.28318530718
    """
    if isinstance(a, float) and isinstance(b, float):
        return abs(_wrap(float(a) - float(b)))
    d = np.abs(wrap_angle(np.asarray(a, dtype=float) - np.asarray(b, dtype=float)))
    return float(d) if np.ndim(d) == 0 else d


class ArcSet:
    """A union of closed arcs on the circle (immutable).

    Parameters
    ----------
    arcs : iterable of (start, end)
        Each arc runs counterclockwise from ``start`` to ``end``, rad. Its width
        is ``end - start`` when ``0 <= end - start < 2 pi``, the full circle when
        ``end - start >= 2 pi``, and ``(end - start) mod 2 pi`` when
        ``end < start`` (so ``(3, -3)`` is the arc of width ``2 pi - 6`` through
        pi). ``(a, a)`` is the single point ``a``. Overlapping or touching arcs
        are merged.

    Examples
    --------
    >>> s = ArcSet([(3.0, -3.0), (0.0, 1.0)])
    >>> s.contains(np.pi), s.contains(2.0)
    (True, False)
    >>> round(s.measure, 6)
    1.283185
    >>> s.component(-3.1)
    (3.0, 3.2831853071795862)
    >>> round(s.nearest_in_component(-2.0, np.pi), 6)
    -3.0
    """

    __slots__ = ("_comp", "_iv", "_pieces")

    #: Above this many pairs :meth:`intersect` uses numpy; below, plain floats.
    _SMALL = 64

    def __init__(self, arcs: Iterable = ()) -> None:
        pieces = []
        for k, arc in enumerate(arcs):
            try:
                start, end = arc
            except (TypeError, ValueError) as exc:
                msg = f"arcs: item {k} must be a pair (start, end), got {arc!r}"
                raise InputError(msg) from exc
            start = finite_scalar(start, f"arcs[{k}].start")
            end = finite_scalar(end, f"arcs[{k}].end")
            width = end - start
            if width >= TWO_PI:
                pieces = [(-_PI, _PI)]
                break
            if width < 0.0:
                width = math.fmod(width, TWO_PI) + TWO_PI
                if width >= TWO_PI:  # rounding of a width that is a multiple of 2 pi
                    width = 0.0
            s = _wrap_low(start)
            e = s + width
            if e <= _PI:
                pieces.append((s, e))
            else:
                pieces.append((s, _PI))
                pieces.append((-_PI, min(e - TWO_PI, _PI)))
        self._iv = _merge(np.array(pieces, dtype=float).reshape(-1, 2))
        self._pieces = None

    # ------------------------------------------------------------------ constructors
    @classmethod
    def _from_intervals(cls, iv: np.ndarray) -> ArcSet:
        """From intervals (n, 2) inside [-pi, pi] (unsorted, possibly overlapping)."""
        out = cls.__new__(cls)
        out._iv = _merge(np.asarray(iv, dtype=float).reshape(-1, 2))
        out._pieces = None
        return out

    @classmethod
    def _from_canonical(cls, iv: np.ndarray) -> ArcSet:
        """From intervals (n, 2) already sorted, disjoint and not touching (trusted).

        For compiled kernels that return this representation; no copy, no merge.
        """
        out = cls.__new__(cls)
        out._iv = iv
        out._pieces = None
        return out

    def _list(self) -> list:
        """The intervals as a list of [lo, hi] floats (cached: the set is immutable).

        The scalar queries loop over it: a handful of intervals in plain floats
        costs less than numpy's per-call overhead.
        """
        if self._pieces is None:
            self._pieces = self._iv.tolist()
        return self._pieces

    @classmethod
    def full(cls) -> ArcSet:
        """The whole circle."""
        return cls._from_intervals(np.array([[-_PI, _PI]]))

    @classmethod
    def empty(cls) -> ArcSet:
        """The empty set."""
        return cls._from_intervals(np.empty((0, 2)))

    # ------------------------------------------------------------------ properties
    @property
    def intervals(self) -> np.ndarray:
        """The linear pieces, shape (n, 2), sorted, inside [-pi, pi] (read-only copy)."""
        return self._iv.copy()

    @property
    def is_empty(self) -> bool:
        """No angle belongs to the set."""
        return self._iv.shape[0] == 0

    @property
    def is_full(self) -> bool:
        """Every angle belongs to the set."""
        return self._iv.shape[0] == 1 and self._iv[0, 0] <= -_PI and self._iv[0, 1] >= _PI

    @property
    def measure(self) -> float:
        """Total angular width, rad, in [0, 2 pi]."""
        iv = self._iv
        if iv.shape[0] < 8:  # numpy sums fewer than 8 terms one after the other: the same
            total = 0.0
            for lo, hi in self._list():
                total += hi - lo
            return total
        return float(np.sum(iv[:, 1] - iv[:, 0]))

    @property
    def _wraps(self) -> bool:
        """The first and last pieces are one arc through pi."""
        iv = self._iv
        return iv.shape[0] >= 2 and iv[0, 0] <= -_PI and iv[-1, 1] >= _PI

    @property
    def arcs(self) -> list[tuple[float, float]]:
        """The arcs as (start, end), start in [-pi, pi), end - start in [0, 2 pi].

        An arc through pi has ``end > pi``.
        """
        if self.is_full:
            return [(-_PI, _PI)]
        iv = self._iv
        if self._wraps:
            body = [(float(a), float(b)) for a, b in iv[1:-1]]
            return [*body, (float(iv[-1, 0]), float(iv[0, 1]) + TWO_PI)]
        return [(float(a), float(b)) for a, b in iv]

    def __len__(self) -> int:
        """Number of arcs (an arc through pi counts once)."""
        return len(self.arcs) if not self.is_empty else 0

    def __repr__(self) -> str:
        if self.is_full:
            return "ArcSet.full()"
        inner = ", ".join(f"({a:.6g}, {b:.6g})" for a, b in self.arcs)
        return f"ArcSet([{inner}])"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ArcSet):
            return NotImplemented
        return self._iv.shape == other._iv.shape and bool(np.all(self._iv == other._iv))

    __hash__ = None  # type: ignore[assignment]

    # ------------------------------------------------------------------ queries
    def contains(self, alpha):
        """Membership of angle(s) alpha, rad (bool, or bool array of alpha's shape)."""
        if isinstance(alpha, float):
            return self._contains1(float(alpha))
        a = np.asarray(alpha, dtype=float)
        x = np.remainder(a + _PI, TWO_PI) - _PI  # [-pi, pi]
        x = np.where(x >= _PI, -_PI, x)  # [-pi, pi)
        x = np.where((a >= -_PI) & (a < _PI), a, x)  # exact for angles already in range
        inside = self._in_linear(x)
        inside |= (x == -_PI) & self._in_linear(np.full_like(x, _PI))
        return bool(inside) if inside.ndim == 0 else inside

    def _contains1(self, a: float) -> bool:
        """:meth:`contains` of one float (same reduction to [-pi, pi), plain floats)."""
        if -_PI <= a < _PI:
            x = a
        else:
            x = (a + _PI) % TWO_PI - _PI
            if x >= _PI:
                x = -_PI
        for lo, hi in self._list():
            if lo <= x <= hi or (x == -_PI and lo <= _PI <= hi):
                return True
        return False

    def _in_linear(self, x: np.ndarray) -> np.ndarray:
        iv = self._iv
        if iv.shape[0] == 0:
            return np.zeros(x.shape, dtype=bool)
        idx = np.searchsorted(iv[:, 0], x, side="right") - 1
        ok = idx >= 0
        idx_safe = np.where(ok, idx, 0)
        return ok & (x <= iv[idx_safe, 1])

    def component(self, alpha: float) -> tuple[float, float] | None:
        """The arc containing alpha as (start, end) with end - start in [0, 2 pi], or None.

        ``start`` is in [-pi, pi); an arc through pi has ``end > pi``; the full
        circle is ``(-pi, pi)``.
        """
        alpha = _finite(alpha, "alpha")
        memo = getattr(self, "_comp", None)  # the last query (the set is immutable)
        if memo is not None and memo[0] == alpha:
            return memo[1]
        comp = self._component(alpha)
        self._comp = (alpha, comp)
        return comp

    def _component(self, alpha: float):
        """:meth:`component` of a finite float."""
        if not self.contains(alpha):
            return None
        if self.is_full:
            return (-_PI, _PI)
        x = _wrap_low(alpha)
        pieces = self._list()
        last = len(pieces) - 1
        i = next((k for k, (lo, hi) in enumerate(pieces) if lo <= x <= hi), last)
        # (no hit: x = -pi inside [a, pi], the last piece)
        if self._wraps and i in (0, last):
            return (pieces[-1][0], pieces[0][1] + TWO_PI)
        return (pieces[i][0], pieces[i][1])

    def nearest(self, alpha: float) -> float | None:
        """The member angle closest to alpha (circular distance), in (-pi, pi], or None if empty.

        Ties go to the smaller end point of the stored intervals.
        """
        alpha = _finite(alpha, "alpha")
        if self.is_empty:
            return None
        if self._contains1(alpha):
            return _wrap(alpha)
        best, best_d = 0.0, math.inf
        for piece in self._list():
            for end in piece:
                d = abs(_wrap(end - alpha))
                if d < best_d:  # the first of equal distances, as np.argmin
                    best, best_d = end, d
        return _wrap(best)

    def nearest_in_component(self, target: float, start: float) -> float | None:
        """The member nearest ``target`` inside the arc that contains ``start``.

        Returns ``target`` (wrapped) if it lies in that arc, else the arc's end
        point closer to ``target`` on the circle (ties: the arc's start), in
        (-pi, pi]; None if ``start`` is not a member.
        """
        target = _finite(target, "target")
        comp = self.component(start)
        if comp is None:
            return None
        lo, hi = comp
        if hi - lo >= TWO_PI or (target - lo) % TWO_PI <= hi - lo:
            return wrap_angle(target)
        d_lo = circular_distance(target, lo)
        d_hi = circular_distance(target, hi)
        return wrap_angle(lo if d_lo <= d_hi else hi)

    # ------------------------------------------------------------------ set algebra
    def intersect(self, other: ArcSet) -> ArcSet:
        """Angles in both sets."""
        a, b = self._iv, other._iv
        if a.shape[0] == 0 or b.shape[0] == 0:
            return ArcSet.empty()
        if a.shape[0] * b.shape[0] <= self._SMALL:
            return _intersect_small(self._list(), other._list())
        lo = np.maximum(a[:, None, 0], b[None, :, 0])
        hi = np.minimum(a[:, None, 1], b[None, :, 1])
        keep = lo <= hi
        return ArcSet._from_intervals(np.stack([lo[keep], hi[keep]], axis=-1))

    def union(self, other: ArcSet) -> ArcSet:
        """Angles in either set."""
        return ArcSet._from_intervals(np.concatenate([self._iv, other._iv]))

    def complement(self) -> ArcSet:
        """Closure of the angles not in the set."""
        iv = self._iv
        if iv.shape[0] == 0:
            return ArcSet.full()
        edges = np.concatenate([[-_PI], iv.ravel(), [_PI]]).reshape(-1, 2)
        # Zero-width gaps are touching pieces (never stored) or a piece at -pi/pi.
        return ArcSet._from_intervals(edges[edges[:, 1] > edges[:, 0]])


def _intersect_small(a: list, b: list) -> ArcSet:
    """:meth:`ArcSet.intersect` of few intervals in plain floats (the same result).

    The pairwise overlaps in the same order, a stable sort by start and the merge
    of :func:`_merge`.
    """
    pairs = []
    for alo, ahi in a:
        for blo, bhi in b:
            lo = alo if alo >= blo else blo
            hi = ahi if ahi <= bhi else bhi
            if lo <= hi:
                pairs.append((lo, hi))
    pairs.sort(key=_start)
    merged: list[list[float]] = []
    for lo, hi in pairs:
        if merged and lo <= merged[-1][1]:
            if hi > merged[-1][1]:
                merged[-1][1] = hi
        else:
            merged.append([lo, hi])
    out = ArcSet._from_canonical(np.array(merged, dtype=float).reshape(-1, 2))
    out._pieces = merged
    return out


def _start(piece: tuple[float, float]) -> float:
    return piece[0]


#: Up to this many intervals :func:`_merge` runs in plain floats (numpy's per-call
#: overhead, ~15 us for its six calls, is most of the work for the few arcs of a step).
_SMALL_MERGE = 16


def _merge(iv: np.ndarray) -> np.ndarray:
    """Sort and merge overlapping or touching intervals (n, 2)."""
    n = iv.shape[0]
    if n <= 1:
        return iv.copy()
    if n <= _SMALL_MERGE:
        # The same in plain floats: a stable sort by start, then a new group wherever an
        # interval begins after every earlier one ended (the running maximum of the ends
        # is the current group's), each group's end its largest (as _intersect_small).
        merged: list[list[float]] = []
        for lo, hi in sorted(iv.tolist(), key=_start):
            if merged and not lo > merged[-1][1]:
                if hi > merged[-1][1]:
                    merged[-1][1] = hi
            else:
                merged.append([lo, hi])
        return np.array(merged, dtype=float)
    iv = iv[np.argsort(iv[:, 0], kind="stable")]
    # A new group starts where an interval begins after every earlier one ended.
    run_max = np.maximum.accumulate(iv[:, 1])
    start = np.empty(iv.shape[0], dtype=bool)
    start[0] = True
    start[1:] = iv[1:, 0] > run_max[:-1]
    lo = iv[start, 0]
    hi = np.maximum.reduceat(iv[:, 1], np.nonzero(start)[0])
    return np.stack([lo, hi], axis=-1)
