r"""Compiled kernels of the speed and separation monitoring step (numba).

Imported lazily through :func:`elbowroom._kernels.load` (``load("fastssm")``) by
:mod:`elbowroom.ssm`; where numba cannot be imported the numpy references run.

==========================  ==================================================
kernel                      reference
==========================  ==================================================
:func:`separation_arrays`   :func:`elbowroom.ssm.separation.separation`
:func:`element_margins`     :meth:`elbowroom.safety.volume.SafetyVolume.segment_margin`
                            (its ``margin``) at the key points of ``q``
:func:`admissible_code`     :func:`elbowroom.ssm.scaling.admissible`
:func:`path_pose`           :meth:`elbowroom.ssm.scaling.TaskPath.pose`
:func:`ik_at`               ``Supervisor._ik`` (the path's pose, ``Robot.ik_q``,
                            unwrapped towards the last command)
:func:`arm_angle_yx`        :func:`elbowroom.kinematics.closed_form.arm_angle` (one q)
:func:`elbow_speed`         the elbow's speed in ``BrakingPlan.elbow_stop_ok``
:func:`separation_rule`     ``Supervisor._sep_ok``
:func:`margin_rule`         ``Supervisor._margin_ok``
:func:`grid_commands`       ``FinalCommand.choose``'s fallback grid: :func:`ik_at`
                            and :func:`admissible_code` at every arm angle
:func:`elbow_stop`          ``BrakingPlan.elbow_stop_ok`` after its early returns
:func:`command_rules`       the separation, margin and stop-plan rules of a command
                            (``RateCheck.at``, ``FinalCommand.choose``'s ``safe``)
:func:`grid_search`         ``FinalCommand.choose``'s search: the first grid point in
                            a given order that is admissible and safe
:func:`elbow_plan`          the pose-by-pose check of ``Supervisor``'s elbow stop
                            plan (:mod:`elbowroom.ssm.braking`)
==========================  ==================================================

Each kernel transcribes its reference line by line, in the same order of operations,
so that elementwise results are bitwise equal; sums of three or seven terms (the
reference's ``vecdot``, ``einsum`` and matrix product) are summed left to right here
and may differ from numpy's by rounding (a few ulp). ``tests/test_ssm_separation.py``
checks the kernels against the references, ``tests/test_ssm_regression.py`` the
supervised step's outputs against a recording of the numpy code. Decorated by
:func:`elbowroom._kernels._jit.make_jit` (no fastmath, numpy's error model, cached on
disk, keyed also on the constants below).
"""

from __future__ import annotations

import math
import pathlib

import numpy as np

from ..kinematics._ik_core import SINGULAR_TOL, UNREACHABLE
from ..ssm.scaling import LIMIT_TOL, SMALL_ANGLE
from ..ssm.separation import COINCIDENT, FD_STEP, STILL
from ._jit import DEPENDENCIES, make_jit
from .fastgeom_numba import key_points, segment_margin, segment_segment
from .fastik import checked_ik

# The kernels inline fastgeom_numba's geometry too: its source, and the reference
# modules whose tolerances it freezes, key the cache as well.
_HERE = pathlib.Path(__file__).parent
_jit = make_jit(
    globals(),
    (
        *DEPENDENCIES,
        _HERE / "fastgeom_numba.py",
        _HERE.parent / "safety" / "volume.py",
        _HERE.parent / "safety" / "geometry.py",
        _HERE.parent / "control" / "algorithm1.py",
    ),
)

#: :func:`admissible_code`'s codes, in the reference's order of checks.
OK, NONFINITE, POSITION, SPEED, ACCELERATION, STOPPING = 0, 1, 2, 3, 4, 5


@_jit
def _ends(geom, q):
    """The five link end points (base origin, shoulder, elbow, wrist, flange), (5, 3)."""
    kp = key_points(geom, q)
    out = np.zeros((5, 3))
    out[1:] = kp
    return out


