"""The jerk-limited stage's joint limits (:class:`StageLimits`): the robot's limits as
plain floats (Ruckig's lists), the fast-path bounds derived from them, and the per-joint
decisions of :class:`~elbowroom.control.hardware.HardwareStage` that use only them: the
target's clipping (its module docstring's step 1, :meth:`StageLimits.clip_joint`), the
stop's certificate (step 3, :meth:`StageLimits.certified`, :meth:`StageLimits.inside`)
and the check of a state given to ``reset`` (:meth:`StageLimits.check_state`).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from ..kinematics.robot import Robot
from .jerk_stop import _stop_extrema, _stop_reach, _stopping_distance
from .stage_result import StageFlag

__all__ = [
    "HEADROOM_SLACK",
    "LIMIT_RTOL",
    "POSITION_MARGIN",
    "REACH_SLACK",
    "STATE_RTOL",
    "StageLimits",
]

#: Targets are clipped this far inside the position limits, rad: far above Ruckig's
#: position accuracy (1e-8 in its test suite) so that a target at a limit never gets a
#: certified stop rejected by rounding, far below any meaningful joint angle.
POSITION_MARGIN = 1e-6
#: Relative tolerance on the candidate's velocity and acceleration against the limits:
#: Ruckig holds them to 1e-12 absolute (its README); anything above this is an error.
LIMIT_RTOL = 1e-9
#: Ruckig holds the velocity limit when |a| <= sqrt(2 j (v_max - |v|)) (its README,
#: "Input Validation"); :meth:`StageLimits.check_state` (the stage's ``reset``) checks
#: that condition with this relative slack.
STATE_RTOL = 1e-9
#: Relative margin on the speed below which a target acceleration's headroom
#: ``sqrt(2 j (v_max - |v|))`` is certainly the acceleration limit (the fast path of
#: the stage's ``step``): far above the sqrt's rounding (1e-16), far below any
#: speed that matters.
HEADROOM_SLACK = 1e-9
#: Added to the bound on a stop's excursion (``_stop_reach``) before a joint that far
#: from its limits is certified without computing its stop, rad: above the rounding of
#: the computed extrema (1e-15 rad), below anything physical.
REACH_SLACK = 1e-9


class StageLimits:
    """The limits of ``robot`` as the stage checks them (module docstring).

    Attributes (lists of 7 floats, per joint): ``lower``, ``upper`` (rad), ``lo_t``,
    ``hi_t`` (the target's clipping bounds, POSITION_MARGIN inside), ``vmax``, ``amax``,
    ``jmax`` (the speed, acceleration and jerk limits), ``vtol``, ``atol`` (those with
    LIMIT_RTOL), ``far_lo``, ``far_hi`` (a candidate between them is certified without
    computing its stop); ``target_bounds`` and ``state_bounds``: the bounds of the loops
    of ``HardwareStage._advance``, one tuple per joint.
    """

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self.lower = robot.lower.tolist()
        self.upper = robot.upper.tolist()
        self.lo_t = (robot.lower + POSITION_MARGIN).tolist()
        self.hi_t = (robot.upper - POSITION_MARGIN).tolist()
        self.vmax = robot.max_speed.tolist()
        self.amax = robot.max_acceleration.tolist()
        self.jmax = robot.max_jerk.tolist()
        self.vtol = [v * (1.0 + LIMIT_RTOL) for v in self.vmax]
        self.atol = [a * (1.0 + LIMIT_RTOL) for a in self.amax]
        # Fast paths (every one decides exactly as the full computation would):
        # a target velocity needs its stopping distance checked only where a stop at the
        # full speed could leave the limits; a target acceleration's headroom is the
        # acceleration limit where |v| <= vfree (the margin keeps rounding of the sqrt
        # from deciding); a candidate's stop needs computing only within _stop_reach of
        # a limit (REACH_SLACK: rounding of the computed extrema).
        dfull = [
            _stopping_distance(v, a, j)
            for v, a, j in zip(self.vmax, self.amax, self.jmax, strict=True)
        ]
        self.vlo = [lo + d for lo, d in zip(self.lower, dfull, strict=True)]
        self.vhi = [hi - d for hi, d in zip(self.upper, dfull, strict=True)]
        self.vfree = [
            v - a * a / (2.0 * j) * (1.0 + HEADROOM_SLACK)
            for v, a, j in zip(self.vmax, self.amax, self.jmax, strict=True)
        ]
        self.aroom = [a * (1.0 - LIMIT_RTOL) for a in self.amax]
        reach = [
            _stop_reach(v, at, a, j) + REACH_SLACK
            for v, at, a, j in zip(self.vtol, self.atol, self.amax, self.jmax, strict=True)
        ]
        self.far_lo = [lo + d for lo, d in zip(self.lower, reach, strict=True)]
        self.far_hi = [hi - d for hi, d in zip(self.upper, reach, strict=True)]  # fmt: skip
        # The same bounds per joint, for the loops of the stage's step (one tuple unpacked per joint
        # is cheaper than a list lookup per bound).
        self.target_bounds = tuple(zip(range(7), self.vfree, self.aroom, self.vlo,
            self.vhi, self.lo_t, self.hi_t, self.amax, self.jmax, self.lower,
            self.upper, strict=True))  # fmt: skip
        self.state_bounds = tuple(zip(range(7), self.vtol, self.atol, self.far_lo,
            self.far_hi, strict=True))  # fmt: skip

    def check_state(self, q, qd, qdd) -> tuple[list, list, list]:
        """The state ``(q, qd, qdd)`` (validated float arrays, shape (7,)) as lists, after
        checking it as :meth:`HardwareStage.reset
        <elbowroom.control.hardware.HardwareStage.reset>` says (InputError naming the
        argument otherwise)."""
        robot = self.robot
        out = np.nonzero((q < robot.lower) | (q > robot.upper))[0]
        if out.size:
            j = int(out[0])
            raise InputError(
                f"q: joint {j + 1} at {q[j]:.6g} rad is outside its limits"
                f" [{robot.lower[j]:.6g}, {robot.upper[j]:.6g}]"
            )
        fast = np.nonzero(np.abs(qd) > robot.max_speed)[0]
        if fast.size:
            j = int(fast[0])
            raise InputError(
                f"qd: joint {j + 1} at {qd[j]:.6g} rad/s exceeds its speed limit"
                f" {robot.max_speed[j]:.6g}"
            )
        room = np.sqrt(2.0 * robot.max_jerk * (robot.max_speed - np.abs(qd)))
        bad = np.nonzero(
            (np.abs(qdd) > robot.max_acceleration) | (np.abs(qdd) > room * (1.0 + STATE_RTOL))
        )[0]
        if bad.size:
            j = int(bad[0])
            raise InputError(
                f"qdd: joint {j + 1} at {qdd[j]:.6g} rad/s^2 exceeds its acceleration limit"
                f" {robot.max_acceleration[j]:.6g} or the speed limit's headroom"
                f" sqrt(2 j (v_max - |qd|)) = {room[j]:.6g}"
            )
        state = (q.tolist(), qd.tolist(), qdd.tolist())
        for j in range(7):
            if not self.inside(j, state[0][j], state[1][j], state[2][j]):
                raise InputError(
                    f"qd: from this state joint {j + 1} cannot stop inside its position limits"
                )
        return state

    def certified(self, j: int, p: float, v: float, a: float) -> bool:
        """:meth:`inside` for a state within the speed and acceleration limits, by the
        bound of :func:`_stop_reach` at its own ``|v|`` and ``|a|`` first (the
        stop's excursion is within it), by the stop's extrema where that does not
        decide."""
        amax, jmax = self.amax[j], self.jmax[j]
        aa = abs(a)
        vb = abs(v) + aa * aa / (2.0 * jmax)
        d = _stopping_distance(vb, amax, jmax) + vb * aa / jmax + REACH_SLACK
        if self.lower[j] + d <= p <= self.upper[j] - d:
            return True
        return self.inside(j, p, v, a)

    def inside(self, j: int, p: float, v: float, a: float) -> bool:
        """Whether joint j's stop from ``(p, v, a)`` (:func:`_stop_segments`) stays within
        its position limits (False for NaN)."""
        lo, hi = _stop_extrema(p, v, a, self.amax[j], self.jmax[j])
        return lo >= self.lower[j] and hi <= self.upper[j]

    def clip_joint(self, j: int, tq: list, tv: list | None, ta: list | None) -> int:
        """Clip joint j's target position ``tq[j]``, velocity ``tv[j]`` and acceleration
        ``ta[j]`` in place (None: not given) as the stage's module docstring's step 1 and
        :meth:`HardwareStage.step <elbowroom.control.hardware.HardwareStage.step>` say;
        the flags."""
        flags = 0
        x = tq[j]
        clipped = True
        if x < self.lo_t[j]:
            tq[j] = self.lo_t[j]
        elif x > self.hi_t[j]:
            tq[j] = self.hi_t[j]
        else:
            clipped = False
        if clipped:
            flags = StageFlag.TARGET_CLIPPED
        if tv is None:
            return flags
        given = v = tv[j]
        vmax = self.vmax[j]
        if clipped and v != 0.0:
            v = tv[j] = 0.0
            flags |= StageFlag.VELOCITY_CLIPPED
        elif not clipped:
            if v > vmax:
                v = tv[j] = vmax
                flags |= StageFlag.VELOCITY_CLIPPED
            elif v < -vmax:
                v = tv[j] = -vmax
                flags |= StageFlag.VELOCITY_CLIPPED
            if v != 0.0:
                d = _stopping_distance(abs(v), self.amax[j], self.jmax[j])
                if (v > 0.0 and tq[j] + d > self.upper[j]) or (
                    v < 0.0 and tq[j] - d < self.lower[j]
                ):
                    v = tv[j] = 0.0
                    flags |= StageFlag.VELOCITY_CLIPPED
        if ta is None:
            return flags
        a = ta[j]
        if v != given:
            if a != 0.0:
                flags |= StageFlag.VELOCITY_CLIPPED
            ta[j] = 0.0
            return flags
        amax, jmax = self.amax[j], self.jmax[j]
        room = min(amax, math.sqrt(max(0.0, 2.0 * jmax * (vmax - abs(v)))))
        room *= 1.0 - LIMIT_RTOL
        if a > room:
            ta[j] = room
            flags |= StageFlag.VELOCITY_CLIPPED
        elif a < -room:
            ta[j] = -room
            flags |= StageFlag.VELOCITY_CLIPPED
        return flags
