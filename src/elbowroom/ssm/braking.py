r"""The supervisor's braking: the elbow's planned stop and a protective stop's rate.

:class:`BrakingPlan` holds the two checks of :class:`~elbowroom.ssm.Supervisor` that
plan a stop ahead of the command (module docstring there, "The arm angle's own
motion" and step 3):

- :meth:`BrakingPlan.elbow_stop_ok`: the arc the elbow's stop takes from a command
  keeps the separation rule and no negative safety-volume margin falls on it;
- :meth:`BrakingPlan.brake_rate`: the rate of a protective stop's cycle, braking at
  the joints' whole acceleration limits where the command stays admissible.

Both read the supervisor's cycle state (its last command, arm angles, elements, IK
and margin caches); the plan is one object per supervisor.
"""

from __future__ import annotations

import math

import numpy as np

from ..kinematics import closed_form as _k
from .scaling import admissible
from .separation import FD_STEP, alpha_stopping_time

__all__ = [
    "BRAKE_BISECTIONS",
    "HOLD_TOL",
    "MARGIN_LIPSCHITZ",
    "PLAN_SAMPLES",
    "VETO_TOL",
    "BrakingPlan",
]

#: Relative slack of "the elbow stops within one cycle" (its stopping time against the
#: cycle time): the rounding of a stopping time computed from a command built to stop
#: in exactly one cycle.
HOLD_TOL = 1e-9

#: A command that brings a pair inside its protective distance closer by more than
#: this (m), or a pair from S >= S_p to S < S_p - VETO_TOL, is replaced: far below any
#: tracker's resolution, above the rounding of a rate chosen at S = S_p exactly.
VETO_TOL = 1e-9
#: Most poses at which the elbow's planned stop is checked (one per cycle of the stop,
#: evenly spread where the stop takes longer): 12 cycles are 0.6 s at 20 Hz, longer
#: than the stop of the fastest arm-angle rate within the iiwa's speed limits here.
PLAN_SAMPLES = 12
#: Bisection steps of a protective stop's braking rate (:meth:`BrakingPlan.brake_rate`):
#: 1/64 of the interval between the planned and the full deceleration.
BRAKE_BISECTIONS = 6
#: How much the safety-volume margin is taken to fall per metre the key points move,
#: for deciding when an elbow counts as near (must be stoppable within a cycle): the
#: volume's axes move with the key points (1) and its radius profile stretches with the
#: link lengths. Not a bound: the paper's volume is discontinuous in the joints
#: (measured: random scene 8, lean parameters, sample 210: 0.212 m -> -0.009 m for a
#: 5 mrad step, dense sampling of the segment agrees), so the margin rule itself is
#: evaluated exactly at every command (_margin_ok) and at every pose of a stop plan.
MARGIN_LIPSCHITZ = 2.0


