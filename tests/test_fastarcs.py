"""The compiled feasible-set path (elbowroom._kernels.fastarcs) against the numpy reference.

The numba half is skipped, with the import error as reason, where numba is missing;
the rest (backend switch, ArcSet fast paths, lazy diagnostics) always runs.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from elbowroom import InputError, Robot, UnreachableError
from elbowroom.kinematics import closed_form as K
from elbowroom.safety import arcs as A
from elbowroom.safety import feasible as F
from elbowroom.safety.arcs import TWO_PI, ArcSet
from elbowroom.safety.volume import SafetyVolume

try:
    import numba  # noqa: F401
except ImportError as exc:  # pragma: no cover - depends on the environment
    FA = None
    NUMBA_MISSING = f"numba is not importable ({exc}); install the extra elbowroom[fast]"
else:  # numba is there: a kernel module that does not import is a failure, not a skip
    from elbowroom._kernels import fastarcs as FA

    NUMBA_MISSING = ""

needs_numba = pytest.mark.skipif(FA is None, reason=NUMBA_MISSING or "numba available")

ROBOT = Robot.iiwa7()
SAFETY = SafetyVolume(r_min=0.05, r_max=0.15)
#: Random cases compared between the backends (the brief asks for >= 500).
N_CASES = 520
#: alpha_rate_bound agreement, relative (same closed form, rounding only).
RATE_REL = 1e-12
#: Joint-limit arc ends (closed form on both sides: rounding of acos/atan2 only).
JOINT_ENDS = 1e-12
#: Best margins of the compiled path against the numpy one, m (the two segment-margin
#: implementations agree to rounding: tests/test_fastgeom.py's EXACT).
MARGIN_ROUNDING = 1e-12
DEG = math.pi / 180.0


def _compare_sets(fast: ArcSet, ref: ArcSet, tol: float, what: str) -> None:
    """Same number of pieces, same emptiness and fullness, ends within ``tol``."""
    a, b = fast.intervals, ref.intervals
    assert fast.is_empty == ref.is_empty, what
    assert fast.is_full == ref.is_full, what
    assert a.shape == b.shape, f"{what}: {a} vs {b}"
    if a.size:
        assert np.max(np.abs(a - b)) <= tol, f"{what}: {a} vs {b}"


def _compare_results(fast: F.FeasibleResult, ref: F.FeasibleResult, tol: float) -> None:
    _compare_sets(fast.joint_limits, ref.joint_limits, JOINT_ENDS, "joint limits")
    _compare_sets(fast.clearance, ref.clearance, tol, "clearance")
    _compare_sets(fast.arcs, ref.arcs, tol, "arcs")
    assert len(fast.element_arcs) == len(ref.element_arcs)
    for k, (ea, eb) in enumerate(zip(fast.element_arcs, ref.element_arcs, strict=True)):
        _compare_sets(ea, eb, tol, f"element {k}")
    np.testing.assert_array_equal(fast.blocked, ref.blocked)
    np.testing.assert_array_equal(fast.binding, ref.binding)
    assert fast.reason == ref.reason
    assert fast.offending == ref.offending
    # the compiled margins (fastgeom_numba) equal the safety volume's to rounding
    np.testing.assert_allclose(fast.best_margin, ref.best_margin, rtol=0.0, atol=MARGIN_ROUNDING)


def _random_case(rng: np.random.Generator):
    """A pose, obstacles of a random kind, config, tolerance, margins."""
    q = rng.uniform(ROBOT.lower * 0.95, ROBOT.upper * 0.95)
    pose = ROBOT.fk(q)
    kp = ROBOT.key_points(q)
    n = int(rng.integers(0, 9))
    kind = rng.choice(["near", "far", "inside", "points", "axis"])
    if kind == "near":
        p0 = kp[1] + rng.normal(size=(n, 3)) * 0.2
        obst = np.stack([p0, p0 + rng.normal(size=(n, 3)) * 0.25], axis=1)
    elif kind == "far":
        p0 = rng.normal(size=(n, 3)) * 0.5 + rng.choice([-2.5, 2.5], size=(n, 3))
        obst = np.stack([p0, p0 + rng.normal(size=(n, 3)) * 0.3], axis=1)
    elif kind == "inside":  # through the links or at the elbow, shoulder, wrist
        t = rng.uniform(0.0, 1.0, size=(n, 1))
        which = rng.integers(0, 3, size=n)
        obst = kp[which] + t * (kp[which + 1] - kp[which]) + rng.normal(size=(n, 3)) * 0.02
    elif kind == "points":
        obst = kp[1] + rng.normal(size=(n, 3)) * 0.25
    else:  # on or near the shoulder-wrist axis (slow or no dependence on alpha)
        t = rng.uniform(-0.2, 1.2, size=(n, 1))
        obst = kp[0] + t * (kp[2] - kp[0]) + rng.normal(size=(n, 3)) * 1e-7
    config = int(rng.integers(0, 8))
    tol = float(rng.choice([1e-4, 1e-6, 1e-3]))
    required = float(rng.choice([0.0, 0.0, 0.05, -0.02]))
    margin = float(rng.choice([0.0, 0.05, 0.3]))
    return pose, obst, config, tol, required, margin


@needs_numba
def test_random_cases_match_reference():
    rng = np.random.default_rng(20260415)
    counts = {"wrap": 0, "empty": 0, "partial": 0, "k": set()}
    for _ in range(N_CASES):
        pose, obst, config, tol, required, margin = _random_case(rng)
        args = (ROBOT, pose, obst, SAFETY, config, margin, required, tol)
        fast = F.feasible_set(*args, backend="numba")
        ref = F.feasible_set(*args, backend="numpy")
        _compare_results(fast, ref, tol)
        counts["wrap"] += fast.clearance._wraps
        counts["empty"] += fast.arcs.is_empty
        counts["partial"] += not (fast.clearance.is_empty or fast.clearance.is_full)
        counts["k"].add(len(obst))
    # the sample covers what it claims to cover
    assert counts["k"] == set(range(9))
    assert counts["wrap"] > 20 and counts["empty"] > 20 and counts["partial"] > 100


def _rot(axis, angle):
    kx = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * kx @ kx


@needs_numba
@pytest.mark.parametrize("centre", [0.3, math.pi])  # the gap at 0.3 rad, or across +-pi
def test_narrow_gap_matches_reference(centre):
    """Two copies of an obstacle, rotated about the axis, leave a 0.1 deg feasible gap."""
    pose = ROBOT.fk(np.array([0.1, 0.5, -0.2, -1.2, 0.3, 0.8, 0.0]))
    circle = F._elbow_circle(ROBOT, pose)
    pe = circle.elbow(np.array(0.0))
    x1 = pe + 0.1 * (pe - circle.centre) / np.linalg.norm(pe - circle.centre)
    blocked = F.clearance_arcs(ROBOT, pose, 2, SAFETY, x1[None], backend="numpy").complement()
    ((lo, hi),) = blocked.arcs
    gap, tol = 0.1 * DEG, 1e-6
    x1 = circle.shoulder + _rot(circle.axis, centre - gap / 2 - hi) @ (x1 - circle.shoulder)
    x2 = circle.shoulder + _rot(circle.axis, hi - lo + gap) @ (x1 - circle.shoulder)
    obst = np.stack([x1, x2])
    fast = F.feasible_set(ROBOT, pose, obst, SAFETY, tol=tol, backend="numba")
    ref = F.feasible_set(ROBOT, pose, obst, SAFETY, tol=tol, backend="numpy")
    _compare_results(fast, ref, tol)
    comp = fast.clearance.component(centre)
    assert comp is not None and comp[1] - comp[0] == pytest.approx(gap, abs=tol)


@needs_numba
def test_narrow_infeasible_arc_matches_reference():
    """A required margin just below the best one: a thin infeasible arc."""
    pose = ROBOT.fk(np.array([0.1, 0.5, -0.2, -1.2, 0.3, 0.8, 0.0]))
    circle = F._elbow_circle(ROBOT, pose)
    pe = circle.elbow(np.array(-2.0))
    x = (pe + 0.2 * (pe - circle.centre) / np.linalg.norm(pe - circle.centre))[None]
    m = SAFETY.segment_margin(circle.shoulder, pe, circle.wrist, np.repeat(x[:, None], 2, 1))
    required = float(m.margin.min()) + 1e-6  # just above the minimum at alpha = -2
    fast = F.clearance_arcs(ROBOT, pose, 2, SAFETY, x, required, 1e-6, backend="numba")
    ref = F.clearance_arcs(ROBOT, pose, 2, SAFETY, x, required, 1e-6, backend="numpy")
    _compare_sets(fast, ref, 1e-6, "thin")
    assert 0.0 < TWO_PI - fast.measure < 2.0 * DEG


@needs_numba
def test_clearance_and_joint_functions_match():
    rng = np.random.default_rng(7)
    for _ in range(40):
        pose, obst, config, tol, required, margin = _random_case(rng)
        for fn, args in (
            (F.clearance_arcs, (ROBOT, pose, config, SAFETY, obst, required, tol)),
            (F.joint_limit_arcs, (ROBOT, pose, config, margin)),
        ):
            _compare_sets(fn(*args, backend="numba"), fn(*args, backend="numpy"), tol, fn.__name__)
        fast = F.element_clearance_arcs(ROBOT, pose, config, SAFETY, obst, required, tol,
                                        backend="numba")  # fmt: skip
        ref = F.element_clearance_arcs(ROBOT, pose, config, SAFETY, obst, required, tol,
                                       backend="numpy")  # fmt: skip
        assert len(fast) == len(ref)
        for a, b in zip(fast, ref, strict=True):
            _compare_sets(a, b, tol, "element")
        for j, (a, b) in enumerate(
            zip(
                F.joint_limit_arcs_by_joint(ROBOT, pose, config, margin, backend="numba"),
                F.joint_limit_arcs_by_joint(ROBOT, pose, config, margin, backend="numpy"),
                strict=True,
            )
        ):
            _compare_sets(a, b, JOINT_ENDS, f"joint {j + 1}")


def _singular_poses():
    """Elbow exactly stretched (alpha moves nothing), shoulder and wrist singular."""
    return {
        "elbow": ROBOT.fk(np.array([0.3, 0.4, 0.0, 0.0, 0.2, 0.5, 0.1])),
        "shoulder": ROBOT.fk(np.array([0.0, 0.0, 0.4, -1.0, 0.2, 0.5, 0.1])),
        "wrist": ROBOT.fk(np.array([0.3, 0.5, -0.2, -1.2, 0.4, 0.0, 0.2])),
    }


@needs_numba
def test_alpha_rate_bound_matches_to_1e12():
    rng = np.random.default_rng(11)
    for _ in range(60):
        q = rng.uniform(ROBOT.lower * 0.9, ROBOT.upper * 0.9)
        pose, config = ROBOT.fk(q), int(rng.integers(0, 8))
        alpha = rng.uniform(-math.pi, math.pi, size=(3, 4))
        for a in (float(alpha[0, 0]), alpha[0], alpha, np.float64(alpha[1, 1])):
            fast = F.alpha_rate_bound(ROBOT, pose, a, config, backend="numba")
            ref = F.alpha_rate_bound(ROBOT, pose, a, config, backend="numpy")
            assert type(fast) is type(ref) and np.shape(fast) == np.shape(ref)
            np.testing.assert_allclose(fast, ref, rtol=RATE_REL, atol=0.0)
    for name, pose in _singular_poses().items():
        for a in (0.0, 0.7):
            fast = F.alpha_rate_bound(ROBOT, pose, a, backend="numba")
            ref = F.alpha_rate_bound(ROBOT, pose, a, backend="numpy")
            assert fast == pytest.approx(ref, rel=RATE_REL) or fast == ref, name
    assert F.alpha_rate_bound(ROBOT, _singular_poses()["elbow"], 0.2, backend="numba") == math.inf


@needs_numba
def test_singular_poses_and_tool_match():
    tool = np.eye(4)
    tool[:3, 3] = [0.0, 0.02, 0.1]
    robots = (ROBOT, Robot.iiwa7(tool=tool))
    rng = np.random.default_rng(3)
    for robot in robots:
        for pose in _singular_poses().values():
            kp = ROBOT.key_points(np.array(ROBOT.ik_q(pose, 0.0)[0]))
            obst = kp[1] + rng.normal(size=(3, 2, 3)) * 0.2
            fast = F.feasible_set(robot, pose, obst, SAFETY, K.ELBOW_UP, 0.05, backend="numba")
            ref = F.feasible_set(robot, pose, obst, SAFETY, K.ELBOW_UP, 0.05, backend="numpy")
            _compare_results(fast, ref, F.DEFAULT_TOL)


@needs_numba
def test_errors_are_the_references():
    pose = ROBOT.fk(np.full(7, 0.3))
    far = np.eye(4)
    far[:3, 3] = [3.0, 0.0, 0.5]
    for backend in ("numba", "numpy"):
        with pytest.raises(UnreachableError, match="pose: wrist centre out of reach"):
            F.feasible_set(ROBOT, far, np.empty((0, 3)), SAFETY, backend=backend)
        with pytest.raises(UnreachableError, match="pose"):
            F.alpha_rate_bound(ROBOT, far, 0.0, backend=backend)
        with pytest.raises(UnreachableError, match="pose"):
            F.clearance_arcs(ROBOT, far, 2, SAFETY, np.empty((0, 3)), backend=backend)
        bad = np.full((2, 2, 3), 0.5)
        bad[1, 0, 2] = np.nan
        with pytest.raises(InputError, match="obstacles: contains 1 non-finite"):
            F.feasible_set(ROBOT, pose, bad, SAFETY, backend=backend)
        skew = pose.copy()
        skew[0, 0] += 1e-3
        with pytest.raises(InputError, match="pose: rotation part is not orthonormal"):
            F.feasible_set(ROBOT, skew, np.empty((0, 3)), SAFETY, backend=backend)
        with pytest.raises(InputError, match=r"config: expected an integer 0\.\.7, got 9"):
            F.joint_limit_arcs(ROBOT, pose, 9, backend=backend)
        with pytest.raises(InputError, match="alpha: must be finite"):
            F.alpha_rate_bound(ROBOT, pose, math.nan, backend=backend)
        with pytest.raises(InputError, match="tol: must be > 0"):
            F.feasible_set(ROBOT, pose, np.empty((0, 3)), SAFETY, tol=0.0, backend=backend)
    with pytest.raises(InputError, match="backend: expected one of"):
        F.feasible_set(ROBOT, pose, np.empty((0, 3)), SAFETY, backend="cuda")


@needs_numba
def test_other_input_forms_take_the_checked_path():
    """Lists, points, numpy-integer configs and an extreme tol give the reference's arcs."""
    q = np.array([0.1, 0.5, -0.2, -1.2, 0.3, 0.8, 0.0])
    pose = ROBOT.fk(q)
    pts = ROBOT.key_points(q)[1] + np.array([[0.1, 0.1, 0.0], [-0.1, 0.2, 0.1]])
    for kwargs in ({}, {"tol": 1e-18}):  # 1e-18: beyond the kernel's int64 grid -> numpy
        fast = F.feasible_set(ROBOT, pose.tolist(), pts.tolist(), SAFETY, np.int64(2),
                              backend="numba", **kwargs)  # fmt: skip
        ref = F.feasible_set(ROBOT, pose, pts, SAFETY, 2, backend="numpy", **kwargs)
        _compare_results(fast, ref, kwargs.get("tol", F.DEFAULT_TOL))
    assert F._levels(1e-18) > F._MAX_FAST_LEVELS >= F._levels(1e-15)


