"""Compiled joint-limit arcs and arm-angle rate bounds (part of :mod:`.fastarcs`).

The joint sinusoids of one pose (R3 and M as A sin + B cos + C, one IK at alpha = 0),
the exact joint-limit arcs built from them, the cut of a set by each joint's arcs and
the speed-derived rate bound. References: :mod:`elbowroom.safety.joint_limits`
(``tests/test_fastarcs.py``).
"""

from __future__ import annotations

import math

import numpy as np

from ..kinematics._ik_core import ELBOW_SINGULAR, UNREACHABLE
from ._jit import make_jit
from .fastarcs_sets import (
    FILES,
    JCAP,
    PI,
    _angle_band,
    _copy,
    _cos_band,
    _grow,
    _set_full,
    intersect,
    merge,
)
from .fastik import fk_core, ik_into

# The constants are the reference modules' own (one definition each); numba freezes
# them into the machine code, and make_jit keys the cache on their values and FILES.
_jit = make_jit(globals(), FILES)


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


@_jit
def singular_band(geom, f, config, lo, hi):
    """The exact method's blocked arm angles of its escape (``ExactMethod._escape_way``):
    the closure of the complement of the intersection of joint 2's and joint 6's limit
    arcs (``ArcSet.complement`` of ``ArcSet.intersect``, the same operations: the gaps
    between the sorted pieces that have a positive width, merged). ``lo``, ``hi`` (7,)
    the limits, rad. Returns ``(status, out, n)``: the IK status at alpha = 0
    (``UNREACHABLE``: nothing meaningful) and the intervals ``out[:n]``."""
    per_joint = np.empty((7, JCAP, 2))
    counts = np.zeros(7, dtype=np.int64)
    joints = np.empty((JCAP, 2))
    status, _ = joint_arcs(geom, f, config, lo, hi, per_joint, counts, joints)
    out = np.empty((JCAP + 1, 2))
    if status == UNREACHABLE:
        return status, out, 0
    both = np.empty((JCAP, 2))
    both, n = intersect(per_joint[1], counts[1], per_joint[5], counts[5], both)
    if n == 0:
        return status, out, _set_full(out)
    out = np.empty((n + 1, 2))
    m = 0
    start = -PI
    for k in range(n + 1):
        end = both[k, 0] if k < n else PI
        if end > start:  # zero-width gaps are touching pieces or a piece at -pi/pi
            out[m, 0] = start
            out[m, 1] = end
            m += 1
        if k < n:
            start = both[k, 1]
    return status, out, merge(out, m)
