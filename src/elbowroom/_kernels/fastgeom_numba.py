r"""Compiled scalar kernels of the control step (numba); imported lazily by ``_fastgeom``.

Importing this module imports numba; ``elbowroom`` never imports it at package import
time: :func:`elbowroom._kernels.fastgeom.get_backend` does, on first use.

Every kernel is decorated by :func:`elbowroom._kernels._jit.make_jit`'s ``jit``
(``njit(fastmath=False, error_model="numpy")``, cached on disk) and takes plain
float64 scalars and C-contiguous float64 arrays only:

* no ``fastmath``: the results are bitwise stable from run to run and the comparisons
  of the reference (``<``, ``==``, ``>=``) keep their IEEE meaning;
* ``error_model="numpy"``: a division by zero gives ``inf``/``nan`` as in the numpy
  reference instead of raising (every such division is guarded below, as there).

Each kernel transcribes one vectorized reference function line by line, in the same
order of operations where that is cheap, so that branch decisions (thresholds,
ties) agree; the tests check the results against the references to 1e-12:

==========================  ==================================================
kernel                      reference
==========================  ==================================================
:func:`ik`                  the IK core (:mod:`elbowroom._kernels.fastik`)
:func:`key_points`          :func:`elbowroom.kinematics.closed_form.key_points`
:func:`segment_segment`     :func:`elbowroom.safety.geometry._segment_segment`
:func:`closest_on_segment`  :func:`elbowroom.safety.geometry._closest_on_segment`
:func:`nearest_point`       :func:`elbowroom.safety.geometry.nearest_obstacle_point`
:func:`point_query`         :meth:`elbowroom.safety.volume.SafetyVolume.query`
:func:`cone_segment_min`    ``elbowroom.safety.volume._cone_segment_min``
:func:`segment_margin`      :meth:`elbowroom.safety.volume.SafetyVolume.segment_margin`
:func:`rotation_to_clear`   :func:`elbowroom.control.algorithm1.rotation_to_clear`
:func:`algorithm1`          :func:`elbowroom.control.algorithm1.algorithm1`
:func:`foresee_scores`     the scoring loop of ``Foresight.choose``
:func:`foresee_stops`      the foresight's stop-at-target candidates
:func:`foresee_fit`        the foresight's shared AR coefficients (its predictor)
:func:`foresee_predict`    the foresight's obstacle prediction from them
==========================  ==================================================

The tolerance constants are imported from the reference modules (one definition
each). numba freezes them at compile time; the cache key includes their values and
the IK core's source (:mod:`elbowroom._kernels._jit`), so a change elsewhere
recompiles instead of loading stale machine code.

The building blocks (points as length-3 array views, scalar results, no allocation)
are public within the package so that other kernels (the exact method of
``elbowroom.safety.feasible``) can call them from their own ``@njit`` code.
"""

from __future__ import annotations

import math

import numpy as np

from ..control.algorithm1 import AXIS_TOL, SOLID_FORE, SOLID_NONE, SOLID_SPHERE, SOLID_UPPER
from ..kinematics._ik_core import UNREACHABLE
from ..safety.geometry import PARALLEL_SIN_SQ, ZERO_LENGTH_SQ
from ..safety.volume import _DEN_TINY as DEN_TINY
from ..safety.volume import _U_SLACK as U_SLACK
from ._jit import make_jit
from .fastik import fk_core, ik

#: Rounding allowance (m) of the margin lower bound of :func:`link_margin_below`: the
#: bound's few operations on coordinates of at most a few metres round by far less.
MARGIN_BOUND_SLACK = 1e-9

# The constants above (the reference modules' own, one definition each, and this one);
# numba freezes them into the machine code, and make_jit keys the cache on their values.
_jit = make_jit(globals())
_inline = _jit.inline


# --------------------------------------------------------------------------- kinematics


@_jit
def key_points(geom, q):
    """Shoulder, elbow, wrist, flange, shape (4, 3), base frame, m (the one forward
    kinematics, :func:`~elbowroom.kinematics._ik_core.fk_core`).

    NaN joints give NaN points (also the shoulder, as the reference).
    """
    c = (math.cos(q[0]), math.cos(q[1]), math.cos(q[2]), math.cos(q[3]), math.cos(q[4]),
         math.cos(q[5]), math.cos(q[6]))  # fmt: skip
    s = (math.sin(q[0]), math.sin(q[1]), math.sin(q[2]), math.sin(q[3]), math.sin(q[4]),
         math.sin(q[5]), math.sin(q[6]))  # fmt: skip
    pts = fk_core(geom, c, s)[3]
    out = np.empty((4, 3))
    for k in range(4):
        out[k, 0], out[k, 1], out[k, 2] = pts[3 * k], pts[3 * k + 1], pts[3 * k + 2]
    return out