@_jit
def _end_velocities(geom, q, qd):
    """Central differences of the end points along ``qd`` (link_point_velocities), (5, 3)."""
    lo = np.empty(7)
    hi = np.empty(7)
    for j in range(7):
        step = FD_STEP * qd[j]
        hi[j] = q[j] + step
        lo[j] = q[j] - step
    a = _ends(geom, hi)
    b = _ends(geom, lo)
    out = np.empty((5, 3))
    for i in range(5):
        for x in range(3):
            out[i, x] = (a[i, x] - b[i, x]) / (2.0 * FD_STEP)
    return out


@_jit
def separation_arrays(
    geom, q, qd, qd_alpha, humans, radii, r_h, levers, max_acc, eta, min_t, v_h, t_r, const
):
    """The arrays of :func:`~elbowroom.ssm.separation.separation` (validated inputs).

    Parameters
    ----------
    geom : tuple of 4 floats
    q, qd, qd_alpha : (7,) float64
    humans : (K, 2, 3) float64
    radii : (4,) link radii; r_h : (K,) human radius per element (with its growth)
    levers : (4, 7); max_acc : (7,)
    eta, min_t, v_h, t_r, const : float
        braking share, least task stopping time, human speed, reaction time,
        C + Z_d + Z_r.

    Returns
    -------
    sep, s_p, towards, s_h, s_r, s_s : (4, K)
    t_s : (4,)
    c_p, c_q : (4, K, 3)
    towards_alpha : (4, K)
    t_alpha : float
    worst : int
        Flat index of the smallest S - S_p (-1 for K = 0).
    slack : float
        That smallest S - S_p (inf for K = 0).
    """
    n_k = humans.shape[0]
    qd_task = np.empty(7)
    moving_alpha = False
    for j in range(7):
        qd_task[j] = qd[j] - qd_alpha[j]
        if qd_alpha[j] != 0.0:
            moving_alpha = True
    ends = _ends(geom, q)
    vel = _end_velocities(geom, q, qd_task)
    v_alpha = np.zeros((5, 3))
    if moving_alpha:
        elbow = _end_velocities(geom, q, qd_alpha)
        for x in range(3):
            v_alpha[2, x] = elbow[2, x]
    sep = np.empty((4, n_k))
    towards = np.empty((4, n_k))
    towards_alpha = np.zeros((4, n_k))
    c_p = np.empty((4, n_k, 3))
    c_q = np.empty((4, n_k, 3))
    for i in range(4):
        p0, p1 = ends[i], ends[i + 1]
        for k in range(n_k):
            h0, h1 = humans[k, 0], humans[k, 1]
            u, t, dist = segment_segment(p0, p1, h0, h1)
            for x in range(3):
                c_p[i, k, x] = p0[x] + u * (p1[x] - p0[x])
                c_q[i, k, x] = h0[x] + t * (h1[x] - h0[x])
            sep[i, k] = dist - radii[i] - r_h[k]
            touching = dist <= COINCIDENT
            den = 1.0 if touching else dist
            n0 = (c_q[i, k, 0] - c_p[i, k, 0]) / den
            n1 = (c_q[i, k, 1] - c_p[i, k, 1]) / den
            n2 = (c_q[i, k, 2] - c_p[i, k, 2]) / den
            w = 1.0 - u
            v0 = w * vel[i, 0] + u * vel[i + 1, 0]
            v1 = w * vel[i, 1] + u * vel[i + 1, 1]
            v2 = w * vel[i, 2] + u * vel[i + 1, 2]
            if touching:
                tt = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
            else:
                tt = v0 * n0 + v1 * n1 + v2 * n2
            ta = 0.0
            if moving_alpha:
                a0 = w * v_alpha[i, 0] + u * v_alpha[i + 1, 0]
                a1 = w * v_alpha[i, 1] + u * v_alpha[i + 1, 1]
                a2 = w * v_alpha[i, 2] + u * v_alpha[i + 1, 2]
                if touching:
                    ta = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
                else:
                    ta = a0 * n0 + a1 * n1 + a2 * n2
            towards_alpha[i, k] = ta
            towards[i, k] = tt + ta
    t_s = np.empty(4)
    sweep = np.empty(4)
    for i in range(4):
        ts = 0.0
        sw = 0.0
        for j in range(7):
            aq = abs(qd_task[j])
            cand = aq / (eta * max_acc[j]) if levers[i, j] > 0.0 else 0.0
            ts = max(ts, cand)
            sw += levers[i, j] * aq
        if sw > 0.0:
            ts = max(ts, min_t)
        t_s[i] = ts
        sweep[i] = sw
    t_alpha = 0.0
    if moving_alpha:
        share = 1.0 - eta
        if share <= 0.0:
            t_alpha = np.inf
        else:
            for j in range(7):
                t_alpha = max(t_alpha, abs(qd_alpha[j]) / (share * max_acc[j]))
    s_h = np.empty((4, n_k))
    s_r = np.empty((4, n_k))
    s_s = np.empty((4, n_k))
    s_p = np.empty((4, n_k))
    worst = -1
    slack = np.inf
    for i in range(4):
        for k in range(n_k):
            ss = 0.5 * t_s[i] * sweep[i]
            tp = t_s[i]
            if moving_alpha and towards_alpha[i, k] > STILL:
                ss = ss + 0.5 * t_alpha * towards_alpha[i, k]
                tp = max(tp, t_alpha)
            s_s[i, k] = ss
            s_h[i, k] = v_h * (t_r + tp)
            s_r[i, k] = max(towards[i, k], 0.0) * t_r
            s_p[i, k] = s_h[i, k] + s_r[i, k] + ss + const
            d = sep[i, k] - s_p[i, k]
            if worst < 0 or d < slack:
                worst = i * n_k + k
                slack = d
    return sep, s_p, towards, s_h, s_r, s_s, t_s, c_p, c_q, towards_alpha, t_alpha, worst, slack


