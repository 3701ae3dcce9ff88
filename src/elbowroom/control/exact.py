r"""The exact method: the exact collision-free arm-angle set of every obstacle element and
joint limit, each step (:func:`~elbowroom.safety.feasible.feasible_set`).

The target is the feasible arm angle nearest the preferred one inside the feasible arc
connected to the current arm angle (the elbow never sweeps through an obstacle to reach
the other side), aimed ``target_inset`` inside the arc; the critically damped filter
smooths towards it, and its output is clamped to that arc and to the arm-angle rate
that keeps every joint within its speed limit
(:func:`~elbowroom.safety.feasible.alpha_rate_bound`, times :data:`RATE_FRACTION`),
optionally to ``max_alpha_rate`` / ``max_alpha_accel``. Where the arm angle is outside
the feasible set (an obstacle moved onto the elbow) it leaves by the shortest way at
that rate (``"escaping"``), unless that way crosses a singular band of q2 or q6 (then
the other way, or up to the band's edge), and the filter restarts from rest once
inside. The way back towards ``preferred`` is smoothed with the slower
``return_pole``. With no collision-free angle within the joint limits the step says
so (``feasible=False``, ``offending``, ``"infeasible"``) and stays within the joint
limits, at the arm angle there with the best margin (``"margin_unavoidable"``): the
robot cannot execute a command beyond them, and a margin bought there is no
guarantee. Only if the joint limits leave nothing at any arm angle (a task beyond the
limits, e.g. A4) are the clearance arcs used alone (``"joint_limits_ignored"``). With
the task's planned poses (:meth:`ExactMethod.refine`), near a shoulder or wrist
singularity only arm angles from which those poses can be followed within the joint
speeds are kept. With the hardware stage (``plan_acceleration``) the step also keeps
within the arm-angle acceleration the joint acceleration limits allow, brakes before
the ends of its arc and leaves a closing end early enough to move at its speed
(:func:`~elbowroom.control.accel_plan.plan_step`); the escape's stop on re-entry is then
a braking.
Where the planned step is predicted to meet an obstacle within FORESEE_STEPS samples
(each element predicted by a linear (autoregressive) model fitted to its last
FORESEE_WINDOW frames, at most FORESEE_MAX_SPEED fast), the step of the jerk-limited
candidate motion with the fewest predicted negative margins (then the smallest summed
depth of them, then the best worst margin) inside the elbow's joint-limit arc is taken
instead (:meth:`Foresight.choose
<elbowroom.control.foresight.Foresight.choose>`, flag ``"foreseen"``).
The candidates hold an acceleration or brake to a stop at one of FORESEE_TARGETS arm
angles spread over the reachable part of that arc.
"""

from __future__ import annotations

import math

import numpy as np

from .._kernels import fastgeom as _fastgeom
from ..kinematics import closed_form as _k
from ..kinematics.robot import Robot
from ..safety.arcs import TWO_PI, wrap_angle
from ..safety.feasible import (
    _NO_SPEEDS,
    ExactSetsKernel,
    _exact_target,
    alpha_rate_bound,
    best_margin_angle,
    clearance_within_joint_limits,
    feasible_set,
)
from ..safety.volume import SafetyVolume
from .accel_plan import _limits_as_speed, plan_step
from .algorithm1 import SOLID_NONE
from .escape import escape_way
from .filter import CriticallyDampedFilter
from .foresight import Foresight
from .method import ArmAngleMethod, MethodOutput, StepContext
from .preview import preview_flanges, viable_arm_angle

__all__ = ["ExactMethod"]