# --------------------------------------------------------------------------- geometry


@_inline
def _clip01(x):
    return min(max(x, 0.0), 1.0)


@_inline
def closest_on_segment(p, a, b):
    """Parameter ``t`` in [0, 1] of the point of ``[a, b]`` closest to ``p`` (0 for a point)."""
    dx, dy, dz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    dd = dx * dx + dy * dy + dz * dz
    if dd <= ZERO_LENGTH_SQ:
        return 0.0
    t = ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy + (p[2] - a[2]) * dz) / dd
    return _clip01(t)


@_inline
def segment_segment(p0, p1, q0, q1):
    """Closest points of ``[p0, p1]`` and ``[q0, q1]`` (Ericson 5.1.9, as the reference).

    Returns ``(s, t, distance)``: ``c_p = p0 + s (p1 - p0)``, ``c_q = q0 + t (q1 - q0)``.
    """
    d1x, d1y, d1z = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
    d2x, d2y, d2z = q1[0] - q0[0], q1[1] - q0[1], q1[2] - q0[2]
    rx, ry, rz = p0[0] - q0[0], p0[1] - q0[1], p0[2] - q0[2]
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    c = d1x * rx + d1y * ry + d1z * rz
    b = d1x * d2x + d1y * d2y + d1z * d2z
    p_point = a <= ZERO_LENGTH_SQ
    q_point = e <= ZERO_LENGTH_SQ
    a_safe = 1.0 if p_point else a
    e_safe = 1.0 if q_point else e
    # n = d1 x d2 and d2 x r, components in the reference's cyclic order (z, x, y).
    n0, n1, n2 = d1x * d2y - d1y * d2x, d1y * d2z - d1z * d2y, d1z * d2x - d1x * d2z
    m0, m1, m2 = d2x * ry - d2y * rx, d2y * rz - d2z * ry, d2z * rx - d2x * rz
    nn = n0 * n0 + n1 * n1 + n2 * n2
    parallel = (nn <= PARALLEL_SIN_SQ * a * e) or p_point or q_point
    s = (n0 * m0 + n1 * m1 + n2 * m2) / (1.0 if parallel else nn)
    s = 0.0 if parallel else _clip01(s)
    t = (b * s + f) / e_safe
    s_at_t0 = _clip01(-c / a_safe)
    if t < 0.0:
        s = s_at_t0
    elif t > 1.0:
        s = _clip01((b - c) / a_safe)
    t = _clip01(t)
    if q_point:
        s = s_at_t0
        t = 0.0
    if p_point:
        s = 0.0
    dx = (p0[0] + s * d1x) - (q0[0] + t * d2x)
    dy = (p0[1] + s * d1y) - (q0[1] + t * d2y)
    dz = (p0[2] + s * d1z) - (q0[2] + t * d2z)
    return s, t, math.sqrt(dx * dx + dy * dy + dz * dz)


@_jit
def nearest_point(pts, segs, radius, out):
    """Obstacle point nearest to the links ``pts[0]-pts[1]`` and ``pts[1]-pts[2]``.

    ``radius`` (K,): element k's surface distance is its segment's minus ``radius[k]``
    (``geometry.nearest_obstacle_point``). Writes the point on the nearest element's
    segment into ``out`` (3,) and returns ``(surface distance, index)`` (``inf, -1``
    for ``K = 0``, ``out`` untouched). Ties: the first segment, upper arm before forearm.
    """
    best = np.inf
    index = -1
    best_s = 0.0
    for k in range(segs.shape[0]):
        a, b = segs[k, 0], segs[k, 1]
        for j in range(2):
            s, _, d = segment_segment(a, b, pts[j], pts[j + 1])
            d = d - radius[k]
            if d < best:
                best, index, best_s = d, k, s
    if index >= 0:
        a, b = segs[index, 0], segs[index, 1]
        for i in range(3):
            out[i] = a[i] + best_s * (b[i] - a[i])
    return best, index


