r"""Peak joint speed, acceleration and jerk of a sampled joint trajectory against the
robot's limits, by finite differences (:func:`limit_excess`): the check of the
jerk-limited stage (:class:`~elbowroom.control.hardware.HardwareStage`) and of any
executed trajectory."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._checks import joint_trajectory, positive_scalar
from ..errors import InputError
from ..kinematics.robot import Robot

__all__ = ["LimitExcess", "limit_excess"]


@dataclass(frozen=True)
class LimitExcess:
    """Peak joint speed, acceleration and jerk of a trajectory as fractions of the limits.

    Attributes
    ----------
    speed, acceleration, jerk : arrays, shape (7,)
        max over samples of ``|finite difference| / limit`` per joint (1.0: at
        the limit; above 1: beyond it).
    """

    speed: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    @property
    def worst(self) -> float:
        """The largest fraction of any joint and any of the three limits."""
        return float(max(self.speed.max(), self.acceleration.max(), self.jerk.max()))


def limit_excess(q, dt: float, robot: Robot) -> LimitExcess:
    r"""Check a sampled joint trajectory against the robot's speed, acceleration, jerk limits.

    Backward finite differences of the samples :math:`q_n` (sample time :math:`\Delta t`):

    .. math::

        \dot q_n = \frac{q_n - q_{n-1}}{\Delta t},\quad
        \ddot q_n = \frac{q_n - 2 q_{n-1} + q_{n-2}}{\Delta t^2},\quad
        \dddot q_n = \frac{q_n - 3 q_{n-1} + 3 q_{n-2} - q_{n-3}}{\Delta t^3}.

    For samples of a continuous trajectory these are weighted means of the
    velocity, acceleration and jerk over the last one, two and three sample
    intervals (B-spline kernels of integral 1), so a trajectory within its limits
    scores at most 1.

    Parameters
    ----------
    q : array, shape (N, 7)
        Joint positions, rad, N >= 4.
    dt : float
        Sample time, s.
    robot : Robot

    Returns
    -------
    LimitExcess

    Examples
    --------
    >>> from elbowroom import Robot
    >>> robot = Robot.iiwa7()
    >>> t = np.arange(100)[:, None] * 0.01
    >>> q = 0.5 * robot.max_speed * t  # constant speed, half the limit
    >>> ex = limit_excess(q, 0.01, robot)
    >>> round(float(ex.speed.max()), 6), round(float(ex.acceleration.max()), 6)
    (0.5, 0.0)
    """
    if not isinstance(robot, Robot):
        raise InputError(f"robot: expected a Robot, got {type(robot).__name__}")
    q = joint_trajectory(q, "q", 4)
    dt = positive_scalar(dt, "dt")
    d1 = np.diff(q, axis=0)
    d2 = np.diff(d1, axis=0)
    d3 = np.diff(d2, axis=0)
    return LimitExcess(
        np.abs(d1).max(axis=0) / (dt * robot.max_speed),
        np.abs(d2).max(axis=0) / (dt * dt * robot.max_acceleration),
        np.abs(d3).max(axis=0) / (math.pow(dt, 3) * robot.max_jerk),
    )
