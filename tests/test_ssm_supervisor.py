"""Supervised closed loops, scripted and random: slowing, protective stop, resume, joint
limits, the free elbow, garbage frames. Separations are checked by dense sampling of the
capsules here, not with elbowroom.ssm.separation."""

from itertools import pairwise

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from elbowroom import Avoider, InputError, ObstacleFrame, Robot, SafetyVolume

try:  # the subpackage layout (issue 12), else the flat one
    from elbowroom.experiments.randomized import random_scenario
except ImportError:
    from elbowroom.experiments.randomized import random_scenario
from elbowroom.ssm import (
    HALTED,
    RUNNING,
    SSMParameters,
    Supervisor,
    TaskPath,
    run_supervised,
    separation,
)
from elbowroom.ssm.separation import arm_angle_part

ROBOT = Robot.iiwa7()
DT = 0.05
P = SSMParameters()
LIMIT_TOL = 1e-9  # relative, as the supervisor's own check (rounding only)
SAMPLING = 2e-3  # dense sampling of the capsule axes, m
REST = 1e-12  # rad/s: "at rest"
RATE_TOL = 1e-9  # rates are computed in float arithmetic: rounding only
Q0 = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.9, 0.0])


def _line_path(speed, duration, q0=Q0, start=-0.3):
    """Flange translating along base +y at ``speed`` (m/s) from ``start`` (m) beside
    fk(q0), orientation constant (within reach for |y| <= 0.4 m)."""
    p0 = ROBOT.fk(q0)
    times = np.arange(0.0, duration + 1e-9, DT)
    poses = np.repeat(p0[None], len(times), 0)
    poses[:, 1, 3] += start + speed * times
    return TaskPath(times, poses)


def _reference(method, q0=Q0):
    """The inner step at q0's arm angle and configuration (so the start is q0)."""
    a0, cfg = float(ROBOT.arm_angle(q0)), int(ROBOT.config(q0))
    return Avoider(
        ROBOT, DT, 1.0, SafetyVolume(0.1, 0.2), method, preferred=a0, config=cfg,
        hardware_stage=False,  # the supervisor keeps the limits itself
    )  # fmt: skip


def _dense_separation(q, humans, n=201):
    """Capsule distances (4, K) by sampling both axes (independent of the module)."""
    ends = np.vstack([np.zeros(3), ROBOT.key_points(q)])
    u = np.linspace(0.0, 1.0, n)[:, None]
    out = np.empty((4, len(humans)))
    for i in range(4):
        pa = ends[i] + u * (ends[i + 1] - ends[i])
        for k, (h0, h1) in enumerate(humans):
            pb = h0 + u * (h1 - h0)
            d = np.min(np.linalg.norm(pa[:, None] - pb[None], axis=-1))
            out[i, k] = d - P.link_radii[i] - P.human_radius
    return out


def _assert_within_limits(qs):
    qs = np.asarray(qs)
    assert np.all(np.isfinite(qs))
    assert np.all(qs >= ROBOT.lower - 1e-9) and np.all(qs <= ROBOT.upper + 1e-9)
    qd = np.diff(qs, axis=0) / DT
    assert np.all(np.abs(qd) <= ROBOT.max_speed * (1 + LIMIT_TOL))
    acc = np.diff(qd, axis=0) / DT
    assert np.all(np.abs(acc) <= ROBOT.max_acceleration * (1 + LIMIT_TOL))


def _run(sup, frames):
    out = []
    for k, frame in enumerate(frames):
        out.append(sup.step(frame, k * DT))
    return out


