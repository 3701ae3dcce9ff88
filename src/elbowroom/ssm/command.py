r"""The supervisor's final command: the reference's, or a fallback within every limit.

:class:`FinalCommand` holds step 4 of :class:`~elbowroom.ssm.Supervisor` (module
docstring there): the avoider's command is checked against every joint limit and the
separation rule, and where it fails, the same pose at an admissible arm angle near the
avoider's (``"limited"``), the elbow braking (``"vetoed"``) or every joint braking off
the path (``"off_path"``) is commanded instead.
"""

from __future__ import annotations

import numpy as np

from ..kinematics import closed_form as _k
from .braking import VETO_TOL
from .scaling import admissible, limited_track

__all__ = ["ALPHA_GRID", "ALPHA_RATE_SPAN", "FinalCommand"]

#: Fallback arm angles (when the reference's command is outside a limit or unsafe):
#: this many arm-angle rates within +-ALPHA_RATE_SPAN rad/s of the last one (a joint
#: moving 2 rad per rad of arm angle changes its speed by 0.1 rad/s per grid step at
#: ALPHA_RATE_SPAN 1 and 41 points, 0.2 of the 10 rad/s^2 x 0.05 s allowed per cycle).
ALPHA_GRID = 41
ALPHA_RATE_SPAN = 1.0


