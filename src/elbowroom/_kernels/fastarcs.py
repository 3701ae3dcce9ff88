r"""Compiled kernels (numba) of the exact method's feasible arm-angle sets: the entry points.

Size: about 400 lines: the kernels the safety layer calls (the feasible sets, the exact
step's one call, the margin loops) and, re-exported, every kernel of the parts they
call (``load("fastarcs").<name>`` reaches all of them). One compilation unit of numba
kernels that call each other, in five files keyed together (``FILES``: an edit of any
part recompiles all):

========================  ==========================================================
module                    what
========================  ==========================================================
:mod:`.fastarcs_sets`     interval sets (merge, intersect, sinusoid superlevel sets,
                          joint bands) and the shared constants
:mod:`.fastarcs_joints`   joint sinusoids, joint-limit arcs, their cut, rate bounds
:mod:`.fastarcs_bounds`   the clearance indicator's terms and bounds, the elbow
                          circle, the element table
:mod:`.fastarcs_refine`   the certified branch and bound, the clearance sets
:mod:`.fastarcs`          feasible sets, the exact step's call, margin loops
========================  ==========================================================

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
:func:`exact_sets`                 :func:`feasible_union`, :func:`joint_cut` and
                                   :func:`rate_bound1` of one exact step, one IK
                                   (``feasible.exact_sets``)
:func:`extrapolate`                ``ExactMethod._ahead`` (the look-ahead)
:func:`best_margins`               ``feasible._best_margins`` (to rounding)
:func:`weakest`                    ``feasible._offending``'s argmin of the best
                                   margins (the same bits as :func:`best_margins`)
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

import numpy as np

# Re-exported (the references' constants, the parts' kernels): load("fastarcs").<name>.
from ..kinematics._ik_core import ELBOW_SINGULAR, REACH_TOL, SINGULAR_TOL, UNREACHABLE  # noqa: F401
from ..safety.clearance import _DEN_TINY as DEN_TINY  # noqa: F401
from ..safety.clearance import CERT_SLACK  # noqa: F401
from ._jit import make_jit
from .fastarcs_bounds import (  # noqa: F401
    ALL_TERMS,
    PAIR_TERMS,
    _circle,
    _same,
    finite,
    segment_phi,
)
from .fastarcs_joints import (  # noqa: F401
    _constant,
    _cut,
    _limit_arcs,
    _rate_bound_at,
    joint_arcs,
    joint_cut,
    rate_bound,
    rate_bound1,
    singular_band,
    sinusoids,
)
from .fastarcs_refine import (  # noqa: F401
    STOP_BAD,
    STOP_GOOD,
    _refine,
    clearance,
    element_flags,
    element_tests,
    union_clearance,
)
from .fastarcs_sets import (  # noqa: F401
    BAD_OBSTACLE,
    COARSE_BITS,
    FILES,
    JCAP,
    PI,
    SPLIT_BITS,
    TWO_PI,
    intersect,
    merge,
)
from .fastgeom_numba import key_points, segment_margin
from .fastik import ik_into

# The constants are the reference modules' own (one definition each); numba freezes
# them into the machine code, and make_jit keys the cache on their values and FILES.
_jit = make_jit(globals(), FILES)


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

    Three savings that keep the choice: only the margins are computed (``margins``
    also computes the Euclidean clearances, unused there); an angle is left as soon
    as one element's margin is below the best angle's margin (its key is then
    strictly greater, whatever the other elements give); and the element that had
    the smallest margin at the last angle is evaluated first (it usually decides
    the next angle's exit). The smallest margin is the same in any element order:
    ``m < margin`` is numba's ``min(margin, m)`` (a NaN is skipped either way), and
    a zero's sign, the one thing the order could change, does not change a
    comparison of the keys.
    """
    q = np.empty(7)
    found = False
    best, b0, b1 = 0.0, 0.0, 0.0
    n_elem = segs.shape[0]
    first = 0
    low = 0
    for i in range(alphas.shape[0]):
        a = alphas[i]
        if ik_into(geom, f, a, config, q) == UNREACHABLE:
            continue
        pts = key_points(geom, q)
        ps, pe, pw = pts[0], pts[1], pts[2]
        margin = np.inf
        worse = False
        for j in range(n_elem):
            # the element that decided the last angle first (it most often decides this
            # one too); the minimum over all elements is the same in any order
            k = first if j == 0 else (j - 1 if j <= first else j)
            m = segment_margin(ps, pe, pw, segs[k, 0], segs[k, 1], r_min, r_max)[0] - 0.0
            if m < margin:
                margin = m
                low = k
            if found and -margin > b0:
                worse = True
                break
        first = low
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


