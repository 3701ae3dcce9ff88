"""S and S_p against hand-computed values (ISO/TS 15066 5.5.4, Marvel & Norcross 2017's
per-link form), dense sampling of the capsules, and the degenerate branches."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from elbowroom import InputError, Robot
from elbowroom.ssm import SSMParameters, separation
from elbowroom.ssm.separation import (
    COINCIDENT,
    alpha_stopping_time,
    arm_angle_part,
    lever_arms,
    link_segments,
)

EXACT = 1e-9  # closed-form arithmetic
FD = 1e-7  # the finite-difference velocities (error ~1e-12) and rounding
SAMPLING = 2e-3  # dense sampling of 801 points per axis: spacing <= 1.3 mm
ROBOT = Robot.iiwa7()
P = SSMParameters()
# q = 0: the arm stretched upright along +z: shoulder 0.34, elbow 0.74, wrist 1.14,
# flange 1.266 m.
Q0 = np.zeros(7)
FLANGE_Z = 0.34 + 0.4 + 0.4 + 0.126
CONST = P.intrusion + P.human_uncertainty + P.robot_uncertainty  # 0.06 m


def test_link_segments_at_zero():
    segs = link_segments(ROBOT, Q0)
    z = [0.0, 0.34, 0.74, 1.14, FLANGE_Z]
    for i in range(4):
        np.testing.assert_allclose(segs[i, 0], [0, 0, z[i]], atol=EXACT)
        np.testing.assert_allclose(segs[i, 1], [0, 0, z[i + 1]], atol=EXACT)


def test_at_rest_hand_computed():
    # A point 1 m from the flange along x; at rest S_p = v_h T_r + C + Z_d + Z_r.
    res = separation(ROBOT, Q0, np.zeros(7), [[1.0, 0.0, FLANGE_Z]], P)
    s, sp = res.closest
    assert res.worst == (3, 0)
    assert s == pytest.approx(1.0 - 0.10 - 0.055, abs=EXACT)
    assert sp == pytest.approx(2.0 * 0.15 + 0.06, abs=EXACT)
    np.testing.assert_allclose(res.stopping_time, 0.0, atol=EXACT)
    np.testing.assert_allclose(res.s_s, 0.0, atol=EXACT)
    np.testing.assert_allclose(res.s_r, 0.0, atol=EXACT)


def _joint2_direction():
    """Direction of the flange's velocity for q2' > 0 at q = 0 (from fk, not the module)."""
    h = 1e-6
    q = Q0.copy()
    q[1] = h
    d = (ROBOT.fk(q)[:3, 3] - ROBOT.fk(Q0)[:3, 3]) / h
    d[2] = 0.0  # the tangent at q = 0 is horizontal (the chord dips by h/2)
    return d / np.linalg.norm(d)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_moving_hand_computed(sign):
    # Joint 2 turns at w = 0.5 rad/s; the flange (0.926 m from the shoulder) moves at
    # 0.463 m/s towards (sign +1) or away from (sign -1) a point 1 m away.
    w = 0.5
    lever = FLANGE_Z - 0.34
    u = _joint2_direction()
    human = np.array([0.0, 0.0, FLANGE_Z]) + sign * u
    qd = np.zeros(7)
    qd[1] = w
    res = separation(ROBOT, Q0, qd, human[None], P)
    t_s = w / (P.braking_share * ROBOT.max_acceleration[1])  # 0.1 s
    s_h = P.human_speed * (P.reaction_time + t_s)  # 0.5 m
    s_r = max(sign, 0.0) * w * lever * P.reaction_time  # 0.06945 m or 0
    s_s = 0.5 * t_s * lever * w  # R = d_se + d_ew + d_wf = 0.926 m: 0.02315 m
    assert res.stopping_time[3] == pytest.approx(t_s, abs=EXACT)
    assert res.stopping_time[0] == 0.0  # the base-shoulder link never moves
    assert res.speed_towards[3, 0] == pytest.approx(sign * w * lever, abs=FD)
    assert res.s_s[3] == pytest.approx(s_s, abs=EXACT)
    assert res.protective[3, 0] == pytest.approx(s_h + s_r + s_s + CONST, abs=FD)
    assert res.separation[3, 0] == pytest.approx(1.0 - 0.155, abs=EXACT)
    # The base-shoulder link does not move: S_p = v_h T_r + constants only.
    assert res.protective[0, 0] == pytest.approx(P.human_speed * P.reaction_time + CONST, abs=FD)


def test_coincident_uses_full_speed():
    qd = np.zeros(7)
    qd[1] = 0.5
    res = separation(ROBOT, Q0, qd, [[0.0, 0.0, FLANGE_Z]], P)
    assert res.separation[3, 0] == pytest.approx(-0.155, abs=EXACT)  # overlap: negative
    assert res.speed_towards[3, 0] == pytest.approx(0.5 * (FLANGE_Z - 0.34), abs=FD)
    assert COINCIDENT < 1e-6


def test_no_humans():
    res = separation(ROBOT, Q0, np.zeros(7), np.empty((0, 2, 3)), P)
    assert res.separation.shape == (4, 0)
    assert res.slack == np.inf and res.closest == (np.inf, 0.0) and res.worst == (-1, -1)


def test_extra_radius_and_errors():
    base = separation(ROBOT, Q0, np.zeros(7), [[1.0, 0.0, FLANGE_Z]], P)
    grown = separation(ROBOT, Q0, np.zeros(7), [[1.0, 0.0, FLANGE_Z]], P, extra_radius=[0.2])
    assert grown.closest[0] == pytest.approx(base.closest[0] - 0.2, abs=EXACT)
    with pytest.raises(InputError, match="extra_radius: expected 1 values >= 0"):
        separation(ROBOT, Q0, np.zeros(7), [[1.0, 0.0, 1.0]], P, extra_radius=[-0.1])
    with pytest.raises(InputError, match=r"humans: expected shape \(K, 2, 3\) or \(K, 3\)"):
        separation(ROBOT, Q0, np.zeros(7), np.zeros((2, 3, 3)), P)
    with pytest.raises(InputError, match="params: expected SSMParameters, got dict"):
        separation(ROBOT, Q0, np.zeros(7), [[1.0, 0.0, 1.0]], {})
    with pytest.raises(InputError, match=r"q, qd: expected shape \(7,\)"):
        separation(ROBOT, np.zeros((2, 7)), np.zeros(7), [[1.0, 0.0, 1.0]], P)
    with pytest.raises(InputError, match="humans"):
        separation(ROBOT, Q0, np.zeros(7), [[np.nan, 0.0, 1.0]], P)


def _dense_distance(a0, a1, b0, b1, n=801):
    u = np.linspace(0.0, 1.0, n)[:, None]
    pa = a0 + u * (a1 - a0)
    pb = b0 + u * (b1 - b0)
    return np.min(np.linalg.norm(pa[:, None] - pb[None], axis=-1))


@settings(max_examples=10)
@given(st.integers(0, 2**31 - 1))
def test_separation_matches_dense_sampling(seed):
    rng = np.random.default_rng(seed)
    q = rng.uniform(ROBOT.lower, ROBOT.upper)
    humans = rng.uniform([-1, -1, 0], [1, 1, 1.5], size=(2, 2, 3))
    res = separation(ROBOT, q, np.zeros(7), humans, P)
    links = ROBOT.key_points(q)
    ends = np.vstack([np.zeros(3), links])
    for i in range(4):
        for k in range(2):
            d = _dense_distance(ends[i], ends[i + 1], humans[k, 0], humans[k, 1])
            expect = d - P.link_radii[i] - P.human_radius
            assert res.separation[i, k] <= expect + EXACT  # the exact minimum is lower
            assert res.separation[i, k] == pytest.approx(expect, abs=SAMPLING)


@settings(max_examples=50)
@given(st.integers(0, 2**31 - 1), st.integers(0, 6))
def test_lever_arms_bound_point_speeds(seed, joint):
    # Any point of link i moves at most R[i, j] |qd_j| when joint j alone turns.
    rng = np.random.default_rng(seed)
    q = rng.uniform(ROBOT.lower, ROBOT.upper)
    h = 1e-6
    qh = q.copy()
    qh[joint] += h
    ends = np.vstack([np.zeros(3), ROBOT.key_points(q)])
    ends_h = np.vstack([np.zeros(3), ROBOT.key_points(qh)])
    r = lever_arms(ROBOT)
    for i in range(4):
        for u in np.linspace(0.0, 1.0, 11):
            p = ends[i] + u * (ends[i + 1] - ends[i])
            ph = ends_h[i] + u * (ends_h[i + 1] - ends_h[i])
            assert np.linalg.norm(ph - p) / h <= r[i, joint] + 1e-5


# ---------------------------------------------------------------- the arm angle's part
Q_BENT = np.array([0.1, 0.5, 0.2, -1.2, 0.3, 0.6, 0.0])
SPLIT_DT = 1e-5  # s: a step short enough that its displacement is the velocity's (FD)
#: Relative error of a velocity taken from one such step: the elbow's arc turns by
#: w SPLIT_DT = 5e-6 rad over it (chord against tangent at the start).
STEP_REL = 1e-5


def _elbow_motion(w, dt=SPLIT_DT):
    """Pure arm-angle motion at rate w (rad/s) over dt from Q_BENT: the joint velocity
    and the elbow's velocity from forward kinematics of the two commands (not the
    module)."""
    pose = ROBOT.fk(Q_BENT)
    a0, cfg = ROBOT.arm_angle(Q_BENT), ROBOT.config(Q_BENT)
    q1 = np.array(ROBOT.ik_q(pose, a0 + w * dt, cfg)[0])
    kp0, kp1 = ROBOT.key_points(Q_BENT), ROBOT.key_points(q1)
    np.testing.assert_allclose(kp1[[0, 2, 3]], kp0[[0, 2, 3]], atol=EXACT)  # only the elbow
    return (q1 - Q_BENT) / dt, (kp1[1] - kp0[1]) / dt, kp0


def test_arm_angle_part_splits_s_s_hand_computed():
    w = 0.5
    qd_alpha, v_elbow, kp = _elbow_motion(w)
    shoulder, elbow, wrist = kp[0], kp[1], kp[2]
    # The elbow turns about the shoulder-wrist axis: speed |w| rho.
    axis = (wrist - shoulder) / np.linalg.norm(wrist - shoulder)
    rho = np.linalg.norm(np.cross(elbow - shoulder, axis))
    speed = np.linalg.norm(v_elbow)
    assert speed == pytest.approx(abs(w) * rho, rel=STEP_REL)
    # A point 0.5 m ahead of the elbow along its motion (perpendicular to both elbow
    # links: their closest point is the elbow) and one behind it.
    ahead = elbow + 0.5 * v_elbow / speed
    behind = elbow - 0.5 * v_elbow / speed
    eta = P.braking_share
    t_a = np.max(np.abs(qd_alpha) / ((1.0 - eta) * ROBOT.max_acceleration))
    res = separation(ROBOT, Q_BENT, qd_alpha, [ahead, behind], P, qd_alpha=qd_alpha)
    assert res.alpha_stopping_time == pytest.approx(t_a, rel=EXACT)
    t_r, v_h = P.reaction_time, P.human_speed
    for link in (1, 2):
        # Towards the point ahead: S_h over T_r + T_alpha, S_r, half the stop's travel.
        assert res.speed_towards[link, 0] == pytest.approx(speed, rel=STEP_REL)
        expected = v_h * (t_r + t_a) + speed * t_r + 0.5 * t_a * speed + CONST
        assert res.protective[link, 0] == pytest.approx(expected, rel=STEP_REL)
        # Away from the point behind: the escape costs nothing.
        assert res.speed_towards[link, 1] == pytest.approx(-speed, rel=STEP_REL)
        assert res.protective[link, 1] == pytest.approx(v_h * t_r + CONST, abs=STEP_REL)
    # The base-shoulder and wrist-flange links do not move with the arm angle.
    np.testing.assert_allclose(res.protective[[0, 3]], v_h * t_r + CONST, atol=STEP_REL)
    np.testing.assert_allclose(res.s_s[[0, 3]], 0.0, atol=STEP_REL)
    # Without the split the same velocity counts as task motion: every joint's speed
    # on the lever arms, for the wrist-flange link too, and the escape pays.
    whole = separation(ROBOT, Q_BENT, qd_alpha, [ahead, behind], P)
    assert np.all(whole.s_s[3] > 0.01)
    assert np.all(whole.protective[1:3, 1] > res.protective[1:3, 1] + 0.1)


def test_arm_angle_part_with_task_motion_and_full_braking_share():
    # One control cycle's step: the points the arm angle does not move stay to the
    # IK's rounding over 50 ms (below separation.STILL).
    qd_alpha, _, kp = _elbow_motion(0.5, 0.05)
    qd_task = np.array([0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # joint 1 alone
    point = kp[3] + np.array([0.6, 0.0, 0.0])
    res = separation(ROBOT, Q_BENT, qd_task + qd_alpha, [point], P, qd_alpha=qd_alpha)
    # The task's stopping time: joint 1 braking at eta of its acceleration limit.
    t_task = 0.2 / (P.braking_share * ROBOT.max_acceleration[0])
    np.testing.assert_allclose(res.stopping_time[1:], t_task, rtol=EXACT)
    assert res.stopping_time[0] == 0.0
    # eta = 1 leaves the elbow no deceleration: a moving elbow cannot stop in the plan.
    full = SSMParameters(braking_share=1.0)
    res = separation(ROBOT, Q_BENT, qd_alpha, [point], full, qd_alpha=qd_alpha)
    assert res.alpha_stopping_time == np.inf
    assert np.all(np.isfinite(res.protective[[0, 3]]))
    assert alpha_stopping_time(ROBOT, np.zeros(7), 1.0) == 0.0


def test_arm_angle_part_hand_computed_and_errors():
    qd_alpha, _, _ = _elbow_motion(0.5)
    q1 = Q_BENT + qd_alpha * SPLIT_DT
    np.testing.assert_allclose(
        arm_angle_part(ROBOT, q1, Q_BENT, SPLIT_DT), qd_alpha, rtol=1e-6, atol=1e-6
    )
    # Task motion only (the arm angle unchanged: the same arm angle at another pose).
    pose = ROBOT.fk(Q_BENT)
    pose[0, 3] += 0.01
    q2 = np.array(ROBOT.ik_q(pose, ROBOT.arm_angle(Q_BENT), ROBOT.config(Q_BENT))[0])
    part = arm_angle_part(ROBOT, q2, Q_BENT, 0.05)
    np.testing.assert_allclose(part, 0.0, atol=1e-9)
    with pytest.raises(InputError, match="dt: must be > 0"):
        arm_angle_part(ROBOT, q1, Q_BENT, 0.0)
    with pytest.raises(InputError, match=r"q: expected shape \(\.\.\., 7\)"):
        arm_angle_part(ROBOT, q1[:6], Q_BENT, 0.05)
    with pytest.raises(InputError, match="q, q_prev: expected shape"):
        arm_angle_part(ROBOT, np.stack([q1, q1]), Q_BENT, 0.05)
    with pytest.raises(InputError, match="qd_alpha: expected shape"):
        separation(ROBOT, Q_BENT, qd_alpha, [[1.0, 0.0, 0.0]], P, qd_alpha=np.zeros(6))