@needs_numba
def test_kernel_constants_are_the_references_own():
    """Imported, not copied (the pose check and IK are the core's, test_kernels.py)."""
    from elbowroom.kinematics import _ik_core

    assert FA.REACH_TOL is _ik_core.REACH_TOL and FA.SINGULAR_TOL is _ik_core.SINGULAR_TOL
    assert FA.CERT_SLACK is F.CERT_SLACK and FA.DEN_TINY is F._DEN_TINY
    assert 2**FA.COARSE_BITS == F._N_COARSE and 2**FA.SPLIT_BITS == F._SPLIT
    assert FA.UNREACHABLE == K.IKStatus.UNREACHABLE
    assert FA.ELBOW_SINGULAR == K.IKStatus.ELBOW_SINGULAR
    assert K.REACH_TOL is _ik_core.REACH_TOL


@needs_numba
def test_segment_phi_kernel_equals_reference():
    rng = np.random.default_rng(5)
    pose = ROBOT.fk(np.array([0.1, 0.5, -0.2, -1.2, 0.3, 0.8, 0.0]))
    circle = F._elbow_circle(ROBOT, pose)
    segs = circle.centre + rng.normal(size=(6, 2, 3)) * 0.3
    segs[5, 1] = segs[5, 0]  # a point
    el = F._elements(circle, segs)
    table = np.ascontiguousarray(
        np.concatenate([el.p0e, el.de, np.stack([el.pp, el.pd, el.dd, el.pw, el.dw], -1)], -1)
    )
    alpha = rng.uniform(-math.pi, math.pi, size=200)
    elem = rng.integers(0, 6, size=200)
    ref = F._segment_phi(el, elem, alpha, 0.05, 0.15)
    fast = [
        FA.segment_phi(table, k, a, el.ew, el.l1, el.l2, 0.05, 0.15)
        for k, a in zip(elem, alpha, strict=True)
    ]
    np.testing.assert_allclose(fast, ref, rtol=0.0, atol=1e-14)


