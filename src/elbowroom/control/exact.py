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
(:meth:`ExactMethod._plan_step`); the escape's stop on re-entry is then a braking.
Where the planned step is predicted to meet an obstacle within FORESEE_STEPS samples
(each element predicted by a linear (autoregressive) model fitted to its last
FORESEE_WINDOW frames, at most FORESEE_MAX_SPEED fast), the step of the jerk-limited
candidate motion with the fewest predicted negative margins inside the elbow's
joint-limit arc is taken instead (:meth:`ExactMethod._foresee`, flag ``"foreseen"``).
The candidates hold an acceleration or brake to a stop at one of FORESEE_TARGETS arm
angles spread over the reachable part of that arc.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .._checks import as_float_array
from .._kernels import fastgeom as _fastgeom
from ..errors import InputError
from ..kinematics import closed_form as _k
from ..kinematics.robot import MAX_JOINT_SPEED, MIN_JOINT_SPEED, Robot
from ..safety.arcs import TWO_PI, ArcSet, wrap_angle
from ..safety.feasible import (
    _NO_SPEEDS,
    ExactSetsKernel,
    _exact_target,
    _limits,
    alpha_rate_bound,
    best_margin_angle,
    clearance_within_joint_limits,
    feasible_set,
    joint_limit_arcs_by_joint,
)
from ..safety.volume import SafetyVolume
from .algorithm1 import SOLID_NONE
from .filter import CriticallyDampedFilter
from .method import ArmAngleMethod, MethodOutput, StepContext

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
#: Exact method with a task preview (``step(..., preview=...)``): the horizon (s), the
#: spacing of its points (s), the watch distance from q2 = 0 or q6 = 0 at the current
#: arm angle that starts the check (rad), and the grid of arm angles (+-width, rad).
PREVIEW_HORIZON = 1.5
PREVIEW_STEP = 0.05
PREVIEW_WATCH = 0.35
PREVIEW_WIDTH = 0.6
PREVIEW_GRID = 61
#: Where no arm angle within the joint limits is collision-free, this many arm angles
#: spread over the joint-limit arcs are tried for the best margin (2.5 deg apart on a
#: full circle: the margin changes by at most ~13 mm between them at 0.3 m).
BEST_MARGIN_GRID = 144
#: With the hardware stage (``plan_acceleration``): share of the arm-angle acceleration
#: the joint acceleration limits allow at the current pose
#: (:math:`\min_j a_{max,j} / |\partial q_j/\partial\alpha|`) that the exact method plans
#: its braking and its escapes with; the rest is the pose's own joint acceleration and
#: the acceleration guard's (control/accel_guard.py, ACCEL_FRACTION 0.8) rounding.
#: Measured, exact with preview and the stage, scenarios 0-99 of the evaluation (seed
#: 0), share of negative margins: 0.4: 10.06 %, 0.5: 9.80 %, 0.65: 10.41 % (without the
#: plan 10.48 %, without the stage 8.15 %; differences below ~0.3 pp are noise there).
ACCEL_PLAN_FRACTION = 0.5
#: A closing arc end moving more than this many rate-limited steps in one step has
#: jumped (arcs split or merged), not moved: its speed is not used for the plan.
ARC_END_JUMP = 3.0
#: With the hardware stage: the exact method's foresight (:meth:`ExactMethod._foresee`)
#: looks this many samples ahead, the obstacles extrapolated with their observed
#: velocity and acceleration (the last three frames). Measured, exact with preview and
#: the stage, scenarios 0-199 of the evaluation (seed 0), share of negative margins:
#: without the foresight 9.18 %, 5: 8.40 %, 8: 8.34 %, 12: 8.15 %, 16: 8.31 %, 20: 8.20 %
#: (candidates without jerk ramps and without the joint-limit check, which bought
#: clearance by steering into the stage's clipping at a joint limit: 898 samples at a
#: limit on scenarios 0-49 where the method without foresight had 168); as here, with
#: both: 8: 8.49 %, 12: 8.53 %, 16: 8.75 %, 20: 9.16 % (differences below ~0.3 pp are
#: noise). Scenarios 200-399: 13.09 % without, 12.47 % with it (without the stage
#: 11.09 %). The task's preview poses as the horizon's flanges instead of the current
#: one: 8.75 % on 0-199 (not kept). (These with the quadratic extrapolation and the
#: FORESEE_GAINS candidates alone; the predictor and the stop candidates below.)
FORESEE_STEPS = 12
#: The foresight's candidate motions: ramp the arm-angle acceleration to these shares of
#: the planned one (ACCEL_PLAN_FRACTION's) and hold it (the rate within its bound).
FORESEE_GAINS = (-1.0, -0.5, 0.0, 0.5, 1.0)
#: Share of the arm-angle jerk the joint jerk limits allow that a candidate's
#: acceleration may change by per sample: the acceleration guard's JERK_FRACTION
#: (control/accel_guard.py), so that a candidate is a stream the stage can follow.
FORESEE_JERK_FRACTION = 0.15
#: Further candidates: this many arm angles spread evenly over the part of the elbow's
#: joint-limit arc it could reach at its rate bound within the horizon, each approached
#: with the planned acceleration and braked to a stop there (:func:`_brake_step`), kept
#: TARGET_INSET inside the arc's ends (not parked at a joint limit). Measured, exact with
#: preview and the stage, scenarios 0-99 (seed 0), share of negative margins with the
#: quadratic extrapolation: without them 9.41 %, 9: 9.05 %, 15 and a stop where it is:
#: 9.32 % (noise ~0.3 pp there).
FORESEE_TARGETS = 9
#: The foresight's obstacle predictor: an autoregressive model of this order, its
#: coefficients shared by every coordinate of every element (de-meaned over the window),
#: fitted by least squares to the last FORESEE_WINDOW frames (from FORESEE_MIN_FRAMES on;
#: before that, the quadratic extrapolation from the last three frames). A linear
#: predictor of this order follows the sums of a few oscillations that a person's
#: repeated motions are (a sinusoid is an AR(2) sequence exactly). Measured on the
#: evaluation's scenarios 0-19 (seed 0), mean error of the predicted end points 12
#: samples ahead: quadratic 229 mm, linear 182 mm, held 123 mm, AR(6) over 40 frames
#: 34 mm, AR(10)/60 22 mm. Share of negative margins, exact with preview and the stage,
#: scenarios 0-99: quadratic 9.05 %, AR(6)/40 8.96 %, AR(10)/60 8.80 %, AR(14)/80
#: 8.69 %; with the true future instead of any prediction 8.47 % (without the stage
#: 8.15 %). As here (benchmarks/hardware_avoider.py --price 200 [--offset 200]):
#: scenarios 0-199 8.01 % (without the stage 7.67 %, +0.33 points; the quadratic
#: extrapolation with the FORESEE_GAINS candidates alone 8.53 %), 200-399 11.71 %
#: (11.09 %, +0.62; before 12.47 %), 0-999 9.25 % (8.69 %, +0.56; before 9.85 %).
FORESEE_ORDER = 14
FORESEE_WINDOW = 80
FORESEE_MIN_FRAMES = 8
#: The fit uses at most this many of the elements' end points (spread over them; the
#: coefficients are shared, and the fit's cost grows with the points). Measured, exact
#: with preview and the stage, share of negative margins on scenarios 0-199 / 200-399:
#: 8 points 7.99 / 11.71 %, 4 points 8.01 / 11.71 % (samples at a joint limit 516 / 971
#: and 445 / 1149) at half the fit's cost with 4 segments.
FORESEE_FIT_POINTS = 4
#: Ridge of the predictor's normal equations, relative to their mean diagonal: keeps
#: them solvable where the window barely moves (a standing person), far below the
#: fit's own terms.
FORESEE_RIDGE = 1e-9
#: A window whose coordinates move less than this about their means (rms, m) stands
#: still: no fit (zero coefficients, the prediction holds the elements where they are),
#: rather than a fit to the rounding of their means.
FORESEE_STILL = 1e-9
#: A predicted point moves at most this fast from its last position (m/s): ISO 13855's
#: hand and arm approach speed (the scenarios' largest hand speed), so that a poor fit
#: never predicts a person faster than a person moves.
FORESEE_MAX_SPEED = 2.0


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
        if self.plan_acceleration:
            self._accel_robot = _limits_as_speed(robot, robot.max_acceleration)
            self._jerk_robot = _limits_as_speed(robot, robot.max_jerk)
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
        self._prev_segs: np.ndarray | None = None
        #: The obstacle frames of the last two steps and the filter's step before the
        #: last (the foresight's velocity and acceleration estimates).
        self._prev_segs2: np.ndarray | None = None
        self._prev_segs3: np.ndarray | None = None
        #: The foresight's predictor: the last FORESEE_WINDOW obstacle frames as rows
        #: (FORESEE_WINDOW, 6 K), the newest last, and how many of them are filled.
        self._frames: np.ndarray | None = None
        self._n_frames = 0
        self._last_step: float | None = None
        #: The last step's arc-end bounds (lower, upper) on the unwrapped arm angle.
        self._prev_bounds: tuple[float, float] | None = None
        #: The last command (set by the avoider), the preview's starting point.
        self.last_q: np.ndarray | None = None

    def adopt(self, other: ArmAngleMethod) -> None:
        self._prev_segs = getattr(other, "_prev_segs", None)
        self._prev_bounds = getattr(other, "_prev_bounds", None)
        self._prev_segs2 = getattr(other, "_prev_segs2", None)
        self._prev_segs3 = getattr(other, "_prev_segs3", None)
        frames = getattr(other, "_frames", None)
        self._frames = None if frames is None else frames.copy()
        self._n_frames = getattr(other, "_n_frames", 0)
        self._last_step = getattr(other, "_last_step", None)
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
        self._prev_segs2 = prev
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
            foreseen = self._foresee(ctx, alpha_prev, alpha_prev2, step, lim, within)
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
        r"""The arm-angle step within the acceleration the joints allow (``plan_acceleration``).

        With :math:`a` = ACCEL_PLAN_FRACTION times the arm-angle acceleration the joint
        acceleration limits allow at this pose (:func:`alpha_rate_bound` of the
        accelerations), :math:`\delta = a\,\Delta t^2` the change of the step it allows
        per sample, and :math:`D` the distance to an end of the arc the elbow is in
        (``lower``, ``upper``), the step :math:`s` keeps room to stop before that end,
        moving with it where it closes on the elbow (its speed :math:`\dot u\Delta t`
        from the last step's bounds):

        .. math::

            s \le \dot u\Delta t + b(D), \qquad
            b(D) = \delta\left(\sqrt{2D/\delta + 1/4} - 1/2\right),

        (the largest step from which steps shrinking by :math:`\delta` stop within
        :math:`D`), the mirror image at ``lower``, and then changes by at most
        :math:`\delta` from the last step: the elbow starts its escape from a closing end
        early enough to leave at the end's speed, and brakes before it arrives,
        instead of jumping to the rate limit when the end reaches it.
        """
        prev_step = alpha_prev - alpha_prev2
        bounds, self._prev_bounds = self._prev_bounds, (lower, upper)
        if acc is None:  # (else computed with the step's sets: ExactMethod._sets)
            acc = _bound(self._accel_robot, pose, alpha_prev, self.config)
        if not math.isfinite(acc) or acc <= 0.0:
            return step  # alpha moves no joint (or a singularity): nothing to plan with
        dv = ACCEL_PLAN_FRACTION * acc * self.dt * self.dt
        hi, lo = math.inf, -math.inf
        jump = ARC_END_JUMP * lim
        if math.isfinite(upper):
            u_step = 0.0
            if bounds is not None and math.isfinite(bounds[1]):
                u_step = upper - bounds[1]
                u_step = min(u_step, 0.0) if abs(u_step) <= jump else 0.0
            hi = u_step + _brake_step(max(upper - alpha_prev, 0.0), dv)
        if math.isfinite(lower):
            l_step = 0.0
            if bounds is not None and math.isfinite(bounds[0]):
                l_step = lower - bounds[0]
                l_step = max(l_step, 0.0) if abs(l_step) <= jump else 0.0
            lo = l_step - _brake_step(max(alpha_prev - lower, 0.0), dv)
        if lo > hi:  # both ends close faster than the elbow can keep from both
            lo = hi = 0.5 * (lo + hi)
        step = min(max(step, lo), hi)
        step = min(max(step, -lim), lim)
        return min(max(step, prev_step - dv), prev_step + dv)

    def _foresee(self, ctx, alpha_prev, alpha_prev2, step, lim, within):
        r"""The first step of the arm-angle motion with the fewest predicted negative
        margins over the next FORESEE_STEPS samples (``plan_acceleration`` only).

        The obstacle elements are predicted from past observations only (causal): from
        FORESEE_MIN_FRAMES frames on by the AR(FORESEE_ORDER) model fitted to the last
        FORESEE_WINDOW frames (:func:`_ar_horizon`: coefficients shared by every
        coordinate, each point at most FORESEE_MAX_SPEED from its last position), before
        that (or where that prediction is not finite) extrapolated from the last three
        frames (:math:`p_h = p + h\,\Delta p + \tfrac12 h^2 \Delta^2 p` at sample
        :math:`h` ahead). The planned ``step`` held for the horizon is kept if none of its
        predicted margins is negative. Otherwise candidate motions are scored: the
        arm-angle acceleration ramps from the last one to each of FORESEE_GAINS times the
        planned acceleration by at most FORESEE_JERK_FRACTION of the jerk the joints allow
        per sample, the step within ``lim``; or, for FORESEE_TARGETS arm angles spread
        over the part of ``within`` reachable at ``lim`` in the horizon (TARGET_INSET
        inside its ends), the step that brakes to a stop there with the planned
        acceleration (:func:`_brake_step`), under the same acceleration and jerk bounds.
        A candidate that leaves ``within`` (the
        joint-limit arc the elbow is in, unwrapped bounds) or an unreachable arm angle
        is out. The key is (negative samples, -worst margin), at the current target
        pose; ties keep ``step``.

        Parameters
        ----------
        ctx : StepContext
        alpha_prev, alpha_prev2 : float
            The filter's last two arm angles, rad.
        step : float
            The planned step (:meth:`_plan_step`), rad.
        lim : float
            The rate-limited step bound, rad.
        within : (float, float)
            Unwrapped bounds of the joint-limit arc, rad (+-inf: none).

        Returns
        -------
        float
            The step, rad.
        """
        segs, prev, prev2 = ctx.segments, self._prev_segs2, self._prev_segs3
        self._prev_segs3 = prev
        prev_step = alpha_prev - alpha_prev2
        last_step, self._last_step = self._last_step, prev_step
        fast = _fastgeom.get_backend("auto")
        frames = self._remember_frame(segs)
        if prev is None or prev.shape != segs.shape or not segs.size:
            return step
        horizon = None
        if frames is not None:
            horizon = _ar_horizon(frames, fast.name == "numba", self.dt, segs.shape)
        if horizon is None:
            vel = segs - prev
            if prev2 is not None and prev2.shape == segs.shape:
                accel = segs - 2.0 * prev + prev2
            else:
                accel = np.zeros_like(segs)
            hs = np.arange(1, FORESEE_STEPS + 1, dtype=float)[:, None, None, None]
            horizon = segs + vel * hs + accel * (0.5 * hs * hs)  # (H, K, 2, 3)
        geom, sv, cfg, flange = self.robot.geometry, self.safety, self.config, ctx.flange
        radius = ctx.radius
        lo_j, hi_j = within
        if fast.name == "numba":  # the same loop compiled (fastgeom_numba.foresee_scores)
            kern = _foresee_kernel()
            rows = np.ascontiguousarray(flange, dtype=np.float64)
            rad = np.zeros(segs.shape[0]) if radius is None else np.asarray(radius, float)
            hz = np.ascontiguousarray(horizon)

            def scores(cands, best=(FORESEE_STEPS + 1, math.inf)):
                # ``best``: the key to beat; rows that cannot beat it stop early (their
                # key is then (H + 1, inf): the same choice as the full scores).
                neg, key = kern(geom, rows, int(cfg), float(alpha_prev), np.asarray(cands),
                                hz, rad, float(sv.r_min), float(sv.r_max), float(lo_j),
                                float(hi_j), int(best[0]), float(best[1]))  # fmt: skip
                return list(zip(neg.tolist(), key.tolist(), strict=True))
        else:
            scores = None

        def score(steps):
            a, neg, worst = alpha_prev, 0, math.inf
            for s, obst in zip(steps, horizon, strict=True):
                a += s
                if not lo_j <= a <= hi_j:
                    return (FORESEE_STEPS + 1, math.inf)
                q, st = fast.ik(geom, flange, a, cfg)
                if st == _k.IKStatus.UNREACHABLE:
                    return (FORESEE_STEPS + 1, math.inf)
                m, _ = fast.margins(geom, q, obst, sv.r_min, sv.r_max, radius)
                neg += m < 0.0
                worst = min(worst, m)
            return (neg, -worst)

        def ramp(target):
            s, a, out = prev_step, a0, []
            for _ in range(FORESEE_STEPS):
                a = min(max(target, a - dj), a + dj)
                s = min(max(s + a, -lim), lim)
                out.append(s)
            return out

        def stop_at(x):
            p, s, a, out = alpha_prev, prev_step, a0, []
            for _ in range(FORESEE_STEPS):
                d = x - p
                want = math.copysign(min(lim, _brake_step(abs(d), dv)), d)
                a = min(max(min(max(want - s, -dv), dv), a - dj), a + dj)
                s = min(max(s + a, -lim), lim)
                p += s
                out.append(s)
            return out

        nominal = [step] * FORESEE_STEPS
        best, best_key = step, (score(nominal) if scores is None else scores([nominal])[0])
        if best_key[0] == 0:
            return step
        # The candidates' bounds, only where the plan is predicted to meet an obstacle
        # (where a bound is not finite and positive no candidate is tried).
        pose = ctx.pose
        acc = _bound(self._accel_robot, pose, alpha_prev, self.config)
        jerk = _bound(self._jerk_robot, pose, alpha_prev, self.config)
        if not (math.isfinite(acc) and acc > 0.0 and math.isfinite(jerk) and jerk > 0.0):
            return step
        dt = self.dt
        dv = ACCEL_PLAN_FRACTION * acc * dt * dt
        dj = FORESEE_JERK_FRACTION * jerk * dt * dt * dt
        a0 = 0.0 if last_step is None else prev_step - last_step
        cands = [ramp(c * dv) for c in FORESEE_GAINS]
        reach = FORESEE_STEPS * lim
        t_lo = max(alpha_prev - reach, lo_j + TARGET_INSET)
        t_hi = min(alpha_prev + reach, hi_j - TARGET_INSET)
        if t_lo <= t_hi:
            targets = np.linspace(t_lo, t_hi, FORESEE_TARGETS)
            if scores is None:
                cands += [stop_at(x) for x in targets.tolist()]
            else:  # the same loop compiled (fastgeom_numba.foresee_stops)
                stops = _predict_kernels()[2](float(alpha_prev), float(prev_step), float(a0),
                                              targets, float(lim), float(dv), float(dj),
                                              FORESEE_STEPS)  # fmt: skip
                cands += stops.tolist()
        keys = [score(c) for c in cands] if scores is None else scores(cands, best_key)
        for steps, key in zip(cands, keys, strict=True):
            if key < best_key:
                best, best_key = steps[0], key
        return best

    def _remember_frame(self, segs):
        """Append the obstacle frame ``segs`` (K, 2, 3) to the predictor's window (a new
        element count starts it again); the filled rows (n, 6 K), oldest first, once
        there are FORESEE_MIN_FRAMES of them, else None."""
        width = segs.size
        buf = self._frames
        if buf is None or buf.shape[1] != width or not width:
            buf = self._frames = np.empty((FORESEE_WINDOW, width))
            self._n_frames = 0
        if not width:
            return None
        buf[:-1] = buf[1:]
        buf[-1] = segs.reshape(-1)
        self._n_frames = n = min(self._n_frames + 1, FORESEE_WINDOW)
        return buf[FORESEE_WINDOW - n :] if n >= FORESEE_MIN_FRAMES else None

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
        """The way out of the feasible set's complement that does not cross a singular
        band of q2 or q6 (or their limits), where the moving pose would drive q1/q3 or
        q5/q7 beyond their speed limits.

        The shortest way (``offset`` to ``start``) if it does not cross one, else the
        other way if that does not; if both do, the shortest way, bounded at the
        band's edge. Returns (offset, start, lower, upper): the signed distance to
        the entry angle, the entry, and bounds on the command (+-inf: none).
        """
        blocked = _singular_band(self._guarded, pose, self.config)
        if blocked.is_empty or blocked.contains(alpha_prev):
            return offset, start, -math.inf, math.inf

        def crosses(off):
            way = (alpha_prev, alpha_prev + off) if off >= 0.0 else (alpha_prev + off, alpha_prev)
            return blocked.intersect(ArcSet([way])).measure > self.arc_tol

        def first(arc_set, sign):
            """Signed distance and angle of ``arc_set``'s first end point from alpha_prev."""
            gap, end = min(
                ((sign * (a - alpha_prev)) % TWO_PI, a) for lo, hi in arc_set.arcs for a in (lo, hi)
            )  # fmt: skip
            return sign * gap, end

        if not crosses(offset):
            return offset, start, -math.inf, math.inf
        other, entry = first(arcs, -1.0 if offset >= 0.0 else 1.0)
        if not crosses(other):
            return other, wrap_angle(entry), -math.inf, math.inf
        edge, _ = first(blocked, 1.0 if offset >= 0.0 else -1.0)
        if offset >= 0.0:
            return offset, start, -math.inf, alpha_prev + edge - self.arc_tol
        return offset, start, alpha_prev + edge + self.arc_tol, math.inf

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
        ahead = self._preview_flanges(preview, ctx.flags)
        if ahead is None:
            return alpha_f
        a = self._viable(ctx.flange, ahead, alpha_prev, alpha_f)
        if a is None or a == alpha_f:
            return alpha_f
        filt.replace_output(a)
        ctx.flags.append("previewed")
        return a

    def _preview_flanges(self, preview, flags):
        """The preview's flange poses at the horizon points (n, 4, 4), or None."""
        try:
            pv = as_float_array(preview, "preview", (4, 4))
            if pv.ndim != 3 or pv.shape[0] < 1:
                raise InputError(f"preview: expected shape (H, 4, 4), got {pv.shape}")
        except InputError:
            if self.strict:
                raise
            flags.append("bad_preview")
            return None
        stride = max(1, round(PREVIEW_STEP / self.dt))
        count = max(1, int(PREVIEW_HORIZON / (stride * self.dt)))
        pts = pv[stride - 1 :: stride][:count]
        if not len(pts):
            return None
        return self.robot._flange(pts), stride * self.dt

    def _viable(self, flange, ahead, alpha_prev, alpha_f):
        """The arm angle nearest ``alpha_f`` (within +-PREVIEW_WIDTH of ``alpha_prev``)
        from which the previewed poses can be followed within the joint speed limits,
        or None (nothing to change, or no such angle).

        Runs only where the elbow's current arm angle comes within PREVIEW_WATCH rad of
        a shoulder or wrist singularity (q2 or q6 near 0) over the preview. A backward
        recursion over a grid of PREVIEW_GRID angles: an angle is viable at a horizon
        point if its joints can reach a viable angle at the next point within the
        speed limits; the command must also be reachable from the last one in ``dt``.
        """
        pts, spacing = ahead
        geom, cfg = self.robot.geometry, self.config
        q_here, st = _grid_ik(geom, pts, np.full(1, alpha_prev), cfg)
        ok = st[:, 0] != _k.IKStatus.UNREACHABLE
        if not ok.any() or np.min(np.abs(q_here[ok, 0][:, [1, 5]])) >= PREVIEW_WATCH:
            return None
        alphas = alpha_prev + np.linspace(-PREVIEW_WIDTH, PREVIEW_WIDTH, PREVIEW_GRID)
        poses = np.concatenate([np.asarray(flange, dtype=float)[None], pts])
        qg, sg = _grid_ik(geom, poses, alphas, cfg)
        valid = sg != _k.IKStatus.UNREACHABLE
        qg = np.where(valid[..., None], qg, 0.0)
        step_lim = self.robot.max_speed * spacing
        first_lim = self.robot.max_speed * self.dt
        cand = _viable_first(qg, valid, step_lim, np.asarray(self.last_q, float), first_lim)
        if not cand.any():
            return None
        here = np.abs(alphas - alpha_f)
        i = int(np.argmin(np.where(cand, here, np.inf)))
        # Keep the request when it is itself viable (between grid angles).
        j = int(np.argmin(here))
        if cand[j] and here[j] <= 0.5 * (alphas[1] - alphas[0]):
            return None
        return float(alphas[i])