# --------------------------------------------------------------------------- safety volume


@_jit
def point_query(ps, pe, pw, p, r_min, r_max):
    """Eq. 15-17 for one point (``SafetyVolume.query``).

    Returns ``(u1, u2, d_a, d_b, d_c, d_m1, d_m2, margin_upper, margin_fore,
    margin_sphere)``; a cone's margin is ``inf`` where its ``u`` is outside [0, 1].
    """
    e1x, e1y, e1z = pe[0] - ps[0], pe[1] - ps[1], pe[2] - ps[2]
    e2x, e2y, e2z = pw[0] - pe[0], pw[1] - pe[1], pw[2] - pe[2]
    l1 = e1x * e1x + e1y * e1y + e1z * e1z
    l2 = e2x * e2x + e2y * e2y + e2z * e2z
    u1 = ((p[0] - ps[0]) * e1x + (p[1] - ps[1]) * e1y + (p[2] - ps[2]) * e1z) / (
        np.inf if l1 <= ZERO_LENGTH_SQ else l1
    )
    u2 = ((p[0] - pe[0]) * e2x + (p[1] - pe[1]) * e2y + (p[2] - pe[2]) * e2z) / (
        np.inf if l2 <= ZERO_LENGTH_SQ else l2
    )
    ax = p[0] - (ps[0] + u1 * e1x)
    ay = p[1] - (ps[1] + u1 * e1y)
    az = p[2] - (ps[2] + u1 * e1z)
    bx, by, bz = p[0] - pe[0], p[1] - pe[1], p[2] - pe[2]
    cx = p[0] - (pe[0] + u2 * e2x)
    cy = p[1] - (pe[1] + u2 * e2y)
    cz = p[2] - (pe[2] + u2 * e2z)
    d_a = math.sqrt(ax * ax + ay * ay + az * az)
    d_b = math.sqrt(bx * bx + by * by + bz * bz)
    d_c = math.sqrt(cx * cx + cy * cy + cz * cz)
    d_m1 = (1.0 - u1) * r_min + u1 * r_max  # Eq. 17
    d_m2 = (1.0 - u2) * r_max + u2 * r_min  # Eq. 17 (Algorithm 1 swaps the radii)
    m_upper = d_a - d_m1 if 0.0 <= u1 <= 1.0 else np.inf
    m_fore = d_c - d_m2 if 0.0 <= u2 <= 1.0 else np.inf
    return u1, u2, d_a, d_b, d_c, d_m1, d_m2, m_upper, m_fore, d_b - r_max


@_inline
def cone_segment_min(start, end, origin, tip, r0, r1):
    """Minimum of a cone's radial margin over ``X(t) = start + t (end - start)``.

    The cone is on ``origin -> tip``, radius ``r0`` at ``origin`` and ``r1`` at ``tip``
    (``safety._cone_segment_min``, with its ``_U_SLACK`` widening). Returns
    ``(margin, t)``; ``margin = inf`` where the segment never enters the cone's extent.
    """
    dx, dy, dz = end[0] - start[0], end[1] - start[1], end[2] - start[2]
    ax, ay, az = tip[0] - origin[0], tip[1] - origin[1], tip[2] - origin[2]
    l_sq = ax * ax + ay * ay + az * az
    length = math.sqrt(l_sq)
    length_safe = 1.0 if l_sq <= ZERO_LENGTH_SQ else length
    ex, ey, ez = ax / length_safe, ay / length_safe, az / length_safe
    w0x, w0y, w0z = start[0] - origin[0], start[1] - origin[1], start[2] - origin[2]
    z0 = w0x * ex + w0y * ey + w0z * ez
    z_d = dx * ex + dy * ey + dz * ez
    z_lo = -U_SLACK * length
    z_hi = length - z_lo
    if z_d * z_d <= ZERO_LENGTH_SQ:  # flat: counts as inside if either end is
        z1 = z0 + z_d
        inside = (z_lo <= z0 <= z_hi) or (z_lo <= z1 <= z_hi)
        lo = 0.0 if inside else 1.0
        hi = 1.0 if inside else 0.0
    else:
        t_a = (z_lo - z0) / z_d
        t_b = (z_hi - z0) / z_d
        lo = max(min(t_a, t_b), 0.0)
        hi = min(max(t_a, t_b), 1.0)
    if lo > hi:
        return np.inf, lo
    p0x, p0y, p0z = w0x - z0 * ex, w0y - z0 * ey, w0z - z0 * ez
    pdx, pdy, pdz = dx - z_d * ex, dy - z_d * ey, dz - z_d * ez
    a = pdx * pdx + pdy * pdy + pdz * pdz
    k = z_d * ((r1 - r0) / length_safe)
    den = a * (a - k * k)
    if den > DEN_TINY:
        t_star = -(p0x * pdx + p0y * pdy + p0z * pdz) / a
        hx, hy, hz = p0x + t_star * pdx, p0y + t_star * pdy, p0z + t_star * pdz
        h = math.sqrt(hx * hx + hy * hy + hz * hz)
        t_free = t_star + k * h / math.sqrt(den)
    else:
        t_free = hi if k > 0.0 else lo
    t = min(max(t_free, lo), hi)
    wx, wy, wz = w0x + t * dx, w0y + t * dy, w0z + t * dz
    z = wx * ex + wy * ey + wz * ez
    rx, ry, rz = wx - z * ex, wy - z * ey, wz - z * ez
    radial = math.sqrt(rx * rx + ry * ry + rz * rz)
    u = _clip01(z / length_safe)
    return radial - (r0 + u * (r1 - r0)), t


