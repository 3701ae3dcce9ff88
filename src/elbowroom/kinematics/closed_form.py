r"""Forward and closed-form inverse kinematics of a 7-DOF SRS arm by arm angle.

Size: about 500 lines: FK, key points, arm angle and the batch and scalar fronts of
the one IK core (:mod:`elbowroom.kinematics._ik_core`).

Conventions (the robot's, as KUKA's controller and ``pybullet_data``'s
``kuka_iiwa/model.urdf``): base frame z-up, metres and radians, joint zero with the
arm upright. The joint axes, in the frame of the preceding link, are

    A1: z,  A2: y,  A3: z,  A4: -y,  A5: z,  A6: y,  A7: z

so that, with ``R_z``/``R_y`` the elementary rotations,

.. math::

    R_2 = R_z(q_1) R_y(q_2),\quad R_3 = R_2 R_z(q_3),\quad R_4 = R_3 R_y(-q_4),\\
    R_7 = R_4 R_z(q_5) R_y(q_6) R_z(q_7),

    P_s = [0, 0, d_{bs}],\quad P_e = P_s + d_{se} R_2 e_z,\quad
    P_w = P_e + d_{ew} R_4 e_z,\quad P_f = P_w + d_{wf} R_7 e_z,

with flange orientation :math:`R_7`. (This is the URDF's link_7 frame once
``d_wf`` is set to 0.081 m, which the tests check against PyBullet.)

Arm angle
---------
The arm angle :math:`\alpha` is the rotation of the elbow about the unit
shoulder-wrist axis :math:`u = (P_w - P_s)/\|P_w - P_s\|`, measured from the
*reference plane* through :math:`P_s`, :math:`P_w` and the joint-1 axis (the plane
the elbow lies in when :math:`q_3 = 0`), positive by the right-hand rule about
:math:`u`. Its zero is the elbow on the upper side of the shoulder-wrist line,

.. math::

    v_0 = \frac{e_z - (e_z\cdot u)\,u}{\|e_z - (e_z\cdot u)\,u\|},\qquad
    P_e(\alpha) = P_s + a\,u + r\,(\cos\alpha\, v_0 + \sin\alpha\, u\times v_0),

where :math:`a` and :math:`r` are the axial offset and radius of the elbow circle.
This is the paper's Eq. 5 (Rodrigues' rotation of the reference elbow
:math:`P_{eo}` about :math:`u`) written for the elbow-up reference elbow. The arm
angle is a geometric quantity: it does not depend on the configuration.

Configurations
--------------
For each elbow position there are 8 joint solutions, the *global
configurations*, given by the signs of :math:`q_2` (shoulder), :math:`q_4` (elbow)
and :math:`q_6` (wrist). They are numbered

    config = shoulder_bit + 2 * elbow_bit + 4 * wrist_bit,   bit = 1 if the joint < 0,

the same bit order (A2, A4, A6) as the LBR's ``Status`` value; check the polarity
of each bit against your controller's documentation before you exchange numbers.
:data:`ELBOW_UP` (= 2: :math:`q_2 > 0`, :math:`q_4 < 0`, :math:`q_6 > 0`) is the
branch the paper's experiment uses.

Inverse kinematics (paper section 3.2, with the errata of its Eq. 8, 9 and 14)
------------------------------------------------------------------------------
1. Wrist centre :math:`P_w = p - d_{wf} R e_z`; :math:`q_4` from the law of
   cosines, :math:`\cos q_4 = (L^2 - d_{se}^2 - d_{ew}^2)/(2 d_{se} d_{ew})`.
2. Elbow :math:`P_e(\alpha)` on its circle (above).
3. Rebuild the shoulder from the points instead of the paper's Eq. 8, which
   holds on one branch only: the upper-arm direction
   :math:`d_1 = (P_e - P_s)/d_{se} = R_2 e_z` gives
   :math:`q_2 = g_2\,\mathrm{atan2}(\sqrt{d_{1x}^2 + d_{1y}^2}, d_{1z})`,
   :math:`q_1 = \mathrm{atan2}(g_2 d_{1y}, g_2 d_{1x})`; the forearm direction seen
   from frame 2, :math:`w = R_2^T (P_w - P_e)/d_{ew} = R_z(q_3)[-\sin q_4, 0, \cos q_4]^T`,
   gives :math:`q_3 = \mathrm{atan2}(-g_4 w_y, -g_4 w_x)` (branch-free, the
   :math:`z_3 = (x_3 \times x_4)/\sin\theta_4` form of the erratum).
4. Wrist from :math:`M = R_4^T R = R_z(q_5) R_y(q_6) R_z(q_7)`:
   :math:`q_6 = g_6\,\mathrm{atan2}(\sqrt{M_{02}^2 + M_{12}^2}, M_{22})`,
   :math:`q_5 = \mathrm{atan2}(g_6 M_{12}, g_6 M_{02})`, and :math:`q_7` from
   :math:`R_z(q_7) = R_y(q_6)^T R_z(q_5)^T M`, which stays exact when axes 5 and 7
   align.

The signs :math:`g_2, g_4, g_6 \in \{+1, -1\}` are the configuration's; the paper's
"sign(theta2)" of Eq. 9 is the sign of :math:`\cos\theta_2` in its own convention
and its "sign(theta6)" of Eq. 14 the sign of :math:`\sin\theta_6` (docs/paper.md section 2):
in the robot's convention both become plain joint signs.

Degenerate cases are reported per item by :class:`IKStatus`; where a joint
solution still exists (singular but reachable) it is returned, exact. Where the
sine that separates two joints (q1/q3 for the shoulder, q5/q7 for the wrist) is
below :data:`FREE_TOL`, the free joint is set to 0 rad (the documented choice);
inside the singular band above it the split is the generic, exact but
ill-conditioned one. An elbow in its singular band (sin q4 < :data:`SINGULAR_TOL`)
is set exactly straight or folded with q3 = 0: the reach changes only with
sin(q4)**2, so the pose moves by less than 2e-13 m.

References
----------
.. [1] Simas, H., Di Gregorio, R. (2022). Collision Avoidance for Redundant 7-DOF
   Robots Using a Critically Damped Dynamic Approach. Robotics 11(5), 93.
.. [2] Shimizu, M. et al. (2008). Analytical inverse kinematic computation for
   7-DOF redundant manipulators with joint limits and its application to
   redundancy resolution. IEEE Trans. Robotics 24(5).
.. [3] Faria, C. et al. (2018). Position-based kinematics for 7-DoF serial
   manipulators with global configuration control, joint limit and singularity
   avoidance. Mechanism and Machine Theory 121.
"""