def _singular_band(robot, pose, config) -> ArcSet:
    """Where q2 or q6 leaves its limits (the closure of the complement of both joints'
    limit arcs at ``pose``), compiled where it can be (``fastarcs.singular_band``: the
    same operations as the ArcSet expression here, one call)."""
    from .._kernels import load

    fa = load("fastarcs")
    if fa is not None:
        flange = np.ascontiguousarray(robot._flange(pose), dtype=np.float64)
        status, iv, n = fa.singular_band(robot.geometry, flange, config, *_limits(robot, 0.0))
        if status != _k.IKStatus.UNREACHABLE:
            return ArcSet._from_canonical(iv[:n].copy())
    lim = joint_limit_arcs_by_joint(robot, pose, config, 0.0)  # (raises where unreachable)
    return lim[1].intersect(lim[5]).complement()


def _grid_ik(geom, flanges, alphas, config):
    """The IK of every flange pose (n, 4, 4) at every arm angle (m,): q (n, m, 7), rad,
    and status (n, m); the compiled core when numba is there (the plain-float core's
    bits, tests/test_kernels.py), else the vectorized numpy one."""
    from .._kernels import load

    kern = load("fastik")
    n, m = flanges.shape[0], alphas.shape[0]
    if kern is None:
        return _k.ik_vectorized(geom, flanges[:, None], alphas[None, :], np.full(1, config))
    q = np.empty((n * m, 7))
    status = np.empty(n * m, dtype=np.int8)
    # One compiled signature (as ik_vectorized): C-contiguous, writeable float64 poses,
    # also for a caller's read-only preview.
    flat = np.require(flanges.reshape(n, 16), np.float64, ("C", "W"))
    kern.ik_batch(
        geom, flat,
        np.repeat(np.arange(n, dtype=np.int64), m), np.tile(np.asarray(alphas, dtype=float), n),
        np.full(n * m, config, dtype=np.int64), q, status,
    )  # fmt: skip
    return q.reshape(n, m, 7), status.reshape(n, m)


