"""Tests of the jerk-limited hardware stage (Ruckig) and the finite-difference limit check."""

from __future__ import annotations

import math

import numpy as np
import pytest
import ruckig
from hypothesis import given, settings
from hypothesis import strategies as st

from elbowroom import Robot
from elbowroom.control.hardware import (
    POSITION_MARGIN,
    HardwareStage,
    _stop_extrema,
    _stop_reach,
    _stop_segments,
    _stop_state,
    _stopping_distance,
    stopping_distance,
)
from elbowroom.control.limit_check import limit_excess
from elbowroom.control.stage_limits import LIMIT_RTOL
from elbowroom.control.stage_result import RESULT_RAISED, StageFlag
from elbowroom.errors import InputError

# -- tolerances ----------------------------------------------------------------------
# Ruckig holds velocity, acceleration and jerk limits to 1e-12 absolute (its README);
# relative slack on limits of order 1..400.
LIMIT_REL = 1e-9
# Finite differences of samples within the limits score <= 1; the third difference of
# positions ~1 rad at dt = 1 ms divided by dt^3 amplifies rounding (1e-16 / 1e-9) to
# ~1e-7 rad/s^3 against a limit of 400: relative 1e-9, with margin.
FD_REL = 1e-6
# Ruckig's final-position accuracy (its test suite: 1e-8).
RUCKIG_POS = 1e-8
# Ruckig replanning every cycle along an exact constant-speed target: it reports Finished
# each cycle and runs ahead by 1.25e-8 rad per cycle at 1.57 rad/s (measured: 6.2e-6 rad
# after 500 cycles of 1 ms; relative 8e-6 of the speed). Bound over 500 cycles.
RUCKIG_TRACK = 1e-5
# Velocity and acceleration Ruckig leaves at the end of a stop: rounding (measured 2e-16).
AT_REST = 1e-12
# Numerical integration of the analytic stopping profile (10^6 steps): relative error.
INTEGRATION_REL = 1e-5

ROBOT = Robot.iiwa7()
DT = 0.001


def _stage(dt: float = DT, robot: Robot = ROBOT, q0=None) -> HardwareStage:
    stage = HardwareStage(robot, dt)
    stage.reset(np.zeros(7) if q0 is None else q0)
    return stage


def _within_limits(states: np.ndarray, robot: Robot = ROBOT) -> None:
    q, qd, qdd = states[:, 0], states[:, 1], states[:, 2]
    assert np.all(q >= robot.lower) and np.all(q <= robot.upper)
    assert np.all(np.abs(qd) <= robot.max_speed * (1 + LIMIT_REL))
    assert np.all(np.abs(qdd) <= robot.max_acceleration * (1 + LIMIT_REL))


def _fd_within(q: np.ndarray, dt: float, robot: Robot = ROBOT) -> None:
    ex = limit_excess(q, dt, robot)
    assert ex.worst <= 1.0 + FD_REL, (ex.speed, ex.acceleration, ex.jerk)


# ----------------------------------------------------------------------------- limits


@settings(max_examples=25)
@given(
    seed=st.integers(0, 2**32 - 1),
    dt=st.sampled_from([0.001, 0.004, 0.01, 0.06]),
    spread=st.floats(0.01, 1.5),
)
def test_limits_held_on_random_targets(seed, dt, spread):
    """Random targets, some outside the position limits: every state within every limit."""
    rng = np.random.default_rng(seed)
    q0 = rng.uniform(ROBOT.lower, ROBOT.upper) * 0.9
    stage = _stage(dt, q0=q0)
    targets = q0 + rng.normal(0.0, spread, (150, 7)) * (ROBOT.upper - ROBOT.lower) / 2
    hold = rng.integers(1, 20)  # targets change every `hold` cycles
    targets = np.repeat(targets, hold, axis=0)[:300]
    states, flags = stage.run(targets)
    _within_limits(states)
    q = np.concatenate([[q0] * 3, states[:, 0]])  # at rest before the first step
    _fd_within(q, dt)
    outside = np.any(
        (targets < ROBOT.lower + POSITION_MARGIN) | (targets > ROBOT.upper - POSITION_MARGIN),
        axis=1,
    )
    np.testing.assert_array_equal((flags & StageFlag.TARGET_CLIPPED) != 0, outside)


def test_targets_jumping_every_cycle():
    """The target alternates between two far postures every cycle (issues #19, #68)."""
    stage = _stage()
    a = ROBOT.upper * 0.8
    b = ROBOT.lower * 0.8
    targets = np.array([a if i % 2 else b for i in range(2000)])
    states, flags = stage.run(targets)
    _within_limits(states)
    _fd_within(np.concatenate([np.zeros((3, 7)), states[:, 0]]), DT)
    assert np.all(flags & StageFlag.FALLBACK == 0)


def test_jerk_is_the_mean_over_the_cycle_and_within_the_limit():
    stage = _stage()
    rng = np.random.default_rng(3)
    prev = np.zeros(7)
    for _ in range(300):
        res = stage.step(rng.uniform(ROBOT.lower, ROBOT.upper))
        np.testing.assert_allclose(res.jerk, (res.qdd - prev) / DT, rtol=0, atol=1e-6)
        assert np.all(np.abs(res.jerk) <= ROBOT.max_jerk * (1 + LIMIT_REL))
        prev = res.qdd


def test_target_reversing_at_full_speed():
    """Joint 1 runs at its speed limit, then the target jumps behind it."""
    stage = _stage(q0=np.r_[-2.5, np.zeros(6)])
    far = np.r_[2.5, np.zeros(6)]
    states = [stage.step(far) for _ in range(1500)]
    assert abs(states[-1].qd[0]) == pytest.approx(ROBOT.max_speed[0], rel=LIMIT_REL)
    back = np.r_[-2.5, np.zeros(6)]
    after = [stage.step(back) for _ in range(1500)]
    qs = np.array([s.q for s in states + after])
    qd = np.array([s.qd for s in after])
    assert qd[0, 0] > 0 and qd[-300:, 0].min() < -0.9 * ROBOT.max_speed[0]  # reversed
    _within_limits(np.stack([qs, np.array([s.qd for s in states + after]),
                             np.array([s.qdd for s in states + after])], axis=1))  # fmt: skip
    _fd_within(np.concatenate([np.tile(np.r_[-2.5, np.zeros(6)], (3, 1)), qs]), DT)
    # The reversal itself: acceleration reaches the limit (the stage brakes as hard as allowed).
    qdd = np.array([s.qdd for s in after])
    assert qdd[:, 0].min() == pytest.approx(-ROBOT.max_acceleration[0], rel=LIMIT_REL)