#: Share of the joint-speed-derived arm-angle rate bound the exact method may use;
#: the rest is left for the joint motion the target pose itself demands.
RATE_FRACTION = 0.8
#: The exact method aims this far (rad) inside a feasible arc rather than at its end:
#: at the elbow's typical 0.3 m from the shoulder-wrist axis, about 30 mm.
TARGET_INSET = 0.1
#: The exact method also avoids where each obstacle element will be this many
#: seconds ahead at its current velocity (a human reaction time is ~0.2 s).
LOOKAHEAD = 0.2
#: The exact method keeps q2, q4 and q6 this far (rad) from 0 where it can: near the
#: shoulder, elbow and wrist singularities a moving target pose asks joints 1/3, 3 or
#: 5/7 for speeds beyond their limits at any arm-angle rate (about 5.7 deg).
SINGULARITY_MARGIN = 0.1
#: The exact method keeps this margin (m) beyond the safety volume where it can, and
#: falls back to the volume itself where it cannot.
REQUIRED_MARGIN = 0.03
#: Exact method: pole (1/s) of the way back towards the preferred arm angle
#: (measured on the evaluation's scenarios: 0.1-0.2 1/s are best, README).
RETURN_POLE = 0.2
#: Where no arm angle within the joint limits is collision-free, this many arm angles
#: spread over the joint-limit arcs are tried for the best margin (2.5 deg apart on a
#: full circle: the margin changes by at most ~13 mm between them at 0.3 m).
BEST_MARGIN_GRID = 144