@_inline
def segment_margin(ps, pe, pw, a, b, r_min, r_max):
    """Exact minimum of the point margin over the segment ``[a, b]`` (``segment_margin``).

    Returns ``(margin, solid, t, margin_upper, margin_fore, margin_sphere)``.
    """
    m_upper, t_upper = cone_segment_min(a, b, ps, pe, r_min, r_max)
    m_fore, t_fore = cone_segment_min(a, b, pe, pw, r_max, r_min)
    t_s = closest_on_segment(pe, a, b)
    cx = a[0] + t_s * (b[0] - a[0]) - pe[0]
    cy = a[1] + t_s * (b[1] - a[1]) - pe[1]
    cz = a[2] + t_s * (b[2] - a[2]) - pe[2]
    m_sphere = math.sqrt(cx * cx + cy * cy + cz * cz) - r_max
    margin = min(min(m_upper, m_fore), m_sphere)
    if m_upper <= m_fore and m_upper <= m_sphere:
        return margin, SOLID_UPPER, t_upper, m_upper, m_fore, m_sphere
    if m_fore <= m_sphere:
        return margin, SOLID_FORE, t_fore, m_upper, m_fore, m_sphere
    return margin, SOLID_SPHERE, t_s, m_upper, m_fore, m_sphere


@_jit
def link_margins(pts, segs, radius, r_min, r_max):
    """(smallest segment margin, smallest Euclidean clearance to the links); inf for K = 0.

    Element k's margin and clearance are its segment's minus ``radius[k]`` (K,).
    """
    margin = np.inf
    clear = np.inf
    ps, pe, pw = pts[0], pts[1], pts[2]
    for k in range(segs.shape[0]):
        a, b = segs[k, 0], segs[k, 1]
        m = segment_margin(ps, pe, pw, a, b, r_min, r_max)[0] - radius[k]
        margin = min(margin, m)
        d_upper = segment_segment(a, b, ps, pe)[2]
        d_fore = segment_segment(a, b, pe, pw)[2]
        clear = min(clear, min(d_upper, d_fore) - radius[k])
    return margin, clear


@_jit
def margins(geom, q, segs, radius, r_min, r_max):
    """:func:`link_margins` at the key points of the joint vector ``q`` (7,)."""
    return link_margins(key_points(geom, q), segs, radius, r_min, r_max)


@_jit
def _link_ball(p0, p1):
    """Centre (3 floats) and radius of a ball holding the cone axis ``p0 -> p1`` with the
    extent slack of :func:`cone_segment_min` (``U_SLACK`` of its length at each end)."""
    dx, dy, dz = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    cx, cy, cz = p0[0] + 0.5 * dx, p0[1] + 0.5 * dy, p0[2] + 0.5 * dz
    return cx, cy, cz, length * (0.5 + U_SLACK)


