"""The fast step geometry (``elbowroom._kernels.fastgeom``): numba kernels vs the numpy reference.

The numpy backend *is* the reference (``avoidance.algorithm1``,
``geometry.nearest_obstacle_point``, ``SafetyVolume.query`` / ``segment_margin``,
``safety.clearance``, ``kinematics.ik_scalar`` / ``key_points``); the numba kernels
must give the same results to :data:`EXACT` (integers and flags exactly) on random
reachable poses with random obstacle sets, on every branch of Algorithm 1, and on
the degenerate inputs of the building blocks. The numba half is skipped, with the
reason, where numba is not installed.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from elbowroom import Robot, SafetyVolume
from elbowroom._kernels import fastgeom as fg
from elbowroom.control.algorithm1 import (
    AXIS_TOL,
    SOLID_FORE,
    SOLID_NONE,
    SOLID_SPHERE,
    SOLID_UPPER,
)
from elbowroom.control.algorithm1 import rotation_to_clear as ref_rotation
from elbowroom.control.avoider import Avoider
from elbowroom.errors import InputError
from elbowroom.kinematics.closed_form import ELBOW_UP, IKStatus, ik_scalar

#: Agreement of the compiled kernels with the reference: both are float64 closed forms
#: of the same formulas (operation order differs in a few sums and in numpy's SIMD
#: transcendental functions: ~1e-16 m or rad).
EXACT = 1e-12
#: Random cases of the step geometry (issue 5 asks for >= 2000).
N_RANDOM = 2000
#: Rounding of the points (m, ~10 ulp at 1 m). The clearing rotation is an angle about
#: the shoulder-wrist axis: for a point at radius r from the axis it is determined
#: to POINT_NOISE / r only (near a stretched elbow r is ~1e-5 m: ~1e-10 rad).
POINT_NOISE = 1e-15
#: An obstacle point within this angle (rad) of the arm plane, seen about the
#: shoulder-wrist axis from P_col (sin beta ~ 0: in the plane, on the link, or exactly
#: opposite), leaves the side of the clearing rotation to rounding noise (beta = atan2
#: of ~1e-17), in the reference and in the kernels alike. The random set puts points
#: there on purpose (on the links' lines); the exact tie is tested on its own below.
SIDE_TOL = 1e-12
#: An obstacle point whose projection parameter on a link is this close to 0 or 1 lies on
#: a cone's end plane to rounding, where Algorithm 1 is discontinuous (the cone applies
#: for u in [0, 1] only). The nearest-point construction puts points there exactly
#: (in exact arithmetic) whenever an obstacle segment is parallel to a link and
#: overlaps its end: the reference's decision is then rounding noise too.
END_PLANE = 1e-12
#: The minimizer of a smooth convex margin along a segment is determined only to about
#: sqrt(eps) relative (the margin there to eps), so its parameter t is compared loosely.
T_TOL = 1e-6
#: The paper step's safety radii used in directed cases, m.
R_MIN, R_MAX = 0.1, 0.2

try:
    import numba  # noqa: F401
except ImportError as exc:
    HAVE_NUMBA = False
    NO_NUMBA_REASON = f"numba half skipped: numba not importable (optional extra 'fast'): {exc}"
else:  # numba is there: a kernel module that does not import is a failure, not a skip
    fg.get_backend("numba")  # imports the kernel modules (compiles nothing yet)
    HAVE_NUMBA, NO_NUMBA_REASON = True, ""
needs_numba = pytest.mark.skipif(not HAVE_NUMBA, reason=NO_NUMBA_REASON)

ROBOT = Robot.iiwa7()
GEOM = ROBOT.geometry
#: A posture whose IK at arm angle 0 puts the shoulder, elbow and wrist exactly in the
#: plane y = 0 (checked in the tie test): obstacles there have beta == 0 exactly.
Q_PLANAR = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])


@pytest.fixture(scope="module")
def ref():
    return fg.get_backend("numpy")


@pytest.fixture(scope="module")
def nb():
    if not HAVE_NUMBA:
        pytest.skip(NO_NUMBA_REASON)
    return fg.get_backend("numba").warmup()


def assert_same(a, b, what=""):
    """Two StepGeometry (or tuples): ints/bools equal, floats/arrays within EXACT, NaN alike."""
    fields = getattr(a, "_fields", range(len(a)))
    for name, x, y in zip(fields, a, b, strict=True):
        if isinstance(x, bool | np.bool_) or isinstance(y, bool | np.bool_):
            assert bool(x) == bool(y), f"{what} {name}: {x} != {y}"
        elif isinstance(x, int | np.integer) and isinstance(y, int | np.integer):
            assert int(x) == int(y), f"{what} {name}: {x} != {y}"
        else:
            xa, ya = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
            assert xa.shape == ya.shape, f"{what} {name}: shapes {xa.shape} != {ya.shape}"
            assert np.array_equal(np.isnan(xa), np.isnan(ya)), f"{what} {name}: NaN pattern"
            assert np.array_equal(np.isinf(xa), np.isinf(ya)), f"{what} {name}: inf pattern"
            fin = np.isfinite(xa)
            err = np.max(np.abs(xa[fin] - ya[fin]), initial=0.0)
            assert err <= EXACT, f"{what} {name}: differs by {err:.3g}"
            assert np.array_equal(xa[~fin], ya[~fin], equal_nan=True), f"{what} {name}: inf sign"


def at_end_plane(g) -> bool:
    """The step's P_c projects onto an end plane of a cone to rounding (see END_PLANE)."""
    ps, pe, pw = g.points[0], g.points[1], g.points[2]
    qr = SafetyVolume(r_min=R_MIN, r_max=R_MAX).query(ps, pe, pw, g.p_c[None])
    u = np.array([qr.u1[0], qr.u2[0]])
    return bool(np.any(np.minimum(np.abs(u), np.abs(u - 1.0)) <= END_PLANE))