def test_target_outside_the_position_limits_is_clipped_and_never_crossed():
    stage = _stage()
    target = ROBOT.upper + 1.0
    flags = []
    qs = []
    for _ in range(4000):
        res = stage.step(target)
        flags.append(res.flags)
        qs.append(res.q)
    qs = np.array(qs)
    assert all(f & StageFlag.TARGET_CLIPPED for f in flags)
    assert np.all(qs <= ROBOT.upper)
    np.testing.assert_allclose(qs[-1], ROBOT.upper - POSITION_MARGIN, rtol=0, atol=RUCKIG_POS)
    below = stage.step(ROBOT.lower - 1.0)
    assert below.flags & StageFlag.TARGET_CLIPPED


# ------------------------------------------------------------------ static target


def _rest_to_rest_duration(d: float, v: float, a: float, j: float) -> float:
    """Time-optimal jerk-limited rest-to-rest time when v and a are both reached."""
    assert v >= a * a / j and d >= v * v / a + v * a / j
    return d / v + v / a + a / j


@pytest.mark.parametrize("joint", [0, 3, 6])
def test_converges_to_a_static_target_then_holds_it_exactly(joint):
    """Reaches the target at the analytic time-optimal duration, then holds it bitwise."""
    dist = 2.0
    target = np.zeros(7)
    target[joint] = dist
    stage = _stage()
    qs = np.array([stage.step(target).q for _ in range(2000)])
    duration = _rest_to_rest_duration(
        dist, ROBOT.max_speed[joint], ROBOT.max_acceleration[joint], ROBOT.max_jerk[joint]
    )
    n = math.ceil(duration / DT - 1e-9)  # first sample at or after the duration
    np.testing.assert_allclose(qs[n - 1], target, rtol=0, atol=RUCKIG_POS)
    assert qs[n - 2, joint] != qs[n - 1, joint]  # still moving one sample before
    assert np.all(qs[n - 1 :] == qs[n - 1])  # then holds exactly
    last = stage.step(target)
    assert last.ok and np.all(np.abs(last.qd) <= AT_REST) and np.all(np.abs(last.qdd) <= AT_REST)


def test_velocity_target_is_clipped_and_flagged():
    stage = _stage()
    res = stage.step(np.full(7, 0.5), np.full(7, 100.0))
    assert res.flags & StageFlag.VELOCITY_CLIPPED and res.ok
    assert np.all(np.abs(res.qd) <= ROBOT.max_speed * (1 + LIMIT_REL))
    stage = _stage()
    res = stage.step(ROBOT.upper + 1.0, np.full(7, 0.1))  # velocity at a clipped target
    assert res.flags & StageFlag.VELOCITY_CLIPPED
    stage = _stage()  # a target 1 mrad below the limit cannot be passed at full speed
    res = stage.step(ROBOT.upper - 1e-3, ROBOT.max_speed)
    assert res.flags & StageFlag.VELOCITY_CLIPPED
    stage = _stage()
    res = stage.step(np.full(7, 0.5), 0.5 * ROBOT.max_speed)
    assert res.flags == StageFlag.NONE


def test_velocity_target_tracks_a_ramp():
    """A target moving at constant speed, its velocity given, the stage on the ramp: no lag."""
    stage = HardwareStage(ROBOT, DT)
    v = 0.5 * ROBOT.max_speed
    stage.reset(np.zeros(7), v)
    for i in range(1, 500):
        res = stage.step(v * i * DT, v)
        assert res.ok
        np.testing.assert_allclose(res.q, v * i * DT, rtol=0, atol=RUCKIG_TRACK)
        np.testing.assert_allclose(res.qd, v, rtol=LIMIT_REL)


# --------------------------------------------------------------- fallback paths


class _FakeOtg:
    """Stands in for the position-interface Ruckig: raises or returns a given result."""

    def __init__(self, result=None, raise_error=False, state=None):
        self.result, self.raise_error, self.state = result, raise_error, state

    def update(self, inp, out):
        if self.raise_error:
            raise ruckig.RuckigError("forced")
        return self.result


def _moving_stage() -> tuple[HardwareStage, np.ndarray]:
    """A stage at full speed on joint 1 (acceleration 0), committed stop planned."""
    stage = HardwareStage(ROBOT, DT)
    qd = np.zeros(7)
    qd[0] = ROBOT.max_speed[0]
    stage.reset(np.zeros(7), qd)
    return stage, qd


def _assert_follows_the_stop(stage: HardwareStage, first, steps: int) -> None:
    """Fallback steps from :func:`_moving_stage` follow the fastest stop: they end at
    d(v_max) (the analytic :func:`stopping_distance`), at rest, within every limit."""
    results = [first] + [stage.step(np.full(7, 1.0)) for _ in range(steps)]
    assert all(not r.ok and r.flags & StageFlag.FALLBACK for r in results)
    end = results[-1]
    v = ROBOT.max_speed[0]
    d = stopping_distance(v, ROBOT.max_acceleration[0], ROBOT.max_jerk[0])
    assert end.q[0] == pytest.approx(d, rel=1e-12)
    assert np.all(np.abs(end.qd) <= AT_REST) and np.all(np.abs(end.qdd) <= AT_REST)
    states = np.array([[r.q, r.qd, r.qdd] for r in results])
    _within_limits(states)
    before = np.zeros((4, 7))
    before[:, 0] = -v * DT * np.arange(3, -1, -1)  # at full speed up to the reset state
    _fd_within(np.concatenate([before, states[:, 0]]), DT)


