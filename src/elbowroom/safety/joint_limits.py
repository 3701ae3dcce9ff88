r"""Joint-limit arm-angle sets in closed form, and the arm-angle rate bound.

Size: about 460 lines: the joint sinusoids (:class:`JointSinusoids`), the exact
joint-limit arcs built from them and the speed-derived rate bound, which uses the
same sinusoids' derivatives. The clearance arcs are in
:mod:`~elbowroom.safety.clearance`, their combination in
:mod:`~elbowroom.safety.feasible`.

Joint angles as functions of the arm angle
------------------------------------------
Only the elbow moves with :math:`\alpha`: :math:`P_e(\alpha) = P_s + \mathrm{Rot}(u,
\alpha)(P_e(0) - P_s)` with :math:`P_s, P_w` fixed on the axis :math:`u`. The
shoulder frame :math:`R_3 = R_2 R_z(q_3)` has :math:`R_3 e_z = d_1` (upper-arm
direction) and :math:`R_3 [-\sin q_4, 0, \cos q_4]^T = d_2` (forearm direction),
with :math:`q_4` fixed by the pose. For :math:`\sin q_4 \ne 0` these two
non-parallel vectors determine :math:`R_3`; both rotate rigidly,
:math:`d_i(\alpha) = \mathrm{Rot}(u, \alpha) d_i(0)`, hence

.. math::

    R_3(\alpha) = \mathrm{Rot}(u, \alpha)\, R_3(0)
               = A \sin\alpha + B \cos\alpha + C,\qquad
    A = [u]_\times R_3(0),\ B = -[u]_\times^2 R_3(0),\ C = (I + [u]_\times^2) R_3(0)

(Rodrigues, :math:`\mathrm{Rot} = I + \sin\alpha [u]_\times + (1 - \cos\alpha)
[u]_\times^2`; Shimizu 2008). :math:`R_3` depends on the configuration only through
the elbow sign :math:`g_4` (through :math:`q_4`): the shoulder and wrist signs
only choose how :math:`R_3` and :math:`M` split into joint angles. Likewise
:math:`R_4 = R_3 R_y(-q_4)` and the wrist matrix
:math:`M = R_4^T R = R_4(0)^T \mathrm{Rot}(u, \alpha)^T R` are affine in
:math:`(\sin\alpha, \cos\alpha)`. From :math:`R_3 = R_z(q_1) R_y(q_2) R_z(q_3)` and
:math:`M = R_z(q_5) R_y(q_6) R_z(q_7)`:

.. math::

    \cos q_2 = R_{3,22},\ q_1 = \mathrm{atan2}(g_2 R_{3,12}, g_2 R_{3,02}),\
    q_3 = \mathrm{atan2}(g_2 R_{3,21}, -g_2 R_{3,20}),

and the same for :math:`q_6, q_5, q_7` from :math:`M` with :math:`g_6`. Each entry
is a sinusoid :math:`f(\alpha) = a \sin\alpha + b \cos\alpha + c = \rho\cos(\alpha
- \varphi) + c`, whose superlevel set :math:`\{f \ge t\}` is the single arc
:math:`|\alpha - \varphi| \le \arccos((t - c)/\rho)` (empty or full when the
argument leaves [-1, 1]; tangent roots give a single point). A limit
:math:`lo \le q_2 \le hi` is a band on :math:`\cos q_2`; a limit on an
:math:`\mathrm{atan2}(Y, X)` joint is the intersection (range at most pi) or union
(range above pi) of the two half-planes :math:`-\sin(lo) X + \cos(lo) Y \ge 0` and
:math:`\sin(hi) X - \cos(hi) Y \ge 0`, each a sinusoid inequality. So the
joint-limit set is exact, with no sampling.


Backends
--------
Every function takes ``backend`` (:mod:`elbowroom.safety.feasible`, "Backends"):
``"numpy"`` runs this module's reference code, ``"numba"`` the same computation
compiled (:mod:`elbowroom._kernels.fastarcs`), ``"auto"`` numba when it imports.

References
----------
.. [1] Shimizu, M. et al. (2008). Analytical inverse kinematic computation for
   7-DOF redundant manipulators with joint limits. IEEE Trans. Robotics 24(5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._checks import positive_scalar
from ..errors import InputError, UnreachableError
from ..kinematics import closed_form as _k
from ._backend import _arcset, _check_robot_pose, _fast_flange, _kernels, _unreachable
from .arcs import TWO_PI, ArcSet

__all__ = [
    "JointSinusoids",
    "alpha_rate_bound",
    "clearance_within_joint_limits",
    "joint_limit_arcs",
    "joint_limit_arcs_by_joint",
    "joint_sinusoids",
]


@dataclass(frozen=True)
class JointSinusoids:
    r"""The joint angles of one pose and configuration as closed-form functions of alpha.

    Attributes
    ----------
    shoulder : ndarray, shape (3, 3, 3)
        ``[A, B, C]`` with :math:`R_3(\alpha) = A\sin\alpha + B\cos\alpha + C`.
    wrist : ndarray, shape (3, 3, 3)
        The same for :math:`M(\alpha) = R_4^T R`.
    q4 : float
        Elbow joint, rad (independent of alpha).
    signs : tuple of int
        (g2, g4, g6) of the configuration.
    elbow_singular : bool
        The IK's ELBOW_SINGULAR status (``sin q4 < SINGULAR_TOL``), where the IK
        snaps the elbow exactly straight (or folded) with q3 = 0: alpha moves no
        joint (A = B = 0 for both matrices).
    """

    shoulder: np.ndarray
    wrist: np.ndarray
    q4: float
    signs: tuple[int, int, int]
    elbow_singular: bool

    def matrices(self, alpha):
        """R3 and M at alpha (...), shapes (..., 3, 3), and their alpha-derivatives."""
        a = np.asarray(alpha, dtype=float)[..., None, None]
        s, c = np.sin(a), np.cos(a)
        sh, wr = self.shoulder, self.wrist
        r3 = sh[0] * s + sh[1] * c + sh[2]
        m = wr[0] * s + wr[1] * c + wr[2]
        return r3, m, sh[0] * c - sh[1] * s, wr[0] * c - wr[1] * s

    def joints(self, alpha) -> np.ndarray:
        """Joint angles q (..., 7), rad, at arm angles alpha (...).

        Equal to :meth:`Robot.ik`, including its split q1 = 0 (q5 = 0) exactly at a
        shoulder (wrist) singularity with q2 = 0 (q6 = 0).
        """
        r3, m, _, _ = self.matrices(alpha)
        g2, _, g6 = self.signs
        s2 = np.hypot(r3[..., 0, 2], r3[..., 1, 2])
        s6 = np.hypot(m[..., 0, 2], m[..., 1, 2])
        q2 = g2 * np.arctan2(s2, r3[..., 2, 2])
        q6 = g6 * np.arctan2(s6, m[..., 2, 2])
        # Exactly singular (axes 1 and 3, or 5 and 7, aligned): the IK's split, q1 = 0
        # (q5 = 0) and the whole rotation about z in q3 (q7), for q2 = 0 (q6 = 0).
        q1 = np.where(s2 == 0.0, 0.0, np.arctan2(g2 * r3[..., 1, 2], g2 * r3[..., 0, 2]))
        q3 = np.where(
            s2 == 0.0,
            np.arctan2(r3[..., 1, 0], r3[..., 0, 0]),
            np.arctan2(g2 * r3[..., 2, 1], -g2 * r3[..., 2, 0]),
        )
        q5 = np.where(s6 == 0.0, 0.0, np.arctan2(g6 * m[..., 1, 2], g6 * m[..., 0, 2]))
        q7 = np.where(
            s6 == 0.0,
            np.arctan2(m[..., 1, 0], m[..., 0, 0]),
            np.arctan2(g6 * m[..., 2, 1], -g6 * m[..., 2, 0]),
        )
        q4 = np.full(q1.shape, self.q4)
        return np.stack([q1, q2, q3, q4, q5, q6, q7], axis=-1)

    def joint_rates(self, alpha) -> np.ndarray:
        r"""dq/dalpha (..., 7) at arm angles alpha (...), exact (closed form).

        :math:`(\mathrm{atan2}(Y, X))' = (X Y' - Y X')/(X^2 + Y^2)` and
        :math:`q_2' = -g_2 (\cos q_2)' / \sin|q_2|`. ``+inf`` at a shoulder or wrist
        singularity (the rate there is unbounded or undefined); 0 when the joints
        do not depend on alpha (elbow exactly stretched).
        """
        r3, m, dr3, dm = self.matrices(alpha)
        if not (np.any(self.shoulder[:2]) or np.any(self.wrist[:2])):  # constant joints
            return np.zeros((*r3.shape[:-2], 7))
        g2, _, g6 = self.signs
        with np.errstate(divide="ignore", invalid="ignore"):
            out = np.stack(
                [
                    _atan2_rate(r3[..., 1, 2], r3[..., 0, 2], dr3[..., 1, 2], dr3[..., 0, 2]),
                    -g2 * dr3[..., 2, 2] / np.hypot(r3[..., 0, 2], r3[..., 1, 2]),
                    _atan2_rate(r3[..., 2, 1], -r3[..., 2, 0], dr3[..., 2, 1], -dr3[..., 2, 0]),
                    np.zeros(r3.shape[:-2]),
                    _atan2_rate(m[..., 1, 2], m[..., 0, 2], dm[..., 1, 2], dm[..., 0, 2]),
                    -g6 * dm[..., 2, 2] / np.hypot(m[..., 0, 2], m[..., 1, 2]),
                    _atan2_rate(m[..., 2, 1], -m[..., 2, 0], dm[..., 2, 1], -dm[..., 2, 0]),
                ],
                axis=-1,
            )
        return np.where(np.isfinite(out), out, np.inf)


def _atan2_rate(y, x, dy, dx):
    # The common sign g of (Y, X) cancels: (gX gY' - gY gX') / (g^2 (X^2 + Y^2)).
    return (x * dy - y * dx) / (x * x + y * y)


def joint_sinusoids(robot, pose, config: int = _k.ELBOW_UP) -> JointSinusoids:
    """The closed-form joint functions of alpha for one pose and configuration.

    Parameters
    ----------
    robot : Robot
    pose : array, shape (4, 4)
        Flange (or TCP, if the robot has a tool) pose in the base frame.
    config : int
        Global configuration 0..7.

    Raises
    ------
    UnreachableError
        If the wrist centre is out of reach (no alpha helps).
    """
    pose, config = _check_robot_pose(robot, pose, config)
    return _joint_sinusoids(robot, pose, config)


def _joint_sinusoids(robot, pose, config) -> JointSinusoids:
    geom = robot.geometry
    flange = robot._flange(pose)
    q, status = _k.ik_vectorized(geom, flange, np.array(0.0), np.array(config))
    if status == _k.IKStatus.UNREACHABLE:
        raise UnreachableError(
            f"pose: wrist centre out of reach (flange position {flange[:3, 3].round(4).tolist()} m)"
        )
    r2, r4, _, pts = _k.fk_frames(geom, q)
    c3, s3 = math.cos(q[2]), math.sin(q[2])
    r3 = r2 @ np.array([[c3, -s3, 0.0], [s3, c3, 0.0], [0.0, 0.0, 1.0]])
    axis = pts[2] - pts[0]
    u = axis / np.linalg.norm(axis)
    kx = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    kk = kx @ kx
    ipk = np.eye(3) + kk
    rot = flange[:3, :3]
    singular = status == _k.IKStatus.ELBOW_SINGULAR
    if singular:  # the IK snaps the elbow straight (folded), q3 = 0: one q for every alpha
        zero = np.zeros((3, 3))
        shoulder = np.stack([zero, zero, r3])
        wrist = np.stack([zero, zero, r4.T @ rot])
    else:
        shoulder = np.stack([kx @ r3, -kk @ r3, ipk @ r3])
        wrist = np.stack([-r4.T @ kx @ rot, -r4.T @ kk @ rot, r4.T @ ipk @ rot])
    return JointSinusoids(shoulder, wrist, float(q[3]), _k.config_signs(config), bool(singular))


def _superlevel(coef: np.ndarray, t: float) -> ArcSet:
    """{alpha : a sin(alpha) + b cos(alpha) + c >= t} for coef = (a, b, c)."""
    a, b, c = (float(x) for x in coef)
    rho = math.hypot(a, b)
    if rho == 0.0:
        return ArcSet.full() if c >= t else ArcSet.empty()
    k = (t - c) / rho
    if k > 1.0:
        return ArcSet.empty()
    if k <= -1.0:
        return ArcSet.full()
    phi = math.atan2(a, b)
    half = math.acos(k)
    return ArcSet([(phi - half, phi + half)])


def _cos_band(ccoef: np.ndarray, g: int, lo: float, hi: float) -> ArcSet:
    """Arm angles where q = g acos(c(alpha)) lies in [lo, hi]."""
    amin, amax = (max(lo, 0.0), min(hi, math.pi)) if g > 0 else (max(-hi, 0.0), min(-lo, math.pi))
    if amin > amax:
        return ArcSet.empty()
    out = ArcSet.full()
    if amin > 0.0:  # |q| >= amin  <=>  c <= cos(amin)
        out = out.intersect(_superlevel(-ccoef, -math.cos(amin)))
    if amax < math.pi:  # |q| <= amax  <=>  c >= cos(amax)
        out = out.intersect(_superlevel(ccoef, math.cos(amax)))
    return out


def _angle_band(ycoef: np.ndarray, xcoef: np.ndarray, lo: float, hi: float) -> ArcSet:
    """Arm angles where atan2(Y, X) lies in [lo, hi] (range clipped to [-pi, pi], as IK reports)."""
    lo, hi = max(lo, -math.pi), min(hi, math.pi)
    if lo > hi:
        return ArcSet.empty()
    if hi - lo >= TWO_PI:
        return ArcSet.full()
    above_lo = _superlevel(-math.sin(lo) * xcoef + math.cos(lo) * ycoef, 0.0)
    below_hi = _superlevel(math.sin(hi) * xcoef - math.cos(hi) * ycoef, 0.0)
    if hi - lo <= math.pi:
        return above_lo.intersect(below_hi)
    return above_lo.union(below_hi)


def _joint_arcs(robot, js: JointSinusoids, margin: float) -> tuple[ArcSet, ...]:
    lo = np.asarray(robot.lower, dtype=float) + margin
    hi = np.asarray(robot.upper, dtype=float) - margin
    g2, _, g6 = js.signs
    sh, wr = js.shoulder, js.wrist

    def entry(stack, i, j, sign=1.0):
        return sign * stack[:, i, j]

    if not (np.any(sh[:2]) or np.any(wr[:2])):  # constant joints (elbow exactly stretched)
        q = js.joints(0.0)
        return tuple(ArcSet.full() if lo[j] <= q[j] <= hi[j] else ArcSet.empty() for j in range(7))
    q4_ok = lo[3] <= js.q4 <= hi[3]
    return (
        _angle_band(entry(sh, 1, 2, g2), entry(sh, 0, 2, g2), lo[0], hi[0]),
        _cos_band(entry(sh, 2, 2), g2, lo[1], hi[1]),
        _angle_band(entry(sh, 2, 1, g2), entry(sh, 2, 0, -g2), lo[2], hi[2]),
        ArcSet.full() if q4_ok else ArcSet.empty(),
        _angle_band(entry(wr, 1, 2, g6), entry(wr, 0, 2, g6), lo[4], hi[4]),
        _cos_band(entry(wr, 2, 2), g6, lo[5], hi[5]),
        _angle_band(entry(wr, 2, 1, g6), entry(wr, 2, 0, -g6), lo[6], hi[6]),
    )


def joint_limit_arcs_by_joint(
    robot, pose, config: int = _k.ELBOW_UP, margin: float = 0.0, *, backend: str = "auto"
) -> tuple[ArcSet, ...]:
    """Per joint, the arm angles at which it is within [lower + margin, upper - margin].

    Parameters
    ----------
    robot : Robot
    pose : array, shape (4, 4)
        Flange (or TCP) pose in the base frame.
    config : int
        Global configuration 0..7.
    margin : float
        Distance kept from each limit, rad (>= 0).
    backend : {"auto", "numba", "numpy"}
        Compiled or reference code (module docstring, "Backends").

    Returns
    -------
    tuple of 7 ArcSet
        Exact (closed form, see the module docstring). Angles are compared as IK
        reports them, in (-pi, pi].
    """
    fa = _kernels(backend)
    if fa is None:
        pose, config = _check_robot_pose(robot, pose, config)
        margin = positive_scalar(margin, "margin", allow_zero=True)
        return _joint_arcs(robot, _joint_sinusoids(robot, pose, config), margin)
    per_joint, counts, _ = _fast_joint_arcs(fa, robot, pose, config, margin, "margin")
    return tuple(_arcset(per_joint[j, :n].copy()) for j, n in enumerate(counts.tolist()))


def _fast_joint_arcs(fa, robot, pose, config, margin, name):
    flange, config = _fast_flange(robot, pose, config)
    margin = positive_scalar(margin, name, allow_zero=True)
    lo = np.asarray(robot.lower, dtype=float) + margin
    hi = np.asarray(robot.upper, dtype=float) - margin
    per_joint = np.empty((7, fa.JCAP, 2))
    counts = np.zeros(7, dtype=np.int64)
    out = np.empty((fa.JCAP, 2))
    status, n = fa.joint_arcs(robot.geometry, flange, config, lo, hi, per_joint, counts, out)
    if status == _k.IKStatus.UNREACHABLE:
        raise _unreachable(flange)
    return per_joint, counts, out[:n]


def joint_limit_arcs(
    robot, pose, config: int = _k.ELBOW_UP, margin: float = 0.0, *, backend: str = "auto"
) -> ArcSet:
    """Arm angles at which every joint is within its limits (with ``margin``, rad).

    The intersection of :func:`joint_limit_arcs_by_joint`; same parameters.

    Examples
    --------
    >>> from elbowroom import Robot
    >>> robot = Robot.iiwa7()
    >>> pose = robot.fk([0.1, 0.5, -0.2, -1.2, 0.3, 0.8, 0.0])
    >>> arcs = joint_limit_arcs(robot, pose, margin=0.05)
    >>> arcs.contains(robot.arm_angle([0.1, 0.5, -0.2, -1.2, 0.3, 0.8, 0.0]))
    True
    """
    fa = _kernels(backend)
    if fa is not None:
        return _arcset(_fast_joint_arcs(fa, robot, pose, config, margin, "margin")[2].copy())
    out = ArcSet.full()
    for arcs in joint_limit_arcs_by_joint(robot, pose, config, margin, backend="numpy"):
        out = out.intersect(arcs)
    return out


def clearance_within_joint_limits(
    robot, pose, config: int, margin: float, arcs: ArcSet, *, backend: str = "auto"
) -> ArcSet:
    """``arcs`` cut by each joint's limit arcs in turn (joint 1 first), where the cut
    leaves something: the exact method's arcs when the task leaves the joint limits
    (``"joint_limits_ignored"``: joints out of limits at every arm angle, e.g. A4, are
    dropped, the others still bound the arm angle where they can).

    Parameters
    ----------
    robot, pose, config, margin, backend
        As :func:`joint_limit_arcs_by_joint`.
    arcs : ArcSet
        The arm angles to cut (the clearance arcs).

    Returns
    -------
    ArcSet
        The same set as the loop over :func:`joint_limit_arcs_by_joint` with
        :meth:`ArcSet.intersect` (the compiled path in one call).
    """
    if not isinstance(arcs, ArcSet):
        raise InputError(f"arcs: expected an ArcSet, got {type(arcs).__name__}")
    fa = _kernels(backend)
    if fa is None:
        for joint_arcs in joint_limit_arcs_by_joint(robot, pose, config, margin, backend="numpy"):
            cut = arcs.intersect(joint_arcs)
            if not cut.is_empty:
                arcs = cut
        return arcs
    flange, config = _fast_flange(robot, pose, config)
    margin = positive_scalar(margin, "margin", allow_zero=True)
    lo = np.asarray(robot.lower, dtype=float) + margin
    hi = np.asarray(robot.upper, dtype=float) - margin
    iv = arcs._iv
    status, out, m = fa.joint_cut(
        robot.geometry, flange, config, lo, hi, np.require(iv, np.float64, ("C", "W")),
        iv.shape[0],
    )  # fmt: skip
    if status == _k.IKStatus.UNREACHABLE:
        raise _unreachable(flange)
    return _arcset(out[:m].copy())


def alpha_rate_bound(robot, pose, alpha, config: int = _k.ELBOW_UP, *, backend: str = "auto"):
    r"""Largest arm-angle rate that keeps every joint within its speed limit, rad/s.

    .. math::

        \dot\alpha_{max}(\alpha) = \min_j \frac{v_{max,j}}{|\partial q_j / \partial\alpha|}

    at a fixed flange pose, with the derivatives in closed form
    (:meth:`JointSinusoids.joint_rates`). Returns ``inf`` where alpha moves no joint
    (elbow stretched or folded) and 0 at a shoulder or wrist singularity.

    Parameters
    ----------
    robot : Robot
    pose : array, shape (4, 4)
    alpha : float or array, shape (...)
        Arm angle(s), rad.
    config : int
    backend : {"auto", "numba", "numpy"}
        Compiled or reference code (module docstring, "Backends").

    Returns
    -------
    float or ndarray of alpha's shape
    """
    fa = _kernels(backend)
    if fa is None:
        pose, config = _check_robot_pose(robot, pose, config)
    else:
        flange, config = _fast_flange(robot, pose, config)
    if type(alpha) is float and alpha - alpha == 0.0:  # a finite float: no array round trip
        a = alpha
    else:
        a = np.asarray(alpha, dtype=float)
        if not np.all(np.isfinite(a)):
            raise InputError(f"alpha: must be finite, got {alpha!r}")
    if fa is None:
        rates = np.abs(_joint_sinusoids(robot, pose, config).joint_rates(a))
        with np.errstate(divide="ignore"):
            bound = np.min(np.asarray(robot.max_speed) / rates, axis=-1)
        return float(bound) if bound.ndim == 0 else bound
    speed = np.asarray(robot.max_speed, dtype=float)
    if type(a) is float:
        status, bound = fa.rate_bound1(robot.geometry, flange, config, a, speed)
    else:
        flat = np.ascontiguousarray(a.reshape(-1))
        out = np.empty(flat.shape[0])
        status = fa.rate_bound(robot.geometry, flange, config, flat, speed, out)
        bound = float(out[0]) if a.ndim == 0 else out.reshape(a.shape)
    if status == _k.IKStatus.UNREACHABLE:
        raise _unreachable(flange)
    return bound
