r"""The acceleration guard: the arm angle keeps every joint within its acceleration limit.

With the hardware stage on (``Avoider(..., hardware_stage=True)``) the commands pass
through a jerk-limited trajectory generator (:mod:`~elbowroom.control.hardware`),
which obeys the joint acceleration limits whatever it is asked: a command that asks
for more lags behind the pose (the exact method's commands ask up to 2.7 times the
limits at 60 ms; a stage after the method then lags up to 12 cm off the path). The
guard therefore bounds the arm angle itself, before the stage, with the real IK (not
a linearization), as the speed guard does for the speeds
(:mod:`~elbowroom.control.speed_guard`).

The joint acceleration of a command is its second backward difference,

.. math::

    \ddot q_n = \frac{q(\alpha_n, T_n) - 2 q_{n-1} + q_{n-2}}{\Delta t^2},

where :math:`q(\alpha, T)` is the IK at arm angle :math:`\alpha` and the target pose
:math:`T_n`: it contains both the arm angle's part
(:math:`\partial q/\partial\alpha\,\ddot\alpha + \dots`) and the pose-driven part.
Here :math:`q_{n-1}, q_{n-2}, q_{n-3}` are the last *commands* (the stage's input
stream, pushed by the avoider), not the stage's output: a lag of the stage does not
feed back into the arm angle. Every joint within :data:`ACCEL_FRACTION` of its limit
means :math:`q(\alpha_n, T_n)` inside the box
:math:`2q_{n-1} - q_{n-2} \pm \text{ACCEL\_FRACTION}\,a_{\max}\Delta t^2`, intersected
with the speed box :math:`q_{n-1} \pm v_{\max}\Delta t` and, where they meet, the jerk
box :math:`3q_{n-1} - 3q_{n-2} + q_{n-3} \pm \text{JERK\_FRACTION}\,j_{\max}\Delta t^3`.
Joints are clipped into their position limits first (the stage clips them too).
:meth:`AccelGuard.limit`:

1. If the requested arm angle's joints lie in the box: unchanged.
2. Else the *anchor* is the arm angle that continues the arm angle's last rate,
   :math:`2\alpha_{n-1} - \alpha_{n-2}`; if its joints are outside the box too (the
   pose's own motion asks for the acceleration), the admissible arm angle nearest the
   request among :data:`ACCEL_SEARCH_POINTS` each side within :data:`ACCEL_SEARCH`
   rad of the anchor; if none is admissible, the request stands (the pose demands
   more than the limits at every such arm angle, or the stage lags behind it: the
   stage then follows within the limits, and the step says so, ``"accel_demanded"``).
3. A bisection from the anchor towards the request keeps the largest admissible
   share of the step.

The step is flagged ``"accel_limited"`` whenever the arm angle was changed; an escape
or a closing arc of the exact method that needs more acceleration than the limits
allow is therefore never silent (its margin is reported as computed at the executed
command).
"""

from __future__ import annotations

import math

import numpy as np

from ..kinematics import closed_form as _k
from ..kinematics.robot import Robot

__all__ = ["ACCEL_FRACTION", "ACCEL_SEARCH", "ACCEL_SEARCH_POINTS", "JERK_FRACTION", "AccelGuard"]

#: Share of each joint's acceleration limit the arm angle's commands may use: the rest
#: is the jerk-limited stage's room to round the corners between 60 ms samples (the
#: stage cannot reach a new acceleration instantly; at 400 rad/s^3 it needs 25 ms to
#: change it by 10 rad/s^2).
ACCEL_FRACTION = 0.8
#: Share of each joint's jerk limit the commands' third backward difference may use
#: (the box around the cubic extrapolation ``3 q[n-1] - 3 q[n-2] + q[n-3]``): the stage
#: reaches each command in one cycle with the velocity and acceleration of the cubic
#: through the last four commands, which a stream whose acceleration jumps cannot give
#: it consistently. Measured on scenarios 6-9 of the evaluation (seed 0), exact with
#: preview, share of negative margins without this box / with 0.15: 7.0/5.0,
#: 11.7/11.0, 23.3/22.7, 17.3/14.3 %; 0.3 and 0.6 in between.
JERK_FRACTION = 0.15
#: Where continuing the arm angle's rate is already outside the box, arm angles within
#: +-ACCEL_SEARCH rad of it (ACCEL_SEARCH_POINTS each side) are tried (as the speed
#: guard's SPEED_SEARCH).
ACCEL_SEARCH = 0.05
ACCEL_SEARCH_POINTS = 20
#: Bisection steps from the anchor towards the request: 2^-30 of the step.
BISECTIONS = 30

