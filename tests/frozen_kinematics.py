"""Frozen copy of the original scalar IK (commit 78f0e3a, with the documented free-joint
rules of commit 2ae756e and after applied), kept for consistency tests only.

NOT an independent reference: it is the same text as the closed form and imports its
thresholds and statuses. The independent reference is tests/reference_kinematics.py
(numerical IK on a separately written FK). Kept because tests on other branches (the
kernels' tests/test_kernels.py) compare the IK core's statuses bit for bit with this
copy's ``ik_scalar``; point them here (``import frozen_kinematics as ref``).
"""

from __future__ import annotations

import math

import numpy as np

from elbowroom.kinematics.closed_form import FREE_TOL, REACH_TOL, SINGULAR_TOL, IKStatus


def _rz(a, zero, one):
    c, s = np.cos(a), np.sin(a)
    return np.stack(
        [np.stack([c, -s, zero], -1), np.stack([s, c, zero], -1), np.stack([zero, zero, one], -1)],
        -2,
    )


def _ry(c, s, zero, one):
    return np.stack(
        [np.stack([c, zero, s], -1), np.stack([zero, one, zero], -1), np.stack([-s, zero, c], -1)],
        -2,
    )


def ik_scalar(geom, pose_rows, alpha: float, config: int):
    """Closed-form IK for one pose in plain floats (no allocation per step).

    The original closed form, written for the control loop.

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
    d_bs, d_se, d_ew, d_wf = geom
    r0, r1, r2 = pose_rows[0], pose_rows[1], pose_rows[2]
    g2 = -1.0 if config & 1 else 1.0
    g4 = -1.0 if config & 2 else 1.0
    g6 = -1.0 if config & 4 else 1.0
    sqrt = math.sqrt
    atan2 = math.atan2
    cos = math.cos
    sin = math.sin

    xx = r0[3] - d_wf * r0[2]
    xy = r1[3] - d_wf * r1[2]
    xz = r2[3] - d_wf * r2[2] - d_bs
    l2 = xx * xx + xy * xy + xz * xz
    length = sqrt(l2)
    c4 = (l2 - d_se * d_se - d_ew * d_ew) / (2.0 * d_se * d_ew)
    if length == 0.0 or c4 > 1.0 + REACH_TOL or c4 < -1.0 - REACH_TOL:
        nan = math.nan
        return (nan, nan, nan, nan, nan, nan, nan), int(IKStatus.UNREACHABLE)
    c4 = 1.0 if c4 > 1.0 else (-1.0 if c4 < -1.0 else c4)
    s4 = sqrt(1.0 - c4 * c4)
    status = 0
    if s4 < SINGULAR_TOL:
        status = 2
        s4 = 0.0
        c4 = -1.0 if c4 < 0.0 else 1.0
    q4 = g4 * atan2(s4, c4)

    ux, uy, uz = xx / length, xy / length, xz / length
    # v0 = e_z - uz u, normalized
    vx, vy, vz = -uz * ux, -uz * uy, 1.0 - uz * uz
    n0 = sqrt(vx * vx + vy * vy + vz * vz)
    if n0 < SINGULAR_TOL:
        if status == 0:
            status = 3
        vx, vy, vz = 1.0 - ux * ux, -ux * uy, -ux * uz
        n0 = sqrt(vx * vx + vy * vy + vz * vz)
    vx, vy, vz = vx / n0, vy / n0, vz / n0
    wx0 = uy * vz - uz * vy
    wy0 = uz * vx - ux * vz
    wz0 = ux * vy - uy * vx
    axial = (l2 + d_se * d_se - d_ew * d_ew) / (2.0 * length)
    radius = d_se * d_ew * s4 / length
    ca = cos(alpha)
    sa = sin(alpha)
    ex = ca * vx + sa * wx0
    ey = ca * vy + sa * wy0
    ez = ca * vz + sa * wz0
    d1x = (axial * ux + radius * ex) / d_se
    d1y = (axial * uy + radius * ey) / d_se
    d1z = (axial * uz + radius * ez) / d_se

    s2 = sqrt(d1x * d1x + d1y * d1y)
    if s2 < SINGULAR_TOL and status == 0:
        status = 4
    q2 = g2 * atan2(s2, d1z)
    q1 = 0.0 if s2 < FREE_TOL else atan2(g2 * d1y, g2 * d1x)

    d2x = (xx - d_se * d1x) / d_ew
    d2y = (xy - d_se * d1y) / d_ew
    d2z = (xz - d_se * d1z) / d_ew
    c1, s1 = cos(q1), sin(q1)
    c2, sn2 = cos(q2), sin(q2)
    t = c1 * d2x + s1 * d2y
    wx = c2 * t - sn2 * d2z
    wy = -s1 * d2x + c1 * d2y
    q3 = 0.0 if wx * wx + wy * wy < FREE_TOL * FREE_TOL else atan2(-g4 * wy, -g4 * wx)
    c3, s3 = cos(q3), sin(q3)
    s4s = -g4 * s4  # sin(-q4)

    # R2 = Rz(q1) Ry(q2)
    a00, a01, a02 = c1 * c2, -s1, c1 * sn2
    a10, a11, a12 = s1 * c2, c1, s1 * sn2
    a20, a21, a22 = -sn2, 0.0, c2
    # R3 = R2 Rz(q3)
    b00, b01, b02 = a00 * c3 + a01 * s3, -a00 * s3 + a01 * c3, a02
    b10, b11, b12 = a10 * c3 + a11 * s3, -a10 * s3 + a11 * c3, a12
    b20, b21, b22 = a20 * c3 + a21 * s3, -a20 * s3 + a21 * c3, a22
    # R4 = R3 Ry(-q4), Ry(phi) = [[c,0,s],[0,1,0],[-s,0,c]] with s = sin(-q4)
    e00, e01, e02 = b00 * c4 - b02 * s4s, b01, b00 * s4s + b02 * c4
    e10, e11, e12 = b10 * c4 - b12 * s4s, b11, b10 * s4s + b12 * c4
    e20, e21, e22 = b20 * c4 - b22 * s4s, b21, b20 * s4s + b22 * c4
    # M = R4^T R
    R00, R02 = r0[0], r0[2]
    R10, R12 = r1[0], r1[2]
    R20, R22 = r2[0], r2[2]
    m00 = e00 * R00 + e10 * R10 + e20 * R20
    m02 = e00 * R02 + e10 * R12 + e20 * R22
    m10 = e01 * R00 + e11 * R10 + e21 * R20
    m12 = e01 * R02 + e11 * R12 + e21 * R22
    m20 = e02 * R00 + e12 * R10 + e22 * R20
    m22 = e02 * R02 + e12 * R12 + e22 * R22
    s6 = sqrt(m02 * m02 + m12 * m12)
    if s6 < SINGULAR_TOL and status == 0:
        status = 5
    q6 = g6 * atan2(s6, m22)
    q5 = 0.0 if s6 < FREE_TOL else atan2(g6 * m12, g6 * m02)
    c5, s5 = cos(q5), sin(q5)
    a0 = c5 * m00 + s5 * m10
    a1 = -s5 * m00 + c5 * m10
    q7 = atan2(a1, cos(q6) * a0 - sin(q6) * m20)
    return (q1, q2, q3, q4, q5, q6, q7), status