@_jit
def link_margin_below(pts, segs, radius, r_min, r_max, floor):
    """The smallest element margin of :func:`link_margins` where it is below ``floor``.

    Returns the same float, bit for bit, where :func:`link_margins`' margin is below
    ``floor``, and otherwise some value ``>= floor`` (inf for K = 0), without computing
    every element's margin (no clearances): an element is skipped where a lower bound
    of its margin is no smaller than ``floor`` or the smallest margin found so far.

    The bound: every point with a finite cone margin lies within the cone's extent, so
    its radial distance is its distance to the axis segment widened by ``U_SLACK`` at
    both ends, inside the ball :func:`_link_ball`; the radius is at most ``r_max`` and
    the elbow sphere's centre lies in both balls. So an element of half-length ``h`` and
    midpoint ``c`` has a margin of at least ``min_b(|c - c_b| - R_b) - h - r_max -
    radius[k]`` (less ``MARGIN_BOUND_SLACK`` for rounding).
    """
    ps, pe, pw = pts[0], pts[1], pts[2]
    ux, uy, uz, ur = _link_ball(ps, pe)
    fx, fy, fz, fr = _link_ball(pe, pw)
    reach = max(r_min, r_max) + MARGIN_BOUND_SLACK
    margin = np.inf
    for k in range(segs.shape[0]):
        a, b = segs[k, 0], segs[k, 1]
        dx, dy, dz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
        cx, cy, cz = a[0] + 0.5 * dx, a[1] + 0.5 * dy, a[2] + 0.5 * dz
        half = 0.5 * math.sqrt(dx * dx + dy * dy + dz * dz)
        ex, ey, ez = cx - ux, cy - uy, cz - uz
        d_u = math.sqrt(ex * ex + ey * ey + ez * ez) - ur
        ex, ey, ez = cx - fx, cy - fy, cz - fz
        d_f = math.sqrt(ex * ex + ey * ey + ez * ez) - fr
        bound = min(d_u, d_f) - half - reach - radius[k]
        if bound >= min(margin, floor):
            continue  # its margin cannot be below either
        m = segment_margin(ps, pe, pw, a, b, r_min, r_max)[0] - radius[k]
        margin = min(margin, m)
    return margin


@_jit
def foresee_scores(
    geom, rows, config, alpha0, steps, horizon, radius, r_min, r_max, lo, hi, best_neg,
    best_depth, best_key
):  # fmt: skip
    """Scores of candidate arm-angle step sequences (``Foresight.choose``, control/foresight.py).

    Row c of ``steps`` (C, H) is summed from ``alpha0``; at sample h the margin of the
    obstacles ``horizon[h]`` (H, K, 2, 3) at the IK of ``rows`` there is taken. Returns
    the negative margins counted (C,), the summed depth of those margins (C,), m, and
    minus the worst margin (C,), m; H + 1, inf and inf where an angle leaves [lo, hi] or
    is unreachable (the same key as the Python loop).

    (``best_neg``, ``best_depth``, ``best_key``) is the best key so far (the caller's,
    before row 0); rows are taken in order and the best is kept as the caller keeps it
    (the smaller tuple wins, ties keep the earlier). A row whose key already compares
    no smaller than the best on the terms that can only grow cannot win (its count, its
    depth and minus its worst margin only grow): it stops there and gets H + 1, inf and
    inf. So the row the caller chooses, and its key, are those of the full computation;
    pass H + 1, inf and inf to score every row in full.
    """
    n_c, n_h = steps.shape
    neg = np.zeros(n_c, np.int64)
    deep = np.empty(n_c)
    key = np.empty(n_c)
    for c in range(n_c):
        a = alpha0
        count = 0
        depth = 0.0
        worst = np.inf
        bad = False
        for h in range(n_h):
            a += steps[c, h]
            if not lo <= a <= hi:
                bad = True
                break
            q, status = ik(geom, rows, a, config)
            if status == UNREACHABLE:
                bad = True
                break
            # Only a margin below max(0, worst) changes the count, the depth or the worst
            # margin.
            floor = max(0.0, worst)
            m = link_margin_below(key_points(geom, q), horizon[h], radius, r_min, r_max, floor)
            if m < 0.0:
                count += 1
                depth -= m
            worst = min(worst, m)
            # Cannot win: its count, its depth and minus its worst margin only grow.
            if count > best_neg or (
                count == best_neg
                and (depth > best_depth or (depth == best_depth and -worst >= best_key))
            ):
                bad = True
                break
        if bad:
            neg[c] = n_h + 1
            deep[c] = np.inf
            key[c] = np.inf
        else:
            neg[c] = count
            deep[c] = depth
            key[c] = -worst
            if count < best_neg or (
                count == best_neg
                and (depth < best_depth or (depth == best_depth and -worst < best_key))
            ):
                best_neg, best_depth, best_key = count, depth, -worst
    return neg, deep, key