def _radii(g):
    """Radial parts of P_col and P_c about the shoulder-wrist axis, (2, 3)."""
    ps, pw = g.points[0], g.points[2]
    u = (pw - ps) / np.linalg.norm(pw - ps)
    return [x - ps - np.dot(x - ps, u) * u for x in (g.p_col, g.p_c)], u


def delta_tol(g) -> float:
    """EXACT, widened where delta is an angle about the axis of a point close to it."""
    if not g.imminent:
        return EXACT
    rad, _ = _radii(g)
    r = min(np.linalg.norm(rad[0]), np.linalg.norm(rad[1]))
    return EXACT + POINT_NOISE / max(r, AXIS_TOL)


def side_ambiguous(g) -> bool:
    """P_c is within SIDE_TOL of the arm plane seen from P_col (see SIDE_TOL)."""
    rad, u = _radii(g)
    scale = np.linalg.norm(rad[0]) * np.linalg.norm(rad[1])
    return bool(abs(np.dot(np.cross(rad[0], rad[1]), u)) <= SIDE_TOL * scale)


def nearest_ambiguous(g, segs) -> bool:
    """Two obstacle points at different places are nearest to the links within EXACT."""
    from elbowroom.safety.geometry import segment_segment

    if segs.shape[0] == 0:
        return False
    ps, pe, pw = g.points[0], g.points[1], g.points[2]
    starts, ends = np.stack([ps, pe]), np.stack([pe, pw])
    pairs = segment_segment(segs[:, None, 0], segs[:, None, 1], starts, ends)
    d = pairs.distance.reshape(-1)
    c_p = pairs.c_p.reshape(-1, 3)
    close = d <= d.min() + EXACT
    return bool(np.any(np.linalg.norm(c_p[close] - c_p[np.argmin(d)], axis=-1) > EXACT))


def posture(backend, pose, alpha=0.0, config=ELBOW_UP):
    q, status = backend.ik(GEOM, pose, alpha, config)
    return q, status, backend.key_points(GEOM, q)


def point(p) -> np.ndarray:
    """A point obstacle as a zero-length segment, shape (1, 2, 3)."""
    p = np.asarray(p, dtype=float)
    return np.stack([p, p])[None]


# --------------------------------------------------------------------------- random cases


