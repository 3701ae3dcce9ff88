r"""The arm-angle acceleration and jerk that the joint limits allow, and the brake step:
what the exact method's acceleration plan (:meth:`ExactMethod._plan_step
<elbowroom.control.exact.ExactMethod._plan_step>`) and its foresight
(:mod:`~elbowroom.control.foresight`) bound their steps with (the hardware stage on).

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

__all__ = ["ACCEL_PLAN_FRACTION"]

#: With the hardware stage (``plan_acceleration``): share of the arm-angle acceleration
#: the joint acceleration limits allow at the current pose
#: (:math:`\min_j a_{max,j} / |\partial q_j/\partial\alpha|`) that the exact method plans
#: its braking and its escapes with; the rest is the pose's own joint acceleration and
#: the acceleration guard's (control/accel_guard.py, ACCEL_FRACTION 0.8) rounding.
#: Measured, exact with preview and the stage, scenarios 0-99 of the evaluation (seed
#: 0), share of negative margins: 0.4: 10.06 %, 0.5: 9.80 %, 0.65: 10.41 % (without the
#: plan 10.48 %, without the stage 8.15 %; differences below ~0.3 pp are noise there).
ACCEL_PLAN_FRACTION = 0.5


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
