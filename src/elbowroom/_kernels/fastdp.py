r"""Compiled kernel (numba) of hindsight's Viterbi recursion.

The recursion is :func:`elbowroom.experiments.oracles.best_path`.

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

import numpy as np

from ._jit import make_jit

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
