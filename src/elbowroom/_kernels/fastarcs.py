r"""Compiled kernels (numba) of the exact method's feasible arm-angle sets.

Size: about 1300 lines: one compilation unit of numba kernels that call each other
(arcs, joint-limit sinusoids, certified clearance, the exact method's margin loops),
kept in one file so numba's cache and the source digest cover them together.

Imported lazily by :mod:`elbowroom.safety.joint_limits`, :mod:`~elbowroom.safety.clearance`
and :mod:`~elbowroom.safety.feasible` (``backend="numba"`` or ``"auto"``); importing this
module imports numba, which ``import elbowroom`` never does. The numpy code of those three
modules is the reference; ``tests/test_fastarcs.py`` checks that both give the same arcs.

Every kernel is ``@njit(cache=True, error_model="numpy")`` without ``fastmath``
(comparisons keep their IEEE meaning; a division by zero gives ``inf``/``nan`` as in
numpy, and every such value is guarded as in the reference) and takes plain floats,
tuples and C-contiguous float64 arrays.

=================================  =================================================
kernel                             reference (``elbowroom.safety.*``)
=================================  =================================================
:func:`joint_arcs`                 ``_joint_sinusoids`` + ``_joint_arcs`` + the
                                   intersection of :func:`joint_limit_arcs`
:func:`rate_bound`                 :func:`alpha_rate_bound`
:func:`clearance`                  ``_elbow_circle``, ``_lipschitz``, ``_elements``,
                                   ``_segment_phi``, ``_branch_and_bound`` and the
                                   intersection of :func:`clearance_arcs`
:func:`feasible`                   the arcs of :func:`feasible_set` with the element
                                   sets
:func:`union_clearance`,           the intersection of :func:`clearance`'s element
:func:`feasible_union`             sets in one pass over all elements (what
                                   :func:`feasible_set` calls; the element sets then
                                   only when read)
:func:`joint_cut`                  ``joint_limits.clearance_within_joint_limits``
:func:`best_margins`               ``feasible._best_margins`` (to rounding)
:func:`best_margin_angle`          the loop of ``ExactMethod._best_margin_angle``
:func:`intersect`                  :meth:`elbowroom.safety.arcs.ArcSet.intersect`
=================================  =================================================

Arc sets are ``(n, 2)`` arrays of sorted, disjoint, non-touching closed intervals of
:math:`[-\pi, \pi]` (the representation of :class:`~elbowroom.safety.arcs.ArcSet`, whose
``_iv`` they become without another merge).

Deviation from the reference (same result): the branch and bound
-----------------------------------------------------------------------------------
The reference refines cells level by level, 32 cells at the first level and 32
children per split (few levels, so few numpy calls). Here each element is refined
depth first by *halving*, from the whole circle, down to the same finest grid
(:math:`32 \cdot 32^{L}` cells = :math:`2^{5 + 5L}`). Halving evaluates about
2 cells per binary level near a boundary instead of 32 per 32-way level, and a far
element is certified by one evaluation instead of 32. The rules of the reference
apply at the depths that coincide with its levels (:math:`5 + 5l`): certified
feasible if :math:`\Phi - b > \epsilon`, labelled by the midpoint's sign if the
bound :math:`b \le \epsilon`, split if :math:`\Phi + b \ge -\epsilon`, infeasible
otherwise; at the depths in between only the two certificates apply (else split);
leaves of the finest grid are labelled by their midpoint's sign. Midpoints are
computed with the reference's formula (:math:`-\pi + (i + 1/2)\, 2\pi / n`), so
the leaves, the cells that contain a boundary (never certified), and hence the
result are the reference's, up to the last-bit rounding of sin/cos/sqrt (a leaf
whose midpoint value is within rounding of 0). Cells are emitted in increasing
order and merged in integer finest-grid coordinates, as in the reference.

The tolerance constants are imported from the reference modules (one definition
each). numba freezes them at compile time; the cache key includes their values and
the IK core's source (:mod:`elbowroom._kernels._jit`). The IK at alpha = 0 and the
pose check are the core's (:mod:`elbowroom._kernels.fastik`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..kinematics._ik_core import ELBOW_SINGULAR, REACH_TOL, SINGULAR_TOL, UNREACHABLE
from ..safety.clearance import _DEN_TINY as DEN_TINY
from ..safety.clearance import _N_COARSE, _SPLIT, CERT_SLACK
from . import fastgeom_numba
from ._jit import DEPENDENCIES, make_jit
from .fastgeom_numba import key_points, segment_margin
from .fastik import fk_core, ik_into

#: The reference's 32-way grids as bit counts (clearance._N_COARSE, clearance._SPLIT).
COARSE_BITS = _N_COARSE.bit_length() - 1
SPLIT_BITS = _SPLIT.bit_length() - 1

#: Status codes of :func:`clearance` and :func:`feasible` beyond the IK's.
BAD_OBSTACLE = -1  # an obstacle coordinate is NaN or Inf (the caller raises)

PI = math.pi
TWO_PI = 2.0 * math.pi

#: Capacity of the interval arrays of the joint-limit sets: 12 sinusoid superlevel
#: sets have at most 24 boundary points, so at most 13 pieces.
JCAP = 64

# The constants above are the reference modules' own (one definition each); numba
# freezes them into the machine code, and make_jit keys the cache on their values and
# on the sources compiled in (the IK core, fastik, and fastgeom_numba's margins).
_jit = make_jit(globals(), (*DEPENDENCIES, Path(fastgeom_numba.__file__)))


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


# --------------------------------------------------------------------------- kinematics


@_jit
def _mm(a, b, out):
    """3x3 product ``a @ b`` into ``out``."""
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]


@_jit
def sinusoids(geom, f, config, sh, wr):
    """``joint_limits._joint_sinusoids``: R3 and M as A sin + B cos + C.

    ``f`` the flange pose (4, 4); writes ``sh``, ``wr`` (3, 3, 3) and returns
    ``(status, q4)`` (status the IK's at alpha = 0; nothing written if unreachable).
    """
    d_bs = geom[0]
    q = np.empty(7)
    status = ik_into(geom, f, 0.0, config, q)
    if status == UNREACHABLE:
        return status, math.nan
    work = np.zeros((12, 3, 3))  # one allocation for the 3x3 temporaries
    r2, r3, r4, r4t, rz, kx = work[0], work[1], work[2], work[3], work[4], work[5]
    kk, rot, tmp, tmp2, neg, ipk = work[6], work[7], work[8], work[9], work[10], work[11]
    # R2, R4 and the wrist from the one forward kinematics (_ik_core.fk_core)
    c = (math.cos(q[0]), math.cos(q[1]), math.cos(q[2]), math.cos(q[3]), math.cos(q[4]),
         math.cos(q[5]), math.cos(q[6]))  # fmt: skip
    s = (math.sin(q[0]), math.sin(q[1]), math.sin(q[2]), math.sin(q[3]), math.sin(q[4]),
         math.sin(q[5]), math.sin(q[6]))  # fmt: skip
    f2, f4, _, pts = fk_core(geom, c, s)
    for i in range(3):
        for j in range(3):
            r2[i, j] = f2[3 * i + j]
            r4[i, j] = f4[3 * i + j]
    wx, wy, wz = pts[6], pts[7], pts[8]
    c3, s3 = c[2], s[2]
    # r3 = r2 @ Rz(q3)
    rz[0, 0], rz[0, 1], rz[1, 0], rz[1, 1], rz[2, 2] = c3, -s3, s3, c3, 1.0
    _mm(r2, rz, r3)
    ax, ay, az = wx, wy, wz - d_bs
    nrm = math.sqrt(ax * ax + ay * ay + az * az)
    ux, uy, uz = ax / nrm, ay / nrm, az / nrm
    kx[0, 1], kx[0, 2] = -uz, uy
    kx[1, 0], kx[1, 2] = uz, -ux
    kx[2, 0], kx[2, 1] = -uy, ux
    _mm(kx, kx, kk)
    for i in range(3):
        for j in range(3):
            rot[i, j] = f[i, j]
            r4t[i, j] = r4[j, i]
    if status == ELBOW_SINGULAR:
        sh[0] = 0.0
        sh[1] = 0.0
        sh[2] = r3
        wr[0] = 0.0
        wr[1] = 0.0
        _mm(r4t, rot, wr[2])
        return status, q[3]
    _mm(kx, r3, sh[0])
    for i in range(3):
        for j in range(3):
            neg[i, j] = -kk[i, j]
            ipk[i, j] = kk[i, j] + (1.0 if i == j else 0.0)
    _mm(neg, r3, sh[1])
    _mm(ipk, r3, sh[2])
    for i in range(3):
        for j in range(3):
            neg[i, j] = -r4t[i, j]
    _mm(neg, kx, tmp)
    _mm(tmp, rot, wr[0])
    _mm(neg, kk, tmp2)
    _mm(tmp2, rot, wr[1])
    _mm(r4t, ipk, tmp)
    _mm(tmp, rot, wr[2])
    return status, q[3]


@_jit
def _constant(sh, wr):
    for m in range(2):
        for i in range(3):
            for j in range(3):
                if sh[m, i, j] != 0.0 or wr[m, i, j] != 0.0:
                    return False
    return True


@_jit
def _joints0(sh, wr, g2, g6, q4):
    """``JointSinusoids.joints(0.0)`` (the constant joints of an exactly stretched elbow)."""
    r3 = sh[0] * 0.0 + sh[1] * 1.0 + sh[2]
    m = wr[0] * 0.0 + wr[1] * 1.0 + wr[2]
    s2 = math.hypot(r3[0, 2], r3[1, 2])
    s6 = math.hypot(m[0, 2], m[1, 2])
    q = np.empty(7)
    q[1] = g2 * math.atan2(s2, r3[2, 2])
    q[5] = g6 * math.atan2(s6, m[2, 2])
    if s2 == 0.0:
        q[0] = 0.0
        q[2] = math.atan2(r3[1, 0], r3[0, 0])
    else:
        q[0] = math.atan2(g2 * r3[1, 2], g2 * r3[0, 2])
        q[2] = math.atan2(g2 * r3[2, 1], -g2 * r3[2, 0])
    if s6 == 0.0:
        q[4] = 0.0
        q[6] = math.atan2(m[1, 0], m[0, 0])
    else:
        q[4] = math.atan2(g6 * m[1, 2], g6 * m[0, 2])
        q[6] = math.atan2(g6 * m[2, 1], -g6 * m[2, 0])
    q[3] = q4
    return q


@_jit
def joint_arcs(geom, f, config, lo, hi, per_joint, counts, out):
    """Joint-limit arcs: per joint into ``per_joint`` (7, cap, 2) / ``counts`` (7,), and
    their intersection (``joint_limit_arcs``) into ``out`` (cap, 2).

    ``lo``, ``hi`` (7,) the limits with the margin applied, rad. Returns
    ``(status, n)``: the IK status at alpha = 0 (``UNREACHABLE``: nothing written)
    and the intersection's count.
    """
    sh = np.empty((3, 3, 3))
    wr = np.empty((3, 3, 3))
    status, q4 = sinusoids(geom, f, config, sh, wr)
    if status == UNREACHABLE:
        return status, 0
    return status, _limit_arcs(sh, wr, q4, config, lo, hi, per_joint, counts, out)


@_jit
def _limit_arcs(sh, wr, q4, config, lo, hi, per_joint, counts, out):
    """:func:`joint_arcs` from the sinusoids ``sh``, ``wr`` and ``q4`` of
    :func:`sinusoids` (a reachable pose); returns the intersection's count."""
    g2 = -1.0 if config & 1 else 1.0
    g6 = -1.0 if config & 4 else 1.0
    s1 = np.empty((JCAP, 2))
    s2 = np.empty((JCAP, 2))
    if _constant(sh, wr):
        q = _joints0(sh, wr, g2, g6, q4)
        for j in range(7):
            counts[j] = _set_full(per_joint[j]) if lo[j] <= q[j] <= hi[j] else 0
    else:
        y = np.empty(3)
        x = np.empty(3)
        for j, (mat, g) in enumerate(((sh, g2), (wr, g6))):
            base = 4 * j
            # q1 / q5: atan2(g M12, g M02)
            for t in range(3):
                y[t] = g * mat[t, 1, 2]
                x[t] = g * mat[t, 0, 2]
            counts[base] = _angle_band(y, x, lo[base], hi[base], per_joint[base], s1, s2)
            # q2 / q6: g acos(M22)
            counts[base + 1] = _cos_band(
                mat[0, 2, 2], mat[1, 2, 2], mat[2, 2, 2], g, lo[base + 1], hi[base + 1],
                per_joint[base + 1], s1, s2,
            )  # fmt: skip
            # q3 / q7: atan2(g M21, -g M20)
            for t in range(3):
                y[t] = g * mat[t, 2, 1]
                x[t] = -g * mat[t, 2, 0]
            counts[base + 2] = _angle_band(
                y, x, lo[base + 2], hi[base + 2], per_joint[base + 2], s1, s2
            )
        counts[3] = _set_full(per_joint[3]) if lo[3] <= q4 <= hi[3] else 0
    n = _set_full(out)
    for j in range(7):
        s1, m = intersect(out, n, per_joint[j], counts[j], s1)
        n = _copy(s1, m, out)
    return n


@_jit
def _atan2_rate(y, x, dy, dx):
    return (x * dy - y * dx) / (x * x + y * y)


@_jit
def _entry(mat, i, j, s, c):
    """Entry (i, j) of A s + B c + C and of its derivative A c - B s."""
    return (
        mat[0, i, j] * s + mat[1, i, j] * c + mat[2, i, j],
        mat[0, i, j] * c - mat[1, i, j] * s,
    )


@_jit
def _rates(mat, g, s, c):
    """Rates of the (atan2, g acos, atan2) joint triple of R3 or M (``joint_rates``)."""
    m02, d02 = _entry(mat, 0, 2, s, c)
    m12, d12 = _entry(mat, 1, 2, s, c)
    _, d22 = _entry(mat, 2, 2, s, c)
    m20, d20 = _entry(mat, 2, 0, s, c)
    m21, d21 = _entry(mat, 2, 1, s, c)
    return (
        _atan2_rate(m12, m02, d12, d02),
        -g * d22 / math.hypot(m02, m12),
        _atan2_rate(m21, -m20, d21, -d20),
    )


@_jit
def _ratio(v, r):
    r = abs(r) if math.isfinite(r) else math.inf
    return v / r


@_jit
def _rate_bound_at(sh, wr, g2, g6, alpha, max_speed, constant):
    """``alpha_rate_bound`` at one arm angle from the sinusoid coefficients."""
    if constant:  # alpha moves no joint: every ratio is v / 0
        return math.inf
    s, c = math.sin(alpha), math.cos(alpha)
    r1, r2, r3 = _rates(sh, g2, s, c)
    r5, r6, r7 = _rates(wr, g6, s, c)
    best = max_speed[3] / 0.0  # A4 does not move with alpha
    for j, r in ((0, r1), (1, r2), (2, r3), (4, r5), (5, r6), (6, r7)):
        b = _ratio(max_speed[j], r)
        best = b if b < best else best
    return best


@_jit
def joint_cut(geom, f, config, lo, hi, arcs, n):
    """``arcs[:n]`` intersected with joint 1's limit arcs, then joint 2's, ..., each only
    where that leaves something (``joint_limits.clearance_within_joint_limits``).

    Returns ``(status, out, m)``: the IK status at alpha = 0 (``UNREACHABLE``:
    nothing meaningful) and the result's ``m`` intervals ``out[:m]``.
    """
    per_joint = np.empty((7, JCAP, 2))
    counts = np.zeros(7, dtype=np.int64)
    joints = np.empty((JCAP, 2))
    status, _ = joint_arcs(geom, f, config, lo, hi, per_joint, counts, joints)
    if status == UNREACHABLE:
        return status, np.empty((max(n, 1) + 2, 2)), 0
    cur, m = _cut(per_joint, counts, arcs, n)
    return status, cur, m


@_jit
def _cut(per_joint, counts, arcs, n):
    """:func:`joint_cut` from the per-joint arcs of :func:`joint_arcs`: ``(out, m)``."""
    cur = np.empty((max(n, 1) + 2, 2))
    m = _copy(arcs, n, cur)
    tmp = np.empty((m + 2, 2))
    for j in range(7):
        if counts[j] == 0:
            continue
        tmp, k = intersect(cur, m, per_joint[j], counts[j], tmp)
        if k > 0:
            cur = _grow(cur, k)
            m = _copy(tmp, k, cur)
    return cur, m


@_jit
def rate_bound(geom, f, config, alpha, max_speed, out):
    """``alpha_rate_bound`` at the arm angles ``alpha`` (n,) into ``out`` (n,).

    Returns the IK status at alpha = 0 (``UNREACHABLE``: nothing written).
    """
    sh = np.empty((3, 3, 3))
    wr = np.empty((3, 3, 3))
    status, _ = sinusoids(geom, f, config, sh, wr)
    if status == UNREACHABLE:
        return status
    g2 = -1.0 if config & 1 else 1.0
    g6 = -1.0 if config & 4 else 1.0
    constant = _constant(sh, wr)
    for i in range(alpha.shape[0]):
        out[i] = _rate_bound_at(sh, wr, g2, g6, alpha[i], max_speed, constant)
    return status


@_jit
def rate_bound1(geom, f, config, alpha, max_speed):
    """``alpha_rate_bound`` at one arm angle: ``(status, bound)``."""
    sh = np.empty((3, 3, 3))
    wr = np.empty((3, 3, 3))
    status, _ = sinusoids(geom, f, config, sh, wr)
    if status == UNREACHABLE:
        return status, math.nan
    g2 = -1.0 if config & 1 else 1.0
    g6 = -1.0 if config & 4 else 1.0
    return status, _rate_bound_at(sh, wr, g2, g6, alpha, max_speed, _constant(sh, wr))


# --------------------------------------------------------------------------- clearance


@_jit
def _quad_roots(a2, b2, c2):
    disc = max(b2 * b2 - 4.0 * a2 * c2, 0.0)
    qq = -0.5 * (b2 + math.copysign(math.sqrt(disc), b2))
    return qq / a2, c2 / qq


@_jit
def _phi_at(t, a, b, c, c1, kd, s0, sd, length):
    s = s0 + sd * t
    radial = math.sqrt(max(c + t * (b + a * t), 0.0)) - c1 - kd * t
    v = radial if radial >= -s else -s
    w = s - length
    return v if v >= w else w


@_jit
def _cone_phi_min(s0, sd, ww, wd, dd, length, r0, r1):
    """``clearance._cone_phi_min`` for one segment and cone.

    The same candidates; those the reference clips to 0 or 1 (outside the
    segment, or not finite) are the end points, evaluated once.
    """
    a = max(dd - sd * sd, 0.0)
    b = 2.0 * (wd - s0 * sd)
    c = max(ww - s0 * s0, 0.0)
    k = (r1 - r0) / length
    kd = k * sd
    c1 = r0 + k * s0
    best = _phi_at(0.0, a, b, c, c1, kd, s0, sd, length)
    v = _phi_at(1.0, a, b, c, c1, kd, s0, sd, length)
    best = v if v < best else best
    den = a * (a - kd * kd)
    if den > DEN_TINY:
        t0 = -0.5 * b / a
        h = math.sqrt(max(c + t0 * (b + a * t0), 0.0))
        t = t0 + kd * h / math.sqrt(den)
        if 0.0 < t < 1.0:
            v = _phi_at(t, a, b, c, c1, kd, s0, sd, length)
            best = v if v < best else best
    for side in range(2):
        if side == 0:
            al, be = c1 - s0, kd - sd
        else:
            al, be = c1 + s0 - length, kd + sd
        ra, rb = _quad_roots(a - be * be, b - 2.0 * al * be, c - al * al)
        if 0.0 < ra < 1.0:
            v = _phi_at(ra, a, b, c, c1, kd, s0, sd, length)
            best = v if v < best else best
        if 0.0 < rb < 1.0:
            v = _phi_at(rb, a, b, c, c1, kd, s0, sd, length)
            best = v if v < best else best
    t = (0.5 * length - s0) / sd
    if 0.0 < t < 1.0:
        v = _phi_at(t, a, b, c, c1, kd, s0, sd, length)
        best = v if v < best else best
    return best


#: Bits of the per-cell mask of solids still to evaluate: upper-arm cone, forearm
#: cone, elbow sphere; the next three bits are the same solids against the element's
#: predicted position (``partner`` of :func:`clearance`), when it has one.
ALL_TERMS = 7
PAIR_TERMS = 63


@_jit
def _terms_at(el, k, ca, sa, ew, l1, l2, r_min, r_max, mask, out, o):
    """The three terms of element ``k`` at the arm angle of (cos, sin) = (``ca``, ``sa``).

    Only the terms whose bit is set in ``mask`` (3 bits) are written, to
    ``out[o:o + 3]``; returns their minimum (``inf`` for an empty mask).
    """
    xe = el[k, 0] * ca + el[k, 1] * sa + el[k, 2]
    de = el[k, 3] * ca + el[k, 4] * sa + el[k, 5]
    pp, pd, dd = el[k, 6], el[k, 7], el[k, 8]
    ww2 = pp - 2.0 * xe + l1 * l1
    wd2 = pd - de
    best = math.inf
    if mask & 1:
        v = _cone_phi_min(xe / l1, de / l1, pp, pd, dd, l1, r_min, r_max)
        out[o] = v
        best = v if v < best else best
    if mask & 2:
        v = _cone_phi_min(
            (el[k, 9] - xe - ew + l1 * l1) / l2, (el[k, 10] - de) / l2, ww2, wd2, dd, l2,
            r_max, r_min,
        )  # fmt: skip
        out[o + 1] = v
        best = v if v < best else best
    if mask & 4:
        t = -wd2 / (dd if dd > 0.0 else 1.0)
        t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
        v = math.sqrt(max(ww2 + t * (2.0 * wd2 + t * dd), 0.0)) - r_max
        out[o + 2] = v
        best = v if v < best else best
    return best


@_jit
def _terms(el, k, alpha, ew, l1, l2, r_min, r_max, mask, out):
    """The terms of ``clearance._segment_phi`` (element ``k``, one arm angle).

    Only the terms whose bit is set in ``mask`` are written to ``out`` (6,): bits
    0-2 of element ``k`` (row ``k`` of ``el``), bits 3-5 of its predicted position
    (row ``K + k``, :func:`clearance`'s ``partner``); returns their minimum
    (``inf`` for an empty mask). ``el`` (2K, 11): X0.E (3 sinusoid coefficients),
    D.E (3), |X0|^2, X0.D, |D|^2, X0.W, D.W. The minimum over both positions is
    the indicator of their union (a point clears both iff it clears each).
    """
    ca, sa = math.cos(alpha), math.sin(alpha)
    best = math.inf
    if mask & ALL_TERMS:
        best = _terms_at(el, k, ca, sa, ew, l1, l2, r_min, r_max, mask & ALL_TERMS, out, 0)
    if mask > ALL_TERMS:
        n_elem = el.shape[0] // 2
        v = _terms_at(el, n_elem + k, ca, sa, ew, l1, l2, r_min, r_max, mask >> 3, out, 3)
        best = v if v < best else best
    return best


@_jit
def segment_phi(el, k, alpha, ew, l1, l2, r_min, r_max):
    """``clearance._segment_phi`` of element ``k`` at one arm angle (all three terms)."""
    out = np.empty(3)
    return _terms_at(el, k, math.cos(alpha), math.sin(alpha), ew, l1, l2, r_min, r_max,
                     ALL_TERMS, out, 0)  # fmt: skip


@_jit
def _circle(geom, f):
    """``clearance._elbow_circle``: (ok, ps, pw, u, centre, radius, v0, w0)."""
    d_bs, d_se, d_ew, d_wf = geom
    ps = np.array([0.0, 0.0, d_bs])
    pw = np.empty(3)
    for i in range(3):
        pw[i] = f[i, 3] - d_wf * f[i, 2]
    x = pw - ps
    l2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2]
    length = math.sqrt(l2)
    c4 = (l2 - d_se * d_se - d_ew * d_ew) / (2.0 * d_se * d_ew)
    u = np.empty(3)
    v0 = np.empty(3)
    w0 = np.empty(3)
    if length == 0.0 or abs(c4) > 1.0 + REACH_TOL:
        return False, ps, pw, u, ps, 0.0, v0, w0
    s4 = math.sqrt(max(0.0, 1.0 - min(1.0, c4 * c4)))
    if s4 < SINGULAR_TOL:
        s4 = 0.0
    u[:] = x / length
    v0[:] = -u[2] * u
    v0[2] += 1.0
    n0 = math.sqrt(v0[0] * v0[0] + v0[1] * v0[1] + v0[2] * v0[2])
    if n0 < SINGULAR_TOL:
        v0[:] = -u[0] * u
        v0[0] += 1.0
    n0 = math.sqrt(v0[0] * v0[0] + v0[1] * v0[1] + v0[2] * v0[2])
    v0 /= n0
    axial = (l2 + d_se * d_se - d_ew * d_ew) / (2.0 * length)
    radius = d_se * d_ew * s4 / length
    w0[0] = u[1] * v0[2] - u[2] * v0[1]
    w0[1] = u[2] * v0[0] - u[0] * v0[2]
    w0[2] = u[0] * v0[1] - u[1] * v0[0]
    return True, ps, pw, u, ps + axial * u, radius, v0, w0