def test_import_does_not_load_numba():
    code = "import sys, elbowroom; print('numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_auto_without_numba_is_numpy(monkeypatch):
    import elbowroom._kernels

    failed = (None, ImportError("No module named 'numba'"))
    monkeypatch.setitem(elbowroom._kernels._LOADED, "fastarcs", failed)
    pose = ROBOT.fk(np.full(7, 0.3))
    res = F.feasible_set(ROBOT, pose, np.empty((0, 3)), SAFETY, backend="auto")
    assert res.clearance.is_full and res.feasible
    assert F._kernels("auto") is None and F._kernels("numpy") is None
    with pytest.raises(ImportError, match="backend: 'numba' needs numba"):
        F.feasible_set(ROBOT, pose, np.empty((0, 3)), SAFETY, backend="numba")


def test_lazy_diagnostics():
    """best_margin, best_alpha, offending and element_arcs are computed on first read."""
    q = np.array([0.1, 0.5, -0.2, -1.2, 0.3, 0.8, 0.0])
    pose, kp = ROBOT.fk(q), ROBOT.key_points(q)
    axis = (kp[2] - kp[0]) / np.linalg.norm(kp[2] - kp[0])
    obst = np.stack([np.full((2, 3), 3.0), np.stack([kp[2] - 0.02 * axis, kp[3]])])
    res = F.feasible_set(ROBOT, pose, obst, SAFETY)
    assert "best_margin" in res.__dict__ and isinstance(res.__dict__["best_margin"], F._Deferred)
    obst[1] = 5.0  # the caller reuses its array: the result does not change
    assert res.offending == 1 and res.reason == "obstacle"
    assert res.best_margin[1] < 0.0 < res.best_margin[0]
    assert res.best_alpha.shape == (2,)
    assert not isinstance(res.__dict__["best_margin"], F._Deferred)
    assert len(res.element_arcs) == 2 and res.element_arcs[1].is_empty
    assert "FeasibleResult(" in repr(res)
    with pytest.raises(AttributeError):
        res.reason = "x"  # still frozen
    with pytest.raises(AttributeError, match="best_margin"):
        _ = F.FeasibleResult.best_margin