def _viable_first_numpy(qg, valid, step_lim, q_last, first_lim):
    """Reference of :func:`elbowroom._kernels.fastdp.viable_first` (same result)."""
    viable = valid[-1]
    for h in range(len(qg) - 2, -1, -1):
        d = np.abs(wrap_angle(qg[h + 1][None, :, :] - qg[h][:, None, :]))
        reach = np.all(d <= step_lim, axis=2) & viable[None, :]
        viable = valid[h] & reach.any(axis=1)
    first = np.all(np.abs(wrap_angle(qg[0] - q_last)) <= first_lim, axis=1)
    return viable & first


def _viable_first(qg, valid, step_lim, q_last, first_lim):
    """The preview check, compiled when numba is installed."""
    from .._kernels import load, warn_fallback

    kern = load("fastdp")
    if kern is None:
        warn_fallback("the exact method's preview")
        return _viable_first_numpy(qg, valid, step_lim, q_last, first_lim)
    c = np.ascontiguousarray
    return kern.viable_first(c(qg), c(valid), c(step_lim), c(q_last), c(first_lim, dtype=float))


def _bound(scaled, pose, alpha, config) -> float:
    """``alpha_rate_bound`` of a (robot, scale) of :func:`_limits_as_speed`, times scale."""
    robot, scale = scaled
    return scale * alpha_rate_bound(robot, pose, alpha, config)