class BrakingPlan:
    """The braking checks of one :class:`~elbowroom.ssm.Supervisor` (module docstring).

    Parameters
    ----------
    supervisor : Supervisor
        Whose cycle state the checks read (not changed).
    """

    def __init__(self, supervisor) -> None:
        self.sup = supervisor

    def elbow_stop_ok(self, q, alpha, s_next, rate, d_rate, extra, qd_alpha, after) -> bool:
        r"""The elbow's planned stop from the command ``q`` (arm angle ``alpha``, arm-angle
        part ``qd_alpha`` of its velocity) keeps the separation rule: the elbow braking
        at constant deceleration over :math:`T_\alpha` (separation's elbow stopping
        time) turns the arm angle on by :math:`w T_\alpha / 2` while the path stops;
        at every cycle of the stop (at most :data:`PLAN_SAMPLES` poses) a pair that
        gets closer must stay outside its at-rest protective distance plus the
        person's approach during the stop, and no negative safety-volume margin may
        fall. The actual braking (``"vetoed"``: the admissible arm angle nearest the
        last one) is at least as fast, so it stops on a prefix of this arc.

        The plan holds for the elements as they are; a person who moves turns the
        direction from the elbow to them (by up to :math:`v_h \Delta t / d` per cycle at
        axis distance :math:`d`, any direction when they touch the link). So where a
        pair of the elbow links could be inside its protective distance at the next
        cycle (``after``: S and S_p at the command; the person and the elbow each
        moving one cycle on), or a safety-volume margin negative, the elbow must be
        able to stop within one cycle (:math:`T_\alpha \le \Delta t`; with the task at
        rest, on the joints' whole acceleration limits): whatever the next frame shows,
        the next command can hold the arm angle."""
        sup = self.sup
        if not sup._free or not sup._humans.shape[0] or not np.any(qd_alpha != 0.0):
            return True
        dt = sup.dt
        p = sup.ssm
        if sup._path_arrays is not None and sup._volume is not None and extra is sup._extra:
            # Compiled, the same operations (-1: a pose the compiled pose check refuses).
            robot, ref = sup.robot, sup._q
            ok = sup._kern.elbow_stop(
                *sup._path_arrays, sup.path.duration, robot.geometry, sup.config, robot.lower,
                robot.upper, sup._zeros if ref is None else ref, ref is not None, q, qd_alpha,
                float(alpha), float(sup._alpha[1]), dt, float(s_next), float(rate),
                float(d_rate), float(sup._rate), sup._humans, sup._radii, sup._r_k,
                sup._levers, robot.max_acceleration, p.braking_share, p.human_speed,
                p.reaction_time, p.intrusion, p.human_uncertainty, p.robot_uncertainty,
                np.ascontiguousarray(after.separation), np.ascontiguousarray(after.protective),
                sup._extra, *sup._volume, VETO_TOL, PLAN_SAMPLES, MARGIN_LIPSCHITZ, HOLD_TOL,
            )  # fmt: skip
            if ok >= 0:
                return bool(ok)
        w = (alpha - sup._alpha[1]) / dt
        t_a = alpha_stopping_time(sup.robot, qd_alpha, sup.ssm.braking_share)
        if not math.isfinite(t_a):
            return False
        rest = p.human_speed * (p.reaction_time + t_a) + p.intrusion + p.human_uncertainty
        rest += p.robot_uncertainty
        # Cheap bound first: no point of the two elbow links moves further than the
        # elbow along its arc (the shoulder and the wrist stay), |w| rho T/2.
        if sup._kern is not None:
            v_elbow = sup._kern.elbow_speed(sup.robot.geometry, q, qd_alpha)
        else:
            h = FD_STEP
            kp = _k.key_points(sup.robot.geometry, np.stack([q + h * qd_alpha, q - h * qd_alpha]))
            v_elbow = float(np.linalg.norm(kp[0, 1] - kp[1, 1])) / (2.0 * h)
        arc = 0.5 * t_a * v_elbow
        sep_now = after
        m_now = sup._margins(q)
        t_p = rate / d_rate * dt if rate > 0.0 else 0.0
        if np.min(sep_now.separation[1:3]) - arc >= rest:
            # No pair within the arc's reach; the margin (discontinuous in the joints)
            # at the stop's end pose still may not be negative and lower.
            s_end = min(s_next + 0.5 * rate * t_p, sup.path.duration)
            q_end = sup._ik(s_end, alpha + 0.5 * w * t_a)
            if q_end is None:
                return False
            m_end = sup._margins(q_end)
            return not bool(np.any((m_end < 0.0) & (m_end < m_now - VETO_TOL)))
        reach = (p.human_speed + v_elbow) * dt  # one cycle of the person and the elbow
        near = np.any(after.separation[1:3] - reach < after.protective[1:3]) or np.any(
            m_now - MARGIN_LIPSCHITZ * reach < 0.0
        )
        if near:
            # With the task at rest (this cycle and the last) the elbow's one-cycle
            # stop may use the joints' whole acceleration limits, else what the
            # task's stop leaves (separation's T_alpha).
            resting = rate == 0.0 and sup._rate == 0.0
            t_hold = float(np.max(np.abs(qd_alpha) / sup.robot.max_acceleration))
            if (t_hold if resting else t_a) > dt * (1.0 + HOLD_TOL):
                return False
        # The stop cycle by cycle: the elbow at constant deceleration over t_a, the
        # path at d_rate per cycle (t_p), sampled at most PLAN_SAMPLES times.
        n = min(max(1, math.ceil(t_a / dt)), PLAN_SAMPLES)
        ts = np.linspace(t_a / n, t_a, n)
        if sup._path_arrays is not None and sup._volume is not None and extra is sup._extra:
            # Compiled, the same loop (-1: a pose the compiled pose check refuses).
            robot, ref = sup.robot, sup._q
            ok = sup._kern.elbow_plan(
                *sup._path_arrays, sup.path.duration, robot.geometry, sup.config, robot.lower,
                robot.upper, sup._zeros if ref is None else ref, ref is not None, ts,
                float(alpha), float(w), float(t_a), float(t_p), float(s_next), float(rate),
                float(rest), VETO_TOL, sup._humans, sup._radii, sup._r_k, sup._levers,
                robot.max_acceleration, p.braking_share, p.human_speed, p.reaction_time,
                p.intrusion + p.human_uncertainty + p.robot_uncertainty,
                np.ascontiguousarray(sep_now.separation), m_now, sup._extra, *sup._volume,
            )  # fmt: skip
            if ok >= 0:
                return bool(ok)
        prev_sep, prev_m = sep_now, m_now
        for t in ts:
            a_t = alpha + w * (t - 0.5 * t * t / t_a)
            tp = min(t, t_p)
            s_t = s_next + (rate * (tp - 0.5 * tp * tp / t_p) if t_p > 0.0 else 0.0)
            q_t = sup._ik(min(s_t, sup.path.duration), a_t)
            if q_t is None:
                return False
            sep_t = sup._sep(q_t, sup._zeros, 0.0, d_rate, extra)
            closer = sep_t.separation < prev_sep.separation - VETO_TOL
            if np.any(closer & (sep_t.separation < rest)):
                return False
            m_t = sup._margins(q_t)
            if np.any((m_t < 0.0) & (m_t < prev_m - VETO_TOL)):
                return False
            prev_sep, prev_m = sep_t, m_t
        return True

    def brake_rate(self, r_lo: float, d_rate: float, alpha: float) -> float:
        """The rate of a protective stop's cycle: 0 where holding the pose at ``alpha``
        is within every joint limit, else the lowest rate down to
        ``rate - d_rate / braking_share`` (the joints' whole acceleration limits, not
        the share the planned rate changes use) whose command at ``alpha`` is within
        every joint limit, else ``r_lo``; :data:`BRAKE_BISECTIONS` steps.

        ``d_rate`` is a first-order bound along the path, so the true limits can allow
        more: a pair moving inside S_p at a speed from which every joint can stop within
        one cycle (:meth:`~.rates.RateCheck.stoppable`) must then stop at once, not at
        the floor (scenario 675 started at rest: a rate floor of 0.0027 moved the
        wrist-flange link 2.3e-7 m closer to the person)."""
        sup = self.sup
        if r_lo <= 0.0:
            return 0.0
        floor = max(0.0, sup._rate - d_rate / sup.ssm.braking_share)

        def fits(rate):
            q = sup._ik(min(sup._s + rate * sup.dt, sup.path.duration), alpha)
            return q is not None and admissible(sup.robot, q, sup._q, sup._qd, sup.dt)[0]

        if floor > 0.0 and fits(0.0):
            return 0.0
        if fits(floor):
            return floor
        lo, hi = floor, r_lo
        for _ in range(BRAKE_BISECTIONS):
            mid = 0.5 * (lo + hi)
            if fits(mid):
                hi = mid
            else:
                lo = mid
        return hi