# =========================================================================== ArcSet paths

arc_sets = st.lists(
    st.tuples(st.floats(-7.0, 7.0), st.floats(0.0, 3.0)), min_size=0, max_size=5
).map(lambda xs: ArcSet([(a, a + w) for a, w in xs]))
angles = st.one_of(
    st.floats(-20.0, 20.0), st.sampled_from([math.pi, -math.pi, 0.0, 3 * math.pi, -3 * math.pi])
)


@given(arc_sets, angles)
def test_scalar_queries_equal_array_queries(s, x):
    assert s.contains(x) == bool(s.contains(np.array(x)))
    assert A.wrap_angle(x) == float(A.wrap_angle(np.array([x]))[0])
    assert A.circular_distance(x, 1.0) == float(A.circular_distance(np.array([x]), 1.0)[0])
    if s.is_empty:
        assert s.nearest(x) is None
        return
    ends = s.intervals.ravel()
    ref = A.wrap_angle(float(ends[int(np.argmin(A.circular_distance(ends, x)))]))
    want = A.wrap_angle(x) if s.contains(x) else ref
    assert s.nearest(x) == want
    comp = s.component(x)
    assert (comp is None) == (not s.contains(x))


@given(arc_sets, arc_sets)
def test_small_intersection_equals_numpy(a, b):
    small = a.intersect(b)
    old = ArcSet._SMALL
    ArcSet._SMALL = -1  # force the numpy path
    try:
        ref = a.intersect(b)
    finally:
        ArcSet._SMALL = old
    assert small == ref
    assert small._list() == ref.intervals.tolist()


def test_component_and_nearest_examples():
    s = ArcSet([(3.0, -3.0), (0.0, 1.0)])
    assert s.component(-3.1) == (3.0, 3.0 + (TWO_PI - 6.0))
    assert s.component(math.pi) == s.component(-math.pi) == s.component(3.05)
    assert s.component(0.5) == (0.0, 1.0) and s.component(2.0) is None
    assert s.nearest(2.2) == 3.0 and s.nearest(-2.0) == -3.0 and s.nearest(0.25) == 0.25
    assert s.nearest(2.0) == 1.0  # a tie: the first stored end point, as np.argmin
    assert ArcSet.full().component(1.0) == (-math.pi, math.pi)


# =========================================================================== all elements at once

#: Cases of the all-elements branch and bound against the per-element one.
N_UNION_CASES = 300
#: Rounding of a clearance term evaluated at one arm angle (m): a few operations on
#: coordinates of about a metre.
EXACT_TERMS = 1e-12


def _kernel_args(pose, segs, tol, required, radius, predicted):
    flange = ROBOT._flange(pose)
    return (
        ROBOT.geometry, flange, segs, radius, SAFETY.r_min + required, SAFETY.r_max + required,
        F._l_phi(ROBOT, SAFETY), F._levels(tol), predicted,
    )  # fmt: skip


