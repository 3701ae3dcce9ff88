"""The exact step's fast paths give their references' results bit for bit (seeded).

- the speed guard's compiled IK and batched scan against its plain-float path;
- the preview recursion's outward successor search and in-range wrap against the numpy
  reference (``_viable_first_numpy``) and the reference's modulo;
- the preview's IK grid on the compiled core against the numpy batch;
- the feasible set's cached tightened joint limits against ``lower + margin``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from elbowroom import Robot
from elbowroom.control.filter import CriticallyDampedFilter
from elbowroom.control.speed_guard import SPEED_SEARCH, SPEED_SEARCH_POINTS, SpeedGuard
from elbowroom.kinematics import closed_form as _k

ROBOT = Robot.iiwa7()

#: The numpy version of the IK core agrees with the plain-float one to rounding, rad
#: (tests/test_kernels.py).
NUMPY_CORE_ROUNDING = 1e-12
#: Arm-angle offsets (rad) of the requested command from the held one in the guard cases.
REQUEST_OFFSETS = (0.0, 0.004, -0.03, 0.2)


def _guard_case(q2: float, shift: float, wrap: bool = False):
    """A shoulder-singular configuration (q2 small), a slightly moved next pose (holding
    alpha is too fast there, so the guard's anchor search runs) and the last command:
    with ``wrap`` its q7 is a turn away, so every candidate unwraps a turn."""
    q0 = np.array([0.3, q2, 0.4, -1.2, 0.3, 0.8, 0.0])
    pose1 = ROBOT.fk(q0)
    pose1[:3, 3] += [shift, 0.5 * shift, 0.0]
    last = q0.copy()
    if wrap:
        last[6] -= 2.0 * math.pi
    return last, pose1, float(ROBOT.arm_angle(q0)), int(ROBOT.config(q0))


def _guards(dt: float, cfg: int, last):
    fast = SpeedGuard(ROBOT, dt, cfg)
    plain = SpeedGuard(ROBOT, dt, cfg)
    plain._fastik = None  # the plain-float IK core
    fast.last_q = plain.last_q = np.asarray(last, dtype=float)
    return fast, plain


@pytest.mark.parametrize("q2", [0.01, 0.05, 0.3])
@pytest.mark.parametrize("wrap", [False, True])
def test_speed_guard_scan_equals_the_plain_float_scores(q2, wrap):
    pytest.importorskip("numba")
    q0, pose1, a0, cfg = _guard_case(q2, 0.002, wrap)
    fast, plain = _guards(0.01, cfg, q0)
    rows = ROBOT._flange(pose1).tolist()
    limit = (ROBOT.max_speed * 0.01).tolist()
    last = q0.tolist()

    def excess(qq):
        qq = plain.continuous(qq)
        return max(abs(a - b) / v for a, b, v in zip(qq.tolist(), last, limit, strict=True))

    h = SPEED_SEARCH / SPEED_SEARCH_POINTS
    cands = [a0 + h * k for k in range(-SPEED_SEARCH_POINTS, SPEED_SEARCH_POINTS + 1)]
    got = fast._scan(fast._ik_function(rows), cands, excess)
    ref = plain._scan(plain._ik_function(rows), cands, excess)
    assert got == ref  # floats compared exactly (inf where unreachable)
    if wrap:  # the construction: the general (unwrapping) excess path is exercised
        q_a, _ = _k.ik_scalar(ROBOT.geometry, rows, a0, cfg)
        assert abs(q_a[6] - q0[6]) > math.pi  # q0 is the last command here


def test_speed_guard_scan_of_an_unreachable_pose_is_all_inf():
    pytest.importorskip("numba")
    fast, _ = _guards(0.01, 2, np.zeros(7))
    far = np.eye(4)
    far[:3, 3] = [3.0, 0.0, 0.5]  # beyond the arm's reach
    scores = fast._scan(fast._ik_function(far.tolist()), [0.0, 0.5, -1.0], lambda q: 0.0)
    assert scores == [math.inf] * 3


@pytest.mark.parametrize("q2", [0.01, 0.02, 0.05])
@pytest.mark.parametrize("offset", REQUEST_OFFSETS)
@pytest.mark.parametrize("wrap", [False, True])
def test_speed_guard_limit_compiled_equals_plain_float(q2, offset, wrap):
    """The whole limit (anchor scan, golden section, bisection): the same arm angle,
    joints, status and filter output with the compiled IK as with the plain-float one."""
    pytest.importorskip("numba")
    q0, pose1, a0, cfg = _guard_case(q2, 0.002, wrap)
    rows = ROBOT._flange(pose1).tolist()
    for dt in (0.002, 0.01, 0.05):
        fast, plain = _guards(dt, cfg, q0)
        alpha_f = a0 + offset
        q, st = _k.ik_scalar(ROBOT.geometry, rows, alpha_f, cfg)
        outs = []
        for guard in (fast, plain):
            filt = CriticallyDampedFilter(1.0, dt, a0)
            res = guard.limit(filt, rows, a0, alpha_f, guard.continuous(np.asarray(q)), st)
            outs.append((res, filt.state))
        (ra, fa), (rb, fb) = outs
        assert ra[0] == rb[0] and ra[2] == rb[2] and ra[3] == rb[3]
        assert np.array_equal(ra[1], rb[1], equal_nan=True)
        assert fa == fb


def test_speed_guard_limit_runs_its_search_in_these_cases():
    """The construction of the cases above: holding alpha is too fast for the next pose
    (so the anchor scan runs), and the guard limits the step."""
    q0, pose1, a0, cfg = _guard_case(0.01, 0.002)
    rows = ROBOT._flange(pose1).tolist()
    fast, _ = _guards(0.01, cfg, q0)
    q_hold, _ = _k.ik_scalar(ROBOT.geometry, rows, a0, cfg)
    step = np.abs(np.asarray(q_hold) - q0) / (ROBOT.max_speed * 0.01)
    assert step.max() > 1.0
    q, st = _k.ik_scalar(ROBOT.geometry, rows, a0, cfg)
    res = fast.limit(CriticallyDampedFilter(1.0, 0.01, a0), rows, a0, a0, np.asarray(q), st)
    assert res[3] is True


# --------------------------------------------------------------------------- preview


#: Values where the wrap's in-range shortcut meets the modulo: the ends of [-pi, pi),
#: rounding next to them, turns, and non-finite values.
WRAP_EDGES = [
    0.0, -0.0, 1e-17, -1e-17, math.pi, -math.pi, np.nextafter(math.pi, 0.0),
    np.nextafter(-math.pi, 0.0), np.nextafter(math.pi, 4.0), np.nextafter(-math.pi, -4.0),
    2.0 * math.pi, -2.0 * math.pi, 3.0 * math.pi, 7.5, -7.5, 1e6, -1e6, math.inf,
    -math.inf, math.nan,
]  # fmt: skip


def test_in_range_wrap_equals_the_modulo_bitwise():
    pytest.importorskip("numba")
    from elbowroom._kernels.fastdp import _wrapped

    two_pi = 2.0 * math.pi
    rng = np.random.default_rng(5)
    values = [*WRAP_EDGES, *rng.uniform(-10.0, 10.0, 2000).tolist()]
    for x in values:
        ref = (x + math.pi) % two_pi - math.pi
        got = _wrapped(x, two_pi)
        assert (math.isnan(ref) and math.isnan(got)) or got == ref, x
        assert math.isnan(ref) or math.copysign(1.0, got) == math.copysign(1.0, ref), x


def _smooth_grid(rng, h, g, wrap_joint=None):
    """Joint grids continuous in the arm angle (as the IK's are), some near +-pi."""
    alphas = np.linspace(-0.6, 0.6, g)
    base = rng.uniform(-2.5, 2.5, (1, 1, 7)) + np.cumsum(rng.normal(0, 0.02, (h, 1, 7)), axis=0)
    slope = rng.uniform(-3.0, 3.0, (1, 1, 7)) + np.cumsum(rng.normal(0, 0.1, (h, 1, 7)), axis=0)
    qg = base + slope * alphas[None, :, None]
    if wrap_joint is not None:  # one joint crossing +-pi between grid angles
        qg[..., wrap_joint] = (qg[..., wrap_joint] - qg[0, 0, wrap_joint] + math.pi + 1.0) % (
            2.0 * math.pi
        ) - math.pi
    return qg


@pytest.mark.parametrize("wrap_joint", [None, 0, 6])
def test_preview_recursion_equals_the_numpy_reference_on_smooth_grids(wrap_joint):
    """The outward search's order does not change the answer: the exact method's grid
    size (61 angles) and joints continuous in the arm angle, where reachable successors
    sit next to each angle, with invalid angles and limits that make the answer mixed."""
    pytest.importorskip("numba")
    from elbowroom._kernels.fastdp import viable_first
    from elbowroom.control import preview as avoidance

    rng = np.random.default_rng(11 if wrap_joint is None else 12 + wrap_joint)
    mixed = 0
    for _ in range(40):
        h, g = int(rng.integers(2, 12)), 61
        qg = _smooth_grid(rng, h, g, wrap_joint)
        valid = rng.random((h, g)) < 0.95
        step_lim = rng.uniform(0.01, 0.2, 7)
        q_last = qg[0, int(rng.integers(g))] + rng.normal(0.0, 0.02, 7)
        first_lim = rng.uniform(0.01, 0.1, 7)
        ref = avoidance._viable_first_numpy(qg, valid, step_lim, q_last, first_lim)
        got = viable_first(qg, valid, step_lim, q_last, first_lim)
        assert np.array_equal(got, ref)
        mixed += bool(ref.any() and not ref.all())
    assert mixed >= 5  # the cases are not all trivially empty or full


def test_preview_ik_grid_compiled_equals_the_batch_ik(monkeypatch):
    """Bit for bit the broadcast ik_vectorized call it replaces (which runs the compiled
    loop when numba is there); without numba, the numpy batch (to rounding)."""
    pytest.importorskip("numba")
    import elbowroom._kernels as kernels
    from elbowroom.control import preview as avoidance

    rng = np.random.default_rng(9)
    q = rng.uniform(ROBOT.lower * 0.9, ROBOT.upper * 0.9, (6, 7))
    flanges = ROBOT.fk(q)
    flanges[2, :3, 3] = [3.0, 0.0, 0.5]  # one unreachable pose
    alphas = np.linspace(-0.6, 0.6, 61) + 0.3
    qc, sc = avoidance._grid_ik(ROBOT.geometry, flanges, alphas, 2)
    qv, sv = _k.ik_vectorized(ROBOT.geometry, flanges[:, None], alphas[None, :], np.full(1, 2))
    assert qc.shape == qv.shape == (6, 61, 7) and sc.shape == sv.shape == (6, 61)
    assert np.array_equal(sc, sv) and np.array_equal(qc, qv, equal_nan=True)
    assert np.all(sc[2] == _k.IKStatus.UNREACHABLE)
    monkeypatch.setitem(kernels._LOADED, "fastik", (None, ImportError("no numba")))
    qn, sn = avoidance._grid_ik(ROBOT.geometry, flanges, alphas, 2)
    ok = sc != _k.IKStatus.UNREACHABLE
    assert np.array_equal(sn, sc)
    np.testing.assert_allclose(qn[ok], qc[ok], rtol=0.0, atol=NUMPY_CORE_ROUNDING)


# --------------------------------------------------------------------------- feasible


def test_tightened_limits_cache_is_per_robot_and_margin():
    from elbowroom.control.exact import _singularity_guarded
    from elbowroom.safety import feasible as F

    guarded = _singularity_guarded(ROBOT, 2, 0.1)
    for _ in range(2):  # the second round is served from the cache
        for robot in (ROBOT, guarded):
            for margin in (0.0, 0.05):
                lo, hi = F._limits(robot, margin)
                assert np.array_equal(lo, robot.lower + margin)
                assert np.array_equal(hi, robot.upper - margin)
    # More robots than the cache keeps: still each robot's own limits.
    for margin in np.linspace(0.0, 0.1, 2 * F._LIMITS_KEPT + 1).tolist():
        lo, _ = F._limits(guarded, margin)
        assert np.array_equal(lo, guarded.lower + margin)
    assert len(F._LIMITS) <= F._LIMITS_KEPT


def test_preview_ik_grid_of_a_read_only_preview_compiles_nothing_new():
    """A caller's read-only preview goes through the same compiled signature (numba
    would compile a read-only variant inside the control loop)."""
    pytest.importorskip("numba")
    from elbowroom._kernels import load
    from elbowroom.control import preview as avoidance

    kern = load("fastik")
    flanges = ROBOT.fk(np.random.default_rng(4).uniform(-1.0, 1.0, (5, 7)))
    alphas = np.linspace(-0.6, 0.6, 61)
    ref = avoidance._grid_ik(ROBOT.geometry, flanges, alphas, 2)
    known = len(kern.ik_batch.signatures)
    flanges.setflags(write=False)
    got = avoidance._grid_ik(ROBOT.geometry, flanges, alphas, 2)
    assert len(kern.ik_batch.signatures) == known
    assert np.array_equal(got[0], ref[0], equal_nan=True) and np.array_equal(got[1], ref[1])


# --------------------------------------------------------------------------- exact step


def test_step_skips_the_plain_set_when_the_joint_limits_leave_nothing(monkeypatch):
    """An almost straight elbow (|q4| below the singularity margin) leaves no arm angle
    within the tightened limits, whatever the obstacles: the plain-volume set would be
    empty too and is not computed (one feasible set per step); the step steers by the
    buffered clearance ("joint_limits_ignored")."""
    from elbowroom import Avoider, SafetyVolume
    from elbowroom.control.exact import ExactMethod
    from elbowroom.safety import feasible as F

    q = np.array([0.2, 0.6, 0.1, -0.05, 0.3, 0.9, 0.0])  # |q4| < SINGULARITY_MARGIN
    pose = ROBOT.fk(q)
    ps, pe, _, _ = ROBOT.key_points(q)
    n = np.cross(pe - ps, [0.0, 0.0, 1.0])
    obs = (pe + 0.25 * n / np.linalg.norm(n))[None]
    calls = []
    sets = ExactMethod._sets  # every feasible set of a step (compiled or feasible_set)

    def counted(*a, **kw):
        res = sets(*a, **kw)
        calls.append(res)
        return res

    monkeypatch.setattr(ExactMethod, "_sets", counted)

    av = Avoider(ROBOT, dt=0.01, safety=SafetyVolume(0.1, 0.2), method="exact", pole=5.0,
                 hardware_stage=False)  # fmt: skip
    calls.clear()  # the construction's warm-up
    out = [av.step(pose, obs) for _ in range(5)]
    assert len(calls) == 5 and all(c.joint_limits.is_empty for c in calls)
    assert not calls[0].clearance.is_empty
    assert all("joint_limits_ignored" in r.flags for r in out)
    # The premise: the plain set (current positions, no buffer) is empty as well, so the
    # previous rule, which computed it, kept the buffered set (the same commands).
    method = av._arm
    plain = F.feasible_set(method._guarded, pose, obs, method.safety, method.config,
                           method.joint_margin, 0.0, method.arc_tol)  # fmt: skip
    assert plain.arcs.is_empty and plain.joint_limits.is_empty


def test_accel_guard_plain_excess_is_numpys_excess():
    """The acceleration guard's plain-float excess (its search's inner check) against its
    numpy expression: random joints inside, outside the box and beyond the position
    limits (clipped first), and a NaN joint (numpy's own rules)."""
    from elbowroom import Robot
    from elbowroom.control.accel_guard import AccelGuard

    robot = Robot.iiwa7()
    guard = AccelGuard(robot, 0.01, 2)
    rng = np.random.default_rng(11)
    for q in (rng.uniform(-0.5, 0.5, 7) for _ in range(3)):
        guard.push(q)
    box = guard.box()
    plain = guard._excess_fn(*guard._box_lists())
    mid = 0.5 * (box[0] + box[1])
    for _ in range(3000):
        q = mid + rng.choice([0.0, 0.5, 2.0, 50.0]) * rng.normal(size=7) * guard._h_acc
        if rng.random() < 0.1:
            q[rng.integers(7)] = robot.upper[0] + 1.0  # beyond a position limit
        assert plain(q) == guard.excess(q, box)
    q = mid.copy()
    q[2] = np.nan
    assert np.isnan(plain(q)) and np.isnan(guard.excess(q, box))


def test_accel_guard_plain_box_is_numpys_box():
    """The guard's plain-float box against its numpy box on random command histories
    (with and without the jerk term, boxes that meet and that do not), and None for a
    history with a NaN."""
    from elbowroom import Robot
    from elbowroom.control.accel_guard import AccelGuard

    robot = Robot.iiwa7()
    rng = np.random.default_rng(5)
    for trial in range(500):
        guard = AccelGuard(robot, 0.01, 2)
        for _ in range(2 + trial % 2):
            guard.push(rng.uniform(-1, 1, 7) * rng.choice([1e-3, 1e-2, 0.1]))
        lo, hi = guard.box()
        lo_l, hi_l = guard._box_lists()
        assert lo_l == lo.tolist() and hi_l == hi.tolist()
    guard.push(np.full(7, np.nan))
    assert guard._box_lists() is None
    guard.push(None)
    assert guard._box_lists() is None and not guard.active