@_jit
def arm_angle_yx(geom, q):
    """The two arguments ``(y, x)`` of the arctangent that is
    :func:`~elbowroom.kinematics.closed_form.arm_angle` of one joint vector (the same
    operations: the reference direction, the elbow's component normal to the
    shoulder-wrist axis). The caller takes ``np.arctan2(y, x)``: numpy's arctangent
    rounds differently from the C library's in the last bit (measured: 7 % of random
    joint vectors), and the arm angle is the supervisor's state."""
    kp = key_points(geom, q)
    x0, x1, x2 = kp[2, 0] - kp[0, 0], kp[2, 1] - kp[0, 1], kp[2, 2] - kp[0, 2]
    nx = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    u0, u1, u2 = x0 / nx, x1 / nx, x2 / nx
    # _reference_direction
    v0, v1, v2 = -u2 * u0, -u2 * u1, -u2 * u2
    v2 += 1.0
    n0 = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    if n0 < SINGULAR_TOL:
        v0, v1, v2 = -u0 * u0, -u0 * u1, -u0 * u2
        v0 += 1.0
    nv = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    v0, v1, v2 = v0 / nv, v1 / nv, v2 / nv
    e0, e1, e2 = kp[1, 0] - kp[0, 0], kp[1, 1] - kp[0, 1], kp[1, 2] - kp[0, 2]
    eu = e0 * u0 + e1 * u1 + e2 * u2
    e0, e1, e2 = e0 - eu * u0, e1 - eu * u1, e2 - eu * u2
    c0, c1, c2 = v1 * e2 - v2 * e1, v2 * e0 - v0 * e2, v0 * e1 - v1 * e0
    y = c0 * u0 + c1 * u1 + c2 * u2
    xx = v0 * e0 + v1 * e1 + v2 * e2
    return y, xx


@_jit
def elbow_speed(geom, q, qd_alpha):
    """Speed of the elbow under the joint velocity ``qd_alpha`` (central differences of
    its position, as ``BrakingPlan.elbow_stop_ok``), m/s."""
    hi = np.empty(7)
    lo = np.empty(7)
    for j in range(7):
        step = FD_STEP * qd_alpha[j]
        hi[j] = q[j] + step
        lo[j] = q[j] - step
    a = key_points(geom, hi)[1]
    b = key_points(geom, lo)[1]
    dx, dy, dz = a[0] - b[0], a[1] - b[1], a[2] - b[2]
    return math.sqrt(dx * dx + dy * dy + dz * dz) / (2.0 * FD_STEP)


