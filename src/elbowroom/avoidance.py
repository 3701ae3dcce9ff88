r"""Collision avoidance by the arm angle: the paper's Algorithm 1, corrected.

The avoider runs once per control cycle (sample time ``dt``). For the paper's
method (Simas and Di Gregorio 2022, section 4.3 and Algorithm 1):

1. Solve the IK at the preferred arm angle :math:`\alpha_p` (0: the paper's
   reference plane) and take the referential links :math:`P_sP_e` and
   :math:`P_eP_w` of that posture.
2. Find the obstacle point :math:`P_c` nearest to those links (obstacles are
   points or segments, e.g. a human arm as shoulder-elbow and elbow-hand).
3. Test it against the safety volume (:class:`~elbowroom.safety.SafetyVolume`):
   upper-arm cone, forearm cone, elbow sphere. If no solid is violated,
   :math:`\alpha_c = \alpha_p` and :math:`d_{mc} = 0`.
4. Otherwise take, among the violated solids, the one with the smallest
   measured distance; :math:`d_{mc}` is its *allowed* distance and
   :math:`P_{col}` its axis point nearest :math:`P_c` (:math:`P_{c1}`,
   :math:`P_e` or :math:`P_{c2}`).
5. :math:`\alpha_c = \alpha_p + \delta`, the smallest rotation of the arm about the
   shoulder-wrist axis :math:`u` that puts :math:`P_{col}` at distance
   :math:`d_{mc}` from :math:`P_c`. With :math:`h` the axial offset of the two
   points and :math:`r_x`, :math:`r_c` their distances from the axis,

   .. math::

       \|X(\phi) - P_c\|^2 = h^2 + r_x^2 + r_c^2 - 2 r_x r_c \cos\phi,\qquad
       \cos\phi^* = \frac{h^2 + r_x^2 + r_c^2 - d_{mc}^2}{2 r_x r_c},

   and :math:`\delta = \beta - \operatorname{sign}(\beta)\,\phi^*`, with
   :math:`\beta` the angle of :math:`P_c` about :math:`u` seen from
   :math:`P_{col}` (the paper's :math:`\alpha_c = \gamma - \beta`, Eq. 19).
6. Smooth with the critically damped filter (Eq. 3) and solve the IK at
   :math:`\alpha_f`.

Differences to the paper (errata of its Algorithm 1 and Eq. 16-19)
------------------------------------------------------------------
- Eq. 16 is 0/0 as printed when :math:`P_{c1} = P_s`; the plain projection
  parameter is used.
- Algorithm 1's forearm radius :math:`d_{m2}` swaps :math:`d_{cmin}` and
  :math:`d_{cmax}`; Eq. 17 (large radius at the elbow) is used.
- Algorithm 1 tests the forearm only in an ``elseif`` (skipped whenever the
  upper-arm projection is inside its link) and compares with :math:`d_a` even
  when it is undefined; here all three solids are evaluated, as the text of
  section 4.3 asks.
- Algorithm 1 stores the *measured* distance :math:`d_b` as :math:`d_{mc}` for the
  elbow sphere, which asks for no motion; the allowed distance
  :math:`d_{cmax}` is used.
- Eq. 19 uses :math:`k_1 = \|P_{col} - P_{cu}\|`, which mixes the axial offset
  :math:`h` into the radius, and a 3-D angle for :math:`\beta`; it is exact only
  for :math:`h = 0`. The exact relation above is used (the printed formula is
  kept as :func:`paper_printed_rotation` for comparison).
- The acos argument is clamped: beyond -1 no rotation reaches :math:`d_{mc}`
  and the arm goes to the opposite side (:math:`\phi^* = \pi`), flagged
  ``unclearable``; when :math:`P_c` or :math:`P_{col}` lies on the
  shoulder-wrist axis the rotation cannot change the distance and
  :math:`\delta = 0`, flagged ``unclearable``.
- When :math:`P_c` lies in the arm plane (:math:`g = 0`, Eq. 20-21, so
  :math:`\beta = 0`) the direction is undefined: the side chosen at the previous
  step is kept (initially the positive side of :math:`\beta`, i.e.
  :math:`\delta = -\phi^*`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from . import _fastgeom
from . import kinematics as _k
from ._checks import as_float_array, as_pose, finite_scalar, positive_scalar
from .arcs import TWO_PI, ArcSet, wrap_angle
from .errors import ConfigError, InputError
from .feasible import (
    alpha_rate_bound,
    exact_target,
    feasible_set,
    joint_limit_arcs_by_joint,
)
from .filter import CriticallyDampedFilter
from .geometry import as_obstacles
from .robot import Robot, _fast_rows
from .safety import SafetyVolume

__all__ = [
    "AXIS_TOL",
    "Avoider",
    "ObstacleFrame",
    "StepResult",
    "algorithm1",
    "paper_printed_rotation",
    "rotation_to_clear",
]

#: A point closer than this to the shoulder-wrist axis cannot be moved away from
#: (or towards) anything by the arm angle; 1 um is far below any sensor's noise.
AXIS_TOL = 1e-6

#: Codes of the solid that triggered avoidance (``-1``: none).
SOLID_NONE, SOLID_UPPER, SOLID_FORE, SOLID_SPHERE = -1, 0, 1, 2


def _decompose(x, shoulder, u):
    rel = x - shoulder
    h = np.sum(rel * u, axis=-1)
    radial = rel - h[..., None] * u
    return h, radial, np.linalg.norm(radial, axis=-1)


def rotation_to_clear(p_col, p_c, shoulder, wrist, required, side_hint=1.0):
    r"""Smallest rotation about the shoulder-wrist axis that clears an obstacle point.

    Parameters
    ----------
    p_col : array, shape (..., 3)
        Robot point to move (it rotates with the arm angle), base frame, m.
    p_c : array, shape (..., 3)
        Obstacle point, base frame, m.
    shoulder, wrist : array, shape (..., 3)
        :math:`P_s`, :math:`P_w`; the axis is :math:`u = (P_w - P_s)/\|P_w - P_s\|`.
    required : array, shape (...)
        Required distance :math:`d_{mc}`, m.
    side_hint : array, shape (...)
        Sign used when :math:`\beta = 0` (obstacle in the arm plane).

    Returns
    -------
    delta : array, shape (...)
        Signed rotation, rad (right-hand rule about :math:`u`); 0 where already
        clear or where the rotation cannot help.
    side : array, shape (...)
        The sign of :math:`\beta` used (+1 or -1).
    clearable : array of bool, shape (...)
        False where no rotation reaches the required distance (the result then
        goes to the opposite side, :math:`\phi^* = \pi`) or a point is on the axis.
    tie : array of bool, shape (...)
        True where :math:`\beta = 0` and ``side`` is ``side_hint``.

    Examples
    --------
    A point 0.1 m off the axis, an obstacle at the same height 0.05 m from it on
    the axis' other side... here simply in the arm plane, 0.05 m further out:

    >>> ps, pw = np.zeros(3), np.array([1.0, 0, 0])
    >>> d, side, ok, tie = rotation_to_clear(np.array([0.5, 0.1, 0]), np.array([0.5, 0.15, 0]),
    ...                                 ps, pw, 0.1)
    >>> bool(ok), round(float(np.hypot(0.15 * np.cos(d) - 0.1, 0.15 * np.sin(d))), 12)
    (True, 0.1)
    """
    axis = wrist - shoulder
    u = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    h_x, rad_x, r_x = _decompose(p_col, shoulder, u)
    h_c, rad_c, r_c = _decompose(p_c, shoulder, u)
    on_axis = (r_x < AXIS_TOL) | (r_c < AXIS_TOL)
    denom = np.where(on_axis, 1.0, 2.0 * r_x * r_c)
    dh = h_x - h_c
    cos_phi = (dh * dh + r_x * r_x + r_c * r_c - required * required) / denom
    clearable = (cos_phi >= -1.0) & ~on_axis
    phi = np.arccos(np.clip(cos_phi, -1.0, 1.0))
    beta = np.arctan2(np.sum(np.cross(rad_x, rad_c) * u, axis=-1), np.sum(rad_x * rad_c, axis=-1))
    tie = beta == 0.0
    side = np.where(beta > 0.0, 1.0, np.where(beta < 0.0, -1.0, side_hint))
    delta = beta - side * phi
    delta = np.where(on_axis | (np.abs(beta) >= phi), 0.0, delta)
    return delta, side, clearable, tie


def paper_printed_rotation(p_col, p_c, p_eo, shoulder, wrist, required):
    r"""Eq. 19 exactly as printed: :math:`\alpha_c = \gamma - \beta` (for comparison only).

    :math:`\gamma = \mathrm{atan2}(\mathrm{sign}(g)\sqrt{1-c^2}, c)`,
    :math:`c = (k_1^2 + k_2^2 - d_{mc}^2)/(2 k_1 k_2)`,
    :math:`k_1 = \|P_{col} - P_{cu}\|`, :math:`k_2 = \|P_c - P_{cu}\|`;
    :math:`\beta = \mathrm{atan2}(\mathrm{sign}(g)\sqrt{1-(v_1\cdot v_2)^2}, v_1\cdot v_2)`,
    :math:`v_1 = (P_{eo} - P_{eu})/\|\cdot\|`, :math:`v_2 = (P_c - P_{eu})/\|\cdot\|`,
    :math:`g = ((P_c - P_{cu})\times(P_{col} - P_{cu}))\cdot(P_w - P_s)`.
    The acos argument is clamped to [-1, 1]. It agrees with
    :func:`rotation_to_clear` when :math:`P_{col}`, :math:`P_c` and :math:`P_{eo}`
    share the axial position (:math:`h = 0`); elsewhere it mixes the axial offset
    into the radius (NOTES section 2).
    """
    axis = wrist - shoulder
    u = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    p_cu = shoulder + np.sum((p_c - shoulder) * u, axis=-1, keepdims=True) * u
    p_eu = shoulder + np.sum((p_eo - shoulder) * u, axis=-1, keepdims=True) * u
    k1 = np.linalg.norm(p_col - p_cu, axis=-1)
    k2 = np.linalg.norm(p_c - p_cu, axis=-1)
    c = np.clip((k1 * k1 + k2 * k2 - required * required) / (2.0 * k1 * k2), -1.0, 1.0)
    g = np.sum(np.cross(p_c - p_cu, p_col - p_cu) * axis, axis=-1)
    sg = np.where(g >= 0.0, 1.0, -1.0)
    gamma = np.arctan2(sg * np.sqrt(1.0 - c * c), c)
    v1 = p_eo - p_eu
    v1 = v1 / np.linalg.norm(v1, axis=-1, keepdims=True)
    v2 = p_c - p_eu
    v2 = v2 / np.linalg.norm(v2, axis=-1, keepdims=True)
    dot = np.clip(np.sum(v1 * v2, axis=-1), -1.0, 1.0)
    beta = np.arctan2(sg * np.sqrt(1.0 - dot * dot), dot)
    return gamma - beta


@dataclass(frozen=True)
class Algorithm1Result:
    """Outcome of Algorithm 1 on the evaluation posture (arrays of shape (...)).

    ``solid`` is -1 (nothing imminent), 0 (upper-arm cone), 1 (forearm cone) or
    2 (elbow sphere); ``d_mc`` is the allowed distance of that solid (0 when none,
    as the paper's line 37); ``p_col`` the robot point to move; ``delta`` the
    rotation from the evaluation arm angle; ``side`` the side used; ``clearable``
    False when the arm angle cannot reach ``d_mc``; ``tie`` True where the side came
    from the tie-break.
    """

    imminent: np.ndarray
    solid: np.ndarray
    d_mc: np.ndarray
    distance: np.ndarray
    p_col: np.ndarray
    delta: np.ndarray
    side: np.ndarray
    clearable: np.ndarray
    tie: np.ndarray


def algorithm1(safety: SafetyVolume, shoulder, elbow, wrist, p_c, has_obstacle, side_hint=1.0):
    """Algorithm 1 (corrected) for one obstacle point per item, vectorized over (...).

    Parameters
    ----------
    safety : SafetyVolume
    shoulder, elbow, wrist : array, shape (..., 3)
        Key points of the evaluation posture (arm angle :math:`\\alpha_p`), m.
    p_c : array, shape (..., 3)
        Nearest obstacle point, m.
    has_obstacle : array of bool, shape (...)
        False where there is no obstacle (then nothing is imminent).
    side_hint : array, shape (...)
        Tie-break side (see the module docstring).
    """
    qr = safety.query(shoulder, elbow, wrist, p_c[..., None, :])
    d_a = qr.d_a[..., 0]
    d_b = qr.d_b[..., 0]
    d_c = qr.d_c[..., 0]
    cand = np.stack(
        [
            np.where(qr.violated_upper[..., 0], d_a, np.inf),
            np.where(qr.violated_fore[..., 0], d_c, np.inf),
            np.where(qr.violated_sphere[..., 0], d_b, np.inf),
        ],
        axis=-1,
    )
    imminent = np.isfinite(cand).any(axis=-1) & has_obstacle
    solid = np.where(imminent, np.argmin(cand, axis=-1), SOLID_NONE)
    allowed = np.stack([qr.d_m1[..., 0], qr.d_m2[..., 0], np.full_like(d_b, safety.r_max)], -1)
    idx = np.clip(solid, 0, 2)[..., None]
    d_mc = np.where(imminent, np.take_along_axis(allowed, idx, -1)[..., 0], 0.0)
    distance = np.take_along_axis(np.stack([d_a, d_c, d_b], -1), idx, -1)[..., 0]
    u1 = qr.u1[..., 0, None]
    u2 = qr.u2[..., 0, None]
    p_c1 = shoulder + u1 * (elbow - shoulder)
    p_c2 = elbow + u2 * (wrist - elbow)
    p_col = np.where(
        (solid == SOLID_UPPER)[..., None],
        p_c1,
        np.where((solid == SOLID_FORE)[..., None], p_c2, elbow),
    )
    delta, side, clearable, tie = rotation_to_clear(p_col, p_c, shoulder, wrist, d_mc, side_hint)
    tie = tie & imminent
    delta = np.where(imminent, delta, 0.0)
    side = np.where(imminent, side, side_hint)
    clearable = np.where(imminent, clearable, True)
    return Algorithm1Result(imminent, solid, d_mc, distance, p_col, delta, side, clearable, tie)


@dataclass(frozen=True)
class ObstacleFrame:
    """One obstacle measurement, as a sensor or skeleton tracker delivers it.

    Parameters
    ----------
    elements : array, shape (K, 3) points or (K, 2, 3) segments, base frame, m
        May contain garbage (NaN, Inf, absurd values, keypoints at exactly
        (0, 0, 0)): such elements are dropped and counted by the step.
    timestamp : float, optional
        Time of the measurement, s, on the clock of the ``t`` given to
        :meth:`Avoider.step`. Default: the step's time (fresh).
    confidence : array, shape (K,), optional
        Per-element confidence in [0, 1]; elements at or below the avoider's
        ``min_confidence`` are dropped.
    """

    elements: object
    timestamp: float | None = None
    confidence: object = None


@dataclass(frozen=True)
class StepResult:
    """What one control step commands and why.

    Attributes
    ----------
    q : array, shape (7,)
        Commanded joint angles, rad (the last safe command when ``ok`` is False).
    alpha_c : float
        Avoidance arm angle :math:`\\alpha_c(n)`, rad.
    alpha_f : float
        Filtered arm angle :math:`\\alpha_f(n)` used for ``q``, rad.
    d_mc : float
        Allowed distance of the violated solid, m (0 when nothing is imminent).
    imminent : bool
        A collision was imminent at the evaluation posture.
    p_c, p_col : array, shape (3,)
        Nearest obstacle point and the robot point under imminent collision
        (when not imminent: the elbow), base frame, m.
    solid : int
        -1 none, 0 upper-arm cone, 1 forearm cone, 2 elbow sphere.
    margin : float
        Smallest signed margin (distance - allowed) of every obstacle element
        against the safety volume at the commanded posture, m (inf: no obstacle).
    clearance : float
        Smallest Euclidean distance of every obstacle element to the links
        shoulder-elbow and elbow-wrist at the commanded posture, m (inf: none).
    status : int
        :class:`~elbowroom.kinematics.IKStatus` of the commanded posture.
    ok : bool
        The target pose was solved and ``q`` tracks it.
    feasible : bool
        A collision-free arm angle exists (the paper's method cannot know:
        False only where its rotation cannot reach ``d_mc``).
    stale : bool
        No fresh obstacle data for longer than ``obstacle_timeout``: the avoider
        holds its arm-angle target (conservative mode); the caller should slow
        down or stop.
    dropped : int
        Obstacle elements discarded this step (non-finite, out of range, at the
        origin, low confidence, malformed).
    flags : tuple of str
        Events of this step: ``"obstacles_dropped"``, ``"obstacles_held"``,
        ``"stale"``, ``"unclearable"``, ``"ik_failed"``, ``"unreachable"``,
        ``"singular"``, ``"bad_pose"``, ``"time_reversed"``, ``"dt_jitter"``,
        ``"speed_limited"``, and for the exact method ``"infeasible"``,
        ``"joint_limits_ignored"``, ``"clamped"``, ``"rate_limited"``.
    offending : int
        Exact method, no feasible arm angle: the obstacle element that blocks
        (index into the step's cleaned obstacle set), else -1.
    alternatives : tuple of int
        Exact method with ``report_configs``, no feasible arm angle: the other
        configurations with a feasible arm angle at this pose (never switched to).
    """

    q: np.ndarray
    alpha_c: float
    alpha_f: float
    d_mc: float
    imminent: bool
    p_c: np.ndarray
    p_col: np.ndarray
    solid: int
    margin: float
    clearance: float
    status: int
    ok: bool
    feasible: bool
    stale: bool = False
    dropped: int = 0
    flags: tuple[str, ...] = ()
    offending: int = -1
    alternatives: tuple[int, ...] = ()
    compute_time: float = field(default=0.0, compare=False)


#: Defaults of the online input contract (see :class:`Avoider`).
OBSTACLE_TIMEOUT = 0.2  # s: a hand at 2 m/s moves 0.4 m; about a human reaction time
MAX_RANGE = 5.0  # m from the base: beyond any cell the iiwa (0.8 m reach) shares
#: Share of the joint-speed-derived arm-angle rate bound the exact method may use;
#: the rest is left for the joint motion the target pose itself demands.
RATE_FRACTION = 0.8
#: The exact method aims this far (rad) inside a feasible arc rather than at its end:
#: at the elbow's typical 0.3 m from the shoulder-wrist axis, about 30 mm.
TARGET_INSET = 0.1
#: The exact method also avoids where each obstacle element will be this many
#: seconds ahead at its current velocity (a human reaction time is ~0.2 s).
LOOKAHEAD = 0.2
#: The exact method keeps q2, q4 and q6 this far (rad) from 0 where it can: near the
#: shoulder, elbow and wrist singularities a moving target pose asks joints 1/3, 3 or
#: 5/7 for speeds beyond their limits at any arm-angle rate (about 5.7 deg).
SINGULARITY_MARGIN = 0.1
#: The exact method keeps this margin (m) beyond the safety volume where it can, and
#: falls back to the volume itself where it cannot.
REQUIRED_MARGIN = 0.03
#: Speed guard: when holding the arm angle is already too fast for the new pose, arm
#: angles within +-SPEED_SEARCH rad (SPEED_SEARCH_POINTS each side) are tried.
SPEED_SEARCH = 0.05
#: Exact method: pole (1/s) of the way back towards the preferred arm angle
#: (measured on the evaluation's scenarios: 0.1-0.2 1/s are best, README).
RETURN_POLE = 0.2
#: Exact method with a task preview (``step(..., preview=...)``): the horizon (s), the
#: spacing of its points (s), the watch distance from q2 = 0 or q6 = 0 at the current
#: arm angle that starts the check (rad), and the grid of arm angles (+-width, rad).
PREVIEW_HORIZON = 1.5
PREVIEW_STEP = 0.05
PREVIEW_WATCH = 0.35
PREVIEW_WIDTH = 0.6
PREVIEW_GRID = 61
SPEED_SEARCH_POINTS = 20
DT_JITTER = 0.5  # relative deviation of the step interval that is flagged


class Avoider:
    """Arm-angle collision avoider for one robot (a pure step; the loop is yours).

    Parameters
    ----------
    robot : Robot
    dt : float
        Sample time T, s (> 0).
    pole : float
        Filter pole p, 1/s (> 0); the paper uses 0.2.
    safety : SafetyVolume
        Cone and sphere radii.
    method : {"paper", "exact"}
        ``"paper"``: Algorithm 1 with the errata fixed (module docstring).
        ``"exact"``: the exact feasible arm-angle set of every obstacle element and
        the joint limits (:func:`elbowroom.feasible.feasible_set`); the target is the
        feasible angle nearest ``preferred`` inside the feasible arc connected to the
        current arm angle (the elbow never sweeps through an obstacle to reach the
        other side), aimed ``target_inset`` inside the arc; the critically damped
        filter smooths towards it, and its output is clamped to that arc and to the
        arm-angle rate that keeps every joint within its speed limit
        (:func:`~elbowroom.feasible.alpha_rate_bound`, times ``RATE_FRACTION``),
        optionally to ``max_alpha_rate`` / ``max_alpha_accel``. Where the arm angle
        is outside the feasible set (an obstacle moved onto the elbow) it leaves by
        the shortest way at that rate (``"escaping"``), unless that way crosses a
        singular band of q2 or q6 (then the other way, or up to the band's edge),
        and the filter restarts from rest once inside. The way back towards
        ``preferred`` is smoothed with the slower ``return_pole``. With no feasible angle the
        step says so (``feasible=False``, ``offending``) and holds its target. If
        the joint limits leave nothing at any arm angle (a task beyond the limits,
        e.g. A4) the clearance arcs alone are used (``"joint_limits_ignored"``).
    preferred : float
        Preferred arm angle, rad (default 0: the paper's reference plane).
    config : int
        Global configuration 0..7 (default ELBOW_UP, the paper's branch).
    initial_alpha : float, optional
        Initial filter state (alpha_c and alpha_f at n = -1, -2); default ``preferred``.
    strict : bool
        Raise on bad input, reversed time or a failed IK instead of reporting and
        holding the last safe command.
    obstacle_timeout : float
        Age, s, beyond which obstacle data is stale (default 0.2 s).
    max_range : float
        Obstacle elements farther than this from the base origin are dropped, m.
    min_confidence : float
        Elements with confidence <= this are dropped (default 0: drop zero confidence).
    drop_origin : bool
        Drop elements with an end exactly at (0, 0, 0), the "missing keypoint"
        value of many skeleton trackers (it lies inside the robot's base).
    speed_guard : bool
        Limit the change of the arm angle so that no joint exceeds its speed
        limit between two commands (default True).
    required_margin, joint_margin, arc_tol : float
        Exact method: margin to keep beyond the safety volume where possible (m),
        distance kept from the joint limits (rad), resolution of the arcs (rad).
    max_alpha_rate, max_alpha_accel : float, optional
        Exact method: extra limits on the arm angle's rate (rad/s) and acceleration
        (rad/s^2).
    report_configs : bool
        Exact method: when infeasible, list the other configurations that are
        feasible at this pose (``StepResult.alternatives``); never switched to.
    target_inset : float
        Exact method: how far inside a feasible arc to aim, rad.
    singularity_margin : float
        Exact method: keep q2, q4, q6 at least this far from 0 (rad), where a moving
        pose would ask joints for more than their speed limits (0 disables).
    lookahead : float
        Exact method: also avoid where each obstacle element will be after this
        time (s) at its current velocity (0 disables).
    return_pole : float or None
        Exact method: pole (1/s) of the smoothing while the arm angle moves back
        towards the preferred one, when below ``pole`` (default 0.2; None: the
        pole). Away from an obstacle the elbow moves at ``pole``, back slowly: an
        elbow that hurries back is caught by the next pass of the arm.

    Online input contract
    ---------------------
    ``step(pose, obstacles, t=None)``: ``obstacles`` is an array of points
    (K, 3) or segments (K, 2, 3), an :class:`ObstacleFrame` (with timestamp and
    confidence), or ``None`` (no new frame this cycle). ``t`` is the step's time,
    s (default: the step count times ``dt``).

    - Missing or stale frame (``None``, or a timestamp older than
      ``obstacle_timeout``): the last good obstacle set is held
      (``"obstacles_held"``) until it is older than ``obstacle_timeout``; then
      the step is ``stale``: the arm-angle target is frozen (the filter glides to
      it, no jump) and the margins are computed against the last known set.
    - Garbage elements (NaN/Inf, beyond ``max_range``, at the origin, low
      confidence, malformed shapes) are dropped and counted; an empty set is
      valid (nothing to avoid).
    - Target pose unreachable or malformed: the step reports it and returns the
      last safe command (``ok=False``); it raises only with ``strict=True`` or at
      the very first step, when no safe command exists yet (use :meth:`reset`
      with the measured joints to provide one).
    - Time: ``t`` must increase; a reversed or repeated ``t`` is rejected
      (``"time_reversed"``, the last command is held). The filter runs at the
      nominal ``dt``; an interval off by more than 50 % is flagged ``"dt_jitter"``.
    - Joint speeds: with ``speed_guard`` the arm-angle step is shortened (and the
      filter state set to the shortened value) so that every joint stays within
      its speed limit, flagged ``"speed_limited"``. Where holding the arm angle is
      already too fast for the new pose (near a shoulder or wrist singularity),
      the nearest arm angle within 0.05 rad that is within the limits is taken;
      speed demanded by the target pose at every such angle cannot be removed by
      the arm angle and is reported the same way.

    Examples
    --------
    >>> from elbowroom import Robot, SafetyVolume
    >>> av = Avoider(Robot.iiwa7(), dt=0.06, pole=0.2, safety=SafetyVolume(0.1, 0.2))
    >>> pose = np.array([[-1.0, 0, 0, 0.5], [0, 1, 0, -0.2], [0, 0, -1, 0.2], [0, 0, 0, 1]])
    >>> res = av.step(pose, np.empty((0, 3)))
    >>> res.ok, res.imminent, res.alpha_f
    (True, False, 0.0)
    """

    METHODS = ("paper", "exact")

    def __init__(
        self,
        robot: Robot,
        dt: float,
        pole: float,
        safety: SafetyVolume,
        method: str = "paper",
        *,
        preferred: float = 0.0,
        config: int = _k.ELBOW_UP,
        initial_alpha: float | None = None,
        strict: bool = False,
        obstacle_timeout: float = OBSTACLE_TIMEOUT,
        max_range: float = MAX_RANGE,
        min_confidence: float = 0.0,
        drop_origin: bool = True,
        speed_guard: bool = True,
        required_margin: float = REQUIRED_MARGIN,
        joint_margin: float = 0.0,
        arc_tol: float = 1e-4,
        max_alpha_rate: float | None = None,
        max_alpha_accel: float | None = None,
        report_configs: bool = False,
        target_inset: float = TARGET_INSET,
        lookahead: float = LOOKAHEAD,
        singularity_margin: float = SINGULARITY_MARGIN,
        return_pole: float | None = RETURN_POLE,
    ) -> None:
        settings = {k: v for k, v in locals().items() if k not in ("self", "robot")}
        if not isinstance(robot, Robot):
            raise InputError(f"robot: expected a Robot, got {type(robot).__name__}")
        if not isinstance(safety, SafetyVolume):
            raise InputError(f"safety: expected a SafetyVolume, got {type(safety).__name__}")
        if method not in self.METHODS:
            raise InputError(f"method: expected one of {self.METHODS}, got {method!r}")
        if isinstance(config, bool) or not (
            isinstance(config, int | np.integer) and 0 <= int(config) <= 7
        ):
            raise InputError(f"config: expected an integer 0..7, got {config!r}")
        self.robot = robot
        self.dt = positive_scalar(dt, "dt")
        self.pole = positive_scalar(pole, "pole")
        self.safety = safety
        self.method = method
        self.preferred = finite_scalar(preferred, "preferred")
        self.config = int(config)
        self.strict = bool(strict)
        self.obstacle_timeout = positive_scalar(obstacle_timeout, "obstacle_timeout")
        self.max_range = positive_scalar(max_range, "max_range")
        mc = finite_scalar(min_confidence, "min_confidence")
        if not 0.0 <= mc < 1.0:
            raise InputError(f"min_confidence: must be in [0, 1), got {mc}")
        self.min_confidence = mc
        self.drop_origin = bool(drop_origin)
        self.speed_guard = bool(speed_guard)
        # Compiled step geometry when numba is installed (extra 'fast'), else the numpy
        # reference; compiled (or loaded from numba's cache) here, not in the first step.
        self._fast = _fastgeom.get_backend("auto").warmup()
        self.required_margin = positive_scalar(required_margin, "required_margin", allow_zero=True)
        self.joint_margin = positive_scalar(joint_margin, "joint_margin", allow_zero=True)
        self.arc_tol = positive_scalar(arc_tol, "arc_tol")
        self.max_alpha_rate = (
            math.inf
            if max_alpha_rate is None
            else positive_scalar(max_alpha_rate, "max_alpha_rate")
        )
        self.max_alpha_accel = (
            math.inf
            if max_alpha_accel is None
            else positive_scalar(max_alpha_accel, "max_alpha_accel")
        )
        self.report_configs = bool(report_configs)
        self.target_inset = positive_scalar(target_inset, "target_inset", allow_zero=True)
        self.lookahead = positive_scalar(lookahead, "lookahead", allow_zero=True)
        self.singularity_margin = positive_scalar(
            singularity_margin, "singularity_margin", allow_zero=True
        )
        self.return_pole = (
            None if return_pole is None else positive_scalar(return_pole, "return_pole")
        )
        self._guarded = _singularity_guarded(robot, self.config, self.singularity_margin)
        init = (
            self.preferred
            if initial_alpha is None
            else finite_scalar(initial_alpha, "initial_alpha")
        )
        self.filter = CriticallyDampedFilter(self.pole, self.dt, init)
        self._return_filter = None
        self._initial = init
        self._settings = settings
        self.reset()

    #: Run state that :meth:`configure` keeps (everything else is a setting).
    _RUN_STATE = (
        "_side", "_prev_segs", "_last_q", "_last_alpha_c", "_obstacles", "_obstacle_time",
        "_time", "_n",
    )  # fmt: skip

    @property
    def settings(self) -> dict:
        """The constructor's settings (all but ``robot``), as given."""
        return dict(self._settings)

    def configure(self, **changes) -> None:
        """Change settings during a run, atomically.

        Every change is validated first, together with the unchanged settings; on
        any error (:class:`~elbowroom.errors.ConfigError` naming ``avoider.<field>``
        and the value) the avoider is left exactly as it was. The run state (filter
        state, last command, obstacle memory, clock) is kept; a new ``dt`` or
        ``pole`` continues the filter from its current state.

        >>> from elbowroom import Robot, SafetyVolume
        >>> av = Avoider(Robot.iiwa7(), dt=0.01, pole=1.0, safety=SafetyVolume(0.1, 0.2))
        >>> av.configure(pole=5.0)
        >>> av.pole
        5.0
        >>> av.configure(pole=-1.0)
        Traceback (most recent call last):
        ...
        elbowroom.errors.ConfigError: avoider.pole: must be > 0, got -1.0
        """
        unknown = sorted(set(changes) - set(self._settings))
        if unknown:
            raise ConfigError(
                f"avoider.{unknown[0]}", f"unknown setting (value {changes[unknown[0]]!r})"
            )
        merged = {**self._settings, **changes}
        try:
            probe = Avoider(self.robot, **merged)
        except InputError as exc:
            field, _, message = str(exc).partition(": ")
            raise ConfigError(f"avoider.{field}", message) from exc
        state = self.filter.state
        run_state = {k: self.__dict__[k] for k in self._RUN_STATE}
        self.__dict__.update(probe.__dict__)
        self.__dict__.update(run_state)
        self.filter.reset(inputs=state[:2], outputs=state[2:])

    def reset(self, alpha: float | None = None, *, q_measured=None) -> None:
        """Start a new run.

        Parameters
        ----------
        alpha : float, optional
            Filter at rest at this arm angle (default: the initial arm angle).
        q_measured : array, shape (7,), optional
            The robot's measured joints on resume: the filter is set at rest at
            their arm angle and they become the last safe command, so the first
            command continues from them (no teleport). Their configuration must be
            the avoider's.
        """
        self._side = 1.0
        self._prev_segs: np.ndarray | None = None
        self._last_q: np.ndarray | None = None
        self._last_alpha_c: float | None = None
        self._obstacles = np.empty((0, 2, 3))
        self._obstacle_time: float | None = None
        self._time: float | None = None
        self._n = 0
        if q_measured is not None:
            q = as_float_array(q_measured, "q_measured", (7,))
            if q.shape != (7,):
                raise InputError(f"q_measured: expected shape (7,), got {q.shape}")
            cfg = int(self.robot.config(q))
            if cfg != self.config:
                raise InputError(
                    f"q_measured: configuration {cfg} differs from the avoider's {self.config}"
                )
            a = float(self.robot.arm_angle(q))
            self.filter.reset(a)
            self._last_q = q.copy()
            self._last_alpha_c = a
            return
        a = self._initial if alpha is None else finite_scalar(alpha, "alpha")
        self.filter.reset(a)

    # ------------------------------------------------------------------ input
    def _clean(self, obstacles, now: float, flags: list[str]):
        """Validated elements of a frame (None: no fresh data), drop count, measurement time."""
        if obstacles is None:
            return None, 0, now
        confidence = None
        measured = now
        if isinstance(obstacles, ObstacleFrame):
            confidence = obstacles.confidence
            ts = obstacles.timestamp
            if ts is not None:
                try:
                    ts = float(ts)
                except (TypeError, ValueError):
                    ts = math.nan
                if not math.isfinite(ts) or now - ts > self.obstacle_timeout or ts > now + self.dt:
                    if self.strict:
                        raise InputError(
                            f"obstacles: timestamp {ts} is stale or invalid at t={now}"
                        )
                    return None, 0, now
                measured = min(ts, now)
            obstacles = obstacles.elements
        try:
            if (
                not self.strict
                and type(obstacles) is np.ndarray
                and obstacles.dtype == np.float64
                and obstacles.ndim == 3
                and obstacles.shape[1:] == (2, 3)
            ):
                segs = obstacles  # the common case; finiteness is checked with the range below
            else:
                segs = as_obstacles(obstacles)
            if segs.ndim != 3:
                raise InputError(f"obstacles: expected (K, 3) or (K, 2, 3), got {segs.shape}")
            dropped = 0
        except InputError:
            if self.strict:
                raise
            segs, dropped = _finite_elements(obstacles)
        keep = self._in_range(segs)
        if segs.shape[0]:
            if confidence is not None:
                try:
                    conf = np.asarray(confidence, dtype=float).reshape(-1)
                except (TypeError, ValueError):
                    conf = np.zeros(segs.shape[0])
                if conf.shape[0] != segs.shape[0]:
                    if self.strict:
                        raise InputError(
                            f"confidence: expected {segs.shape[0]} values, got {conf.shape[0]}"
                        )
                    conf = np.zeros(segs.shape[0])
                keep &= np.nan_to_num(conf, nan=0.0) > self.min_confidence
        dropped += int(np.count_nonzero(~keep))
        if dropped:
            flags.append("obstacles_dropped")
        if not dropped:
            return np.ascontiguousarray(segs), 0, measured
        return np.ascontiguousarray(segs[keep]), dropped, measured

    def _in_range(self, segs: np.ndarray) -> np.ndarray:
        """Elements that are finite, within ``max_range`` and (with ``drop_origin``) have
        no end exactly at the origin; shape (K,) bool. Plain floats for the few elements
        of a control step, numpy for many."""
        k = segs.shape[0]
        limit = self.max_range
        if k > 16:
            keep = np.all(np.abs(segs) <= limit, axis=(1, 2))  # NaN compares False
            if self.drop_origin:
                keep &= ~np.any(np.all(segs == 0.0, axis=2), axis=1)
            return keep
        out = np.ones(k, dtype=bool)
        for i, (a, b, c, d, e, f) in enumerate(segs.reshape(k, 6).tolist()):
            if not (
                -limit <= a <= limit
                and -limit <= b <= limit
                and -limit <= c <= limit
                and -limit <= d <= limit
                and -limit <= e <= limit
                and -limit <= f <= limit
            ) or (self.drop_origin and ((a == b == c == 0.0) or (d == e == f == 0.0))):
                out[i] = False
        return out

    def _advance_time(self, t, flags: list[str]) -> float | None:
        """The step's time; None when it must be rejected (reversed or invalid)."""
        if t is None:
            now = self._n * self.dt if self._time is None else self._time + self.dt
        else:
            try:
                now = float(t)
            except (TypeError, ValueError):
                now = math.nan
            if not math.isfinite(now) or (self._time is not None and now <= self._time):
                if self.strict:
                    raise InputError(f"t: must increase, got {t!r} after {self._time!r}")
                flags.append("time_reversed")
                return None
            if self._time is not None and abs((now - self._time) - self.dt) > DT_JITTER * self.dt:
                flags.append("dt_jitter")
        return now

    # ------------------------------------------------------------------ step
    def step(self, pose, obstacles, t: float | None = None, *, preview=None) -> StepResult:
        """One control cycle: target pose and current obstacles -> command.

        Parameters
        ----------
        pose : array, shape (4, 4)
            Target flange (or TCP) pose in the base frame.
        obstacles : array (K, 3) points or (K, 2, 3) segments, ObstacleFrame, or None
            Base frame, m; K may be 0; None means no new measurement this cycle.
        t : float, optional
            Time of this step, s (must increase); default: steps times ``dt``.
        preview : array, shape (H, 4, 4), optional
            Exact method: the task's next target poses, ``dt`` apart (``preview[0]``
            is the next step's pose), when the robot's trajectory is planned ahead.
            Near a shoulder or wrist singularity the step then keeps only arm angles
            from which the planned poses can be followed within the joint speed
            limits over the next PREVIEW_HORIZON s (flag ``"previewed"`` when that
            moved the command). A malformed preview is ignored (``"bad_preview"``;
            raised with ``strict``). The human arms' motion stays unknown.
        """
        t0 = time.perf_counter()
        flags: list[str] = []
        now = self._advance_time(t, flags)
        if now is None:
            return self._hold(flags, t0)
        try:
            # Plain-float check of an ordinary float64 (4, 4) pose (robot._fast_rows);
            # anything it is unsure about goes through the full check and its messages.
            if _fast_rows(pose, 0.0, 0, None) is None:
                pose = as_pose(pose)
                if pose.shape != (4, 4):
                    raise InputError(f"pose: expected shape (4, 4), got {pose.shape}")
        except InputError:
            if self.strict or self._last_q is None:
                raise
            self._time = now
            return self._hold([*flags, "bad_pose"], t0)
        fresh, dropped, measured = self._clean(obstacles, now, flags)
        stale = False
        if fresh is not None:
            self._obstacles = fresh
            self._obstacle_time = measured
            segs = fresh
        else:
            segs = self._obstacles
            age = math.inf if self._obstacle_time is None else now - self._obstacle_time
            if age <= self.obstacle_timeout:
                flags.append("obstacles_held")
            else:
                stale = True
                flags.append("stale")

        robot = self.robot
        geom = robot.geometry
        sv = self.safety
        fast = self._fast
        flange = robot._flange(pose)
        rows = flange.tolist()  # for _limit_speed
        g = fast.paper_step_geometry(
            geom, flange, self.preferred, self.config, segs, sv.r_min, sv.r_max, self._side
        )
        if g.status == _k.IKStatus.UNREACHABLE:
            if self.strict or self._last_q is None:
                # No safe command to hold yet: raise with the solver's message.
                robot.ik(pose, self.preferred, self.config)
            self._time = now
            return self._hold([*flags, "ik_failed", "unreachable"], t0, advance_filter=True)
        q0, pe, p_c = g.q, g.points[1], g.p_c
        alpha_prev = self.filter.state[2]
        offending, alternatives = -1, ()
        if self.method == "exact":
            alpha_c, alpha_f, feasible, imminent, offending, alternatives = self._exact(
                pose, segs, stale, flags
            )
            d_mc, solid, p_col = 0.0, SOLID_NONE, pe
        else:
            imminent = g.imminent
            if imminent:
                self._side = g.side
                if not g.clearable:
                    flags.append("unclearable")
            if stale and self._last_alpha_c is not None:
                alpha_c = self._last_alpha_c  # conservative mode: hold the target
            else:
                alpha_c = self.preferred + g.delta
            alpha_f = self.filter.step(alpha_c)
            d_mc, solid, p_col = g.d_mc, g.solid, g.p_col
            feasible = g.clearable
        self._last_alpha_c = alpha_c
        if preview is not None and self.method == "exact" and self._last_q is not None:
            ahead = self._preview_flanges(preview, flags)
            if ahead is not None:
                a = self._viable(flange, ahead, alpha_prev, alpha_f)
                if a is not None and a != alpha_f:
                    alpha_f = a
                    x1, x2, _, y2 = self.filter.state
                    self.filter.reset(inputs=(x1, x2), outputs=(alpha_f, y2))
                    flags.append("previewed")
        q, status = fast.ik(geom, flange, alpha_f, self.config)
        q = self._continuous(q)
        if self.speed_guard and self._last_q is not None and status != _k.IKStatus.UNREACHABLE:
            alpha_f, q, status, limited = self._limit_speed(rows, alpha_prev, alpha_f, q, status)
            if limited:
                flags.append("speed_limited")
        ok = status != _k.IKStatus.UNREACHABLE
        if not ok:
            flags.append("ik_failed")
            if self.strict:
                robot.ik(pose, alpha_f, self.config)
            qa = self._last_q if self._last_q is not None else np.asarray(q0)
        else:
            if status != _k.IKStatus.OK:
                flags.append("singular")
            qa = np.asarray(q)
            self._last_q = qa
        self._time = now
        self._n += 1
        margin, clearance = self._margins(qa, segs)
        return StepResult(
            q=qa.copy(),
            alpha_c=alpha_c,
            alpha_f=alpha_f,
            d_mc=d_mc,
            imminent=imminent,
            p_c=np.asarray(p_c, dtype=float),
            p_col=np.asarray(p_col, dtype=float),
            solid=solid,
            margin=margin,
            clearance=clearance,
            status=int(status),
            ok=ok,
            feasible=feasible,
            stale=stale,
            dropped=dropped,
            flags=tuple(flags),
            offending=offending,
            alternatives=alternatives,
            compute_time=time.perf_counter() - t0,
        )

    def _exact(self, pose, segs, stale, flags):
        """The exact method's arm angle: feasible arcs, target, smoothing with limits.

        Returns (target, alpha_f, feasible, avoiding, offending, alternatives).
        """
        robot, cfg = self._guarded, self.config  # limits tightened away from singularities
        x1, _, alpha_prev, alpha_prev2 = self.filter.state
        guard = segs
        prev = self._prev_segs
        if self.lookahead > 0.0 and prev is not None and prev.shape == segs.shape and segs.size:
            # Also keep clear of where each element will be after `lookahead` seconds
            # at its current velocity: the elbow leaves before the arc closes on it.
            ahead = segs + (segs - prev) * (self.lookahead / self.dt)
            guard = np.concatenate(
                [segs, ahead[np.all(np.abs(ahead) <= self.max_range, axis=(1, 2))]]
            )
        self._prev_segs = segs
        fs = feasible_set(
            robot, pose, guard, self.safety, cfg, self.joint_margin, self.required_margin,
            self.arc_tol,
        )  # fmt: skip
        if fs.arcs.is_empty and (guard is not segs or self.required_margin > 0.0):
            # The buffer (or the predicted positions) leaves nothing within the joint
            # limits: the plain safety volume at the current positions may.
            plain = feasible_set(
                robot, pose, segs, self.safety, cfg, self.joint_margin, 0.0, self.arc_tol
            )
            if not plain.arcs.is_empty or fs.clearance.is_empty:
                fs = plain
        arcs = fs.arcs
        if arcs.is_empty and not fs.clearance.is_empty:
            # The task leaves the joint limits: keep clear of people first. Joints that
            # are out of limits at every arm angle (e.g. A4, which alpha does not move)
            # are dropped; the others still bound the arm angle where they can.
            arcs = fs.clearance
            for joint_arcs in joint_limit_arcs_by_joint(robot, pose, cfg, self.joint_margin):
                if not joint_arcs.is_empty and not arcs.intersect(joint_arcs).is_empty:
                    arcs = arcs.intersect(joint_arcs)
            flags.append("joint_limits_ignored")
        usable = not arcs.is_empty  # something to steer to (collision-free)
        feasible = not fs.arcs.is_empty  # collision-free and within every joint limit
        offending, alternatives = -1, ()
        if not usable:
            flags.append("infeasible")
            offending = fs.offending
        if not feasible:
            if self.report_configs:
                alternatives = tuple(
                    c for c in range(8) if c != cfg
                    and not feasible_set(robot, pose, segs, self.safety, c, self.joint_margin,
                                         self.required_margin, self.arc_tol).arcs.is_empty
                )  # fmt: skip
        escaping = usable and not arcs.contains(alpha_prev)
        if stale and self._last_alpha_c is not None:
            target = self._last_alpha_c  # conservative mode: hold the target
        else:
            target, _ = exact_target(arcs, alpha_prev, self.preferred)
        lower, upper = -math.inf, math.inf
        start, offset = alpha_prev, 0.0  # where the elbow enters its arc, how far away
        band_lo, band_hi = -math.inf, math.inf
        if escaping:
            start = arcs.nearest(alpha_prev)
            offset = wrap_angle(start - alpha_prev)
            offset, start, band_lo, band_hi = self._escape_way(
                pose, arcs, alpha_prev, offset, start
            )
            inside = arcs.nearest_in_component(self.preferred, start)
            if inside is not None and not (stale and self._last_alpha_c is not None):
                target = inside
        comp = arcs.component(start) if usable else None
        if comp is not None and comp[1] - comp[0] < TWO_PI:
            lo, hi = comp
            # Aim inside the arc, not at its end, so that a boundary moving with the
            # obstacle has to travel the inset before it reaches the elbow.
            inset = min(self.target_inset, 0.5 * (hi - lo))
            x_start = lo + (start - lo) % TWO_PI
            x_goal = min(max(lo + (target - lo) % TWO_PI, lo + inset), hi - inset)
            base = alpha_prev + offset
            goal = base + (x_goal - x_start)  # along the arc, never across its ends
            edge = min(self.arc_tol, 0.5 * (hi - lo))
            lower = base + (lo - x_start) + edge
            upper = base + (hi - x_start) - edge
        else:
            goal = alpha_prev + wrap_angle(target - alpha_prev)
        if escaping:
            # Outside the feasible set (an obstacle moved onto the elbow): leave it
            # by the shortest way at the largest admissible rate, not at the filter's.
            flags.append("escaping")
            y = y_c = min(max(goal, band_lo), band_hi)
        else:
            y = self._smooth(goal, alpha_prev)
            y_c = min(max(y, lower), upper)
            if y_c != y:
                flags.append("clamped")
        rate = min(
            self.max_alpha_rate, RATE_FRACTION * alpha_rate_bound(robot, pose, alpha_prev, cfg)
        )
        lim = rate * self.dt
        step = min(max(y_c - alpha_prev, -lim), lim)
        if math.isfinite(self.max_alpha_accel):
            prev_step = alpha_prev - alpha_prev2
            dv = self.max_alpha_accel * self.dt * self.dt
            step = min(max(step, prev_step - dv), prev_step + dv)
        if alpha_prev + step != y_c:
            flags.append("rate_limited")
        alpha_f = alpha_prev + step
        if escaping and arcs.contains(alpha_f) and not math.isfinite(self.max_alpha_accel):
            # Back inside: the filter starts from rest at the command, so the escape's
            # speed does not carry the elbow past the target into the next obstacle
            # (not with an acceleration limit, which the stop would break).
            self.filter.reset(inputs=(goal, goal), outputs=(alpha_f, alpha_f))
        elif escaping or alpha_f != y:
            # The command is not the filter's own output (escape, clamp, rate or
            # acceleration limit): the filter continues from what was commanded.
            self.filter.reset(inputs=(goal, x1), outputs=(alpha_f, alpha_prev))
        avoiding = usable and not arcs.contains(self.preferred)
        return goal, alpha_f, feasible, avoiding, offending, alternatives

    def _escape_way(self, pose, arcs, alpha_prev, offset, start):
        """The way out of the feasible set's complement that does not cross a singular
        band of q2 or q6 (or their limits), where the moving pose would drive q1/q3 or
        q5/q7 beyond their speed limits.

        The shortest way (``offset`` to ``start``) if it does not cross one, else the
        other way if that does not; if both do, the shortest way, bounded at the
        band's edge. Returns (offset, start, lower, upper): the signed distance to
        the entry angle, the entry, and bounds on the command (+-inf: none).
        """
        lim = joint_limit_arcs_by_joint(self._guarded, pose, self.config, 0.0)
        blocked = lim[1].intersect(lim[5]).complement()
        if blocked.is_empty or blocked.contains(alpha_prev):
            return offset, start, -math.inf, math.inf

        def crosses(off):
            way = (alpha_prev, alpha_prev + off) if off >= 0.0 else (alpha_prev + off, alpha_prev)
            return blocked.intersect(ArcSet([way])).measure > self.arc_tol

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
            return offset, start, -math.inf, alpha_prev + edge - self.arc_tol
        return offset, start, alpha_prev + edge + self.arc_tol, math.inf

    def _smooth(self, goal: float, alpha_prev: float) -> float:
        """One filter step towards ``goal``; towards the preferred arm angle (the
        obstacle has left) with the slower RETURN_POLE when that is below the pole."""
        rp = self.return_pole
        back = abs(wrap_angle(goal - self.preferred)) < abs(wrap_angle(alpha_prev - self.preferred))
        if rp is None or rp >= self.pole or not back:
            return self.filter.step(goal)
        f = self._return_filter
        if f is None or f.pole != rp or f.dt != self.dt:
            f = self._return_filter = CriticallyDampedFilter(rp, self.dt, alpha_prev)
        st = self.filter.state
        f.reset(inputs=st[:2], outputs=st[2:])
        y = f.step(goal)
        st = f.state
        self.filter.reset(inputs=st[:2], outputs=st[2:])
        return y

    def _continuous(self, q):
        """Joint angles unwrapped relative to the last command (the IK reports (-pi, pi]):
        a joint passing +-pi moves a little, not a turn. Such a joint is beyond the iiwa's
        limits anyway; the command stays continuous for the controller."""
        last = self._last_q
        q = np.asarray(q, dtype=float)
        if last is None or not np.all(np.isfinite(q)):
            return q
        jump = q - last
        if np.all(np.abs(jump) <= np.pi):
            return q  # the usual case: unchanged, bit for bit
        turns = np.round(jump / (2.0 * np.pi))
        return np.where(np.abs(jump) > np.pi, q - 2.0 * np.pi * turns, q)

    def _limit_speed(self, rows, alpha_prev, alpha_f, q, status):
        """Shorten the arm-angle step until every joint is within its speed limit."""
        limit = (self.robot.max_speed * self.dt).tolist()
        last = self._last_q.tolist()

        def excess(qq):
            qq = self._continuous(qq)
            return max(abs(a - b) / v for a, b, v in zip(qq.tolist(), last, limit, strict=True))

        if excess(q) <= 1.0:
            return alpha_f, q, status, False
        geom, cfg = self.robot.geometry, self.config
        anchor = alpha_prev
        q_lo, st_lo = _k.ik_scalar(geom, rows, anchor, cfg)
        if excess(q_lo) > 1.0:
            # Holding the arm angle is too fast for the new pose (near a shoulder or
            # wrist singularity a small change of alpha turns q1/q3 or q5/q7 quickly):
            # the admissible arm angle nearest the requested one within
            # SPEED_SEARCH, if any. If none, the pose itself asks for the speed.
            anchor = self._speed_anchor(rows, alpha_prev, alpha_f, excess)
            if anchor is None:
                # The pose itself asks for the speed: do not add to it by moving alpha.
                if excess(q_lo) < excess(q):
                    x1, x2, _, y2 = self.filter.state
                    self.filter.reset(inputs=(x1, x2), outputs=(alpha_prev, y2))
                    return alpha_prev, self._continuous(np.asarray(q_lo)), st_lo, True
                return alpha_f, q, status, True
        lo, hi = 0.0, 1.0  # fraction of the step from the anchor to alpha_f
        for _ in range(30):  # 2^-30 of the step: far below any joint resolution
            mid = 0.5 * (lo + hi)
            qm, _ = _k.ik_scalar(geom, rows, anchor + mid * (alpha_f - anchor), cfg)
            if excess(qm) <= 1.0:
                lo = mid
            else:
                hi = mid
        alpha_lim = anchor + lo * (alpha_f - anchor)
        x1, x2, _, y2 = self.filter.state
        self.filter.reset(inputs=(x1, x2), outputs=(alpha_lim, y2))
        q_lim, st_lim = _k.ik_scalar(self.robot.geometry, rows, alpha_lim, self.config)
        return alpha_lim, self._continuous(np.asarray(q_lim)), st_lim, True

    def _preview_flanges(self, preview, flags):
        """The preview's flange poses at the horizon points (n, 4, 4), or None."""
        try:
            pv = as_float_array(preview, "preview", (4, 4))
            if pv.ndim != 3 or pv.shape[0] < 1:
                raise InputError(f"preview: expected shape (H, 4, 4), got {pv.shape}")
        except InputError:
            if self.strict:
                raise
            flags.append("bad_preview")
            return None
        stride = max(1, round(PREVIEW_STEP / self.dt))
        count = max(1, int(PREVIEW_HORIZON / (stride * self.dt)))
        pts = pv[stride - 1 :: stride][:count]
        if not len(pts):
            return None
        return self.robot._flange(pts), stride * self.dt

    def _viable(self, flange, ahead, alpha_prev, alpha_f):
        """The arm angle nearest ``alpha_f`` (within +-PREVIEW_WIDTH of ``alpha_prev``)
        from which the previewed poses can be followed within the joint speed limits,
        or None (nothing to change, or no such angle).

        Runs only where the elbow's current arm angle comes within PREVIEW_WATCH rad of
        a shoulder or wrist singularity (q2 or q6 near 0) over the preview. A backward
        recursion over a grid of PREVIEW_GRID angles: an angle is viable at a horizon
        point if its joints can reach a viable angle at the next point within the
        speed limits; the command must also be reachable from the last one in ``dt``.
        """
        pts, spacing = ahead
        geom, cfg = self.robot.geometry, self.config
        cfgs = np.full(1, cfg)
        q_here, st = _k.ik_vectorized(geom, pts, np.full(len(pts), alpha_prev), cfgs)
        ok = st != _k.IKStatus.UNREACHABLE
        if not ok.any() or np.min(np.abs(q_here[ok][:, [1, 5]])) >= PREVIEW_WATCH:
            return None
        alphas = alpha_prev + np.linspace(-PREVIEW_WIDTH, PREVIEW_WIDTH, PREVIEW_GRID)
        poses = np.concatenate([np.asarray(flange, dtype=float)[None], pts])
        qg, sg = _k.ik_vectorized(geom, poses[:, None], alphas[None, :], cfgs)
        valid = sg != _k.IKStatus.UNREACHABLE
        qg = np.where(valid[..., None], qg, 0.0)
        step_lim = self.robot.max_speed * spacing
        first_lim = self.robot.max_speed * self.dt
        cand = _viable_first(qg, valid, step_lim, np.asarray(self._last_q, float), first_lim)
        if not cand.any():
            return None
        here = np.abs(alphas - alpha_f)
        i = int(np.argmin(np.where(cand, here, np.inf)))
        # Keep the request when it is itself viable (between grid angles).
        j = int(np.argmin(here))
        if cand[j] and here[j] <= 0.5 * (alphas[1] - alphas[0]):
            return None
        return float(alphas[i])

    def _speed_anchor(self, rows, alpha_prev, alpha_f, excess):
        """An arm angle near ``alpha_prev`` at which the new pose is within the speed
        limits (the one nearest ``alpha_f``), or None.

        A scan of SPEED_SEARCH_POINTS angles each side, then, if none is admissible,
        a golden-section refinement around the scan's least excess: near a shoulder
        singularity the admissible window is a few mrad wide.
        """
        geom, cfg = self.robot.geometry, self.config

        def score(a):
            qa, st = _k.ik_scalar(geom, rows, a, cfg)
            return math.inf if st == _k.IKStatus.UNREACHABLE else excess(qa)

        h = SPEED_SEARCH / SPEED_SEARCH_POINTS
        cands = [alpha_prev + h * k for k in range(-SPEED_SEARCH_POINTS, SPEED_SEARCH_POINTS + 1)]
        scores = [score(a) for a in cands]
        ok = [a for a, e in zip(cands, scores, strict=True) if e <= 1.0]
        if ok:
            return min(ok, key=lambda a: abs(a - alpha_f))
        i = min(range(len(cands)), key=scores.__getitem__)
        lo, hi = cands[i] - h, cands[i] + h
        g = 0.5 * (math.sqrt(5.0) - 1.0)
        c, d = hi - g * (hi - lo), lo + g * (hi - lo)
        fc, fd = score(c), score(d)
        for _ in range(40):  # (0.618)^40 of 2h: ~1e-10 rad
            if fc <= 1.0:
                return c
            if fd <= 1.0:
                return d
            if fc < fd:
                hi, d, fd = d, c, fc
                c = hi - g * (hi - lo)
                fc = score(c)
            else:
                lo, c, fc = c, d, fd
                d = lo + g * (hi - lo)
                fd = score(d)
        return None

    def _margins(self, q, segs) -> tuple[float, float]:
        """Smallest segment margin and clearance of ``segs`` at the joints ``q`` (7,), m."""
        sv = self.safety
        return self._fast.margins(self.robot.geometry, q, segs, sv.r_min, sv.r_max)

    def _hold(self, flags, t0, advance_filter=False) -> StepResult:
        """Report and keep the last safe command (there is one: checked by the callers)."""
        q = self._last_q
        if q is None:
            raise InputError("step: no safe command to hold yet; call reset(q_measured=...)")
        if advance_filter:
            hold = self.filter.state[0]
            self.filter.step(hold)
        af = float(self.filter.state[2])
        pts = _k.key_points(self.robot.geometry, q)
        margin, clearance = self._margins(q, self._obstacles)
        return StepResult(
            q=q.copy(), alpha_c=float(self.filter.state[0]), alpha_f=af, d_mc=0.0,
            imminent=False, p_c=pts[1].copy(), p_col=pts[1].copy(), solid=SOLID_NONE,
            margin=margin, clearance=clearance, status=int(_k.IKStatus.UNREACHABLE),
            ok=False, feasible=False, stale=False, dropped=0, flags=tuple(flags),
            compute_time=time.perf_counter() - t0,
        )  # fmt: skip


def _viable_first_numpy(qg, valid, step_lim, q_last, first_lim):
    """Reference of :func:`elbowroom._fastdp.viable_first` (same result)."""
    viable = valid[-1]
    for h in range(len(qg) - 2, -1, -1):
        d = np.abs(wrap_angle(qg[h + 1][None, :, :] - qg[h][:, None, :]))
        reach = np.all(d <= step_lim, axis=2) & viable[None, :]
        viable = valid[h] & reach.any(axis=1)
    first = np.all(np.abs(wrap_angle(qg[0] - q_last)) <= first_lim, axis=1)
    return viable & first


_VIABLE: list = []  # [kernel or None] once the import was tried


def _viable_first(qg, valid, step_lim, q_last, first_lim):
    """The preview check, compiled when numba is installed (extra ``fast``)."""
    if not _VIABLE:
        try:
            from ._fastdp import viable_first
        except ImportError:
            viable_first = None
        _VIABLE.append(viable_first)
    kernel = _VIABLE[0]
    if kernel is None:
        return _viable_first_numpy(qg, valid, step_lim, q_last, first_lim)
    c = np.ascontiguousarray
    return kernel(c(qg), c(valid), c(step_lim), c(q_last), c(first_lim, dtype=float))


def _singularity_guarded(robot: Robot, config: int, margin: float) -> Robot:
    """The robot with the limits of q2, q4, q6 moved ``margin`` away from 0 on the
    configuration's side (its sign of each), for the exact method's feasible set."""
    if margin == 0.0:
        return robot
    lower, upper = robot.lower.copy(), robot.upper.copy()
    for joint, sign in zip((1, 3, 5), _k.config_signs(config), strict=True):
        if sign > 0:
            lower[joint] = max(lower[joint], margin)
        else:
            upper[joint] = min(upper[joint], -margin)
    if np.any(lower >= upper):
        return robot  # a margin this large leaves nothing: keep the plain limits
    return Robot(robot.name, robot.d_bs, robot.d_se, robot.d_ew, robot.d_wf, lower, upper,
                 robot.max_speed, robot.tool)  # fmt: skip


def _finite_elements(obstacles) -> tuple[np.ndarray, int]:
    """The well-formed, finite elements of a malformed obstacle set, and how many were dropped."""
    try:
        arr = np.asarray(obstacles, dtype=float)
    except (TypeError, ValueError):
        return np.empty((0, 2, 3)), 1
    if arr.ndim == 2 and arr.shape[-1] == 3:
        arr = np.repeat(arr[:, None, :], 2, axis=1)
    if arr.ndim != 3 or arr.shape[1:] != (2, 3):
        return np.empty((0, 2, 3)), max(1, int(arr.shape[0]) if arr.ndim else 1)
    keep = np.all(np.isfinite(arr), axis=(1, 2))
    return np.ascontiguousarray(arr[keep]), int(np.count_nonzero(~keep))
