r"""Compiled kernels (numba) of hindsight's Viterbi recursion, the exact method's
preview check and the speed guard's searches.

The recursion is :func:`elbowroom.experiments.oracles.best_path`; the searches are
those of :class:`elbowroom.control.speed_guard.SpeedGuard` (:func:`speed_bisect`,
:func:`speed_golden`: the same IK core, the same divisions and comparisons in the
same order, so the same bits; ``tests/test_speed_limits.py``).

Imported lazily by :mod:`elbowroom.experiments.oracles` (``backend="numba"`` or ``"auto"``);
importing this module imports numba, which
``import elbowroom`` never does. The numpy recursion of
:func:`~elbowroom.experiments.oracles.best_path`
is the reference; ``tests/test_oracles.py`` checks that both give the same paths and
costs, and both against exhaustive search.

The loop order is the reference's: for every sample, offsets from ``-window`` to
``window``, a strictly smaller candidate replaces the best (ties keep the earlier
offset), so the two return the same path, not only the same cost.
"""

from __future__ import annotations

import math

import numpy as np

from ..kinematics._ik_core import UNREACHABLE
from ._jit import make_jit
from .fastik import ik_into

_jit = make_jit(globals())


@_jit
def viterbi(cost, q, limit, start, offsets, speed_weight):  # pragma: no cover - compiled
    """(value (M,), back (T, M) int32, slow (T, M) bool) of the recursion."""
    t_n, m = cost.shape
    n_joints = q.shape[2]
    value = np.full(m, np.inf)
    value[start] = cost[0, start]
    back = np.zeros((t_n, m), dtype=np.int32)
    slow = np.zeros((t_n, m), dtype=np.bool_)
    best = np.empty(m)
    for t in range(1, t_n):
        for j in range(m):
            best[j] = np.inf
            back[t, j] = 0
            slow[t, j] = False
        for d in offsets:
            for j in range(m):
                i = (j - d) % m
                v = value[i]
                if v == np.inf:
                    continue
                fast = False
                for k in range(n_joints):
                    if abs(q[t, j, k] - q[t - 1, i, k]) > limit[k]:
                        fast = True
                        break
                c = v + speed_weight if fast else v
                if c < best[j]:
                    best[j] = c
                    back[t, j] = d
                    slow[t, j] = fast
        for j in range(m):
            value[j] = best[j] + cost[t, j]
    return value, back, slow


@_jit
def _wrapped(x, two_pi):
    """``(x + pi) % two_pi - pi`` (the reference's wrap to [-pi, pi)), bit for bit: the
    modulo of a value already in [0, two_pi) is that value, so only others pay for it."""
    t = x + np.pi
    if 0.0 <= t < two_pi:
        return t - np.pi
    return t % two_pi - np.pi


@_jit
def viable_first(qg, valid, step_lim, q_last, first_lim):  # pragma: no cover - compiled
    """The exact method's preview check (``Avoider._viable``): per grid angle, True if
    it is reachable from ``q_last`` within ``first_lim`` and a chain of grid angles from
    it follows every later horizon point within ``step_lim`` (joint differences wrapped
    to (-pi, pi]).

    The successors of grid angle ``i`` are searched outwards from ``i`` (``i``,
    ``i + 1``, ``i - 1``, ...): the joints move continuously with the arm angle, so a
    reachable one is usually next to it; "some successor is reachable" does not depend
    on the order, so the result is the same as a scan from 0.
    """
    n_h, g, n_j = qg.shape
    two_pi = 2.0 * np.pi
    viable = valid[n_h - 1].copy()
    nxt = np.empty(g, dtype=np.bool_)
    for h in range(n_h - 2, -1, -1):
        for i in range(g):
            hit = False
            if valid[h, i]:
                for r in range(2 * g - 1):
                    j = i + (r + 1) // 2 if r % 2 == 1 else i - r // 2
                    if j < 0 or j >= g or not viable[j]:
                        continue
                    ok = True
                    for k in range(n_j):
                        d = _wrapped(qg[h + 1, j, k] - qg[h, i, k], two_pi)
                        if abs(d) > step_lim[k]:
                            ok = False
                            break
                    if ok:
                        hit = True
                        break
            nxt[i] = hit
        viable[:] = nxt
    out = np.empty(g, dtype=np.bool_)
    for i in range(g):
        ok = viable[i]
        if ok:
            for k in range(n_j):
                d = _wrapped(qg[0, i, k] - q_last[k], two_pi)
                if abs(d) > first_lim[k]:
                    ok = False
                    break
        out[i] = ok
    return out