_UNREACHABLE = int(_k.IKStatus.UNREACHABLE)


class AccelGuard:
    """Joint-acceleration check of the commands of one robot at sample time ``dt``.

    ``last_q``, ``last2_q``, ``last3_q`` are the last three commands (the stage's input,
    :meth:`push` by the avoider).
    """

    def __init__(self, robot: Robot, dt: float, config: int) -> None:
        self.robot, self.dt, self.config = robot, dt, config
        self._h_acc = robot.max_acceleration * (ACCEL_FRACTION * dt * dt)
        self._h_spd = robot.max_speed * dt
        self._h_jerk = robot.max_jerk * (JERK_FRACTION * dt**3)
        self._h_acc_l = self._h_acc.tolist()
        self._lower, self._upper = robot.lower.tolist(), robot.upper.tolist()
        from .._kernels import load

        self._fastik = load("fastik")  # None: the plain-float core
        # The compiled bisection (fastdp.accel_bisect), with the compiled IK only.
        self._fastdp = load("fastdp") if self._fastik is not None else None
        self._limits = (np.array(self._lower), np.array(self._upper))
        if self._fastdp is not None:  # compiled (or loaded from numba's cache) here
            geom = robot.geometry
            flange = np.eye(4)
            flange[2, 3] = sum(geom)  # the arm stretched upright (the result is unused)
            z = np.zeros(7)
            self._fastdp.accel_bisect(geom, flange, config, 0.0, 0.1, z, *self._limits, z, z,
                                      self._h_acc, 1)  # fmt: skip
            self._fastdp.accel_scan(geom, flange, config, np.zeros(1), z, *self._limits, z, z)
        self.last3_q: np.ndarray | None = None
        self.last_q: np.ndarray | None = None
        self.last2_q: np.ndarray | None = None
        self._lists: tuple = (None, None, None)  # the last three commands as lists
        self._h_spd_l, self._h_jerk_l = self._h_spd.tolist(), self._h_jerk.tolist()
        # Per joint (joint limits, acceleration, speed and jerk half-widths), for the
        # fast inside test of limit (one tuple unpacked per joint).
        self._rows = tuple(zip(self._lower, self._upper, self._h_acc_l, self._h_spd_l,
                               self._h_jerk_l, strict=True))  # fmt: skip
        self._finite = False  # the last three commands (or two) are known to be finite

    def push(self, q) -> None:
        """Record the command ``q`` (7,) sent to the stage (None: forget the history)."""
        if q is None:
            self.last_q = self.last2_q = self.last3_q = None
            self._lists = (None, None, None)
            self._finite = False
            return
        self.last3_q = self.last2_q
        self.last2_q = self.last_q
        self.last_q = np.array(q, dtype=float)
        self._lists = lists = (self.last_q.tolist(), *self._lists[:2])
        # A finite sum: every entry finite (an overflow only sends limit the full way).
        total = sum(lists[0]) + (0.0 if lists[1] is None else sum(lists[1]))
        total += 0.0 if lists[2] is None else sum(lists[2])
        self._finite = total - total == 0.0

    @property
    def active(self) -> bool:
        """True once two commands are known (the acceleration is defined)."""
        return self.last_q is not None and self.last2_q is not None

    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """The admissible joint box (lower, upper), each shape (7,), rad."""
        q1, q2 = self.last_q, self.last2_q
        c = 2.0 * q1 - q2
        lo = np.maximum(c - self._h_acc, q1 - self._h_spd)
        hi = np.minimum(c + self._h_acc, q1 + self._h_spd)
        if self.last3_q is not None:
            cj = 3.0 * (q1 - q2) + self.last3_q
            lo_j, hi_j = np.maximum(lo, cj - self._h_jerk), np.minimum(hi, cj + self._h_jerk)
            meet = lo_j <= hi_j  # where they do not meet, the acceleration box rules
            lo, hi = np.where(meet, lo_j, lo), np.where(meet, hi_j, hi)
        return lo, hi

    def _inside(self, q) -> bool:
        """True when ``q`` (7,) certainly lies in :meth:`_box_lists`'s box after the
        clipping of :meth:`excess`, decided in plain floats: then ``excess(q) <= 0`` (a
        finite ``lo - x <= 0`` exactly when ``lo <= x``, and the half-width is positive).
        False where that does not decide (outside, a NaN, a history not known finite):
        :meth:`limit` then takes the full way."""
        l1, l2, l3 = self._lists
        if not self._finite or l2 is None:
            return False
        if l3 is None:
            l3 = (None,) * 7
        qs = np.asarray(q, dtype=float).tolist()
        for x, a, b, c, (ql, qu, ha, hs, hj) in zip(qs, l1, l2, l3, self._rows,
                                                    strict=True):  # fmt: skip
            if not ql <= x <= qu:
                if x != x:
                    return False
                x = ql if x < ql else qu
            # _box_lists's operations, joint by joint.
            m = 2.0 * a - b
            u, v = m - ha, a - hs
            lo = u if u >= v else v
            u, v = m + ha, a + hs
            hi = u if u <= v else v
            if c is not None:
                cj = 3.0 * (a - b) + c
                u = cj - hj
                lj = lo if lo >= u else u
                u = cj + hj
                uj = hi if hi <= u else u
                if lj <= uj:
                    lo, hi = lj, uj
            if not lo <= x <= hi or lo - lo != 0.0 or hi - hi != 0.0:
                return False
        return True

    def _box_lists(self):
        """:meth:`box` in plain floats, the same IEEE operations joint by joint, as two
        lists; None where the history is not finite (then :meth:`box` decides)."""
        l1, l2, l3 = self._lists
        if l1 is None or l2 is None:
            return None
        lo_l, hi_l = [], []
        jerk = l3 is not None
        for j in range(7):
            a, b = l1[j], l2[j]
            if not (math.isfinite(a) and math.isfinite(b)):
                return None  # numpy's NaN propagation: the arrays decide
            c = 2.0 * a - b
            ha, hs = self._h_acc_l[j], self._h_spd_l[j]
            x, y = c - ha, a - hs
            lo = x if x >= y else y
            x, y = c + ha, a + hs
            hi = x if x <= y else y
            if jerk:
                if not math.isfinite(l3[j]):
                    return None
                cj = 3.0 * (a - b) + l3[j]
                hj = self._h_jerk_l[j]
                x = cj - hj
                lj = lo if lo >= x else x
                x = cj + hj
                uj = hi if hi <= x else x
                if lj <= uj:  # where they do not meet, the acceleration box rules
                    lo, hi = lj, uj
            if not (math.isfinite(lo) and math.isfinite(hi)):
                return None
            lo_l.append(lo)
            hi_l.append(hi)
        return lo_l, hi_l

    def excess(self, q, box=None) -> float:
        """How far ``q`` (7,) lies outside the box, in units of the acceleration
        half-width (<= 0: inside). ``q`` is first clipped into the joint limits, as the
        stage clips it: a joint the task drives beyond its limit (A4 of the paper's
        experiment) is the stage's, and the arm angle cannot help it."""
        lo, hi = self.box() if box is None else box
        q = np.clip(np.asarray(q, dtype=float), self.robot.lower, self.robot.upper)
        return float(np.max(np.maximum(lo - q, q - hi) / self._h_acc))

    def _excess_fn(self, lo_l, hi_l):
        """:meth:`excess` against the finite box ``(lo_l, hi_l)`` (lists) as a function of
        plain floats: the same IEEE operations, so the same value; a NaN joint goes
        through :meth:`excess` (numpy's propagation rules)."""
        rows = list(zip(self._lower, self._upper, lo_l, hi_l, self._h_acc_l, strict=True))

        def excess(q) -> float:
            worst = -math.inf
            for x, (ql, qu, bl, bh, h) in zip(q.tolist(), rows, strict=True):
                if not ql <= x <= qu:
                    if x != x:
                        return self.excess(q, (np.array(lo_l), np.array(hi_l)))
                    x = ql if x < ql else qu
                a, b = bl - x, x - bh
                e = (a if a >= b else b) / h
                worst = e if e > worst else worst
            return worst

        return excess

    def _scan(self, rows, alphas: np.ndarray, box) -> np.ndarray:
        """Which arm angles ``alphas`` (M,) put the pose's joints in ``box`` (bool (M,)):
        one batched IK for the search (the compiled loop that
        :func:`~elbowroom.kinematics.closed_form.ik_vectorized` runs when
        numba is installed, called directly; else ik_vectorized's numpy core), joints
        unwrapped relative to the last command and clipped into the position limits as
        in :meth:`excess`."""
        geom, cfg, fast = self.robot.geometry, self.config, self._fastik
        if self._fastdp is not None:  # the same in one compiled loop (fastdp.accel_scan)
            return self._fastdp.accel_scan(
                geom, np.array(rows, dtype=np.float64), cfg,
                np.ascontiguousarray(alphas, dtype=np.float64),
                np.array(self.last_q, dtype=np.float64), *self._limits,
                np.ascontiguousarray(box[0], dtype=np.float64),
                np.ascontiguousarray(box[1], dtype=np.float64),
            )  # fmt: skip
        if fast is None:
            pose = np.asarray(rows, dtype=float)[None]
            qs, sts = _k.ik_vectorized(geom, pose, alphas, np.full(1, cfg))
        else:  # ik_vectorized's own compiled loop, called directly (the speed guard's way)
            n = len(alphas)
            qs, sts = np.empty((n, 7)), np.empty(n, dtype=np.int8)
            flat = np.array(rows, dtype=np.float64).reshape(1, 16)
            alphas = np.ascontiguousarray(alphas, dtype=np.float64)
            fast.ik_batch(geom, flat, np.zeros(n, dtype=np.int64), alphas,
                          np.full(n, cfg, dtype=np.int64), qs, sts)  # fmt: skip
        jump = qs - self.last_q
        qs = np.where(np.abs(jump) > np.pi, qs - 2.0 * np.pi * np.round(jump / (2.0 * np.pi)), qs)
        qs = np.clip(qs, self.robot.lower, self.robot.upper)
        lo, hi = box
        inside = np.all((qs >= lo) & (qs <= hi), axis=1)
        return inside & (sts != _k.IKStatus.UNREACHABLE)

    def limit(self, filt, rows, alpha_prev, alpha_prev2, alpha_f, q, status, continuous,
              last=None):  # fmt: skip
        """Bound the arm-angle step (module docstring, steps 1-3).

        Parameters
        ----------
        filt : CriticallyDampedFilter
            Its last output is set to the returned arm angle when it changed.
        rows : list
            The flange pose (4, 4) as nested lists.
        alpha_prev, alpha_prev2 : float
            The last two commanded arm angles, rad.
        alpha_f : float
            The requested arm angle, rad; ``q`` (7,) and ``status`` its IK.
        continuous : callable
            Unwraps joint angles relative to the last command.
        last : array, shape (7,), optional
            That last command (``SpeedGuard.last_q``): with it, the bisection runs
            compiled (``fastdp.accel_bisect``, the same operations, so the same share).

        Returns
        -------
        (alpha, q, status, limited, within)
            ``within``: the returned joints lie in the box.
        """
        if self._inside(q):  # the usual step: the request stands (the full way agrees)
            return alpha_f, q, status, False, True
        plain = self._box_lists()
        if plain is None:  # a non-finite history: numpy's rules throughout
            box = self.box()

            def excess(qq):
                return self.excess(qq, box)
        else:
            excess = self._excess_fn(*plain)
        if excess(np.asarray(q, dtype=float)) <= 0.0:
            return alpha_f, q, status, False, True
        if plain is not None:
            box = (np.array(plain[0]), np.array(plain[1]))
        geom, cfg = self.robot.geometry, self.config
        if self._fastik is not None:  # the compiled core: the same bits, a third the cost
            flange = np.array(rows, dtype=np.float64)
            kernel = self._fastik.ik

            def ik(a):
                qa, st = kernel(geom, flange, float(a), cfg)
                return qa, int(st)
        else:

            def ik(a):
                return _k.ik_scalar(geom, rows, a, cfg)

        raw: list = [None]  # the last reachable IK's joints as solved (before unwrapping)

        def solve(a):
            qa, st = ik(a)
            if st == _UNREACHABLE:
                return None, st, np.inf
            raw[0] = qa
            qa = continuous(np.asarray(qa))
            return qa, st, excess(qa)

        anchor = 2.0 * alpha_prev - alpha_prev2
        q_a, st_a, e_a = solve(anchor)
        if e_a > 0.0 and st_a != _UNREACHABLE and self._elbow_outside(raw[0], box):
            # The elbow joint is the pose's alone (the same bits at every arm angle):
            # outside the box here, outside at every candidate of the search, which
            # would find none (the same return, without the search).
            return alpha_f, q, status, False, False
        if e_a > 0.0:
            h = ACCEL_SEARCH / ACCEL_SEARCH_POINTS
            cands = anchor + h * np.arange(-ACCEL_SEARCH_POINTS, ACCEL_SEARCH_POINTS + 1)
            ok = self._scan(rows, cands, box)
            if not ok.any():
                # The pose asks for more than the limits at every arm angle near the
                # anchor (or the stage lags behind it, e.g. after starting at rest): the
                # request stands, the stage follows it within the limits (flagged).
                # Moving the arm angle to the least excess instead made it wander by
                # the search width every step while the stage caught up.
                return alpha_f, q, status, False, False
            i = int(np.argmin(np.where(ok, np.abs(cands - alpha_f), np.inf)))
            anchor = float(cands[i])
            q_a, st_a, e_a = solve(anchor)
            if e_a > 0.0:  # the vectorized IK and the scalar one differ by rounding only
                return alpha_f, q, status, False, False
        lo = self._bisect(flange if self._fastik is not None else None, anchor, alpha_f,
                          last, plain, box)  # fmt: skip
        if lo is None:
            lo, hi = 0.0, 1.0  # share of the step from the anchor to alpha_f
            for _ in range(BISECTIONS):
                mid = 0.5 * (lo + hi)
                _, _, e = solve(anchor + mid * (alpha_f - anchor))
                if e <= 0.0:
                    lo = mid
                else:
                    hi = mid
        alpha = anchor + lo * (alpha_f - anchor)
        qa, st, e = solve(alpha)
        if qa is None or e > 0.0:  # rounding at the bisection's end: the anchor holds
            alpha, qa, st = anchor, q_a, st_a
        filt.replace_output(alpha)
        return alpha, qa, st, True, True

    def _elbow_outside(self, q_raw, box) -> bool:
        """True when the elbow joint (A4, index 3) of ``q_raw`` (the compiled IK's joints,
        not unwrapped) lies outside ``box`` after :meth:`_scan`'s unwrapping and clipping
        (``fastdp.accel_scan``'s operations on one joint). The IK computes A4 from the
        pose alone (the law of cosines), so the search's every candidate has these bits
        and would fail on it. False without the compiled search (the numpy search's IK
        may round A4 differently)."""
        if self._fastdp is None:
            return False
        x = float(q_raw[_k.ELBOW_JOINT])
        jump = x - float(self.last_q[_k.ELBOW_JOINT])
        if abs(jump) > math.pi:
            x = x - 2.0 * math.pi * float(np.rint(jump / (2.0 * math.pi)))
        lo, hi = self._lower[_k.ELBOW_JOINT], self._upper[_k.ELBOW_JOINT]
        x = lo if x < lo else hi if x > hi else x
        return not float(box[0][_k.ELBOW_JOINT]) <= x <= float(box[1][_k.ELBOW_JOINT])

    def _bisect(self, flange, anchor, alpha_f, last, plain, box) -> float | None:
        """The bisection of :meth:`limit` compiled (``fastdp.accel_bisect``): the share of
        the step, or None where the Python loop decides (no compiled IK, no last command,
        a box from a non-finite history, a trial angle with a non-finite joint)."""
        dp = self._fastdp
        if dp is None or flange is None or last is None or plain is None:
            return None
        lower, upper = self._limits
        ok, lo = dp.accel_bisect(
            self.robot.geometry, flange, self.config, float(anchor), float(alpha_f),
            np.array(last, dtype=np.float64), lower, upper, box[0], box[1], self._h_acc,
            BISECTIONS,
        )  # fmt: skip
        return lo if ok else None