@_jit
def separation_rule(sep, s_p, sep_before, s_p_before, tol):
    """No pair enters its protective distance (S_p, (4, K) arrays), and no pair inside
    it gets closer than before (``Supervisor._sep_ok``)."""
    for i in range(sep.shape[0]):
        for k in range(sep.shape[1]):
            inside = sep[i, k] < s_p[i, k] - tol
            entering = sep_before[i, k] >= s_p_before[i, k]
            closer = sep[i, k] < sep_before[i, k] - tol
            if inside and (entering or closer):
                return False
    return True


@_jit
def margin_rule(m, m_before, tol):
    """No negative margin (K,) lower than before (``Supervisor._margin_ok``)."""
    for k in range(m.shape[0]):
        if m[k] < 0.0 and m[k] < m_before[k] - tol:
            return False
    return True


@_jit
def element_margins(geom, q, segs, radius, r_min, r_max):
    """Safety-volume margin of each element at the key points of ``q``: (K,), m
    (``segment_margin(...).margin``; ``radius`` (K,) subtracted, zeros for none)."""
    kp = key_points(geom, q)
    ps, pe, pw = kp[0], kp[1], kp[2]
    out = np.empty(segs.shape[0])
    for k in range(segs.shape[0]):
        out[k] = segment_margin(ps, pe, pw, segs[k, 0], segs[k, 1], r_min, r_max)[0] - radius[k]
    return out


@_jit
def admissible_code(q, q_prev, qd_prev, dt, lower, upper, max_speed, max_acc):
    """:func:`~elbowroom.ssm.scaling.admissible`'s first violated limit as a code
    (:data:`OK`, :data:`NONFINITE`, ...), the checks in the same order."""
    for j in range(7):
        if not math.isfinite(q[j]):
            return NONFINITE
    for j in range(7):
        if q[j] < lower[j] - LIMIT_TOL or q[j] > upper[j] + LIMIT_TOL:
            return POSITION
    qd = np.empty(7)
    for j in range(7):
        qd[j] = (q[j] - q_prev[j]) / dt
    for j in range(7):
        if abs(qd[j]) > max_speed[j] * (1.0 + LIMIT_TOL):
            return SPEED
    for j in range(7):
        if abs(qd[j] - qd_prev[j]) > max_acc[j] * dt * (1.0 + LIMIT_TOL):
            return ACCELERATION
    for j in range(7):
        v = qd[j]
        brake = abs(v) * dt + v * v / (2.0 * max_acc[j])
        if v > 0.0:
            room = upper[j] - q[j]
        elif v < 0.0:
            room = q[j] - lower[j]
        else:
            room = np.inf
        if room - brake < -LIMIT_TOL:
            return STOPPING
    return OK


@_jit
def _slerp_rows(quat, rotvec, w, out):
    """``elbowroom.ssm.scaling._slerp_matrix`` into ``out[:3, :3]`` (the same operations)."""
    vx, vy, vz = w * rotvec[0], w * rotvec[1], w * rotvec[2]
    angle = math.sqrt(vx * vx + vy * vy + vz * vz)
    if angle <= SMALL_ANGLE:
        a2 = angle * angle
        scale = 0.5 - a2 / 48.0 + a2 * a2 / 3840.0
    else:
        scale = math.sin(0.5 * angle) / angle
    bx, by, bz, bw = scale * vx, scale * vy, scale * vz, math.cos(0.5 * angle)
    ax, ay, az, aw = quat[0], quat[1], quat[2], quat[3]
    x = aw * bx + bw * ax + (ay * bz - az * by)
    y = aw * by + bw * ay + (az * bx - ax * bz)
    z = aw * bz + bw * az + (ax * by - ay * bx)
    r = aw * bw - (ax * bx + ay * by + az * bz)
    n = math.sqrt(x * x + y * y + z * z + r * r)
    x, y, z, r = x / n, y / n, z / n, r / n
    x2, y2, z2, r2 = x * x, y * y, z * z, r * r
    xy, zr, xz, yr, yz, xr = x * y, z * r, x * z, y * r, y * z, x * r
    out[0, 0], out[0, 1], out[0, 2] = x2 - y2 - z2 + r2, 2.0 * (xy - zr), 2.0 * (xz + yr)
    out[1, 0], out[1, 1], out[1, 2] = 2.0 * (xy + zr), -x2 + y2 - z2 + r2, 2.0 * (yz - xr)
    out[2, 0], out[2, 1], out[2, 2] = 2.0 * (xz - yr), 2.0 * (yz + xr), -x2 - y2 + z2 + r2