def _proper(iv: np.ndarray) -> np.ndarray:
    """Intervals without zero-width ones (a point where two closed sets touch)."""
    return iv[iv[:, 1] > iv[:, 0]]


@needs_numba
def test_union_kernel_is_the_intersection_of_the_element_sets():
    # Bit for bit the intersection of the per-element sets (fastarcs.clearance), on the
    # random kinds of _random_case plus crowds of up to 40 overlapping elements, capsule
    # radii and predicted positions.
    rng = np.random.default_rng(20261217)
    seen = {"partial": 0, "pairs": 0, "crowd": 0, "empty": 0, "full": 0}
    for case in range(N_UNION_CASES):
        pose, obst, _, tol, required, _ = _random_case(rng)
        segs = np.ascontiguousarray(F._fast_obstacles(FA, obst))
        if case % 3 == 2:  # a crowd: copies of the elements shifted by 5-40 cm
            src = rng.integers(0, max(1, len(segs)), size=int(rng.integers(8, 40)))
            base = segs if len(segs) else np.zeros((1, 2, 3))
            shift = rng.normal(size=(src.size, 1, 3)) * rng.uniform(0.05, 0.4, (src.size, 1, 1))
            segs = np.ascontiguousarray(base[src] + shift)
            seen["crowd"] += 1
        k = len(segs)
        radius = rng.uniform(0.0, 0.05, k) if case % 4 == 1 else np.zeros(k)
        predicted = segs.copy()
        if case % 2:
            moved = rng.random(k) < 0.7
            predicted[moved] += rng.normal(size=(int(moved.sum()), 1, 3)) * 0.1
            seen["pairs"] += int(moved.any())
        args = _kernel_args(pose, segs, tol, required, radius, predicted)
        status, clear, n = FA.union_clearance(*args)
        ref_status, elem, off, ref_clear, _ = FA.clearance(*args)
        assert status == ref_status, case
        if status != 0:
            continue
        np.testing.assert_array_equal(clear, _proper(ref_clear), err_msg=f"case {case}")
        # the early-stopping flags: empty (1), full circle (2), neither (0), per element
        sets = [ArcSet._from_canonical(elem[off[j] : off[j + 1]]) for j in range(k)]
        want = [1 if a.is_empty else 2 if a.is_full else 0 for a in sets]
        assert FA.element_flags(*args)[1].tolist() == want, case
        # element_tests: one of the two answers, each stopped early
        empty = FA.element_tests(*args, FA.STOP_GOOD)
        partial = FA.element_tests(*args, FA.STOP_BAD)
        assert empty[0] == 0 and empty[1].tolist() == [w == 1 for w in want], case
        assert partial[0] == 0 and partial[1].tolist() == [w != 2 for w in want], case
        seen["empty"] += 1 in want
        seen["full"] += 2 in want
        seen["partial"] += 0 < n and not ArcSet._from_canonical(clear).is_full
    assert seen["partial"] > 50 and seen["pairs"] > 50 and seen["crowd"] > 50
    assert seen["empty"] > 10 and seen["full"] > 50


@needs_numba
def test_screen_skips_only_terms_that_clear_everywhere():
    """screen_masks' cleared bits: each such term is at least the stated bound at every
    arm angle of a fine grid (the kernel's own term evaluation); far elements are
    dropped whole; the set is the per-element intersection with them (no skip there)."""
    from elbowroom._kernels import fastarcs_bounds as FB

    rng = np.random.default_rng(20261225)
    alphas = np.linspace(-math.pi, math.pi, 721)
    cleared = dropped = 0
    for case in range(120):
        pose, obst, _, tol, required, _ = _random_case(rng)
        segs = np.ascontiguousarray(F._fast_obstacles(FA, obst))
        # far and mid-range elements beside the case's own: 0.2-1.5 m from the base
        far = rng.normal(size=(6, 2, 3))
        far *= rng.uniform(0.2, 1.5, (6, 1, 1)) / np.linalg.norm(far, axis=2, keepdims=True)
        segs = np.ascontiguousarray(np.concatenate([segs, far + np.array([0.0, 0.0, 0.5])]))
        k = len(segs)
        radius = rng.uniform(0.0, 0.05, k) if case % 2 else np.zeros(k)
        predicted = segs + rng.normal(size=(k, 1, 3)) * 0.05 * (case % 3 == 0)
        args = _kernel_args(pose, segs, tol, required, radius, np.ascontiguousarray(predicted))
        geom, flange, _, _, r_min, r_max, l_phi, _, partner = args
        ok, el, _, masks, ew, l1, l2 = FB._table(geom, flange, segs, partner, l_phi)
        if not ok:
            continue
        r_lo, r_hi = r_min + radius, r_max + radius
        before = masks.copy()
        n_dropped = FB.screen_masks(geom, flange, segs, partner, masks, r_lo, r_hi)
        assert n_dropped == int((masks == 0).sum()), case
        assert np.all(masks & ~before == 0), case  # bits are only cleared
        out = np.empty(6)
        for j in range(k):
            gone = before[j] & ~masks[j]
            if not gone:
                continue
            cleared += 1
            slope = abs(r_hi[j] - r_lo[j]) / min(l1, l2)
            floor = FB.SCREEN_MARGIN / (2.0 * (1.0 + slope)) - EXACT_TERMS
            for a in alphas:
                FB._cell_terms(el, j, gone, math.cos(a), math.sin(a), ew, l1, l2, r_lo[j],
                               r_hi[j], out)  # fmt: skip
                for bit in range(6):
                    if gone & (1 << bit):
                        assert out[bit] >= floor, (case, j, bit, a, out[bit])
        dropped += n_dropped
        status, clear, _ = FA.union_clearance(*args)
        ref_status, _, _, ref_clear, _ = FA.clearance(*args)
        assert status == ref_status == 0, case
        np.testing.assert_array_equal(clear, _proper(ref_clear), err_msg=f"case {case}")
    assert cleared >= 200 and dropped >= 100, (cleared, dropped)