from __future__ import annotations

import math
from enum import IntEnum

import numpy as np

from . import _ik_core as _core
from ._ik_core import fk_core as _fk_core  # the one forward kinematics (plain and compiled)

__all__ = [
    "ELBOW_JOINT",
    "ELBOW_UP",
    "REACH_TOL",
    "SINGULAR_TOL",
    "IKStatus",
    "arm_angle",
    "config_from_signs",
    "config_of",
    "config_signs",
    "fk_frames",
    "fk_pose",
    "ik_scalar",
    "ik_vectorized",
    "key_points",
]

#: Default global configuration: shoulder q2 > 0, elbow q4 < 0, wrist q6 > 0.
ELBOW_UP = 2
#: Index of the elbow joint A4: the IK computes it from the pose alone (the law of
#: cosines on the shoulder-wrist distance), so it has the same bits at every arm angle
#: (the speed and acceleration guards rely on that).
ELBOW_JOINT = 3

# The tolerances and status codes are defined once, in the IK core (their reasons there).
REACH_TOL = _core.REACH_TOL
SINGULAR_TOL = _core.SINGULAR_TOL
FREE_TOL = _core.FREE_TOL


class IKStatus(IntEnum):
    """Outcome of one inverse-kinematics solve (ordered by priority)."""

    OK = _core.OK
    #: Wrist centre beyond full reach or inside the inner sphere; q is NaN.
    UNREACHABLE = _core.UNREACHABLE
    #: Elbow stretched or folded (sin q4 ~ 0): the arm angle has no effect; q3 := 0.
    ELBOW_SINGULAR = _core.ELBOW_SINGULAR
    #: Wrist centre on the joint-1 axis: the reference plane, so the arm angle, is
    #: undefined; the base x axis replaces the joint-1 axis as reference.
    REFERENCE_UNDEFINED = _core.REFERENCE_UNDEFINED
    #: Upper arm on the joint-1 axis (sin q2 ~ 0): only q1 + q3 is determined.
    SHOULDER_SINGULAR = _core.SHOULDER_SINGULAR
    #: Axes 5 and 7 aligned (sin q6 ~ 0): only q5 + q7 is determined.
    WRIST_SINGULAR = _core.WRIST_SINGULAR


