r"""A jerk-limited online trajectory stage (Ruckig) between a method and the robot.

The stage's per-joint limit decisions (the target's clipping, the stop's certificate)
are :class:`~elbowroom.control.stage_limits.StageLimits`, its result
:class:`~elbowroom.control.stage_result.StageResult`, the closed-form stop
:mod:`~elbowroom.control.jerk_stop`.

:class:`HardwareStage` takes one joint target per cycle (the method's command,
which may jump every cycle) and returns the next state of a trajectory that stays
within the robot's joint position, speed, acceleration and jerk limits
(:class:`~elbowroom.kinematics.robot.Robot` ``lower``, ``upper``, ``max_speed``,
``max_acceleration``, ``max_jerk``). :func:`~elbowroom.control.limit_check.limit_excess`
checks any sampled joint trajectory against the same limits by finite differences.

How a step works
----------------
1. **Target.** The target position is clipped into
   ``[lower + POSITION_MARGIN, upper - POSITION_MARGIN]`` (flag ``TARGET_CLIPPED``).
   An optional target velocity is clipped to the speed limit and set to 0 where the
   position was clipped or where a stop from the target at that velocity
   (:func:`stopping_distance`) would leave the position limits
   (flag ``VELOCITY_CLIPPED``).
2. **Plan.** Ruckig (Community version, position interface) plans the time-optimal
   jerk-limited trajectory from the current state (position, velocity,
   acceleration) to the target, every joint on its own (``Synchronization.No``:
   with time synchronization a joint whose target sits at its limit stretches its
   profile to the slowest joint's duration and overshoots the limit; on the paper
   experiment replayed at 1 kHz that made 3502 of 12000 ticks fall back). The
   stage takes the state one cycle ``dt`` later as the *candidate*.
3. **Certify.** Joint j's candidate is accepted if its velocity and acceleration are
   within the limits and the fastest jerk-limited stop from it (velocity and
   acceleration to 0, ``|a| <= max_acceleration``, ``|j| <= max_jerk``; Ruckig's
   velocity-interface stop, here in closed form: ``_stop_segments``, at most three
   constant-jerk pieces) stays in ``[lower_j, upper_j]``. That is decided by a bound
   on the stop's excursion (``_stop_reach``: at the limits' worst state, then at the
   candidate's own speed and acceleration) where the candidate is far enough from the
   limits, and by the stop's exact position extrema (``_stop_extrema``: the start,
   the end and the one root of the velocity) elsewhere. The stop from the accepted
   state becomes joint j's *committed stop*; the state is kept, and the stop is a
   function of it. ``tests/test_hardware_stage.py`` checks the closed form against
   Ruckig's own stop (``Ruckig.calculate``, ``Trajectory.at_time``,
   ``position_extrema``) on 4000 seeded states of every branch.
4. **Fallback.** Every joint not accepted -- all of them after a Ruckig result
   other than ``Working`` or ``Finished`` (returned or raised as ``RuckigError``;
   its issues #19 and #68 report ``ErrorExecutionTimeCalculation`` when the target
   changes every cycle); the one joint whose stop would leave its limits or whose
   candidate exceeds a limit -- follows its committed stop for one cycle instead
   (flag ``FALLBACK`` plus the reason), sampled exactly (``_stop_state``). The
   committed stop was certified when its start state was accepted, and the closed
   form cannot fail, so the fallback is itself within every limit; the next cycle
   plans again from the braking state. The joints are independent (no
   synchronization), so mixing accepted and braking joints is consistent.

Invariant: every joint's state lies on a certified stop, so the stage never
commands a position outside ``[lower, upper]`` and can always stop inside them.
Ruckig's own ``min_position``/``max_position`` are not used: they are a Pro
feature; the Community version (checked on ruckig 0.19.4) accepts them and ignores
them (a 1-DoF move at 2 rad/s towards a target 0.1 rad ahead with
``max_position`` 0.12 overshoots to 0.186 and reports ``Working``).
``intermediate_positions`` are never set: with them the Community version calls
a remote API. Ruckig's ``position_extrema`` of a velocity-interface stop always
include position 0 (ruckig 0.19.4: a stop from 1.65 rad reports a minimum of 0.0),
harmless where 0 lies inside the limits (every iiwa joint) and avoided by the closed
form.

Cost: one Ruckig ``update`` (about 9 us warm, 14-16 us inside ``Avoider.step``) and
the Python around it; the target's clipping and the certificate each have a fast path
that decides exactly as the full computation (the clipping computes only joints near a
bound, the certificate computes the stop only near a position limit); after a step that
accepted every joint the state goes back to Ruckig in C++ (``pass_to_input``: the state
is Ruckig's output, bitwise); :meth:`HardwareStage.step_cubic` takes ``Avoider``'s last
four commands and forms the target velocity and acceleration in plain floats, and
:meth:`HardwareStage.follow_cubic` (``Avoider``'s use) returns only the positions and
``ok``. Measured with ``benchmarks/hardware_stage.py --passes 5 --avoider-passes 5``
(the paper experiment at 60 ms, load average 5-6 on 2 cores, ssik's seeded IK in the
same loop): the stage alone as ``Avoider`` drives it, median 28.7 us beside ssik's 29.0
us (0.99x, now with the differences and the validation inside the timing); inside
``Avoider.step`` (four avoiders interleaved with ssik, whose median there is 48.2 us):
``_execute`` 42.3 us plus the acceleration guard 5.9 us, 1.01x ssik's median (exact),
36.8 + 5.7 us, 0.89x (paper); Ruckig's ``update`` alone 15.7 / 14.2 us (0.33x / 0.30x),
the floor of the Python around it.

References
----------
Berscheid and Kröger, "Jerk-limited real-time trajectory generation with arbitrary
target states", RSS 2021 (Ruckig). pantor/ruckig issues #19 and #68
(``ErrorExecutionTimeCalculation`` with targets updated every cycle).
"""