class FinalCommand:
    """The final-command choice of one :class:`~elbowroom.ssm.Supervisor` (module
    docstring).

    Parameters
    ----------
    supervisor : Supervisor
        Whose cycle state the choice reads (not changed).
    """

    def __init__(self, supervisor) -> None:
        self.sup = supervisor

    def choose(self, q_ref, ref_ok, s_next, rate, d_rate, extra) -> tuple[np.ndarray, str]:
        """The final command and how it was found ("" for the reference's own).

        Candidates, in order (the first admissible and safe one is taken):

        1. the reference's command;
        2. ``"limited"``: the pose at ``s_next`` at the arm angle nearest the
           reference's among :data:`ALPHA_GRID` arm angles around the one the last
           two commands extrapolate to (arm-angle rates within +-ALPHA_RATE_SPAN of
           the last one), so the flange stays on its path;
        3. ``"vetoed"``: the same grid, the arm angle nearest the last one (the elbow
           brakes), allowed to enter S < S_p but not to bring a pair that is inside
           closer; if none is, the admissible one nearest the last arm angle;
        4. ``"off_path"``: every joint braking at its acceleration limit.

        Safe: the robot's motion does not take it from S >= S_p to S < S_p (against
        the current elements; 1, 2), no pair that is inside its protective
        distance at the command got there by the robot moving closer (1-3), and
        where the task moves a pair inside, the next cycle can hold the pose
        (:meth:`~.rates.RateCheck.stoppable`; 1, 2).
        """
        sup = self.sup
        dt = sup.dt
        before = sup._before  # the last command against the current elements

        def safe(q, entering_ok, alpha):
            if not sup._humans.shape[0]:
                return True
            qd_alpha = sup._alpha_part(q, alpha, s_next)
            qd = (q - sup._q) / dt
            fast = sup._command_rules(
                q, qd, qd_alpha, alpha, s_next, rate, d_rate, extra, entering_ok
            )
            if fast is not None:  # compiled, the same rules
                code, after = fast
                if not entering_ok and code != 0 and not sup._rates.stoppable(q, rate, after):
                    return False
                if code >= 0:
                    return bool(code)
                return sup._braking.elbow_stop_ok(
                    q, alpha, s_next, rate, d_rate, extra, qd_alpha, after
                )
            after = sup._sep(q, qd, rate, d_rate, extra, qd_alpha)
            if not entering_ok:
                if not sup._sep_ok(after) or not sup._rates.stoppable(q, rate, after):
                    return False
            else:
                inside = after.separation < after.protective - VETO_TOL
                closer = after.separation < before.separation - VETO_TOL
                if np.any(inside & closer):
                    return False
            return sup._margin_ok(q) and sup._braking.elbow_stop_ok(
                q, alpha, s_next, rate, d_rate, extra, qd_alpha, after
            )

        a_ref = sup._arm_angle(q_ref) if ref_ok else None
        if (
            ref_ok
            and admissible(sup.robot, q_ref, sup._q, sup._qd, dt)[0]
            and safe(q_ref, False, a_ref)
        ):
            return q_ref, ""
        a1, a0 = sup._alpha[1], sup._alpha[0]
        # (Not ``rate``: safe() reads the task rate of this cycle from the closure.)
        w_alpha = (a1 - a0) / dt
        grid = a1 + dt * (w_alpha + ALPHA_RATE_SPAN * np.linspace(-1.0, 1.0, ALPHA_GRID))
        goal = a_ref if ref_ok else a1
        # Also the arm angle held (the elbow at rest) and the reference's, if in range.
        grid = np.append(grid, [a1, min(max(goal, grid[0]), grid[-1])])
        # Lazily, nearest first: the IK and admissibility of a grid point only when the
        # search reaches it (the same choice as evaluating the whole grid first).
        cache: dict[int, np.ndarray | None] = {}
        search = None  # the compiled search's inputs (all statuses known)
        if sup._path_arrays is not None:
            # Compiled, the whole grid at once: the same IK and checks as below.
            robot = sup.robot
            status, qs, codes = sup._kern.grid_commands(
                *sup._path_arrays, float(s_next), robot.geometry, grid, sup.config,
                robot.lower, robot.upper, sup._q, True, sup._q, sup._qd, dt, robot.max_speed,
                robot.max_acceleration,
            )  # fmt: skip
            grid = [float(a) for a in grid]
            for i, st in enumerate(status.tolist()):
                if st >= 0:  # else the pose check refused it: the reference path below
                    q = None if st == _k.IKStatus.UNREACHABLE else qs[i]
                    sup._ik_cache.setdefault((s_next, grid[i]), q)
                    cache[i] = q if codes[i] == 0 else None
            if len(cache) == len(grid):
                search = (qs, codes == 0, np.asarray(grid, dtype=float))
        grid = [float(a) for a in grid]

        def admissible_q(i):
            if i not in cache:
                q = sup._ik(s_next, grid[i])
                ok = q is not None and admissible(sup.robot, q, sup._q, sup._qd, dt)[0]
                cache[i] = q if ok else None
            return cache[i]

        order = range(len(grid))
        first = None
        if ref_ok:
            by_goal = sorted(order, key=lambda i: abs(grid[i] - goal))
            if search is not None:
                first = sup._grid_search(by_goal, *search, s_next, rate, d_rate, extra, False)
            if first is not None and first >= 0:
                return cache[first], "limited"
            if first is None or first < -1:  # the reference search
                for i in by_goal:
                    q = admissible_q(i)
                    if q is not None and safe(q, False, grid[i]):
                        return q, "limited"
        by_last = sorted(order, key=lambda i: abs(grid[i] - a1))
        if search is not None:
            first = sup._grid_search(by_last, *search, s_next, rate, d_rate, extra, True)
            if first is not None and first >= -1:
                if first >= 0:
                    return cache[first], "vetoed"
                nearest = next((cache[i] for i in by_last if cache[i] is not None), None)
                if nearest is not None:
                    return nearest, "vetoed"
                return limited_track(sup.robot, sup._q, sup._q, sup._qd, dt), "off_path"
        nearest = None
        for i in by_last:
            q = admissible_q(i)
            if q is None:
                continue
            if nearest is None:
                nearest = q
            if safe(q, True, grid[i]):
                return q, "vetoed"
        if nearest is not None:
            return nearest, "vetoed"
        return limited_track(sup.robot, sup._q, sup._q, sup._qd, dt), "off_path"
