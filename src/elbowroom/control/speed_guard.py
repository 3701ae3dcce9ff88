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

The searches call the compiled IK core when numba is installed (the scan of
SPEED_SEARCH_POINTS angles each side as one batch call, the bisection and the
golden-section refinement as one compiled loop each,
:mod:`elbowroom._kernels.fastdp`), else the plain-float one: the same function, the
same bits (``tests/test_kernels.py``, ``tests/test_fast_paths.py``,
``tests/test_speed_limits.py``). A compiled loop that meets a joint to unwrap or a
non-finite one hands the search back to the Python loop, which decides such cases.
"""

from __future__ import annotations

import math

import numpy as np

from ..kinematics import closed_form as _k
from ..kinematics.robot import Robot

__all__ = ["CATCH_UP_FRACTION", "SPEED_SEARCH", "SPEED_SEARCH_POINTS", "SpeedGuard"]

#: Halvings of the step's bisection (2^-30 of the step: far below any joint resolution)
#: and golden-section steps of the anchor's refinement ((0.618)^40 of 2h: ~1e-10 rad).
BISECTIONS = 30
GOLDEN_STEPS = 40

#: Speed guard: when holding the arm angle is already too fast for the new pose, arm
#: angles within +-SPEED_SEARCH rad (SPEED_SEARCH_POINTS each side) are tried.
SPEED_SEARCH = 0.05
SPEED_SEARCH_POINTS = 20
#: A catching-up step moves each joint at most this share of its speed limit times dt:
#: the rounding of last + step - last then stays inside the limit.
CATCH_UP_FRACTION = 1.0 - 1e-9


class SpeedGuard:
    """Joint-speed check of the commands of one robot at sample time ``dt``.

    ``last_q`` is the last command (set by the avoider), the reference of both
    the unwrapping and the speed check.
    """

    def __init__(self, robot: Robot, dt: float, config: int) -> None:
        self.robot, self.dt, self.config = robot, dt, config
        # Per-joint step limit as plain floats: the checks of every step run on 7 floats,
        # where numpy's per-call overhead (a few us per reduction) would dominate.
        self._step_arr = robot.max_speed * dt
        self._step_limit = self._step_arr.tolist()
        self._bounds = list(zip(robot.lower.tolist(), robot.upper.tolist(), strict=True))
        self._last: np.ndarray | None = None
        self._last_list: list | None = None
        # The compiled IK (the same core as ik_scalar, bitwise equal results:
        # tests/test_kernels.py), or None for the plain-float core.
        from .._kernels import load

        self._fastik = load("fastik")
        # The compiled searches (fastdp), used with the compiled IK only; compiled (or
        # loaded from numba's cache) here, not in the first step that needs them.
        self._fastdp = load("fastdp") if self._fastik is not None else None
        if self._fastdp is not None:
            self._warm_searches()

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

    def screen(self, q):
        """:meth:`continuous` of ``q`` (7,), and in the same pass over its joints what the
        step asks of it next: ``(q, checks)``, ``checks`` = ``(excess, within, inside)``:
        :meth:`limit`'s excess (the largest joint step as a share of its limit),
        :meth:`within` and :meth:`inside_position_limits` of this ``q``, the same
        values. ``checks`` is None before the first command and where ``q`` is not plain
        (a joint more than pi from the last command, or not finite: the separate
        methods decide)."""
        q = np.asarray(q, dtype=float)
        last = self._last_list
        if last is None:
            return q, None
        pi = math.pi
        worst, within, inside = 0.0, True, True
        for a, b, v, (lo, hi) in zip(q.tolist(), last, self._step_limit, self._bounds,
                                     strict=True):  # fmt: skip
            d = abs(a - b)
            if not d <= pi:  # continuous's test (-pi <= a - b <= pi), also a NaN
                return self.continuous(q), None
            e = d / v
            worst = e if e > worst else worst
            if not d <= v:
                within = False
            if not lo <= a <= hi:
                inside = False
        return q, (worst, within, inside)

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

    def limit(self, filt, rows, alpha_prev, alpha_f, q, status, first=None):
        """Shorten the arm-angle step until every joint is within its speed limit.

        ``rows`` is the flange pose as nested lists; ``first`` the excess of ``q`` if
        known (:meth:`screen`).
        Returns (alpha, q, status, limited); ``filt``'s last output is set to the
        commanded arm angle when it changed.
        """
        limit = self._step_limit
        last = self._last_list

        def excess(qq):
            values = qq.tolist() if type(qq) is np.ndarray else qq
            worst = 0.0
            for a, b, v in zip(values, last, limit, strict=True):
                d = abs(a - b)
                if not d <= math.pi:  # a turn to unwrap, or not finite: the general way
                    return _excess(self.continuous(qq), last, limit)
                e = d / v
                worst = e if e > worst else worst
            return worst

        if (excess(q) if first is None else first) <= 1.0:
            return alpha_f, q, status, False
        ik = self._ik_function(rows)
        anchor = alpha_prev
        q_lo, st_lo = ik(anchor)
        if excess(q_lo) > 1.0:
            # Holding the arm angle is too fast for the new pose (near a shoulder or
            # wrist singularity a small change of alpha turns q1/q3 or q5/q7 quickly):
            # the admissible arm angle nearest the requested one within
            # SPEED_SEARCH, if any. If none, the pose itself asks for the speed.
            # Where the elbow joint alone is too fast, the search would find none: the
            # IK computes it from the pose alone (the same bits at every arm angle).
            too_fast = st_lo != _k.IKStatus.UNREACHABLE and self._elbow_too_fast(q_lo)
            anchor = None if too_fast else self._anchor(rows, alpha_prev, alpha_f, excess, ik)
            if anchor is None:
                # The pose itself asks for the speed: do not add to it by moving alpha.
                if excess(q_lo) < excess(q):
                    filt.replace_output(alpha_prev)
                    return alpha_prev, self.continuous(np.asarray(q_lo)), st_lo, True
                return alpha_f, q, status, True
        lo = self._bisect(ik, anchor, alpha_f, excess)  # fraction of the step to alpha_f
        alpha_lim = anchor + lo * (alpha_f - anchor)
        filt.replace_output(alpha_lim)
        q_lim, st_lim = ik(alpha_lim)
        return alpha_lim, self.continuous(np.asarray(q_lim)), st_lim, True

    def _elbow_too_fast(self, q) -> bool:
        """True when the elbow joint (A4, index 3) of the IK's joints ``q`` (7,), not
        unwrapped, steps from the last command by more than its limit: then every arm
        angle's joints do (the IK's A4 depends on the pose alone, and the search's
        candidates are solved by the same compiled core, or by the same plain-float
        function), so :meth:`_anchor` would return None. A step of more than pi (a turn
        to unwrap) is left to the search."""
        if self._fastik is not None and self._fastdp is None:
            return False  # the batched scan's IK: another compiled loop
        d = abs(float(q[_k.ELBOW_JOINT]) - self._last_list[_k.ELBOW_JOINT])
        return d <= math.pi and d / self._step_limit[_k.ELBOW_JOINT] > 1.0

    def _bisect(self, ik, anchor, alpha_f, excess) -> float:
        """The largest fraction of the step from ``anchor`` to ``alpha_f`` within the
        speed limits (BISECTIONS halvings); compiled where it can be (module docstring)."""
        dp = self._fastdp
        if dp is not None and hasattr(ik, "flange"):
            ok, lo = dp.speed_bisect(
                self.robot.geometry, ik.flange, self.config, float(anchor), float(alpha_f),
                self._last_arr(), self._step_arr, BISECTIONS,
            )  # fmt: skip
            if ok:
                return lo
        lo, hi = 0.0, 1.0
        for _ in range(BISECTIONS):
            mid = 0.5 * (lo + hi)
            qm, _ = ik(anchor + mid * (alpha_f - anchor))
            if excess(qm) <= 1.0:
                lo = mid
            else:
                hi = mid
        return lo

    def _warm_searches(self) -> None:
        """One call of each compiled search (at the upright pose: the results are unused)."""
        geom, dp = self.robot.geometry, self._fastdp
        flange = np.eye(4)
        flange[2, 3] = sum(geom)  # the arm stretched upright
        q = np.zeros(7)
        dp.speed_bisect(geom, flange, self.config, 0.0, 0.1, q, self._step_arr, 1)
        dp.speed_golden(geom, flange, self.config, 0.0, 0.1, q, self._step_arr, 1)
        dp.speed_scan(geom, flange, self.config, np.zeros(1), q, self._step_arr)

    def _last_arr(self) -> np.ndarray:
        """The last command as a new float64 array (for the compiled searches: always
        the writable C-contiguous type they were compiled for)."""
        return np.array(self._last, dtype=np.float64)

    def _ik_function(self, rows):
        """``ik(alpha) -> (q (7,), status)`` at the flange pose ``rows`` (nested lists):
        the compiled core when numba is there, else the plain-float one (same bits)."""
        geom, cfg, fast = self.robot.geometry, self.config, self._fastik
        if fast is None:
            return lambda a: _k.ik_scalar(geom, rows, a, cfg)
        flange = np.array(rows, dtype=np.float64)
        kernel = fast.ik

        def ik(a):
            q, status = kernel(geom, flange, float(a), cfg)
            return q, int(status)

        ik.flange = flange  # for the batched scan of _anchor
        return ik

    def _scan(self, ik, cands, excess):
        """``excess`` at every arm angle of ``cands`` (inf where unreachable)."""
        fast = self._fastik
        if fast is None or not hasattr(ik, "flange"):
            scores = []
            for a in cands:
                qa, st = ik(a)
                scores.append(math.inf if st == _k.IKStatus.UNREACHABLE else excess(qa))
            return scores
        dp = self._fastdp
        if dp is not None:  # the same scores in one compiled loop (fastdp.speed_scan)
            scores = dp.speed_scan(
                self.robot.geometry, ik.flange, self.config, np.array(cands, dtype=np.float64),
                self._last_arr(), self._step_arr,
            ).tolist()  # fmt: skip
            # (-1.0: a turn to unwrap or a non-finite joint, excess's general way)
            return [excess(ik(a)[0]) if s < 0.0 else s for a, s in zip(cands, scores, strict=True)]
        n = len(cands)
        q = np.empty((n, 7))
        status = np.empty(n, dtype=np.int8)
        fast.ik_batch(
            self.robot.geometry, ik.flange.reshape(1, 16), np.zeros(n, dtype=np.int64),
            np.array(cands, dtype=np.float64), np.full(n, self.config, dtype=np.int64), q,
            status,
        )  # fmt: skip
        # The same divisions as excess (IEEE: elementwise equal); rows with a turn to
        # unwrap or a non-finite entry go through excess itself.
        d = np.abs(q - self.last_q)
        plain = np.all(d <= math.pi, axis=1)
        worst = np.max(d / self._step_arr, axis=1).tolist()
        unreachable = (status == _k.IKStatus.UNREACHABLE).tolist()
        return [
            math.inf if out else (w if ok else excess(qi))
            for out, w, ok, qi in zip(unreachable, worst, plain.tolist(), q, strict=True)
        ]  # fmt: skip

    def _anchor(self, rows, alpha_prev, alpha_f, excess, ik=None):
        """An arm angle near ``alpha_prev`` at which the new pose is within the speed
        limits (the one nearest ``alpha_f``), or None.

        A scan of SPEED_SEARCH_POINTS angles each side, then, if none is admissible,
        a golden-section refinement around the scan's least excess: near a shoulder
        singularity the admissible window is a few mrad wide.
        """
        if ik is None:
            ik = self._ik_function(rows)

        def score(a):
            qa, st = ik(a)
            return math.inf if st == _k.IKStatus.UNREACHABLE else excess(qa)

        h = SPEED_SEARCH / SPEED_SEARCH_POINTS
        cands = [alpha_prev + h * k for k in range(-SPEED_SEARCH_POINTS, SPEED_SEARCH_POINTS + 1)]
        scores = self._scan(ik, cands, excess)
        ok = [a for a, e in zip(cands, scores, strict=True) if e <= 1.0]
        if ok:
            return min(ok, key=lambda a: abs(a - alpha_f))
        i = min(range(len(cands)), key=scores.__getitem__)
        lo, hi = cands[i] - h, cands[i] + h
        dp = self._fastdp
        if dp is not None and hasattr(ik, "flange"):
            state, found = dp.speed_golden(
                self.robot.geometry, ik.flange, self.config, lo, hi, self._last_arr(),
                self._step_arr, GOLDEN_STEPS,
            )  # fmt: skip
            if state >= 0:
                return found if state == 1 else None
        g = 0.5 * (math.sqrt(5.0) - 1.0)
        c, d = hi - g * (hi - lo), lo + g * (hi - lo)
        fc, fd = score(c), score(d)
        for _ in range(GOLDEN_STEPS):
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


def _excess(q, last, limit) -> float:
    """Largest joint step of ``q`` (7,) from ``last`` as a share of ``limit`` (lists)."""
    return max(abs(a - b) / v for a, b, v in zip(q.tolist(), last, limit, strict=True))