class ExactMethod(ArmAngleMethod):
    """The exact method (module docstring). Parameters are the
    :class:`~elbowroom.control.avoider.Avoider`'s, already validated.

    ``feasible`` is True where some arm angle is collision-free and within every
    joint limit at this pose.
    """

    name = "exact"

    def __init__(
        self,
        robot: Robot,
        safety: SafetyVolume,
        *,
        dt: float,
        pole: float,
        preferred: float,
        config: int,
        strict: bool,
        max_range: float,
        required_margin: float,
        joint_margin: float,
        arc_tol: float,
        max_alpha_rate: float,
        max_alpha_accel: float,
        report_configs: bool,
        target_inset: float,
        lookahead: float,
        singularity_margin: float,
        return_pole: float | None,
        plan_acceleration: bool = False,
    ) -> None:
        self.robot, self.safety, self.dt, self.pole = robot, safety, dt, pole
        #: Plan with the joint acceleration limits (the hardware stage is on).
        self.plan_acceleration = bool(plan_acceleration)
        accel = jerk = None
        if self.plan_acceleration:
            accel = self._accel_robot = _limits_as_speed(robot, robot.max_acceleration)
            jerk = self._jerk_robot = _limits_as_speed(robot, robot.max_jerk)
        #: The foresight (plan_acceleration only; its targets TARGET_INSET inside the arc).
        self._foresight = Foresight(robot, safety, config, dt, accel, jerk, TARGET_INSET)
        self.preferred, self.config, self.strict, self.max_range = (
            preferred, config, strict, max_range
        )  # fmt: skip
        self.required_margin, self.joint_margin, self.arc_tol = (
            required_margin, joint_margin, arc_tol
        )  # fmt: skip
        self.max_alpha_rate, self.max_alpha_accel = max_alpha_rate, max_alpha_accel
        self.report_configs, self.target_inset = report_configs, target_inset
        self.lookahead, self.return_pole = lookahead, return_pole
        self._guarded = _singularity_guarded(robot, config, singularity_margin)
        # The limits whose arm-angle rate bounds the step takes at alpha_prev (the speeds;
        # with the plan, the scaled accelerations), computed with its sets (_sets).
        rows = [self._guarded.max_speed]
        if self.plan_acceleration:
            rows.append(self._accel_robot[0].max_speed)
        self._speeds = np.ascontiguousarray(rows, dtype=np.float64)
        self._kernel = ExactSetsKernel(self._guarded, config, safety, joint_margin, arc_tol)
        self._return_filter = None
        self.reset()

    def reset(self) -> None:
        #: The last step's obstacle frame (the look-ahead's and the foresight's velocity).
        self._prev_segs: np.ndarray | None = None
        self._foresight.reset()
        #: The last step's arc-end bounds (lower, upper) on the unwrapped arm angle.
        self._prev_bounds: tuple[float, float] | None = None
        #: The last command (set by the avoider), the preview's starting point.
        self.last_q: np.ndarray | None = None

    def adopt(self, other: ArmAngleMethod) -> None:
        self._prev_segs = getattr(other, "_prev_segs", None)
        self._prev_bounds = getattr(other, "_prev_bounds", None)
        foresight = getattr(other, "_foresight", None)
        if foresight is None:
            self._foresight.reset()
        else:
            self._foresight.copy_from(foresight)
        self.last_q = getattr(other, "last_q", None)

    def step(self, ctx: StepContext, filt: CriticallyDampedFilter) -> MethodOutput:
        """Feasible arcs, target, smoothing with the limits (class docstring)."""
        pose, segs, stale, flags = ctx.pose, ctx.segments, ctx.stale, ctx.flags
        robot, cfg = self._guarded, self.config  # limits tightened away from singularities
        state = filt.state
        alpha_prev, alpha_prev2 = state.y1, state.y2
        radius = ctx.radius  # (K,) capsule radii or None
        prev = self._prev_segs
        # Also keep clear of where each element will be after `lookahead` seconds at its
        # current velocity (_ahead): the elbow leaves before the arc closes on it.
        ahead = self.lookahead > 0.0 and prev is not None and prev.shape == segs.shape
        ahead = ahead and segs.size > 0
        self._prev_segs = segs
        # The sets and the rate bounds at alpha_prev in one compiled call where it applies
        # (safety.feasible.exact_sets: the same bits as feasible_set, alpha_rate_bound and
        # clearance_within_joint_limits, which run where it does not).
        speeds = self._speeds if alpha_prev - alpha_prev == 0.0 else _NO_SPEEDS
        fs = self._sets(ctx, segs, radius, prev if ahead else None, self.required_margin,
                        alpha_prev, speeds)  # fmt: skip
        bounds = getattr(fs, "bounds", None) or None  # (an empty list: none computed)
        if (
            fs.arcs.is_empty
            and (ahead or self.required_margin > 0.0)
            and not (fs.joint_limits.is_empty and not fs.clearance.is_empty)
        ):
            # The buffer (or the predicted positions) leaves nothing within the joint
            # limits: the plain safety volume at the current positions may. (Not when
            # the joint limits alone leave nothing and the buffered clearance is not
            # empty: the plain set is then empty too and would not be taken.)
            plain = self._sets(ctx, segs, radius, None, 0.0, alpha_prev, _NO_SPEEDS)
            if not plain.arcs.is_empty or fs.clearance.is_empty:
                fs = plain
        arcs = fs.arcs
        best = None
        if arcs.is_empty and not fs.joint_limits.is_empty:
            # No collision-free arm angle within the joint limits: the robot cannot
            # execute a command beyond them, so stay within them, at the arm angle with
            # the best margin, and report the negative margin that cannot be avoided.
            arcs = fs.joint_limits
            best = self._best_margin_angle(ctx.flange, segs, arcs, alpha_prev)
            flags.append("margin_unavoidable")
        elif arcs.is_empty and not fs.clearance.is_empty:
            # The task leaves the joint limits: keep clear of people first. Joints that
            # are out of limits at every arm angle (e.g. A4, which alpha does not move)
            # are dropped; the others still bound the arm angle where they can.
            cut = getattr(fs, "cut", None)
            arcs = cut if cut is not None else clearance_within_joint_limits(
                robot, pose, cfg, self.joint_margin, fs.clearance
            )  # fmt: skip
            flags.append("joint_limits_ignored")
        usable = not arcs.is_empty  # something to steer to (collision-free)
        feasible = not fs.arcs.is_empty  # collision-free and within every joint limit
        offending, alternatives = -1, ()
        if not usable or best is not None:
            flags.append("infeasible")
            offending = fs.offending
        if not feasible:
            if self.report_configs:
                alternatives = tuple(
                    c for c in range(8) if c != cfg
                    and not feasible_set(robot, pose, segs, self.safety, c, self.joint_margin,
                                         self.required_margin, self.arc_tol,
                                         radius=radius).arcs.is_empty
                )  # fmt: skip
        escaping = usable and not arcs.contains(alpha_prev)
        if stale and ctx.last_target is not None:
            target = ctx.last_target  # conservative mode: hold the target
        elif best is not None:
            target = best
        else:
            target = float(alpha_prev)  # (exact_target's, unchecked: the step's own floats)
            if not arcs.is_empty:
                target = _exact_target(arcs, target, self.preferred)
        lower, upper = -math.inf, math.inf
        start, offset = alpha_prev, 0.0  # where the elbow enters its arc, how far away
        band_lo, band_hi = -math.inf, math.inf
        if escaping:
            start = arcs.nearest(alpha_prev)
            offset = wrap_angle(start - alpha_prev)
            offset, start, band_lo, band_hi = self._escape_way(
                pose, arcs, alpha_prev, offset, start
            )
            inside = arcs.nearest_in_component(self.preferred, start)
            if inside is not None and not (stale and ctx.last_target is not None):
                target = inside
        comp = arcs.component(start) if usable else None
        if comp is not None and comp[1] - comp[0] < TWO_PI:
            lo, hi = comp
            # Aim inside the arc, not at its end, so that a boundary moving with the
            # obstacle has to travel the inset before it reaches the elbow.
            inset = min(self.target_inset, 0.5 * (hi - lo))
            x_start = lo + (start - lo) % TWO_PI
            x_goal = min(max(lo + (target - lo) % TWO_PI, lo + inset), hi - inset)
            base = alpha_prev + offset
            goal = base + (x_goal - x_start)  # along the arc, never across its ends
            edge = min(self.arc_tol, 0.5 * (hi - lo))
            lower = base + (lo - x_start) + edge
            upper = base + (hi - x_start) - edge
        else:
            goal = alpha_prev + wrap_angle(target - alpha_prev)
        if escaping:
            # Outside the feasible set (an obstacle moved onto the elbow): leave it
            # by the shortest way at the largest admissible rate, not at the filter's.
            flags.append("escaping")
            y = y_c = min(max(goal, band_lo), band_hi)
        else:
            y = self._smooth(filt, goal, alpha_prev)
            y_c = min(max(y, lower), upper)
            if y_c != y:
                flags.append("clamped")
        bound = alpha_rate_bound(robot, pose, alpha_prev, cfg) if bounds is None else bounds[0]
        rate = min(self.max_alpha_rate, RATE_FRACTION * bound)
        lim = rate * self.dt
        step = min(max(y_c - alpha_prev, -lim), lim)
        if self.plan_acceleration:
            acc = None if bounds is None else self._accel_robot[1] * bounds[1]
            step = self._plan_step(pose, alpha_prev, alpha_prev2, step, lower, upper, lim, acc)
            within = _component_bounds(fs.joint_limits, alpha_prev)
            foreseen = self._foresight.choose(ctx, prev, alpha_prev, alpha_prev2, step, lim, within)
            if foreseen != step:
                flags.append("foreseen")
                step = foreseen
        if math.isfinite(self.max_alpha_accel):
            prev_step = alpha_prev - alpha_prev2
            dv = self.max_alpha_accel * self.dt * self.dt
            step = min(max(step, prev_step - dv), prev_step + dv)
        if alpha_prev + step != y_c:
            flags.append("rate_limited")
        alpha_f = alpha_prev + step
        if (
            escaping
            and arcs.contains(alpha_f)
            and not math.isfinite(self.max_alpha_accel)
            and not self.plan_acceleration
        ):
            # Back inside: the filter starts from rest at the command, so the escape's
            # speed does not carry the elbow past the target into the next obstacle
            # (not with an acceleration limit, which the stop would break).
            filt.rest_at(alpha_f, goal)
        elif escaping:
            # The command is not the filter's own output (an escape): the filter
            # continues from what was commanded.
            filt.override(goal, alpha_f)
        elif alpha_f != y:
            # A clamp, rate or acceleration limit: the filter continues from the command.
            filt.replace_output(alpha_f)
        avoiding = usable and not arcs.contains(self.preferred)
        pe = ctx.reference.points[1]
        return MethodOutput(
            goal, alpha_f, feasible, avoiding, 0.0, SOLID_NONE, pe, offending, alternatives
        )

    def _sets(self, ctx, segs, radius, prev, required, alpha, speeds):
        """The feasible set of this step (``required`` m beyond the volume; with ``prev``,
        the last frame, each element also at its look-ahead position, :meth:`_ahead`):
        :func:`~elbowroom.safety.feasible.exact_sets` (with the rate bounds of
        ``speeds`` at ``alpha``) where it applies, else
        :func:`~elbowroom.safety.feasible.feasible_set` (same arcs)."""
        if type(segs) is np.ndarray and segs.dtype == np.float64 and segs.flags.c_contiguous:
            flange = ctx.flange
            if not (flange.flags.c_contiguous and flange.dtype == np.float64):
                flange = np.ascontiguousarray(flange, dtype=np.float64)
            if prev is not None and not (prev.dtype == np.float64 and prev.flags.c_contiguous):
                prev = np.ascontiguousarray(prev, dtype=np.float64)
            lead = 0.0 if prev is None else self.lookahead / self.dt
            sets = self._kernel(flange, segs, radius, prev, lead, self.max_range, required,
                                alpha, speeds)  # fmt: skip
            if sets is not None:
                return sets
        return feasible_set(
            self._guarded, ctx.pose, segs, self.safety, self.config, self.joint_margin,
            required, self.arc_tol, radius=radius,
            predicted=None if prev is None else self._ahead(segs, prev),
        )  # fmt: skip

    def _ahead(self, segs, prev):
        """Where each element of ``segs`` will be after ``lookahead`` s at the velocity
        from ``prev`` (the last frame), (K, 2, 3): each element then stands for both
        positions (feasible_set's ``predicted``: the same arcs as both passed as
        elements, in one refinement); a position out of range is replaced by the current
        one (which costs nothing). The compiled path computes the same
        (``_kernels.fastarcs.extrapolate``)."""
        ahead = segs + (segs - prev) * (self.lookahead / self.dt)
        # (max over a flat view: the same test as np.all(..., axis=(1, 2)), cheaper)
        near = np.abs(ahead).reshape(ahead.shape[0], 6).max(axis=1) <= self.max_range
        if not near.all():
            ahead[~near] = segs[~near]
        return ahead

    def _plan_step(self, pose, alpha_prev, alpha_prev2, step, lower, upper, lim, acc=None):
        """The step within the acceleration the joints allow, braking before the arc's
        ends (:func:`~elbowroom.control.accel_plan.plan_step`, with the last step's
        ``lower``, ``upper``, which it remembers for the next)."""
        bounds, self._prev_bounds = self._prev_bounds, (lower, upper)
        return plan_step(self._accel_robot, self.config, self.dt, bounds, pose, alpha_prev,
                         alpha_prev2, step, lower, upper, lim, acc)  # fmt: skip

    def _best_margin_angle(self, flange, segs, arcs, alpha_prev):
        """The arm angle in ``arcs`` with the largest smallest margin of ``segs``
        (BEST_MARGIN_GRID angles spread over the arcs; ties: nearest ``alpha_prev``)."""
        fast = _fastgeom.get_backend("auto")
        geom, sv = self.robot.geometry, self.safety
        total = arcs.measure
        grid = []
        for lo, hi in arcs.arcs:
            n = max(2, math.ceil(BEST_MARGIN_GRID * (hi - lo) / total) + 1)
            edge = min(self.arc_tol, 0.25 * (hi - lo))
            grid.append(np.linspace(lo + edge, hi - edge, n))
        alphas = np.concatenate(grid)
        if fast.name == "numba":  # the same loop compiled (safety.feasible), same choice
            best = best_margin_angle(geom, flange, self.config, alphas, alpha_prev, segs,
                                     sv.r_min, sv.r_max)  # fmt: skip
            if best is not NotImplemented:
                return alpha_prev if best is None else best
        best, best_key = None, None
        for a in alphas.tolist():
            q, status = fast.ik(geom, flange, a, self.config)
            if status == _k.IKStatus.UNREACHABLE:
                continue
            margin, _ = fast.margins(geom, q, segs, sv.r_min, sv.r_max)
            key = (-margin, abs(wrap_angle(a - alpha_prev)))
            if best_key is None or key < best_key:
                best, best_key = a, key
        return alpha_prev if best is None else best

    def _escape_way(self, pose, arcs, alpha_prev, offset, start):
        """The way out that does not cross a singular band of q2 or q6
        (:func:`~elbowroom.control.escape.escape_way`): (offset, start, lower, upper)."""
        return escape_way(self._guarded, self.config, self.arc_tol, pose, arcs, alpha_prev,
                          offset, start)  # fmt: skip

    def _smooth(self, filt, goal: float, alpha_prev: float) -> float:
        """One filter step towards ``goal``; towards the preferred arm angle (the
        obstacle has left) with the slower RETURN_POLE when that is below the pole."""
        rp = self.return_pole
        back = abs(wrap_angle(goal - self.preferred)) < abs(wrap_angle(alpha_prev - self.preferred))
        if rp is None or rp >= self.pole or not back:
            return filt.step(goal)
        f = self._return_filter
        if f is None or f.pole != rp or f.dt != self.dt:
            f = self._return_filter = CriticallyDampedFilter(rp, self.dt, alpha_prev)
        f.load(filt.state)
        y = f.step(goal)
        filt.load(f.state)
        return y

    def refine(self, ctx: StepContext, filt, alpha_prev: float, alpha_f: float, preview):
        """With the task's planned poses near a singularity: the nearest viable arm angle
        (flag ``"previewed"``); else ``alpha_f`` unchanged."""
        if preview is None or self.last_q is None:
            return alpha_f
        ahead = preview_flanges(self.robot, self.dt, self.strict, preview, ctx.flags)
        if ahead is None:
            return alpha_f
        a = viable_arm_angle(
            self.robot, self.config, self.dt, self.last_q, ctx.flange, ahead, alpha_prev, alpha_f
        )
        if a is None or a == alpha_f:
            return alpha_f
        filt.replace_output(a)
        ctx.flags.append("previewed")
        return a


