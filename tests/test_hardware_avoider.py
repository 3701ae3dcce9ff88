"""The hardware stage inside the control step (``Avoider(..., hardware_stage=True)``).

The executed command (``StepResult.q``) must stay within the joint position, speed,
acceleration and jerk limits (checked by finite differences at the control rate, the
record's ``qd``/``qdd``/``jerk``, against the robot's limits) for every method, except
steps the stage flags (``"hardware_fallback"``: the certified stop, itself within the
limits); the acceleration guard flags the arm angles it changes.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from elbowroom import Avoider, Robot, SafetyVolume, paper_experiment, run
from elbowroom.control.accel_guard import ACCEL_FRACTION, AccelGuard
from elbowroom.control.accel_plan import ACCEL_PLAN_FRACTION, _brake_step
from elbowroom.control.exact import ExactMethod, _component_bounds
from elbowroom.control.foresight import FORESEE_STEPS
from elbowroom.control.limit_check import limit_excess
from elbowroom.control.method import StepContext
from elbowroom.errors import ConfigError, InputError
from elbowroom.experiments.randomized import (
    DEFAULT_DT,
    DEFAULT_SAMPLES,
    random_scenario,
    scenario_seed,
)
from elbowroom.experiments.simulation import RunRecord, command_derivatives
from elbowroom.safety.arcs import TWO_PI, ArcSet
from elbowroom.safety.feasible import alpha_rate_bound

ROBOT = Robot.iiwa7()
SV = SafetyVolume(0.1, 0.2)
DT = 0.06
POSE = np.array([[-1.0, 0, 0, 0.5], [0, 1, 0, -0.2], [0, 0, -1, 0.2], [0, 0, 0, 1]])
#: Finite differences of samples of a trajectory within the limits score <= 1
#: (control.limit_check.limit_excess); Ruckig holds its limits to 1e-12 absolute, the third
#: difference at 50-60 ms divides rounding of ~1e-16 rad by dt^3 ~ 2e-4: far below this.
FD_REL = 1e-6
#: Margin slack of the exact method's certified arcs (as tests/test_exact.py).
MARGIN_SLACK = 1e-4
#: Random scenarios of the evaluation checked for every method.
N_RANDOM = 20
#: Rounding of closed-form values.
EXACT = 1e-12
#: Worst margin (m) of the fast sweeping obstacle with the exact method's acceleration
#: plan: measured -0.025 m with it, -0.131 m without (the guard alone).
SWEEP_WORST = -0.06
#: An obstacle accelerating towards the elbow from rest (m/s^2) and the worst margins
#: (m) with and without the foresight: measured -0.0025 m (1 negative sample) with it,
#: -0.173 m (7) without.
FORESIGHT_ACCEL = 0.8
FORESIGHT_WORST = -0.05
#: Samples of the hindsight bound's test scenario (scenario 3 of the evaluation, 3.6 s).
BOUND_SAMPLES = 60


def _within(q, dt, robot=ROBOT, skip=()):
    """Every finite difference of ``q`` (N, 7) within the limits, except the differences
    that involve a sample of ``skip`` (flagged)."""
    q = np.asarray(q)
    bad = np.zeros(len(q), dtype=bool)
    for i in skip:
        bad[i : i + 4] = True  # the differences ending at i..i+3 use sample i
    qd, qdd, jerk = command_derivatives(q, dt)
    keep = ~bad
    assert np.all(q >= robot.lower) and np.all(q <= robot.upper)
    assert np.all(np.abs(qd[keep]) <= robot.max_speed * (1 + FD_REL))
    assert np.all(np.abs(qdd[keep]) <= robot.max_acceleration * (1 + FD_REL))
    assert np.all(np.abs(jerk[keep]) <= robot.max_jerk * (1 + FD_REL))


# ------------------------------------------------------------------------- settings


def test_hardware_stage_is_on_by_default_and_validated():
    av = Avoider(ROBOT, DT, 0.2, SV)
    assert av.hardware_stage is True and av.settings["hardware_stage"] is True
    with pytest.raises(InputError, match="hardware_stage: expected True or False, got 1"):
        Avoider(ROBOT, DT, 0.2, SV, hardware_stage=1)
    with pytest.raises(ConfigError, match=r"avoider\.hardware_stage: expected True or False"):
        av.configure(hardware_stage="yes")
    assert av.hardware_stage is True  # unchanged after the error


def test_configure_switches_the_stage_mid_run_without_a_jump():
    av = Avoider(ROBOT, DT, 5.0, SV, "exact", hardware_stage=False)
    qs = [av.step(POSE, np.empty((0, 3))).q for _ in range(5)]
    av.configure(hardware_stage=True)
    qs += [av.step(POSE, np.empty((0, 3))).q for _ in range(5)]
    av.configure(pole=2.0)  # the stage's state carries over
    qs += [av.step(POSE, np.empty((0, 3))).q for _ in range(5)]
    _within(qs, DT)


# ------------------------------------------------------------------------- limits


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), method=st.sampled_from(["paper", "exact", "none"]))
def test_limits_held_on_random_obstacles_that_jump_every_cycle(seed, method):
    """Obstacle points drawn anew every cycle around the elbow (the worst input for
    the exact method's escapes): the executed command stays within every limit."""
    rng = np.random.default_rng(seed)
    av = Avoider(ROBOT, DT, 5.0, SV, method)
    pe = ROBOT.key_points(ROBOT.ik(POSE, 0.0).q)[1]
    qs, fallback = [], []
    for i in range(40):
        pts = pe + rng.normal(0.0, 0.15, (int(rng.integers(0, 4)), 3))
        res = av.step(POSE, pts)
        qs.append(res.q)
        if "hardware_fallback" in res.flags:
            fallback.append(i)
    _within(qs, DT, skip=fallback)


def test_limits_held_when_the_target_reverses_at_full_speed():
    """The pose sweeps back and forth with its rate reversing at once: the executed
    command brakes within the acceleration and jerk limits."""
    av = Avoider(ROBOT, DT, 0.2, SV, "none")
    qs = []
    y = -0.2
    for i in range(80):
        y += 0.03 if (i // 20) % 2 == 0 else -0.03  # 0.5 m/s, reversing every 20 steps
        pose = POSE.copy()
        pose[1, 3] = y
        res = av.step(pose, np.empty((0, 3)))
        qs.append(res.q)
        assert "hardware_fallback" not in res.flags
    _within(qs, DT)
    # the reversal costs tracking, reported (the record's tracking error): nonzero
    ex = limit_excess(np.asarray(qs), DT, ROBOT)
    assert ex.acceleration.max() > 0.1  # the stage did brake at a real acceleration


@pytest.mark.parametrize("method", ["paper", "exact", "none"])
def test_paper_experiment_within_the_limits(method):
    sc = paper_experiment()
    rec = run(sc, method, hardware_stage=True)
    _within(rec.q, sc.dt, skip=rec.meta["hardware_fallback_samples"])
    # the record's derivatives are the finite differences of its q
    qd, qdd, jerk = command_derivatives(rec.q, sc.dt)
    assert np.array_equal(rec.qd, qd) and np.array_equal(rec.qdd, qdd)
    assert np.array_equal(rec.jerk, jerk)


def _random(i):
    return random_scenario(scenario_seed(0).spawn(N_RANDOM)[i], DEFAULT_SAMPLES, DEFAULT_DT)


@pytest.mark.parametrize("i", range(N_RANDOM))
def test_random_scenarios_within_the_limits_for_every_method(i):
    sc = _random(i)
    for method in ("paper", "exact", "none"):
        rec = run(sc, method, hardware_stage=True, preview=method == "exact")
        _within(rec.q, sc.dt, sc.robot, skip=rec.meta["hardware_fallback_samples"])


# ------------------------------------------------------------------------- exact


def test_exact_with_the_stage_never_enters_a_sweeping_obstacle_unflagged():
    """tests/test_exact.py's sweeping obstacle with the stage on: every executed command
    keeps the margin, or the step says why (its acceleration was limited or demanded,
    or the stage fell back)."""
    q0 = ROBOT.ik(POSE, 0.0).q
    ps, pe, pw, _ = ROBOT.key_points(q0)
    n = np.cross(pe - ps, pw - pe)
    n /= np.linalg.norm(n)
    av = Avoider(ROBOT, DT, 5.0, SV, "exact")
    qs = []
    reasons = {"accel_limited", "accel_demanded", "hardware_fallback"}
    for i in range(300):
        p = pe + (0.6 - 0.002 * i) * n
        res = av.step(POSE, p[None])
        qs.append(res.q)
        assert res.margin >= -MARGIN_SLACK or reasons & set(res.flags), (i, res.margin)
        assert ROBOT.config(res.q) == av.config
    _within(qs, DT)
    assert res.margin > 0.0


def test_exact_closed_loop_scenarios_keep_the_margin_or_flag_it():
    """The closed-loop random scenarios of tests/test_exact.py (evaluation seed 0) with
    the stage: a negative margin where the stage-free method kept it is flagged."""
    reasons = {"accel_limited", "accel_demanded", "hardware_fallback"}
    for index in (3, 17):
        sc = random_scenario(np.random.SeedSequence(0).spawn(1000)[index])
        free = run(sc, "exact", hardware_stage=False)
        av = Avoider(sc.robot, sc.dt, sc.pole, sc.safety, "exact", preferred=sc.preferred,
                     config=sc.config)  # fmt: skip
        flagged = False
        for k in range(sc.n_steps):
            res = av.step(sc.poses[k], sc.obstacles[k])
            flagged = flagged or bool(reasons & set(res.flags))
            if res.margin < -MARGIN_SLACK and free.margin[k] >= -MARGIN_SLACK:
                assert flagged, (index, k)


# ------------------------------------------------------------------------- guard


def test_accel_guard_box_is_the_acceleration_limit():
    """Hand-computed: at rest the box is +-ACCEL_FRACTION a_max dt^2 around the last
    command (inside the speed box), a joint outside the position limits is clipped."""
    g = AccelGuard(ROBOT, DT, 2)
    assert not g.active
    q = np.zeros(7)
    g.push(q)
    g.push(q)
    assert g.active
    lo, hi = g.box()
    half = ACCEL_FRACTION * ROBOT.max_acceleration * DT**2
    assert np.allclose(hi, half) and np.allclose(lo, -half)
    probe = np.zeros(7)
    probe[3] = 2.0 * half[3]
    assert g.excess(probe) == pytest.approx(1.0)
    assert g.excess(np.zeros(7)) == pytest.approx(-1.0)
    g.push(None)
    assert not g.active


def test_accel_guard_flags_a_jump_of_the_arm_angle():
    """The preferred arm angle jumps by 1 rad under a fast filter: the guard shortens the
    steps (flagged), the commands' second differences stay in the box, and the elbow
    still gets there."""
    av = Avoider(ROBOT, DT, 50.0, SV, "none", preferred=0.0)
    for _ in range(4):
        av.step(POSE, np.empty((0, 3)))
    free = Avoider(ROBOT, DT, 50.0, SV, "none", preferred=0.0, hardware_stage=False)
    for _ in range(4):
        free.step(POSE, np.empty((0, 3)))
    av.configure(preferred=1.0)
    free.configure(preferred=1.0)
    out = [av.step(POSE, np.empty((0, 3))) for _ in range(60)]
    ref = [free.step(POSE, np.empty((0, 3))) for _ in range(2)]
    assert out[0].alpha_f == ref[0].alpha_f == 0.0  # the filter's first step: 0
    assert "accel_limited" in out[1].flags and "accel_limited" not in ref[1].flags
    assert 0.0 < out[1].alpha_f < ref[1].alpha_f  # shortened, same direction
    assert abs(out[-1].alpha_f - 1.0) < 1e-3
    _within([r.q for r in out], DT)


# ------------------------------------------------------------------------- records


def test_run_record_saves_the_derivatives_and_reads_old_files(tmp_path):
    sc = paper_experiment(n_samples=30)
    rec = run(sc, "paper")
    path = rec.save_npz(tmp_path / "run.npz")
    back = RunRecord.load_npz(path)
    for k in ("qd", "qdd", "jerk"):
        assert np.array_equal(getattr(back, k), getattr(rec, k))
    # a file written before the derivatives existed: computed from q on load
    with np.load(path) as data:
        old = {k: data[k] for k in data.files if k not in ("qd", "qdd", "jerk")}
    np.savez(tmp_path / "old.npz", **old)
    back = RunRecord.load_npz(tmp_path / "old.npz")
    assert np.array_equal(back.qdd, rec.qdd)
    # a malformed optional array is refused, naming it
    bad = dict(old, qd=np.zeros((30, 6)))
    np.savez(tmp_path / "bad.npz", **bad)
    with pytest.raises(InputError, match="array 'qd' has shape"):
        RunRecord.load_npz(tmp_path / "bad.npz")


def test_command_derivatives_hand_computed():
    q = np.zeros((5, 7))
    q[:, 0] = [0.0, 1.0, 4.0, 9.0, 16.0]  # t^2 at dt = 1: qd 2t - 1, qdd 2, jerk 0
    qd, qdd, jerk = command_derivatives(q, 1.0)
    assert qd[:, 0].tolist() == [0.0, 1.0, 3.0, 5.0, 7.0]
    assert qdd[:, 0].tolist() == [0.0, 0.0, 2.0, 2.0, 2.0]
    assert jerk[:, 0].tolist() == [0.0, 0.0, 0.0, 0.0, 0.0]
    qd, qdd, jerk = command_derivatives(q, 0.5)
    assert qdd[4, 0] == 8.0


# ------------------------------------------------------------------------- planning


def test_brake_step_hand_computed():
    """Steps shrinking by dv stop within the distance: from 3 dv, 3 + 2 + 1 = 6 dv."""
    assert _brake_step(6.0, 1.0) == pytest.approx(3.0, abs=EXACT)
    assert _brake_step(0.0, 1.0) == 0.0
    assert _brake_step(6e-3, 1e-3) == pytest.approx(3e-3, abs=EXACT)


def _exact_method(plan):
    return ExactMethod(
        ROBOT, SV, dt=DT, pole=5.0, preferred=0.0, config=2, strict=False, max_range=3.0,
        required_margin=0.03, joint_margin=0.0, arc_tol=1e-4, max_alpha_rate=float("inf"),
        max_alpha_accel=float("inf"), report_configs=False, target_inset=0.1, lookahead=0.2,
        singularity_margin=0.1, return_pole=0.2, plan_acceleration=plan,
    )  # fmt: skip


def test_plan_step_brakes_before_an_arc_end_and_leaves_a_closing_one():
    """Hand-checked against the plan's rules at POSE: a step at the rate limit towards
    a fixed arc end 0.01 rad away shrinks to what can still stop there; an arc end that
    closes by 0.02 rad per step on an elbow at rest 0.02 rad away moves the elbow away
    before it arrives, by at most the acceleration's share of a step."""
    m = _exact_method(True)
    flange = ROBOT._flange(POSE)
    acc = ACCEL_PLAN_FRACTION * alpha_rate_bound(m._accel_robot[0], flange, 0.0, 2)
    dv = acc * DT * DT
    lim = 0.05
    # moving up at lim, an arc end 0.01 rad ahead: brake (never past the end)
    s = m._plan_step(flange, 0.0, -lim, lim, -1.0, 0.01, lim)
    assert s == pytest.approx(max(_brake_step(0.01, dv), lim - dv), abs=EXACT)
    assert s < lim
    # at rest, the upper end 0.02 rad away closing by 0.02 rad per step: move away now,
    # so as to be able to match the end's speed before it arrives
    m.reset()
    m._plan_step(flange, 0.0, 0.0, 0.0, -1.0, 0.04, lim)  # remembers the bounds
    s = m._plan_step(flange, 0.0, 0.0, 0.0, -1.0, 0.02, lim)
    assert s == pytest.approx(-0.02 + _brake_step(0.02, dv), abs=EXACT)
    assert -dv <= s < 0.0  # away, within the acceleration bound
    # without the plan the same call is never made: plan_acceleration is off by default
    assert _exact_method(False).plan_acceleration is False


def test_exact_with_the_stage_leaves_a_sweeping_obstacle_early():
    """tests/test_exact.py's sweeping obstacle, faster (0.33 m/s towards the elbow) with
    the stage on: the method plans with the acceleration limits and starts the escape
    before the obstacle arrives; without the plan (the escape starting at the closing
    arc end, the acceleration guard clipping it) the margin fell to -0.131 m over 21
    steps, with it to -0.025 m over 9 (measured)."""
    q0 = ROBOT.ik(POSE, 0.0).q
    ps, pe, pw, _ = ROBOT.key_points(q0)
    n = np.cross(pe - ps, pw - pe)
    n /= np.linalg.norm(n)

    def sweep(plan):
        av = Avoider(ROBOT, DT, 5.0, SV, "exact")
        av._arm.plan_acceleration = plan
        out = [av.step(POSE, (pe + (0.6 - 0.02 * i) * n)[None]) for i in range(50)]
        _within([r.q for r in out], DT, skip=[i for i, r in enumerate(out)
                                               if "hardware_fallback" in r.flags])  # fmt: skip
        return np.array([r.margin for r in out])

    planned, unplanned = sweep(True), sweep(False)
    assert planned.min() > SWEEP_WORST  # fails without the plan (unplanned.min() -0.131)
    assert unplanned.min() < SWEEP_WORST  # the case does test the plan
    assert np.sum(planned < 0) < np.sum(unplanned < 0)


def test_plan_is_on_with_the_stage_only():
    assert Avoider(ROBOT, DT, 5.0, SV, "exact")._arm.plan_acceleration is True
    free = Avoider(ROBOT, DT, 5.0, SV, "exact", hardware_stage=False)
    assert free._arm.plan_acceleration is False
    free.configure(hardware_stage=True)
    assert free._arm.plan_acceleration is True


def test_hindsight_bound_of_the_price():
    """The benchmark's hindsight bound (benchmarks/hardware_avoider.py --bound): with
    no acceleration at all the path never leaves the preferred arm angle (the ``none``
    method's margins, independently computed by ``run``); with the acceleration limits
    it is never better than with the speed limits alone."""
    root = str(Path(__file__).resolve().parents[1])
    if root not in sys.path:
        sys.path.insert(0, root)
    from benchmarks.hardware_avoider import hindsight_shares

    sc = random_scenario(scenario_seed(0).spawn(4)[3], BOUND_SAMPLES, DEFAULT_DT)
    held = np.mean(run(sc, "none", hardware_stage=False).margin < 0.0)
    speed, still = hindsight_shares(sc, accel_scale=0.0)
    assert still == pytest.approx(held, abs=EXACT)
    assert speed < still  # this scenario needs the arm angle to move
    speed1, accel1 = hindsight_shares(sc)
    assert speed1 == speed and speed <= accel1 <= still


def test_component_bounds_hand_computed():
    """The joint-limit arc around an angle as unwrapped bounds: a plain arc, one through
    pi seen from either side, and the degenerate cases (outside, full circle)."""
    assert _component_bounds(ArcSet([(-1.0, 0.5)]), 0.0) == (-1.0, 0.5)
    through = ArcSet([(2.5, np.pi), (-np.pi, -2.5)])  # 2.5 .. 2 pi - 2.5 through pi
    lo, hi = _component_bounds(through, 3.0)
    assert lo == pytest.approx(2.5, abs=EXACT) and hi == pytest.approx(TWO_PI - 2.5, abs=EXACT)
    lo, hi = _component_bounds(through, -3.0)
    assert lo == pytest.approx(2.5 - TWO_PI, abs=EXACT) and hi == pytest.approx(-2.5, abs=EXACT)
    assert _component_bounds(ArcSet([(-1.0, 0.5)]), 2.0) == (-np.inf, np.inf)
    assert _component_bounds(ArcSet.full(), 0.3) == (-np.inf, np.inf)


def _approach(acc, steps, monkeypatch):
    """Margins and results of the exact method with the stage while one point
    accelerates from rest towards the elbow (0.7 m away along the arm plane's normal)."""
    import elbowroom.control.foresight as foresight

    monkeypatch.setattr(foresight, "FORESEE_STEPS", steps)
    q0 = ROBOT.ik(POSE, 0.0).q
    ps, pe, pw, _ = ROBOT.key_points(q0)
    n = np.cross(pe - ps, pw - pe)
    n /= np.linalg.norm(n)
    av = Avoider(ROBOT, DT, 5.0, SV, "exact")
    out = [av.step(POSE, (pe + (0.7 - 0.5 * acc * (i * DT) ** 2) * n)[None]) for i in range(60)]
    _within([r.q for r in out], DT, skip=[i for i, r in enumerate(out)
                                           if "hardware_fallback" in r.flags])  # fmt: skip
    return np.array([r.margin for r in out]), out


def test_foresight_leaves_an_accelerating_obstacle_earlier(monkeypatch):
    """An obstacle that accelerates towards the elbow: its observed acceleration tells
    the foresight it will arrive sooner than its velocity says; the elbow leaves
    earlier (flag "foreseen"), within every limit. Without the foresight (horizon 0)
    the margin falls far lower."""
    seen, res = _approach(FORESIGHT_ACCEL, FORESEE_STEPS, monkeypatch)
    blind, res0 = _approach(FORESIGHT_ACCEL, 0, monkeypatch)
    assert seen.min() > FORESIGHT_WORST > blind.min()
    assert np.sum(seen < 0.0) < np.sum(blind < 0.0)
    assert any("foreseen" in r.flags for r in res)
    assert not any("foreseen" in r.flags for r in res0)


def test_foresight_stays_inside_the_joint_limit_arc():
    """An obstacle closing on the elbow at rest: the foresight moves it away, unless the
    joint-limit arc it is in leaves no room (then the planned step stands)."""
    m = _exact_method(True)
    flange = ROBOT._flange(POSE)
    q0 = ROBOT.ik(POSE, 0.0).q
    ps, pe, pw, _ = ROBOT.key_points(q0)
    n = np.cross(pe - ps, pw - pe)
    n /= np.linalg.norm(n)
    frames = [(pe + d * n)[None, None].repeat(2, axis=1) for d in (0.40, 0.34, 0.28)]
    ctx = StepContext(POSE, flange, frames[2], False, None, None, [])
    lim = 0.05
    free = []
    for within in ((-np.inf, np.inf), (-1e-12, 1e-12)):
        m.reset()
        m._foresight._prev2, m._foresight._last_step = frames[0], 0.0
        free.append(m._foresight.choose(ctx, frames[1], 0.0, 0.0, 0.0, lim, within))
    assert free[0] != 0.0 and abs(free[0]) <= lim  # moves away
    assert free[1] == 0.0  # no room inside the joint-limit arc: the planned step


# --------------------------------------------------------------- the foresight's predictor

#: Rounding of the predictor's normal equations on these few exact sequences (their
#: terms ~1e-2, the ridge 1e-9 of the mean diagonal; measured below ~1e-8).
AR_TOL = 1e-6
#: A sinusoid sampled 20 times a period, two whole periods in the window (so that the
#: window's mean is the sinusoid's offset exactly).
AR_SAMPLES_PER_PERIOD = 20
AR_WINDOW = 40


def _ar_backends():
    """(name, fit, predict) of the numpy references and, with numba, the kernels."""
    from elbowroom.control.foresight import _ar_fit_numpy, _ar_predict_numpy

    out = [("numpy", _ar_fit_numpy, _ar_predict_numpy)]
    try:
        import numba  # noqa: F401
    except ImportError:  # pragma: no cover - numba is a test dependency
        return out
    from elbowroom._kernels import fastgeom_numba as fg  # a broken kernel fails here

    def fit(frames, *args):  # every column
        return fg.foresee_fit(frames, np.arange(frames.shape[1]), *args)

    return [*out, ("numba", fit, fg.foresee_predict)]


def _sinusoids(n, start=0):
    """Frames (n, 6) of two points whose coordinates are offsets plus sinusoids of one
    frequency (amplitudes and phases differ), t = start .. start + n - 1 samples."""
    w = 2.0 * np.pi / AR_SAMPLES_PER_PERIOD
    t = np.arange(start, start + n, dtype=float)[:, None]
    amp = np.array([0.1, 0.05, 0.2, 0.15, 0.0, 0.08])
    phase = np.array([0.0, 1.0, 2.0, 0.5, 0.0, 3.0])
    offset = np.array([0.5, -0.2, 0.9, 0.4, 0.3, 1.1])
    return offset + amp * np.sin(w * t + phase)


@pytest.mark.parametrize("backend", range(2))
def test_ar_fit_of_one_frequency_is_its_recurrence(backend):
    """A sinusoid of angular step w obeys y[t] = 2 cos(w) y[t-1] - y[t-2] (hand-computed):
    AR(2) finds these coefficients, and the prediction continues the sinusoids."""
    backends = _ar_backends()
    if backend >= len(backends):
        pytest.skip("numba not installed")
    _, fit, predict = backends[backend]
    frames = np.ascontiguousarray(_sinusoids(AR_WINDOW))
    coef = fit(frames, 2, 1e-9, 1e-9)
    w = 2.0 * np.pi / AR_SAMPLES_PER_PERIOD
    assert coef == pytest.approx([2.0 * np.cos(w), -1.0], abs=AR_TOL)
    ahead = predict(frames, coef, 12, np.inf)
    assert ahead == pytest.approx(_sinusoids(12, AR_WINDOW), abs=AR_TOL)


@pytest.mark.parametrize("backend", range(2))
def test_ar_prediction_capped_at_the_hand_speed(backend):
    """A point moving at 3 m/s along x (AR(2) (2, -1): a line continued exactly) is
    predicted at most max_step * h away from its last position, along its line; a
    standing one (nothing moves: the fit is zero) stays where it is."""
    backends = _ar_backends()
    if backend >= len(backends):
        pytest.skip("numba not installed")
    _, fit, predict = backends[backend]
    dt = 0.05
    t = np.arange(10, dtype=float)[:, None]
    frames = np.hstack([np.array([0.1, 0.2, 0.3]) + t * np.array([3.0 * dt, 0.0, 0.0]),
                        np.broadcast_to([0.4, 0.5, 0.6], (10, 3))])  # fmt: skip
    frames = np.ascontiguousarray(frames)
    ahead = predict(frames, np.array([2.0, -1.0]), 4, 2.0 * dt)
    h = np.arange(1, 5, dtype=float)
    assert ahead[:, 0] == pytest.approx(frames[-1, 0] + 2.0 * dt * h, abs=EXACT)
    assert ahead[:, 1:3] == pytest.approx(np.broadcast_to(frames[-1, 1:3], (4, 2)), abs=EXACT)
    still = np.ascontiguousarray(np.broadcast_to([0.4, 0.5, 0.6], (12, 3)))
    coef = fit(still, 4, 1e-9, 1e-9)
    assert np.all(coef == 0.0)
    held = np.broadcast_to(still[-1], (3, 3))  # (to the rounding of the window's mean)
    assert predict(still, coef, 3, 0.1) == pytest.approx(held, abs=EXACT)


def test_ar_kernels_match_their_numpy_references():
    """The compiled fit and prediction against the numpy references on seeded random
    oscillations of 4 segments (24 coordinates), every window length the foresight uses."""
    backends = _ar_backends()
    if len(backends) < 2:
        pytest.skip("numba not installed")
    (_, fit0, pred0), (_, fit1, pred1) = backends
    rng = np.random.default_rng(7)
    t = np.arange(80, dtype=float)[:, None] * 0.05
    period, phase = rng.uniform(1, 3, 24), rng.uniform(0, 6, 24)
    frames = rng.uniform(-1, 1, 24) + 0.2 * np.sin(2 * np.pi * t / period + phase)
    for n in (8, 20, 80):
        f = np.ascontiguousarray(frames[-n:])
        order = min(14, n - 4)
        c0, c1 = fit0(f, order, 1e-9, 1e-9), fit1(f, order, 1e-9, 1e-9)
        # (ill-conditioned coefficients differ more than the predictions they make)
        assert pred1(f, c1, 12, 0.1) == pytest.approx(pred0(f, c0, 12, 0.1), abs=AR_TOL)


def test_ar_fit_kernel_reads_the_fit_columns_in_place():
    """The compiled fit on a subset of the columns (the foresight's FORESEE_FIT_POINTS of
    8 points) is the fit of their copy, bitwise, and the reference's to the rounding."""
    try:
        from elbowroom._kernels import fastgeom_numba as fg
    except ImportError:  # pragma: no cover - numba is a test dependency
        pytest.skip("numba not installed")
    from elbowroom.control.foresight import _ar_fit_numpy, _fit_columns

    rng = np.random.default_rng(11)
    t = np.arange(80, dtype=float)[:, None] * 0.05
    frames = rng.uniform(-1, 1, 24) + 0.2 * np.sin(2 * np.pi * t / rng.uniform(1, 3, 24))
    cols = _fit_columns(8)
    assert cols.tolist() == [0, 1, 2, 6, 7, 8, 15, 16, 17, 21, 22, 23]
    assert _fit_columns(2).tolist() == list(range(6))  # few points: all of them
    sub = np.ascontiguousarray(frames[:, cols])
    inplace = fg.foresee_fit(frames, cols, 14, 1e-9, 1e-9)
    copied = fg.foresee_fit(sub, np.arange(12), 14, 1e-9, 1e-9)
    assert np.array_equal(inplace, copied)
    ref = _ar_fit_numpy(sub, 14, 1e-9, 1e-9)
    pred = fg.foresee_predict(frames, inplace, 12, 0.1)
    assert pred == pytest.approx(fg.foresee_predict(frames, ref, 12, 0.1), abs=AR_TOL)


def test_predictor_window_fills_and_restarts_on_a_new_element_count():
    """The foresight's window: None until FORESEE_MIN_FRAMES frames, then the filled rows
    oldest first (at most FORESEE_WINDOW); another element count starts it again."""
    from elbowroom.control.foresight import FORESEE_MIN_FRAMES, FORESEE_WINDOW

    m = _exact_method(True)._foresight
    one = np.zeros((1, 2, 3))
    for i in range(FORESEE_MIN_FRAMES - 1):
        assert m._remember_frame(one + i) is None
    rows = m._remember_frame(one + FORESEE_MIN_FRAMES - 1)
    assert rows.shape == (FORESEE_MIN_FRAMES, 6)
    assert rows[:, 0].tolist() == list(range(FORESEE_MIN_FRAMES))
    for i in range(FORESEE_MIN_FRAMES, FORESEE_WINDOW + 5):
        rows = m._remember_frame(one + i)
    assert rows.shape == (FORESEE_WINDOW, 6) and rows[-1, 0] == FORESEE_WINDOW + 4
    assert rows[0, 0] == 5
    assert m._remember_frame(np.zeros((2, 2, 3))) is None  # two elements: a new window
    assert m._remember_frame(np.zeros((0, 2, 3))) is None  # none: nothing to predict
    m.reset()
    assert m._frames is None and m._n_frames == 0


#: The foresight's step on the numpy backend against the compiled one: the same IK and
#: margins, the predictor's references to their rounding (AR_TOL on the predictions,
#: m; a step is a clip or a brake of these, rad).
BACKEND_STEP_TOL = 1e-9


def test_foresight_numpy_path_takes_the_compiled_step(monkeypatch):
    """An obstacle closing on the elbow at constant speed, observed for 12 frames (the AR
    predictor runs): the foresight's step on the numpy backend (Python scoring loop,
    numpy fit) equals the compiled one, and it moves the elbow (a candidate wins)."""
    import elbowroom.control.foresight as foresight

    flange = ROBOT._flange(POSE)
    q0 = ROBOT.ik(POSE, 0.0).q
    ps, pe, pw, _ = ROBOT.key_points(q0)
    n = np.cross(pe - ps, pw - pe)
    n /= np.linalg.norm(n)
    frames = [(pe + (0.60 - 0.04 * i) * n)[None, None].repeat(2, axis=1) for i in range(12)]
    real = foresight._fastgeom.get_backend
    steps = []
    for backend in ("numba", "numpy"):
        monkeypatch.setattr(foresight._fastgeom, "get_backend", lambda name, b=backend: real(b))
        m = _exact_method(True)._foresight
        for f in frames[:-1]:
            m._remember_frame(f)
        m._prev2, m._last_step = frames[-3], 0.0
        ctx = StepContext(POSE, flange, frames[-1], False, None, None, [])
        steps.append(m.choose(ctx, frames[-2], 0.0, 0.0, 0.0, 0.05, (-np.inf, np.inf)))
    assert steps[0] != 0.0
    assert steps[1] == pytest.approx(steps[0], abs=BACKEND_STEP_TOL)


def test_stop_candidates_brake_to_their_targets():
    """The stop-at-target candidates (compiled): at its target at rest, nothing moves; a
    target 0.3 rad away is approached with step changes within dv (their changes within
    dj), steps within lim, and reached at rest within 40 samples (0.3 rad at dv = 0.004
    rad needs ~2 sqrt(0.3 / 0.004) = 17.3 samples), overshooting by at most 0.02 rad.
    (The brake ignores the jerk bound: with dj = dv / 2 it overshoots by ~0.1 rad and
    circles the target; the arm angle's dj / dv is ~0.4-0.7 on the iiwa at 50 ms.)"""
    pytest.importorskip("numba")
    from elbowroom._kernels.fastgeom_numba import foresee_stops

    lim, dv, dj, n_h = 0.05, 0.004, 0.004, 40
    still = foresee_stops(0.2, 0.0, 0.0, np.array([0.2]), lim, dv, dj, n_h)
    assert np.all(still == 0.0)
    steps = foresee_stops(0.2, 0.0, 0.0, np.array([0.5, -0.1]), lim, dv, dj, n_h)
    for row, goal in zip(steps, (0.5, -0.1), strict=True):
        accel = np.diff(np.concatenate([[0.0], row]))
        assert np.all(np.abs(row) <= lim)
        assert np.all(np.abs(accel) <= dv * (1 + EXACT))
        assert np.all(np.abs(np.diff(np.concatenate([[0.0], accel]))) <= dj * (1 + EXACT))
        path = 0.2 + np.cumsum(row)
        assert path[-1] == pytest.approx(goal, abs=1e-3) and abs(row[-1]) < 1e-3
        assert np.all((path - 0.2) * np.sign(goal - 0.2) <= abs(goal - 0.2) + 0.02)  # overshoot


def test_foresee_scores_stop_rows_that_cannot_win():
    # The scoring kernel with a best key to beat chooses the row, with its key, that the
    # full scores choose (the caller's rule: the smaller (count, depth, -worst) tuple, ties
    # keep the earlier); rows stopped early get (H + 1, inf, inf) and could not have won.
    fg = pytest.importorskip("elbowroom._kernels.fastgeom_numba", reason="numba not installed")
    kern = fg.foresee_scores
    sc = paper_experiment()
    robot, sv = sc.robot, sc.safety
    rng = np.random.default_rng(7)
    h = 12
    stopped_any = False
    for k in range(0, 900, 45):
        alpha0 = float(robot.arm_angle(robot.ik(sc.poses[k], 0.0, sc.config).q))
        steps = rng.uniform(-0.03, 0.03, (9, h))
        horizon = np.ascontiguousarray(sc.obstacles[k : k + h])
        radius = np.zeros(horizon.shape[1])
        args = (robot.geometry, np.ascontiguousarray(sc.poses[k]), int(sc.config), alpha0,
                steps, horizon, radius, sv.r_min, sv.r_max, -4.0, 4.0)  # fmt: skip
        full = list(zip(*(x.tolist() for x in kern(*args, h + 1, np.inf, np.inf)), strict=True))
        # (a depth of 0 half the time: then the worst margin decides)
        best0 = (
            int(rng.integers(0, 4)),
            float(rng.choice([0.0, rng.uniform(0.0, 0.2)])),
            float(rng.uniform(-0.2, 0.2)),
        )
        cut = list(zip(*(x.tolist() for x in kern(*args, *best0)), strict=True))

        def choose(keys, best=best0):
            pick = None
            for i, key in enumerate(keys):
                if key < best:
                    pick, best = i, key
            return pick, best

        assert choose(cut) == choose(full)
        best = best0
        for f, c in zip(full, cut, strict=True):
            if c != f:
                assert c == (h + 1, np.inf, np.inf) and not f < best
                stopped_any = True
            best = min(best, f)
    assert stopped_any  # the early stop was exercised


# ------------------------------------------------- the acceleration guard's elbow short cut


def _paper_records(method, n=400):
    """(q bytes, alpha_f, flags) of the first ``n`` steps of the paper experiment."""
    sc = paper_experiment(n_samples=n)
    av = Avoider(sc.robot, sc.dt, sc.pole, sc.safety, method, preferred=sc.preferred,
                 config=sc.config)  # fmt: skip
    out = []
    for i in range(n):
        r = av.step(sc.poses[i], sc.obstacles[i])
        out.append((r.q.tobytes(), r.alpha_f, r.flags))
    return out


@pytest.mark.parametrize("method", ["paper", "exact"])
def test_elbow_shortcut_changes_nothing(monkeypatch, method):
    """Where the pose's own elbow joint leaves the acceleration box (the paper task
    asks A4, which no arm angle changes, for more: "accel_demanded"), the guard returns without the
    search, as the search would: the same commands, bit for bit; and the short cut is
    taken on that run."""
    import importlib.util

    if importlib.util.find_spec("numba") is None:
        pytest.skip("numba not installed (the short cut needs the compiled search)")
    taken = []
    real = AccelGuard._elbow_outside

    def counted(self, q, box):
        out = real(self, q, box)
        taken.append(out)
        return out

    monkeypatch.setattr(AccelGuard, "_elbow_outside", lambda self, q, box: False)
    without = _paper_records(method)
    monkeypatch.setattr(AccelGuard, "_elbow_outside", counted)
    with_ = _paper_records(method)
    assert sum(taken) > 20
    assert with_ == without
    assert any("accel_demanded" in f for _, _, f in with_)


def test_elbow_outside_unwraps_and_clips_as_the_search():
    """_elbow_outside on hand-made joints: inside, outside, a turn away from the last
    command (unwrapped back), beyond the joint limit (clipped first); False without
    the compiled search."""
    robot = Robot.iiwa7()
    guard = AccelGuard(robot, 0.05, 0)
    if guard._fastdp is None:
        pytest.skip("numba not installed")
    last = np.array([0.1, 0.5, 0.0, -1.2, 0.0, 0.3, 0.0])
    guard.push(last)
    lo, hi = np.full(7, -np.inf), np.full(7, np.inf)
    lo[3], hi[3] = -1.25, -1.15
    box = (lo, hi)
    q = last.copy()
    assert not guard._elbow_outside(q, box)
    q[3] = -1.3
    assert guard._elbow_outside(q, box)
    q[3] = -1.2 + 2.0 * np.pi  # a whole turn away: unwrapped to -1.2, inside
    assert not guard._elbow_outside(q, box)
    q[3] = -2.4  # outside [-2.3, -2.0] itself, but clipped to the limit -2.094: inside
    lo[3], hi[3] = -2.3, -2.0
    assert robot.lower[3] > -2.3
    assert not guard._elbow_outside(q, box)
    hi[3] = -2.2  # the clipped joint outside
    assert guard._elbow_outside(q, box)
    guard._fastdp = None
    assert not guard._elbow_outside(q, box)


@pytest.mark.parametrize("compiled", [True, False])
def test_speed_guard_elbow_shortcut_changes_nothing(monkeypatch, compiled):
    """Where the pose's own elbow joint steps faster than its limit (the paper task, about
    a quarter of its samples), the speed guard skips the arm-angle search, which would
    find none: the same commands, bit for bit, compiled and with the plain-float IK."""
    import elbowroom._kernels as kernels
    from elbowroom.control.speed_guard import SpeedGuard

    if compiled and kernels.load("fastdp") is None:
        pytest.skip("numba not installed")
    if not compiled:  # the guards' plain-float IK (the step's geometry stays compiled)
        for name in ("fastik", "fastdp"):
            monkeypatch.setitem(kernels._LOADED, name, (None, ImportError("no numba")))
    n = 300 if compiled else 120
    real = SpeedGuard._elbow_too_fast
    taken = []

    def counted(self, q):
        out = real(self, q)
        taken.append(out)
        return out

    monkeypatch.setattr(SpeedGuard, "_elbow_too_fast", lambda self, q: False)
    without = _paper_records("paper", n)
    monkeypatch.setattr(SpeedGuard, "_elbow_too_fast", counted)
    with_ = _paper_records("paper", n)
    assert sum(taken) > 10
    assert with_ == without


def test_speed_guard_elbow_too_fast_branches():
    """_elbow_too_fast on hand-made joints: within, beyond the limit, a turn away (left to
    the search); False where the scan would use another compiled loop."""
    robot = Robot.iiwa7()
    from elbowroom.control.speed_guard import SpeedGuard

    guard = SpeedGuard(robot, 0.05, 0)
    if guard._fastdp is None:
        pytest.skip("numba not installed")
    last = np.array([0.1, 0.5, 0.0, -1.2, 0.0, 0.3, 0.0])
    guard.last_q = last
    step = robot.max_speed[3] * 0.05
    q = last.copy()
    q[3] += 0.5 * step
    assert not guard._elbow_too_fast(q)
    q[3] = last[3] + 1.5 * step
    assert guard._elbow_too_fast(q)
    q[3] = last[3] + 2.0 * np.pi  # a turn: the search's general way decides
    assert not guard._elbow_too_fast(q)
    q[3] = last[3] + 1.5 * step
    guard._fastdp = None
    assert not guard._elbow_too_fast(q)