@_jit
def foresee_stops(alpha0, step0, accel0, targets, lim, dv, dj, n_h):
    """Step sequences (C, n_h) braking to a stop at each of ``targets`` (C,) from the arm
    angle ``alpha0`` moving ``step0`` per sample with the step change ``accel0``: the step
    that stops within the distance left (``control.accel_plan._brake_step`` of ``dv``), the
    change of the step within ``dv``, its change within ``dj``, the step within ``lim``
    (``Foresight.choose``'s Python ``stop_at``: the same operations in its order)."""
    out = np.empty((targets.size, n_h))
    for c in range(targets.size):
        p = alpha0
        s = step0
        a = accel0
        x = targets[c]
        for h in range(n_h):
            d = x - p
            b = dv * (math.sqrt(2.0 * abs(d) / dv + 0.25) - 0.5)
            want = math.copysign(min(lim, b), d)
            a = min(max(min(max(want - s, -dv), dv), a - dj), a + dj)
            s = min(max(s + a, -lim), lim)
            p += s
            out[c, h] = s
    return out


@_jit
def foresee_fit(frames, cols, order, ridge, still):
    """AR coefficients (order,) shared by the coordinates ``cols`` (int array) of
    ``frames`` (n, N), oldest first (``Foresight.choose``; numpy reference
    ``control.foresight._ar_fit_numpy`` on ``frames[:, cols]``).

    Least squares of y[t] ~ sum_i c_i y[t-1-i] over t = order .. n-1, y the
    coordinates minus their window means, through the normal equations with ``ridge``
    times their mean diagonal added (Cholesky). All zero where the coordinates' rms
    motion about their means is at most ``still`` (m): a window that does not move.
    Every sum is taken in the order of the definition (means over t, products over the
    coordinates, normal equations over t), the independent sums side by side.
    """
    n = frames.shape[0]
    n_x = cols.size
    p = order
    mu = np.zeros(n_x)
    for t in range(n):
        for j in range(n_x):
            mu[j] += frames[t, cols[j]]
    for j in range(n_x):
        mu[j] /= n
    y = np.empty((n, n_x))  # time-major: the products below read rows in order
    for t in range(n):
        for j in range(n_x):
            y[t, j] = frames[t, cols[j]] - mu[j]
    # lag[u, l] = <y[u], y[u - l]> (l = 0..p, u >= l); the normal equations are sums of
    # them over ranges of u: g[i, k] (k >= i) over u = p-1-i .. n-2-i at lag k - i, the
    # right side rhs[i] over u = p .. n-1 at lag i + 1. Four lags at a time: four
    # independent sums over the coordinates.
    lag = np.zeros((n, p + 1))
    for u in range(n):
        top = min(p, u)
        lg = 0
        while lg + 3 <= top:
            s0 = s1 = s2 = s3 = 0.0
            for j in range(n_x):
                x = y[u, j]
                s0 += x * y[u - lg, j]
                s1 += x * y[u - lg - 1, j]
                s2 += x * y[u - lg - 2, j]
                s3 += x * y[u - lg - 3, j]
            lag[u, lg], lag[u, lg + 1], lag[u, lg + 2], lag[u, lg + 3] = s0, s1, s2, s3
            lg += 4
        while lg <= top:
            s0 = 0.0
            for j in range(n_x):
                s0 += y[u, j] * y[u - lg, j]
            lag[u, lg] = s0
            lg += 1
    g = np.zeros((p, p))
    acc = np.zeros(p)
    for i in range(p):  # row i: its sums share the range of u
        w = p - i
        for d in range(w):
            acc[d] = 0.0
        for u in range(p - 1 - i, n - 1 - i):
            for d in range(w):
                acc[d] += lag[u, d]
        for d in range(w):
            g[i, i + d] = acc[d]
    rhs = np.zeros(p)
    for u in range(p, n):
        for i in range(p):
            rhs[i] += lag[u, i + 1]
    for i in range(p):
        for k in range(i):
            g[i, k] = g[k, i]
    diag = 0.0
    for i in range(p):
        diag += g[i, i]
    coef = np.zeros(p)
    if not diag > p * (n - p) * n_x * still * still:
        return coef
    lam = ridge * diag / p
    for i in range(p):
        g[i, i] += lam
    # Cholesky g = L L^T in place (lower), then two triangular solves.
    for i in range(p):
        for k in range(i + 1):
            s = g[i, k]
            for m in range(k):
                s -= g[i, m] * g[k, m]
            if i == k:
                if not s > 0.0:
                    return np.zeros(p)
                g[i, i] = math.sqrt(s)
            else:
                g[i, k] = s / g[k, k]
    for i in range(p):
        s = rhs[i]
        for m in range(i):
            s -= g[i, m] * coef[m]
        coef[i] = s / g[i, i]
    for i in range(p - 1, -1, -1):
        s = coef[i]
        for m in range(i + 1, p):
            s -= g[m, i] * coef[m]
        coef[i] = s / g[i, i]
    return coef