@_jit
def path_pose(times, poses, quats, rotvecs, s):
    """:meth:`~elbowroom.ssm.scaling.TaskPath.pose` at task time ``s``: (4, 4).

    ``times`` (N,) with N >= 2, ``poses`` (N, 4, 4), ``quats`` (N - 1, 4) and
    ``rotvecs`` (N - 1, 3): the path's per-interval start quaternions and Slerp's
    rotation vectors."""
    n = times.shape[0]
    s = min(max(s, times[0]), times[n - 1])
    i = np.searchsorted(times, s, side="right") - 1
    i = min(max(i, 0), n - 2)
    t0, t1 = times[i], times[i + 1]
    w = (s - t0) / (t1 - t0)
    if w <= 0.0:
        return poses[i].copy()
    if w >= 1.0:
        return poses[i + 1].copy()
    out = np.eye(4)
    _slerp_rows(quats[i], rotvecs[i], w, out)
    for x in range(3):
        out[x, 3] = (1.0 - w) * poses[i, x, 3] + w * poses[i + 1, x, 3]
    return out


@_jit
def ik_at(times, poses, quats, rotvecs, s, geom, alpha, config, lower, upper, ref, has_ref):
    """The joints at task time ``s`` and arm angle ``alpha`` (``Supervisor._ik``).

    Returns ``(status, q)``: ``status`` -1 where the pose fails the compiled pose
    check (the caller runs ``Robot.ik_q``'s reference path), else the IK status; ``q``
    (7,) unwrapped by whole turns towards ``ref`` where ``has_ref``."""
    pose = path_pose(times, poses, quats, rotvecs, s)
    status, qt, _ = checked_ik(geom, pose, pose, alpha, config, lower, upper)
    q = np.empty(7)
    for j in range(7):
        q[j] = qt[j]
    if has_ref:
        for j in range(7):
            q[j] = q[j] - 2.0 * np.pi * np.rint((q[j] - ref[j]) / (2.0 * np.pi))
    return status, q


@_jit
def grid_commands(
    times, poses, quats, rotvecs, s, geom, alphas, config, lower, upper, ref, has_ref,
    q_prev, qd_prev, dt, max_speed, max_acc,
):  # fmt: skip
    """:func:`ik_at` at task time ``s`` for every arm angle of ``alphas`` (n,), and
    :func:`admissible_code` of each reachable one after ``q_prev`` (at ``qd_prev``).

    Returns ``status`` (n,) (:func:`ik_at`'s), ``q`` (n, 7), ``code`` (n,) (-1 where
    not reachable or the pose check refused it)."""
    n = alphas.shape[0]
    status = np.empty(n, dtype=np.int64)
    qs = np.empty((n, 7))
    codes = np.full(n, -1, dtype=np.int64)
    for i in range(n):
        st, q = ik_at(
            times, poses, quats, rotvecs, s, geom, alphas[i], config, lower, upper, ref, has_ref
        )
        status[i] = st
        qs[i] = q
        if st >= 0 and st != UNREACHABLE:
            codes[i] = admissible_code(q, q_prev, qd_prev, dt, lower, upper, max_speed, max_acc)
    return status, qs, codes