@needs_numba
def test_screen_of_every_element_leaves_the_full_circle():
    # Every element 2 m away: all dropped before the branch and bound (none left in it).
    from elbowroom._kernels import fastarcs_bounds as FB

    pose = ROBOT.fk(np.array([0.1, 0.5, -0.2, -1.2, 0.3, 0.8, 0.0]))
    segs = np.array([[[2.0, 0.0, 0.3], [2.0, 0.5, 0.3]], [[0.0, -2.0, 1.0], [0.3, -2.0, 1.0]]])
    args = _kernel_args(pose, segs, 1e-4, 0.0, np.zeros(2), segs)
    geom, flange, _, _, r_min, r_max, l_phi, _, _ = args
    masks = FB._table(geom, flange, segs, segs, l_phi)[3]
    assert FB.screen_masks(geom, flange, segs, segs, masks, np.full(2, r_min),
                           np.full(2, r_max)) == 2  # fmt: skip
    assert masks.tolist() == [0, 0]
    status, clear, n = FA.union_clearance(*args)
    assert status == 0 and n == 1 and clear.tolist() == [[-math.pi, math.pi]]
    np.testing.assert_array_equal(clear, FA.clearance(*args)[3])


@needs_numba
def test_union_kernel_degenerate_inputs():
    q = np.array([0.1, 0.5, -0.2, -1.2, 0.3, 0.8, 0.0])
    pose = ROBOT.fk(q)
    empty = np.empty((0, 2, 3))
    status, clear, n = FA.union_clearance(*_kernel_args(pose, empty, 1e-4, 0.0, np.empty(0), empty))
    assert status == 0 and n == 1 and clear.tolist() == [[-math.pi, math.pi]]
    segs = np.full((1, 2, 3), 0.5)
    bad = segs.copy()
    bad[0, 1, 1] = math.inf
    args = _kernel_args(pose, segs, 1e-4, 0.0, np.zeros(1), bad)
    assert FA.union_clearance(*args)[0] == FA.BAD_OBSTACLE
    assert FA.element_tests(*args, FA.STOP_GOOD)[0] == FA.BAD_OBSTACLE
    far = np.eye(4)
    far[:3, 3] = [5.0, 0.0, 0.3]
    args = (ROBOT.geometry, far, *_kernel_args(pose, segs, 1e-4, 0.0, np.zeros(1), segs)[2:])
    assert FA.union_clearance(*args)[0] == K.IKStatus.UNREACHABLE
    assert FA.element_tests(*args, FA.STOP_BAD)[0] == K.IKStatus.UNREACHABLE


#: Random cases of the exact step's fused call (fastarcs.exact_sets).
N_STEP_CASES = 300


def _same_set(a: ArcSet, b: ArcSet, what: str) -> None:
    np.testing.assert_array_equal(a.intervals, b.intervals, err_msg=what)


@needs_numba
def test_exact_sets_are_the_separate_calls():
    # The exact step's one call (safety.feasible.exact_sets -> fastarcs.exact_sets) is,
    # bit for bit, feasible_set's arcs, clearance_within_joint_limits' cut (only where
    # the step takes it) and alpha_rate_bound's bounds (own speeds and scaled
    # accelerations), on the random kinds of _random_case with capsule radii and
    # predicted positions; the lazy diagnostics are feasible_set's.
    rng = np.random.default_rng(20261218)
    accel = Robot(ROBOT.name, ROBOT.d_bs, ROBOT.d_se, ROBOT.d_ew, ROBOT.d_wf, ROBOT.lower,
                  ROBOT.upper, np.minimum(ROBOT.max_acceleration / 10.0, 10.0))  # fmt: skip
    speeds = np.ascontiguousarray([ROBOT.max_speed, accel.max_speed], dtype=np.float64)
    F.feasible_set(ROBOT, ROBOT.fk(np.full(7, 0.3)), np.zeros((1, 2, 3)), SAFETY)  # (warm)
    seen = {"cut": 0, "empty": 0, "pairs": 0}
    for case in range(N_STEP_CASES):
        pose, obst, config, tol, required, margin = _random_case(rng)
        segs = np.ascontiguousarray(F._fast_obstacles(FA, obst))
        k = len(segs)
        radius = rng.uniform(0.0, 0.05, k) if case % 3 == 1 else None
        predicted = None
        if case % 2 and k:
            predicted = segs + rng.normal(size=(k, 1, 3)) * 0.1
            seen["pairs"] += 1
        alpha = float(rng.uniform(-math.pi, math.pi))
        flange = np.ascontiguousarray(ROBOT._flange(pose))
        got = F.exact_sets(ROBOT, flange, config, SAFETY, segs, margin, required, tol, radius,
                           predicted, alpha, speeds)  # fmt: skip
        ref = F.feasible_set(ROBOT, pose, segs, SAFETY, config, margin, required, tol,
                             radius=radius, predicted=predicted, backend="numba")  # fmt: skip
        assert got is not None, case
        _same_set(got.arcs, ref.arcs, f"arcs {case}")
        _same_set(got.clearance, ref.clearance, f"clearance {case}")
        _same_set(got.joint_limits, ref.joint_limits, f"joint limits {case}")
        takes_cut = ref.arcs.is_empty and ref.joint_limits.is_empty and not ref.clearance.is_empty
        assert (got.cut is not None) == takes_cut, case
        if takes_cut:
            seen["cut"] += 1
            cut = F.clearance_within_joint_limits(ROBOT, pose, config, margin, ref.clearance)
            _same_set(got.cut, cut, f"cut {case}")
        assert got.bounds == [
            F.alpha_rate_bound(ROBOT, pose, alpha, config),
            F.alpha_rate_bound(accel, pose, alpha, config),
        ], case
        if ref.arcs.is_empty:
            seen["empty"] += 1
            assert got.offending == ref.offending, case
            assert got.result.reason == ref.reason, case
    assert seen["cut"] > 5 and seen["empty"] > 20 and seen["pairs"] > 100


