"""The compiled SSM kernels (elbowroom._kernels.fastssm) against their references.

References: the numpy implementations they transcribe (separation, the safety volume's
segment margin, admissible, Robot.ik_q, Robot.arm_angle, the supervisor's own numpy
path end to end) and scipy's Slerp for the closed-form path orientation.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from elbowroom import InputError, Robot
from elbowroom._kernels import load
from elbowroom.kinematics import closed_form as ck
from elbowroom.kinematics.closed_form import IKStatus
from elbowroom.safety.volume import SafetyVolume
from elbowroom.ssm import SSMParameters, TaskPath, separation
from elbowroom.ssm import scaling as scaling_module
from elbowroom.ssm import supervisor as supervisor_module
from elbowroom.ssm.scaling import SMALL_ANGLE, _admissible_numpy, admissible
from elbowroom.ssm.separation import FD_STEP, lever_arms, separation_compiled

kern = load("fastssm")
pytestmark = pytest.mark.skipif(kern is None, reason="numba cannot be imported")

ROBOT = Robot.iiwa7()
#: Separation arrays (m, m/s, s): the kernel sums 3 and 7 terms left to right, numpy's
#: vecdot/einsum/matmul in their own order: a few ulp of values of order 1.
SEP_TOL = 1e-12
#: Rotation matrix entries (|.| <= 1) of the closed-form slerp against scipy's Slerp:
#: the same formulas in another order, a few ulp (measured max 5.6e-16).
SLERP_TOL = 2e-15
#: Margins, m: the compiled volume kernels agree with numpy's to rounding
#: (tests/test_fastgeom.py uses the same 1e-12).
MARGIN_TOL = 1e-12
#: Elbow speed, relative: numpy's batched cosines round differently from the C library.
SPEED_RTOL = 1e-9


def _random_case(rng, k, moving_alpha, points=False):
    q = rng.uniform(-2.0, 2.0, 7)
    qd = rng.uniform(-1.0, 1.0, 7)
    qa = rng.uniform(-0.3, 0.3, 7) if moving_alpha else np.zeros(7)
    humans = rng.uniform(-1.0, 1.0, (k, 2, 3))
    if points:
        humans[:, 1] = humans[:, 0]
    return q, qd, qa, humans, rng.uniform(0.0, 0.1, k)


@pytest.mark.parametrize("k", [0, 1, 4])
@pytest.mark.parametrize("moving_alpha", [False, True])
def test_separation_kernel_matches_numpy(k, moving_alpha):
    rng = np.random.default_rng(10 * k + moving_alpha)
    fields = ("separation", "protective", "speed_towards", "s_h", "s_r", "s_s")
    fields += ("stopping_time", "robot_point", "human_point", "speed_towards_alpha")
    for i in range(60):
        q, qd, qa, humans, extra = _random_case(rng, k, moving_alpha, points=i % 3 == 0)
        t_min = 0.1 * (i % 3)
        a = separation(ROBOT, q, qd, humans, SSMParameters(), extra, t_min, qa, "numba")
        b = separation(ROBOT, q, qd, humans, SSMParameters(), extra, t_min, qa, "numpy")
        for f in fields:
            np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=0, atol=SEP_TOL)
        assert a.alpha_stopping_time == pytest.approx(b.alpha_stopping_time, abs=SEP_TOL)
        assert a.worst == b.worst
        assert a.slack == pytest.approx(b.slack, abs=SEP_TOL) or k == 0


def test_separation_kernel_degenerate_branches():
    """Touching axes (full speed), a link at rest, the elbow unstoppable (eta = 1)."""
    q = np.array([0.1, 0.5, 0.2, -1.2, 0.3, 0.6, 0.0])
    flange = ROBOT.fk(q)[:3, 3]
    touching = np.array([[flange, flange + np.array([0.1, 0.0, 0.0])]])
    qd = np.full(7, 0.2)
    qa = np.zeros(7)
    qa[[0, 2]] = 0.1
    for params in (SSMParameters(), SSMParameters(braking_share=1.0)):
        for qd_alpha in (None, qa):
            a = separation(ROBOT, q, qd, touching, params, None, 0.0, qd_alpha, "numba")
            b = separation(ROBOT, q, qd, touching, params, None, 0.0, qd_alpha, "numpy")
            np.testing.assert_allclose(a.separation, b.separation, rtol=0, atol=SEP_TOL)
            np.testing.assert_allclose(a.protective, b.protective, rtol=0, atol=SEP_TOL)
            np.testing.assert_allclose(a.speed_towards, b.speed_towards, rtol=0, atol=SEP_TOL)
            assert a.alpha_stopping_time == b.alpha_stopping_time
    # The flange link touches the element: its speed towards it is the full point speed.
    res = separation(ROBOT, q, qd, touching, SSMParameters(), backend="numba")
    assert res.speed_towards[3, 0] > 0.0
    unstoppable = separation(ROBOT, q, qd, touching, SSMParameters(braking_share=1.0), None,
                             0.0, qa, "numba")  # fmt: skip
    assert unstoppable.alpha_stopping_time == np.inf


def test_separation_compiled_without_elements():
    res = separation_compiled(
        kern, ROBOT.geometry, np.zeros(7), np.zeros(7), np.zeros(7), np.zeros((0, 2, 3)),
        SSMParameters(), np.asarray(SSMParameters().link_radii), np.zeros(0),
        lever_arms(ROBOT), ROBOT.max_acceleration, 0.0,
    )  # fmt: skip
    assert res.worst == (-1, -1) and res.separation.shape == (4, 0) and res.slack == np.inf


def test_separation_backend_is_checked():
    with pytest.raises(InputError, match="backend: expected one of"):
        separation(ROBOT, np.zeros(7), np.zeros(7), [[1.0, 0.0, 1.0]], SSMParameters(),
                   backend="fortran")  # fmt: skip


def test_element_margins_match_the_safety_volume():
    rng = np.random.default_rng(3)
    vol = SafetyVolume(r_min=0.05, r_max=0.15)
    for i in range(100):
        q = rng.uniform(-2.0, 2.0, 7)
        segs = rng.uniform(-0.8, 0.8, (3, 2, 3))
        if i % 4 == 0:
            segs[:, 1] = segs[:, 0]  # points
        radius = rng.uniform(0.0, 0.1, 3)
        kp = ck.key_points(ROBOT.geometry, q)
        want = vol.segment_margin(kp[0], kp[1], kp[2], segs, radius).margin
        got = kern.element_margins(ROBOT.geometry, q, segs, radius, vol.r_min, vol.r_max)
        np.testing.assert_allclose(got, want, rtol=0, atol=MARGIN_TOL)


def test_admissible_kernel_names_the_same_limit():
    rng = np.random.default_rng(4)
    dt = 0.05
    seen = set()
    for _ in range(3000):
        # Near a limit in a third of the cases (the stopping check), speeds up to 1.2x
        # the limit and speed changes up to 2x the acceleration limit's.
        edge = rng.random() < 1.0 / 3.0
        q_prev = rng.uniform(ROBOT.lower, ROBOT.upper)
        if edge:
            q_prev = ROBOT.upper - rng.uniform(0.0, 0.05, 7)
        qd_prev = rng.uniform(-1.0, 1.0, 7) * ROBOT.max_speed * rng.choice([0.1, 0.5, 1.0])
        dv = rng.uniform(-1.0, 1.0, 7) * ROBOT.max_acceleration * dt * rng.choice([0.5, 2.0])
        qd = np.clip(qd_prev + dv, -1.2 * ROBOT.max_speed, 1.2 * ROBOT.max_speed)
        q = q_prev + qd * dt
        got = admissible(ROBOT, q, q_prev, qd_prev, dt)
        assert got == _admissible_numpy(ROBOT, q, q_prev, qd_prev, dt)
        seen.add(got[1])
    q = np.full(7, np.nan)
    assert admissible(ROBOT, q, q, np.zeros(7), dt) == (False, "nonfinite")
    assert admissible(ROBOT, np.zeros(6), np.zeros(7), np.zeros(7), dt) == (False, "nonfinite")
    assert seen == {"", "position", "speed", "acceleration", "stopping"}


def _path(rng, n=30):
    rots = Rotation.random(n, random_state=int(rng.integers(1 << 30)))
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, :3] = rots.as_matrix()
    poses[:, :3, 3] = rng.uniform(-0.5, 0.5, (n, 3))
    # A nearly constant orientation: the quaternion's Taylor branch (angle <= SMALL_ANGLE).
    tiny = Rotation.from_rotvec([0.3 * SMALL_ANGLE, 0.0, 0.0]).as_matrix()
    poses[6, :3, :3] = poses[5, :3, :3] @ tiny
    return np.arange(n) * 0.05, poses


def test_path_orientation_matches_scipy_slerp():
    rng = np.random.default_rng(5)
    times, poses = _path(rng)
    path = TaskPath(times, poses)
    slerp = Slerp(times, Rotation.from_matrix(poses[:, :3, :3]))
    s = np.concatenate([rng.uniform(times[0], times[-1], 3000), [0.27, 0.2999999], times])
    for si in s:
        got = path.pose(si)
        np.testing.assert_allclose(got[:3, :3], slerp([si]).as_matrix()[0], rtol=0, atol=SLERP_TOL)
    np.testing.assert_array_equal(path.pose(times[3]), poses[3])  # samples exactly
    np.testing.assert_array_equal(path.pose(-1.0), poses[0])  # held at the ends
    np.testing.assert_array_equal(path.pose(99.0), poses[-1])


def test_compiled_path_pose_and_ik_are_the_reference_bitwise():
    rng = np.random.default_rng(6)
    q0 = np.array([0.1, 0.5, 0.2, -1.2, 0.3, 0.6, 0.0])
    times = np.arange(20) * 0.05
    qs = q0 + np.cumsum(rng.normal(0.0, 0.02, (20, 7)), axis=0)
    path = TaskPath(times, ROBOT.fk(qs))
    ref = q0 + 2.0 * np.pi * np.array([1, 0, -1, 0, 0, 1, 0])  # unwrapping has work
    cfg = int(ROBOT.config(q0))
    for s in np.concatenate([rng.uniform(-0.1, 1.0, 300), times]):
        s = float(s)
        pose = path.pose(s)
        np.testing.assert_array_equal(kern.path_pose(*path.arrays, s), pose)
        alpha = float(rng.uniform(-np.pi, np.pi))
        want, status = ROBOT.ik_q(pose, alpha, cfg)
        got_status, got = kern.ik_at(*path.arrays, s, ROBOT.geometry, alpha, cfg, ROBOT.lower,
                                     ROBOT.upper, ref, True)  # fmt: skip
        assert got_status == status
        want = np.array(want)
        unwrapped = want - 2.0 * np.pi * np.round((want - ref) / (2.0 * np.pi))
        np.testing.assert_array_equal(got, unwrapped)
        status_g, qs_g, codes = kern.grid_commands(
            *path.arrays, s, ROBOT.geometry, np.array([alpha]), cfg, ROBOT.lower, ROBOT.upper,
            ref, True, q0, np.zeros(7), 0.05, ROBOT.max_speed, ROBOT.max_acceleration,
        )  # fmt: skip
        assert status_g[0] == status
        np.testing.assert_array_equal(qs_g[0], unwrapped)
        ok, _ = _admissible_numpy(ROBOT, unwrapped, q0, np.zeros(7), 0.05)
        assert (codes[0] == 0) == (ok and status != IKStatus.UNREACHABLE)


def test_compiled_arm_angle_is_the_reference_bitwise():
    rng = np.random.default_rng(7)
    qs = rng.uniform(-3.0, 3.0, (3000, 7))
    qs[:50, [1, 3, 5]] = 0.0  # stretched: the elbow on the shoulder-wrist axis
    qs[50:100, 1] = 0.0  # the shoulder-wrist axis on the base z axis: the fallback direction
    for q in qs:
        y, x = kern.arm_angle_yx(ROBOT.geometry, q)
        assert float(np.arctan2(y, x)) == ROBOT.arm_angle(q)


def test_elbow_speed_matches_central_differences():
    rng = np.random.default_rng(8)
    for _ in range(200):
        q, qa = rng.uniform(-2.0, 2.0, 7), rng.uniform(-0.5, 0.5, 7)
        kp = ck.key_points(ROBOT.geometry, np.stack([q + FD_STEP * qa, q - FD_STEP * qa]))
        want = float(np.linalg.norm(kp[0, 1] - kp[1, 1])) / (2.0 * FD_STEP)
        assert kern.elbow_speed(ROBOT.geometry, q, qa) == pytest.approx(want, rel=SPEED_RTOL)


def test_rules_match_their_numpy_forms():
    rng = np.random.default_rng(9)
    tol = supervisor_module.VETO_TOL
    for _ in range(500):
        sep, sp, sep0, sp0 = rng.uniform(0.0, 0.3, (4, 4, 2))
        want = not np.any((sep < sp - tol) & ((sep0 >= sp0) | (sep < sep0 - tol)))
        assert kern.separation_rule(sep, sp, sep0, sp0, tol) == want
        m, m0 = rng.uniform(-0.1, 0.1, (2, 3))
        assert kern.margin_rule(m, m0, tol) == (not np.any((m < 0.0) & (m < m0 - tol)))


def test_supervisor_numpy_path_gives_the_same_run(monkeypatch):
    """The whole supervised step without numba (every kernel's numpy reference, the
    elbow plan's Python loop) against the compiled step: the same decisions and values."""
    from tests import test_ssm_regression as reg

    case = (0, "lean", 80)
    compiled = reg.supervised_outputs(*case, "exact")
    monkeypatch.setattr(supervisor_module, "load", lambda *a, **k: None)
    monkeypatch.setattr(scaling_module, "_FASTSSM", [None])
    reference = reg.supervised_outputs(*case, "exact")
    for key in ("stop", "ok", "limit_joint", "flags", "pair"):
        np.testing.assert_array_equal(compiled[key], reference[key], err_msg=key)
    for key in reg.COLUMNS:
        np.testing.assert_allclose(compiled[key], reference[key], rtol=0, atol=reg.VALUE_TOL)


class _Refusing:
    """The compiled kernels, except that every pose check refuses (status / code -1):
    the supervisor must take the reference path of each such call."""

    def __init__(self, kernels):
        self._k = kernels

    def __getattr__(self, name):
        return getattr(self._k, name)

    def ik_at(self, *args):
        return -1, np.full(7, np.nan)

    def grid_commands(self, *args):
        status, qs, codes = self._k.grid_commands(*args)
        return np.full_like(status, -1), qs, codes

    def elbow_stop(self, *args):
        return -1

    def elbow_plan(self, *args):
        return -1

    def grid_search(self, *args):
        return -2  # "the plan at index 0 met a refused pose": the reference search

    def command_rules(self, *args):
        code, arrays = self._k.command_rules(*args)
        return (-1 if code == 1 else code), arrays  # "1-3 held, plan the stop yourself"


def test_supervisor_falls_back_where_the_compiled_pose_check_refuses(monkeypatch):
    from tests import test_ssm_regression as reg

    case = (0, "lean", 80)
    compiled = reg.supervised_outputs(*case, "exact")
    monkeypatch.setattr(supervisor_module, "load", lambda *a, **k: _Refusing(kern))
    fallback = reg.supervised_outputs(*case, "exact")
    for key in ("stop", "ok", "limit_joint", "flags", "pair"):
        np.testing.assert_array_equal(compiled[key], fallback[key], err_msg=key)
    for key in reg.COLUMNS:
        np.testing.assert_allclose(compiled[key], fallback[key], rtol=0, atol=reg.VALUE_TOL)
