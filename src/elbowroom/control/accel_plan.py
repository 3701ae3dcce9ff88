r"""The exact method's acceleration plan (the hardware stage on): the arm-angle
acceleration and jerk that the joint limits allow, the brake step, and the planned step
(:func:`plan_step`, which :meth:`ExactMethod._plan_step
<elbowroom.control.exact.ExactMethod._plan_step>` calls); the foresight
(:mod:`~elbowroom.control.foresight`) bounds its candidates with the same.

The joint acceleration (jerk) limits bound the arm angle's as the speed limits bound its
rate: :math:`\min_j a_{max,j} / |\partial q_j/\partial\alpha|` at the pose
(:func:`~elbowroom.safety.feasible.alpha_rate_bound` of a robot with those limits as its
speeds, :func:`_limits_as_speed`, times their scale: :func:`_bound`). Steps that shrink
by :math:`\delta` each sample stop within :math:`D` from at most
:math:`b(D) = \delta\left(\sqrt{2D/\delta + 1/4} - 1/2\right)` (:func:`_brake_step`).
"""

from __future__ import annotations

import math

import numpy as np

from ..kinematics.robot import MAX_JOINT_SPEED, MIN_JOINT_SPEED, Robot
from ..safety.feasible import alpha_rate_bound

__all__ = ["ACCEL_PLAN_FRACTION", "ARC_END_JUMP", "plan_step"]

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


def _bound(scaled, pose, alpha, config) -> float:
    """``alpha_rate_bound`` of a (robot, scale) of :func:`_limits_as_speed`, times scale."""
    robot, scale = scaled
    return scale * alpha_rate_bound(robot, pose, alpha, config)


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


def plan_step(accel_robot, config, dt, bounds, pose, alpha_prev, alpha_prev2, step, lower,
              upper, lim, acc=None) -> float:  # fmt: skip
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

    ``accel_robot`` is the (robot, scale) of the acceleration limits
    (:func:`_limits_as_speed`), ``bounds`` the last step's (lower, upper) or None, ``acc``
    the arm-angle acceleration bound at ``alpha_prev`` if computed (else computed here).
    """
    prev_step = alpha_prev - alpha_prev2
    if acc is None:  # (else computed with the step's sets: ExactMethod._sets)
        acc = _bound(accel_robot, pose, alpha_prev, config)
    if not math.isfinite(acc) or acc <= 0.0:
        return step  # alpha moves no joint (or a singularity): nothing to plan with
    dv = ACCEL_PLAN_FRACTION * acc * dt * dt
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