@needs_numba
def test_exact_sets_hand_back_what_they_cannot_compute():
    # None (the caller runs feasible_set, which raises or computes its way): an
    # unreachable pose, a non-finite prediction, a resolution finer than the compiled
    # one; no speeds: no bounds.
    pose = ROBOT.fk(np.array([0.1, 0.5, -0.2, -1.2, 0.3, 0.8, 0.0]))
    segs = np.full((1, 2, 3), 0.5)
    F.feasible_set(ROBOT, pose, segs, SAFETY)  # (warm)
    args = (ROBOT, np.ascontiguousarray(pose), 2, SAFETY, segs, 0.0, 0.0, 1e-4)
    assert F.exact_sets(*args).bounds == []
    bad = segs.copy()
    bad[0, 0, 0] = math.nan
    assert F.exact_sets(*args, None, bad) is None
    with pytest.raises(InputError, match="predicted: expected finite"):
        F.feasible_set(ROBOT, pose, segs, SAFETY, predicted=bad)
    far = np.eye(4)
    far[:3, 3] = [5.0, 0.0, 0.3]
    assert F.exact_sets(ROBOT, far, 2, SAFETY, segs, 0.0, 0.0, 1e-4) is None
    assert F.exact_sets(ROBOT, args[1], 2, SAFETY, segs, 0.0, 0.0, 1e-30) is None


@needs_numba
def test_extrapolate_is_the_exact_methods_numpy_look_ahead():
    # fastarcs.extrapolate against ExactMethod._ahead's numpy expression, bit for bit,
    # with rows that leave the range (or become NaN) kept at the current position; and
    # exact_sets with the previous frame equals exact_sets with those positions.
    from elbowroom.control.exact import ExactMethod

    rng = np.random.default_rng(20261220)
    method = ExactMethod.__new__(ExactMethod)
    method.lookahead, method.dt, method.max_range = 0.2, 0.01, 1.5
    lead = method.lookahead / method.dt
    pose = ROBOT.fk(np.array([0.2, 0.7, 0.1, -1.3, 0.2, 0.5, 0.0]))
    flange = np.ascontiguousarray(pose)
    F.feasible_set(ROBOT, pose, np.zeros((1, 2, 3)), SAFETY)  # (warm)
    kernel = F.ExactSetsKernel(ROBOT, 2, SAFETY, 0.0, 1e-4)
    replaced = 0
    for case in range(200):
        k = int(rng.integers(0, 9))
        segs = rng.uniform(-1.0, 1.0, size=(k, 2, 3))
        prev = segs + rng.normal(size=(k, 2, 3)) * rng.choice([1e-4, 1e-3, 0.01])
        if k and case % 5 == 0:
            prev[0, 0, 0] = math.inf  # -inf ahead: the element is kept at segs
        want = method._ahead(segs, prev)
        got = FA.extrapolate(segs, prev, lead, method.max_range)
        np.testing.assert_array_equal(got, want, err_msg=f"case {case}")
        replaced += int(np.count_nonzero(np.all(got == segs, axis=(1, 2)))) if k else 0
        a = kernel(flange, segs, None, prev, lead, method.max_range, 0.0, 0.0, F._NO_SPEEDS)
        b = kernel(flange, segs, None, want, 0.0, 0.0, 0.0, 0.0, F._NO_SPEEDS)
        _same_set(a.arcs, b.arcs, f"arcs {case}")
        _same_set(a.clearance, b.clearance, f"clearance {case}")
        if a.arcs.is_empty:
            assert a.offending == b.offending
    assert replaced > 20


def test_small_merge_equals_numpy(monkeypatch):
    # arcs._merge's plain-float path (up to _SMALL_MERGE intervals) against its numpy
    # path, bit for bit: overlapping, nested, touching, repeated and single-point
    # intervals in random order.
    rng = np.random.default_rng(20261223)
    cases = []
    for _ in range(300):
        n = int(rng.integers(2, A._SMALL_MERGE + 1))
        lo = rng.choice(np.round(rng.uniform(-math.pi, math.pi, 6), 2), size=n)
        width = rng.choice([0.0, 0.01, 0.3, 1.0], size=n)
        iv = np.stack([lo, np.minimum(lo + width, math.pi)], axis=-1)
        cases.append(iv)
    small = [A._merge(iv) for iv in cases]
    monkeypatch.setattr(A, "_SMALL_MERGE", 0)
    for iv, got in zip(cases, small, strict=True):
        want = A._merge(iv)
        assert got.dtype == want.dtype and got.shape == want.shape
        np.testing.assert_array_equal(got, want)


def test_measure_of_few_arcs_is_numpys_sum():
    # ArcSet.measure sums fewer than 8 pieces in plain floats: numpy's own order there.
    rng = np.random.default_rng(20261224)
    for n in range(1, 12):
        for _ in range(50):
            ends = np.sort(rng.uniform(-math.pi, math.pi, 2 * n)).reshape(n, 2)
            s = ArcSet._from_canonical(ends)
            assert s.measure == float(np.sum(ends[:, 1] - ends[:, 0]))