_SING_NAMES = {
    IKStatus.ELBOW_SINGULAR: "elbow",
    IKStatus.REFERENCE_UNDEFINED: "reference",
    IKStatus.SHOULDER_SINGULAR: "shoulder",
    IKStatus.WRIST_SINGULAR: "wrist",
}


def config_signs(config: int) -> tuple[int, int, int]:
    """Signs (g2, g4, g6) of q2, q4, q6 for a configuration number 0..7.

    >>> config_signs(ELBOW_UP)
    (1, -1, 1)
    """
    c = int(config)
    return (-1 if c & 1 else 1, -1 if c & 2 else 1, -1 if c & 4 else 1)


def config_from_signs(g2: int, g4: int, g6: int) -> int:
    """Configuration number from the signs of q2, q4, q6 (inverse of :func:`config_signs`).

    >>> config_from_signs(1, -1, 1)
    2
    """
    return (g2 < 0) + 2 * (g4 < 0) + 4 * (g6 < 0)


# --------------------------------------------------------------------------- FK

#: Items per block in the batched kernels. A block's few dozen float64 temporaries
#: (8 bytes x BLOCK each) stay in the L2 cache, which is what makes the elementwise
#: kernels fast, and keeps the working memory bounded for any batch size: only the
#: outputs grow with the batch. Measured on a 2-core Xeon (benchmarks/): 1024 to
#: 8192 are within 10 % of each other.
BLOCK = 4096


def _fk_one(geom, q: np.ndarray):
    """:func:`_fk_core` for one joint vector, shape (7,), in plain floats."""
    qs = q.tolist()
    return _fk_core(geom, [math.cos(x) for x in qs], [math.sin(x) for x in qs])


def _fk_blocks(geom, q: np.ndarray, write) -> None:
    """Run :func:`_fk_core` over blocks of ``q`` (n, 7); ``write(sl, frames)`` stores each."""
    n = q.shape[0]
    for start in range(0, n, BLOCK):
        sl = slice(start, min(start + BLOCK, n))
        qt = np.ascontiguousarray(q[sl].T)
        write(sl, _fk_core(geom, np.cos(qt), np.sin(qt)))


def _as_rows(q: np.ndarray) -> np.ndarray:
    return q.reshape(-1, 7)


def fk_frames(geom: tuple[float, float, float, float], q: np.ndarray):
    """Rotations R2, R4, R7 and key points, vectorized over leading dimensions.

    Parameters
    ----------
    geom : (d_bs, d_se, d_ew, d_wf), m
    q : array, shape (..., 7), rad

    Returns
    -------
    R2, R4, R7 : arrays, shape (..., 3, 3)
    points : array, shape (..., 4, 3): shoulder, elbow, wrist, flange in base frame, m

    Notes
    -----
    One joint vector is computed in plain floats, a batch in blocks of
    :data:`BLOCK` items with elementwise array operations (same formulas,
    :func:`_fk_core`); both agree with the matrix-product form to rounding.
    """
    shape = q.shape[:-1]
    if not shape:
        r2, r4, r7, pts = _fk_one(geom, q)
        return (
            np.array(r2).reshape(3, 3),
            np.array(r4).reshape(3, 3),
            np.array(r7).reshape(3, 3),
            np.array(pts).reshape(4, 3),
        )
    rows = _as_rows(q)
    n = rows.shape[0]
    out = [np.empty((9, n)), np.empty((9, n)), np.empty((9, n)), np.empty((12, n))]

    def write(sl, frames):
        for dst, src in zip(out, frames, strict=True):
            for i, v in enumerate(src):
                dst[i, sl] = v

    _fk_blocks(geom, rows, write)
    r2, r4, r7, pts = (o.T.reshape(*shape, -1, 3) for o in out)
    return r2, r4, r7, pts