@pytest.mark.parametrize(
    ("method", "share", "start"),
    [("none", P.braking_share, 1.6), ("exact", P.braking_share, 1.6), ("none", 0.1, 3.2)],
)
def test_hand_approaching_flange_slows_stops_and_resumes(method, share, start):
    # The flange moves at 0.3 m/s along +y; a hand starts ``start`` m ahead on that
    # line, comes towards it at 2 m/s (ISO 13855's hand speed) until it is 0.4 m from
    # the flange's start, waits, leaves. With a braking share of 0.1 the rate may
    # change by about 0.1 per cycle: the stop takes ~10 cycles and must be planned
    # (S_p holds the braking time and distance).
    path = _line_path(0.3, 2.0)
    params = SSMParameters(braking_share=share)
    sup = Supervisor(_reference(method), path, params)
    hand = path.pose(0.0)[:3, 3] + [0.0, start, 0.0]
    t_in = (start - 0.4) / 2.0
    frames, hands = [], []
    for k in range(180):
        t = k * DT
        vel = [0, -2.0, 0] if t < t_in else ([0, 2.0, 0] if 3.5 <= t < 5.0 else [0, 0, 0])
        if k:
            hand = hand + np.asarray(vel) * DT
        hands.append(hand.copy())
        frames.append(hand[None].copy())
    res = _run(sup, frames)
    rates = np.array([r.rate for r in res])
    qs = np.array([r.q for r in res])
    _assert_within_limits(qs)
    # Per pair: S by dense sampling against S_p of the command without the
    # supervisor's braking plan (a lower bound of its own S_p).
    # The arm angle's part of each step's velocity split off (the elbow's escape is
    # stopped by its own braking, not by the task's).
    parts = [np.zeros(7)] + [arm_angle_part(ROBOT, b.q, a.q, DT) for a, b in pairwise(res)]
    inside = np.array([
        np.any(_dense_separation(r.q, np.repeat(h[None, None], 2, 1))
               < separation(ROBOT, r.q, r.qd, h[None], params, qd_alpha=part).protective
               - SAMPLING)
        for r, h, part in zip(res, hands, parts, strict=True)
    ])  # fmt: skip
    assert inside.any()  # the hand does come within S_p
    first = int(np.argmax(inside))
    # Slowed before, at rest (flange and task) from the first sample inside S_p on.
    assert np.any((rates[:first] > 0.0) & (rates[:first] < 1.0))
    assert any("slowed" in r.flags for r in res[:first])
    for k in np.nonzero(inside)[0]:
        assert rates[k] == 0.0
        flange_speed = np.linalg.norm(ROBOT.fk(qs[k])[:3, 3] - ROBOT.fk(qs[k - 1])[:3, 3]) / DT
        assert flange_speed <= 1e-9
        if method == "none":
            assert np.all(np.abs(res[k].qd) <= REST)
    # Resumed after the hand left, at full rate again.
    later = rates[first + 1 :]
    assert later.max() == 1.0
    # (Slowed to rest inside S_p, or a protective stop and "resumed".)
    k_res = next(k for k in range(first, len(res)) if rates[k] > 0.0)
    assert k_res > first and res[-1].stop == RUNNING
    assert res[-1].progress == path.duration  # the task was completed


def test_hand_at_wrist_protective_stop_and_hysteresis():
    path = _line_path(0.15, 4.0)
    sup = Supervisor(_reference("none"), path, P)
    frames = []
    present = (1.0, 2.0)  # s: the hand appears at the wrist, then is gone
    for k in range(120):
        t = k * DT
        if present[0] <= t < present[1]:
            wrist = ROBOT.key_points(sup._q)[2] if sup._q is not None else None
            frames.append((wrist + np.array([0.0, 0.05, 0.0]))[None])  # ahead on the path
        else:
            frames.append(np.empty((0, 3)))
        res = sup.step(frames[-1], t)
        frames[-1] = res
    res = frames
    stops = np.array([r.stop for r in res])
    rates = np.array([r.rate for r in res])
    _assert_within_limits([r.q for r in res])
    k_in = int(present[0] / DT)
    assert "protective_stop" in res[k_in].flags
    assert stops[k_in + 1] != RUNNING and np.all(stops[k_in + 3 : int(present[1] / DT)] == HALTED)
    # At rest within a few cycles (the joint accelerations checked above), for as long
    # as the hand is there.
    assert np.all(rates[k_in + 3 : int(present[1] / DT)] == 0.0)
    # Hysteresis: no resume before resume_delay after the hand has left.
    k_out = int(present[1] / DT)
    k_res = next(k for k in range(k_out, len(res)) if "resumed" in res[k].flags)
    assert (k_res - k_out) * DT >= P.resume_delay - 1e-9
    assert rates[k_res:].max() == 1.0


#: When the forearm of the elbow test appears, s.
HAND_AT = 0.5


def _elbow_hand_run(method):
    path = _line_path(0.15, 4.0)
    sup = Supervisor(_reference(method), path, P)
    res = []
    hand = None
    for k in range(60):
        t = k * DT
        if t >= HAND_AT and hand is None:
            elbow = ROBOT.key_points(sup._q)[1]
            hand = elbow + np.array([[0.0, 0.0, 0.12], [0.0, 0.25, 0.12]])
        res.append(sup.step(np.empty((0, 2, 3)) if hand is None else hand[None], t))
    return res, hand