def _component_bounds(arcs, alpha):
    """The arc of ``arcs`` containing ``alpha`` as bounds on the unwrapped angle near
    ``alpha`` (lower, upper); (-inf, inf) where ``alpha`` is outside or the arc is full."""
    comp = arcs.component(alpha) if arcs.contains(alpha) else None
    if comp is None or comp[1] - comp[0] >= TWO_PI:
        return -math.inf, math.inf
    lo, hi = comp
    x = lo + (alpha - lo) % TWO_PI
    return alpha + (lo - x), alpha + (hi - x)


def _ar_fit_numpy(frames, order, ridge, still):
    """Reference of :func:`elbowroom._kernels.fastgeom_numba.foresee_fit`: the AR
    coefficients (order,) shared by the de-meaned coordinates of ``frames`` (n, N)."""
    y = frames - frames.mean(axis=0)
    n = y.shape[0]
    lags = np.stack([y[order - 1 - i : n - 1 - i] for i in range(order)])  # (p, n-p, N)
    a = lags.reshape(order, -1)
    g = a @ a.T
    diag = float(np.trace(g))
    if not diag > a.size * still * still:
        return np.zeros(order)
    g[np.diag_indices(order)] += ridge * diag / order
    try:
        low = np.linalg.cholesky(g)
    except np.linalg.LinAlgError:
        return np.zeros(order)
    z = np.linalg.solve(low, a @ y[order:].reshape(-1))
    return np.linalg.solve(low.T, z)