@_jit
def preview_near(geom, flanges, alpha, config, watch):  # pragma: no cover - compiled
    """The preview check's trigger (``control.preview.viable_arm_angle``): True if at
    some reachable pose of ``flanges`` (n, 4, 4) the IK at ``alpha`` has
    ``|q2| < watch`` or ``|q6| < watch`` (the elbow's current arm angle near a shoulder
    or wrist singularity over the preview); False if none is reachable."""
    q = np.empty(7)
    for h in range(flanges.shape[0]):
        if ik_into(geom, flanges[h], alpha, config, q) == UNREACHABLE:
            continue
        if abs(q[1]) < watch or abs(q[5]) < watch:
            return True
    return False


@_jit
def _plain_excess(q, last, limit):
    """``SpeedGuard.limit``'s ``excess`` of ``q`` (7,): the largest ``|q - last| / limit``;
    -1.0 where a joint differs by more than pi or is not finite (the caller's general
    way then decides)."""
    worst = 0.0
    for j in range(7):
        d = abs(q[j] - last[j])
        if not d <= math.pi:
            return -1.0
        e = d / limit[j]
        worst = e if e > worst else worst
    return worst


@_jit
def speed_bisect(geom, flange, config, anchor, alpha_f, last, limit, iters):
    """The bisection of ``SpeedGuard.limit``: the largest fraction ``lo`` of the step
    from ``anchor`` to ``alpha_f`` (rad) found in ``iters`` halvings at which the IK at
    ``flange`` (4, 4) is within the speed limits (``limit`` (7,) per-step limits, rad,
    from ``last`` (7,)). Returns ``(ok, lo)``; ``ok`` False where some trial angle's
    joints differ from ``last`` by more than pi or are not finite (the caller repeats
    the search its general way)."""
    q = np.empty(7)
    lo, hi = 0.0, 1.0
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        ik_into(geom, flange, anchor + mid * (alpha_f - anchor), config, q)
        e = _plain_excess(q, last, limit)
        if e < 0.0:
            return False, lo
        if e <= 1.0:
            lo = mid
        else:
            hi = mid
    return True, lo


@_jit
def _score(geom, flange, config, a, last, limit, q):
    """``SpeedGuard._anchor``'s ``score``: inf where unreachable, else the excess (-1.0:
    not plain, :func:`_plain_excess`)."""
    if ik_into(geom, flange, a, config, q) == UNREACHABLE:
        return math.inf
    return _plain_excess(q, last, limit)


@_jit
def speed_golden(geom, flange, config, lo, hi, last, limit, iters):
    """The golden-section refinement of ``SpeedGuard._anchor`` on ``[lo, hi]`` (rad).

    Returns ``(state, alpha)``: state 1 with the first admissible angle found, 0 if
    none in ``iters`` steps, -1 where a score was not plain (the caller repeats the
    search its general way)."""
    q = np.empty(7)
    g = 0.5 * (math.sqrt(5.0) - 1.0)
    c, d = hi - g * (hi - lo), lo + g * (hi - lo)
    fc = _score(geom, flange, config, c, last, limit, q)
    fd = _score(geom, flange, config, d, last, limit, q)
    for _ in range(iters):
        if fc < 0.0 or fd < 0.0:
            return -1, 0.0
        if fc <= 1.0:
            return 1, c
        if fd <= 1.0:
            return 1, d
        if fc < fd:
            hi, d, fd = d, c, fc
            c = hi - g * (hi - lo)
            fc = _score(geom, flange, config, c, last, limit, q)
        else:
            lo, c, fc = c, d, fd
            d = lo + g * (hi - lo)
            fd = _score(geom, flange, config, d, last, limit, q)
    if fc < 0.0 or fd < 0.0:
        return -1, 0.0
    return 0, 0.0