def test_elbow_keeps_escaping_while_flange_stopped():
    # A forearm lying over the elbow, along the path: the flange comes to rest (slowed
    # to rate 0 or a protective stop), the free elbow (exact) moves away from it, the
    # rigid one (none) does not move at all.
    rigid, hand = _elbow_hand_run("none")
    free, _ = _elbow_hand_run("exact")
    for res in (rigid, free):
        _assert_within_limits([r.q for r in res])
    # (after the hand appears: the runs start at rest, rate 0 at the first cycle)
    halted = [r for k, r in enumerate(free) if k * DT >= HAND_AT and r.rate == 0.0]
    assert len(halted) >= 10
    flanges = np.array([ROBOT.fk(r.q)[:3, 3] for r in halted])
    assert np.abs(flanges - flanges[0]).max() <= 1e-9  # the flange stays
    alphas = np.array([ROBOT.arm_angle(r.q) for r in halted])
    assert np.ptp(alphas) > 0.1  # the elbow moves
    d = [_dense_separation(r.q, hand[None]).min() for r in halted]
    assert d[-1] > d[0] + 0.05  # away from the hand
    still = [r for k, r in enumerate(rigid) if k * DT >= HAND_AT and r.rate == 0.0]
    assert len(still) >= 10 and all(np.all(np.abs(r.qd) <= REST) for r in still[3:])
    assert free[-1].progress >= rigid[-1].progress


def test_path_into_a_joint_limit_stops_inside():
    # Joint 1 turns from 2.4 rad at 0.5 rad/s; its limit is 170 deg = 2.967 rad.
    times = np.arange(0.0, 3.0 + 1e-9, DT)
    q_path = np.repeat(Q0[None], len(times), 0)
    q_path[:, 0] = 2.4 + 0.5 * times
    path = TaskPath(times, ROBOT.fk(q_path))
    sup = Supervisor(_reference("none"), path, P)
    res = _run(sup, [np.empty((0, 3))] * len(times))
    qs = np.array([r.q for r in res])
    _assert_within_limits(qs)
    assert res[-1].rate == 0.0 and res[-1].progress < path.duration
    assert qs[-1, 0] > ROBOT.upper[0] - 0.05  # stopped near the limit, inside it
    assert any("joint_limit" in r.flags and r.limit_joint == 0 for r in res)


def test_progress_equals_time_without_people():
    # Already moving at the start: the nominal task.
    sc = random_scenario(3, n_samples=60)
    sc = sc.replace(obstacles=np.empty((sc.n_steps, 0, 2, 3)))
    for method in ("none", "exact"):
        run = run_supervised(sc, method, initial_rate=1.0)
        np.testing.assert_allclose(run.progress, sc.times, atol=1e-12)
        assert run.throughput == pytest.approx(1.0, abs=1e-12)
        assert np.all(run.rate == 1.0) and np.all(run.stop == RUNNING)


def test_start_at_rest_without_people_ramps_up_to_the_nominal_rate():
    # The default start: at rest; the rate rises every cycle (by at most the rate step
    # the acceleration limits allow) to 1 and stays there, never stopped.
    sc = random_scenario(3, n_samples=60)
    sc = sc.replace(obstacles=np.empty((sc.n_steps, 0, 2, 3)))
    for method in ("none", "exact"):
        run = run_supervised(sc, method)
        assert run.rate[0] == 0.0 and run.progress[0] == 0.0
        assert np.all(np.diff(run.rate) > -RATE_TOL)
        assert run.rate[-1] == pytest.approx(1.0, abs=RATE_TOL)
        assert np.all(run.progress <= sc.times + 1e-12) and np.all(run.stop == RUNNING)
        ramp = int(np.argmax(run.rate >= 1.0 - RATE_TOL))
        assert 1 < ramp < sc.n_steps // 2
        np.testing.assert_allclose(np.diff(run.progress[ramp:]), sc.dt, atol=1e-12)
        _assert_within_limits(run.q)
        assert 0.0 < 1.0 - run.throughput < ramp * sc.dt / sc.times[-1]


def test_stale_data_stops():
    path = _line_path(0.15, 4.0)
    sup = Supervisor(_reference("none"), path, P)
    res = [sup.step(np.empty((0, 3)), 0.0)]
    res += [sup.step(None, k * DT) for k in range(1, 30)]
    assert "stale" in res[-1].flags and res[-1].stop == HALTED
    _assert_within_limits([r.q for r in res])


def test_constructor_errors():
    path = _line_path(0.3, 1.0)
    with pytest.raises(InputError, match="reference: expected an Avoider"):
        Supervisor(object(), path)
    with pytest.raises(InputError, match="path: expected a TaskPath"):
        Supervisor(_reference("none"), lambda s: np.eye(4))
    with pytest.raises(InputError, match="ssm: expected SSMParameters"):
        Supervisor(_reference("none"), path, {"human_speed": 2.0})
    with pytest.raises(InputError, match=r"initial_rate: must be in \[0, 1\]"):
        Supervisor(_reference("none"), path, initial_rate=2.0)
    with pytest.raises(InputError, match="method: expected one of"):
        run_supervised(random_scenario(0, n_samples=5), "rigid")


GARBAGE = [
    None,
    "garbage",
    np.full((2, 2, 3), np.nan),
    np.zeros((1, 3)),
    np.full((1, 3), 1e9),
    np.ones((2, 4)),
]


