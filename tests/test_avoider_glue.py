"""The control step's cheap paths equal the general ones they stand for (seeded)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from elbowroom import Robot, SafetyVolume
from elbowroom.control.avoider import Avoider
from elbowroom.control.inputs import InputReader
from elbowroom.control.result import StepResult
from elbowroom.control.speed_guard import SpeedGuard
from elbowroom.experiments.scenarios import paper_experiment

ROBOT = Robot.iiwa7()
#: Random joint vectors per check.
N_RANDOM = 400
#: Sample time of the guards' searches, s (the paper's 50-60 ms class: boxes of cm).
DT = 0.05


def _fields(res) -> dict:
    return {f.name: getattr(res, f.name) for f in dataclasses.fields(StepResult)}


def test_trusted_result_is_the_constructors():
    sc = paper_experiment(n_samples=40)
    av = Avoider(sc.robot, sc.dt, sc.pole, sc.safety, "exact", preferred=sc.preferred,
                 config=sc.config)  # fmt: skip
    for i in range(sc.n_steps):
        res = av.step(sc.poses[i], sc.obstacles[i])
        # every field set, nothing else; equal to (and printed as) the constructor's
        assert set(vars(res)) == {f.name for f in dataclasses.fields(StepResult)}
        ref = StepResult(**_fields(res))
        assert repr(res) == repr(ref)
        with pytest.raises(dataclasses.FrozenInstanceError):
            res.ok = False  # type: ignore[misc]
    assert StepResult._trusted(**_fields(ref)) == ref


def test_screen_is_continuous_limit_within_and_inside():
    # SpeedGuard.screen's one pass: the same q as continuous, the same excess as
    # limit's, the same answers as within and inside_position_limits, or None where
    # those decide (no last command, a turn to unwrap, a NaN).
    rng = np.random.default_rng(20261219)
    guard = SpeedGuard(ROBOT, 0.01, 2)
    q0, checks = guard.screen(np.zeros(7))
    assert checks is None and q0.tolist() == [0.0] * 7
    limit = (ROBOT.max_speed * 0.01).tolist()
    seen = {"within": 0, "outside": 0, "inside": 0, "beyond": 0, "none": 0}
    for i in range(N_RANDOM):
        last = rng.uniform(ROBOT.lower, ROBOT.upper)
        guard.last_q = last
        q = last + rng.normal(size=7) * rng.choice([1e-3, 0.02, 0.5])
        if i % 7 == 3:
            q[int(rng.integers(7))] += 2.0 * math.pi  # a turn to unwrap
        if i % 11 == 5:
            q[int(rng.integers(7))] = math.nan
        if i % 5 == 1:  # on a speed limit exactly
            j = int(rng.integers(7))
            q[j] = last[j] + limit[j]
        got, checks = guard.screen(q)
        want = guard.continuous(q)
        np.testing.assert_array_equal(got, want)
        if checks is None:
            seen["none"] += 1
            assert not np.all(np.abs(q - last) <= math.pi)
            continue
        excess = max(abs(a - b) / v for a, b, v in zip(q.tolist(), last.tolist(), limit,
                                                        strict=True))  # fmt: skip
        assert checks == (excess, guard.within(got), guard.inside_position_limits(got))
        seen["within" if checks[1] else "outside"] += 1
        seen["inside" if checks[2] else "beyond"] += 1
    assert min(seen.values()) > 20, seen


@pytest.mark.parametrize("k", [3, 40])
def test_in_range_counts_what_it_drops(k):
    rng = np.random.default_rng(k)
    reader = InputReader(0.01, False, 0.2, 1.0, 0.0, True)
    segs = rng.uniform(-1.2, 1.2, size=(k, 2, 3))
    segs[0, 1] = 0.0  # an end at the origin
    segs[1, 0, 2] = math.nan
    keep, bad = reader._in_range(segs)
    want = np.all(np.abs(segs) <= 1.0, axis=(1, 2)) & ~np.any(np.all(segs == 0.0, axis=2), 1)
    np.testing.assert_array_equal(keep, want)
    assert bad == int(np.count_nonzero(~want)) or (bad is None and k > 16)


def test_dropped_count_with_confidence_and_garbage():
    # The count comes from the range test, or (with confidences) from the mask.
    from elbowroom.control.inputs import ObstacleFrame

    av = Avoider(ROBOT, 0.01, 1.0, SafetyVolume(0.1, 0.2), "paper")
    pose = ROBOT.fk(np.array([0.2, 0.7, 0.1, -1.3, 0.2, 0.5, 0.0]))
    segs = np.array([[[0.5, 0.2, 0.5], [0.5, 0.3, 0.5]], [[9.0, 0, 0], [9.0, 0, 1]],
                     [[0.4, 0.2, 0.5], [0.0, 0.0, 0.0]]])  # fmt: skip
    res = av.step(pose, segs)
    assert res.dropped == 2 and "obstacles_dropped" in res.flags
    res = av.step(pose, ObstacleFrame(segs, confidence=[0.0, 1.0, 1.0]))
    assert res.dropped == 3
    res = av.step(pose, segs[:1])
    assert res.dropped == 0 and "obstacles_dropped" not in res.flags


def test_compiled_range_test_is_the_plain_one():
    # _kernels.fastinputs.in_range (element_kept compiled) against the plain-float loop
    # (the same function), on NaN, Inf, out-of-range, boundary and origin elements.
    from elbowroom._kernels import load
    from elbowroom.control import inputs as I

    kern = load("fastinputs")
    if kern is None:
        pytest.skip("numba not installed")
    rng = np.random.default_rng(20261221)
    for case in range(200):
        k = int(rng.integers(0, 12))
        segs = rng.uniform(-1.3, 1.3, size=(k, 2, 3))
        mask = rng.random((k, 2, 3))
        segs[mask < 0.03] = math.nan
        segs[(mask > 0.03) & (mask < 0.05)] = -math.inf
        segs[(mask > 0.05) & (mask < 0.08)] = 1.0  # on the limit: kept
        if k and case % 3 == 0:
            segs[int(rng.integers(k)), int(rng.integers(2))] = 0.0
        for drop in (True, False):
            keep = np.empty(k, dtype=bool)
            bad = kern.in_range(segs, 1.0, drop, keep)
            want = [I.element_kept(*row, 1.0, drop) for row in segs.reshape(k, 6).tolist()]
            assert keep.tolist() == want and bad == want.count(False), case
            reader = InputReader(0.01, False, 0.2, 1.0, 0.0, drop)
            reader._kernel = None  # the plain-float way
            ref, ref_bad = reader._in_range(segs)
            assert ref.tolist() == want and ref_bad in (None, bad), case


def _moving_poses(rng, n):
    """A joint path at constant speed with noise of a random size, and its poses."""
    q0 = rng.uniform(ROBOT.lower * 0.8, ROBOT.upper * 0.8)
    speed = rng.normal(size=7) * 0.01
    noise = rng.normal(size=(n, 7)) * rng.choice([1e-7, 1e-6, 1e-3, 0.03])
    qs = q0 + np.arange(n)[:, None] * speed + noise
    return qs, ROBOT.fk(qs)


def _speed_excess(guard, last):
    """The speed guard's excess of a joint vector relative to ``last`` (the general way)."""

    def excess(q):
        return float(np.max(np.abs(guard.continuous(q) - last) / (ROBOT.max_speed * DT)))

    return excess


