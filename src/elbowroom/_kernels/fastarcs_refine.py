"""Compiled certified branch and bound of the clearance arcs (part of :mod:`.fastarcs`).

Each element refined depth first by halving (:func:`_refine`), all elements in one
pass (:func:`_refine_all`), and the clearance sets built from them (module docstring
of :mod:`.fastarcs`, "Deviation from the reference"). Reference:
:mod:`elbowroom.safety.clearance` (``tests/test_fastarcs.py``).
"""

from __future__ import annotations

import math

import numpy as np

from ..kinematics._ik_core import UNREACHABLE
from ..safety.clearance import CERT_SLACK
from ._jit import make_jit
from .fastarcs_bounds import (
    ALL_TERMS,
    PAIR_TERMS,
    _cell_terms,
    _table,
    _terms,
    finite,
    screen_masks,
)
from .fastarcs_sets import (
    BAD_OBSTACLE,
    COARSE_BITS,
    FILES,
    PI,
    SPLIT_BITS,
    TWO_PI,
    _copy,
    _grow,
    _set_full,
    intersect,
)

#: :func:`_refine`'s ``stop``: once a feasible and an infeasible cell are found (the set
#: is neither empty nor full), once a feasible one is (not empty), once an infeasible
#: one is (not full).
STOP_BOTH, STOP_GOOD, STOP_BAD = 1, 2, 3

