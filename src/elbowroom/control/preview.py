r"""The exact method's task-preview check: near a shoulder or wrist singularity, keep only
arm angles from which the task's planned poses can be followed within the joint speeds.

:meth:`ExactMethod.refine <elbowroom.control.exact.ExactMethod.refine>` is the entry
point (``Avoider.step(..., preview=...)``, flag ``"previewed"``): the preview's poses
every PREVIEW_STEP s over PREVIEW_HORIZON s (:func:`preview_flanges`), and, where the
elbow's current arm angle comes within PREVIEW_WATCH rad of q2 = 0 or q6 = 0 over them,
the arm angle nearest the command from which they can be followed
(:func:`viable_arm_angle`). On a grid of PREVIEW_GRID arm angles within +-PREVIEW_WIDTH
of the current one, with :math:`q_h(\alpha)` the IK of preview point :math:`h`
(:func:`_grid_ik`), a backward recursion from the last point marks the viable angles

.. math::

    V_H = \{\alpha : q_H(\alpha)\ \text{reachable}\}, \qquad
    V_h = \{\alpha : \exists \beta \in V_{h+1},\
          |q_{h+1}(\beta) - q_h(\alpha)| \le \dot q_{max}\,\delta\},

(per joint, angles wrapped; :math:`\delta` the points' spacing, the point :math:`h = 0`
the current target pose), and a command :math:`\alpha \in V_0` must also be within
:math:`\dot q_{max}\,\Delta t` of the last command (:func:`_viable_first`, compiled in
``_kernels/fastdp``; :func:`_viable_first_numpy` its reference).
"""

from __future__ import annotations

import numpy as np

from .._checks import as_float_array
from ..errors import InputError
from ..kinematics import closed_form as _k
from ..safety.arcs import wrap_angle

__all__ = [
    "PREVIEW_GRID",
    "PREVIEW_HORIZON",
    "PREVIEW_STEP",
    "PREVIEW_WATCH",
    "PREVIEW_WIDTH",
    "preview_flanges",
    "viable_arm_angle",
]

#: Exact method with a task preview (``step(..., preview=...)``): the horizon (s), the
#: spacing of its points (s), the watch distance from q2 = 0 or q6 = 0 at the current
#: arm angle that starts the check (rad), and the grid of arm angles (+-width, rad).
PREVIEW_HORIZON = 1.5
PREVIEW_STEP = 0.05
PREVIEW_WATCH = 0.35
PREVIEW_WIDTH = 0.6
PREVIEW_GRID = 61


def preview_flanges(robot, dt, strict, preview, flags):
    """The preview's flange poses at the horizon points (n, 4, 4) and their spacing
    (s), or None (no point within the horizon; a malformed preview: flag
    ``"bad_preview"``, or raised with ``strict``)."""
    try:
        pv = as_float_array(preview, "preview", (4, 4))
        if pv.ndim != 3 or pv.shape[0] < 1:
            raise InputError(f"preview: expected shape (H, 4, 4), got {pv.shape}")
    except InputError:
        if strict:
            raise
        flags.append("bad_preview")
        return None
    stride = max(1, round(PREVIEW_STEP / dt))
    count = max(1, int(PREVIEW_HORIZON / (stride * dt)))
    pts = pv[stride - 1 :: stride][:count]
    if not len(pts):
        return None
    return robot._flange(pts), stride * dt


def viable_arm_angle(robot, config, dt, q_last, flange, ahead, alpha_prev, alpha_f):
    """The arm angle nearest ``alpha_f`` (within +-PREVIEW_WIDTH of ``alpha_prev``)
    from which the previewed poses can be followed within the joint speed limits,
    or None (nothing to change, or no such angle).

    Runs only where the elbow's current arm angle comes within PREVIEW_WATCH rad of
    a shoulder or wrist singularity (q2 or q6 near 0) over the preview. A backward
    recursion over a grid of PREVIEW_GRID angles: an angle is viable at a horizon
    point if its joints can reach a viable angle at the next point within the
    speed limits; the command must also be reachable from the last one, ``q_last``,
    in ``dt``. ``ahead``: :func:`preview_flanges`'s poses and spacing.
    """
    pts, spacing = ahead
    geom, cfg = robot.geometry, config
    if not _near_singularity(geom, pts, alpha_prev, cfg):
        return None
    alphas = alpha_prev + np.linspace(-PREVIEW_WIDTH, PREVIEW_WIDTH, PREVIEW_GRID)
    poses = np.concatenate([np.asarray(flange, dtype=float)[None], pts])
    qg, sg = _grid_ik(geom, poses, alphas, cfg)
    valid = sg != _k.IKStatus.UNREACHABLE
    qg = np.where(valid[..., None], qg, 0.0)
    step_lim = robot.max_speed * spacing
    first_lim = robot.max_speed * dt
    cand = _viable_first(qg, valid, step_lim, np.asarray(q_last, float), first_lim)
    if not cand.any():
        return None
    here = np.abs(alphas - alpha_f)
    i = int(np.argmin(np.where(cand, here, np.inf)))
    # Keep the request when it is itself viable (between grid angles).
    j = int(np.argmin(here))
    if cand[j] and here[j] <= 0.5 * (alphas[1] - alphas[0]):
        return None
    return float(alphas[i])


def _near_singularity(geom, flanges, alpha, config) -> bool:
    """True if the IK at ``alpha`` of some reachable pose of ``flanges`` (n, 4, 4) has
    ``|q2|`` or ``|q6|`` below PREVIEW_WATCH (one compiled loop,
    ``fastdp.preview_near``, when numba is there)."""
    from .._kernels import load

    kern = load("fastdp")
    if kern is not None:
        flat = np.require(flanges, np.float64, ("C", "W"))
        return bool(kern.preview_near(geom, flat, float(alpha), int(config), PREVIEW_WATCH))
    q_here, st = _grid_ik(geom, flanges, np.full(1, alpha), config)
    ok = st[:, 0] != _k.IKStatus.UNREACHABLE
    return bool(ok.any() and np.min(np.abs(q_here[ok, 0][:, [1, 5]])) < PREVIEW_WATCH)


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