@_jit
def elbow_plan(
    times, poses, quats, rotvecs, duration, geom, config, lower, upper, ref, has_ref,
    ts, alpha, w, t_a, t_p, s_next, rate, rest, veto_tol,
    humans, radii, r_h, levers, max_acc, eta, v_h, t_r, const,
    prev_sep, prev_m, radius, r_min, r_max,
):  # fmt: skip
    """The poses of the elbow's planned stop, one per entry of ``ts`` (s): 1 where
    every one keeps the rule (no pair closer than at the pose before while inside
    ``rest``; no negative margin lower), 0 where one does not or is unreachable, -1
    where a pose fails the compiled pose check (the caller runs the reference loop).
    ``prev_sep`` (4, K) and ``prev_m`` (K,): S and the margins at the command."""
    zeros = np.zeros(7)
    for t in ts:
        a_t = alpha + w * (t - 0.5 * t * t / t_a)
        tp = min(t, t_p)
        s_t = s_next + (rate * (tp - 0.5 * tp * tp / t_p) if t_p > 0.0 else 0.0)
        status, q_t = ik_at(
            times, poses, quats, rotvecs, min(s_t, duration), geom, a_t, config, lower,
            upper, ref, has_ref,
        )  # fmt: skip
        if status < 0:
            return -1
        if status == UNREACHABLE:
            return 0
        sep_t = separation_arrays(
            geom, q_t, zeros, zeros, humans, radii, r_h, levers, max_acc, eta, 0.0, v_h, t_r,
            const,
        )[0]  # fmt: skip
        for i in range(4):
            for k in range(humans.shape[0]):
                if sep_t[i, k] < prev_sep[i, k] - veto_tol and sep_t[i, k] < rest:
                    return 0
        m_t = element_margins(geom, q_t, humans, radius, r_min, r_max)
        for k in range(m_t.shape[0]):
            if m_t[k] < 0.0 and m_t[k] < prev_m[k] - veto_tol:
                return 0
        prev_sep = sep_t
        prev_m = m_t
    return 1


@_jit
def elbow_stop(
    times, poses, quats, rotvecs, duration, geom, config, lower, upper, ref, has_ref,
    q, qd_alpha, alpha, alpha_last, dt, s_next, rate, d_rate, rate_last,
    humans, radii, r_h, levers, max_acc, eta, v_h, t_r, intrusion, h_unc, r_unc,
    after_sep, after_sp, radius, r_min, r_max, veto_tol, plan_samples, lipschitz, hold_tol,
):  # fmt: skip
    """``BrakingPlan.elbow_stop_ok`` for a moving elbow near elements (the same
    operations; its early returns are the caller's): 1 the stop plan holds, 0 it does
    not, -1 a pose the compiled pose check refuses (the caller runs the reference)."""
    w = (alpha - alpha_last) / dt
    # alpha_stopping_time
    share = 1.0 - eta
    if share <= 0.0:
        return 0  # an elbow that cannot be stopped in the plan: T_alpha = inf
    t_a = 0.0
    for j in range(7):
        t_a = max(t_a, abs(qd_alpha[j]) / (share * max_acc[j]))
    if not math.isfinite(t_a):
        return 0
    rest = v_h * (t_r + t_a) + intrusion + h_unc
    rest += r_unc
    v_elbow = elbow_speed(geom, q, qd_alpha)
    arc = 0.5 * t_a * v_elbow
    m_now = element_margins(geom, q, humans, radius, r_min, r_max)
    t_p = rate / d_rate * dt if rate > 0.0 else 0.0
    n_k = humans.shape[0]
    s_min = np.inf
    for i in range(1, 3):
        for k in range(n_k):
            s_min = min(s_min, after_sep[i, k])
    if s_min - arc >= rest:
        s_end = min(s_next + 0.5 * rate * t_p, duration)
        status, q_end = ik_at(
            times, poses, quats, rotvecs, s_end, geom, alpha + 0.5 * w * t_a, config, lower,
            upper, ref, has_ref,
        )  # fmt: skip
        if status < 0:
            return -1
        if status == UNREACHABLE:
            return 0
        m_end = element_margins(geom, q_end, humans, radius, r_min, r_max)
        for k in range(n_k):
            if m_end[k] < 0.0 and m_end[k] < m_now[k] - veto_tol:
                return 0
        return 1
    reach = (v_h + v_elbow) * dt
    near = False
    for i in range(1, 3):
        for k in range(n_k):
            if after_sep[i, k] - reach < after_sp[i, k]:
                near = True
    for k in range(n_k):
        if m_now[k] - lipschitz * reach < 0.0:
            near = True
    if near:
        resting = rate == 0.0 and rate_last == 0.0
        t_hold = 0.0
        for j in range(7):
            t_hold = max(t_hold, abs(qd_alpha[j]) / max_acc[j])
        if (t_hold if resting else t_a) > dt * (1.0 + hold_tol):
            return 0
    n = min(max(1, math.ceil(t_a / dt)), plan_samples)
    # np.linspace(t_a / n, t_a, n), as numpy computes it.
    start = t_a / n
    ts = np.empty(n)
    if n == 1:
        ts[0] = start
    else:
        step = (t_a - start) / (n - 1)
        for i in range(n):
            ts[i] = i * step + start
        ts[n - 1] = t_a
    return elbow_plan(
        times, poses, quats, rotvecs, duration, geom, config, lower, upper, ref, has_ref,
        ts, alpha, w, t_a, t_p, s_next, rate, rest, veto_tol,
        humans, radii, r_h, levers, max_acc, eta, v_h, t_r, intrusion + h_unc + r_unc,
        after_sep, m_now, radius, r_min, r_max,
    )  # fmt: skip