@pytest.mark.parametrize(
    "result",
    [
        ruckig.Result.Error,
        ruckig.Result.ErrorInvalidInput,
        ruckig.Result.ErrorPositionalLimits,
        ruckig.Result.ErrorExecutionTimeCalculation,
        ruckig.Result.ErrorSynchronizationCalculation,
    ],
)
def test_every_returned_ruckig_error_falls_back_to_the_committed_stop(result):
    stage, _ = _moving_stage()
    stage._otg = _FakeOtg(result)
    first = stage.step(np.full(7, 1.0))
    assert first.flags == StageFlag.RUCKIG_ERROR | StageFlag.FALLBACK
    assert first.result == int(result) and not first.ok
    _assert_follows_the_stop(stage, first, 400)


def test_raised_ruckig_error_falls_back():
    stage, _ = _moving_stage()
    stage._otg = _FakeOtg(raise_error=True)
    first = stage.step(np.full(7, 1.0))
    assert first.result == RESULT_RAISED
    assert first.flags == StageFlag.RUCKIG_ERROR | StageFlag.FALLBACK
    _assert_follows_the_stop(stage, first, 400)


def test_real_ruckig_invalid_input_falls_back():
    """Ruckig itself rejects an input (a NaN jerk limit): raised, caught, fallback."""
    stage, _ = _moving_stage()
    stage._inp.max_jerk = [float("nan")] * 7
    first = stage.step(np.full(7, 1.0))
    assert first.result == RESULT_RAISED and first.flags & StageFlag.RUCKIG_ERROR
    _assert_follows_the_stop(stage, first, 400)


class _FakeOut:
    def __init__(self, q, qd, qdd):
        self.new_position, self.new_velocity, self.new_acceleration = q, qd, qdd

    def pass_to_input(self, inp):  # as Ruckig's OutputParameter.pass_to_input
        inp.current_position, inp.current_velocity = self.new_position, self.new_velocity
        inp.current_acceleration = self.new_acceleration


def _fake_candidate(stage: HardwareStage, q, qd, qdd) -> None:
    out = _FakeOut(list(q), list(qd), list(qdd))
    stage._out = out

    class Otg:
        def update(self, inp, o):
            return ruckig.Result.Working

    stage._otg = Otg()


def test_candidate_that_cannot_stop_inside_the_limits_is_rejected():
    stage, _ = _moving_stage()
    q = np.zeros(7)
    q[0] = ROBOT.upper[0] - 1e-3
    qd = np.zeros(7)
    qd[0] = ROBOT.max_speed[0]  # 1 mrad before the limit at full speed: cannot stop
    _fake_candidate(stage, q, qd, np.zeros(7))
    first = stage.step(np.zeros(7))
    assert first.flags == StageFlag.POSITION_LIMIT | StageFlag.FALLBACK
    stage._otg = _FakeOtg(ruckig.Result.Error)
    _assert_follows_the_stop(stage, first, 400)


def test_candidate_above_a_limit_is_rejected():
    stage, _ = _moving_stage()
    qd = np.zeros(7)
    qd[2] = 1.01 * ROBOT.max_speed[2]
    _fake_candidate(stage, np.zeros(7), qd, np.zeros(7))
    assert stage.step(np.zeros(7)).flags == StageFlag.LIMIT_EXCEEDED | StageFlag.FALLBACK
    stage, _ = _moving_stage()
    qdd = np.zeros(7)
    qdd[4] = -1.01 * ROBOT.max_acceleration[4]
    _fake_candidate(stage, np.zeros(7), np.zeros(7), qdd)
    assert stage.step(np.zeros(7)).flags == StageFlag.LIMIT_EXCEEDED | StageFlag.FALLBACK


def test_candidate_above_a_limit_and_unstoppable_has_both_flags():
    stage, _ = _moving_stage()
    q, qd = np.zeros(7), np.zeros(7)
    q[0] = ROBOT.upper[0] - 1e-3
    qd[0] = 1.01 * ROBOT.max_speed[0]
    _fake_candidate(stage, q, qd, np.zeros(7))
    flags = stage.step(np.zeros(7)).flags
    assert flags == StageFlag.LIMIT_EXCEEDED | StageFlag.POSITION_LIMIT | StageFlag.FALLBACK


def test_non_finite_candidate_is_rejected():
    for k in range(3):
        stage, _ = _moving_stage()
        state = [np.zeros(7), np.zeros(7), np.zeros(7)]
        state[k][3] = math.nan
        _fake_candidate(stage, *state)
        res = stage.step(np.zeros(7))
        assert res.flags & StageFlag.FALLBACK and np.all(np.isfinite(res.q))
        assert res.flags & (StageFlag.LIMIT_EXCEEDED | StageFlag.POSITION_LIMIT)


def test_candidate_near_a_limit_that_can_stop_is_accepted():
    """Within a stop's reach of the limit but braking in time: the exact check accepts."""
    stage, _ = _moving_stage()
    q, qd, qdd = np.zeros(7), np.zeros(7), np.zeros(7)
    qd[0], qdd[0] = 0.5, -2.0
    d_hi = _stop_extrema(0.0, 0.5, -2.0, ROBOT.max_acceleration[0], ROBOT.max_jerk[0])[1]
    q[0] = ROBOT.upper[0] - d_hi - 1e-9  # its stop ends 1 nrad before the limit
    assert not stage._limits.far_lo[0] <= q[0] <= stage._limits.far_hi[0]
    _fake_candidate(stage, q, qd, qdd)
    res = stage.step(np.zeros(7))
    assert res.ok and res.flags == StageFlag.NONE
    q[0] += 2e-9  # 1 nrad beyond: rejected
    _fake_candidate(stage, q, qd, qdd)
    assert stage.step(np.zeros(7)).flags == StageFlag.POSITION_LIMIT | StageFlag.FALLBACK


# ------------------------------------------------------- the closed-form stop

# States of the stop tests: speeds up to this multiple of the limit (the stop itself
# has no speed limit), accelerations up to the limit.
STOP_SPEED_SPAN = 1.2
# Duration of the fastest stop against Ruckig's: its time accuracy (measured 1.6e-9 s
# on 20000 states; Ruckig refines profile times to about 1e-9).
STOP_T = 1e-8
# Samples of the stop against Ruckig's at the same time: both evaluate the same cubic
# pieces (measured 9e-16 rad, rad/s, rad/s^2 scaled); the duration difference above
# moves a sample by at most v STOP_T + a STOP_T^2 / 2 (~1e-8).
STOP_SAMPLE = 5e-8
# Ruckig's position extrema against ours: same profile, rounding only (measured 9e-16).
STOP_EXTREMA = 1e-12