def key_points(geom, q: np.ndarray) -> np.ndarray:
    """Shoulder, elbow, wrist and flange positions, shape (..., 4, 3), m."""
    shape = q.shape[:-1]
    if not shape:
        return np.array(_fk_one(geom, q)[3]).reshape(4, 3)
    rows = _as_rows(q)
    out = np.empty((rows.shape[0], 12))

    def write(sl, frames):
        for i, v in enumerate(frames[3]):
            out[sl, i] = v

    _fk_blocks(geom, rows, write)
    return out.reshape(*shape, 4, 3)


def fk_pose(geom, q: np.ndarray) -> np.ndarray:
    """Flange pose in the base frame, shape (..., 4, 4)."""
    shape = q.shape[:-1]
    if not shape:
        _, _, r7, p = _fk_one(geom, q)
        return np.array(
            [
                [r7[0], r7[1], r7[2], p[9]],
                [r7[3], r7[4], r7[5], p[10]],
                [r7[6], r7[7], r7[8], p[11]],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
    rows = _as_rows(q)
    out = np.zeros((rows.shape[0], 16))
    out[:, 15] = 1.0

    def write(sl, frames):
        r7, p = frames[2], frames[3]
        for i in range(3):
            out[sl, 4 * i] = r7[3 * i]
            out[sl, 4 * i + 1] = r7[3 * i + 1]
            out[sl, 4 * i + 2] = r7[3 * i + 2]
            out[sl, 4 * i + 3] = p[9 + i]

    _fk_blocks(geom, rows, write)
    return out.reshape(*shape, 4, 4)


def _reference_direction(u: np.ndarray):
    """Unit v0 (elbow-up reference) for unit axes u (..., 3), and the undefined mask."""
    v0 = -u[..., 2:3] * u
    v0[..., 2] += 1.0
    n0 = np.linalg.norm(v0, axis=-1)
    undefined = n0 < SINGULAR_TOL
    # Fallback when u is on the joint-1 axis: the base x axis replaces e_z.
    alt = -u[..., 0:1] * u
    alt[..., 0] += 1.0
    v0 = np.where(undefined[..., None], alt, v0)
    v0 /= np.linalg.norm(v0, axis=-1, keepdims=True)
    return v0, undefined


def arm_angle(geom, q: np.ndarray) -> np.ndarray:
    """Arm angle of joint vectors q (..., 7), rad in (-pi, pi].

    The elbow's rotation about the shoulder-wrist axis from the reference plane
    (see the module docstring). Undefined (returned as 0) when the elbow is on the
    shoulder-wrist axis.
    """
    pts = key_points(geom, q)
    ps, pe, pw = pts[..., 0, :], pts[..., 1, :], pts[..., 2, :]
    x = pw - ps
    u = x / np.linalg.norm(x, axis=-1, keepdims=True)
    v0, _ = _reference_direction(u)
    e = pe - ps
    e = e - np.sum(e * u, axis=-1, keepdims=True) * u
    y = np.sum(np.cross(v0, e) * u, axis=-1)
    xx = np.sum(v0 * e, axis=-1)
    return np.arctan2(y, xx)


def config_of(q: np.ndarray) -> np.ndarray:
    """Configuration number 0..7 of joint vectors q (..., 7) (bit set where the joint < 0)."""
    return (
        (q[..., 1] < 0).astype(np.int64)
        + 2 * (q[..., 3] < 0).astype(np.int64)
        + 4 * (q[..., 5] < 0).astype(np.int64)
    )


# --------------------------------------------------------------------------- IK


def ik_vectorized(geom, pose: np.ndarray, alpha: np.ndarray, config: np.ndarray):
    """Closed-form IK, vectorized. Inputs already validated.

    Parameters
    ----------
    geom : (d_bs, d_se, d_ew, d_wf)
    pose : (..., 4, 4) flange poses in the base frame
    alpha : (...) arm angles, rad
    config : (...) integer configurations 0..7

    The three leading shapes broadcast against each other (a broadcast input,
    e.g. one pose for many arm angles, is not copied per item).

    Returns
    -------
    q : (..., 7), NaN where unreachable
    status : (...) int8 codes of :class:`IKStatus`

    Notes
    -----
    The IK core (:func:`~elbowroom.kinematics._ik_core.ik_core`, the one source of
    :func:`ik_scalar` too) compiled in a loop over the items when numba is installed
    (:func:`elbowroom._kernels.fastik.ik_batch`: the scalar results bit for bit);
    otherwise the same core on numpy arrays in blocks of :data:`BLOCK` items (the
    working memory beyond the outputs bounded by the block size).
    """
    from .._kernels import load

    alpha = np.asarray(alpha, dtype=np.float64)
    config = np.asarray(config)
    shape = np.broadcast_shapes(pose.shape[:-2], alpha.shape, config.shape)
    n = math.prod(shape)
    compact = _unbroadcast(pose, 2)
    flat = np.ascontiguousarray(compact.reshape(-1, 16), dtype=np.float64)
    index = None
    if compact.shape[:-2] != shape:
        lead = compact.shape[:-2]
        index = np.broadcast_to(np.arange(flat.shape[0]).reshape(lead), shape).reshape(-1)
    alpha = np.ascontiguousarray(np.broadcast_to(alpha, shape).reshape(-1))
    config = np.ascontiguousarray(np.broadcast_to(config, shape).reshape(-1), dtype=np.int64)
    q = np.empty((n, 7))
    status = np.empty(n, dtype=np.int8)
    kern = load("fastik")
    if kern is not None:
        # One compiled signature: C-contiguous, writeable (numba types read-only
        # broadcast views apart), float64 / int64.
        req = ("C", "W")
        kern.ik_batch(
            geom, np.require(flat, np.float64, req),
            np.require(np.arange(n) if index is None else index, np.int64, req),
            np.require(alpha, np.float64, req), np.require(config, np.int64, req), q, status,
        )  # fmt: skip
        return q.reshape(*shape, 7), status.reshape(shape)
    for start in range(0, n, BLOCK):
        sl = slice(start, min(start + BLOCK, n))
        rows = flat[sl] if index is None else flat[index[sl]]
        qb, status[sl] = _ik_block(geom, np.ascontiguousarray(rows.T), alpha[sl], config[sl])
        for j in range(7):
            q[sl, j] = qb[j]
    return q.reshape(*shape, 7), status.reshape(shape)


def _unbroadcast(a: np.ndarray, ntail: int) -> np.ndarray:
    """The smallest view of ``a`` that broadcasts back to it (zero-stride axes -> length 1)."""
    lead = a.ndim - ntail
    if not any(st == 0 and d > 1 for d, st in zip(a.shape[:lead], a.strides[:lead], strict=True)):
        return a
    idx = tuple(
        slice(0, 1) if st == 0 and d > 1 else slice(None)
        for d, st in zip(a.shape[:lead], a.strides[:lead], strict=True)
    )
    return a[idx]


#: The IK core on numpy arrays (the batch fallback without numba).
_ik_core_numpy = _core.numpy_version(_core.ik_core)


def _ik_block(geom, pt: np.ndarray, alpha: np.ndarray, config: np.ndarray):
    """The IK core on one block: ``pt`` (16, m) row-major pose entries.

    Returns the 7 joint rows (arrays of shape (m,)) and the int8 status (m,).
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        q, status = _ik_core_numpy(
            *geom, pt[0], pt[2], pt[3], pt[4], pt[6], pt[7], pt[8], pt[10], pt[11], alpha, config
        )
    return q, np.asarray(status, dtype=np.int8)


def ik_scalar(geom, pose_rows, alpha: float, config: int):
    """Closed-form IK for one pose in plain floats (no allocation per step).

    The IK core (:func:`~elbowroom.kinematics._ik_core.ik_core`) called directly.

    Parameters
    ----------
    geom : (d_bs, d_se, d_ew, d_wf)
    pose_rows : the flange pose as nested rows (``pose.tolist()``), base frame
    alpha : arm angle, rad
    config : configuration 0..7

    Returns
    -------
    q : tuple of 7 floats (NaN where unreachable)
    status : int, an :class:`IKStatus` code
    """
    r0, r1, r2 = pose_rows[0], pose_rows[1], pose_rows[2]
    return _core.ik_core(
        *geom, r0[0], r0[2], r0[3], r1[0], r1[2], r1[3], r2[0], r2[2], r2[3], alpha, config
    )


def singularity_name(status: int) -> str:
    """Short name of a singular status ("elbow", "reference", "shoulder", "wrist")."""
    return _SING_NAMES[IKStatus(status)]