@_jit
def command_rules(
    times, poses, quats, rotvecs, duration, geom, config, lower, upper, ref,
    q, qd, qd_alpha, alpha, alpha_last, dt, s_next, rate, d_rate, rate_last, t_stop,
    humans, radii, r_h, levers, max_acc, eta, v_h, t_r, intrusion, h_unc, r_unc,
    before_sep, before_sp, m_before, radius, r_min, r_max, veto_tol, plan_samples,
    lipschitz, hold_tol, entering_ok, qa, check_end, free,
):  # fmt: skip
    """S and S_p of the command ``q`` (moving at ``qd``, arm-angle part ``qd_alpha``,
    task stopping time ``t_stop``) and its rules, in the order of ``RateCheck.at``:

    1. the separation rule against the last command (``before_sep``, ``before_sp``):
       ``Supervisor._sep_ok``, or with ``entering_ok`` only "no pair inside closer";
    2. the margin rule (``m_before``);
    3. with ``check_end`` (a moving task near elements): where a pair is inside or a
       margin negative, the braking stop's end pose ``qa`` brings no inside pair closer
       and lowers no negative margin;
    4. with ``free`` and a moving elbow: :func:`elbow_stop`.

    Returns ``(code, arrays)``: code 1 all hold, 0 one does not, -1 the elbow plan met a
    pose the compiled pose check refuses (the caller runs the reference plan; 1-3 held);
    ``arrays`` :func:`separation_arrays`' result at ``q``."""
    const = intrusion + h_unc + r_unc
    res = separation_arrays(
        geom, q, qd, qd_alpha, humans, radii, r_h, levers, max_acc, eta, t_stop, v_h, t_r, const
    )
    sep, s_p = res[0], res[1]
    n_k = humans.shape[0]
    if not entering_ok:
        if not separation_rule(sep, s_p, before_sep, before_sp, veto_tol):
            return 0, res
    else:
        for i in range(4):
            for k in range(n_k):
                if sep[i, k] < s_p[i, k] - veto_tol and sep[i, k] < before_sep[i, k] - veto_tol:
                    return 0, res
    m = element_margins(geom, q, humans, radius, r_min, r_max)
    if not margin_rule(m, m_before, veto_tol):
        return 0, res
    if check_end:
        any_inside = False
        for i in range(4):
            for k in range(n_k):
                if sep[i, k] < s_p[i, k] - veto_tol:
                    any_inside = True
        m_neg = False
        for k in range(m_before.shape[0]):
            if m_before[k] < 0.0:
                m_neg = True
        if any_inside or m_neg:
            zeros = np.zeros(7)
            end = separation_arrays(
                geom, qa, zeros, zeros, humans, radii, r_h, levers, max_acc, eta, 0.0, v_h,
                t_r, const,
            )[0]  # fmt: skip
            for i in range(4):
                for k in range(n_k):
                    inside = sep[i, k] < s_p[i, k] - veto_tol
                    if inside and end[i, k] < before_sep[i, k] - veto_tol:
                        return 0, res
            if m_neg:
                m_a = element_margins(geom, qa, humans, radius, r_min, r_max)
                if not margin_rule(m_a, m_before, veto_tol):
                    return 0, res
    moving = False
    for j in range(7):
        if qd_alpha[j] != 0.0:
            moving = True
    if free and n_k > 0 and moving:
        code = elbow_stop(
            times, poses, quats, rotvecs, duration, geom, config, lower, upper, ref, True,
            q, qd_alpha, alpha, alpha_last, dt, s_next, rate, d_rate, rate_last,
            humans, radii, r_h, levers, max_acc, eta, v_h, t_r, intrusion, h_unc, r_unc,
            sep, s_p, radius, r_min, r_max, veto_tol, plan_samples, lipschitz, hold_tol,
        )  # fmt: skip
        return code, res
    return 1, res


