"""No step commands a joint beyond its speed limit (issue 16, defect 10).

After a stretch of unreachable poses, or where a path crosses a shoulder singularity
(A2 near 0, where A1 and A3 would have to turn by pi at once), the step approaches the
pose at the speed limits and reports ``catching_up`` with ``ok=False``; it never jumps.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from elbowroom import Avoider, Robot, SafetyVolume

#: A catching-up step moves a joint 1 - 1e-9 of its limit: the measured fraction of a
#: step at the limit is 1 up to the rounding of q (rad).
SPEED_SLACK = 1e-9
DT = 0.02
POSE = np.array([[-1.0, 0, 0, 0.5], [0, 1, 0, -0.2], [0, 0, -1, 0.2], [0, 0, 0, 1]])
ROBOT = Robot.iiwa7()


def _fraction(q_prev, q):
    return float(np.max(np.abs(np.asarray(q) - q_prev) / (ROBOT.max_speed * DT)))


@settings(max_examples=25)
@given(
    method=st.sampled_from(["paper", "exact", "none"]),
    seed=st.integers(0, 2**32 - 1),
    gap=st.integers(1, 40),
)
def test_random_unreachable_stretches_never_exceed_the_speed_limits(method, seed, gap):
    rng = np.random.default_rng(seed)
    av = Avoider(ROBOT, DT, 5.0, SafetyVolume(0.1, 0.2), method, hardware_stage=False)
    last = av.step(POSE, None).q
    for k in range(60):
        pose = POSE.copy()
        if gap <= k < 2 * gap:
            pose[:3, 3] = rng.uniform(-3.0, 3.0, 3) + np.array([0.0, 0.0, 3.0])  # far away
        else:
            pose[:3, 3] += rng.uniform(-0.25, 0.25, 3)  # jumps within reach
        res = av.step(pose, None)
        assert _fraction(last, res.q) <= 1.0 + SPEED_SLACK, (k, res.flags)
        if "catching_up" in res.flags:
            assert not res.ok
        last = res.q


@pytest.mark.parametrize("method", ["paper", "exact"])
def test_a_path_through_the_shoulder_singularity_does_not_jump(method):
    """A straight line over the base axis: A2 passes 0 and A1/A3 must turn by about
    pi; without the catch-up rule the paper method commanded that turn in one step."""
    n = 80
    xs = np.concatenate([np.linspace(0.25, -0.25, n), np.full(150, -0.25)])  # then rest
    poses = np.repeat(POSE[None], len(xs), axis=0)
    poses[:, 0, 3] = xs
    poses[:, 1, 3] = 0.0
    poses[:, 2, 3] = 0.9  # the wrist high above the shoulder: near the joint-1 axis
    av = Avoider(ROBOT, DT, 5.0, SafetyVolume(0.1, 0.2), method, hardware_stage=False)
    last = av.step(poses[0], None).q
    fractions, flags = [], set()
    for pose in poses[1:]:
        res = av.step(pose, None)
        fractions.append(_fraction(last, res.q))
        flags.update(res.flags)
        last = res.q
    assert max(fractions) <= 1.0 + SPEED_SLACK
    assert "catching_up" in flags  # the path asks for more than the joints can do
    # ... and the command catches up: at rest it tracks the pose again.
    assert res.ok and np.allclose(ROBOT.fk(last), poses[-1], atol=1e-12)


def test_catch_up_reaches_the_pose_and_then_tracks_it():
    av = Avoider(ROBOT, DT, 5.0, SafetyVolume(0.1, 0.2), "paper", hardware_stage=False)
    av.step(POSE, None)
    far = POSE.copy()
    far[:3, 3] = [0.3, 0.4, 0.5]
    results = [av.step(far, None) for _ in range(200)]
    assert "catching_up" in results[0].flags and not results[0].ok
    assert results[-1].ok and "catching_up" not in results[-1].flags
    assert np.allclose(ROBOT.fk(results[-1].q), far, atol=1e-12)


def _guard():
    from elbowroom.control.speed_guard import SpeedGuard

    robot = Robot.iiwa7()
    guard = SpeedGuard(robot, 0.01, 2)
    guard.last_q = np.array([0.1, 0.5, -0.2, -1.2, 0.3, 0.8, 0.0])
    return robot, guard


def test_guard_plain_float_checks_match_the_numpy_reference():
    """The step's plain-float checks (unwrap, speed, position limits) against numpy's
    expressions of the same rules, on random commands near and across every bound."""
    robot, guard = _guard()
    rng = np.random.default_rng(7)
    lim = robot.max_speed * guard.dt
    for _ in range(2000):
        q = guard.last_q + rng.choice([0.5, 1.0, 1.02, 3.5, 7.0]) * lim * rng.uniform(-1, 1, 7)
        jump = q - guard.last_q
        unwrapped = np.where(np.abs(jump) > np.pi, q - 2 * np.pi * np.round(jump / (2 * np.pi)), q)
        assert np.array_equal(guard.continuous(q), unwrapped)
        assert guard.within(q) == bool(np.all(np.abs(unwrapped - guard.last_q) <= lim))
        inside = bool(np.all((q >= robot.lower) & (q <= robot.upper)))
        assert guard.inside_position_limits(q) == inside


def test_guard_checks_of_a_nan_command():
    _, guard = _guard()
    q = guard.last_q.copy()
    q[3] = np.nan
    assert np.array_equal(guard.continuous(q), q, equal_nan=True)  # not unwrapped
    assert not guard.within(q)
    assert not guard.inside_position_limits(q)
    guard.last_q = None
    assert guard.continuous(q) is not None and guard.last_q is None


def test_guard_unwraps_a_joint_that_passed_pi():
    _, guard = _guard()
    q = guard.last_q.copy()
    q[6] = guard.last_q[6] + 2.0 * np.pi - 0.01  # the IK reported the other side of +-pi
    out = guard.continuous(q)
    assert out[6] == pytest.approx(guard.last_q[6] - 0.01, abs=1e-12)
    assert np.array_equal(np.delete(out, 6), np.delete(q, 6))
    assert not guard.within(q + 1.0)  # every joint one radian away: too fast


class _Counting:
    """A proxy of the fastdp module that counts the speed guard's compiled searches and
    the states they return."""

    def __init__(self, module):
        self.module, self.calls = module, []

    def speed_bisect(self, *args):
        ok, lo = self.module.speed_bisect(*args)
        self.calls.append(("bisect", int(ok)))
        return ok, lo

    def speed_golden(self, *args):
        state, alpha = self.module.speed_golden(*args)
        self.calls.append(("golden", int(state)))
        return state, alpha

    def speed_scan(self, *args):
        scores = self.module.speed_scan(*args)
        self.calls.append(("scan", int(scores.size)))
        return scores


def _singular_path():
    """The line over the base axis of the shoulder-singularity test, with a wobble."""
    n = 80
    xs = np.concatenate([np.linspace(0.25, -0.25, n), np.full(40, -0.25)])
    poses = np.repeat(POSE[None], len(xs), axis=0)
    poses[:, 0, 3] = xs
    poses[:, 1, 3] = 0.004 * np.sin(np.arange(len(xs)))
    poses[:, 2, 3] = 0.9
    return poses


@pytest.mark.parametrize("method", ["paper", "exact"])
def test_compiled_speed_searches_equal_the_python_loops(method):
    from elbowroom._kernels import load

    dp = load("fastdp")
    if dp is None or load("fastik") is None:
        pytest.skip("numba not importable: the Python loops are the only path")
    results = {}
    for compiled in (True, False):
        av = Avoider(ROBOT, DT, 5.0, SafetyVolume(0.1, 0.2), method, hardware_stage=False)
        counting = _Counting(dp)
        av._guard._fastdp = counting if compiled else None
        results[compiled] = [av.step(p, None) for p in _singular_path()]
        if compiled:
            kinds = {kind for kind, _ in counting.calls}
            assert kinds == {"bisect", "golden", "scan"}, counting.calls  # all searches ran
    for a, b in zip(results[True], results[False], strict=True):
        assert np.array_equal(a.q, b.q) and a.alpha_f == b.alpha_f and a.flags == b.flags


def test_compiled_speed_searches_hand_back_what_they_do_not_decide():
    from elbowroom._kernels import load

    dp = load("fastdp")
    if dp is None:
        pytest.skip("numba not importable")
    robot, guard = _guard()
    flange = robot._flange(robot.fk(guard.last_q))
    q0 = robot.ik(robot.fk(guard.last_q), 0.3, 2).q
    lim = guard._step_arr
    turned = q0.copy()
    turned[6] += 4.0  # a joint more than pi away: to be unwrapped by the Python loop
    ok, _ = dp.speed_bisect(robot.geometry, flange, 2, 0.3, 0.31, turned, lim, 30)
    assert not ok
    state, _ = dp.speed_golden(robot.geometry, flange, 2, 0.29, 0.31, turned, lim, 40)
    assert state == -1
    # within the limits at the anchor: the whole step where alpha does not move joints
    ok, lo = dp.speed_bisect(robot.geometry, flange, 2, 0.3, 0.3, q0, lim, 30)
    assert ok and lo == 1.0 - 2.0**-30
    # an unreachable pose scores inf everywhere: no admissible angle
    far = flange.copy()
    far[:3, 3] = [3.0, 0.0, 0.3]
    state, _ = dp.speed_golden(robot.geometry, far, 2, 0.0, 0.1, q0, lim, 40)
    assert state == 0