def test_compiled_guard_searches_are_the_python_ones():
    # The speed guard's scan (fastdp.speed_scan), the acceleration guard's scan
    # (fastdp.accel_scan) and bisection (fastdp.accel_bisect) against the same guards
    # with the compiled searches off (their Python loops), on random command histories.
    from elbowroom.control.accel_guard import AccelGuard
    from elbowroom.control.filter import CriticallyDampedFilter

    fast, slow = AccelGuard(ROBOT, DT, 2), AccelGuard(ROBOT, DT, 2)
    if fast._fastdp is None:
        pytest.skip("numba not installed")
    slow._fastdp = None
    sg_fast, sg_slow = SpeedGuard(ROBOT, DT, 2), SpeedGuard(ROBOT, DT, 2)
    sg_slow._fastdp = None
    rng = np.random.default_rng(20261222)
    seen = {"inside": 0, "outside": 0, "limited": 0, "unwrapped": 0}
    for case in range(120):
        qs, poses = _moving_poses(rng, 4)
        for g in (fast, slow):
            g.push(None)
            for q in qs[:3]:
                g.push(q)
        last = qs[2].copy()
        if case % 5 == 0:
            last[0] += 2.0 * math.pi  # a turn to unwrap
            seen["unwrapped"] += 1
        for g in (sg_fast, sg_slow):
            g.last_q = last
        rows = poses[3].tolist()
        alpha = float(ROBOT.arm_angle(qs[2]))
        cands = alpha + np.linspace(-0.05, 0.05, 41)
        box = fast.box()
        got, want = fast._scan(rows, cands, box), slow._scan(rows, cands, box)
        np.testing.assert_array_equal(got, want, err_msg=f"accel scan {case}")
        seen["inside"] += int(got.sum())
        seen["outside"] += int((~got).sum())
        ik_f = sg_fast._ik_function(rows)
        ik_s = sg_slow._ik_function(rows)
        exc = _speed_excess(sg_fast, last)
        assert sg_fast._scan(ik_f, cands.tolist(), exc) == sg_slow._scan(ik_s, cands.tolist(),
                                                                           exc), case  # fmt: skip
        here = float(ROBOT.arm_angle(qs[3]))  # the anchor: the path's own arm angle
        target = here + float(rng.normal()) * 0.3
        q_t, st = ROBOT.ik_q(poses[3], target, 2)
        res = []
        for g in (fast, slow):
            filt = CriticallyDampedFilter(5.0, DT, alpha)
            res.append(g.limit(filt, rows, here, here, target, np.array(q_t), st,
                               sg_fast.continuous, last))  # fmt: skip
        assert res[0][0] == res[1][0] and res[0][2:] == res[1][2:], case
        np.testing.assert_array_equal(res[0][1], res[1][1])
        seen["limited"] += bool(res[0][3])
    assert min(seen.values()) > 3, seen
