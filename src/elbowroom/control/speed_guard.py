"""The speed guard: no command moves a joint faster than its speed limit.

It checks every command against the joint speed limits with the real IK (not the
linearized rate): it shortens the arm-angle step, and where holding the arm angle is
already too fast for the next pose (near a shoulder or wrist singularity) it takes the
admissible arm angle nearest the request within :data:`SPEED_SEARCH` rad. Where no arm
angle makes the pose reachable within the limits in one step (after a stretch of
unreachable poses, or where the path crosses a shoulder or wrist singularity), the
command approaches the target in joint space at the speed limits
(:meth:`SpeedGuard.toward`): it never jumps, and the step reports that it does not
track the pose. Joint angles are unwrapped relative to the last command
(:meth:`SpeedGuard.continuous`).
"""

from __future__ import annotations

import math

import numpy as np

from ..kinematics import closed_form as _k
from ..kinematics.robot import Robot

__all__ = ["CATCH_UP_FRACTION", "SPEED_SEARCH", "SPEED_SEARCH_POINTS", "SpeedGuard"]

#: Speed guard: when holding the arm angle is already too fast for the new pose, arm
#: angles within +-SPEED_SEARCH rad (SPEED_SEARCH_POINTS each side) are tried.
SPEED_SEARCH = 0.05
SPEED_SEARCH_POINTS = 20
#: A catching-up step moves each joint at most this share of its speed limit times dt:
#: the rounding of last + step - last then stays inside the limit.
CATCH_UP_FRACTION = 1.0 - 1e-9


def _compiled_ik():
    """The compiled scalar IK (the step geometry's numba backend), or None without numba."""
    from .._kernels import fastgeom

    backend = fastgeom.get_backend("auto")
    return backend.ik if backend.name == "numba" else None