from __future__ import annotations

import numpy as np

from .._checks import as_float_array, positive_scalar
from ..errors import InputError
from ..kinematics.robot import Robot
from .jerk_stop import (  # noqa: F401  (re-exported: the stage's stop, tested there)
    _stop_extrema,
    _stop_reach,
    _stop_segments,
    _stop_state,
    _stopping_distance,
    stopping_distance,
)
from .stage_limits import POSITION_MARGIN, StageLimits
from .stage_result import RESULT_RAISED, StageFlag, StageResult, _stage_result

__all__ = ["POSITION_MARGIN", "HardwareStage", "stopping_distance"]

_ZERO7 = (0.0,) * 7
#: Every joint rejected (a Ruckig error).
_ALL = tuple(range(7))


def _ruckig():
    import ruckig

    return ruckig


class HardwareStage:
    """Jerk-limited online trajectory stage in joint space (module docstring).

    Parameters
    ----------
    robot : Robot
        Its ``lower``, ``upper``, ``max_speed``, ``max_acceleration`` and
        ``max_jerk`` are the limits.
    dt : float
        Cycle time, s (> 0).
    arrive_in_cycle : bool
        Plan every joint to reach its target exactly one cycle later where the limits
        allow it (Ruckig's ``minimum_duration`` = ``dt`` with time synchronization),
        for a stream of commands at the control rate (``Avoider``'s use): the
        executed samples then equal the commands wherever those are within the limits.
        Default False: each joint time-optimal on its own (``Synchronization.No``;
        the 1 kHz replay's use, module docstring step 2). Measured on the evaluation's
        scenario 5 (seed 0) with the ``none`` method at 50 ms, commands whose peak
        acceleration is 0.005 of the limits (target velocity: the commands' backward
        difference): time-optimal planning arrives early and continues at the target
        velocity, overshoots and corrects, 0.26 of the acceleration limits and 4.2 mm
        flange tracking error (max after the first 20 samples, the start from rest);
        arriving in the cycle, 0.03 and below 0.01 mm.

    Examples
    --------
    >>> from elbowroom import Robot
    >>> stage = HardwareStage(Robot.iiwa7(), 0.001)
    >>> stage.reset(np.zeros(7))
    >>> res = stage.step(np.full(7, 0.1))
    >>> bool(res.ok), bool(np.all(np.abs(res.qdd) <= Robot.iiwa7().max_acceleration))
    (True, True)
    """

    def __init__(self, robot: Robot, dt: float, arrive_in_cycle: bool = False) -> None:
        if not isinstance(robot, Robot):
            raise InputError(f"robot: expected a Robot, got {type(robot).__name__}")
        self.robot = robot
        self.dt = positive_scalar(dt, "dt")
        rk = _ruckig()
        self._rk = rk
        self._ok_results = (int(rk.Result.Working), int(rk.Result.Finished))
        # The limits and their per-joint decisions (stage_limits.StageLimits), read as
        # the stage's own attributes in the loops of _advance (one lookup each).
        lim = self._limits = StageLimits(robot)
        self._lower, self._upper, self._lo_t, self._hi_t = lim.lower, lim.upper, lim.lo_t, lim.hi_t
        self._vmax, self._amax, self._jmax = lim.vmax, lim.amax, lim.jmax
        self._target_bounds, self._state_bounds = lim.target_bounds, lim.state_bounds
        # The first test of the target's clipping per joint (_cubic_checked).
        self._plain_bounds = tuple(b[1:5] for b in lim.target_bounds)
        self._certified, self._inside, self._clip_joint = lim.certified, lim.inside, lim.clip_joint
        self._inv_dt = 1.0 / self.dt
        self._otg = rk.Ruckig(7, self.dt)
        self._inp = rk.InputParameter(7)
        self._out = rk.OutputParameter(7)
        inp = self._inp
        inp.max_velocity = self._vmax
        inp.max_acceleration = self._amax
        inp.max_jerk = self._jmax
        inp.target_acceleration = [0.0] * 7
        inp.synchronization = rk.Synchronization.No
        self.arrive_in_cycle = bool(arrive_in_cycle)
        if self.arrive_in_cycle:
            inp.synchronization = rk.Synchronization.Time
            inp.minimum_duration = self.dt
        # Committed stops: joint j follows the stop (_stop_state) from entry j of the
        # state self._origin[j], self._joint_t[j] after it. The stop is a function of
        # that state, so keeping the state keeps the stop exactly.
        self._origin: list = [None] * 7
        self._joint_t = [0.0] * 7
        self._state: tuple[list, list, list] | None = None
        # True while the state is Ruckig's last output, bitwise (the last step accepted
        # every joint): the next step copies it into the input in C++
        # (OutputParameter.pass_to_input) instead of three list conversions.
        self._passed = False
        # The target velocity and acceleration objects last given to Ruckig: a constant
        # (_ZERO7) given again is not converted again.
        self._tv_set: object = None
        self._ta_set: object = None
        self._cubic_v, self._cubic_a = 1.0 / (6.0 * self.dt), 1.0 / (self.dt * self.dt)
        # _follow_own's last arguments and their lists: (q_target, q_last, q_last2, their
        # three lists), or None.
        self._own: tuple | None = None

    # ------------------------------------------------------------------ state
    @property
    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Current (q, qd, qdd), shape (7,) each.

        Raises
        ------
        InputError
            Before :meth:`reset`.
        """
        if self._state is None:
            raise InputError("state: the stage has no state yet; call reset(q) first")
        return tuple(np.array(x) for x in self._state)  # type: ignore[return-value]

    def reset(self, q, qd=None, qdd=None) -> None:
        """Set the current state (the robot's measured joints).

        Parameters
        ----------
        q : array, shape (7,)
            Joint positions, rad, within the position limits.
        qd : array, shape (7,), optional
            Joint velocities, rad/s (default 0), within the speed limits.
        qdd : array, shape (7,), optional
            Joint accelerations, rad/s^2 (default 0), within the acceleration limits
            and with ``|qdd| <= sqrt(2 max_jerk (max_speed - |qd|))`` (otherwise the
            speed limit would be exceeded whatever the jerk).

        Raises
        ------
        InputError
            Naming the argument: a wrong shape, a non-finite entry, a value outside
            its limit, or a state that cannot stop inside the position limits.
        """
        q = _vector(q, "q")
        qd = np.zeros(7) if qd is None else _vector(qd, "qd")
        qdd = np.zeros(7) if qdd is None else _vector(qdd, "qdd")
        state = self._limits.check_state(q, qd, qdd)
        self._own = None
        self._origin = [state] * 7
        self._joint_t = [0.0] * 7
        self._state = state
        self._passed = False

    # ------------------------------------------------------------------ step
    def step(self, q_target, qd_target=None, qdd_target=None) -> StageResult:
        """Advance one cycle towards a joint target (module docstring, steps 1-4).

        Parameters
        ----------
        q_target : array, shape (7,)
            Target joint positions, rad (clipped into the limits).
        qd_target : array, shape (7,), optional
            Target joint velocities at the target, rad/s (default 0).
        qdd_target : array, shape (7,), optional
            Target joint accelerations at the target, rad/s^2 (default 0; only with
            ``qd_target``): clipped to the acceleration limit and to the speed limit's
            headroom ``sqrt(2 max_jerk (max_speed - |qd_target|))``, and set to 0 where
            the target velocity was clipped (flag ``VELOCITY_CLIPPED``).

        Returns
        -------
        StageResult

        Raises
        ------
        InputError
            A wrongly shaped or non-finite target, or a step before :meth:`reset`.
        """
        if qd_target is None:
            (tq,) = self._targets((q_target, "q_target"))
            return self._result(*self._advance(tq, None, None))
        if qdd_target is None:
            tq, tv = self._targets((q_target, "q_target"), (qd_target, "qd_target"))
            return self._result(*self._advance(tq, tv, None))
        tq, tv, ta = self._targets(
            (q_target, "q_target"), (qd_target, "qd_target"), (qdd_target, "qdd_target")
        )
        return self._result(*self._advance(tq, tv, ta))

    def step_cubic(self, q_target, q_last, q_last2, q_last3) -> StageResult:
        """:meth:`step` towards ``q_target`` with the target velocity and acceleration of
        the cubic through the last four commands (third-order backward differences at
        the cycle time ``dt``): ``qd = (11 q - 18 q1 + 9 q2 - 2 q3) / (6 dt)``, ``qdd =
        (2 q - 5 q1 + 4 q2 - q3) / dt^2`` (in plain floats, the same operations in the
        same order as with numpy arrays, so bitwise the same).

        Parameters
        ----------
        q_target, q_last, q_last2, q_last3 : arrays, shape (7,)
            This command and the three before it, rad.

        Returns
        -------
        StageResult

        Raises
        ------
        InputError
            A wrongly shaped or non-finite argument, or a step before :meth:`reset`.
        """
        return self._result(*self._advance(*self._cubic(q_target, q_last, q_last2, q_last3)))

    def follow_cubic(self, q_target, q_last, q_last2, q_last3) -> tuple[np.ndarray, bool]:
        """:meth:`step_cubic`'s executed positions and ``ok`` only (``Avoider``'s use):
        the same step, bitwise, without building the :class:`StageResult`.

        Parameters
        ----------
        q_target, q_last, q_last2, q_last3 : arrays, shape (7,)
            This command and the three before it, rad.

        Returns
        -------
        q : array, shape (7,)
            Joint positions after the cycle, rad (``StageResult.q``).
        ok : bool
            ``StageResult.ok``: the step followed the plan to its target.

        Raises
        ------
        InputError
            As :meth:`step_cubic`.
        """
        adv = self._advance(*self._cubic(q_target, q_last, q_last2, q_last3))
        return np.array(adv[0]), adv[5]

    def _follow_own(self, q_target, q_last, q_last2, q_last3) -> tuple[np.ndarray, bool]:
        """:meth:`follow_cubic` for a caller that never changes the arrays it passes
        (``Avoider._execute``: its own copies of the commands): where ``q_last``,
        ``q_last2``, ``q_last3`` are the very objects passed as ``q_target``, ``q_last``,
        ``q_last2`` the cycle before, their lists (already checked finite) are reused
        and only the new target is converted; the same step, bitwise."""
        prev = self._own
        if prev is not None and q_last is prev[0] and q_last2 is prev[1] and q_last3 is prev[2]:
            tq, (q1, q2, q3) = _floats7(q_target, "q_target"), prev[3:]
        else:
            tq, q1, q2, q3 = self._targets(
                (q_target, "q_target"), (q_last, "q_last"), (q_last2, "q_last2"),
                (q_last3, "q_last3"),
            )  # fmt: skip
        self._own = (q_target, q_last, q_last2, tq, q1, q2)
        tv, ta, plain = self._cubic_checked(tq, q1, q2, q3)
        # (a copy: _advance clips the target in place, and tq is the next step's q_last)
        adv = self._advance(list(tq), tv, ta, plain)
        return np.array(adv[0]), adv[5]

    def _targets(self, *named) -> list:
        """The shared preamble of the steps: the stage has a state, and every
        ``(value, name)`` is 7 finite floats (as lists, in order)."""
        if self._state is None:
            raise InputError("state: the stage has no state yet; call reset(q) first")
        return [_floats7(value, name) for value, name in named]

    def _cubic(self, q_target, q_last, q_last2, q_last3) -> tuple[list, list, list, bool]:
        """The validated target, the cubic's velocity and acceleration (step_cubic) and
        :meth:`_cubic_checked`'s ``plain``: :meth:`_advance`'s arguments."""
        a, b, c, d = q_target, q_last, q_last2, q_last3
        if (
            self._state is not None
            and type(a) is np.ndarray and type(b) is np.ndarray
            and type(c) is np.ndarray and type(d) is np.ndarray
            and a.dtype is _F64 and b.dtype is _F64 and c.dtype is _F64 and d.dtype is _F64
            and a.shape == b.shape == c.shape == d.shape == (7,)
        ):  # fmt: skip
            # _floats7's fast path for the four at once: a finite sum, every entry finite.
            tq, q1, q2, q3 = a.tolist(), b.tolist(), c.tolist(), d.tolist()
            total = sum(tq) + sum(q1) + sum(q2) + sum(q3)
            if not total - total == 0.0:  # a non-finite entry (or an overflow)
                tq, q1, q2, q3 = self._targets(
                    (a, "q_target"), (b, "q_last"), (c, "q_last2"), (d, "q_last3")
                )
        else:
            tq, q1, q2, q3 = self._targets(
                (a, "q_target"), (b, "q_last"), (c, "q_last2"), (d, "q_last3")
            )
        tv, ta, plain = self._cubic_checked(tq, q1, q2, q3)
        return tq, tv, ta, plain

    def _cubic_checked(self, tq, q1, q2, q3) -> tuple[list, list, bool]:
        """The cubic's velocity and acceleration at the target from four lists of 7 finite
        floats (:meth:`step_cubic`'s differences), and in the same pass whether
        every joint passes :meth:`_advance`'s first target test (velocity, acceleration
        and position within the fast-path bounds: the clipping leaves such a target as it
        is, so _advance may skip that loop)."""
        cv, ca = self._cubic_v, self._cubic_a
        tv: list = []
        ta: list = []
        put_v, put_a = tv.append, ta.append
        plain = True
        for (vf, ar, vl, vh), x, y, z, w in zip(self._plain_bounds, tq, q1, q2, q3,
                                                strict=True):  # fmt: skip
            v = (11.0 * x - 18.0 * y + 9.0 * z - 2.0 * w) * cv
            a = (2.0 * x - 5.0 * y + 4.0 * z - w) * ca
            put_v(v)
            put_a(a)
            if plain and not (-vf <= v <= vf and -ar <= a <= ar and vl <= x <= vh):
                plain = False
        return tv, ta, plain

    def _result(self, q1, v1, a1, a0, flags, accepted, result) -> StageResult:
        """The :class:`StageResult` of :meth:`_advance`'s state."""
        inv_dt = self._inv_dt
        jerk = [(a - b) * inv_dt for a, b in zip(a1, a0, strict=True)]
        arr = np.fromiter(q1 + v1 + a1 + jerk, float, 28)  # one array: cheaper than four
        return _stage_result(arr[:7], arr[7:14], arr[14:21], arr[21:], flags, accepted, result)

    def _advance(self, tq: list, tv: list | None, ta: list | None, plain: bool = False) -> tuple:
        """:meth:`step` from validated lists of 7 floats (modified in place): the new
        state's lists ``(q, qd, qdd)``, the previous ``qdd``, the flags (int), ``ok`` and
        Ruckig's result code. ``plain``: every joint of the target is known to pass the
        clipping's first test (:meth:`_cubic_checked`), which is then skipped."""
        flags = 0
        if plain:
            pass
        elif tv is None:
            tv = ta = _ZERO7
            lo_t, hi_t = self._lo_t, self._hi_t
            for j in range(7):
                if not lo_t[j] <= tq[j] <= hi_t[j]:
                    flags |= self._clip_joint(j, tq, None, None)
        else:
            # A joint within the fast-path bounds (__init__) is left as it is, as the
            # full clipping would leave it.
            tal = ta
            if ta is None:
                ta = _ZERO7
            for (j, vf, ar, vl, vh, lt, ht, am, jm, lo, hi), x, v, a in zip(
                self._target_bounds, tq, tv, ta, strict=True
            ):
                if -vf <= v <= vf and -ar <= a <= ar:
                    if vl <= x <= vh:
                        continue
                    if lt <= x <= ht:  # only the stopping distance can decide
                        if v == 0.0:
                            continue
                        d = _stopping_distance(abs(v), am, jm)
                        if x + d <= hi if v > 0.0 else x - d >= lo:
                            continue
                flags |= self._clip_joint(j, tq, tv, tal)
        rk = self._rk
        inp, out = self._inp, self._out
        q0, v0, a0 = self._state
        if self._passed:
            # The state is the last plan's output, bitwise: Ruckig copies it over itself.
            out.pass_to_input(inp)
        else:
            inp.current_position = q0
            inp.current_velocity = v0
            inp.current_acceleration = a0
        inp.target_position = tq
        if tv is not self._tv_set:  # _ZERO7 stays set while the targets have no velocity
            inp.target_velocity = self._tv_set = tv
        if ta is not self._ta_set:
            inp.target_acceleration = self._ta_set = ta
        self._passed = False
        try:
            result = int(self._otg.update(inp, out))
        except rk.RuckigError:
            result = RESULT_RAISED
        rejected = _ALL
        if result in self._ok_results:
            q1, v1, a1 = out.new_position, out.new_velocity, out.new_acceleration
            rejected = None
            for (j, vt, at, fl, fh), x, v, a in zip(self._state_bounds, q1, v1, a1, strict=True):
                if -vt <= v <= vt and -at <= a <= at:
                    if fl <= x <= fh or self._certified(j, x, v, a):
                        continue  # its stop lies within the position limits
                    flags |= StageFlag.POSITION_LIMIT
                else:
                    flags |= StageFlag.LIMIT_EXCEEDED
                    if not self._inside(j, x, v, a):
                        flags |= StageFlag.POSITION_LIMIT
                if rejected is None:
                    rejected = [j]
                else:
                    rejected.append(j)
        else:
            flags |= StageFlag.RUCKIG_ERROR
            q1, v1, a1 = [0.0] * 7, [0.0] * 7, [0.0] * 7
        state = (q1, v1, a1)
        if rejected is None:
            self._origin = [state] * 7
            self._joint_t = [0.0] * 7
            self._passed = True
            accepted = True
        else:
            accepted = False
            flags |= StageFlag.FALLBACK
            dt, origin, times = self.dt, self._origin, self._joint_t
            amax, jmax, lo, hi = self._amax, self._jmax, self._lower, self._upper
            for j in range(7):
                if j not in rejected:
                    origin[j] = state
                    times[j] = 0.0
                    continue
                t = times[j] = times[j] + dt
                o = origin[j]
                x, v1[j], a1[j] = _stop_state(o[0][j], o[1][j], o[2][j], amax[j], jmax[j], t)
                # Rounding guard only: the certified stop lies inside.
                q1[j] = lo[j] if x < lo[j] else hi[j] if x > hi[j] else x
        self._state = state
        return q1, v1, a1, a0, flags, accepted, result

    def run(self, q_targets, qd_targets=None) -> tuple[np.ndarray, np.ndarray]:
        """Step through a target sequence from the current state.

        Parameters
        ----------
        q_targets : array, shape (N, 7), rad
        qd_targets : array, shape (N, 7), optional, rad/s

        Returns
        -------
        states : array, shape (N, 3, 7)
            (q, qd, qdd) after each step.
        flags : array of int, shape (N,)
            :class:`StageFlag` values.
        """
        q_targets = as_float_array(q_targets, "q_targets", (7,))
        if q_targets.ndim != 2:
            raise InputError(f"q_targets: expected shape (N, 7), got {q_targets.shape}")
        if qd_targets is not None:
            qd_targets = as_float_array(qd_targets, "qd_targets", (7,))
            if qd_targets.shape != q_targets.shape:
                raise InputError(
                    f"qd_targets: expected shape {q_targets.shape}, got {qd_targets.shape}"
                )
        n = len(q_targets)
        states = np.empty((n, 3, 7))
        flags = np.empty(n, dtype=np.int64)
        for i in range(n):
            res = self.step(q_targets[i], None if qd_targets is None else qd_targets[i])
            states[i, 0], states[i, 1], states[i, 2] = res.q, res.qd, res.qdd
            flags[i] = int(res.flags)
        return states, flags


def _vector(value, name: str) -> np.ndarray:
    arr = as_float_array(value, name, (7,))
    if arr.ndim != 1:
        raise InputError(f"{name}: expected shape (7,), got {arr.shape}")
    return arr


def _floats7(value, name: str) -> list:
    """A list of 7 finite floats (fast path for float64 arrays of shape (7,))."""
    if type(value) is np.ndarray and value.dtype is _F64 and value.shape == (7,):
        vals = value.tolist()
        total = sum(vals)
        if total - total == 0.0:  # NaN or Inf anywhere (or an overflow: slow path) gives NaN
            return vals
    return _vector(value, name).tolist()


#: The native float64 dtype (an identity check; any other dtype takes the slow path).
_F64 = np.dtype(np.float64)