def _unit(rng, n=None):
    v = rng.normal(size=(3,) if n is None else (n, 3))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _random_segment(rng, ps, pe, pw, kind):
    """One obstacle segment (2, 3) of the given kind near the arm's links."""
    link = rng.integers(2)
    a0, a1 = (ps, pe) if link == 0 else (pe, pw)
    on_link = a0 + rng.uniform(-0.2, 1.2) * (a1 - a0)
    if kind == 0:  # generic, near a link
        a = on_link + rng.uniform(0.0, 0.35) * _unit(rng)
        return np.stack([a, a + rng.uniform(0.0, 0.6) * _unit(rng)])
    if kind == 1:  # zero-length (a point)
        a = on_link + rng.uniform(0.0, 0.3) * _unit(rng)
        return np.stack([a, a])
    if kind == 2:  # parallel to a link, offset normal to it
        d = a1 - a0
        n = np.cross(d, _unit(rng))
        a = on_link + rng.uniform(0.0, 0.3) * n / np.linalg.norm(n)
        return np.stack([a, a + rng.uniform(-1.0, 1.0) * d])
    if kind == 3:  # near the elbow
        a = pe + rng.uniform(0.0, 0.25) * _unit(rng)
        return np.stack([a, a + rng.uniform(0.0, 0.3) * _unit(rng)])
    if kind == 4:  # far away
        a = pe + rng.uniform(2.0, 5.0) * _unit(rng)
        return np.stack([a, a + rng.uniform(0.0, 1.0) * _unit(rng)])
    if kind == 5:  # outside the elbow's bend: only the elbow sphere applies
        e1, e2 = pe - ps, pw - pe
        out = e1 / np.linalg.norm(e1) - e2 / np.linalg.norm(e2)
        a = pe + rng.uniform(0.02, 0.3) * (out / np.linalg.norm(out) + 0.3 * _unit(rng))
        return np.stack([a, a + rng.uniform(0.0, 0.05) * _unit(rng)])
    # kind 6: on the shoulder-wrist axis or on a link's line (zero distance)
    if rng.integers(2):
        a = ps + rng.uniform(0.1, 0.9) * (pw - ps)
    else:
        a = on_link
    return np.stack([a, a + rng.uniform(0.0, 0.2) * _unit(rng)])


#: How often each kind of _random_segment is drawn: the degenerate kind 6 (touching a
#: link or on its line) is the nearest whenever present, so it is kept rare.
KIND_WEIGHTS = (0.24, 0.15, 0.15, 0.15, 0.1, 0.16, 0.05)


def random_cases(n, seed):
    """(geom, pose, alpha, config, segs, r_min, r_max, side_hint) tuples, reachable poses."""
    rng = np.random.default_rng(seed)
    ref_be = fg.get_backend("numpy")
    q = rng.uniform(ROBOT.lower * 0.95, ROBOT.upper * 0.95, size=(n, 7))
    poses = ROBOT.fk(q)
    cases = []
    for i in range(n):
        alpha = float(rng.uniform(-math.pi, math.pi)) if rng.random() < 0.7 else 0.0
        config = int(rng.integers(8))
        _, status, pts = posture(ref_be, poses[i], alpha, config)
        k = int(rng.integers(9))  # K = 0..8
        if status == IKStatus.UNREACHABLE or k == 0:
            segs = np.empty((0, 2, 3))
        else:
            kinds = rng.choice(7, size=k, p=KIND_WEIGHTS)
            segs = np.stack([_random_segment(rng, *pts[:3], kd) for kd in kinds])
        r_min = float(rng.choice([0.0, rng.uniform(0.0, 0.15)]))
        r_max = float(rng.choice([r_min, r_min + rng.uniform(0.01, 0.25)])) or 0.05
        side = float(rng.choice([-1.0, 1.0]))
        cases.append((GEOM, poses[i], alpha, config, segs, r_min, r_max, side))
    return cases


@pytest.fixture(scope="module")
def cases():
    return random_cases(N_RANDOM, seed=5)


