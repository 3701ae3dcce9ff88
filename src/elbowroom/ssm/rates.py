r"""The supervisor's rate candidates: is a task rate feasible this cycle?

:class:`RateCheck` holds the feasibility test of step 2 of
:class:`~elbowroom.ssm.Supervisor` (module docstring there): the predicted command at
a candidate rate must be within every joint limit, the path must still be stoppable
inside the position limits, and the separation rule, the margin rule and the elbow's
planned stop must hold; a free elbow also tries a few arm-angle rates.
"""

from __future__ import annotations

import numpy as np

from .braking import VETO_TOL
from .command import ALPHA_RATE_SPAN
from .scaling import admissible, stopping_room

__all__ = ["ESCAPE_RATES", "RateCheck"]

#: Arm-angle rate offsets (in ALPHA_RATE_SPAN) a free elbow's rate candidate also tries
#: where the extrapolated arm angle fails the separation rule: points of the fallback
#: grid (linspace(-1, 1, 41) steps by 0.05), so the command step can find them; small,
#: because one cycle's arm-angle rate change is bounded by the joint accelerations.
ESCAPE_RATES = (-0.1, 0.1, -0.25, 0.25)


class RateCheck:
    """The rate feasibility test of one :class:`~elbowroom.ssm.Supervisor` (module
    docstring).

    Parameters
    ----------
    supervisor : Supervisor
        Whose cycle state the test reads (not changed).
    """

    def __init__(self, supervisor) -> None:
        self.sup = supervisor

    def check(self, rate, alpha, d_rate, extra):
        """Feasibility of ``rate`` (module docstring, step 2): (ok, reason, separation
        result, joint, predicted command or None where it is not admissible).

        A free elbow (method other than ``"none"``) also tries the arm angles of
        :data:`ESCAPE_RATES` (arm-angle rates relative to the last one, a subset of the
        fallback grid of :meth:`~elbowroom.ssm.command.FinalCommand.choose`) and the
        last arm angle held where the extrapolated one fails the separation rule: the
        rate is feasible when some elbow motion keeps it.
        """
        sup = self.sup
        first = self.at(rate, alpha, d_rate, extra)
        if first[0] or first[1] != "separation" or not sup._free:
            return first
        a1, a0 = sup._alpha[1], sup._alpha[0]
        escapes = [a1 + sup.dt * ((a1 - a0) / sup.dt + k * ALPHA_RATE_SPAN) for k in ESCAPE_RATES]
        # And the arm angle held: the task's motion alone (the elbow's own is the final
        # command's business, FinalCommand.choose), so that an elbow that must brake does not
        # stop the task.
        for a in [*escapes, a1]:
            res = self.at(rate, a, d_rate, extra)
            if res[0]:
                return res
        return first

    def at(self, rate, alpha, d_rate, extra):
        """:meth:`check` at one arm angle."""
        sup = self.sup
        dt = sup.dt
        s_next = min(sup._s + rate * dt, sup.path.duration)
        q = sup._ik(s_next, alpha)
        if q is None:
            return False, "path", None, -1, None
        ok, why = admissible(sup.robot, q, sup._q, sup._qd, dt)
        if not ok:
            if why in ("position", "stopping"):
                qd = (q - sup._q) / dt
                room = np.minimum(
                    stopping_room(sup.robot, q, qd, dt),
                    np.minimum(q - sup.robot.lower, sup.robot.upper - q),
                )
                return False, "joint_limit", None, int(np.argmin(room)), None
            return False, "path", None, -1, None
        qd = (q - sup._q) / dt
        qd_alpha = sup._alpha_part(q, alpha, s_next)
        if sup._path_arrays is not None:
            fast = self._at_compiled(q, qd, qd_alpha, alpha, s_next, rate, d_rate, extra)
            if fast is not None:
                return fast
        sep = sup._sep(q, qd, rate, d_rate, extra, qd_alpha)
        qa = None
        if rate > 0.0:
            ahead = min(s_next + rate * rate * dt / (2.0 * d_rate), sup.path.duration)
            qa = sup._ik(ahead, alpha)
            if qa is None:
                return False, "path", sep, -1, q
            out = (qa < sup.robot.lower) | (qa > sup.robot.upper)
            if out.any():
                return False, "joint_limit", sep, int(np.argmax(out)), q
        if not sup._sep_ok(sep) or not sup._margin_ok(q):
            return False, "separation", sep, -1, q
        if rate > 0.0 and sup._humans.shape[0]:
            inside = sep.separation < sep.protective - VETO_TOL
            m_neg = bool(np.any(sup._m_before < 0.0))
            if np.any(inside) or m_neg:
                # Inside pairs may move on only where the braking stop's end pose (at the
                # same arm angle) does not bring them closer either; nor a negative
                # safety-volume margin lower.
                end = sup._sep(qa, np.zeros(7), 0.0, d_rate, extra)
                if np.any(inside & (end.separation < sup._before.separation - VETO_TOL)):
                    return False, "separation", sep, -1, q
                if m_neg and not sup._margin_ok(qa):
                    return False, "separation", sep, -1, q
        if not sup._braking.elbow_stop_ok(q, alpha, s_next, rate, d_rate, extra, qd_alpha, sep):
            return False, "separation", sep, -1, q
        if not self.stoppable(q, rate, sep):
            return False, "separation", sep, -1, q
        return True, "", sep, -1, q

    def stoppable(self, q, rate, sep) -> bool:
        r"""Where the task moves a pair inside its protective distance (``sep`` at the
        command ``q``), the robot can be at rest at the next cycle: every joint's speed
        :math:`|q_j - q_{prev,j}|/\Delta t \le \ddot q_{max,j} \Delta t`, so that
        holding ``q`` then is within the acceleration limits.

        Moving on inside S_p is allowed while no pair gets closer, but a person who
        moves turns the direction from the link to them (as for the elbow's own
        motion, :meth:`~.braking.BrakingPlan.elbow_stop_ok`): a link moving past them
        almost tangentially at full rate is, one frame later, moving towards them, and
        a stop along the path at the acceleration limits still moves it on (scenario
        675 of the 1000: the wrist-flange link 0.03 mm closer at S = 0.168 m,
        S_p = 0.494 m; along the path the first frame's person recedes all the way over
        the braking distance, the next frame's approaches all the way). From a
        stoppable speed the next cycle can hold the pose, whatever the frame shows."""
        sup = self.sup
        if rate <= 0.0 or not sup._humans.shape[0]:
            return True
        if not np.any(sep.separation < sep.protective - VETO_TOL):
            return True
        qd = np.abs(q - sup._q) / sup.dt
        return bool(np.all(qd <= sup.robot.max_acceleration * sup.dt))

    def _at_compiled(self, q, qd, qd_alpha, alpha, s_next, rate, d_rate, extra):
        """:meth:`at` after its admissibility check, the rules compiled
        (``Supervisor._command_rules``; the same checks and outcomes), or None."""
        sup = self.sup
        qa = None
        if rate > 0.0:
            ahead = min(s_next + rate * rate * sup.dt / (2.0 * d_rate), sup.path.duration)
            qa = sup._ik(ahead, alpha)
        fast = sup._command_rules(q, qd, qd_alpha, alpha, s_next, rate, d_rate, extra, False, qa)
        if fast is None:
            return None
        code, sep = fast
        if rate > 0.0:
            if qa is None:
                return False, "path", sep, -1, q
            out = (qa < sup.robot.lower) | (qa > sup.robot.upper)
            if out.any():
                return False, "joint_limit", sep, int(np.argmax(out)), q
        if code == 0 or (
            code < 0
            and not sup._braking.elbow_stop_ok(q, alpha, s_next, rate, d_rate, extra, qd_alpha, sep)
        ):
            return False, "separation", sep, -1, q
        if not self.stoppable(q, rate, sep):
            return False, "separation", sep, -1, q
        return True, "", sep, -1, q