def _ar_predict_numpy(frames, coef, n_ahead, max_step):
    """Reference of :func:`elbowroom._kernels.fastgeom_numba.foresee_predict`: the next
    ``n_ahead`` rows (n_ahead, N) of ``frames`` (n, N), each point within ``max_step`` * h
    of its last position."""
    mu = frames.mean(axis=0)
    p = coef.size
    buf = list(frames[-p:] - mu)
    out = np.empty((n_ahead, frames.shape[1]))
    for h in range(n_ahead):
        nxt = sum(c * buf[-1 - i] for i, c in enumerate(coef.tolist()))
        buf.append(nxt)
        out[h] = nxt + mu
    last = frames[-1].reshape(-1, 3)
    disp = out.reshape(n_ahead, -1, 3) - last
    norm = np.linalg.norm(disp, axis=2, keepdims=True)
    cap = max_step * np.arange(1, n_ahead + 1, dtype=float)[:, None, None]
    scale = np.where(norm > cap, cap / np.where(norm > cap, norm, 1.0), 1.0)
    return (last + disp * scale).reshape(n_ahead, -1)


def _ar_horizon(frames, compiled, dt, shape):
    """The foresight's predicted obstacle frames (FORESEE_STEPS, *shape) from the window
    ``frames`` (n, 6 K) (:data:`FORESEE_ORDER`), or None where the prediction is not
    finite. ``compiled``: the numba kernels, else their numpy references."""
    order = min(FORESEE_ORDER, frames.shape[0] - FORESEE_MIN_FRAMES // 2)
    step = FORESEE_MAX_SPEED * dt
    kern = _predict_kernels() if compiled else None
    fit = frames
    cols = _fit_columns(frames.shape[1] // 3)
    if cols is not None:  # the coefficients are shared: a few points fit them
        fit = frames[:, cols]
    if kern is not None:
        coef = kern[0](fit, order, FORESEE_RIDGE, FORESEE_STILL)
    else:
        coef = _ar_fit_numpy(fit, order, FORESEE_RIDGE, FORESEE_STILL)
    if kern is not None:
        out = kern[1](frames, coef, FORESEE_STEPS, step)
    else:
        out = _ar_predict_numpy(frames, coef, FORESEE_STEPS, step)
    if not math.isfinite(float(out.sum())):  # (a sum is finite only if every term is)
        return None
    return out.reshape((FORESEE_STEPS, *shape))


@functools.cache
def _fit_columns(points: int):
    """The coordinates (int array) of the FORESEE_FIT_POINTS end points spread over
    ``points`` that the predictor's fit uses, or None where it uses them all."""
    if points <= FORESEE_FIT_POINTS:
        return None
    pick = np.linspace(0, points - 1, FORESEE_FIT_POINTS).round().astype(np.int64)
    return (3 * pick[:, None] + np.arange(3)).ravel()


@functools.cache
def _predict_kernels():
    """The compiled predictor and stop candidates of :meth:`ExactMethod._foresee` (numba
    backend only)."""
    from .._kernels import load

    mod = load("fastgeom_numba", "numba", "backend")
    return mod.foresee_fit, mod.foresee_predict, mod.foresee_stops


def warm_foresight() -> None:
    """Compile (or load) the foresight's predictor and stop candidates with the argument
    types :meth:`ExactMethod._foresee` passes (numba backend only; a no-op otherwise).
    The warm-up's synthetic run changes its element count too often for the predictor's
    window to fill, so :func:`~elbowroom.control.warmup.warm_up` calls this."""
    if _fastgeom.get_backend("auto").name != "numba":
        return
    n = FORESEE_WINDOW
    t = np.arange(n, dtype=float)[:, None]
    # One segment (the fit takes every point) and four (the fit takes FORESEE_FIT_POINTS
    # of them: a fancy-indexed copy, another array layout for numba).
    for k in (1, 4):
        frames = np.sin(0.1 * t + np.arange(6.0 * k)) * 0.2  # k segments moving: (n, 6 k)
        _ar_horizon(frames, True, 0.05, (k, 2, 3))
    targets = np.linspace(-0.1, 0.1, FORESEE_TARGETS)
    _predict_kernels()[2](0.0, 0.01, 0.0, targets, 0.02, 1e-3, 1e-4, FORESEE_STEPS)


@functools.cache
def _foresee_kernel():
    """The compiled scoring loop of :meth:`ExactMethod._foresee` (numba backend only)."""
    from .._kernels import load

    return load("fastgeom_numba", "numba", "backend").foresee_scores


def _brake_step(distance: float, dv: float) -> float:
    """The largest step from which steps shrinking by ``dv`` each stop within
    ``distance`` (both >= 0, rad): s + (s - dv) + ... ~ s^2 / (2 dv) + s / 2."""
    return dv * (math.sqrt(2.0 * distance / dv + 0.25) - 0.5)


def _limits_as_speed(robot: Robot, limits) -> tuple[Robot, float]:
    """The robot with ``limits`` (shape (7,), e.g. its acceleration limits) as speed
    limits, divided by a scale that fits them into the speed range Robot accepts:
    ``scale * alpha_rate_bound(robot, ...)`` is the arm-angle acceleration (or jerk)
    those joint limits allow. Returns (robot, scale)."""
    limits = np.asarray(limits, dtype=float)
    scale = max(1.0, float(np.max(limits)) / MAX_JOINT_SPEED)
    speed = np.maximum(limits / scale, MIN_JOINT_SPEED)
    return Robot(robot.name, robot.d_bs, robot.d_se, robot.d_ew, robot.d_wf, robot.lower,
                 robot.upper, speed, robot.tool, robot.max_acceleration,
                 robot.max_jerk, robot.payload), scale  # fmt: skip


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