@needs_numba
def test_step_geometry_matches_reference_on_random_cases(ref, nb, cases):
    solids = {SOLID_NONE: 0, SOLID_UPPER: 0, SOLID_FORE: 0, SOLID_SPHERE: 0}
    unclearable = 0
    in_plane = on_plane = ambiguous = 0
    for i, args in enumerate(cases):
        a = ref.paper_step_geometry(*args)
        b = nb.paper_step_geometry(*args)
        if a.status != IKStatus.UNREACHABLE and nearest_ambiguous(a, args[4]):
            # Two different obstacle points are nearest to rounding (e.g. two segments
            # touching the links): which one is P_c is rounding noise.
            ambiguous += 1
            assert_same(a[:3], b[:3], f"case {i}")
            assert abs(a.nearest_distance - b.nearest_distance) <= EXACT, f"case {i}"
            continue
        if a.status != IKStatus.UNREACHABLE and args[4].shape[0] and at_end_plane(a):
            # Algorithm 1 jumps there and the reference's own decision is rounding: only
            # the posture and the nearest point must agree.
            on_plane += 1
            assert_same(a[:6], b[:6], f"case {i}")
            continue
        tol = delta_tol(a)
        if a.imminent and side_ambiguous(a):
            # P_c in the arm plane to rounding (or on the link): the side (and the tie
            # flag) is rounding noise in both; the size of the rotation is not.
            in_plane += 1
            assert abs(abs(a.delta) - abs(b.delta)) <= tol, f"case {i}"
            a, b = (g._replace(side=0.0, tie=False) for g in (a, b))
        else:
            assert abs(a.delta - b.delta) <= tol, f"case {i}: delta {a.delta} {b.delta}"
        assert_same(a._replace(delta=0.0), b._replace(delta=0.0), f"case {i}")
        solids[a.solid] += 1
        unclearable += a.imminent and not a.clearable
    # The random set exercises every solid and the unclearable branch many times.
    assert min(solids.values()) >= 100, solids
    assert unclearable >= 20
    # The rounding-dependent cases above are few (each asserted on what is defined).
    assert max(in_plane, on_plane, ambiguous) <= N_RANDOM // 10, (in_plane, on_plane, ambiguous)
    print(
        f"solids {solids}, unclearable {unclearable}, rounding-dependent: in plane"
        f" {in_plane}, on an end plane {on_plane}, nearest ambiguous {ambiguous}"
    )


@needs_numba
def test_margins_match_reference_on_random_cases(ref, nb, cases):
    rng = np.random.default_rng(6)
    violated = 0
    for i, (geom, pose, alpha, config, segs, r_min, r_max, _) in enumerate(cases):
        q, status = ref.ik(geom, pose, alpha + rng.normal(0.0, 0.3), config)
        if status == IKStatus.UNREACHABLE:
            continue
        a = ref.margins(geom, q, segs, r_min, r_max)
        b = nb.margins(geom, q, segs, r_min, r_max)
        assert_same(a, b, f"case {i}")
        violated += a[0] < 0.0
    assert violated >= 200


@needs_numba
def test_link_margin_below_is_the_margin_below_its_floor(ref, cases):
    """The pruned smallest margin: bit for bit where below the floor, else >= the floor.

    The floors sit at the true margin, just above and below it, and far from it, so an
    element whose lower bound wrongly exceeded its margin would be skipped and show.
    """
    from elbowroom._kernels import fastgeom_numba as kern

    rng = np.random.default_rng(16)
    below = pruned = 0
    for i, (geom, pose, alpha, config, segs, r_min, r_max, _) in enumerate(cases):
        q, status = ref.ik(geom, pose, alpha + rng.normal(0.0, 0.3), config)
        if status == IKStatus.UNREACHABLE:
            continue
        pts = kern.key_points(geom, q)
        radius = rng.uniform(0.0, 0.1, segs.shape[0]) * rng.integers(0, 2)
        want = kern.link_margins(pts, segs, radius, r_min, r_max)[0]
        for offset in (-0.05, -1e-12, 0.0, 1e-12, 0.05, math.inf):
            floor = want + offset if math.isfinite(want) else offset
            got = kern.link_margin_below(pts, segs, radius, r_min, r_max, floor)
            if want < floor:
                below += 1
                assert got == want, f"case {i}, floor {floor}: {got} != {want}"
            else:
                pruned += got != want
                assert got >= floor, f"case {i}, floor {floor}: {got} < {floor}"
    empty = np.empty((0, 2, 3))
    assert kern.link_margin_below(pts, empty, np.empty(0), R_MIN, R_MAX, 0.0) == math.inf
    assert below >= 3000 and pruned >= 50, (below, pruned)