@settings(max_examples=12)
@given(st.integers(0, 2**31 - 1), st.sampled_from(["none", "paper", "exact"]))
def test_random_scenes_with_garbage_frames(seed, method):
    """No command outside any limit; a link moves closer to a person and is inside S_p
    at the command only where no arm angle at the pose within the limits avoids it,
    braking ("vetoed" with no safe candidate, or "off_path")."""
    rng = np.random.default_rng(seed)
    q0 = rng.uniform(ROBOT.lower * 0.6, ROBOT.upper * 0.6)
    q0[3] = -abs(q0[3]) - 0.3  # away from the stretched elbow
    direction = rng.normal(size=3)
    path = TaskPath(*_line(q0, direction / np.linalg.norm(direction) * rng.uniform(0.05, 0.4)))
    sup = Supervisor(_reference(method, q0), path, P)
    n_h = int(rng.integers(1, 3))
    centre = ROBOT.fk(q0)[:3, 3]
    humans = centre + rng.uniform(-0.9, 0.9, size=(n_h, 2, 3))
    velocity = rng.normal(size=(n_h, 1, 3))
    velocity *= rng.uniform(0.0, 2.0) / np.linalg.norm(velocity, axis=-1, keepdims=True)
    prev = None
    qs = []
    for k in range(40):
        humans = humans + velocity * DT
        clean = rng.random() > 0.25
        frame = humans.copy() if clean else GARBAGE[int(rng.integers(len(GARBAGE)))]
        if not clean and rng.random() < 0.3:
            frame = ObstacleFrame(humans.copy(), timestamp=k * DT - 1.0)  # stale
        res = sup.step(frame, k * DT)
        qs.append(res.q)
        if prev is not None and clean:
            # S_p of the command without the supervisor's braking plan (a lower bound
            # of its own S_p): pairs inside it are inside the supervisor's too.
            qd_alpha = arm_angle_part(ROBOT, res.q, prev.q, DT)
            sp = separation(ROBOT, res.q, res.qd, humans, P, qd_alpha=qd_alpha).protective
            before = _dense_separation(prev.q, humans)
            after = _dense_separation(res.q, humans)
            towards = (after < sp - SAMPLING) & (after < before - 2 * SAMPLING)
            if towards.any():
                assert "vetoed" in res.flags or "off_path" in res.flags, res.flags
        prev = res
    _assert_within_limits(qs)


def _line(q0, offset):
    times = np.arange(0.0, 2.0 + 1e-9, DT)
    p0 = ROBOT.fk(q0)
    poses = np.repeat(p0[None], len(times), 0)
    poses[:, :3, 3] += (times / times[-1])[:, None] * offset
    return times, poses


LEAN = SSMParameters(  # docs/ssm/lean.toml
    reaction_time=0.05, human_uncertainty=0.0, robot_uncertainty=0.0,
    link_radii=(0.0, 0.0, 0.0, 0.0), human_radius=0.0,
)  # fmt: skip


@pytest.mark.parametrize(
    ("index", "method", "params", "elbow"),
    [(47, "exact", P, True), (1, "paper", P, True), (23, "none", P, False),
     (8, "paper", LEAN, True)],
)  # fmt: skip
def test_evaluate_scenes_never_move_closer_inside(index, method, params, elbow):
    # evaluate --ssm's scenes (seed 0) where the previous supervisor moved closer to a
    # person inside S_p or lowered a negative margin. 47 (exact) and 1 (paper): a
    # person at the elbow, the elbow escaping; the escape turned towards an element
    # while inside its protective distance and the braking elbow kept moving closer
    # (30 and 4 samples); now the elbow's stop is planned (and near a person it can
    # stop within one cycle, whatever the next frame shows). 23 (none): the person
    # inside S_p at the start, the robot braking from its nominal speed at the planned
    # share for two cycles (1 sample); now a protective stop brakes at the whole
    # acceleration limits and is at rest after one. 8 (paper, lean): the paper's
    # safety volume jumps (0.212 -> -0.009 m for a 5 mrad step), the margin rule was
    # skipped by a Lipschitz filter (1 sample); now it is evaluated at every command.
    from elbowroom.experiments.evaluate_ssm import ssm_metrics
    from elbowroom.experiments.randomized import DEFAULT_DT, scenario_seed

    sc = random_scenario(scenario_seed(0).spawn(index + 1)[index], 300, DEFAULT_DT)
    run = run_supervised(sc, method, params)
    metrics = ssm_metrics(sc, run, params)
    assert metrics["towards_inside"] == 0
    assert metrics["negative_towards"] == 0
    if elbow:
        assert run.flag_count("vetoed") + run.flag_count("limited") > 0  # the elbow was busy
    _assert_within_limits(run.q)
