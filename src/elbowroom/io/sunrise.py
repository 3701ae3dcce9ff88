r"""Arm angle and configuration to and from KUKA Sunrise's LBR redundancy information.

KUKA Sunrise describes the redundancy of an LBR Cartesian target by
``LBRE1Redundancy(E1, status, turn)`` (``com.kuka.roboticsAPI.deviceModel``). This
module converts between that triple and elbowroom's (arm angle, configuration), using
:meth:`Robot.ik <elbowroom.Robot.ik>`, :meth:`Robot.arm_angle <elbowroom.Robot.arm_angle>`
and :meth:`Robot.config <elbowroom.Robot.config>`.

Definitions used, with where each comes from
--------------------------------------------
E1
    The angle of joint A3, rad. Quoted publicly for the LBR (docs/ssm/sources.md).
    iiwa_stack's ``iiwa_msgs/RedundancyInformation.msg`` says "Specifies Angle of the
    elbow joint"; of the joints near the elbow only A3 is redundant (A4 is fixed by the
    pose: the shoulder-wrist distance), so a redundancy parameter can only be A3.
    **Not verified** against KUKA's Sunrise.OS manual (not public). E1 is not the arm
    angle: for one pose and configuration the map arm angle -> A3 is smooth but not
    linear.
Status (3 bits)
    From iiwa_stack's ``RedundancyInformation.msg`` (IFL-CAMP/iiwa_stack, which
    paraphrases the Sunrise handbook):

    - bit 0: 1 "the robot is working above its head" (overhead area), 0 "ground area".
      The KSS expert-programming manual (quoted in robot-forum.com thread 7173) defines
      the overhead area as a negative x of the wrist root point in the A1 coordinate
      system (the base frame rotated by A1). We use that definition with the wrist
      centre :math:`P_w` (A5, A6 and A7 meet there):
      ``bit0 = (cos q1 * P_w.x + sin q1 * P_w.y) < 0``. That Sunrise uses the KSS
      definition for the LBR is **inferred, not verified**.
    - bit 1: 1 if A4 < 0, 0 if A4 >= 0.
    - bit 2: 1 if A6 <= 0, 0 if A6 > 0 (note ``<=``: elbowroom's configuration bit is
      ``q6 < 0``; the two differ only at q6 = 0, the wrist singularity).

    Bit 0 is not the sign of A2 that elbowroom's configuration uses: both tell the two
    shoulder solutions apart (they map one to one for a given pose and E1), but a
    posture with q2 > 0 can be in the overhead area. :func:`to_sunrise` computes the
    bits from the joints, so no such assumption enters.
Turn (7 bits)
    KSS's definition: bit i is 1 if axis A(i+1) < 0, else 0. iiwa_stack notes that
    "according to Sunrise handbook this is not used for the iiwa" (every LBR joint range
    is below +-180 deg, so an angle is determined without it). Written by
    :func:`to_sunrise` for completeness; :func:`from_sunrise` checks it when given.

A weak consistency check: a public Sunrise application (found by code search) builds
``new LBRE1Redundancy(Math.toRadians(0.09), 2, 24)``: status 2 (A4 < 0) and turn 24
(bits 3 and 4: A4 < 0, A5 < 0) agree on the sign of A4 under these definitions; the
posture it was taught in is unknown. Check the polarities on your controller before
exchanging numbers with it (e.g. teach a frame and read
``frame.getRedundancyInformation()``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .. import Robot  # the public name: the same in every layout
from .._checks import as_float_array, finite_scalar
from ..errors import ElbowroomError, InputError, UnreachableError

__all__ = [
    "FromSunrise",
    "SunriseRedundancy",
    "from_sunrise",
    "status_bits",
    "to_sunrise",
    "turn_bits",
]

#: Arm-angle grid on which E1 = q3(alpha) is bracketed (0.25 deg): q3(alpha) is smooth
#: away from singular poses, where it can turn by pi within a few degrees of alpha.
GRID_POINTS = 1440
#: Root tolerance of the arm angle, rad (the q3 error is of the same order).
ALPHA_TOL = 1e-13
#: A bracket whose q3 change exceeds this (rad) is a 2 pi wrap of q3, not a root.
WRAP_JUMP = np.pi


@dataclass(frozen=True)
class SunriseRedundancy:
    """The LBR's redundancy information.

    Attributes
    ----------
    e1 : float
        Angle of A3, rad (Sunrise's Java API takes radians).
    status : int
        0..7 (bits above).
    turn : int
        0..127 (bits above).
    """

    e1: float
    status: int
    turn: int


def _wrap(x):
    return (np.asarray(x) + np.pi) % (2.0 * np.pi) - np.pi


def status_bits(robot: Robot, q) -> np.ndarray | int:
    """Sunrise ``status`` of joint vectors q (..., 7), rad (module docstring)."""
    q = as_float_array(q, "q", (7,))
    pw = robot.key_points(q)[..., 2, :]
    x_a1 = np.cos(q[..., 0]) * pw[..., 0] + np.sin(q[..., 0]) * pw[..., 1]
    out = (x_a1 < 0.0).astype(np.int64) + 2 * (q[..., 3] < 0.0) + 4 * (q[..., 5] <= 0.0)
    return int(out) if out.ndim == 0 else out


def turn_bits(q) -> np.ndarray | int:
    """KSS ``turn`` of joint vectors q (..., 7): bit i set where A(i+1) < 0."""
    q = as_float_array(q, "q", (7,))
    out = ((q < 0.0).astype(np.int64) << np.arange(7)).sum(axis=-1)
    return int(out) if out.ndim == 0 else out


def to_sunrise(robot: Robot, q) -> SunriseRedundancy:
    """Redundancy information of one joint vector q (7,), rad."""
    q = as_float_array(q, "q", (7,))
    if q.shape != (7,):
        raise InputError(f"q: expected shape (7,), got {q.shape}")
    return SunriseRedundancy(float(q[2]), status_bits(robot, q), turn_bits(q))


@dataclass(frozen=True)
class FromSunrise:
    """Arm angle and configuration of a pose with given redundancy information.

    Attributes
    ----------
    arm_angle : float, rad
    config : int, elbowroom's configuration 0..7
    q : array, shape (7,), rad
    """

    arm_angle: float
    config: int
    q: np.ndarray


def from_sunrise(robot: Robot, pose, redundancy: SunriseRedundancy, *, check_turn=True):
    """(arm angle, configuration) reaching ``pose`` with the given E1 and status.

    For a pose, E1 and the three status bits fix one joint vector (the status bits
    choose the sign of A4, of A6 and one of the two shoulder solutions for the A3 the
    E1 sets). It is found by bracketing ``q3(alpha) = E1`` on a grid of arm angles for
    each of the 8 configurations (:meth:`Robot.ik`, batched) and refining each root
    with Brent's method; the root whose status (and turn, with ``check_turn``) matches
    is returned.

    Parameters
    ----------
    robot : Robot
    pose : array, shape (4, 4), flange (or TCP) in the base frame
    redundancy : SunriseRedundancy
    check_turn : bool
        Also require the turn bits to match.

    Returns
    -------
    FromSunrise

    Raises
    ------
    UnreachableError
        No joint vector reaches the pose with this E1 and status (A3 cannot take the
        value E1 at this pose, or not on that branch).
    """
    if not isinstance(redundancy, SunriseRedundancy):
        raise InputError(
            f"redundancy: expected a SunriseRedundancy, got {type(redundancy).__name__}"
        )
    e1 = finite_scalar(redundancy.e1, "redundancy.e1")
    if not (isinstance(redundancy.status, int | np.integer) and 0 <= redundancy.status <= 7):
        raise InputError(f"redundancy.status: expected an integer 0..7, got {redundancy.status}")
    if not (isinstance(redundancy.turn, int | np.integer) and 0 <= redundancy.turn <= 127):
        raise InputError(f"redundancy.turn: expected an integer 0..127, got {redundancy.turn}")
    pose = np.asarray(pose, dtype=float)
    if pose.shape != (4, 4):
        raise InputError(f"pose: expected shape (4, 4), got {pose.shape}")
    grid = np.linspace(-np.pi, np.pi, GRID_POINTS + 1)
    found = []
    for cfg in range(8):
        sol = robot.ik(np.broadcast_to(pose, (grid.size, 4, 4)), grid, cfg)
        ok = sol.status == 0
        f = _wrap(sol.q[:, 2] - e1)

        def g(a, cfg=cfg):
            return float(_wrap(robot.ik(pose, a, cfg).q[2] - e1))

        for i in np.nonzero(ok[:-1] & ok[1:] & (np.sign(f[:-1]) != np.sign(f[1:])))[0]:
            if abs(f[i + 1] - f[i]) > WRAP_JUMP:
                continue
            try:
                a = grid[i] if f[i] == 0.0 else brentq(g, grid[i], grid[i + 1], xtol=ALPHA_TOL)
            except (ElbowroomError, ValueError):
                continue
            q = robot.ik(pose, a, cfg).q
            if status_bits(robot, q) != redundancy.status:
                continue
            if check_turn and turn_bits(q) != redundancy.turn:
                continue
            found.append((float(_wrap(a)), cfg, q))
    if not found:
        raise UnreachableError(
            f"redundancy: no joint vector reaches the pose with E1 = {e1:.6g} rad and"
            f" status {redundancy.status}"
        )
    # Roots found twice (on a grid point shared by two brackets) are the same posture.
    best = min(found, key=lambda r: abs(_wrap(r[2][2] - e1)))
    return FromSunrise(best[0], best[1], best[2])
