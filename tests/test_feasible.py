"""Tests of elbowroom.safety.arcs and elbowroom.safety.feasible against brute force (seeded)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.optimize import brentq

from elbowroom import InputError, Robot, UnreachableError
from elbowroom.safety import feasible as F
from elbowroom.safety.arcs import TWO_PI, ArcSet, circular_distance, wrap_angle
from elbowroom.safety.volume import SafetyVolume

#: Joint-limit arcs are exact: brute-force disagreements only this close to a boundary
#: (rounding of acos/atan2 where a joint crosses its limit steeply).
EXACT_BOUNDARY = 1e-7
#: Agreement of closed-form joints / matrices with the IK.
IK_TOL = 1e-9
#: Central-difference step for joint rates, and the accepted error (O(h^2) ~ 1e-10,
#: plus rounding eps / h ~ 2e-10, relative to rates of order 1).
FD_STEP = 1e-5
FD_TOL = 1e-6
#: The rate bound at an exactly singular arm angle: zero up to the rounding of q2.
RATE_ZERO = 1e-12
#: Resolution used for the clearance arcs in the tests, rad.
TOL = 1e-6
#: Number of brute-force samples of the circle (the issue asks for 10^5).
N_BRUTE = 100_000
#: Margins within this of the required value are boundary points for the comparisons
#: with SafetyVolume (CERT_SLACK covers the rounding of squared distances).
MARGIN_EPS = 1e-7

ROBOT = Robot.iiwa7()
SAFETY = SafetyVolume(r_min=0.05, r_max=0.15)
ALPHAS = np.linspace(-math.pi, math.pi, N_BRUTE, endpoint=False)
DEG = math.pi / 180.0


def random_q(rng: np.random.Generator) -> np.ndarray:
    """A joint vector within limits, away from shoulder/elbow/wrist singularities."""
    q = rng.uniform(ROBOT.lower * 0.9, ROBOT.upper * 0.9)
    for j in (1, 3, 5):
        if abs(q[j]) < 0.2:
            q[j] = math.copysign(0.2, q[j] if q[j] != 0.0 else 1.0)
    return q


def brute_margin(pose, segs, alphas=ALPHAS, config=2):
    """Safety margin of each element at every alpha (via the IK's key points), (n, K)."""
    res = ROBOT.ik(np.broadcast_to(pose, (alphas.size, 4, 4)), alphas, config)
    kp = ROBOT.key_points(res.q)
    segs = np.asarray(segs, dtype=float)
    if segs.ndim == 2:
        segs = np.repeat(segs[:, None, :], 2, axis=1)
    return SAFETY.segment_margin(kp[:, 0], kp[:, 1], kp[:, 2], segs[None]).margin


def boundaries(sets) -> np.ndarray:
    pts = [s.intervals.ravel() for s in sets if not s.is_empty]
    return np.concatenate(pts) if pts else np.empty(0)


def near_boundary(alpha, sets, dist) -> np.ndarray:
    b = boundaries(sets)
    if b.size == 0:
        return np.zeros(np.shape(alpha), dtype=bool)
    return np.min(circular_distance(np.asarray(alpha)[..., None], b), axis=-1) <= dist


# =========================================================================== ArcSet


def test_arcset_construction_and_wrap():
    s = ArcSet([(3.0, -3.0)])
    assert s.measure == pytest.approx(TWO_PI - 6.0)
    assert s.contains(math.pi) and s.contains(-math.pi) and not s.contains(0.0)
    assert len(s) == 1
    assert s.arcs == [pytest.approx((3.0, TWO_PI - 3.0))]
    assert ArcSet([(0.0, TWO_PI)]).is_full
    assert ArcSet([(5.0, 5.0 + 7.0)]).is_full
    assert ArcSet().is_empty and len(ArcSet()) == 0
    pt = ArcSet([(1.0, 1.0)])
    assert pt.contains(1.0) and pt.measure == 0.0 and not pt.is_empty
    merged = ArcSet([(0.0, 1.0), (1.0, 2.0), (0.5, 0.7)])
    assert merged.arcs == [(0.0, 2.0)]
    # angles beyond pi are wrapped
    assert ArcSet([(TWO_PI + 0.1, TWO_PI + 0.2)]).arcs == [pytest.approx((0.1, 0.2))]
    assert repr(ArcSet.full()) == "ArcSet.full()"
    assert "ArcSet([(" in repr(s)
    assert ArcSet([(0.0, 1.0)]) == ArcSet([(0.0, 0.5), (0.5, 1.0)])
    assert ArcSet([(0.0, 1.0)]) != "x"


def test_arcset_input_errors():
    with pytest.raises(InputError, match=r"arcs: item 0 must be a pair"):
        ArcSet([1.0])
    with pytest.raises(InputError, match=r"arcs\[0\]\.end: must be finite"):
        ArcSet([(0.0, math.nan)])
    with pytest.raises(InputError, match="alpha: must be finite"):
        ArcSet.full().nearest(math.inf)


def test_wrap_angle():
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(math.pi) == math.pi
    np.testing.assert_allclose(
        wrap_angle(np.array([0.0, 4.0, -4.0])), [0.0, 4.0 - TWO_PI, TWO_PI - 4.0]
    )
    assert circular_distance(math.pi - 0.1, -math.pi + 0.1) == pytest.approx(0.2)


def _random_set(rng, n):
    arcs = []
    for _ in range(n):
        s = rng.uniform(-4.0, 4.0)
        arcs.append((s, s + rng.uniform(0.0, 2.5)))
    return ArcSet(arcs), arcs


def _member_brute(arcs, x):
    out = np.zeros(x.shape, dtype=bool)
    for s, e in arcs:
        out |= np.remainder(x - s, TWO_PI) <= (e - s) + 1e-12
    return out


@given(st.integers(0, 2**31 - 1), st.integers(0, 4), st.integers(0, 4))
def test_arcset_algebra_against_sampling(seed, n1, n2):
    rng = np.random.default_rng(seed)
    a, arcs_a = _random_set(rng, n1)
    b, arcs_b = _random_set(rng, n2)
    x = rng.uniform(-math.pi, math.pi, 400)
    ma, mb = _member_brute(arcs_a, x), _member_brute(arcs_b, x)
    np.testing.assert_array_equal(a.contains(x), ma)
    np.testing.assert_array_equal(a.intersect(b).contains(x), ma & mb)
    np.testing.assert_array_equal(a.union(b).contains(x), ma | mb)
    np.testing.assert_array_equal(a.complement().contains(x), ~ma)
    assert a.union(b).measure == pytest.approx(a.measure + b.measure - a.intersect(b).measure)
    assert a.complement().measure == pytest.approx(TWO_PI - a.measure)
    # nearest member: a member, and no sampled member is closer
    target = rng.uniform(-math.pi, math.pi)
    near = a.nearest(target)
    if a.is_empty:
        assert near is None
    else:
        assert a.contains(near)
        members = x[ma]
        if members.size:
            assert (
                circular_distance(near, target)
                <= np.min(circular_distance(members, target)) + 1e-12
            )


def test_arcset_complement_special_cases():
    assert ArcSet.empty().complement().is_full
    assert ArcSet.full().complement().is_empty
    assert ArcSet([(1.0, 1.0)]).complement().is_full  # closure of the complement
    c = ArcSet([(-math.pi, 0.0)]).complement()
    assert c.arcs == [pytest.approx((0.0, math.pi))]


def test_arcset_component_and_nearest_in_component():
    s = ArcSet([(3.0, -3.0), (0.0, 1.0)])  # arc through pi, and [0, 1]
    assert s.component(2.0) is None
    assert s.component(math.pi) == pytest.approx((3.0, TWO_PI - 3.0))
    assert s.component(-math.pi) == pytest.approx((3.0, TWO_PI - 3.0))
    assert s.component(-3.1) == pytest.approx((3.0, TWO_PI - 3.0))
    assert s.component(0.5) == (0.0, 1.0)
    assert ArcSet.full().component(1.0) == (-math.pi, math.pi)
    # target inside the component; outside (nearer end); start not a member
    assert s.nearest_in_component(-3.05, 3.1) == pytest.approx(-3.05)
    assert s.nearest_in_component(0.5, 3.1) == pytest.approx(3.0)
    assert s.nearest_in_component(-2.0, 3.1) == pytest.approx(-3.0)
    assert s.nearest_in_component(2.0, 3.1) == pytest.approx(3.0)
    assert s.nearest_in_component(-2.0, 0.5) == pytest.approx(0.0)
    assert s.nearest_in_component(0.0, 2.0) is None
    assert ArcSet.full().nearest_in_component(4.0, 0.0) == pytest.approx(4.0 - TWO_PI)
    assert ArcSet.empty().nearest(0.0) is None
    assert ArcSet.empty().component(0.0) is None


# =========================================================================== joints


def _rot(u, a):
    k = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    return np.eye(3) + math.sin(a) * k + (1.0 - math.cos(a)) * (k @ k)


def test_shoulder_frame_rotates_rigidly_with_alpha():
    """R3(alpha) = Rot(u, alpha) R3(0), the same for every config with the same g4."""
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = random_q(rng)
        pose = ROBOT.fk(q)
        alphas = rng.uniform(-math.pi, math.pi, 7)
        r3_by_g4 = {}
        for config in range(8):
            res = ROBOT.ik(
                np.broadcast_to(pose, (alphas.size + 1, 4, 4)), np.r_[0.0, alphas], config
            )
            r2, _, _, pts = F._k.fk_frames(ROBOT.geometry, res.q)
            c3, s3 = np.cos(res.q[:, 2]), np.sin(res.q[:, 2])
            rz = np.zeros((alphas.size + 1, 3, 3))
            rz[:, 0, 0], rz[:, 0, 1], rz[:, 1, 0], rz[:, 1, 1], rz[:, 2, 2] = c3, -s3, s3, c3, 1.0
            r3 = r2 @ rz
            u = (pts[0, 2] - pts[0, 0]) / np.linalg.norm(pts[0, 2] - pts[0, 0])
            for i, a in enumerate(alphas):
                np.testing.assert_allclose(r3[i + 1], _rot(u, a) @ r3[0], atol=IK_TOL)
            g4 = F._k.config_signs(config)[1]
            if g4 in r3_by_g4:
                np.testing.assert_allclose(r3, r3_by_g4[g4], atol=IK_TOL)
            r3_by_g4[g4] = r3
            # the closed-form joints equal the IK's
            js = F.joint_sinusoids(ROBOT, pose, config)
            np.testing.assert_allclose(js.joints(alphas), res.q[1:], atol=IK_TOL)


def _check_joint_arcs(pose, config, margin, alphas):
    res = ROBOT.ik(np.broadcast_to(pose, (alphas.size, 4, 4)), alphas, config)
    per_joint = F.joint_limit_arcs_by_joint(ROBOT, pose, config, margin)
    total = F.joint_limit_arcs(ROBOT, pose, config, margin)
    with np.errstate(invalid="ignore"):
        inside = (res.q >= ROBOT.lower + margin) & (res.q <= ROBOT.upper - margin)
    for j in range(7):
        bad = per_joint[j].contains(alphas) != inside[:, j]
        assert not np.any(bad & ~near_boundary(alphas, [per_joint[j]], EXACT_BOUNDARY)), j
    bad = total.contains(alphas) != ROBOT.within_limits(res.q, margin)
    assert not np.any(bad & ~near_boundary(alphas, per_joint, EXACT_BOUNDARY))
    return total


def test_joint_limit_arcs_against_dense_ik():
    """Every alpha inside gives a within-limit solution, every alpha outside does not."""
    rng = np.random.default_rng(2)
    alphas = np.linspace(-math.pi, math.pi, 20_001)
    kinds = set()
    for _ in range(4):
        pose = ROBOT.fk(random_q(rng))
        for config in range(8):
            total = _check_joint_arcs(pose, config, 0.05, alphas)
            kinds.add("empty" if total.is_empty else "full" if total.is_full else "partial")
    assert "partial" in kinds  # empty and full: test_joint4_never_or_always_and_elbow_singular


def test_joint_limit_arcs_with_1e5_samples():
    rng = np.random.default_rng(3)
    pose = ROBOT.fk(np.array([1.2, 1.0, 2.2, -1.2, -2.0, 1.1, 0.3]))
    for config in (0, 2, 5):
        _check_joint_arcs(pose, config, 0.0, ALPHAS)
    _check_joint_arcs(ROBOT.fk(random_q(rng)), 2, 0.1, ALPHAS)


def test_joint_at_its_limit_is_a_closed_boundary():
    q = np.array([ROBOT.upper[0], 0.7, 0.4, -1.1, 0.2, 0.9, 0.1])
    pose = ROBOT.fk(q)
    alpha = ROBOT.arm_angle(q)
    arcs = F.joint_limit_arcs_by_joint(ROBOT, pose, ROBOT.config(q))[0]
    assert near_boundary(np.array([alpha]), [arcs], 1e-9)[0]
    q6 = np.array([0.3, 0.7, 0.4, -1.1, 0.2, ROBOT.upper[5], 0.1])
    arcs6 = F.joint_limit_arcs_by_joint(ROBOT, ROBOT.fk(q6), ROBOT.config(q6))[5]
    assert near_boundary(np.array([ROBOT.arm_angle(q6)]), [arcs6], 1e-9)[0]


def test_sinusoid_superlevel_branches():
    assert F._superlevel(np.array([0.0, 0.0, 1.0]), 0.5).is_full
    assert F._superlevel(np.array([0.0, 0.0, 0.0]), 0.5).is_empty
    assert F._superlevel(np.array([1.0, 0.0, 0.0]), 2.0).is_empty
    assert F._superlevel(np.array([1.0, 0.0, 0.0]), -2.0).is_full
    tangent = F._superlevel(np.array([1.0, 0.0, 0.0]), 1.0)  # sin = 1 only at pi/2
    assert tangent.measure == pytest.approx(0.0) and tangent.contains(math.pi / 2)
    half = F._superlevel(np.array([0.0, 1.0, 0.0]), 0.0)  # cos >= 0
    assert half.arcs == [pytest.approx((-math.pi / 2, math.pi / 2))]


def test_joint_bands_degenerate_limits():
    coef = np.array([0.3, 0.2, 0.1])
    assert F._angle_band(coef, coef, 1.0, 0.5).is_empty  # lo > hi (margin too large)
    assert F._angle_band(coef, coef, -4.0, 4.0).is_full  # range beyond +-pi
    assert F._cos_band(coef, 1, -1.0, -0.5).is_empty  # q2 > 0 cannot be in [-1, -0.5]
    assert F._cos_band(np.array([0.0, 0.0, 1.0]), -1, -math.pi, math.pi).is_full


def test_joint4_never_or_always_and_elbow_singular():
    bad = ROBOT.fk(np.array([0.1, 0.5, -0.2, -2.15, 0.3, 0.8, 0.0]))  # q4 beyond 120 deg
    assert F.joint_limit_arcs(ROBOT, bad, 2).is_empty
    assert F.joint_limit_arcs_by_joint(ROBOT, bad, 2)[3].is_empty
    # Nearly stretched (sin q4 ~ 3e-8, the IK's singular band): snapped straight, q3 = 0.
    nearly = ROBOT.fk(np.array([0.4, 0.6, 0.0, 0.0, 0.3, 0.8, 0.0]))
    assert F.joint_sinusoids(ROBOT, nearly, 2).elbow_singular
    _check_joint_arcs(nearly, 2, 0.0, np.linspace(-math.pi, math.pi, 2001))
    al = np.linspace(-3.0, 3.0, 7)
    q_ik = ROBOT.ik(np.broadcast_to(nearly, (7, 4, 4)), al, 2).q
    np.testing.assert_allclose(F.joint_sinusoids(ROBOT, nearly, 2).joints(al), q_ik, atol=IK_TOL)
    # Exactly stretched upright: IK returns the same q for every alpha.
    upright = np.eye(4)
    upright[2, 3] = sum(ROBOT.geometry)
    js = F.joint_sinusoids(ROBOT, upright, 2)
    assert js.elbow_singular and np.all(js.shoulder[:2] == 0.0) and np.all(js.wrist[:2] == 0.0)
    assert F.joint_limit_arcs(ROBOT, upright, 2).is_full
    alphas = np.linspace(-3, 3, 7)
    res = ROBOT.ik(np.broadcast_to(upright, (7, 4, 4)), alphas, 2)
    assert np.all(res.within_limits)
    np.testing.assert_allclose(js.joints(alphas), res.q, atol=IK_TOL)
    assert F.alpha_rate_bound(ROBOT, upright, 0.3, 2) == math.inf


def test_unreachable_and_bad_inputs():
    far = np.eye(4)
    far[:3, 3] = [3.0, 0.0, 0.5]
    with pytest.raises(UnreachableError, match="pose: wrist centre out of reach"):
        F.joint_limit_arcs(ROBOT, far, 2)
    with pytest.raises(UnreachableError, match="pose"):
        F.clearance_arcs(ROBOT, far, 2, SAFETY, np.zeros((1, 3)))
    pose = ROBOT.fk(np.array([0.1, 0.5, -0.2, -1.2, 0.3, 0.8, 0.0]))
    with pytest.raises(InputError, match=r"pose: expected a single pose of shape \(4, 4\)"):
        F.joint_limit_arcs(ROBOT, np.stack([pose, pose]), 2)
    with pytest.raises(InputError, match=r"config: expected an integer 0\.\.7, got 9"):
        F.joint_limit_arcs(ROBOT, pose, 9)
    with pytest.raises(InputError, match="margin: must be >= 0"):
        F.joint_limit_arcs(ROBOT, pose, 2, margin=-0.1)
    with pytest.raises(InputError, match="tol: must be > 0"):
        F.clearance_arcs(ROBOT, pose, 2, SAFETY, np.zeros((1, 3)), tol=0.0)
    with pytest.raises(InputError, match="obstacles: expected"):
        F.clearance_arcs(ROBOT, pose, 2, SAFETY, np.zeros((1, 4)))
    with pytest.raises(InputError, match=r"obstacles: expected shape \(K, 2, 3\)"):
        F.clearance_arcs(ROBOT, pose, 2, SAFETY, np.zeros((2, 1, 2, 3)))
    with pytest.raises(InputError, match="safety: expected a SafetyVolume"):
        F.clearance_arcs(ROBOT, pose, 2, object(), np.zeros((1, 3)))
    with pytest.raises(InputError, match="required: must be finite"):
        F.feasible_set(ROBOT, pose, np.zeros((1, 3)), SAFETY, required=math.nan)
    with pytest.raises(InputError, match="alpha: must be finite"):
        F.alpha_rate_bound(ROBOT, pose, math.nan)
    with pytest.raises(InputError, match="fset: expected an ArcSet"):
        F.exact_target([(0.0, 1.0)], 0.0, 0.0)


def test_alpha_rate_bound_against_finite_differences():
    rng = np.random.default_rng(4)
    for _ in range(4):
        q = random_q(rng)
        pose = ROBOT.fk(q)
        config = ROBOT.config(q)
        alphas = rng.uniform(-math.pi, math.pi, 16)
        js = F.joint_sinusoids(ROBOT, pose, config)
        plus = ROBOT.ik(np.broadcast_to(pose, (16, 4, 4)), alphas + FD_STEP, config).q
        minus = ROBOT.ik(np.broadcast_to(pose, (16, 4, 4)), alphas - FD_STEP, config).q
        fd = wrap_angle(plus - minus) / (2.0 * FD_STEP)
        rates = js.joint_rates(alphas)
        ok = np.all(np.abs(rates) < 1e3, axis=-1)  # skip near-singular samples
        np.testing.assert_allclose(rates[ok], fd[ok], atol=FD_TOL * 10, rtol=FD_TOL)
        bound = F.alpha_rate_bound(ROBOT, pose, alphas, config)
        with np.errstate(divide="ignore"):
            expect = np.min(ROBOT.max_speed / np.abs(fd), axis=-1)
        np.testing.assert_allclose(bound[ok], expect[ok], rtol=1e-5)
        assert isinstance(F.alpha_rate_bound(ROBOT, pose, 0.1, config), float)


def test_rate_bound_zero_at_shoulder_singularity():
    js = F.JointSinusoids(
        np.stack([np.zeros((3, 3)), np.zeros((3, 3)), np.eye(3)]),
        np.stack([np.eye(3), np.zeros((3, 3)), np.zeros((3, 3))]),
        -1.0, (1, -1, 1), False,
    )  # fmt: skip
    rates = js.joint_rates(np.array([0.0]))  # R3 = I: q2 = 0, shoulder singular
    assert rates[0, 0] == math.inf and rates[0, 1] == math.inf  # q1 and q2 unbounded
    # A real pose with q2 = 0 exactly: the bound is zero at its arm angle (up to
    # rounding of q2 ~ 3e-16) and recovers away from it, on both backends.
    q = np.array([0.3, 0.0, 0.4, -1.2, 0.3, 0.8, 0.0])
    pose, alpha, config = ROBOT.fk(q), float(ROBOT.arm_angle(q)), int(ROBOT.config(q))
    for backend in ("numba", "numpy"):
        bound = F.alpha_rate_bound(ROBOT, pose, alpha, config, backend=backend)
        assert 0.0 <= bound <= RATE_ZERO, backend
        near = F.alpha_rate_bound(ROBOT, pose, alpha + 1e-9, config, backend=backend)
        # dq1/dalpha ~ 1 / |q2| ~ 1e9 rad/rad within 1e-9 rad of the singular angle
        assert near < 1e-2, backend
        assert F.alpha_rate_bound(ROBOT, pose, alpha + 0.1, config, backend=backend) > 1.0


# =========================================================================== clearance


def _pose_and_points():
    q = np.array([0.1, 0.5, -0.2, -1.2, 0.3, 0.8, 0.0])
    return q, ROBOT.fk(q), ROBOT.key_points(q)


def _random_obstacles(rng, centre, k, points):
    if points:
        return centre + rng.normal(size=(k, 3)) * 0.2
    p0 = centre + rng.normal(size=(k, 3)) * 0.2
    return np.stack([p0, p0 + rng.normal(size=(k, 3)) * 0.25], axis=1)


def _check_clearance(pose, config, obst, required, alphas):
    margins = brute_margin(pose, obst, alphas, config)
    elems = F.element_clearance_arcs(ROBOT, pose, config, SAFETY, obst, required, TOL)
    arcs = F.clearance_arcs(ROBOT, pose, config, SAFETY, obst, required, TOL)
    truth = np.all(margins >= required, axis=-1)
    boundary = np.any(np.abs(margins - required) < MARGIN_EPS, axis=-1)
    bad = (arcs.contains(alphas) != truth) & ~boundary
    assert not np.any(bad & ~near_boundary(alphas, elems, TOL))
    for k, e in enumerate(elems):
        bad_k = (e.contains(alphas) != (margins[:, k] >= required)) & ~boundary
        assert not np.any(bad_k & ~near_boundary(alphas, [e], TOL)), k
    return arcs


@pytest.mark.parametrize("points", [False, True])
def test_clearance_arcs_against_dense_brute_force(points):
    rng = np.random.default_rng(5 + points)
    alphas = np.linspace(-math.pi, math.pi, 20_001)
    outcomes = set()
    for case in range(5):
        q = random_q(rng)
        obst = _random_obstacles(rng, ROBOT.key_points(q)[1], 3, points)
        required = [0.0, 0.02, -0.01][case % 3]
        arcs = _check_clearance(ROBOT.fk(q), ROBOT.config(q), obst, required, alphas)
        outcomes.add("empty" if arcs.is_empty else "full" if arcs.is_full else "partial")
    assert "partial" in outcomes


def test_clearance_arcs_with_1e5_samples():
    rng = np.random.default_rng(9)
    q = random_q(rng)
    obst = _random_obstacles(rng, ROBOT.key_points(q)[1], 4, False)
    arcs = _check_clearance(ROBOT.fk(q), ROBOT.config(q), obst, 0.0, ALPHAS)
    assert not arcs.is_full


def test_elbow_circle_matches_ik():
    rng = np.random.default_rng(10)
    q = random_q(rng)
    pose = ROBOT.fk(q)
    alphas = rng.uniform(-math.pi, math.pi, 9)
    kp = ROBOT.key_points(ROBOT.ik(np.broadcast_to(pose, (9, 4, 4)), alphas, 2).q)
    circle = F._elbow_circle(ROBOT, pose)
    np.testing.assert_allclose(circle.elbow(alphas), kp[:, 1], atol=IK_TOL)
    np.testing.assert_allclose(circle.wrist, kp[0, 2], atol=IK_TOL)


def _infeasible_arc_ends(pose, obst, required, centre, lo_step=0.5):
    """Ends of the infeasible arc around ``centre`` by root finding on brute margins."""

    def f(a):
        return float(brute_margin(pose, obst, np.array([a])).min()) - required

    lo = brentq(f, centre - lo_step, centre, xtol=1e-13)
    hi = brentq(f, centre, centre + lo_step, xtol=1e-13)
    return lo, hi


def test_narrow_feasible_gap_of_0p1_degree():
    """Two copies of one obstacle, rotated about the axis, leave a 0.1 deg feasible gap."""
    _, pose, _ = _pose_and_points()
    circle = F._elbow_circle(ROBOT, pose)
    # A point 0.1 m outward of the elbow at alpha = 0.3 (its sphere blocks an arc).
    theta = 0.3
    pe = circle.elbow(np.array(theta))
    out = (pe - circle.centre) / np.linalg.norm(pe - circle.centre)
    x1 = pe + 0.1 * out
    lo, hi = _infeasible_arc_ends(pose, x1[None], 0.0, theta)
    gap = 0.1 * DEG
    rot = _rot(circle.axis, (hi - lo) + gap)
    x2 = circle.shoulder + rot @ (x1 - circle.shoulder)  # blocks [hi + gap, ...]
    obst = np.stack([x1, x2])
    arcs = F.clearance_arcs(ROBOT, pose, 2, SAFETY, obst, 0.0, TOL)
    comp = arcs.component(hi + gap / 2)
    assert comp is not None
    assert comp[1] - comp[0] == pytest.approx(gap, abs=TOL)
    assert circular_distance(comp[0], hi) <= TOL / 2 + 1e-9
    # the dense brute force sees it too
    margins = brute_margin(pose, obst)
    truth = np.all(margins >= 0.0, axis=-1)
    assert np.any(truth & (circular_distance(ALPHAS, hi + gap / 2) < gap / 2))


def test_narrow_infeasible_arc_of_0p1_degree():
    """A required margin just above an obstacle's best margin leaves a 0.1 deg infeasible arc."""
    _, pose, _ = _pose_and_points()
    circle = F._elbow_circle(ROBOT, pose)
    theta = -2.0
    pe = circle.elbow(np.array(theta))
    out = (pe - circle.centre) / np.linalg.norm(pe - circle.centre)
    x = (pe + 0.2 * out)[None]
    m0 = float(brute_margin(pose, x, np.array([theta])).min())  # the sphere's minimum

    def width(eps):
        lo, hi = _infeasible_arc_ends(pose, x, m0 + eps, theta, lo_step=0.2)
        return hi - lo

    eps = brentq(lambda e: width(e) - 0.1 * DEG, 1e-12, 1e-3, xtol=1e-16)
    lo, hi = _infeasible_arc_ends(pose, x, m0 + eps, theta, lo_step=0.2)
    arcs = F.clearance_arcs(ROBOT, pose, 2, SAFETY, x, m0 + eps, TOL)
    blocked = arcs.complement()
    assert len(blocked) == 1
    ((b0, b1),) = blocked.arcs
    assert b1 - b0 == pytest.approx(0.1 * DEG, abs=TOL)
    assert circular_distance(b0, lo) <= TOL / 2 + 1e-9
    assert circular_distance(b1, hi) <= TOL / 2 + 1e-9


def test_narrow_arcs_at_the_wrap_point():
    """The same construction with the gap straddling alpha = +-pi."""
    _, pose, _ = _pose_and_points()
    circle = F._elbow_circle(ROBOT, pose)
    theta = math.pi - 0.5
    pe = circle.elbow(np.array(theta))
    out = (pe - circle.centre) / np.linalg.norm(pe - circle.centre)
    x1 = pe + 0.1 * out
    lo, hi = _infeasible_arc_ends(pose, x1[None], 0.0, theta)
    gap = 0.1 * DEG
    shift = (math.pi - gap / 2) - hi  # gap centred on pi
    rot1 = _rot(circle.axis, shift)
    x1 = circle.shoulder + rot1 @ (x1 - circle.shoulder)
    x2 = circle.shoulder + _rot(circle.axis, (hi - lo) + gap) @ (x1 - circle.shoulder)
    arcs = F.clearance_arcs(ROBOT, pose, 2, SAFETY, np.stack([x1, x2]), 0.0, TOL)
    comp = arcs.component(math.pi)
    assert comp is not None and comp[1] > math.pi
    assert comp[1] - comp[0] == pytest.approx(gap, abs=TOL)
    assert arcs.contains(-math.pi) and arcs.contains(math.pi)


def test_indicator_matches_safety_margin_and_is_lipschitz():
    """phi >= 0 exactly where the safety margin >= required; |dPhi| <= L rho |d alpha|."""
    rng = np.random.default_rng(7)
    for _ in range(4):
        q = random_q(rng)
        pose = ROBOT.fk(q)
        kp = ROBOT.key_points(q)
        obst = _random_obstacles(rng, kp[1], 5, False)
        obst[0, 1] = obst[0, 0]  # a point
        circle = F._elbow_circle(ROBOT, pose)
        el = F._elements(circle, obst)
        lips = F._lipschitz(ROBOT, SAFETY, circle, obst)
        alphas = np.linspace(-math.pi, math.pi, 4001)
        for required in (0.0, 0.03):
            elem = np.repeat(np.arange(5), alphas.size)
            alpha = np.tile(alphas, 5)
            phi = F._segment_phi(
                el, elem, alpha, SAFETY.r_min + required, SAFETY.r_max + required
            ).reshape(5, -1)
            margins = brute_margin(pose, obst, alphas, ROBOT.config(q)).T
            sure = np.abs(margins - required) > MARGIN_EPS
            np.testing.assert_array_equal((phi >= 0.0)[sure], (margins >= required)[sure])
            slope = np.abs(np.diff(phi, axis=1)) / np.diff(alphas)
            assert np.all(slope <= lips[:, None] * (1.0 + 1e-9) + 1e-6)


def test_segment_indicator_is_the_exact_minimum_over_the_segment():
    rng = np.random.default_rng(8)
    _, pose, kp = _pose_and_points()
    circle = F._elbow_circle(ROBOT, pose)
    segs = _random_obstacles(rng, kp[1], 40, False)
    t = np.linspace(0.0, 1.0, 2001)
    pts = segs[:, :1, :] + t[None, :, None] * (segs[:, 1:, :] - segs[:, :1, :])  # (K, T, 3)
    pt_segs = np.repeat(pts.reshape(-1, 3)[:, None, :], 2, axis=1)
    alpha = np.full(segs.shape[0], 0.7)
    phi = F._segment_phi(F._elements(circle, segs), np.arange(40), alpha, 0.05, 0.15)
    pphi = F._segment_phi(
        F._elements(circle, pt_segs), np.arange(pt_segs.shape[0]), np.full(pt_segs.shape[0], 0.7),
        0.05, 0.15,
    ).reshape(40, -1)  # fmt: skip
    sampled = pphi.min(axis=1)
    seg_len = np.linalg.norm(segs[:, 1] - segs[:, 0], axis=-1)
    l_phi = math.sqrt(1.0 + (0.1 / 0.4) ** 2)
    assert np.all(phi <= sampled + 1e-9)
    assert np.all(phi >= sampled - l_phi * seg_len * (t[1] - t[0]) - 1e-9)


def test_clearance_trivial_cases():
    _, pose, kp = _pose_and_points()
    assert F.clearance_arcs(ROBOT, pose, 2, SAFETY, np.empty((0, 3))).is_full
    far = np.array([[3.0, 3.0, 3.0], [-3.0, 2.0, 0.0]])
    assert F.clearance_arcs(ROBOT, pose, 2, SAFETY, far).is_full
    # an obstacle point on the axis 1 cm inside the wrist: no arm angle helps
    axis = (kp[2] - kp[0]) / np.linalg.norm(kp[2] - kp[0])
    assert F.clearance_arcs(ROBOT, pose, 2, SAFETY, (kp[2] - 0.01 * axis)[None]).is_empty
    # exactly at the wrist centre it is on the forearm cone's end plane for every alpha,
    # on its axis: margin -r_min at every arm angle (SafetyVolume counts the end plane
    # in), so no arm angle is clear, on both backends, without refining forever
    assert np.all(brute_margin(pose, kp[2][None], ALPHAS[::100]) < 0.0)
    for backend in ("numba", "numpy"):
        assert F.clearance_arcs(ROBOT, pose, 2, SAFETY, kp[2][None], backend=backend).is_empty


# =========================================================================== feasible set


def test_feasible_set_wrist_obstacle_is_reported():
    _, pose, kp = _pose_and_points()
    far = np.array([[3.0, 3.0, 3.0], [3.0, 3.1, 3.0]])
    axis = (kp[2] - kp[0]) / np.linalg.norm(kp[2] - kp[0])
    tool = np.stack([kp[2] - 0.02 * axis, kp[3]])  # through the wrist towards the flange
    obst = np.stack([far, tool, far + 0.1])
    res = F.feasible_set(ROBOT, pose, obst, SAFETY)
    assert not res.feasible and res.reason == "obstacle" and res.offending == 1
    np.testing.assert_array_equal(res.blocked, [False, True, False])
    np.testing.assert_array_equal(res.binding, [False, True, False])
    assert res.best_margin[1] < 0.0 < res.best_margin[0]
    assert res.clearance.is_empty and not res.joint_limits.is_empty


def test_feasible_set_shoulder_obstacle_and_joint_limits():
    _, pose, kp = _pose_and_points()
    axis = (kp[2] - kp[0]) / np.linalg.norm(kp[2] - kp[0])
    res = F.feasible_set(ROBOT, pose, (kp[0] + 0.02 * axis)[None], SAFETY)
    assert res.reason == "obstacle" and res.offending == 0
    bad = ROBOT.fk(np.array([0.1, 0.5, -0.2, -2.15, 0.3, 0.8, 0.0]))
    res = F.feasible_set(ROBOT, bad, np.empty((0, 3)), SAFETY)
    assert res.reason == "joint_limits" and res.offending == -1 and res.clearance.is_full
    assert res.best_margin.shape == (0,)


def test_feasible_set_combined_and_feasible():
    _, pose, kp = _pose_and_points()
    circle = F._elbow_circle(ROBOT, pose)
    e0, e1 = circle.elbow(np.array(0.0)), circle.elbow(np.array(math.pi))
    # Each point alone blocks more than half the circle with a large required margin.
    obst = np.stack([e0, e1])
    required = 1.5 * circle.radius - SAFETY.r_max
    res = F.feasible_set(ROBOT, pose, obst, SAFETY, required=required)
    assert not res.blocked.any() and res.reason == "obstacles" and res.offending in (0, 1)
    # feasible case: arcs inside both factors, joint margin respected
    res = F.feasible_set(ROBOT, pose, (kp[1] + [0.0, 0.1, 0.0])[None], SAFETY, joint_margin=0.1)
    assert res.feasible and res.reason == "feasible" and res.offending == -1
    x = np.linspace(-math.pi, math.pi, 5001)
    inside = res.arcs.contains(x)
    assert np.all(res.clearance.contains(x)[inside] & res.joint_limits.contains(x)[inside])
    # a disjoint clearance and joint-limit set
    limits = F.joint_limit_arcs(ROBOT, pose, 2)
    assert not limits.is_full
    assert F.FeasibleResult(
        ArcSet.empty(), limits.complement(), limits, (), np.zeros(0, bool), np.zeros(0, bool),
        np.zeros(0), np.zeros(0), -1, "combined",
    ).feasible is False  # fmt: skip


def test_feasible_set_reason_combined():
    """Clearance and joint limits each non-empty but disjoint: reason "combined".

    Constructed and checked without feasible_set: a pose near A1's limit where few arm
    angles keep the joints within limits (IK, dense), with obstacle points at the elbow
    positions of exactly those angles (IK key points), so that the only clear arm angles
    are outside the limits (dense SafetyVolume margins).
    """
    q = np.array([-0.183, -1.793, -2.736, -1.608, 0.289, 1.963, 1.919])
    pose, config = ROBOT.fk(q), int(ROBOT.config(q))
    alphas = np.linspace(-math.pi, math.pi, 3601, endpoint=False)
    sol = ROBOT.ik(np.broadcast_to(pose, (alphas.size, 4, 4)), alphas, config)
    within = sol.within_limits
    assert 0 < within.sum() < alphas.size // 4  # a narrow joint-feasible range
    elbows = ROBOT.key_points(sol.q)[:, 1]
    obst = elbows[within][::10]  # every 0.5 deg of the joint-feasible range
    margins = brute_margin(pose, obst, alphas, config)
    clear = np.all(margins >= 0.0, axis=-1)
    assert clear.any() and not np.any(clear & within)  # the truth: disjoint, non-empty
    for backend in ("numba", "numpy"):
        res = F.feasible_set(ROBOT, pose, obst, SAFETY, config, backend=backend)
        assert not res.feasible and res.reason == "combined", backend
        assert res.offending == -1 and not res.blocked.any()
        assert not res.clearance.is_empty and not res.joint_limits.is_empty
        assert res.arcs.is_empty


# =========================================================================== target


def test_exact_target_rules():
    s = ArcSet([(-1.0, -0.5), (0.5, 1.0)])
    assert F.exact_target(s, 0.7, 0.8) == (0.8, True)  # preferred inside the arc
    assert F.exact_target(s, 0.7, -0.8) == (0.5, True)  # no sweeping through [-0.5, 0.5]
    t, ok = F.exact_target(s, 0.2, 3.0)  # infeasible: nearest member 0.5, then towards 3
    assert ok and t == pytest.approx(1.0)
    t, ok = F.exact_target(s, -0.2, 3.0)  # nearest member -0.5, its arc, towards 3 (wrap)
    assert ok and t == pytest.approx(-1.0)
    assert F.exact_target(ArcSet.empty(), 0.4, 0.0) == (0.4, False)
    assert F.exact_target(ArcSet.full(), 0.4, 4.0)[0] == pytest.approx(4.0 - TWO_PI)
    wrap = ArcSet([(3.0, -3.0)])
    assert F.exact_target(wrap, math.pi, -3.05)[0] == pytest.approx(-3.05)


# =========================================================================== predicted positions

#: Look-ahead motions of the predicted positions' scenes, m (scale of a 0.2 s look-ahead
#: at up to 1.5 m/s), and the share of elements given no predicted position.
PREDICTED_SHIFT = 0.3
PREDICTED_NONE = 0.25
#: Best margins on the report grid: the circle's elbow against the IK's key points.
REPORT_TOL = 1e-9


def _predicted_scene(rng, k, points=False):
    """A random pose, obstacles near its elbow and their predicted positions (some
    equal to the current ones: no predicted position)."""
    q = random_q(rng)
    obst = _random_obstacles(rng, ROBOT.key_points(q)[1], k, points)
    ahead = obst + rng.normal(size=(k, *obst.shape[1:])) * PREDICTED_SHIFT
    same = rng.random(k) < PREDICTED_NONE
    ahead[same] = obst[same]
    return q, obst, ahead


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_predicted_positions_equal_both_passed_as_elements(backend):
    # The union's certificate gives what both positions as 2K elements give: the same
    # arcs, and per element the intersection of its two positions' arcs.
    rng = np.random.default_rng(31)
    outcomes = set()
    for case in range(12 if backend == "numba" else 4):
        k = int(rng.integers(1, 6))
        q, obst, ahead = _predicted_scene(rng, k, points=case % 4 == 3)
        pose, config = ROBOT.fk(q), ROBOT.config(q)
        radius = rng.uniform(0.0, 0.05, k) if case % 3 == 1 else None
        both_r = None if radius is None else np.concatenate([radius, radius])
        required = [0.0, 0.02, -0.01][case % 3]
        kw = dict(backend=backend, tol=1e-4)
        got = F.feasible_set(ROBOT, pose, obst, SAFETY, config, 0.05, required, radius=radius,
                             predicted=ahead, **kw)  # fmt: skip
        want = F.feasible_set(ROBOT, pose, np.concatenate([obst, ahead]), SAFETY, config, 0.05,
                              required, radius=both_r, **kw)  # fmt: skip
        assert got.arcs == want.arcs and got.clearance == want.clearance
        assert got.joint_limits == want.joint_limits
        assert len(got.element_arcs) == k
        for j in range(k):
            assert got.element_arcs[j] == want.element_arcs[j].intersect(want.element_arcs[k + j])
        outcomes.add(
            "empty" if got.clearance.is_empty else "full" if got.clearance.is_full else "partial"
        )
    assert "partial" in outcomes


def test_predicted_positions_against_dense_brute_force():
    # Where the folded set says clear, both positions keep the margin (dense sampling of
    # the safety volume's margin), except within tol of a true boundary of one of them.
    rng = np.random.default_rng(32)
    alphas = np.linspace(-math.pi, math.pi, 20_001)
    for case in range(5):
        q, obst, ahead = _predicted_scene(rng, 3)
        pose, config = ROBOT.fk(q), ROBOT.config(q)
        required = [0.0, 0.02, -0.01][case % 3]
        res = F.feasible_set(ROBOT, pose, obst, SAFETY, config, 0.0, required, TOL,
                             predicted=ahead)  # fmt: skip
        margins = np.minimum(
            brute_margin(pose, obst, alphas, config), brute_margin(pose, ahead, alphas, config)
        )
        truth = np.all(margins >= required, axis=-1)
        boundary = np.any(np.abs(margins - required) < MARGIN_EPS, axis=-1)
        sep = F.element_clearance_arcs(ROBOT, pose, config, SAFETY, np.concatenate([obst, ahead]),
                                       required, TOL)  # fmt: skip
        bad = (res.clearance.contains(alphas) != truth) & ~boundary
        assert not np.any(bad & ~near_boundary(alphas, sep, TOL)), case
        for j, e in enumerate(res.element_arcs):
            bad_j = (e.contains(alphas) != (margins[:, j] >= required)) & ~boundary
            assert not np.any(bad_j & ~near_boundary(alphas, [sep[j], sep[3 + j]], TOL)), j


def test_predicted_positions_best_margin_is_over_both():
    rng = np.random.default_rng(33)
    q, obst, ahead = _predicted_scene(rng, 4)
    pose, config = ROBOT.fk(q), ROBOT.config(q)
    res = F.feasible_set(ROBOT, pose, obst, SAFETY, config, predicted=ahead)
    grid = np.linspace(-math.pi, math.pi, F._N_REPORT, endpoint=False)
    both = np.minimum(brute_margin(pose, obst, grid, config), brute_margin(pose, ahead, grid,
                                                                           config))  # fmt: skip
    np.testing.assert_allclose(res.best_margin, both.max(axis=0), atol=REPORT_TOL)
    np.testing.assert_array_equal(res.best_alpha, grid[np.argmax(both, axis=0)])


def test_predicted_positions_equal_to_current_change_nothing():
    rng = np.random.default_rng(34)
    q, obst, _ = _predicted_scene(rng, 4)
    pose, config = ROBOT.fk(q), ROBOT.config(q)
    plain = F.feasible_set(ROBOT, pose, obst, SAFETY, config)
    for backend in ("numba", "numpy"):
        same = F.feasible_set(ROBOT, pose, obst, SAFETY, config, predicted=obst.copy(),
                              backend=backend)  # fmt: skip
        assert same.arcs == plain.arcs
        assert all(a == b for a, b in zip(same.element_arcs, plain.element_arcs, strict=True))


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_predicted_positions_bad_input(backend):
    q = np.array([0.1, 0.5, -0.2, -1.2, 0.3, 0.8, 0.0])
    pose, obst = ROBOT.fk(q), np.full((2, 2, 3), 0.5)
    with pytest.raises(InputError, match=r"predicted: expected the obstacles' shape \(2, 2, 3\)"):
        F.feasible_set(ROBOT, pose, obst, SAFETY, predicted=np.zeros((3, 2, 3)), backend=backend)
    bad = obst.copy()
    bad[1, 0, 2] = math.nan
    with pytest.raises(InputError, match="predicted: expected finite coordinates"):
        F.feasible_set(ROBOT, pose, obst, SAFETY, predicted=bad, backend=backend)
    with pytest.raises(InputError, match="predicted: expected real numbers"):
        F.feasible_set(ROBOT, pose, obst, SAFETY, predicted=[["a"] * 3] * 2, backend=backend)
    # points: a (K, 3) prediction of (K, 3) obstacles
    pts = F.feasible_set(ROBOT, pose, obst[:, 0], SAFETY, predicted=obst[:, 0] + 0.1)
    assert len(pts.element_arcs) == 2


def test_compiled_best_margin_angle_is_the_python_loop(monkeypatch):
    # ExactMethod._best_margin_angle with the compiled loop and with its Python loop
    # (feasible.best_margin_angle without kernels): the same angle, bit for bit.
    from elbowroom import Avoider
    from elbowroom.control.exact import ExactMethod

    if F._kernels("auto") is None:
        pytest.skip("numba not importable: the Python loop is the only path")
    av = Avoider(ROBOT, 0.01, 5.0, SAFETY, "exact", hardware_stage=False)
    method = av._arm
    assert isinstance(method, ExactMethod)
    rng = np.random.default_rng(35)
    picked = set()
    for case in range(40):
        q = random_q(rng)
        flange = ROBOT._flange(ROBOT.fk(q))
        # (up to 32 elements: the compiled loop visits them in another order)
        segs = _random_obstacles(rng, ROBOT.key_points(q)[1], int(rng.integers(1, 33)), False)
        starts = np.sort(rng.uniform(-math.pi, math.pi, 2))
        arcs = ArcSet(
            [(starts[0], starts[0] + rng.uniform(0.05, 1.0)), (starts[1], starts[1] + 0.3)]
        )
        alpha_prev = float(rng.uniform(-math.pi, math.pi))
        got = method._best_margin_angle(flange, segs, arcs, alpha_prev)
        with monkeypatch.context() as m:
            m.setattr(F, "_kernels", lambda backend: None)
            want = method._best_margin_angle(flange, segs, arcs, alpha_prev)
        assert got == want, case
        picked.add(got == alpha_prev)
    ident = np.eye(4)
    ident[:3, 3] = [3.0, 0.0, 0.3]  # out of reach at every angle: alpha_prev is kept
    assert method._best_margin_angle(ident, segs, arcs, 0.25) == 0.25
    assert F.best_margin_angle(ROBOT.geometry, ident, 2, np.zeros(3), 0.0, segs, 0.1, 0.2) is None
    assert picked == {False}


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_clearance_within_joint_limits_cuts_joint_by_joint(backend):
    # Against the rule written out: intersect with each joint's arcs in turn where that
    # leaves something; poses beyond the limits (A4 out of range) drop that joint.
    rng = np.random.default_rng(36)
    dropped = kept = 0
    for case in range(60):
        q = rng.uniform(ROBOT.lower * 1.3, ROBOT.upper * 1.3)
        pose = ROBOT.fk(q)
        config = ROBOT.config(q)
        start = rng.uniform(-math.pi, math.pi)
        arcs = ArcSet([(start, start + rng.uniform(0.1, 5.0))])
        want = arcs
        by_joint = F.joint_limit_arcs_by_joint(ROBOT, pose, config, 0.05, backend=backend)
        for j, joint in enumerate(by_joint):
            cut = want.intersect(joint)
            if cut.is_empty:
                dropped += 1
            else:
                want, kept = cut, kept + (j == 3)
        got = F.clearance_within_joint_limits(ROBOT, pose, config, 0.05, arcs, backend=backend)
        assert got == want, case
    assert dropped > 10 and kept > 10
    with pytest.raises(InputError, match="arcs: expected an ArcSet, got list"):
        F.clearance_within_joint_limits(ROBOT, pose, config, 0.05, [(0.0, 1.0)], backend=backend)
    far = np.eye(4)
    far[:3, 3] = [3.0, 0.0, 0.3]
    with pytest.raises(UnreachableError):
        F.clearance_within_joint_limits(ROBOT, far, 2, 0.0, arcs, backend=backend)