def _random_stop_states(n: int, seed: int):
    """(p, v, a, amax, jmax) rows covering every branch of ``_stop_segments``: both
    signs of v and a (a > 0 while v < 0 and the reverse), v_r = 0, a = 0, v = 0, the
    acceleration at the limit, saturated and unsaturated peaks, and an acceleration
    beyond the limit by LIMIT_RTOL (which the stage accepts)."""
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        amax, jmax, vmax = rng.uniform(1.0, 20.0), rng.uniform(50.0, 1000.0), rng.uniform(0.3, 3.2)
        v = rng.uniform(-STOP_SPEED_SPAN, STOP_SPEED_SPAN) * vmax
        a = rng.uniform(-1.0, 1.0) * amax
        kind = i % 8
        if kind == 0:
            a = 0.0
        elif kind == 1:
            v = -a * abs(a) / (2.0 * jmax)  # v_r = 0: the acceleration ramps to 0 only
        elif kind == 2:
            v = 0.0
        elif kind == 3:
            a = math.copysign(amax, a)
        elif kind == 4:
            v, a = -abs(v), abs(a)  # accelerating against the motion
        elif kind == 5:
            v, a = abs(v), -abs(a)  # already braking
        elif kind == 6:
            a = math.copysign(amax * (1.0 + 0.5 * LIMIT_RTOL), a)
        rows.append((rng.uniform(-2.0, 2.0), v, a, amax, jmax))
    return rows


def test_closed_form_stop_against_ruckig():
    """The closed-form stop is Ruckig's fastest stop (velocity interface): same duration,
    same samples, same extrema, on 4000 seeded states covering every branch."""
    otg, inp, traj = ruckig.Ruckig(1), ruckig.InputParameter(1), ruckig.Trajectory(1)
    inp.control_interface = ruckig.ControlInterface.Velocity
    inp.target_velocity, inp.target_acceleration = [0.0], [0.0]
    branches = set()
    for p, v, a, amax, jmax in _random_stop_states(4000, 7):
        inp.current_position, inp.current_velocity, inp.current_acceleration = [p], [v], [a]
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = [10.0], [amax], [jmax]
        assert otg.calculate(inp, traj) in (ruckig.Result.Working, ruckig.Result.Finished)
        sign, segments = _stop_segments(v, a, amax, jmax)
        branches.add((sign, len(segments)))
        assert sum(d for d, _ in segments) == pytest.approx(traj.duration, abs=STOP_T)
        for t in np.linspace(0.0, 1.2 * traj.duration, 13):
            (pr,), (vr,), (ar,) = traj.at_time(t)
            pm, vm, am = _stop_state(p, v, a, amax, jmax, t)
            assert pm == pytest.approx(pr, abs=STOP_SAMPLE)
            assert vm == pytest.approx(vr, abs=STOP_SAMPLE * jmax)
            assert am == pytest.approx(ar, abs=STOP_SAMPLE * jmax)
        assert _stop_state(p, v, a, amax, jmax, 2.0 * traj.duration + 1.0)[1:] == (0.0, 0.0)
        lo, hi = _stop_extrema(p, v, a, amax, jmax)
        # Ruckig 0.19.4's velocity-interface extrema always include position 0 (measured:
        # a stop from p = 1.65 reports min 0.0); ours are the stop's own.
        ext = traj.position_extrema[0]
        assert min(lo, 0.0) == pytest.approx(ext.min, abs=STOP_EXTREMA)
        assert max(hi, 0.0) == pytest.approx(ext.max, abs=STOP_EXTREMA)
        # Brute force: dense samples of Ruckig's stop lie within ours and reach them.
        pos = np.array([traj.at_time(t)[0][0] for t in np.linspace(0, traj.duration, 401)])
        step = 10.0 * (abs(v) + a * a / jmax) * traj.duration / 400 + STOP_SAMPLE
        assert lo - STOP_SAMPLE <= pos.min() <= lo + step
        assert hi - step <= pos.max() <= hi + STOP_SAMPLE
    assert branches == {(1.0, 1), (1.0, 2), (-1.0, 2), (1.0, 3), (-1.0, 3)}  # at rest: below


def test_stop_of_a_joint_at_rest_and_nan():
    assert _stop_segments(0.0, 0.0, 10.0, 400.0) == (1.0, ())
    assert _stop_state(0.3, 0.0, 0.0, 10.0, 400.0, 1.0) == (0.3, 0.0, 0.0)
    assert _stop_extrema(0.3, 0.0, 0.0, 10.0, 400.0) == (0.3, 0.3)
    for bad in ((math.nan, 0.0, 0.0), (0.0, math.nan, 0.0), (0.0, 0.0, math.inf)):
        lo, hi = _stop_extrema(*bad, 10.0, 400.0)
        assert math.isnan(lo) and math.isnan(hi)  # a non-finite state is never certified
    stage = HardwareStage(ROBOT, DT)
    assert not stage._inside(0, 0.0, math.nan, 0.0)
    assert not stage._certified(0, math.nan, 0.0, 0.0)


def test_stop_reach_bounds_every_stop():
    """_stop_reach bounds the excursion of every stop from a state within the limits
    (the sampled extrema), and the stage's per-state bound decides as the exact check."""
    robot = ROBOT
    stage = HardwareStage(robot, DT)
    rng = np.random.default_rng(11)
    tight = 0.0
    for i in range(4000):
        j = i % 7
        amax, jmax, vmax = robot.max_acceleration[j], robot.max_jerk[j], robot.max_speed[j]
        v, a = rng.uniform(-vmax, vmax), rng.uniform(-amax, amax)
        if i % 5 == 0:
            v, a = math.copysign(vmax, v), math.copysign(amax, a)  # the worst corners
        lo, hi = _stop_extrema(0.0, v, a, amax, jmax)
        reach = _stop_reach(vmax, amax, amax, jmax)
        tight = max(tight, max(-lo, hi) / reach)
        assert -lo <= reach and hi <= reach
        p = rng.uniform(robot.lower[j], robot.upper[j])
        assert stage._certified(j, p, v, a) == stage._inside(j, p, v, a)
    assert tight > 0.9  # the bound is not loose where it is used


