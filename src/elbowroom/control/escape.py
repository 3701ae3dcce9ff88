"""The exact method's escape: the way out of the feasible set's complement (an obstacle
moved onto the elbow) that does not cross a singular band of q2 or q6.

:meth:`ExactMethod.step <elbowroom.control.exact.ExactMethod.step>` leaves by the shortest
way to the nearest feasible arm angle; where that way crosses the band where q2 or q6
leaves its limits tightened away from 0 (:func:`_singular_band`: the closure of the
complement of both joints' limit arcs), the moving pose would drive q1/q3 or q5/q7
beyond their speed limits, and :func:`escape_way` takes the other way, or, if that
crosses one too, the shortest way up to the band's edge.
"""

from __future__ import annotations

import math

import numpy as np

from ..kinematics import closed_form as _k
from ..safety.arcs import TWO_PI, ArcSet, wrap_angle
from ..safety.feasible import _limits, joint_limit_arcs_by_joint

__all__ = ["escape_way"]


def escape_way(robot, config, arc_tol, pose, arcs, alpha_prev, offset, start):
    """The way out of the feasible set's complement that does not cross a singular
    band of q2 or q6 (or their limits), where the moving pose would drive q1/q3 or
    q5/q7 beyond their speed limits.

    The shortest way (``offset`` to ``start``) if it does not cross one, else the
    other way if that does not; if both do, the shortest way, bounded at the
    band's edge. Returns (offset, start, lower, upper): the signed distance to
    the entry angle, the entry, and bounds on the command (+-inf: none). ``robot`` is
    the method's robot with its limits tightened away from the singularities, ``arc_tol``
    (rad) the width of a crossing that counts and the distance kept from a band's edge.
    """
    blocked = _singular_band(robot, pose, config)
    if blocked.is_empty or blocked.contains(alpha_prev):
        return offset, start, -math.inf, math.inf

    def crosses(off):
        way = (alpha_prev, alpha_prev + off) if off >= 0.0 else (alpha_prev + off, alpha_prev)
        return blocked.intersect(ArcSet([way])).measure > arc_tol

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
        return offset, start, -math.inf, alpha_prev + edge - arc_tol
    return offset, start, alpha_prev + edge + arc_tol, math.inf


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