# The constants are the reference modules' own (one definition each); numba freezes
# them into the machine code, and make_jit keys the cache on their values and FILES.
_jit = make_jit(globals(), FILES)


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
def _flat_terms(mask, bound, bound2):
    """The terms of ``mask`` whose Lipschitz bound over a cell (``bound`` for the
    current position's, ``bound2`` for the look-ahead's) is below CERT_SLACK: those
    that take the reference's midpoint label there."""
    flat = 0
    if bound <= CERT_SLACK:
        flat |= mask & ALL_TERMS
    if bound2 <= CERT_SLACK:
        flat |= mask & (PAIR_TERMS - ALL_TERMS)
    return flat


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

    ``stop`` (int): 0 the whole set; STOP_BOTH stop once a feasible and an infeasible
    cell are known, STOP_GOOD once a feasible cell is, STOP_BAD once an infeasible
    cell is (the cells found up to there are the set's: the same cells in the same
    order, so whether the set is empty or full is the whole refinement's answer).
    Returns ``(cells, n, any_bad)``.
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
        if stop != 0 and (n > 0 or stop == STOP_BAD) and (any_bad or stop == STOP_GOOD):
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
                flat = _flat_terms(mask, bound, bound2)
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
                if stop >= STOP_GOOD:
                    _toward(st_i, st_a, st_b, top, mask, stop == STOP_GOOD)
                top += 2
                continue
        if good:
            shift = depth_max - d
            cells, n = _append_cell(cells, n, i << shift, (i + 1) << shift)
    return cells, n, any_bad


@_jit
def _toward(idx, st_a, st_b, top, mask, up):
    """Of :func:`_refine`'s two new stack rows (``top``, ``top + 1``: the same depth
    and mask; ``idx`` the stack's cell indices), put on top the child whose smallest
    mean term value is the larger (``up``) or the smaller, where the search stops at
    the first feasible (infeasible) cell: it finds one sooner there. Every cell gets
    the decision it gets in any order (a cell's decision depends only on its own end
    values and its parent's mask), so the answer is the same."""
    lo_top, lo_low = math.inf, math.inf
    for j in range(6):
        if mask & (1 << j):
            a = 0.5 * (st_a[top + 1, j] + st_b[top + 1, j])
            b = 0.5 * (st_a[top, j] + st_b[top, j])
            lo_top = a if a < lo_top else lo_top
            lo_low = b if b < lo_low else lo_low
    if (lo_low > lo_top) if up else (lo_low < lo_top):
        idx[top], idx[top + 1] = idx[top + 1], idx[top]
        for j in range(6):
            x, y = st_a[top, j], st_b[top, j]
            st_a[top, j], st_b[top, j] = st_a[top + 1, j], st_b[top + 1, j]
            st_a[top + 1, j], st_b[top + 1, j] = x, y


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
            r_max + seg_radius[k], levels, cells, st_i, st_ab[0], st_ab[1], 0,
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
    status, found, bad = _per_element(
        geom, f, segs, seg_radius, r_min, r_max, l_phi, levels, partner, STOP_BOTH
    )
    flags = np.zeros(segs.shape[0], dtype=np.int64)
    for k in range(segs.shape[0]):
        if status == 0 and not found[k]:
            flags[k] = 1
        elif status == 0 and not bad[k]:
            flags[k] = 2
    return status, flags


@_jit
def element_tests(geom, f, segs, seg_radius, r_min, r_max, l_phi, levels, partner, stop):
    """Per element one of :func:`element_flags`' two answers, each element's
    :func:`_refine` stopped as soon as it is known: ``stop`` STOP_GOOD, whether its set
    is empty (stops at its first feasible cell), or STOP_BAD, whether it is not the
    full circle (stops at its first infeasible cell).

    Returns ``(status, out)``: status as :func:`clearance`'s; ``out`` (K,) bool, the
    answer per element (``element_flags == 1``, resp. ``element_flags != 2``).
    """
    status, found, bad = _per_element(
        geom, f, segs, seg_radius, r_min, r_max, l_phi, levels, partner, stop
    )
    if status != 0:
        return status, np.zeros(segs.shape[0], dtype=np.bool_)
    return 0, ~found if stop == STOP_GOOD else bad


@_jit
def _per_element(geom, f, segs, seg_radius, r_min, r_max, l_phi, levels, partner, stop):
    """Each element's :func:`_refine` on its own, stopped by ``stop``: ``(status, found,
    bad)``, status as :func:`clearance`'s, ``found`` (K,) whether a feasible cell was
    found, ``bad`` (K,) whether an infeasible one was (all False unless status is 0)."""
    n_elem = segs.shape[0]
    found = np.zeros(n_elem, dtype=np.bool_)
    bad = np.zeros(n_elem, dtype=np.bool_)
    if not finite(segs) or not finite(partner):
        return BAD_OBSTACLE, found, bad
    ok, el, lips, masks, ew, l1, l2 = _table(geom, f, segs, partner, l_phi)
    if not ok:
        return UNREACHABLE, found, bad
    cells = np.empty((16, 2), dtype=np.int64)
    size = COARSE_BITS + SPLIT_BITS * levels + 3
    st_i = np.empty((size, 3), dtype=np.int64)
    st_ab = np.empty((2, size, 6))
    for k in range(n_elem):
        cells, n, any_bad = _refine(
            el, k, lips[k], lips[n_elem + k], masks[k], ew, l1, l2, r_min + seg_radius[k],
            r_max + seg_radius[k], levels, cells, st_i, st_ab[0], st_ab[1], stop,
        )  # fmt: skip
        found[k] = n > 0
        bad[k] = any_bad
    return 0, found, bad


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

    A saving that leaves every decision as it is: a split does not evaluate the
    elements at the shared midpoint; a child evaluates an element there when it
    first needs that element's end values (the left child hands the values to its
    sibling), so an element is not evaluated at the ends of a cell that an earlier
    element rules out. A cell's decision for an element depends only on its mask
    and end values, which are the same values (the same expressions at the same arm
    angle, ``-pi + (i + 1/2) width`` of the parent) whenever they are evaluated.
    (Visiting first the element that ruled out the last cell was tried: the median
    the same, the p99 4 % slower, not kept.)
    """
    n_elem = masks.shape[0]
    depth_max = COARSE_BITS + SPLIT_BITS * levels
    size = depth_max + 3
    st_d = np.empty(size, dtype=np.int64)
    st_i = np.empty(size, dtype=np.int64)
    st_m = np.empty((size, n_elem), dtype=np.int64)
    st_a = np.empty((size, n_elem, 6))
    st_b = np.empty((size, n_elem, 6))
    # whether a row's end values of an element are evaluated (else: the parent's midpoint)
    ok_a = np.ones((size, n_elem), dtype=np.bool_)
    ok_b = np.ones((size, n_elem), dtype=np.bool_)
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
            have_end = False
            ce, se = 0.0, 0.0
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
                    flat = _flat_terms(mk, bound, bound2)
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
                if mk and not (ok_a[top, k] and ok_b[top, k]):
                    # the parent's midpoint (this cell's right end for a left child,
                    # its left end for a right child), with the parent's expression
                    if not have_end:
                        a_p = -PI + ((i >> 1) + 0.5) * (TWO_PI / float(np.int64(1) << (d - 1)))
                        ce, se = math.cos(a_p), math.sin(a_p)
                        have_end = True
                    if not ok_a[top, k]:
                        _cell_terms(el, k, m[k], ce, se, ew, l1, l2, r_lo[k], r_hi[k],
                                    st_a[top, k])  # fmt: skip
                        ok_a[top, k] = True
                    else:
                        _cell_terms(el, k, m[k], ce, se, ew, l1, l2, r_lo[k], r_hi[k],
                                    st_b[top, k])  # fmt: skip
                        ok_b[top, k] = True
                        if (i & 1) == 0 and not ok_a[top - 1, k]:  # the sibling's left end
                            for j in range(6):
                                st_a[top - 1, k, j] = st_b[top, k, j]
                            ok_a[top - 1, k] = True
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
                # right child (mid, b) stays in this row, left child (a, mid) on top;
                # the midpoint's values are evaluated where a child needs them
                st_d[top + 1], st_i[top + 1] = d + 1, 2 * i
                st_d[top], st_i[top] = d + 1, 2 * i + 1
                for k in range(n_elem):
                    mk = m[k]
                    st_m[top + 1, k] = mk
                    if mk == 0:
                        continue
                    for j in range(6):
                        st_a[top + 1, k, j] = st_a[top, k, j]
                    ok_a[top + 1, k] = True
                    ok_b[top + 1, k] = False
                    ok_a[top, k] = False
                    ok_b[top, k] = True
                top += 2
                continue
        if good:
            shift = depth_max - d
            cells, n = _append_cell(cells, n, i << shift, (i + 1) << shift)
    return cells, n


@_jit
def _active(el, lips, masks, r_lo, r_hi):
    """The rows of :func:`_refine_all`'s arguments of the elements with a term left
    (``masks != 0``), in their order: the same decisions, without visiting the others
    at every cell."""
    n_elem = masks.shape[0]
    keep = np.flatnonzero(masks)
    n = keep.shape[0]
    el2 = np.empty((2 * n, el.shape[1]))
    lips2 = np.empty(2 * n)
    for i in range(n):
        k = keep[i]
        el2[i] = el[k]
        el2[n + i] = el[n_elem + k]
        lips2[i] = lips[k]
        lips2[n + i] = lips[n_elem + k]
    return el2, lips2, masks[keep], r_lo[keep], r_hi[keep]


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
    # the solids an element clears at every arm angle: their terms are never evaluated,
    # and the elements left with none are left out of the branch and bound
    if screen_masks(geom, f, segs, partner, masks, r_lo, r_hi):
        el, lips, masks, r_lo, r_hi = _active(el, lips, masks, r_lo, r_hi)
    cells = np.empty((16, 2), dtype=np.int64)
    cells, n = _refine_all(el, lips, masks, ew, l1, l2, r_lo, r_hi, levels, cells)
    fine = float(np.int64(1) << (COARSE_BITS + SPLIT_BITS * levels))
    step = TWO_PI / fine
    clear = _grow(clear, n)
    for j in range(n):
        clear[j, 0] = max(-PI + cells[j, 0] * step, -PI)
        clear[j, 1] = PI if float(cells[j, 1]) == fine else min(-PI + cells[j, 1] * step, PI)
    return 0, clear[:n], n