def test_fallback_follows_ruckigs_stop_from_a_moving_accelerating_state():
    """A committed stop from a state with v < 0 and a > 0 (and the reverse), replayed
    by the fallback, is Ruckig's fastest stop from that state, sampled every cycle."""
    for sign in (1.0, -1.0):
        q0, qd, qdd = np.zeros(7), np.zeros(7), np.zeros(7)
        qd[:] = -0.6 * sign * ROBOT.max_speed
        qdd[:] = 0.5 * sign * ROBOT.max_acceleration
        stage = HardwareStage(ROBOT, DT)
        stage.reset(q0, qd, qdd)
        stage._otg = _FakeOtg(ruckig.Result.ErrorExecutionTimeCalculation)
        otg, inp, traj = ruckig.Ruckig(7), ruckig.InputParameter(7), ruckig.Trajectory(7)
        inp.control_interface = ruckig.ControlInterface.Velocity
        inp.current_position, inp.current_velocity = q0.tolist(), qd.tolist()
        inp.current_acceleration = qdd.tolist()
        inp.target_velocity, inp.target_acceleration = [0.0] * 7, [0.0] * 7
        inp.max_velocity = (2.0 * ROBOT.max_speed).tolist()
        inp.max_acceleration, inp.max_jerk = (
            ROBOT.max_acceleration.tolist(),
            ROBOT.max_jerk.tolist(),
        )
        inp.synchronization = ruckig.Synchronization.No
        otg.calculate(inp, traj)
        for k in range(1, 400):
            res = stage.step(np.ones(7))
            assert res.flags == StageFlag.RUCKIG_ERROR | StageFlag.FALLBACK
            p, v, a = traj.at_time(k * DT)
            np.testing.assert_allclose(res.q, p, rtol=0, atol=STOP_SAMPLE)
            np.testing.assert_allclose(res.qd, v, rtol=0, atol=STOP_SAMPLE * 400)
            np.testing.assert_allclose(res.qdd, a, rtol=0, atol=STOP_SAMPLE * 400)
        assert np.all(res.qd == 0.0) and np.all(res.qdd == 0.0)


class _RecordingOtg:
    """Stands in for Ruckig: records the targets it is given, returns an error (the
    stage then brakes; only the targets matter here)."""

    def __init__(self):
        self.targets = []

    def update(self, inp, out):
        self.targets.append((inp.target_position, inp.target_velocity, inp.target_acceleration))
        return ruckig.Result.Error


def test_target_clipping_fast_path_against_the_rules():
    """Targets near and beyond every bound: what reaches Ruckig follows the documented
    clipping rules (step 1 and ``qdd_target``), computed here with numpy."""
    robot = ROBOT
    lo_t, hi_t = robot.lower + POSITION_MARGIN, robot.upper - POSITION_MARGIN
    vmax, amax, jmax = robot.max_speed, robot.max_acceleration, robot.max_jerk
    rng = np.random.default_rng(5)
    for trial in range(300):
        stage = HardwareStage(robot, 0.01)
        stage.reset(np.zeros(7))
        rec = stage._otg = _RecordingOtg()
        span = rng.uniform(0.9, 1.05)
        q = rng.uniform(robot.lower * span, robot.upper * span)
        qd = rng.uniform(-1.1, 1.1, 7) * vmax
        qdd = rng.uniform(-1.1, 1.1, 7) * amax
        if trial % 3 == 0:
            qd[rng.integers(7)] = 0.0
        given_v = trial % 4 != 0
        given_a = given_v and trial % 2 == 0
        res = stage.step(q, qd if given_v else None, qdd if given_a else None)
        tq, tv, ta = (np.array(x) for x in rec.targets[0])
        # The rules, in numpy.
        clipped = (q < lo_t) | (q > hi_t)
        e_q = np.clip(q, lo_t, hi_t)
        e_v = np.zeros(7)
        e_a = np.zeros(7)
        if given_v:
            e_v = np.where(clipped, 0.0, np.clip(qd, -vmax, vmax))
            d = stopping_distance(e_v, amax, jmax)
            e_v = np.where((e_v > 0) & (e_q + d > robot.upper), 0.0, e_v)
            e_v = np.where((e_v < 0) & (e_q - d < robot.lower), 0.0, e_v)
        if given_a:
            room = np.minimum(amax, np.sqrt(np.maximum(0.0, 2 * jmax * (vmax - np.abs(e_v)))))
            room *= 1.0 - LIMIT_RTOL
            e_a = np.where(e_v != qd, 0.0, np.clip(qdd, -room, room))
        np.testing.assert_array_equal(tq, e_q)
        np.testing.assert_array_equal(tv, e_v)
        np.testing.assert_array_equal(ta, e_a)
        flags = StageFlag.RUCKIG_ERROR | StageFlag.FALLBACK
        if clipped.any():
            flags |= StageFlag.TARGET_CLIPPED
        if given_v and (np.any(e_v != qd) or (given_a and np.any(e_a != qdd))):
            flags |= StageFlag.VELOCITY_CLIPPED
        assert res.flags == flags


def test_recovers_after_a_fallback():
    """After an error the next cycle plans again from the braking state."""
    stage, _ = _moving_stage()
    real = stage._otg
    stage._otg = _FakeOtg(ruckig.Result.ErrorExecutionTimeCalculation)
    states = [stage.step(np.full(7, 1.0)) for _ in range(5)]
    stage._otg = real
    states += [stage.step(np.full(7, 1.0)) for _ in range(2000)]
    assert states[5].ok and states[-1].ok
    np.testing.assert_allclose(states[-1].q, np.full(7, 1.0), rtol=0, atol=RUCKIG_POS)
    qs = np.array([s.q for s in states])
    _fd_within(qs, DT)


# ------------------------------------------------------------------ stopping distance