@_jit
def _dot3(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@_jit
def _append_cell(cells, n, lo, hi):
    """Append the finest-level cell range [lo, hi) to ``cells[:n]`` (merged with the last
    range where they touch; the array doubled when full); the array and the new n."""
    if n > 0 and cells[n - 1, 1] == lo:
        cells[n - 1, 1] = hi
        return cells, n
    if n >= cells.shape[0]:
        grown = np.empty((2 * cells.shape[0], 2), dtype=np.int64)
        grown[:n] = cells[:n]
        cells = grown
    cells[n, 0] = lo
    cells[n, 1] = hi
    return cells, n + 1


@_jit
def _refine(
    el, k, lip, lip2, mask0, ew, l1, l2, r_min, r_max, levels, cells, st_i, st_a, st_b, stop
):
    """Certified {alpha : Phi_k >= 0} of one element in finest-grid integer cells.

    Depth-first halving from the whole circle (module docstring). A cell carries
    the values of its solids' terms at its two end points: a term is known to be
    >= ``mean - b`` and <= ``mean + b`` on the cell (``b`` = ``lip`` times half
    the width, the Lipschitz bound), so a split costs one evaluation (the shared
    midpoint), and a term certified above ``CERT_SLACK`` on a cell is dropped for
    its sub-cells (it cannot decide the sign of the minimum there). Leaves of the
    finest grid, and cells at the reference's levels whose bound is below
    ``CERT_SLACK``, are labelled by the sign at their midpoint, as in the
    reference. Writes merged ``[lo, hi)`` integer cells to ``cells`` (n, 2) int64
    and returns ``(cells, n)``. Work arrays (depth = ``5 + 5 levels``): ``st_i``
    (depth + 3, 3) int64, the stack's (depth, index, term mask); ``st_a``, ``st_b``
    (depth + 3, 6), its cells' term values at their two end points (the last row of
    ``st_a`` is scratch).

    With ``mask0 = PAIR_TERMS`` the element's predicted position (row ``K + k`` of
    ``el``, Lipschitz bound ``lip2``) is refined in the same pass: its three terms
    are three more bits of the mask, each certified with its own position's bound,
    and a cell is feasible where all six are. Each position's decisions are the
    ones its own refinement would take at that cell (the rules above, per
    position: a midpoint label below ``CERT_SLACK`` decides that position's bits
    only), so the result is the intersection of the two positions' certified sets,
    found in one pass: where one position is certified infeasible, the other's
    boundary is not refined (:func:`clearance`).
    """
    depth_max = COARSE_BITS + SPLIT_BITS * levels
    st_d, st_m = st_i[:, 0], st_i[:, 2]
    st_i = st_i[:, 1]
    mid = st_a[-1]
    _terms(el, k, -PI, ew, l1, l2, r_min, r_max, mask0, mid)
    st_d[0], st_i[0], st_m[0] = 0, 0, mask0
    for j in range(6):  # -pi and pi are the same arm angle
        st_a[0, j] = mid[j]
        st_b[0, j] = mid[j]
    top = 1
    n = 0
    any_bad = False
    while top > 0:
        if stop and any_bad and n > 0:
            break
        top -= 1
        d, i, mask = st_d[top], st_i[top], st_m[top]
        width = TWO_PI / float(np.int64(1) << d)
        good = False
        if d == depth_max:  # a leaf: the sign at its midpoint
            v = _terms(el, k, -PI + (i + 0.5) * width, ew, l1, l2, r_min, r_max, mask, mid)
            good = v >= 0.0
            any_bad = any_bad or not good
        else:
            bound = lip * (0.5 * width)
            bound2 = lip2 * (0.5 * width)
            bad = False
            if d >= COARSE_BITS and (d - COARSE_BITS) % SPLIT_BITS == 0:
                # below the rounding of the evaluation: the reference's midpoint label
                # (of each position whose bound is that small)
                flat = 0
                if bound <= CERT_SLACK:
                    flat |= mask & ALL_TERMS
                if bound2 <= CERT_SLACK:
                    flat |= mask & (PAIR_TERMS - ALL_TERMS)
                if flat:
                    alpha = -PI + (i + 0.5) * width
                    if flat & ALL_TERMS:
                        v = _terms(el, k, alpha, ew, l1, l2, r_min, r_max, flat & ALL_TERMS, mid)
                        bad = v < 0.0
                    if not bad and flat > ALL_TERMS:
                        v = _terms(el, k, alpha, ew, l1, l2, r_min, r_max, flat & ~ALL_TERMS, mid)
                        bad = v < 0.0
                    mask &= ~flat
            if not bad:
                for j in range(6):
                    if mask & (1 << j):
                        b = bound if j < 3 else bound2
                        mean = 0.5 * (st_a[top, j] + st_b[top, j])
                        if mean - b > CERT_SLACK:
                            mask &= ~(1 << j)
                        elif mean + b < -CERT_SLACK:
                            bad = True
                            break
            if bad:
                any_bad = True
                continue
            if mask == 0:
                good = True
            else:
                _terms(el, k, -PI + (i + 0.5) * width, ew, l1, l2, r_min, r_max, mask, mid)
                # right child (mid, b) below, left child (a, mid) on top
                st_d[top + 1], st_i[top + 1], st_m[top + 1] = d + 1, 2 * i, mask
                for j in range(6):
                    st_a[top + 1, j] = st_a[top, j]
                    st_b[top + 1, j] = mid[j]
                    st_a[top, j] = mid[j]
                st_d[top], st_i[top], st_m[top] = d + 1, 2 * i + 1, mask
                top += 2
                continue
        if good:
            shift = depth_max - d
            cells, n = _append_cell(cells, n, i << shift, (i + 1) << shift)
    return cells, n, any_bad


@_jit
def finite(segs):
    for k in range(segs.shape[0]):
        for e in range(2):
            for i in range(3):
                if not math.isfinite(segs[k, e, i]):
                    return False
    return True


@_jit
def _same(segs, partner, k):
    """Element ``k`` of ``partner`` is element ``k`` of ``segs`` (bit for bit)."""
    for e in range(2):
        for i in range(3):
            if segs[k, e, i] != partner[k, e, i]:
                return False
    return True


@_jit
def _table(geom, f, segs, partner, l_phi):
    """The alpha-independent scalars of ``clearance._elements`` and ``_lipschitz``.

    Returns ``(ok, el, lips, masks, ew, l1, l2)``: ``ok`` False if the wrist is out of
    reach; ``el`` (2K, 11) the rows of :func:`_terms` (row ``K + k``: element k's
    predicted position, filled only where it has one), ``lips`` (2K,) their
    Lipschitz bounds, ``masks`` (K,) the initial term mask of each element
    (``PAIR_TERMS`` with a predicted position, else ``ALL_TERMS``).
    """
    n_elem = segs.shape[0]
    el = np.empty((2 * n_elem, 11))
    lips = np.zeros(2 * n_elem)
    masks = np.empty(n_elem, dtype=np.int64)
    ok, ps, pw, u, centre, radius, v0, w0 = _circle(geom, f)
    if not ok:
        return False, el, lips, masks, 0.0, 0.0, 0.0
    w = pw - ps
    cs = centre - ps
    axial = _dot3(cs, u)
    bv = radius * v0
    bw = radius * w0
    bu = axial * u
    l1 = math.hypot(axial, radius)
    tail = w - (cs + bv)
    l2 = math.sqrt(_dot3(tail, tail))
    ew = axial * math.sqrt(_dot3(w, w))
    p0 = np.empty(3)
    dv = np.empty(3)
    for r in range(2 * n_elem):
        k = r if r < n_elem else r - n_elem
        src = segs if r < n_elem else partner
        if r >= n_elem:
            masks[k] = ALL_TERMS if _same(segs, partner, k) else PAIR_TERMS
            if masks[k] == ALL_TERMS:
                continue
        for i in range(3):
            p0[i] = src[k, 0, i] - ps[i]
            dv[i] = src[k, 1, i] - src[k, 0, i]
        el[r, 0], el[r, 1], el[r, 2] = _dot3(p0, bv), _dot3(p0, bw), _dot3(p0, bu)
        el[r, 3], el[r, 4], el[r, 5] = _dot3(dv, bv), _dot3(dv, bw), _dot3(dv, bu)
        el[r, 6], el[r, 7], el[r, 8] = _dot3(p0, p0), _dot3(p0, dv), _dot3(dv, dv)
        el[r, 9], el[r, 10] = _dot3(p0, w), _dot3(dv, w)
        # _lipschitz: rho_max over the two end points
        rho = 0.0
        for e in range(2):
            rx, ry, rz = src[k, e, 0] - ps[0], src[k, e, 1] - ps[1], src[k, e, 2] - ps[2]
            along = rx * u[0] + ry * u[1] + rz * u[2]
            px, py, pz = rx - along * u[0], ry - along * u[1], rz - along * u[2]
            rr = math.sqrt(px * px + py * py + pz * pz)
            rho = rr if rr > rho else rho
        lips[r] = l_phi * rho
    return True, el, lips, masks, ew, l1, l2


@_jit
def clearance(geom, f, segs, seg_radius, r_min, r_max, l_phi, levels, partner):
    """Per-element certified clearance arcs and their intersection.

    Parameters
    ----------
    geom : (d_bs, d_se, d_ew, d_wf), m
    f : (4, 4) flange pose, base frame
    segs : (K, 2, 3) obstacle segments, base frame, m
    seg_radius : (K,) the elements' radii, m (capsules): element k's radii grow by it
    r_min, r_max : cone radii with the required margin added, m
    l_phi : Lipschitz constant of the indicator per unit of distance from the axis
    levels : number of 32-way levels of the reference (its finest grid)
    partner : (K, 2, 3) each element's predicted position, base frame, m, with the
        same radius (``segs`` itself, or a row equal to the element's: none).
        Element k then stands for the union of both positions: its arcs are the
        intersection of the two positions' certified arcs (:func:`_refine`).

    Returns
    -------
    status : 0, ``UNREACHABLE`` or ``BAD_OBSTACLE``
    elem : (N, 2) the element arcs' intervals, element k's in ``elem[off[k]:off[k+1]]``
    off : (K + 1,) int64
    clear : (M, 2) the intersection over the elements (full circle for K = 0)
    n_clear : int
    """
    n_elem = segs.shape[0]
    off = np.zeros(n_elem + 1, dtype=np.int64)
    elem = np.empty((max(4 * n_elem, 4), 2))
    clear = np.empty((8, 2))
    if not finite(segs) or not finite(partner):
        return BAD_OBSTACLE, elem[:0], off, clear[:0], 0
    ok, el, lips, masks, ew, l1, l2 = _table(geom, f, segs, partner, l_phi)
    if not ok:
        return UNREACHABLE, elem[:0], off, clear[:0], 0
    n_clear = _set_full(clear)
    if n_elem == 0:
        return 0, elem[:0], off, clear[:n_clear], n_clear
    fine = float(np.int64(1) << (COARSE_BITS + SPLIT_BITS * levels))
    step = TWO_PI / fine
    cells = np.empty((16, 2), dtype=np.int64)
    scratch = np.empty((8, 2))
    size = COARSE_BITS + SPLIT_BITS * levels + 3  # the stack, plus the scratch row
    st_i = np.empty((size, 3), dtype=np.int64)
    st_ab = np.empty((2, size, 6))
    total = 0
    for k in range(n_elem):
        cells, n, _ = _refine(
            el, k, lips[k], lips[n_elem + k], masks[k], ew, l1, l2, r_min + seg_radius[k],
            r_max + seg_radius[k], levels, cells, st_i, st_ab[0], st_ab[1], False,
        )  # fmt: skip
        elem = _grow(elem, total + n)
        for j in range(n):
            lo = cells[j, 0]
            hi = cells[j, 1]
            elem[total + j, 0] = max(-PI + lo * step, -PI)
            elem[total + j, 1] = PI if float(hi) == fine else min(-PI + hi * step, PI)
        scratch, m = intersect(clear, n_clear, elem[total:], n, scratch)
        clear = _grow(clear, m)
        n_clear = _copy(scratch, m, clear)
        total += n
        off[k + 1] = total
    return 0, elem[:total], off, clear[:n_clear], n_clear


@_jit
def element_flags(geom, f, segs, seg_radius, r_min, r_max, l_phi, levels, partner):
    """Per element whether its set of :func:`clearance` is empty and whether it is the
    full circle, without the set: each element's :func:`_refine` stops as soon as it
    has found a feasible and an infeasible cell.

    Returns ``(status, flags)``: status as :func:`clearance`'s; ``flags`` (K,) int64,
    1 empty, 2 full circle, 0 neither (``feasible``'s element flags).
    """
    n_elem = segs.shape[0]
    flags = np.zeros(n_elem, dtype=np.int64)
    if not finite(segs) or not finite(partner):
        return BAD_OBSTACLE, flags
    ok, el, lips, masks, ew, l1, l2 = _table(geom, f, segs, partner, l_phi)
    if not ok:
        return UNREACHABLE, flags
    cells = np.empty((16, 2), dtype=np.int64)
    size = COARSE_BITS + SPLIT_BITS * levels + 3
    st_i = np.empty((size, 3), dtype=np.int64)
    st_ab = np.empty((2, size, 6))
    for k in range(n_elem):
        cells, n, any_bad = _refine(
            el, k, lips[k], lips[n_elem + k], masks[k], ew, l1, l2, r_min + seg_radius[k],
            r_max + seg_radius[k], levels, cells, st_i, st_ab[0], st_ab[1], True,
        )  # fmt: skip
        if n == 0:
            flags[k] = 1
        elif not any_bad:
            flags[k] = 2
    return 0, flags


@_jit
def _cell_terms(el, k, mask, ca, sa, ew, l1, l2, r_lo, r_hi, out):
    """The terms of element ``k`` (``mask``: 6 bits, :func:`_terms`) at the arm angle of
    (cos, sin) = (``ca``, ``sa``) into ``out`` (6,); returns their minimum."""
    best = math.inf
    if mask & ALL_TERMS:
        best = _terms_at(el, k, ca, sa, ew, l1, l2, r_lo, r_hi, mask & ALL_TERMS, out, 0)
    if mask > ALL_TERMS:
        v = _terms_at(el, el.shape[0] // 2 + k, ca, sa, ew, l1, l2, r_lo, r_hi, mask >> 3, out, 3)
        best = v if v < best else best
    return best


@_jit
def _refine_all(el, lips, masks, ew, l1, l2, r_lo, r_hi, levels, cells):
    """Certified {alpha : Phi_k >= 0 for every k} in finest-grid integer cells.

    :func:`_refine` of all elements in one depth-first pass: a cell carries every
    element's term mask and end-point values; each element takes at the cell the
    decision its own :func:`_refine` would take (certified feasible: its bits are
    dropped; certified infeasible or labelled infeasible below ``CERT_SLACK``: the
    cell is infeasible), the cell is feasible when no element is left and split
    otherwise, and a leaf is feasible iff every element left is at its midpoint.
    So a leaf is feasible iff it is in every element's certified set: the result
    is the intersection of the elements' sets (of :func:`clearance`), up to a
    zero-width arc where one element's set ends exactly where another's begins
    (a point the intersection of closed intervals keeps), found without refining
    the boundaries of an element inside another element's certified infeasible
    arcs. ``r_lo``, ``r_hi`` (K,) the elements' cone radii with the margin and their
    radii added. Writes merged ``[lo, hi)`` cells to ``cells`` (n, 2) int64 and
    returns ``(cells, n)``.
    """
    n_elem = masks.shape[0]
    depth_max = COARSE_BITS + SPLIT_BITS * levels
    size = depth_max + 3
    st_d = np.empty(size, dtype=np.int64)
    st_i = np.empty(size, dtype=np.int64)
    st_m = np.empty((size, n_elem), dtype=np.int64)
    st_a = np.empty((size, n_elem, 6))
    st_b = np.empty((size, n_elem, 6))
    mid = np.empty((n_elem, 6))
    ca, sa = math.cos(-PI), math.sin(-PI)
    for k in range(n_elem):
        _cell_terms(el, k, masks[k], ca, sa, ew, l1, l2, r_lo[k], r_hi[k], mid[k])
        st_m[0, k] = masks[k]
        for j in range(6):  # -pi and pi are the same arm angle
            st_a[0, k, j] = mid[k, j]
            st_b[0, k, j] = mid[k, j]
    st_d[0], st_i[0] = 0, 0
    top = 1
    n = 0
    while top > 0:
        top -= 1
        d, i = st_d[top], st_i[top]
        m = st_m[top]
        width = TWO_PI / float(np.int64(1) << d)
        alpha = -PI + (i + 0.5) * width
        good = False
        if d == depth_max:  # a leaf: the sign at its midpoint
            ca, sa = math.cos(alpha), math.sin(alpha)
            v = math.inf
            for k in range(n_elem):
                if m[k]:
                    w = _cell_terms(el, k, m[k], ca, sa, ew, l1, l2, r_lo[k], r_hi[k], mid[k])
                    v = w if w < v else v
            good = v >= 0.0
        else:
            half = 0.5 * width
            ref_level = d >= COARSE_BITS and (d - COARSE_BITS) % SPLIT_BITS == 0
            have_cs = False
            bad = False
            active = 0
            for k in range(n_elem):
                mk = m[k]
                if mk == 0:
                    continue
                bound = lips[k] * half
                bound2 = lips[n_elem + k] * half
                if ref_level:
                    # below the rounding of the evaluation: the reference's midpoint
                    # label (of each position whose bound is that small)
                    flat = 0
                    if bound <= CERT_SLACK:
                        flat |= mk & ALL_TERMS
                    if bound2 <= CERT_SLACK:
                        flat |= mk & (PAIR_TERMS - ALL_TERMS)
                    if flat:
                        if not have_cs:
                            ca, sa = math.cos(alpha), math.sin(alpha)
                            have_cs = True
                        if flat & ALL_TERMS:
                            v = _cell_terms(el, k, flat & ALL_TERMS, ca, sa, ew, l1, l2,
                                            r_lo[k], r_hi[k], mid[k])  # fmt: skip
                            bad = v < 0.0
                        if not bad and flat > ALL_TERMS:
                            v = _cell_terms(el, k, flat & ~ALL_TERMS, ca, sa, ew, l1, l2,
                                            r_lo[k], r_hi[k], mid[k])  # fmt: skip
                            bad = v < 0.0
                        if bad:
                            break
                        mk &= ~flat
                for j in range(6):
                    if mk & (1 << j):
                        b = bound if j < 3 else bound2
                        mean = 0.5 * (st_a[top, k, j] + st_b[top, k, j])
                        if mean - b > CERT_SLACK:
                            mk &= ~(1 << j)
                        elif mean + b < -CERT_SLACK:
                            bad = True
                            break
                if bad:
                    break
                m[k] = mk
                if mk:
                    active += 1
            if bad:
                continue
            if active == 0:
                good = True
            else:
                if not have_cs:
                    ca, sa = math.cos(alpha), math.sin(alpha)
                # right child (mid, b) stays in this row, left child (a, mid) on top
                st_d[top + 1], st_i[top + 1] = d + 1, 2 * i
                st_d[top], st_i[top] = d + 1, 2 * i + 1
                for k in range(n_elem):
                    mk = m[k]
                    st_m[top + 1, k] = mk
                    if mk == 0:
                        continue
                    _cell_terms(el, k, mk, ca, sa, ew, l1, l2, r_lo[k], r_hi[k], mid[k])
                    for j in range(6):
                        st_a[top + 1, k, j] = st_a[top, k, j]
                        st_b[top + 1, k, j] = mid[k, j]
                        st_a[top, k, j] = mid[k, j]
                top += 2
                continue
        if good:
            shift = depth_max - d
            cells, n = _append_cell(cells, n, i << shift, (i + 1) << shift)
    return cells, n


@_jit
def union_clearance(geom, f, segs, seg_radius, r_min, r_max, l_phi, levels, partner):
    """The intersection of :func:`clearance`'s element arcs, without the element arcs.

    The same arguments as :func:`clearance` (``partner``: ``segs`` for none); one
    branch and bound over all elements (:func:`_refine_all`). Returns
    ``(status, clear, n_clear)``: status 0, ``UNREACHABLE`` or ``BAD_OBSTACLE``, the
    intervals (n_clear, 2) (the full circle for K = 0).
    """
    n_elem = segs.shape[0]
    clear = np.empty((8, 2))
    if not finite(segs) or not finite(partner):
        return BAD_OBSTACLE, clear[:0], 0
    ok, el, lips, masks, ew, l1, l2 = _table(geom, f, segs, partner, l_phi)
    if not ok:
        return UNREACHABLE, clear[:0], 0
    if n_elem == 0:
        n_clear = _set_full(clear)
        return 0, clear[:n_clear], n_clear
    r_lo = np.empty(n_elem)
    r_hi = np.empty(n_elem)
    for k in range(n_elem):
        r_lo[k] = r_min + seg_radius[k]
        r_hi[k] = r_max + seg_radius[k]
    cells = np.empty((16, 2), dtype=np.int64)
    cells, n = _refine_all(el, lips, masks, ew, l1, l2, r_lo, r_hi, levels, cells)
    fine = float(np.int64(1) << (COARSE_BITS + SPLIT_BITS * levels))
    step = TWO_PI / fine
    clear = _grow(clear, n)
    for j in range(n):
        clear[j, 0] = max(-PI + cells[j, 0] * step, -PI)
        clear[j, 1] = PI if float(cells[j, 1]) == fine else min(-PI + cells[j, 1] * step, PI)
    return 0, clear[:n], n


@_jit
def _preamble(geom, f, config, lo, hi, segs, partner):
    """The start shared by :func:`feasible`, :func:`feasible_union` and
    :func:`exact_sets`: the obstacles' finite check, then the joint-limit arcs.

    Returns ``(status, sh, wr, per_joint, jc, joints, nj)``: ``status``
    ``BAD_OBSTACLE`` (a coordinate of ``segs`` or ``partner`` is NaN or Inf) or
    ``UNREACHABLE`` (nothing else meaningful), else the IK status at alpha = 0;
    the sinusoids of :func:`sinusoids`, the per-joint arcs and counts and their
    intersection ``joints[:nj]`` (:func:`joint_arcs`).
    """
    sh = np.empty((3, 3, 3))
    wr = np.empty((3, 3, 3))
    per_joint = np.empty((7, JCAP, 2))
    jc = np.zeros(7, dtype=np.int64)
    joints = np.empty((JCAP, 2))
    if not finite(segs) or not finite(partner):
        return BAD_OBSTACLE, sh, wr, per_joint, jc, joints, 0
    status, q4 = sinusoids(geom, f, config, sh, wr)
    if status == UNREACHABLE:
        return status, sh, wr, per_joint, jc, joints, 0
    nj = _limit_arcs(sh, wr, q4, config, lo, hi, per_joint, jc, joints)
    return status, sh, wr, per_joint, jc, joints, nj


@_jit
def _union_sets(geom, f, segs, seg_radius, r_min, r_max, l_phi, levels, partner, joints, nj):
    """The clearance set (:func:`union_clearance`) and its intersection with
    ``joints[:nj]``: ``(status, iv, nc, na)``, ``iv`` (nj + nc + na, 2) the joint-limit
    set, the clearance set and the intersection one after the other; status 0,
    ``UNREACHABLE`` or ``BAD_OBSTACLE``."""
    cst, clear, nc = union_clearance(geom, f, segs, seg_radius, r_min, r_max, l_phi, levels,
                                     partner)  # fmt: skip
    if cst != 0:
        return cst, np.empty((0, 2)), 0, 0
    arcs = np.empty((max(nc, nj) + 2, 2))
    arcs, na = intersect(clear, nc, joints, nj, arcs)
    iv = np.empty((nj + nc + na, 2))
    iv[:nj] = joints[:nj]
    iv[nj : nj + nc] = clear
    iv[nj + nc : nj + nc + na] = arcs[:na]
    return 0, iv, nc, na


@_jit
def feasible_union(geom, f, config, lo, hi, segs, seg_radius, r_min, r_max, l_phi, levels,
                   partner):  # fmt: skip
    """The arcs of :func:`feasible` without the element sets (:func:`union_clearance`).

    Returns ``(status, iv, counts)``: ``iv`` the joint-limit set, the clearance set and
    their intersection one after the other, ``counts`` (3,) int64 their counts.
    """
    counts = np.zeros(3, dtype=np.int64)
    status, _, _, _, _, joints, nj = _preamble(geom, f, config, lo, hi, segs, partner)
    if status == BAD_OBSTACLE or status == UNREACHABLE:
        return status, np.empty((0, 2)), counts
    cst, iv, nc, na = _union_sets(geom, f, segs, seg_radius, r_min, r_max, l_phi, levels,
                                  partner, joints, nj)  # fmt: skip
    if cst != 0:
        return cst, iv, counts
    counts[0], counts[1], counts[2] = nj, nc, na
    return status, iv, counts


@_jit
def extrapolate(segs, prev, lead, max_range):
    """The exact method's look-ahead positions (``ExactMethod._ahead``): ``segs +
    (segs - prev) * lead`` (the same IEEE operations, elementwise), an element whose
    extrapolated coordinates are not all within ``max_range`` (or not finite) kept at
    ``segs``' position. ``segs``, ``prev`` (K, 2, 3); returns a new (K, 2, 3)."""
    out = np.empty_like(segs)
    for k in range(segs.shape[0]):
        near = True
        for e in range(2):
            for i in range(3):
                x = segs[k, e, i] + (segs[k, e, i] - prev[k, e, i]) * lead
                out[k, e, i] = x
                if not abs(x) <= max_range:
                    near = False
        if not near:
            for e in range(2):
                for i in range(3):
                    out[k, e, i] = segs[k, e, i]
    return out


@_jit
def exact_sets(geom, f, config, lo, hi, segs, seg_radius, r_min, r_max, l_phi, levels,
               partner, lead, max_range, alpha, speeds):  # fmt: skip
    """One call for the sets and bounds of one exact-method step (``ExactMethod.step``):
    :func:`feasible_union`, the cut of its clearance set by the joints' limit arcs
    (:func:`joint_cut`) where the step takes it, and :func:`rate_bound1` at ``alpha``
    for every row of ``speeds``, from one IK and one set of sinusoids (the same
    functions, so the same bits as the separate calls).

    The cut is computed only where the step uses it
    (``clearance_within_joint_limits``, ``"joint_limits_ignored"``): no arm angle
    within the joint limits (``nj == 0``) and some clearance arc (``nc > 0``).

    Parameters
    ----------
    geom, f, config, lo, hi, segs, seg_radius, r_min, r_max, l_phi, levels
        As :func:`feasible_union`.
    partner : (K, 2, 3)
        With ``lead == 0``: the predicted positions, as :func:`feasible_union`'s
        (``segs`` for none). With ``lead > 0``: the previous frame, and the predicted
        positions are its :func:`extrapolate` by ``lead`` within ``max_range``.
    lead, max_range : float
        See ``partner`` (``max_range`` m; unused with ``lead == 0``).
    alpha : float
        Arm angle of the rate bounds, rad.
    speeds : (S, 7) float64
        Per row, the joint limits the rate bound divides (speeds, or scaled
        accelerations), rad/s.

    Returns
    -------
    status : the IK status at alpha = 0, ``UNREACHABLE`` or ``BAD_OBSTACLE``
    iv : (nj + nc + na + ncut, 2) the joint-limit set, the clearance set, their
        intersection and the cut, one after the other
    counts : (4,) int64 ``[nj, nc, na, ncut]``
    bounds : (S,) the rate bounds (NaN where the status is not a reachable one)
    """
    counts = np.zeros(4, dtype=np.int64)
    n_s = speeds.shape[0]
    bounds = np.full(n_s, math.nan)
    if lead > 0.0:
        partner = extrapolate(segs, partner, lead, max_range)
    status, sh, wr, per_joint, jc, joints, nj = _preamble(geom, f, config, lo, hi, segs,
                                                          partner)  # fmt: skip
    if status == BAD_OBSTACLE or status == UNREACHABLE:
        return status, np.empty((0, 2)), counts, bounds
    cst, iv, nc, na = _union_sets(geom, f, segs, seg_radius, r_min, r_max, l_phi, levels,
                                  partner, joints, nj)  # fmt: skip
    if cst != 0:
        return cst, iv, counts, bounds
    ncut = 0
    if na == 0 and nj == 0 and nc > 0:
        cut, ncut = _cut(per_joint, jc, iv[nj : nj + nc].copy(), nc)
        full = np.empty((nj + nc + na + ncut, 2))
        full[: nj + nc + na] = iv
        full[nj + nc + na :] = cut[:ncut]
        iv = full
    g2 = -1.0 if config & 1 else 1.0
    g6 = -1.0 if config & 4 else 1.0
    constant = _constant(sh, wr)
    for i in range(n_s):
        bounds[i] = _rate_bound_at(sh, wr, g2, g6, alpha, speeds[i], constant)
    counts[0], counts[1], counts[2], counts[3] = nj, nc, na, ncut
    return status, iv, counts, bounds


@_jit
def feasible(geom, f, config, lo, hi, segs, seg_radius, r_min, r_max, l_phi, levels, partner):
    """Everything :func:`~elbowroom.safety.feasible.feasible_set` needs, in one call.

    Returns ``(status, iv, info)``: ``status`` the IK status at alpha = 0
    (``UNREACHABLE`` or ``BAD_OBSTACLE``: nothing else is meaningful); ``iv`` the
    intervals of the joint-limit set, the clearance set, their intersection and the
    element sets, one after the other; ``info`` (int64) their counts
    ``[nj, nc, na]``, the element offsets into the element part (K + 1) and per
    element a flag (1: empty, 2: full circle, 0: neither). Two arrays instead of
    seven: each returned array costs numba a boxing. ``partner``: each element's
    predicted position, as in :func:`clearance` (``segs`` for none).
    """
    n_elem = segs.shape[0]
    info = np.zeros(3 + 2 * n_elem + 1, dtype=np.int64)
    status, _, _, _, _, joints, nj = _preamble(geom, f, config, lo, hi, segs, partner)
    if status == BAD_OBSTACLE or status == UNREACHABLE:
        return status, np.empty((0, 2)), info
    cst, elem, off, clear, nc = clearance(
        geom, f, segs, seg_radius, r_min, r_max, l_phi, levels, partner
    )
    if cst != 0:
        return cst, np.empty((0, 2)), info
    arcs = np.empty((max(nc, nj) + 2, 2))
    arcs, na = intersect(clear, nc, joints, nj, arcs)
    ne = elem.shape[0]
    iv = np.empty((nj + nc + na + ne, 2))
    iv[:nj] = joints[:nj]
    iv[nj : nj + nc] = clear
    iv[nj + nc : nj + nc + na] = arcs[:na]
    iv[nj + nc + na :] = elem
    info[0], info[1], info[2] = nj, nc, na
    for k in range(n_elem + 1):
        info[3 + k] = off[k]
    for k in range(n_elem):
        n = off[k + 1] - off[k]
        if n == 0:
            info[4 + n_elem + k] = 1
        elif n == 1 and elem[off[k], 0] <= -PI and elem[off[k], 1] >= PI:
            info[4 + n_elem + k] = 2
    return status, iv, info


# --------------------------------------------------------------------------- margins


@_jit
def _py_wrap(a):
    """``arcs._wrap`` (to (-pi, pi]) with Python's float ``%`` (``fmod``, then the
    divisor's sign), bit for bit."""
    if -PI < a <= PI:
        return a
    x = a + PI
    w = np.fmod(x, TWO_PI)
    if w != 0.0:
        if w < 0.0:
            w += TWO_PI
    else:
        w = 0.0
    w -= PI
    return PI if w <= -PI else w


@_jit
def best_margin_angle(geom, f, config, alphas, alpha_prev, segs, r_min, r_max):
    """The loop of ``ExactMethod._best_margin_angle``: the arm angle of ``alphas`` with
    the largest smallest margin of ``segs`` (ties: nearest ``alpha_prev``), with the
    same IK core, key points and segment margin (fastgeom_numba's ``margins``) and
    Python's tuple comparison of ``(-margin, distance)``, so the same choice. Returns
    ``(found, alpha)``.

    Two savings that keep the choice: only the margins are computed (``margins``
    also computes the Euclidean clearances, unused there), and an angle is left as
    soon as one element's margin is below the best angle's margin (its key is then
    strictly greater, whatever the other elements give).
    """
    q = np.empty(7)
    found = False
    best, b0, b1 = 0.0, 0.0, 0.0
    for i in range(alphas.shape[0]):
        a = alphas[i]
        if ik_into(geom, f, a, config, q) == UNREACHABLE:
            continue
        pts = key_points(geom, q)
        ps, pe, pw = pts[0], pts[1], pts[2]
        margin = np.inf
        worse = False
        for k in range(segs.shape[0]):
            m = segment_margin(ps, pe, pw, segs[k, 0], segs[k, 1], r_min, r_max)[0] - 0.0
            margin = min(margin, m)
            if found and -margin > b0:
                worse = True
                break
        if worse:
            continue
        k0, k1 = -margin, abs(_py_wrap(a - alpha_prev))
        if not found:
            take = True
        elif k0 == b0:
            take = k1 < b1
        else:
            take = k0 < b0
        if take:
            found, best, b0, b1 = True, a, k0, k1
    return found, best


@_jit
def best_margins(geom, f, segs, seg_radius, partner, r_min, r_max, n_report):
    """``feasible._best_margins``: per element the largest margin over ``n_report``
    arm angles ``-pi + i 2 pi / n_report`` (with a predicted position: of the smaller
    of its two margins) and the first angle where it is reached. The margins are
    fastgeom_numba's ``segment_margin`` (equal to the safety volume's to rounding,
    ``tests/test_fastgeom.py``). Returns ``(ok, best (K,), where (K,))``."""
    n_elem = segs.shape[0]
    best = np.full(n_elem, -np.inf)
    where = np.zeros(n_elem)
    ok, ps, pw, _, centre, radius, v0, w0 = _circle(geom, f)
    if not ok:
        return False, best, where
    step = TWO_PI / n_report
    pe = np.empty(3)
    for i in range(n_report):
        a = i * step - PI
        ca, sa = math.cos(a), math.sin(a)
        for j in range(3):
            pe[j] = centre[j] + radius * (ca * v0[j] + sa * w0[j])
        for k in range(n_elem):
            m = segment_margin(ps, pe, pw, segs[k, 0], segs[k, 1], r_min, r_max)[0]
            if not _same(segs, partner, k):
                m2 = segment_margin(ps, pe, pw, partner[k, 0], partner[k, 1], r_min, r_max)[0]
                m = m2 if m2 < m else m
            m -= seg_radius[k]
            if m > best[k]:
                best[k] = m
                where[k] = a
    return True, best, where