def _component_bounds(arcs, alpha):
    """The arc of ``arcs`` containing ``alpha`` as bounds on the unwrapped angle near
    ``alpha`` (lower, upper); (-inf, inf) where ``alpha`` is outside or the arc is full."""
    comp = arcs.component(alpha) if arcs.contains(alpha) else None
    if comp is None or comp[1] - comp[0] >= TWO_PI:
        return -math.inf, math.inf
    lo, hi = comp
    x = lo + (alpha - lo) % TWO_PI
    return alpha + (lo - x), alpha + (hi - x)


def _singularity_guarded(robot: Robot, config: int, margin: float) -> Robot:
    """The robot with the limits of q2, q4, q6 moved ``margin`` away from 0 on the
    configuration's side (its sign of each), for the exact method's feasible set."""
    if margin == 0.0:
        return robot
    lower, upper = robot.lower.copy(), robot.upper.copy()
    for joint, sign in zip((1, 3, 5), _k.config_signs(config), strict=True):
        if sign > 0:
            lower[joint] = max(lower[joint], margin)
        else:
            upper[joint] = min(upper[joint], -margin)
    if np.any(lower >= upper):
        return robot  # a margin this large leaves nothing: keep the plain limits
    return Robot(robot.name, robot.d_bs, robot.d_se, robot.d_ew, robot.d_wf, lower, upper,
                 robot.max_speed, robot.tool, robot.max_acceleration, robot.max_jerk,
                 robot.payload)  # fmt: skip