class SpeedGuard:
    """Joint-speed check of the commands of one robot at sample time ``dt``.

    ``last_q`` is the last command (set by the avoider), the reference of both
    the unwrapping and the speed check.
    """

    def __init__(self, robot: Robot, dt: float, config: int) -> None:
        self.robot, self.dt, self.config = robot, dt, config
        # Per-joint step limit as plain floats: the checks of every step run on 7 floats,
        # where numpy's per-call overhead (a few us per reduction) would dominate.
        self._step_limit = (robot.max_speed * dt).tolist()
        self._bounds = list(zip(robot.lower.tolist(), robot.upper.tolist(), strict=True))
        self._last: np.ndarray | None = None
        self._last_list: list | None = None

    @property
    def last_q(self) -> np.ndarray | None:
        """The last command (7,), or None before the first one."""
        return self._last

    @last_q.setter
    def last_q(self, q) -> None:
        self._last = q
        self._last_list = None if q is None else np.asarray(q, dtype=float).tolist()

    def continuous(self, q):
        """Joint angles unwrapped relative to the last command (the IK reports (-pi, pi]):
        a joint passing +-pi moves a little, not a turn. Such a joint is beyond the iiwa's
        limits anyway; the command stays continuous for the controller."""
        last = self._last_list
        q = np.asarray(q, dtype=float)
        if last is None:
            return q
        pi = math.pi
        for a, b in zip(q.tolist(), last, strict=True):
            if not -pi <= a - b <= pi:  # also a NaN
                break
        else:
            return q  # the usual case: unchanged, bit for bit
        if not np.all(np.isfinite(q)):
            return q
        jump = q - self._last
        turns = np.round(jump / (2.0 * np.pi))
        return np.where(np.abs(jump) > np.pi, q - 2.0 * np.pi * turns, q)

    def within(self, q) -> bool:
        """True when ``q`` (7,) is reachable from the last command within the speed limits."""
        qc = self.continuous(q).tolist()
        return all(
            abs(a - b) <= v for a, b, v in zip(qc, self._last_list, self._step_limit, strict=True)
        )

    def inside_position_limits(self, q) -> bool:
        """:meth:`Robot.within_limits` for one command ``q`` (7,) on plain floats (False
        for a NaN)."""
        return all(lo <= x <= hi for x, (lo, hi) in zip(q.tolist(), self._bounds, strict=True))

    def toward(self, q) -> np.ndarray:
        """The command one step from the last one towards ``q`` (7,), every joint at
        most :data:`CATCH_UP_FRACTION` of its speed limit times ``dt``."""
        lim = self.robot.max_speed * (self.dt * CATCH_UP_FRACTION)
        last = self.last_q
        return last + np.clip(self.continuous(q) - last, -lim, lim)

    def limit(self, filt, rows, alpha_prev, alpha_f, q, status, flange=None):
        """Shorten the arm-angle step until every joint is within its speed limit.

        ``rows`` is the flange pose as nested lists; ``flange`` the same pose as a
        float64 (4, 4) array, which lets the search solve with the compiled IK (bitwise
        equal to the plain one, a third of its cost).
        Returns (alpha, q, status, limited); ``filt``'s last output is set to the
        commanded arm angle when it changed.
        """
        limit = self._step_limit
        last = self._last_list

        def excess(qq):
            qq = self.continuous(qq)
            return max(abs(a - b) / v for a, b, v in zip(qq.tolist(), last, limit, strict=True))

        if excess(q) <= 1.0:
            return alpha_f, q, status, False
        solve = self._solver(rows, flange)
        anchor = alpha_prev
        q_lo, st_lo = solve(anchor)
        if excess(q_lo) > 1.0:
            # Holding the arm angle is too fast for the new pose (near a shoulder or
            # wrist singularity a small change of alpha turns q1/q3 or q5/q7 quickly):
            # the admissible arm angle nearest the requested one within
            # SPEED_SEARCH, if any. If none, the pose itself asks for the speed.
            anchor = self._anchor(solve, alpha_prev, alpha_f, excess)
            if anchor is None:
                # The pose itself asks for the speed: do not add to it by moving alpha.
                if excess(q_lo) < excess(q):
                    filt.replace_output(alpha_prev)
                    return alpha_prev, self.continuous(np.asarray(q_lo)), st_lo, True
                return alpha_f, q, status, True
        lo, hi = 0.0, 1.0  # fraction of the step from the anchor to alpha_f
        for _ in range(30):  # 2^-30 of the step: far below any joint resolution
            mid = 0.5 * (lo + hi)
            qm, _ = solve(anchor + mid * (alpha_f - anchor))
            if excess(qm) <= 1.0:
                lo = mid
            else:
                hi = mid
        alpha_lim = anchor + lo * (alpha_f - anchor)
        filt.replace_output(alpha_lim)
        q_lim, st_lim = solve(alpha_lim)
        return alpha_lim, self.continuous(np.asarray(q_lim)), st_lim, True

    def _solver(self, rows, flange):
        """``alpha -> (q, status)`` at this step's pose: the compiled IK where numba runs
        the step and ``flange`` is given, else the plain-float core."""
        geom, cfg = self.robot.geometry, self.config
        if flange is not None:
            kernel = _compiled_ik()
            if kernel is not None:
                return lambda a: kernel(geom, flange, a, cfg)
        return lambda a: _k.ik_scalar(geom, rows, a, cfg)

    def _anchor(self, solve, alpha_prev, alpha_f, excess):
        """An arm angle near ``alpha_prev`` at which the new pose is within the speed
        limits (the one nearest ``alpha_f``), or None.

        A scan of SPEED_SEARCH_POINTS angles each side, then, if none is admissible,
        a golden-section refinement around the scan's least excess: near a shoulder
        singularity the admissible window is a few mrad wide.
        """

        def score(a):
            qa, st = solve(a)
            return math.inf if st == _k.IKStatus.UNREACHABLE else excess(qa)

        h = SPEED_SEARCH / SPEED_SEARCH_POINTS
        cands = [alpha_prev + h * k for k in range(-SPEED_SEARCH_POINTS, SPEED_SEARCH_POINTS + 1)]
        scores = [score(a) for a in cands]
        ok = [a for a, e in zip(cands, scores, strict=True) if e <= 1.0]
        if ok:
            return min(ok, key=lambda a: abs(a - alpha_f))
        i = min(range(len(cands)), key=scores.__getitem__)
        lo, hi = cands[i] - h, cands[i] + h
        g = 0.5 * (math.sqrt(5.0) - 1.0)
        c, d = hi - g * (hi - lo), lo + g * (hi - lo)
        fc, fd = score(c), score(d)
        for _ in range(40):  # (0.618)^40 of 2h: ~1e-10 rad
            if fc <= 1.0:
                return c
            if fd <= 1.0:
                return d
            if fc < fd:
                hi, d, fd = d, c, fc
                c = hi - g * (hi - lo)
                fc = score(c)
            else:
                lo, c, fc = c, d, fd
                d = lo + g * (hi - lo)
                fd = score(d)
        return None