@_jit
def _accel_excess(q, last, lower, upper, box_lo, box_hi, h_acc):
    """``AccelGuard.limit``'s ``solve`` after the IK: ``q`` (7,) unwrapped relative to
    ``last`` (``SpeedGuard.continuous``: joints more than pi away turned back by whole
    turns), clipped into ``[lower, upper]``, and its excess over the box
    ``[box_lo, box_hi]`` in units of ``h_acc`` (``AccelGuard._excess_fn``: the same
    operations in the same order). NaN where a joint is not finite (the caller's
    general way decides)."""
    pi = math.pi
    plain = True
    for j in range(7):
        d = q[j] - last[j]
        if not (-pi <= d <= pi):
            plain = False
        if not math.isfinite(q[j]):
            return math.nan
    two_pi = 2.0 * np.pi
    worst = -math.inf
    for j in range(7):
        x = q[j]
        if not plain:
            jump = x - last[j]
            if abs(jump) > np.pi:
                x = x - two_pi * np.rint(jump / two_pi)
        ql, qu = lower[j], upper[j]
        if not ql <= x <= qu:
            x = ql if x < ql else qu
        a, b = box_lo[j] - x, x - box_hi[j]
        e = (a if a >= b else b) / h_acc[j]
        worst = e if e > worst else worst
    return worst


@_jit
def accel_bisect(geom, flange, config, anchor, alpha_f, last, lower, upper, box_lo, box_hi,
                 h_acc, iters):  # fmt: skip
    """The bisection of ``AccelGuard.limit``: the largest fraction ``lo`` of the step
    from ``anchor`` to ``alpha_f`` (rad) found in ``iters`` halvings at which the IK at
    ``flange`` (4, 4) lies in the box (:func:`_accel_excess` <= 0; an unreachable angle
    is outside). Returns ``(ok, lo)``; ``ok`` False where a trial angle's joints are not
    finite (the caller repeats the search its general way)."""
    q = np.empty(7)
    lo, hi = 0.0, 1.0
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if ik_into(geom, flange, anchor + mid * (alpha_f - anchor), config, q) == UNREACHABLE:
            hi = mid
            continue
        e = _accel_excess(q, last, lower, upper, box_lo, box_hi, h_acc)
        if e != e:
            return False, lo
        if e <= 0.0:
            lo = mid
        else:
            hi = mid
    return True, lo


@_jit
def speed_scan(geom, flange, config, alphas, last, limit):
    """The scan of ``SpeedGuard._anchor`` (``SpeedGuard._scan``): per arm angle of
    ``alphas`` (M,) the score of :func:`_score` (inf where unreachable, the excess, -1.0
    where not plain: the caller computes that one its general way). Returns (M,)."""
    q = np.empty(7)
    out = np.empty(alphas.shape[0])
    for i in range(alphas.shape[0]):
        out[i] = _score(geom, flange, config, alphas[i], last, limit, q)
    return out


@_jit
def accel_scan(geom, flange, config, alphas, last, lower, upper, box_lo, box_hi):
    """``AccelGuard._scan``: per arm angle of ``alphas`` (M,) whether the IK at ``flange``
    is reachable and its joints, unwrapped relative to ``last`` (joints more than pi
    away turned back by whole turns, as the numpy expression), clipped into
    ``[lower, upper]``, lie in the box ``[box_lo, box_hi]``. Returns bool (M,)."""
    q = np.empty(7)
    two_pi = 2.0 * np.pi
    out = np.empty(alphas.shape[0], dtype=np.bool_)
    for i in range(alphas.shape[0]):
        inside = ik_into(geom, flange, alphas[i], config, q) != UNREACHABLE
        for j in range(7):
            if not inside:
                break
            x = q[j]
            jump = x - last[j]
            if abs(jump) > np.pi:
                x = x - two_pi * np.rint(jump / two_pi)
            ql, qu = lower[j], upper[j]
            if x < ql:
                x = ql
            elif x > qu:
                x = qu
            inside = box_lo[j] <= x <= box_hi[j]
        out[i] = inside
    return out
