r"""Speed and separation monitoring around the arm-angle avoider: one pure step per cycle.

Modules: this one holds the cycle (input, rate choice, stop/resume state machine,
commit); the rate candidates are :mod:`.rates` (:class:`~.rates.RateCheck`), the
braking plans :mod:`.braking` (:class:`~.braking.BrakingPlan`), the final command's
fallbacks :mod:`.command` (:class:`~.command.FinalCommand`): each reads this
supervisor's cycle state and changes none of it. Speed: separation, margins, limits,
path poses with their IK, the fallback grid and the elbow's stop plan run as compiled
kernels (:mod:`elbowroom._kernels.fastssm`, the same operations as the numpy
references, which run where numba cannot be imported; ``tests/test_ssm_kernels.py``,
``tests/test_ssm_regression.py``).

:class:`Supervisor` follows a task path :math:`T(s)` (:class:`~elbowroom.ssm.scaling.TaskPath`)
with progress :math:`s` and rate :math:`r = \dot s \in [0, 1]`, and an inner reference
generator for the arm angle (an :class:`~elbowroom.Avoider`; ``method="none"`` holds
the arm angle at the preferred one: the rigid-elbow baseline). One cycle:

1. **Obstacles.** The frame goes through the avoider's own input contract
   (:class:`~elbowroom.control.inputs.InputReader`: non-finite, out of range, at the
   origin, low confidence elements dropped; time must increase). A missing or dropped
   frame holds the last elements; held elements of age :math:`a` are grown by
   :math:`v_h a` (where the person may be by now), and capsule radii of the frame are
   added to ``human_radius``. No fresh frame for longer than ``obstacle_timeout``:
   ``"stale"``, a protective stop.
2. **Rate.** The rate may change by at most
   :math:`\Delta r = \eta \min_j \ddot q_{max,j} \Delta t / |q'_j(s)|` per cycle
   (:math:`q' = dq/ds` along the path at the predicted arm angle, :math:`\eta` the
   ``braking_share``), so a rate change stays within the acceleration limits. A
   candidate rate :math:`r` is *feasible* when the predicted command
   :math:`q(s + r \Delta t)` at the arm angle extrapolated from the last two commands
   (the avoider's state is not touched: it is stepped once, after the choice) is
   within every joint limit (:func:`~elbowroom.ssm.scaling.admissible`), the path can
   still be stopped inside the position limits (the pose a braking stop at
   :math:`\Delta r` per cycle reaches, :math:`s + r\Delta t + r^2 \Delta t / (2 \Delta r)`,
   solves within the limits), and the separation rule holds for every
   robot-link/human pair at the predicted command and speed: :math:`S \ge S_p`, or,
   for a pair already inside its protective distance, :math:`S` not smaller than at
   the last command and not smaller at the braking stop's end pose either (the robot
   may move on while it moves away from the person, ISO/TS 15066 5.5.4 restricts
   motion towards the person only; a rigid elbow whose path approaches the person
   stops, a free elbow that escapes keeps the task going;
   :func:`~elbowroom.ssm.separation.separation`; S_p contains the stopping distance at
   that speed and the person's approach while the robot stops, so a feasible rate is
   one from which a stop still keeps the person out).
   The largest feasible rate in :math:`[r - \Delta r, r + \Delta r] \cap [0, 1]` is taken
   (bisection, :data:`BISECTIONS` steps).
3. **Protective stop.** Where not even the slowest reachable rate is feasible for the
   separation (or the obstacle data is stale, or the final command has :math:`S < S_p`),
   the supervisor brakes at :math:`\Delta r` per cycle down to rate 0 (``stop`` =
   :data:`BRAKING`, then :data:`HALTED`) and stays there until :math:`S \ge S_p +`
   ``resume_margin``, or the separation rule at the rate a resume takes (at most
   :data:`RESUME_RATE`), has held for ``resume_delay`` (hysteresis), then resumes
   (``"resumed"``), the rate rising at :math:`\Delta r` per cycle. The arm angle stays
   free throughout: the avoider keeps escaping with the flange stopped.
4. **Command.** The avoider is stepped once with :math:`T(s + r \Delta t)`. Its command is
   checked against every joint limit and against the separation; where it violates
   one (the arm angle's own motion can ask for more than the limits), the command is
   the same pose at an admissible arm angle near the avoider's (``"limited"``), or
   the elbow braking (``"vetoed"``), or, where no arm angle at that pose is within
   the limits, every joint braking at its limit off the path (``"off_path"``,
   :func:`~elbowroom.ssm.scaling.limited_track`): no command is ever outside a
   position, speed or acceleration limit.

Flags: ``"slowed"`` (separation bound the rate), ``"path_limited"`` (a joint limit of
the path bound the rate), ``"joint_limit"`` (a position limit ahead on the path
stopped it: ``limit_joint``), ``"protective_stop"``, ``"resumed"``, ``"stale"``,
``"obstacles_held"``, ``"obstacles_dropped"``, ``"time_reversed"``, the fallbacks of
step 4 (``"limited"``, ``"vetoed"``: the avoider's command would have brought a link
closer to a person already inside its protective distance, or taken the robot from
S >= S_p to S < S_p, and no admissible arm angle near it is safe, so the elbow brakes;
``"off_path"``), ``"reference_failed"`` (the avoider's step was not ok),
``"task_done"``.

The arm angle's own motion (:func:`~elbowroom.ssm.separation.separation`'s split: the
command's joint velocity against the same pose at the last arm angle) is stopped by
the elbow's braking, not by the task's: an escaping elbow does not raise S_p for the
pairs it escapes from. Its stop is planned into the separation rule
(:meth:`~elbowroom.ssm.braking.BrakingPlan.elbow_stop_ok`): the arc a stop from the
command takes must not bring a pair closer inside its at-rest protective distance, nor
lower a negative safety-volume margin; and near a person (a pair of the elbow links that could be
inside S_p at the next cycle) the elbow moves no faster than it can stop within one
cycle, because a person who moves turns the direction from the elbow to them, so
that whatever the next frame shows, the next command can hold the arm angle. Every
command is also kept from lowering a negative safety-volume margin (the evaluation's
"negative margin while moving towards the person"). A protective stop brakes at the
joints' whole acceleration limits (the planned rate changes use ``braking_share``).

Known limits: the elbow near a person escapes slowly (its one-cycle stop); the
elbow's plan samples at most :data:`PLAN_SAMPLES` poses of its stop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .._kernels import load
from ..control.avoider import Avoider
from ..control.inputs import MAX_RANGE, OBSTACLE_TIMEOUT, InputReader
from ..errors import InputError
from ..kinematics import closed_form as _k
from ..kinematics.robot import Robot
from ..safety.volume import SafetyVolume
from .braking import HOLD_TOL, MARGIN_LIPSCHITZ, PLAN_SAMPLES, VETO_TOL, BrakingPlan
from .command import FinalCommand
from .parameters import SSMParameters
from .rates import RateCheck
from .scaling import TaskPath
from .separation import lever_arms, result_of_arrays, separation, separation_compiled
from .warmup import warm_up

__all__ = ["BRAKING", "HALTED", "RUNNING", "Supervisor", "SupervisorStep"]

#: Stop states: following the path (possibly slowed), protective stop braking, at rest.
RUNNING, BRAKING, HALTED = 0, 1, 2
#: Bisection steps of the rate: 2^-12 of the rate's reachable interval (< 1e-3 rate).
BISECTIONS = 12
#: The rate whose separation rule a stopped robot tests for resuming (with
#: ``resume_delay``): the lowest task speed worth resuming for, 10 % (the rate then
#: rises by the largest feasible step per cycle, which a one-cycle jump to full speed
#: would not show).
RESUME_RATE = 0.1
#: A rate below this (a task at 0.1 % of its speed) is taken as 0 where 0 is feasible:
#: a path running into a limit stops instead of creeping towards it.
RATE_FLOOR = 1e-3
#: Smallest rate change per cycle: where the path turns a joint extremely fast per
#: unit task time, the rate still moves (the joint checks then bind instead).
D_RATE_MIN = 1e-6


@dataclass(frozen=True)
class SupervisorStep:
    """One supervised cycle.

    Attributes
    ----------
    q : array, shape (7,)
        Joint command, rad: within every position, speed and acceleration limit.
    qd : array, shape (7,)
        Its joint velocity (q - previous q) / dt, rad/s.
    progress : float
        Task time reached, s.
    rate : float
        ds/dt of this cycle, in [0, 1].
    separation, protective : float
        S and S_p of the pair with the smallest S - S_p at the command, m
        (inf and 0 without people).
    slack : float
        min(S - S_p) over all pairs, m.
    pair : tuple of int
        (link, human element) of that pair, or (-1, -1).
    stop : int
        :data:`RUNNING`, :data:`BRAKING` or :data:`HALTED`.
    flags : tuple of str
        Module docstring.
    ok : bool
        The command is the avoider's own, on the path (not limited, reference ok).
    limit_joint : int
        Joint (0..6) whose position limit ahead stopped the path, or -1.
    reference : object
        The inner step's result (:class:`~elbowroom.StepResult`).
    """

    q: np.ndarray
    qd: np.ndarray
    progress: float
    rate: float
    separation: float
    protective: float
    slack: float
    pair: tuple[int, int]
    stop: int
    flags: tuple[str, ...]
    ok: bool
    limit_joint: int = -1
    reference: object = field(default=None, compare=False, repr=False)


class Supervisor:
    """Task time scaling with speed and separation monitoring (module docstring).

    Parameters
    ----------
    reference : Avoider
        The inner arm-angle step (``method="none"`` for the rigid elbow); stepped
        exactly once per cycle.
    path : TaskPath
        The task's poses as a function of task time.
    ssm : SSMParameters
    initial_rate : float
        Rate at the first cycle, in [0, 1] (default 0: the robot starts at rest, as a
        real task does; 1: already moving on its nominal trajectory, which a person
        inside S_p at the start makes a state no braking can leave without
        approaching them).
    obstacle_timeout, max_range, min_confidence : float
        Input contract as :class:`~elbowroom.Avoider` (defaults the same).
    """

    def __init__(
        self,
        reference,
        path: TaskPath,
        ssm: SSMParameters | None = None,
        *,
        initial_rate: float = 0.0,
        obstacle_timeout: float = OBSTACLE_TIMEOUT,
        max_range: float = MAX_RANGE,
        min_confidence: float = 0.0,
    ) -> None:
        if not isinstance(reference, Avoider):
            raise InputError(f"reference: expected an Avoider, got {type(reference).__name__}")
        if not isinstance(path, TaskPath):
            raise InputError(f"path: expected a TaskPath, got {type(path).__name__}")
        ssm = SSMParameters() if ssm is None else ssm
        if not isinstance(ssm, SSMParameters):
            raise InputError(f"ssm: expected SSMParameters, got {type(ssm).__name__}")
        r0 = float(initial_rate)
        if not 0.0 <= r0 <= 1.0:
            raise InputError(f"initial_rate: must be in [0, 1], got {initial_rate!r}")
        for name, val in (("obstacle_timeout", obstacle_timeout), ("max_range", max_range)):
            if not (math.isfinite(float(val)) and float(val) > 0.0):
                raise InputError(f"{name}: must be > 0, got {val!r}")
        self.reference = reference
        self.robot: Robot = reference.robot
        self.dt = float(reference.dt)
        self.config = int(reference.config)
        self._free = reference.method != "none"  # the arm angle may move to keep the rule
        self.path = path
        self.ssm = ssm
        self.initial_rate = r0
        self.obstacle_timeout = float(obstacle_timeout)
        self.max_range = float(max_range)
        self.min_confidence = float(min_confidence)
        self._inputs = InputReader(
            self.dt, False, self.obstacle_timeout, self.max_range, self.min_confidence, True
        )
        # The compiled kernels (numpy references where numba cannot be imported) and
        # what they take that does not change within a run.
        self._kern = load("fastssm")
        self._zeros = np.zeros(7)  # read only
        self._levers = lever_arms(self.robot)
        self._radii = np.asarray(ssm.link_radii, dtype=float)
        vol = reference.safety
        self._volume = (float(vol.r_min), float(vol.r_max)) if type(vol) is SafetyVolume else None
        # The compiled path pose + IK (ik_at) where the path interpolates and the IK
        # needs no tool transform (Robot.ik_q's compiled single-pose path then takes the
        # pose itself as the flange's).
        self._path_arrays = (
            path.arrays
            if self._kern is not None and path.arrays is not None and self.robot._tool_inv is None
            else None
        )
        self._braking = BrakingPlan(self)
        self._command = FinalCommand(self)
        self._rates = RateCheck(self)
        warm_up(self)
        self.reset()

    def reset(self) -> None:
        """Start a new run at the path's start (the reference is reset too)."""
        self.reference.reset()
        self._s = self.path.start
        self._rate = self.initial_rate
        self._q: np.ndarray | None = None
        self._qd = np.zeros(7)
        self._qd_alpha = np.zeros(7)  # the arm-angle part of _qd (separation's split)
        self._m_before = np.empty(0)  # safety-volume margins at _q, current elements
        self._alpha = (0.0, 0.0)  # arm angles of the last two commands
        self._extra = np.empty(0)  # per-element growth of the current elements, m
        self._ik_cache: dict = {}  # (s, alpha) -> joints, this cycle (_ik)
        self._pose_cache: dict = {}  # s -> path pose, this cycle
        self._margin_cache: dict = {}  # joints (bytes) -> margins, this cycle
        self._stop = RUNNING
        self._clear_since: float | None = None
        self._inputs.reset()
        self._humans = np.empty((0, 2, 3))
        self._r_k = np.empty(0)  # human radius per current element (with its growth), m
        self._clock: float | None = None
        self._d_rate = 1.0
        self._n = 0

    # ------------------------------------------------------------------ input
    def _read(self, obstacles, t, flags: list[str]) -> tuple[float, np.ndarray, bool]:
        """The cycle's time, per-element growth (K,) m and staleness (module docstring,
        step 1): the avoider's input contract."""
        inputs = self._inputs
        now = inputs.advance_time(t, flags)
        if now is None:  # reversed or invalid: the nominal next time
            now = 0.0 if self._clock is None else self._clock + self.dt
        obst = inputs.obstacles_at(obstacles, now, flags)
        self._humans = np.ascontiguousarray(obst.segments, dtype=float)
        seen = inputs.obstacle_time
        age = 0.0 if seen is None else max(now - seen, 0.0)
        extra = np.full(obst.segments.shape[0], self.ssm.human_speed * age)
        if obst.radius is not None:
            extra = extra + obst.radius
        self._r_k = self.ssm.human_radius + extra
        return now, extra, bool(obst.stale or seen is None)

    # ------------------------------------------------------------------ helpers
    def _ik(self, s: float, alpha: float) -> np.ndarray | None:
        """The joints at task time ``s`` and arm angle ``alpha`` (unwrapped towards the
        last command), or None; cached within a cycle (the rate search, the split and
        the fallback grid ask for the same poses)."""
        key = (s, alpha)
        if key in self._ik_cache:
            return self._ik_cache[key]
        if self._path_arrays is not None and isinstance(alpha, float):
            ref = self._q
            robot = self.robot
            status, q = self._kern.ik_at(
                *self._path_arrays, float(s), robot.geometry, alpha, self.config, robot.lower,
                robot.upper, self._zeros if ref is None else ref, ref is not None,
            )  # fmt: skip
            if status >= 0:
                out = None if status == _k.IKStatus.UNREACHABLE else q
                self._ik_cache[key] = out
                return out
        pose = self._pose_cache.get(s)
        if pose is None:
            pose = self._pose_cache[s] = self.path.pose(s)
        q, status = self.robot.ik_q(pose, alpha, self.config)
        out = None if status == _k.IKStatus.UNREACHABLE else _unwrap(np.array(q), self._q)
        self._ik_cache[key] = out
        return out

    def _arm_angle(self, q) -> float:
        """``Robot.arm_angle`` of one joint vector, rad (compiled where numba is: the
        same operations, numpy's arctangent; bitwise equal)."""
        if self._kern is None or type(q) is not np.ndarray or q.shape != (7,):
            return float(self.robot.arm_angle(q))
        y, x = self._kern.arm_angle_yx(self.robot.geometry, q)
        return float(np.arctan2(y, x))

    def _rate_step(self, alpha: float) -> float:
        """Largest rate change per cycle within ``braking_share`` of the acceleration limits."""
        s, h = self._s, self.dt
        if s + h > self.path.duration:
            s = max(self.path.start, self.path.duration - h)
        qa, qb = self._ik(s, alpha), self._ik(s + h, alpha)
        if qa is None or qb is None:
            return 1.0
        dqds = np.abs(qb - qa) / h
        with np.errstate(divide="ignore"):
            per_joint = self.ssm.braking_share * self.robot.max_acceleration * self.dt / dqds
        return float(min(1.0, np.min(per_joint)))

    def _alpha_part(self, q, alpha, s_next) -> np.ndarray:
        """The arm-angle part of the command's joint velocity (separation's split), rad/s:
        ``q`` against the same pose at the last command's arm angle. Shape (7,).

        Also for ``method="none"``, whose fallbacks can move the arm angle (back towards
        the preferred one): counted as task motion, that elbow motion got the task's
        shorter stopping time and a smaller S_p than the split's, the evaluation's
        (``evaluate_ssm``: scenario 833 of the 1000, "limited" commands 0.1-0.2 mm
        closer inside S_p)."""
        if alpha == self._alpha[1]:
            return np.zeros(7)
        q_task = self._ik(s_next, self._alpha[1])
        if q_task is None:  # the last arm angle does not reach the pose: all task motion
            return np.zeros(7)
        return (q - q_task) / self.dt

    def _margins(self, q) -> np.ndarray:
        """Safety-volume margins of the current elements at joints ``q``, shape (K,), m
        (cached within a cycle: the rule and the elbow's plan ask for the same ``q``)."""
        key = q.tobytes()
        out = self._margin_cache.get(key)
        if out is None:
            if self._kern is not None and self._volume is not None:
                radius = self._extra if self._extra.size else np.zeros(self._humans.shape[0])
                out = self._kern.element_margins(
                    self.robot.geometry, q, self._humans, radius, *self._volume
                )
            else:
                kp = _k.key_points(self.robot.geometry, q)
                radius = self._extra if self._extra.size else None
                res = self.reference.safety.segment_margin(
                    kp[0], kp[1], kp[2], self._humans, radius
                )
                out = np.asarray(res.margin, dtype=float).reshape(-1)
            self._margin_cache[key] = out
        return out

    def _command_rules(self, q, qd, qd_alpha, alpha, s_next, rate, d_rate, extra, entering_ok,
                       qa=None):  # fmt: skip
        """The compiled rules of a command (:func:`elbowroom._kernels.fastssm.command_rules`:
        the separation rule, strict or ``entering_ok``, the margin rule, with ``qa`` the
        braking stop's end pose check, the elbow's stop plan), or None where the kernels
        do not apply (no numba, no interpolated path, a tool, another safety volume,
        other element growth than this cycle's). Returns ``(code, SeparationResult)``."""
        if self._path_arrays is None or self._volume is None or extra is not self._extra:
            return None
        robot, p, dt = self.robot, self.ssm, self.dt
        t_stop = (rate / d_rate + 1.0) * dt if rate > 0.0 else 0.0
        before = self._before
        code, arrays = self._kern.command_rules(
            *self._path_arrays, self.path.duration, robot.geometry, self.config, robot.lower,
            robot.upper, self._q, q, qd, qd_alpha, float(alpha), float(self._alpha[1]), dt,
            float(s_next), float(rate), float(d_rate), float(self._rate), t_stop,
            self._humans, self._radii, self._r_k, self._levers, robot.max_acceleration,
            p.braking_share, p.human_speed, p.reaction_time, p.intrusion,
            p.human_uncertainty, p.robot_uncertainty, before.separation, before.protective,
            self._m_before, self._extra, *self._volume, VETO_TOL, PLAN_SAMPLES,
            MARGIN_LIPSCHITZ, HOLD_TOL, entering_ok, self._zeros if qa is None else qa,
            qa is not None and rate > 0.0 and self._humans.shape[0] > 0, self._free,
        )  # fmt: skip
        return code, result_of_arrays(arrays)

    def _grid_search(self, order, qs, allowed, alphas, s_next, rate, d_rate, extra, entering_ok):
        """:func:`elbowroom._kernels.fastssm.grid_search` over the fallback grid in
        ``order`` (its index, -1 or ``-2 - i``), or None where the kernels do not apply
        (:meth:`_command_rules`)."""
        if self._path_arrays is None or self._volume is None or extra is not self._extra:
            return None
        robot, p, dt = self.robot, self.ssm, self.dt
        a1 = self._alpha[1]
        q_task = self._ik(s_next, a1)  # the split of every command (_alpha_part)
        t_stop = (rate / d_rate + 1.0) * dt if rate > 0.0 else 0.0
        before = self._before
        return self._kern.grid_search(
            *self._path_arrays, self.path.duration, robot.geometry, self.config, robot.lower,
            robot.upper, self._q, np.asarray(order, dtype=np.int64), qs, allowed, alphas,
            self._zeros if q_task is None else q_task, q_task is not None, float(a1), dt,
            float(s_next), float(rate), float(d_rate), float(self._rate), t_stop,
            self._humans, self._radii, self._r_k, self._levers, robot.max_acceleration,
            p.braking_share, p.human_speed, p.reaction_time, p.intrusion,
            p.human_uncertainty, p.robot_uncertainty, before.separation, before.protective,
            self._m_before, self._extra, *self._volume, VETO_TOL, PLAN_SAMPLES,
            MARGIN_LIPSCHITZ, HOLD_TOL, entering_ok, self._free,
        )  # fmt: skip

    def _margin_ok(self, q) -> bool:
        """No negative safety-volume margin lower at ``q`` than at the last command
        (the evaluation's "negative margin while moving towards the person")."""
        if not self._humans.shape[0]:
            return True
        after = self._margins(q)
        if self._kern is not None:
            return self._kern.margin_rule(after, self._m_before, VETO_TOL)
        return not bool(np.any((after < 0.0) & (after < self._m_before - VETO_TOL)))

    def _sep_ok(self, after) -> bool:
        """The separation rule of a command (module docstring, step 2): no pair enters
        its protective distance, and no pair inside it gets closer (S against the last
        command's, both against the current elements)."""
        if not self._humans.shape[0]:
            return True
        before = self._before
        if self._kern is not None:
            return self._kern.separation_rule(
                after.separation, after.protective, before.separation, before.protective,
                VETO_TOL,
            )  # fmt: skip
        inside = after.separation < after.protective - VETO_TOL
        entering = before.separation >= before.protective
        closer = after.separation < before.separation - VETO_TOL
        return not bool(np.any(inside & (entering | closer)))

    # ------------------------------------------------------------------ step
    def step(self, obstacles, t: float | None = None) -> SupervisorStep:
        """One cycle: the obstacle frame (as :meth:`Avoider.step` takes it) -> command."""
        flags: list[str] = []
        self._ik_cache, self._pose_cache, self._margin_cache = {}, {}, {}
        now, extra, stale = self._read(obstacles, t, flags)
        if stale and "stale" not in flags and self._n > 0:
            flags.append("stale")
        self._extra = extra
        if self._q is None:
            return self._first(obstacles, now, flags, extra)

        alpha = 2.0 * self._alpha[1] - self._alpha[0]  # constant arm-angle rate
        d_rate = max(self._rate_step(alpha), D_RATE_MIN)
        r_lo, r_hi = max(0.0, self._rate - d_rate), min(1.0, self._rate + d_rate)
        limit_joint = -1
        stop_wanted = stale and self._n > 0
        self._before = self._sep(self._q, self._qd, self._rate, d_rate, extra, self._qd_alpha)
        self._m_before = self._margins(self._q) if self._humans.shape[0] else np.empty(0)
        ok_lo, why_lo, sep_lo, j_lo, _ = self._rates.check(r_lo, alpha, d_rate, extra)
        if self._stop != RUNNING:
            clear = sep_lo is not None and sep_lo.slack >= self.ssm.resume_margin
            if not clear and ok_lo:
                # Or: moving on at the rate a resume takes keeps the separation rule.
                clear = self._rates.check(min(r_lo + d_rate, RESUME_RATE), alpha, d_rate, extra)[0]
            if clear and not stale:
                if self._clear_since is None:
                    self._clear_since = now
                if now - self._clear_since >= self.ssm.resume_delay - 1e-12:
                    self._stop, self._clear_since = RUNNING, None
                    flags.append("resumed")
            else:
                self._clear_since = None
        if self._stop != RUNNING or stop_wanted:
            rate = self._braking.brake_rate(r_lo, d_rate, alpha)
            if self._stop == RUNNING:
                self._stop = BRAKING
        elif not ok_lo and why_lo == "separation":
            rate = self._braking.brake_rate(r_lo, d_rate, alpha)
            self._stop = BRAKING
        elif not ok_lo:
            rate = r_lo  # the path's limits: brake as fast as allowed
            flags.append("joint_limit" if why_lo == "joint_limit" else "path_limited")
            limit_joint = j_lo
        else:
            ok_hi, why_hi, _, j_hi, _ = self._rates.check(r_hi, alpha, d_rate, extra)
            if ok_hi:
                rate = r_hi
            else:
                lo, hi = r_lo, r_hi
                for _ in range(BISECTIONS):
                    mid = 0.5 * (lo + hi)
                    if self._rates.check(mid, alpha, d_rate, extra)[0]:
                        lo = mid
                    else:
                        hi = mid
                rate = lo
                if rate < RATE_FLOOR and self._rates.check(0.0, alpha, d_rate, extra)[0]:
                    rate = 0.0  # no creeping towards a limit at vanishing rates
                flags.append(
                    {"separation": "slowed", "joint_limit": "joint_limit"}.get(
                        why_hi, "path_limited"
                    )
                )
                if why_hi == "joint_limit":
                    limit_joint = j_hi
        if self._stop != RUNNING:
            flags.append("protective_stop")
        s_next = min(self._s + rate * self.dt, self.path.duration)
        if s_next >= self.path.duration and rate > 0.0:
            flags.append("task_done")
        ref = self.reference.step(self.path.pose(s_next), obstacles, now)
        q, how = self._command.choose(
            np.asarray(ref.q, dtype=float), bool(ref.ok), s_next, rate, d_rate, extra
        )
        if not ref.ok:
            flags.append("reference_failed")
        if how:
            flags.append(how)
        good = bool(ref.ok) and not how
        if how == "off_path":
            s_next, rate = self._s, 0.0  # braking off the path: no progress is claimed
        elif s_next < self._s + rate * self.dt:
            rate = (s_next - self._s) / self.dt  # the task's end
        self._d_rate = d_rate
        return self._commit(q, s_next, rate, now, flags, extra, good, limit_joint, ref)

    def _sep(self, q, qd, rate, d_rate, extra, qd_alpha=None):
        """S and S_p at joints ``q`` moving at ``qd`` (arm-angle part ``qd_alpha``) with
        task rate ``rate``: the task's stopping time is at least the path stop's at
        ``d_rate`` per cycle, ``ceil(rate / d_rate)`` cycles (bounded by
        ``rate / d_rate + 1``)."""
        t_stop = (rate / d_rate + 1.0) * self.dt if rate > 0.0 else 0.0
        if self._kern is None or extra is not self._extra:
            return separation(
                self.robot, q, qd, self._humans, self.ssm, extra, t_stop, qd_alpha, "numpy"
            )
        return separation_compiled(
            self._kern, self.robot.geometry, q, qd,
            self._zeros if qd_alpha is None else qd_alpha, self._humans, self.ssm,
            self._radii, self._r_k, self._levers, self.robot.max_acceleration, t_stop,
        )  # fmt: skip

    def _first(self, obstacles, now, flags, extra) -> SupervisorStep:
        s = self.path.start
        ref = self.reference.step(self.path.pose(s), obstacles, now)
        q = np.asarray(ref.q, dtype=float)
        self._q = q
        a = self._arm_angle(q)
        self._alpha = (a, a)
        q_next = self._ik(min(s + self.dt, self.path.duration), a)
        qd = np.zeros(7) if q_next is None else self.initial_rate * (q_next - q) / self.dt
        self._qd = qd
        self._s, self._clock, self._n = s, now, 1
        self._inputs.done(now)
        self._d_rate = max(self._rate_step(a), D_RATE_MIN)
        if stale_start := (self._inputs.obstacle_time is None):
            flags.append("stale")
        sep = self._sep(q, qd, self._rate, self._d_rate, extra)

        if sep.slack < 0.0 or stale_start:
            self._stop = BRAKING
        within = bool(self.robot.within_limits(q))
        if not within:
            flags.append("start_outside_limits")
        s_, sp = sep.closest
        return SupervisorStep(
            q=q.copy(), qd=qd.copy(), progress=s, rate=self._rate, separation=s_,
            protective=sp, slack=sep.slack, pair=sep.worst, stop=self._stop,
            flags=tuple(flags), ok=bool(ref.ok) and within, reference=ref,
        )  # fmt: skip

    def _commit(self, q, s_next, rate, now, flags, extra, good, limit_joint, ref):
        qd = (q - self._q) / self.dt
        alpha = self._arm_angle(q)
        # Braking off the path: no pose to split at, all of it counts as task motion.
        qd_alpha = np.zeros(7) if "off_path" in flags else self._alpha_part(q, alpha, s_next)
        sep = self._sep(q, qd, rate, self._d_rate, extra, qd_alpha)
        if self._stop == RUNNING and not self._sep_ok(sep):
            self._stop = BRAKING  # brake from the next cycle on
            flags.append("protective_stop")
        if self._stop == BRAKING and rate <= 0.0:
            self._stop = HALTED
        self._alpha = (self._alpha[1], alpha)
        self._q, self._qd, self._s, self._rate = q, qd, s_next, rate
        self._qd_alpha = qd_alpha

        self._clock, self._n = now, self._n + 1
        self._inputs.done(now)
        s_, sp = sep.closest
        return SupervisorStep(
            q=q.copy(), qd=qd.copy(), progress=s_next, rate=rate, separation=s_,
            protective=sp, slack=sep.slack, pair=sep.worst, stop=self._stop,
            flags=tuple(dict.fromkeys(flags)), ok=good, limit_joint=limit_joint, reference=ref,
        )  # fmt: skip


def _unwrap(q: np.ndarray, ref: np.ndarray | None) -> np.ndarray:
    """Joint angles unwrapped by whole turns towards ``ref`` (the IK reports (-pi, pi])."""
    if ref is None:
        return q
    return q - 2.0 * np.pi * np.round((q - ref) / (2.0 * np.pi))