@needs_numba
def test_singular_band_is_the_arcset_expression():
    # fastarcs.singular_band against the exact method's ArcSet expression (joint 2's and
    # joint 6's limit arcs intersected, the closure of the complement), bit for bit, on
    # random poses, configurations and limits tightened away from q2 = q6 = 0.
    from elbowroom.control.exact import _singularity_guarded

    rng = np.random.default_rng(20261225)
    kinds = set()
    for case in range(300):
        q = rng.uniform(ROBOT.lower * 0.95, ROBOT.upper * 0.95)
        config = int(rng.integers(0, 8))
        robot = _singularity_guarded(ROBOT, config, float(rng.choice([0.0, 0.1, 0.5])))
        pose = ROBOT.fk(q)
        lim = F.joint_limit_arcs_by_joint(robot, pose, config, 0.0)
        want = lim[1].intersect(lim[5]).complement()
        lo, hi = F._limits(robot, 0.0)
        status, iv, n = FA.singular_band(robot.geometry, np.ascontiguousarray(pose), config, lo, hi)
        assert status != K.IKStatus.UNREACHABLE
        np.testing.assert_array_equal(iv[:n], want.intervals, err_msg=f"case {case}")
        kinds.add("empty" if want.is_empty else "full" if want.is_full else "partial")
    assert kinds == {"empty", "full", "partial"}


# =========================================================================== the offender


#: Cases of the offender's argmin against the full best margins.
N_WEAKEST_CASES = 200


@needs_numba
def test_spread_is_a_permutation():
    for n in (1, 2, 3, 7, 8, 100, 128, 129):
        order = FA._spread(n)
        assert sorted(order.tolist()) == list(range(n)), n
    assert FA._spread(8).tolist() == [0, 4, 2, 6, 1, 5, 3, 7]


@needs_numba
def test_weakest_is_the_argmin_of_the_best_margins():
    # fastarcs.weakest against np.argmin over best_margins' values of the candidates
    # (which tests/test_fastarcs.py and test_fastgeom.py check against numpy): the same
    # element, ties included (duplicated elements: the first wins), with and without
    # predicted positions and radii, candidate lists in any order.
    rng = np.random.default_rng(151)
    ties = 0
    for case in range(N_WEAKEST_CASES):
        q = rng.uniform(ROBOT.lower * 0.95, ROBOT.upper * 0.95)
        flange = ROBOT._flange(ROBOT.fk(q))
        kp = ROBOT.key_points(q)
        n = int(rng.integers(1, 40))
        p0 = kp[int(rng.integers(0, 3))] + rng.normal(size=(n, 3)) * rng.choice([0.05, 0.3, 1.0])
        segs = np.ascontiguousarray(np.stack([p0, p0 + rng.normal(size=(n, 3)) * 0.2], axis=1))
        rad = np.zeros(n) if case % 3 else rng.uniform(0.0, 0.1, n)
        partner = segs.copy()
        if case % 2:
            moved = rng.random(n) < 0.5
            partner[moved] += rng.normal(size=(int(moved.sum()), 1, 3)) * 0.1
        if case % 4 == 0 and n > 2:  # exact ties: half the elements are the first one
            segs[n // 2 :], partner[n // 2 :], rad[n // 2 :] = segs[0], partner[0], rad[0]
        n_report = int(rng.choice([128, 100, 7, 1]))
        ok, best, _ = FA.best_margins(ROBOT.geometry, flange, segs, rad, partner, SAFETY.r_min,
                                      SAFETY.r_max, n_report)  # fmt: skip
        assert ok
        cand = np.flatnonzero(rng.random(n) < 0.7)
        if cand.size == 0:
            cand = np.arange(n)
        if case % 5 == 0:
            cand = rng.permutation(cand)
        want = int(cand[np.argmin(best[cand])])
        ties += int(np.count_nonzero(best[cand] == best[want]) > 1)
        got_ok, got = FA.weakest(ROBOT.geometry, flange, segs, rad, partner, SAFETY.r_min,
                                 SAFETY.r_max, n_report, cand.astype(np.int64))  # fmt: skip
        assert got_ok and got == want, case
    assert ties > 10  # the tie branch ran
    far = np.eye(4)
    far[:3, 3] = [3.0, 0.0, 0.3]  # out of reach
    one = np.zeros((1, 2, 3))
    ok, _ = FA.weakest(ROBOT.geometry, far, one, np.zeros(1), one, 0.1, 0.2, 128,
                       np.zeros(1, dtype=np.int64))  # fmt: skip
    assert not ok


def test_offending_without_kernels_is_the_same(monkeypatch):
    # FeasibleResult.offending on the compiled path (fastarcs.weakest) and on numpy.
    rng = np.random.default_rng(152)
    seen = set()
    for _ in range(30):
        q = rng.uniform(ROBOT.lower * 0.95, ROBOT.upper * 0.95)
        pose = ROBOT.fk(q)
        kp = ROBOT.key_points(q)
        n = int(rng.integers(2, 12))
        p0 = kp[1] + rng.normal(size=(n, 3)) * 0.15
        segs = np.stack([p0, p0 + rng.normal(size=(n, 3)) * 0.2], axis=1)
        cfg = int(ROBOT.config(q))
        got = F.feasible_set(ROBOT, pose, segs, SAFETY, cfg, 0.0, 0.05, backend="auto")
        ref = F.feasible_set(ROBOT, pose, segs, SAFETY, cfg, 0.0, 0.05, backend="numpy")
        assert got.offending == ref.offending
        seen.add(got.reason)
    assert {"obstacle", "feasible"} <= seen