@_jit
def stoppable(sep, s_p, qd, rate, max_acc, dt, veto_tol):
    """``RateCheck.stoppable``: with the task moving (``rate > 0``) and a pair inside its
    protective distance (``sep < s_p - veto_tol``), every joint speed ``|qd|`` is at
    most ``max_acc * dt`` (the pose can be held at the next cycle)."""
    if rate <= 0.0:
        return True
    inside = False
    for i in range(sep.shape[0]):
        for k in range(sep.shape[1]):
            if sep[i, k] < s_p[i, k] - veto_tol:
                inside = True
    if not inside:
        return True
    for j in range(7):
        if abs(qd[j]) > max_acc[j] * dt:
            return False
    return True


@_jit
def grid_search(
    times, poses, quats, rotvecs, duration, geom, config, lower, upper, ref,
    order, qs, allowed, alphas, q_task, has_task, alpha_last, dt, s_next, rate, d_rate,
    rate_last, t_stop, humans, radii, r_h, levers, max_acc, eta, v_h, t_r, intrusion,
    h_unc, r_unc, before_sep, before_sp, m_before, radius, r_min, r_max, veto_tol,
    plan_samples, lipschitz, hold_tol, entering_ok, free,
):  # fmt: skip
    """The first index of ``order`` whose command ``qs[i]`` is ``allowed`` (admissible)
    and passes :func:`command_rules` (``FinalCommand.choose``'s ``safe``): its index,
    -1 where none does, ``-2 - i`` where the elbow plan at ``i`` met a pose the compiled
    pose check refuses (the caller searches with the reference). The arm-angle part of
    each command's velocity is ``(q - q_task) / dt`` (``Supervisor._alpha_part``: zero
    for the last arm angle ``alpha_last`` or without ``has_task``; ``free`` only decides
    whether the elbow's stop plan is checked)."""
    zeros = np.zeros(7)
    for idx in order:
        if not allowed[idx]:
            continue
        q = qs[idx]
        qd = np.empty(7)
        qd_alpha = np.zeros(7)
        moving = alphas[idx] != alpha_last and has_task
        for j in range(7):
            qd[j] = (q[j] - ref[j]) / dt
            if moving:
                qd_alpha[j] = (q[j] - q_task[j]) / dt
        code, res = command_rules(
            times, poses, quats, rotvecs, duration, geom, config, lower, upper, ref,
            q, qd, qd_alpha, alphas[idx], alpha_last, dt, s_next, rate, d_rate, rate_last,
            t_stop, humans, radii, r_h, levers, max_acc, eta, v_h, t_r, intrusion, h_unc,
            r_unc, before_sep, before_sp, m_before, radius, r_min, r_max, veto_tol,
            plan_samples, lipschitz, hold_tol, entering_ok, zeros, False, free,
        )  # fmt: skip
        if code >= 0 and not entering_ok and not stoppable(res[0], res[1], qd, rate, max_acc,
                                                           dt, veto_tol):  # fmt: skip
            continue
        if code == 1:
            return idx
        if code < 0:
            return -2 - idx
    return -1