@pytest.mark.parametrize("v", [0.01, 0.1, 0.25, 0.5, 1.7, 3.1])
def test_stopping_distance_against_integration_and_ruckig(v):
    a, j = 10.0, 400.0
    # Brute force: integrate the bang-bang jerk profile of the fastest stop.
    peak = min(a, math.sqrt(v * j))
    t_ramp = peak / j
    t_flat = max(0.0, (v - peak * peak / j) / peak)
    n = 1_000_000
    total = 2 * t_ramp + t_flat
    h = total / n
    t = (np.arange(n) + 0.5) * h
    acc = np.where(
        t < t_ramp, -j * t, np.where(t < t_ramp + t_flat, -peak, -peak + j * (t - t_ramp - t_flat))
    )
    vel = v + np.cumsum(acc) * h
    dist = float(np.sum(vel) * h)
    assert stopping_distance(v, a, j) == pytest.approx(dist, rel=INTEGRATION_REL)
    # Ruckig's own fastest stop (velocity interface) ends at the same place.
    otg, inp, traj = ruckig.Ruckig(1), ruckig.InputParameter(1), ruckig.Trajectory(1)
    inp.control_interface = ruckig.ControlInterface.Velocity
    inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [v], [0.0]
    inp.target_velocity, inp.target_acceleration = [0.0], [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [max(v, 1.0)], [a], [j]
    otg.calculate(inp, traj)
    assert traj.position_extrema[0].max == pytest.approx(stopping_distance(v, a, j), rel=1e-12)


def test_stopping_distance_shapes():
    assert isinstance(stopping_distance(1.0, 10.0, 400.0), float)
    for v in (0.0, 0.1, 0.25, 0.2500001, 3.0):  # the scalar twin agrees on both branches
        assert _stopping_distance(v, 10.0, 400.0) == pytest.approx(
            stopping_distance(v, 10.0, 400.0), rel=1e-15
        )
    out = stopping_distance(np.ones((2, 3)), 10.0, 400.0)
    assert out.shape == (2, 3)
    assert stopping_distance(-1.0, 10.0, 400.0) == stopping_distance(1.0, 10.0, 400.0)


# -------------------------------------------------------------------- input errors


def test_constructor_errors():
    with pytest.raises(InputError, match="robot: expected a Robot"):
        HardwareStage("iiwa", DT)
    with pytest.raises(InputError, match="dt: must be > 0"):
        HardwareStage(ROBOT, 0.0)


def test_reset_errors():
    stage = HardwareStage(ROBOT, DT)
    with pytest.raises(InputError, match=r"state: .*call reset"):
        stage.step(np.zeros(7))
    with pytest.raises(InputError, match=r"state: .*call reset"):
        _ = stage.state
    with pytest.raises(InputError, match=r"q: expected shape \(7,\)"):
        stage.reset(np.zeros((2, 7)))
    with pytest.raises(InputError, match=r"q: expected shape \(\.\.\., 7\)"):
        stage.reset(np.zeros(6))
    with pytest.raises(InputError, match="q: contains 1 non-finite"):
        stage.reset(np.r_[np.nan, np.zeros(6)])
    with pytest.raises(InputError, match=r"q: joint 2 at .* outside its limits"):
        stage.reset(np.r_[0.0, 3.0, np.zeros(5)])
    with pytest.raises(InputError, match=r"qd: joint 3 .* exceeds its speed limit"):
        stage.reset(np.zeros(7), np.r_[0.0, 0.0, 5.0, np.zeros(4)])
    with pytest.raises(InputError, match=r"qdd: joint 1 .* acceleration limit"):
        stage.reset(np.zeros(7), None, np.r_[11.0, np.zeros(6)])
    at_max = np.zeros(7)
    at_max[0] = ROBOT.max_speed[0]
    with pytest.raises(InputError, match=r"qdd: joint 1 .* headroom"):
        stage.reset(np.zeros(7), at_max, np.r_[1.0, np.zeros(6)])  # would exceed the speed
    near = np.zeros(7)
    near[0] = ROBOT.upper[0] - 1e-3
    with pytest.raises(InputError, match=r"qd: .*joint 1 cannot stop inside its position limits"):
        stage.reset(near, at_max)


def test_step_errors():
    stage = _stage()
    with pytest.raises(InputError, match=r"q_target: expected shape \(\.\.\., 7\)"):
        stage.step(np.zeros(3))
    with pytest.raises(InputError, match="q_target: contains 1 non-finite"):
        stage.step(np.r_[np.inf, np.zeros(6)])
    with pytest.raises(InputError, match="qd_target: contains 1 non-finite"):
        stage.step(np.zeros(7), np.r_[np.nan, np.zeros(6)])
    with pytest.raises(InputError, match=r"q_targets: expected shape \(N, 7\)"):
        stage.run(np.zeros(7))
    with pytest.raises(InputError, match=r"qd_targets: expected shape \(3, 7\)"):
        stage.run(np.zeros((3, 7)), np.zeros((2, 7)))
    # Lists are accepted and the state is readable.
    res = stage.step([0.1] * 7)
    q, qd, qdd = stage.state
    np.testing.assert_array_equal(q, res.q)
    np.testing.assert_array_equal(qd, res.qd)
    np.testing.assert_array_equal(qdd, res.qdd)


# ------------------------------------------------------------------ limit_excess


def test_limit_excess_hand_values():
    dt = 0.01
    t = np.arange(50)[:, None] * dt
    acc = 0.5 * ROBOT.max_acceleration
    q = 0.5 * acc * t * t  # constant acceleration: half the limit, zero jerk
    ex = limit_excess(q, dt, ROBOT)
    np.testing.assert_allclose(ex.acceleration, 0.5, rtol=1e-9)
    np.testing.assert_allclose(ex.jerk, 0.0, atol=1e-6)
    # Peak mean speed over the last interval: acc * (t_49 - dt / 2).
    np.testing.assert_allclose(ex.speed, acc * (49 - 0.5) * dt / ROBOT.max_speed, rtol=1e-9)
    step = np.zeros((6, 7))
    step[3:, 2] = 1e-3  # a 1 mrad jump on joint 3 at sample 3
    ex = limit_excess(step, dt, ROBOT)
    assert ex.speed[2] == pytest.approx(1e-3 / dt / ROBOT.max_speed[2])
    assert ex.jerk[2] == pytest.approx(2e-3 / dt**3 / ROBOT.max_jerk[2])  # d3 = h, -2h, h
    assert ex.worst == pytest.approx(ex.jerk[2])
    assert ex.speed[0] == 0.0


def test_limit_excess_errors():
    with pytest.raises(InputError, match=r"q: expected shape \(N, 7\) with N >= 4"):
        limit_excess(np.zeros((3, 7)), DT, ROBOT)
    with pytest.raises(InputError, match=r"q: expected shape \(\.\.\., 7\)"):
        limit_excess(np.zeros((5, 6)), DT, ROBOT)
    with pytest.raises(InputError, match="dt: must be > 0"):
        limit_excess(np.zeros((5, 7)), -1.0, ROBOT)
    with pytest.raises(InputError, match="robot: expected a Robot"):
        limit_excess(np.zeros((5, 7)), DT, None)


def test_step_cubic_is_step_with_the_cubic_differences():
    """step_cubic equals step with the numpy third-order differences, bitwise."""
    rng = np.random.default_rng(3)
    dt = 0.05
    a, b = HardwareStage(ROBOT, dt, arrive_in_cycle=True), HardwareStage(ROBOT, dt, True)
    a.reset(np.zeros(7))
    b.reset(np.zeros(7))
    hist = [np.zeros(7)] * 3
    for _ in range(200):
        q = hist[0] + rng.normal(0.0, 0.02, 7)
        vel = (11.0 * q - 18.0 * hist[0] + 9.0 * hist[1] - 2.0 * hist[2]) * (1.0 / (6.0 * dt))
        acc = (2.0 * q - 5.0 * hist[0] + 4.0 * hist[1] - hist[2]) * (1.0 / (dt * dt))
        ra, rb = a.step_cubic(q, *hist), b.step(q, vel, acc)
        for f in ("q", "qd", "qdd", "jerk"):
            assert np.array_equal(getattr(ra, f), getattr(rb, f))
        assert (ra.flags, ra.ok, ra.result) == (rb.flags, rb.ok, rb.result)
        hist = [q, hist[0], hist[1]]


def test_step_cubic_errors():
    stage = HardwareStage(ROBOT, DT)
    with pytest.raises(InputError, match=r"state: .*call reset"):
        stage.step_cubic(*[np.zeros(7)] * 4)
    stage.reset(np.zeros(7))
    for k, name in enumerate(("q_target", "q_last", "q_last2", "q_last3")):
        args = [np.zeros(7)] * 4
        args[k] = np.r_[np.inf, np.zeros(6)]
        with pytest.raises(InputError, match=f"{name}: contains 1 non-finite"):
            stage.step_cubic(*args)


def _jumping_history(rng, n: int, dt: float):
    """Commands near the upper position limits that jump every cycle (fallbacks, clipped
    targets, Ruckig errors in between are the point), each with its last three."""
    hist = [np.zeros(7)] * 3
    for k in range(n):
        scale = 0.3 if k % 7 else 1.5  # every seventh command jumps far
        q = np.clip(hist[0] + rng.normal(0.0, scale, 7), ROBOT.lower * 1.1, ROBOT.upper * 1.1)
        yield q, hist
        hist = [q, hist[0], hist[1]]


def test_follow_cubic_is_step_cubic_bitwise():
    """follow_cubic's (q, ok) are step_cubic's, on commands that jump every cycle (with
    clipped targets and a stretch of Ruckig errors), bitwise; its errors are
    step_cubic's."""
    rng = np.random.default_rng(21)
    dt = 0.06
    a, b = HardwareStage(ROBOT, dt, True), HardwareStage(ROBOT, dt, True)
    a.reset(np.zeros(7))
    b.reset(np.zeros(7))
    fallbacks, seen = 0, StageFlag.NONE
    for k, (q, hist) in enumerate(_jumping_history(rng, 300, dt)):
        if k == 100:
            real = a._otg, b._otg
            a._otg = b._otg = _FakeOtg(ruckig.Result.ErrorExecutionTimeCalculation)
        if k == 105:
            a._otg, b._otg = real
        res = a.step_cubic(q, *hist)
        qb, ok = b.follow_cubic(q, *hist)
        assert np.array_equal(res.q, qb) and res.ok == ok and type(ok) is bool
        fallbacks += not ok
        seen |= res.flags
    assert fallbacks >= 5 and seen & StageFlag.TARGET_CLIPPED and seen & StageFlag.VELOCITY_CLIPPED
    with pytest.raises(InputError, match="q_last2: contains 1 non-finite"):
        b.follow_cubic(np.zeros(7), np.zeros(7), np.r_[np.nan, np.zeros(6)], np.zeros(7))
    with pytest.raises(InputError, match=r"q_last: expected shape \(\.\.\., 7\)"):
        b.follow_cubic(np.zeros(7), np.zeros(6), np.zeros(7), np.zeros(7))
    # Lists and other dtypes take the general validation, with the same result.
    c, d = HardwareStage(ROBOT, dt, True), HardwareStage(ROBOT, dt, True)
    c.reset(np.zeros(7))
    d.reset(np.zeros(7))
    args = [np.full(7, 0.01), np.zeros(7), np.zeros(7), np.zeros(7)]
    qc, _ = c.follow_cubic(*args)
    qd, _ = d.follow_cubic(*[x.astype(np.float32).tolist() for x in args])
    assert np.array_equal(qc, c.state[0]) and np.allclose(qc, qd, rtol=0, atol=1e-9)


def test_state_passed_in_cpp_equals_the_python_setters():
    """After an accepted step the stage hands its state to Ruckig with pass_to_input;
    a stage that always sets the state from Python gives the same steps bitwise, through
    jumps, fallbacks, Ruckig errors and steps with and without target velocities."""
    rng = np.random.default_rng(8)
    dt = 0.01
    a, b = HardwareStage(ROBOT, dt), HardwareStage(ROBOT, dt)
    a.reset(np.zeros(7))
    b.reset(np.zeros(7))
    passed = 0
    for k, (q, hist) in enumerate(_jumping_history(rng, 400, dt)):
        if k in (50, 250):
            real = a._otg, b._otg
            a._otg = b._otg = _FakeOtg(raise_error=True)
        if k in (53, 253):
            a._otg, b._otg = real
        passed += a._passed
        b._passed = False  # b: the state always set from Python
        if k % 3 == 0:
            ra, rb = a.step(q), b.step(q)
        elif k % 3 == 1:
            vel = (q - hist[0]) / dt
            ra, rb = a.step(q, vel), b.step(q, vel)
        else:
            ra, rb = a.step_cubic(q, *hist), b.step_cubic(q, *hist)
        for f in ("q", "qd", "qdd", "jerk"):
            assert np.array_equal(getattr(ra, f), getattr(rb, f))
        assert (ra.flags, ra.ok, ra.result) == (rb.flags, rb.ok, rb.result)
        if k == 300:  # a reset in between: the state comes from Python again
            a.reset(ra.q)
            b.reset(rb.q)
            assert not a._passed
    assert 50 < passed < 400  # both paths were taken


def test_accel_guard_inside_decides_as_the_excess():
    """The acceleration guard's plain-float inside test says inside only where the
    excess is <= 0, and on these histories exactly there: joints inside, on the box's
    edges, outside, beyond the position limits, a NaN joint; False for a history that is
    not finite or too short."""
    from elbowroom.control.accel_guard import AccelGuard

    rng = np.random.default_rng(17)
    agree = inside = 0
    for trial in range(300):
        guard = AccelGuard(ROBOT, 0.06, 2)
        for _ in range(2 + trial % 2):  # with and without the jerk term
            guard.push(rng.uniform(-1, 1, 7) * rng.choice([1e-3, 1e-2, 0.1]))
        box = guard.box()
        mid = 0.5 * (box[0] + box[1])
        for kind in range(8):
            q = mid + rng.choice([0.0, 0.3, 1.0, 3.0]) * rng.normal(size=7) * guard._h_acc
            if kind == 1:
                q = box[0].copy()  # on the lower edge: inside
            elif kind == 2:
                q = box[1].copy()
            elif kind == 3:
                q[rng.integers(7)] = ROBOT.upper[0] + 1.0  # clipped first
            elif kind == 4:
                q[rng.integers(7)] = np.nan
            fast = guard._inside(q)
            full = guard.excess(q, box) <= 0.0
            assert full or not fast
            agree += fast == full
            inside += fast
    assert agree == 300 * 8 and inside > 300  # both answers occur
    guard.push(np.full(7, np.inf))
    assert not guard._inside(np.zeros(7))
    guard.push(None)
    guard.push(np.zeros(7))  # one command: no acceleration yet
    assert not guard._inside(np.zeros(7))


def test_accel_guard_scan_compiled_equals_the_batch_ik():
    """The acceleration guard's scan with the compiled batch IK called directly gives
    ik_vectorized's answer (the guard without the kernel), near and far from the box."""
    pytest.importorskip("numba")
    from elbowroom.control.accel_guard import AccelGuard

    rng = np.random.default_rng(4)
    geom_q = rng.uniform(ROBOT.lower * 0.8, ROBOT.upper * 0.8, (20, 7))
    alphas = np.linspace(-0.05, 0.05, 41)
    mixed = 0
    for q in geom_q:
        guard = AccelGuard(ROBOT, 0.06, int(ROBOT.config(q)))
        for s in (2e-3, 1e-3, 0.0):
            guard.push(q + s)
        rows = ROBOT.fk(q).tolist()
        a0 = float(ROBOT.arm_angle(q))
        box = guard.box()
        ok = guard._scan(rows, a0 + alphas, box)
        guard._fastik = None
        ok_ref = guard._scan(rows, a0 + alphas, box)
        assert np.array_equal(ok, ok_ref)
        mixed += 0 < ok.sum() < len(ok)
    assert mixed >= 3


# ------------------------------------------------------- the avoider's own command stream


def test_follow_own_equals_follow_cubic_bitwise():
    """``_follow_own`` (the lists of the three commands before reused by identity) gives
    follow_cubic's positions and ``ok`` bit for bit on a stream of fresh arrays that
    jumps, leaves the position limits (the target clipped in place by the step: the
    reused lists must keep the unclipped commands), and restarts after a reset; a
    stream whose history is not the previous call's arguments is converted anew."""
    rng = np.random.default_rng(21)
    dt = 0.06
    own, plain = HardwareStage(ROBOT, dt, True), HardwareStage(ROBOT, dt, True)
    cmds = [np.zeros(7) for _ in range(4)]
    for stage in (own, plain):
        stage.reset(np.zeros(7))
    for i in range(400):
        nxt = cmds[-1] + rng.normal(0.0, 0.03, 7)
        if i % 37 == 5:
            nxt = nxt + 0.8 * rng.choice([-1.0, 1.0], 7)  # a jump
        if i % 53 == 7:
            nxt = ROBOT.upper + 0.2  # beyond every position limit: clipped
        cmds.append(np.array(nxt))
        args = (cmds[-1], cmds[-2], cmds[-3], cmds[-4])
        if i == 200:
            for stage in (own, plain):
                stage.reset(np.clip(cmds[-2], ROBOT.lower, ROBOT.upper))
        q1, ok1 = own._follow_own(*args)
        q2, ok2 = plain.follow_cubic(*args)
        assert np.array_equal(q1, q2) and ok1 == ok2, i
    copies = [c.copy() for c in cmds[-4:]]  # new objects: the lists are made again
    last = copies[3] + 0.01
    q1, ok1 = own._follow_own(last, copies[3], copies[2], copies[1])
    q2, ok2 = plain.follow_cubic(cmds[-1] + 0.01, cmds[-1], cmds[-2], cmds[-3])
    assert np.array_equal(q1, q2) and ok1 == ok2
    with pytest.raises(InputError, match="q_target"):  # the history matches, the target not finite
        own._follow_own(np.full(7, np.nan), last, copies[3], copies[2])


def test_avoider_feeds_the_stage_its_own_history():
    """Inside ``Avoider.step`` the stage converts only the new command: after the first
    cubic step, no step goes through the validating conversion of all four commands."""
    from elbowroom import Avoider, paper_experiment

    sc = paper_experiment(n_samples=60)
    av = Avoider(sc.robot, sc.dt, sc.pole, sc.safety, "paper", preferred=sc.preferred,
                 config=sc.config)  # fmt: skip
    calls = []
    real = av._stage._targets
    av._stage._targets = lambda *named: calls.append(len(named)) or real(*named)
    for i in range(60):
        av.step(sc.poses[i], sc.obstacles[i])
    assert calls.count(4) == 1  # the first cubic step only