@_jit
def foresee_predict(frames, coef, n_ahead, max_step):
    """The next ``n_ahead`` rows (n_ahead, N) of ``frames`` (n, N), oldest first, by the
    AR recursion with ``coef`` (p,) on the de-meaned coordinates; every point (three
    consecutive coordinates) at most ``max_step`` * h from its last position at row h
    (numpy reference ``control.foresight._ar_predict_numpy``)."""
    n, n_x = frames.shape
    p = coef.size
    mu = np.zeros(n_x)
    for t in range(n):  # the sums over t, the coordinates side by side
        for j in range(n_x):
            mu[j] += frames[t, j]
    for j in range(n_x):
        mu[j] /= n
    buf = np.empty((p + n_ahead, n_x))  # de-meaned rows, oldest first
    for i in range(p):
        for j in range(n_x):
            buf[i, j] = frames[n - p + i, j] - mu[j]
    out = np.empty((n_ahead, n_x))
    acc = np.empty(n_x)
    for h in range(n_ahead):
        r = p + h
        for j in range(n_x):
            acc[j] = 0.0
        for i in range(p):  # each coordinate's sum over i in order, side by side
            c = coef[i]
            for j in range(n_x):
                acc[j] += c * buf[r - 1 - i, j]
        for j in range(n_x):
            buf[r, j] = acc[j]
            out[h, j] = acc[j] + mu[j]
        cap = max_step * (h + 1)
        for q in range(n_x // 3):
            dx = out[h, 3 * q] - frames[n - 1, 3 * q]
            dy = out[h, 3 * q + 1] - frames[n - 1, 3 * q + 1]
            dz = out[h, 3 * q + 2] - frames[n - 1, 3 * q + 2]
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            if d > cap:
                f = cap / d
                out[h, 3 * q] = frames[n - 1, 3 * q] + f * dx
                out[h, 3 * q + 1] = frames[n - 1, 3 * q + 1] + f * dy
                out[h, 3 * q + 2] = frames[n - 1, 3 * q + 2] + f * dz
    return out


# --------------------------------------------------------------------------- Algorithm 1


@_jit
def rotation_to_clear(p_col, p_c, ps, pw, required, side_hint):
    """``avoidance.rotation_to_clear`` for one item: ``(delta, side, clearable, tie)``."""
    ax, ay, az = pw[0] - ps[0], pw[1] - ps[1], pw[2] - ps[2]
    norm = math.sqrt(ax * ax + ay * ay + az * az)
    ux, uy, uz = ax / norm, ay / norm, az / norm
    # _decompose(p_col) and _decompose(p_c)
    rx, ry, rz = p_col[0] - ps[0], p_col[1] - ps[1], p_col[2] - ps[2]
    h_x = rx * ux + ry * uy + rz * uz
    xx, xy, xz = rx - h_x * ux, ry - h_x * uy, rz - h_x * uz
    r_x = math.sqrt(xx * xx + xy * xy + xz * xz)
    rx, ry, rz = p_c[0] - ps[0], p_c[1] - ps[1], p_c[2] - ps[2]
    h_c = rx * ux + ry * uy + rz * uz
    cx, cy, cz = rx - h_c * ux, ry - h_c * uy, rz - h_c * uz
    r_c = math.sqrt(cx * cx + cy * cy + cz * cz)
    on_axis = r_x < AXIS_TOL or r_c < AXIS_TOL
    denom = 1.0 if on_axis else 2.0 * r_x * r_c
    dh = h_x - h_c
    cos_phi = (dh * dh + r_x * r_x + r_c * r_c - required * required) / denom
    clearable = cos_phi >= -1.0 and not on_axis
    phi = math.acos(min(max(cos_phi, -1.0), 1.0))
    cross = (xy * cz - xz * cy) * ux + (xz * cx - xx * cz) * uy + (xx * cy - xy * cx) * uz
    beta = math.atan2(cross, xx * cx + xy * cy + xz * cz)
    tie = beta == 0.0
    side = 1.0 if beta > 0.0 else (-1.0 if beta < 0.0 else side_hint)
    delta = 0.0 if on_axis or abs(beta) >= phi else beta - side * phi
    return delta, side, clearable, tie


@_jit
def algorithm1(pts, p_c, has_obstacle, r_min, r_max, side_hint, p_col):
    """``avoidance.algorithm1`` for one obstacle point; writes ``p_col`` (3,).

    Returns ``(imminent, solid, d_mc, distance, delta, side, clearable, tie)``.
    """
    ps, pe, pw = pts[0], pts[1], pts[2]
    u1, u2, d_a, d_b, d_c, d_m1, d_m2, m_upper, m_fore, m_sphere = point_query(
        ps, pe, pw, p_c, r_min, r_max
    )
    # Among the violated solids the smallest measured distance (first on ties).
    solid = SOLID_NONE
    best = np.inf
    if m_upper < 0.0 and d_a < best:
        solid, best = SOLID_UPPER, d_a
    if m_fore < 0.0 and d_c < best:
        solid, best = SOLID_FORE, d_c
    if m_sphere < 0.0 and d_b < best:
        solid, best = SOLID_SPHERE, d_b
    imminent = solid != SOLID_NONE and has_obstacle
    if not imminent:
        solid = SOLID_NONE
    if solid == SOLID_FORE:
        d_mc, distance = d_m2, d_c
        for i in range(3):
            p_col[i] = pe[i] + u2 * (pw[i] - pe[i])
    elif solid == SOLID_SPHERE:
        d_mc, distance = r_max, d_b
        p_col[:] = pe
    elif solid == SOLID_UPPER:
        d_mc, distance = d_m1, d_a
        for i in range(3):
            p_col[i] = ps[i] + u1 * (pe[i] - ps[i])
    else:  # nothing imminent: the reference reports the upper-arm distance, P_col = P_e
        d_mc, distance = 0.0, d_a
        p_col[:] = pe
    if not imminent:
        return False, SOLID_NONE, 0.0, distance, 0.0, side_hint, True, False
    delta, side, clearable, tie = rotation_to_clear(p_col, p_c, ps, pw, d_mc, side_hint)
    return True, solid, d_mc, distance, delta, side, clearable, tie


@_jit
def paper_step_geometry(geom, rows, alpha_pref, config, segs, radius, r_min, r_max, side_hint):
    """IK at the preferred arm angle, nearest obstacle point and Algorithm 1 in one call.

    See :class:`elbowroom._kernels.fastgeom.StepGeometry` for the returned tuple's fields.
    ``radius`` (K,): the nearest element is the nearest *surface*; Algorithm 1 runs on
    its core point with the volume's radii grown by its radius (the same margins).
    """
    q, status = ik(geom, rows, alpha_pref, config)
    pts = key_points(geom, q)
    p_c = np.empty(3)
    p_col = np.empty(3)
    if status == UNREACHABLE:
        p_c[:] = np.nan
        p_col[:] = np.nan
        return (status, q, pts, p_c, np.nan, -1, False, SOLID_NONE, 0.0, np.nan, p_col,
                0.0, side_hint, False, False)  # fmt: skip
    p_c[:] = pts[1]
    dist, index = nearest_point(pts, segs, radius, p_c)
    grow = radius[index] if index >= 0 else 0.0
    imminent, solid, d_mc, distance, delta, side, clearable, tie = algorithm1(
        pts, p_c, index >= 0, r_min + grow, r_max + grow, side_hint, p_col
    )
    return (status, q, pts, p_c, dist, index, imminent, solid, d_mc, distance, p_col,
            delta, side, clearable, tie)  # fmt: skip