@_jit
def _report_elbows(f, geom, n_report):
    """The elbow positions of :func:`best_margins`' ``n_report`` arm angles, (n, 3), with
    the same expressions (the same bits), and the circle's ``(ok, ps, pw)``."""
    ok, ps, pw, _, centre, radius, v0, w0 = _circle(geom, f)
    pes = np.empty((n_report, 3))
    if not ok:
        return False, ps, pw, pes
    step = TWO_PI / n_report
    for i in range(n_report):
        a = i * step - PI
        ca, sa = math.cos(a), math.sin(a)
        for j in range(3):
            pes[i, j] = centre[j] + radius * (ca * v0[j] + sa * w0[j])
    return True, ps, pw, pes


@_jit
def _spread(n):
    """The indices 0..n-1 in bit-reversed order of the next power of two (those below
    n): an order that covers the circle of :func:`best_margins`' angles evenly early."""
    bits = 0
    while (1 << bits) < n:
        bits += 1
    out = np.empty(n, dtype=np.int64)
    c = 0
    for i in range(1 << bits):
        r = 0
        for b in range(bits):
            if i & (1 << b):
                r |= 1 << (bits - 1 - b)
        if r < n:
            out[c] = r
            c += 1
    return out


#: :func:`weakest` screens every candidate at this many of the report's angles first
#: (a lower bound of its best margin) and then completes them from the lowest bound
#: up: the weakest is usually first, and the others are left after a few angles.
#: Measured on the K=32 scene's 27 infeasible-step calls (per-call minimum of 5, median):
#: 1: 67 us, 2: 70 us, 4: 58 us, 8: 80 us, 16: 127 us.
WEAK_SCREEN = 4


@_jit
def _element_margin(ps, pe, pw, segs, partner, seg_radius, k, other, r_min, r_max):
    """The value :func:`best_margins` maximises for element ``k`` at the elbow ``pe``
    (the same expressions: with a predicted position, ``other``, the smaller of the two
    margins), minus its radius."""
    m = segment_margin(ps, pe, pw, segs[k, 0], segs[k, 1], r_min, r_max)[0]
    if other:
        m2 = segment_margin(ps, pe, pw, partner[k, 0], partner[k, 1], r_min, r_max)[0]
        m = m2 if m2 < m else m
    return m - seg_radius[k]


@_jit
def weakest(geom, f, segs, seg_radius, partner, r_min, r_max, n_report, cand):
    """``cand[np.argmin(best[cand])]`` with ``best`` the first result of
    :func:`best_margins` (the candidate with the smallest best margin, the first on a
    tie: ``FeasibleResult.offending``), without every candidate's full maximum.

    Each candidate's best margin is the maximum over the same angles of the same
    values (the same expressions as :func:`best_margins`, so the same bits; a maximum
    is the same in any order of the angles, ``m > run``, NaN skipped as there). Every
    candidate's running maximum over the first WEAK_SCREEN angles of :func:`_spread`'s
    order is a lower bound of its best margin; the candidates are then completed in
    the order of that bound, and a candidate is left as soon as its running maximum
    is above the smallest best margin found (or equal to it, from a later candidate:
    the first wins a tie), so the result is the argmin whatever the order.
    ``cand`` (C,) int64, C >= 1. Returns ``(ok, index)``: ``ok`` False if the wrist is
    out of reach.
    """
    ok, ps, pw, pes = _report_elbows(f, geom, n_report)
    if not ok:
        return False, cand[0]
    order = _spread(n_report)
    n_c = cand.shape[0]
    screen = min(WEAK_SCREEN, n_report)
    runs = np.full(n_c, -np.inf)
    for c in range(n_c):
        k = cand[c]
        other = not _same(segs, partner, k)
        for t in range(screen):
            m = _element_margin(ps, pes[order[t]], pw, segs, partner, seg_radius, k, other,
                                r_min, r_max)  # fmt: skip
            if m > runs[c]:
                runs[c] = m
    have = False
    low = 0.0
    pick = 0  # (a position in cand: the first wins a tie)
    for c in np.argsort(runs, kind="mergesort"):
        k = cand[c]
        run = runs[c]
        if have and (run > low or (run == low and c > pick)):
            continue
        other = not _same(segs, partner, k)
        left = False
        for t in range(screen, n_report):
            m = _element_margin(ps, pes[order[t]], pw, segs, partner, seg_radius, k, other,
                                r_min, r_max)  # fmt: skip
            if m > run:
                run = m
                if have and (run > low or (run == low and c > pick)):
                    left = True
                    break
        if not left and (not have or run < low or (run == low and c < pick)):
            have, low, pick = True, run, c
    return True, cand[pick]
