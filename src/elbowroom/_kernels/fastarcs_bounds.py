"""Compiled clearance indicator and its bounds (part of :mod:`.fastarcs`).

The per-element terms of the clearance indicator at an arm angle (the cone and sphere
terms of :mod:`elbowroom.safety.clearance`), the elbow circle of a pose, the
alpha-independent table of every element and its Lipschitz bound, and the checks of
the obstacle arrays. The branch and bound that uses them is in :mod:`.fastarcs_refine`.
"""

from __future__ import annotations

import math

import numpy as np

from ..kinematics._ik_core import REACH_TOL, SINGULAR_TOL
from ..safety.clearance import _DEN_TINY as DEN_TINY
from ._jit import make_jit
from .fastarcs_sets import FILES
from .fastgeom_numba import closest_on_segment

# The constants are the reference modules' own (one definition each); numba freezes
# them into the machine code, and make_jit keys the cache on their values and FILES.
_jit = make_jit(globals(), FILES)
# The per-cell term evaluations (_terms_at, _terms, _cell_terms: array views per call)
# are compiled into their callers: exact_sets on the paper run's calls 51-54 -> 43-44 us
# (per-call minimum over 15 passes). Inlining the scalar blocks below them as well
# (_cone_phi_min, _phi_at, _quad_roots) gained nothing and took 7 min to compile.
_inline = _jit.inline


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


@_inline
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


@_inline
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


#: Certified clearance (m) an element's position must have at every arm angle, by the
#: distance bounds of :func:`screen_masks`, for the branch and bound to skip its terms.
#: Its terms are then at least SCREEN_MARGIN / (2 (1 + |k|)) (|k| the cone's radius
#: slope), about 1e-7 m, where their rounding is about 1e-15: they could never rule a
#: cell out, so skipping them leaves the certified set as it is, bit for bit.
SCREEN_MARGIN = 1e-6


@_inline
def _seg_point(segs, k, p):
    """Distance from the point ``p`` (3,) to segment ``k`` of ``segs`` (K, 2, 3), at
    fastgeom_numba's closest point (a segment shorter than its ZERO_LENGTH_SQ: its start,
    off by at most that length, far below SCREEN_MARGIN)."""
    a, b = segs[k, 0], segs[k, 1]
    t = closest_on_segment(p, a, b)
    ex = a[0] + t * (b[0] - a[0]) - p[0]
    ey = a[1] + t * (b[1] - a[1]) - p[1]
    ez = a[2] + t * (b[2] - a[2]) - p[2]
    return math.sqrt(ex * ex + ey * ey + ez * ez)


@_jit
def screen_masks(geom, f, segs, partner, masks, r_lo, r_hi):
    r"""Clear the term bits (``masks`` of :func:`_table`, in place) of the solids that
    an element's position clears at every arm angle; returns how many elements are
    left with no term (the branch and bound then never evaluates them).

    With the elbow E on its circle (centre C, radius rho, at ``axial`` along the
    shoulder-wrist axis u from S, the wrist W at ``length``), every upper-arm axis
    S-E lies in the ball of centre S + (axial/2) u and radius sqrt(axial^2/4 +
    rho^2), every forearm axis E-W in the ball of centre S + ((axial + length)/2) u
    and radius sqrt(((length - axial)/2)^2 + rho^2), and |X - E| >= |X - C| - rho.
    A cone term max(radial - r(s), -s, s - L) is at least m / (2 (1 + |k|)) at every
    point at least r_big + m from its axis segment (r_big the larger of its two radii,
    k its slope; beyond an end -s or s - L takes over where the extrapolated radius
    could grow), and the sphere term |X - E| - r_hi at least m where |X - C| - rho >=
    r_hi + m: with m = SCREEN_MARGIN the bit is cleared. ``r_lo``, ``r_hi`` (K,) the
    radii of :func:`_refine_all`; ``masks`` bits 3-5 are the predicted positions'.
    """
    ok, ps, pw, u, centre, radius, _, _ = _circle(geom, f)
    if not ok:
        return 0
    wx, wy, wz = pw[0] - ps[0], pw[1] - ps[1], pw[2] - ps[2]
    length = math.sqrt(wx * wx + wy * wy + wz * wz)
    axial = (centre[0] - ps[0]) * u[0] + (centre[1] - ps[1]) * u[1] + (centre[2] - ps[2]) * u[2]
    m1 = np.empty(3)
    m2 = np.empty(3)
    for i in range(3):
        m1[i] = ps[i] + 0.5 * axial * u[i]
        m2[i] = ps[i] + 0.5 * (axial + length) * u[i]
    big1 = math.sqrt(0.25 * axial * axial + radius * radius)
    half = 0.5 * (length - axial)
    big2 = math.sqrt(half * half + radius * radius)
    dropped = 0
    for k in range(segs.shape[0]):
        r_big = max(r_lo[k], r_hi[k]) + SCREEN_MARGIN
        r_sph = r_hi[k] + SCREEN_MARGIN
        for side in range(2):
            if side == 1 and masks[k] < 8:
                continue  # no predicted position of its own
            src = segs if side == 0 else partner
            shift = 3 * side
            if _seg_point(src, k, m1) - big1 >= r_big:
                masks[k] &= ~(1 << shift)
            if _seg_point(src, k, m2) - big2 >= r_big:
                masks[k] &= ~(2 << shift)
            if _seg_point(src, k, centre) - radius >= r_sph:
                masks[k] &= ~(4 << shift)
        dropped += masks[k] == 0
    return dropped


@_inline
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