@needs_numba
def test_ik_and_key_points_match_reference(ref, nb, cases):
    for i, (geom, pose, alpha, config, *_) in enumerate(cases[:500]):
        qa, sa = ref.ik(geom, pose, alpha, config)
        qb, sb = nb.ik(geom, pose[:3], alpha, config)  # (3, 4) rows accepted too
        assert sa == sb and isinstance(sb, int), f"case {i}"
        assert_same((qa, ref.key_points(geom, qa)), (qb, nb.key_points(geom, qb)), f"case {i}")


# --------------------------------------------------------------------------- directed cases


def _pose_planar():
    return ROBOT.fk(Q_PLANAR)


def _directed(ref_be):
    """Named (args, expectation) pairs, one per branch of Algorithm 1 and of the step."""
    pose = _pose_planar()
    _, _, pts = posture(ref_be, pose)
    ps, pe, pw = pts[0], pts[1], pts[2]
    e1, e2 = pe - ps, pw - pe
    u1, u2 = e1 / np.linalg.norm(e1), e2 / np.linalg.norm(e2)
    normal = np.array([0.0, 1.0, 0.0])  # normal to the arm plane y = 0
    outward = (u1 - u2) / np.linalg.norm(u1 - u2)  # outside of the elbow's bend
    in1 = np.cross(normal, u1)  # in-plane normals to the links, on the elbow's side
    in1 = in1 if np.dot(in1, pe - 0.5 * (ps + pw)) > 0 else -in1
    in2 = np.cross(normal, u2)
    in2 = in2 if np.dot(in2, pe - 0.5 * (ps + pw)) > 0 else -in2
    far = np.array([[[3.0, 3.0, 3.0], [3.5, 3.0, 3.0]]])

    def args(segs, r_min=R_MIN, r_max=R_MAX, side=1.0, pose_=pose):
        return (GEOM, pose_, 0.0, ELBOW_UP, segs, r_min, r_max, side)

    off = 0.05 * normal  # out of the arm plane: no tie
    return {
        "no obstacle": (args(np.empty((0, 2, 3))), dict(solid=SOLID_NONE, nearest_index=-1)),
        "far obstacle": (args(far), dict(solid=SOLID_NONE, nearest_index=0)),
        "upper cone": (args(point(ps + 0.5 * e1 + off)), dict(solid=SOLID_UPPER)),
        "forearm cone": (args(point(pe + 0.5 * e2 + off)), dict(solid=SOLID_FORE)),
        "elbow sphere": (args(point(pe + 0.15 * outward)), dict(solid=SOLID_SPHERE)),
        # Inside the bend: both cones and the sphere violated; the smallest measured
        # distance decides (d_a <= d_b always, so the sphere never wins there).
        "three solids, forearm nearest": (
            args(point(pe + 0.08 * u2 - 0.04 * u1 + 0.01 * normal)),
            dict(solid=SOLID_FORE),
        ),
        "three solids, upper arm nearest": (
            args(point(pe + 0.04 * u2 - 0.08 * u1 + 0.01 * normal)),
            dict(solid=SOLID_UPPER),
        ),
        "duplicate segments, first wins": (
            args(np.concatenate([far, point(pe + 0.15 * outward), point(pe + 0.15 * outward)])),
            dict(solid=SOLID_SPHERE, nearest_index=1),
        ),
        "nearest of several segments": (
            args(np.concatenate([far, point(ps + 0.5 * e1 + off), point(ps + 0.5 * e1 + 2 * off)])),
            dict(solid=SOLID_UPPER, nearest_index=1),
        ),
        "unclearable near the shoulder": (
            args(point(ps + 0.05 * e1 + 0.02 * normal), r_min=0.3, r_max=0.3),
            dict(solid=SOLID_UPPER, clearable=False),
        ),
        "on the shoulder-wrist axis": (
            args(point(ps + 0.5 * (pw - ps)), r_min=0.3, r_max=0.4),
            dict(clearable=False, delta=0.0),
        ),
        "tie, side +1": (
            args(point(ps + 0.5 * e1 + 0.05 * in1), side=1.0),
            dict(solid=SOLID_UPPER, tie=True, side=1.0),
        ),
        "tie, side -1": (
            args(point(ps + 0.5 * e1 + 0.05 * in1), side=-1.0),
            dict(solid=SOLID_UPPER, tie=True, side=-1.0),
        ),
        "unreachable pose": (
            args(far, pose_=np.array([[1.0, 0, 0, 3.0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])),
            dict(status=int(IKStatus.UNREACHABLE), solid=SOLID_NONE, clearable=False),
        ),
    }


def _check_expectation(g, expect, name):
    for key, want in expect.items():
        assert getattr(g, key) == want, f"{name}: {key} = {getattr(g, key)}, expected {want}"


@pytest.mark.parametrize("name", list(_directed(fg.get_backend("numpy"))))
def test_directed_branches_reference(ref, name):
    args, expect = _directed(ref)[name]
    g = ref.paper_step_geometry(*args)
    _check_expectation(g, expect, name)
    if g.status == IKStatus.UNREACHABLE:
        assert np.isnan(g.q).all() and np.isnan(g.p_c).all() and not g.imminent
        assert g.side == args[-1] and g.delta == 0.0 and g.d_mc == 0.0
    elif g.imminent:
        # d_mc is the violated solid's allowed distance (the sphere's is r_max).
        r_min, r_max = args[5], args[6]
        assert g.d_mc > g.distance or not g.clearable
        if g.solid == SOLID_SPHERE:
            assert g.d_mc == r_max
        assert r_min - EXACT <= g.d_mc <= r_max + EXACT
    else:
        assert g.delta == 0.0 and g.d_mc == 0.0 and g.clearable and not g.tie


@needs_numba
@pytest.mark.parametrize("name", list(_directed(fg.get_backend("numpy"))))
def test_directed_branches_numba(ref, nb, name):
    args, expect = _directed(ref)[name]
    g = nb.paper_step_geometry(*args)
    _check_expectation(g, expect, name)
    assert_same(ref.paper_step_geometry(*args), g, name)


def test_tie_case_is_exactly_in_the_arm_plane(ref):
    _, status, pts = posture(ref, _pose_planar())
    assert status == IKStatus.OK
    assert np.all(pts[:3, 1] == 0.0), "precondition: key points exactly in y = 0"


def test_tie_sides_rotate_opposite_ways(ref):
    d = _directed(ref)
    plus = ref.paper_step_geometry(*d["tie, side +1"][0])
    minus = ref.paper_step_geometry(*d["tie, side -1"][0])
    assert plus.delta == -minus.delta != 0.0


def test_sphere_clears_to_its_radius(ref):
    """The sphere's allowed distance is r_max (erratum), and delta reaches it exactly."""
    args, _ = _directed(ref)["elbow sphere"]
    g = ref.paper_step_geometry(*args)
    _, _, pts = posture(ref, args[1], g.delta)
    assert g.d_mc == R_MAX
    assert abs(np.linalg.norm(pts[1] - g.p_c) - R_MAX) <= EXACT


# --------------------------------------------------------------------------- building blocks


@needs_numba
def test_ik_degenerate_statuses(ref, nb):
    rng = np.random.default_rng(7)
    poses = {
        IKStatus.ELBOW_SINGULAR: [0.3, 0.5, 0.2, 0.0, 0.1, 0.7, 0.0],
        IKStatus.REFERENCE_UNDEFINED: [0.0, -0.6, 0.0, -1.2, 0.0, 0.8, 0.0],
        IKStatus.SHOULDER_SINGULAR: [0.3, 0.0, 0.2, -1.0, 0.1, 0.7, 0.0],
        IKStatus.WRIST_SINGULAR: [0.3, 0.5, 0.2, -1.0, 0.1, 0.0, 0.3],
    }
    seen = set()
    for q in poses.values():
        pose = ROBOT.fk(np.array(q))
        for alpha in [0.0, *rng.uniform(-math.pi, math.pi, 3)]:
            for config in range(8):
                qa, sa = ref.ik(GEOM, pose, alpha, config)
                qb, sb = nb.ik(GEOM, pose, alpha, config)
                assert sa == sb
                assert_same((qa,), (qb,))
                seen.add(sa)
    unreachable = np.eye(4)
    unreachable[2, 3] = 3.0
    qb, sb = nb.ik(GEOM, unreachable, 0.0, ELBOW_UP)
    assert sb == IKStatus.UNREACHABLE and np.isnan(qb).all()
    assert ik_scalar(GEOM, unreachable.tolist(), 0.0, ELBOW_UP)[1] == sb
    assert {IKStatus.ELBOW_SINGULAR, IKStatus.REFERENCE_UNDEFINED} <= seen


@needs_numba
def test_rotation_to_clear_kernel(nb):
    """Random points plus the branches unreachable from a step: already clear, on axis."""
    from elbowroom._kernels import fastgeom_numba as kern

    rng = np.random.default_rng(8)
    ps, pw = np.zeros(3), np.array([0.2, 0.1, 0.6])
    on_axis = 0.4 * pw
    branches = {"clear": 0, "unclearable": 0, "on_axis": 0}
    for i in range(600):
        p_col = rng.normal(0.0, 0.3, 3) if i % 50 else on_axis
        p_c = rng.normal(0.0, 0.3, 3) if i % 70 else on_axis
        req = rng.uniform(0.0, 0.8)
        side = float(rng.choice([-1.0, 1.0]))
        want = [np.asarray(x).item() for x in ref_rotation(p_col, p_c, ps, pw, req, side)]
        got = kern.rotation_to_clear(p_col, p_c, ps, pw, req, side)
        assert_same(tuple(want), tuple(got), f"item {i}")
        branches["clear"] += want[0] == 0.0 and want[2]
        branches["unclearable"] += not want[2]
        branches["on_axis"] += not want[2] and want[0] == 0.0
    assert min(branches.values()) >= 5, branches


@needs_numba
def test_segment_margin_kernel_components(nb):
    """Each solid's minimum, the solid and t, against SafetyVolume.segment_margin."""
    from elbowroom._kernels import fastgeom_numba as kern

    rng = np.random.default_rng(9)
    vol = SafetyVolume(r_min=R_MIN, r_max=R_MAX)
    ps, pe, pw = np.array([0, 0, 0.34]), np.array([0.1, 0.05, 0.72]), np.array([0.45, 0.0, 0.6])
    kinds = rng.choice(7, size=800, p=KIND_WEIGHTS)
    segs = np.stack([_random_segment(rng, ps, pe, pw, k) for k in kinds])
    # End-plane cases: segments ending on the shoulder / elbow / wrist planes.
    segs[:10, 1] = ps + rng.normal(0, 0.05, (10, 3)) * [1, 1, 0]
    segs[10:20, 0] = pe
    ref_m = vol.segment_margin(ps, pe, pw, segs)
    decided = 0
    for k in range(segs.shape[0]):
        margin, solid, t, *parts = kern.segment_margin(
            ps, pe, pw, segs[k, 0], segs[k, 1], R_MIN, R_MAX
        )
        want = (ref_m.margin[k], ref_m.margin_upper[k], ref_m.margin_fore[k],
                ref_m.margin_sphere[k])  # fmt: skip
        assert_same(want, (margin, *parts), f"segment {k}")
        others = np.delete(np.array(want[1:]), ref_m.solid[k])
        if np.all(others > ref_m.margin[k] + EXACT):
            # The solid is decided (at the elbow planes a cone and the sphere tie).
            decided += 1
            assert solid == ref_m.solid[k], f"segment {k}"
            assert abs(t - ref_m.t[k]) <= T_TOL, f"segment {k}: t {t} vs {ref_m.t[k]}"
    assert decided >= 600


@needs_numba
def test_margins_no_obstacle_and_key_points_nan(ref, nb):
    q = np.zeros(7)
    assert nb.margins(GEOM, q, np.empty((0, 2, 3)), R_MIN, R_MAX) == (math.inf, math.inf)
    assert ref.margins(GEOM, q, np.empty((0, 2, 3)), R_MIN, R_MAX) == (math.inf, math.inf)
    nan_q = np.full(7, np.nan)
    assert np.isnan(nb.key_points(GEOM, nan_q)).all()
    assert np.isnan(ref.key_points(GEOM, nan_q)).all()


@needs_numba
def test_kernel_constants_are_the_references_own():
    """Imported, not copied: the kernels freeze the reference modules' objects."""
    from elbowroom._kernels import fastgeom_numba as kern
    from elbowroom.control import algorithm1 as avoidance
    from elbowroom.kinematics import _ik_core
    from elbowroom.safety import geometry
    from elbowroom.safety import volume as safety

    assert kern.ZERO_LENGTH_SQ is geometry.ZERO_LENGTH_SQ
    assert kern.PARALLEL_SIN_SQ is geometry.PARALLEL_SIN_SQ
    assert kern.DEN_TINY is safety._DEN_TINY
    assert kern.U_SLACK is safety._U_SLACK
    assert kern.AXIS_TOL is avoidance.AXIS_TOL
    assert kern.UNREACHABLE == IKStatus.UNREACHABLE == _ik_core.UNREACHABLE
    assert (kern.SOLID_NONE, kern.SOLID_UPPER, kern.SOLID_FORE, kern.SOLID_SPHERE) == (
        SOLID_NONE, SOLID_UPPER, SOLID_FORE, SOLID_SPHERE,
    )  # fmt: skip


# --------------------------------------------------------------------------- the hooked step


def hooked_paper_run(backend, sc):
    """The paper step rebuilt from a backend (the hook proposed for Avoider.step)."""
    from elbowroom.control.filter import CriticallyDampedFilter

    flt = CriticallyDampedFilter(sc.pole, sc.dt, sc.preferred)
    side = 1.0
    out = []
    r_min, r_max = sc.safety.r_min, sc.safety.r_max
    for pose, segs in zip(sc.poses, sc.obstacles, strict=True):
        g = backend.paper_step_geometry(GEOM, pose, sc.preferred, sc.config, segs, r_min, r_max,
                                        side)  # fmt: skip
        if g.imminent:
            side = g.side
        alpha_c = sc.preferred + g.delta
        alpha_f = flt.step(alpha_c)
        q, _ = backend.ik(GEOM, pose, alpha_f, sc.config)
        margin, clear = backend.margins(GEOM, q, segs, r_min, r_max)
        out.append((alpha_c, alpha_f, q, g.d_mc, g.p_c, g.solid, margin, clear))
    return out


@pytest.mark.parametrize("name", ["numpy", pytest.param("numba", marks=needs_numba)])
def test_hooked_step_reproduces_the_avoider(name):
    from elbowroom.experiments.scenarios import paper_experiment

    sc = paper_experiment(n_samples=300)
    assert sc.robot.geometry == GEOM and sc.robot.tool is None
    av = Avoider(sc.robot, sc.dt, sc.pole, sc.safety, "paper", preferred=sc.preferred,
                hardware_stage=False,
                 config=sc.config, speed_guard=False)  # fmt: skip
    hooked = hooked_paper_run(fg.get_backend(name), sc)
    imminent = 0
    for i, (pose, segs) in enumerate(zip(sc.poses, sc.obstacles, strict=True)):
        res = av.step(pose, segs)
        alpha_c, alpha_f, q, d_mc, p_c, solid, margin, clear = hooked[i]
        assert_same(
            (res.alpha_c, res.alpha_f, res.q, res.d_mc, res.p_c, res.solid, res.margin,
             res.clearance),
            (alpha_c, alpha_f, q, d_mc, p_c, solid, margin, clear), f"step {i}",
        )  # fmt: skip
        imminent += res.imminent
    assert imminent >= 10


# --------------------------------------------------------------------------- dispatch


def test_get_backend_names_and_errors():
    assert fg.get_backend("numpy").name == "numpy"
    assert fg.get_backend("auto").name == ("numba" if HAVE_NUMBA else "numpy")
    assert fg.get_backend("numpy") is fg.get_backend("numpy")
    with pytest.raises(InputError, match=r"^name: expected one of .*got 'cuda'"):
        fg.get_backend("cuda")
    with pytest.raises(InputError, match=r"^name: expected one of .*got \['numba'\]"):
        fg.get_backend(["numba"])


def test_missing_numba_falls_back_to_numpy(monkeypatch):
    import elbowroom._kernels

    failed = (None, ImportError("No module named 'numba'"))
    monkeypatch.setitem(elbowroom._kernels._LOADED, "fastgeom_numba", failed)
    fg._build.cache_clear()
    try:
        with pytest.raises(ImportError, match=r"^name: 'numba' needs numba, a dependency"):
            fg.get_backend("numba")
        assert fg.get_backend("auto").name == "numpy"
    finally:
        fg._build.cache_clear()


def test_import_elbowroom_does_not_import_numba():
    code = (
        "import sys, elbowroom, elbowroom._kernels.fastgeom as f; "
        "f.get_backend('numpy'); assert 'numba' not in sys.modules, 'numba imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_warmup_returns_the_backend(ref):
    assert ref.warmup() is ref
