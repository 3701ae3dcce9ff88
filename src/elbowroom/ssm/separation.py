r"""Separation and protective separation distance per robot link and human element.

Robot links are capsules (axis segment + radius) between the base origin and the
``Robot.key_points``: base-shoulder, shoulder-elbow, elbow-wrist, wrist-flange
(radii ``SSMParameters.link_radii``; a tool beyond the flange is not modelled).
Human elements are capsules too (segment, or point = zero-length segment, + radius
``SSMParameters.human_radius``). For link :math:`i` and element :math:`k` the
separation is the capsule distance

.. math::

    S_{ik} = \|c_r - c_h\| - r_i - r_h,

with :math:`c_r, c_h` the closest points of the two axes (:func:`elbowroom.segment_segment`;
negative: the capsules overlap). The protective separation distance of the pair
(ISO/TS 15066 clause 5.5.4, per link as Marvel & Norcross 2017) is

.. math::

    S_{p,ik} = \underbrace{v_h (T_r + T_{s,ik})}_{S_h}
             + \underbrace{\max(0, v_{ik}) T_r}_{S_r} + S_{s,ik} + C + Z_d + Z_r,

- :math:`v_{ik} = \dot c_r \cdot n`, :math:`n = (c_h - c_r)/\|c_h - c_r\|`: the speed of
  the link's closest point towards the person (directional; moving away counts 0).
  Where the axes touch (:math:`\|c_h - c_r\| \le` :data:`COINCIDENT`) the direction is
  undefined and the full speed :math:`\|\dot c_r\|` is used. Along a rigid link the
  velocity is affine in the point, so :math:`\dot c_r = (1-u)\dot a + u \dot b` for the
  closest point at parameter :math:`u` of the axis :math:`[a, b]` is exact; the rate of
  the capsule distance is the axis points' relative velocity along :math:`n`, so the
  axis points stand for the capsule surface.
- The joint velocity splits into the task part and the arm-angle part,
  :math:`\dot q = \dot q_\tau + \dot q_\alpha` (``qd_alpha``: the self-motion of the
  elbow at a fixed flange pose; default 0: all of :math:`\dot q` is task motion). The
  task part is stopped by the protective stop along the path, the arm-angle part by the
  elbow's own braking; the shoulder, the wrist centre and the flange stay where they
  are under the arm angle's motion, so :math:`\dot q_\alpha` moves only the elbow, and
  with it the shoulder-elbow and elbow-wrist links (the elbow's velocity is computed
  from it; the other end points' are zero).
- :math:`T_{s,i} = \max_{j \in J_i} |\dot q_{\tau,j}| / (\eta\, \ddot q_{max,j})`: the task
  stopping time of link :math:`i`, over the joints :math:`J_i` that move it
  (:math:`R_{ij} > 0`). Each joint braking at its share :math:`\eta` (``braking_share``)
  of its acceleration limit would stop in :math:`|\dot q_j|/(\eta \ddot q_{max,j})`; a
  stop that keeps the flange on its path stops all joints together, so the slowest joint
  sets the time (the base-shoulder link never moves: :math:`T_{s,0} = 0`).
- :math:`T_\alpha = \max_j |\dot q_{\alpha,j}| / ((1-\eta)\, \ddot q_{max,j})`: the elbow's
  stopping time on the acceleration the task's stop leaves (:math:`\eta = 1` leaves
  none: a moving elbow then cannot be stopped in the plan, :math:`T_\alpha = \infty`).
- :math:`S_{s,ik} = \tfrac{T_{s,i}}{2} \sum_j R_{ij} |\dot q_{\tau,j}|
  + \tfrac{T_\alpha}{2} \max(0, v_{\alpha,ik})`: the stopping distance. Task part: during
  a path-synchronized stop at constant rate deceleration joint :math:`j` turns by
  :math:`|\dot q_j| T_{s,i} / 2`; a point of link :math:`i` moves by at most
  :math:`\sum_j R_{ij} |\Delta q_j|`, where :math:`R_{ij}` bounds the distance of
  any point of link :math:`i` from joint :math:`j`'s axis in every configuration
  (:func:`lever_arms`: the chain length from the joint's centre, 0 for a joint whose
  axis is the link's own axis): a bound of the path length, not only the motion towards
  the person, that holds for the whole braking motion. Arm-angle part: the elbow
  braking at constant deceleration travels :math:`v_{\alpha,ik} T_\alpha / 2` towards
  element :math:`k` (:math:`v_{\alpha,ik}` the arm-angle part of :math:`v_{ik}`), to
  first order; an elbow escaping from the element (:math:`v_{\alpha,ik} \le 0`) adds
  nothing. The arc's curvature (an escape that turns towards the person before it
  stops) is not in this first-order term: the supervisor checks the elbow's planned stop
  itself (:meth:`~elbowroom.ssm.Supervisor.step`).
- :math:`S_h = v_h (T_r + T_{s,ik})`, :math:`T_{s,ik} = \max(T_{s,i}, T_\alpha)` where the
  elbow's part moves link :math:`i` towards element :math:`k` (:math:`v_{\alpha,ik} > 0`),
  else :math:`T_{s,i}`: the person approaching at ``human_speed`` while the parts of the
  robot that approach them react and stop (a part moving away need not stop, ISO/TS
  15066 5.5.4 restricts motion towards the person).

At rest (:math:`\dot q = 0`): :math:`S_p = v_h T_r + C + Z_d + Z_r`.

References
----------
ISO/TS 15066:2016 clause 5.5.4; J. A. Marvel, R. Norcross, Robotics and
Computer-Integrated Manufacturing 44 (2017) 144-155 (the per-link form).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import as_float_array
from .._kernels import load
from ..errors import InputError
from ..kinematics import closed_form as _k
from ..kinematics.robot import Robot
from ..safety.geometry import _segment_segment
from .parameters import N_LINKS, SSMParameters

__all__ = [
    "COINCIDENT",
    "LINK_NAMES",
    "SeparationResult",
    "alpha_stopping_time",
    "arm_angle_part",
    "lever_arms",
    "link_point_velocities",
    "link_segments",
    "result_of_arrays",
    "separation",
    "separation_compiled",
]

LINK_NAMES = ("base-shoulder", "shoulder-elbow", "elbow-wrist", "wrist-flange")
#: Closest points of two axes nearer than this (m) touch: the direction from robot to
#: person is undefined and the full speed of the robot point is taken (conservative).
COINCIDENT = 1e-9
#: Step of the directional derivative of the key points along the joint velocity,
#: s: central differences have an error of order (FD_STEP |qd|)^2 ~ 1e-12 rad^2.
FD_STEP = 1e-6
#: Speed (m/s) below which a point counts as not moving towards the person under the
#: arm angle's motion: the rounding of those central differences (1e-16 m over
#: FD_STEP, ~1e-10 m/s) on the points the arm angle does not move (shoulder, wrist,
#: flange), far below any motion (1e-8 m/s is 0.4 um per 50 ms cycle).
STILL = 1e-8


def link_segments(robot: Robot, q) -> np.ndarray:
    """The four link axes: base-shoulder, shoulder-elbow, elbow-wrist, wrist-flange.

    Parameters
    ----------
    robot : Robot
    q : array, shape (..., 7), rad

    Returns
    -------
    segments : array, shape (..., 4, 2, 3), base frame, m
    """
    q = as_float_array(q, "q", (7,))
    kp = _k.key_points(robot.geometry, q)  # (..., 4, 3): shoulder, elbow, wrist, flange
    base = np.zeros_like(kp[..., :1, :])
    ends = np.concatenate([base, kp], axis=-2)  # (..., 5, 3)
    return np.stack([ends[..., :-1, :], ends[..., 1:, :]], axis=-2)


def link_point_velocities(robot: Robot, q, qd) -> np.ndarray:
    """Velocities of the link end points (base, shoulder, elbow, wrist, flange).

    Parameters
    ----------
    q, qd : array, shape (7,)
        Joints, rad, and joint velocities, rad/s.

    Returns
    -------
    velocities : array, shape (4, 2, 3), m/s
        Of each link's two axis end points, ordered as :func:`link_segments`.
    """
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    hi = link_segments(robot, q + FD_STEP * qd)
    lo = link_segments(robot, q - FD_STEP * qd)
    return (hi - lo) / (2.0 * FD_STEP)


def lever_arms(robot: Robot) -> np.ndarray:
    """Upper bounds R[i, j] of any point of link i's distance from joint j's axis, m.

    Joints 1-3 have their axes through the shoulder (joint 1's is the base z axis,
    which contains the shoulder), joint 4 through the elbow, joints 5-7 through the
    wrist centre. A point's distance from an axis is at most its distance from a point
    of the axis, which is at most the chain length from that centre to the link's far
    end, in every configuration. Joints 3, 5 and 7 turn about the axes of the
    shoulder-elbow, elbow-wrist and wrist-flange links themselves: 0 for those links.
    Joints after a link do not move it.

    Returns
    -------
    R : array, shape (4, 7)
    """
    _, d_se, d_ew, d_wf = robot.geometry
    r = np.zeros((N_LINKS, 7))
    r[1, [0, 1]] = d_se  # shoulder-elbow; joint 3 is its axis
    r[2, [0, 1, 2]] = d_se + d_ew  # elbow-wrist
    r[2, 3] = d_ew  # joint 5 is its axis
    r[3, [0, 1, 2]] = d_se + d_ew + d_wf  # wrist-flange
    r[3, 3] = d_ew + d_wf
    r[3, [4, 5]] = d_wf  # joint 7 is its axis
    return r


@dataclass(frozen=True)
class SeparationResult:
    """Separation and protective separation distance of every link/element pair.

    Arrays have shape (4, K): link (as :data:`LINK_NAMES`) by human element.

    Attributes
    ----------
    separation : array (4, K)
        S, capsule distance, m (negative: overlap).
    protective : array (4, K)
        S_p, m.
    speed_towards : array (4, K)
        Speed of the link's closest point towards the element, m/s (negative: away).
    s_h, s_r, s_s : array (4, K)
        The person's and the robot's terms and the stopping distance, m.
    stopping_time : array (4,)
        T_s per link of the task part, s.
    alpha_stopping_time : float
        T_alpha, the elbow's own stopping time, s (0: the arm angle at rest).
    speed_towards_alpha : array (4, K)
        The arm-angle part of ``speed_towards``, m/s.
    robot_point, human_point : array (4, K, 3)
        Closest points of the axes, base frame, m.
    worst : tuple of int
        (link, element) of the smallest S - S_p, or (-1, -1) without elements.
    """

    separation: np.ndarray
    protective: np.ndarray
    speed_towards: np.ndarray
    s_h: np.ndarray
    s_r: np.ndarray
    s_s: np.ndarray
    stopping_time: np.ndarray
    robot_point: np.ndarray
    human_point: np.ndarray
    worst: tuple[int, int]
    alpha_stopping_time: float = 0.0
    speed_towards_alpha: np.ndarray | None = None

    @property
    def slack(self) -> float:
        """min(S - S_p) over all pairs, m (inf without human elements)."""
        if self.separation.size == 0:
            return np.inf
        return float(np.min(self.separation - self.protective))

    @property
    def closest(self) -> tuple[float, float]:
        """(S, S_p) of the worst pair, m ((inf, 0) without human elements)."""
        if self.worst[0] < 0:
            return np.inf, 0.0
        i, k = self.worst
        return float(self.separation[i, k]), float(self.protective[i, k])


def separation(
    robot: Robot,
    q,
    qd,
    humans,
    params: SSMParameters,
    extra_radius=None,
    min_stopping_time: float = 0.0,
    qd_alpha=None,
    backend: str = "auto",
) -> SeparationResult:
    """S and S_p for every robot link and human element (module docstring).

    Parameters
    ----------
    robot : Robot
    q : array, shape (7,)
        Joints, rad.
    qd : array, shape (7,)
        Joint velocities, rad/s.
    humans : array, shape (K, 2, 3) segments or (K, 3) points, base frame, m
        Finite (clean the frame first); K may be 0.
    params : SSMParameters
    extra_radius : array, shape (K,), optional
        Added to ``params.human_radius`` per element, m (>= 0): e.g. how far a held,
        older measurement may have moved since (its age times ``human_speed``).
    min_stopping_time : float
        s (>= 0): a lower bound of :math:`T_{s,i}` for every moving link, for a
        controller that stops more slowly than its joints could (the supervisor's
        path-synchronized stop at its rate deceleration). S_s and S_h use it.
    qd_alpha : array, shape (7,), optional
        The arm-angle part of ``qd``, rad/s (module docstring): the joint velocity of the
        elbow's self-motion at the flange pose. Default: zero (all task motion).
    backend : {"auto", "numba", "numpy"}
        The compiled kernel (:mod:`elbowroom._kernels.fastssm`; ``"auto"``: where numba
        can be imported) or the numpy reference; they agree to rounding (a few ulp).

    Returns
    -------
    SeparationResult

    Examples
    --------
    At rest, a point 1 m from the flange's axis end along x:

    >>> from elbowroom import Robot
    >>> robot = Robot.iiwa7()
    >>> q = np.zeros(7)  # stretched upright: flange at (0, 0, 1.266)
    >>> res = separation(robot, q, np.zeros(7), [[1.0, 0.0, 1.266]], SSMParameters())
    >>> round(res.closest[0], 6), round(res.closest[1], 6)  # 1 - 0.1 - 0.055; 2*0.15 + 0.06
    (0.845, 0.36)
    """
    if not isinstance(params, SSMParameters):
        raise InputError(f"params: expected SSMParameters, got {type(params).__name__}")
    q = as_float_array(q, "q", (7,))
    qd = as_float_array(qd, "qd", (7,))
    if q.shape != (7,) or qd.shape != (7,):
        raise InputError(f"q, qd: expected shape (7,), got {q.shape} and {qd.shape}")
    h = as_float_array(humans, "humans", (3,))
    if h.ndim == 2:
        h = np.repeat(h[:, None, :], 2, axis=1)
    if h.ndim != 3 or h.shape[1:] != (2, 3):
        raise InputError(f"humans: expected shape (K, 2, 3) or (K, 3), got {h.shape}")
    if qd_alpha is None:
        qd_alpha = np.zeros(7)
    qd_alpha = as_float_array(qd_alpha, "qd_alpha", (7,))
    if qd_alpha.shape != (7,):
        raise InputError(f"qd_alpha: expected shape (7,), got {qd_alpha.shape}")
    if not (np.isfinite(min_stopping_time) and min_stopping_time >= 0.0):
        raise InputError(f"min_stopping_time: must be >= 0 s, got {min_stopping_time!r}")
    r_h = params.human_radius
    if extra_radius is not None:
        extra = as_float_array(extra_radius, "extra_radius", ())
        if extra.shape != (h.shape[0],) or np.any(extra < 0.0):
            raise InputError(
                f"extra_radius: expected {h.shape[0]} values >= 0, got shape {extra.shape}"
            )
        r_h = r_h + extra[None, :]
    kern = load("fastssm", backend)
    if kern is None:
        return _separation_numpy(robot, q, qd, h, params, r_h, min_stopping_time, qd_alpha)
    r_k = np.ascontiguousarray(np.broadcast_to(r_h, (1, h.shape[0]))[0], dtype=float)
    return separation_compiled(
        kern, robot.geometry, q, qd, qd_alpha, np.ascontiguousarray(h), params,
        np.asarray(params.link_radii, dtype=float), r_k, lever_arms(robot),
        robot.max_acceleration, min_stopping_time,
    )  # fmt: skip


def separation_compiled(
    kern, geom, q, qd, qd_alpha, humans, params, radii, r_h, levers, max_acc, min_t
) -> SeparationResult:
    """:func:`separation` by the compiled kernel ``kern`` (``load("fastssm")``) on
    validated, C-contiguous float64 inputs: ``humans`` (K, 2, 3), ``radii`` (4,) the
    link radii, ``r_h`` (K,) the human radius per element (with its growth),
    ``levers`` :func:`lever_arms` (4, 7), ``max_acc`` (7,). No checks (the supervisor's
    fast path; the public function checks first)."""
    const = params.intrusion + params.human_uncertainty + params.robot_uncertainty
    return result_of_arrays(
        kern.separation_arrays(
            geom, q, qd, qd_alpha, humans, radii, r_h, levers, max_acc,
            params.braking_share, float(min_t), params.human_speed, params.reaction_time,
            const,
        )
    )  # fmt: skip


def result_of_arrays(arrays) -> SeparationResult:
    """The :class:`SeparationResult` of the compiled kernel's arrays
    (:func:`elbowroom._kernels.fastssm.separation_arrays`)."""
    (sep, s_p, towards, s_h, s_r, s_s, t_s, c_p, c_q, towards_alpha, t_alpha, worst, _) = arrays
    n_k = sep.shape[1]
    return SeparationResult(
        separation=sep, protective=s_p, speed_towards=towards, s_h=s_h, s_r=s_r, s_s=s_s,
        stopping_time=t_s, robot_point=c_p, human_point=c_q,
        worst=(worst // n_k, worst % n_k) if worst >= 0 else (-1, -1),
        alpha_stopping_time=float(t_alpha), speed_towards_alpha=towards_alpha,
    )  # fmt: skip


def _separation_numpy(robot, q, qd, h, params, r_h, min_stopping_time, qd_alpha):
    """:func:`separation`'s numpy reference on validated inputs (``r_h``: scalar or
    (1, K))."""
    qd_task = qd - qd_alpha
    moving_alpha = bool(np.any(qd_alpha != 0.0))
    links = link_segments(robot, q)  # (4, 2, 3)
    vel_task = link_point_velocities(robot, q, qd_task)  # (4, 2, 3)
    vel_alpha = None
    if moving_alpha:
        # Self-motion moves the elbow only: the shoulder, wrist and flange are held at
        # zero (exact; a secant over a cycle, as a command step gives, would show them
        # moving by the self-motion manifold's curvature, ~1 mm/s at 0.5 rad/s).
        vel_alpha = np.zeros_like(vel_task)
        elbow = link_point_velocities(robot, q, qd_alpha)[1, 1]
        vel_alpha[1, 1] = vel_alpha[2, 0] = elbow
    pair = _segment_segment(
        links[:, None, 0], links[:, None, 1], h[None, :, 0], h[None, :, 1]
    )  # (4, K)
    radii = np.asarray(params.link_radii)[:, None]
    sep = pair.distance - radii - r_h
    u = pair.s[..., None]
    diff = pair.c_q - pair.c_p
    touching = pair.distance <= COINCIDENT
    n = diff / np.where(touching, 1.0, pair.distance)[..., None]

    def towards_of(vel):
        v_point = (1.0 - u) * vel[:, None, 0] + u * vel[:, None, 1]  # (4, K, 3)
        return np.where(
            touching, np.linalg.norm(v_point, axis=-1), np.einsum("ikx,ikx->ik", v_point, n)
        )

    towards_task = towards_of(vel_task)
    towards_alpha = towards_of(vel_alpha) if moving_alpha else np.zeros_like(towards_task)
    # The closest point's velocity is affine in the joint velocity: the parts add up.
    towards = towards_task + towards_alpha
    eta = params.braking_share
    brake = eta * robot.max_acceleration
    levers = lever_arms(robot)
    t_s = np.max(np.where(levers > 0.0, np.abs(qd_task) / brake, 0.0), axis=1)  # (4,)
    sweep = levers @ np.abs(qd_task)  # (4,) bound of each link's point speeds, m/s
    t_s = np.where(sweep > 0.0, np.maximum(t_s, min_stopping_time), t_s)
    s_s = np.repeat((0.5 * t_s * sweep)[:, None], h.shape[0], 1)  # (4, K)
    t_pair = np.repeat(t_s[:, None], h.shape[0], 1)
    t_alpha = 0.0
    if moving_alpha:
        t_alpha = alpha_stopping_time(robot, qd_alpha, eta)
        approach = towards_alpha > STILL
        with np.errstate(invalid="ignore"):  # inf * 0 where the elbow does not approach
            s_s = s_s + np.where(approach, 0.5 * t_alpha * towards_alpha, 0.0)
        t_pair = np.where(approach, np.maximum(t_pair, t_alpha), t_pair)
    s_h = params.human_speed * (params.reaction_time + t_pair)
    s_r = np.maximum(towards, 0.0) * params.reaction_time
    const = params.intrusion + params.human_uncertainty + params.robot_uncertainty
    s_p = s_h + s_r + s_s + const
    worst = (-1, -1)
    if sep.size:
        flat = int(np.argmin(sep - s_p))
        worst = (flat // sep.shape[1], flat % sep.shape[1])
    return SeparationResult(
        separation=sep, protective=s_p, speed_towards=towards, s_h=s_h, s_r=s_r, s_s=s_s,
        stopping_time=t_s, robot_point=pair.c_p, human_point=pair.c_q, worst=worst,
        alpha_stopping_time=t_alpha, speed_towards_alpha=towards_alpha,
    )  # fmt: skip


def alpha_stopping_time(robot: Robot, qd_alpha, braking_share: float) -> float:
    r"""The elbow's stopping time :math:`T_\alpha` (module docstring), s.

    Each joint's arm-angle part braking at the share :math:`1 - \eta` of its
    acceleration limit the task's stop leaves; the slowest joint sets the time.
    ``inf`` where the elbow moves and :math:`\eta = 1`; 0 at rest.

    Parameters
    ----------
    robot : Robot
    qd_alpha : array, shape (7,)
        The arm-angle part of the joint velocity, rad/s.
    braking_share : float
        :math:`\eta` in (0, 1].

    Examples
    --------
    >>> from elbowroom import Robot
    >>> robot = Robot.iiwa7()
    >>> qd = np.zeros(7); qd[0] = 0.5 * robot.max_acceleration[0]  # 0.5 s at full
    >>> round(alpha_stopping_time(robot, qd, 0.5), 12)
    1.0
    """
    qd_alpha = np.abs(np.asarray(qd_alpha, dtype=float))
    if not np.any(qd_alpha > 0.0):
        return 0.0
    share = 1.0 - float(braking_share)
    if share <= 0.0:
        return float("inf")
    return float(np.max(qd_alpha / (share * robot.max_acceleration)))


def arm_angle_part(robot: Robot, q, q_prev, dt: float, config: int | None = None) -> np.ndarray:
    r"""The arm-angle part :math:`\dot q_\alpha` of the command step ``q_prev -> q``, rad/s.

    :math:`\dot q_\alpha = (q - q_\tau)/\Delta t` with :math:`q_\tau` the joints of
    ``q``'s flange pose at ``q_prev``'s arm angle (the same configuration): the
    step's motion splits into the task's (``q_prev`` to :math:`q_\tau`, the pose
    changing at a fixed arm angle) and the elbow's (:math:`q_\tau` to ``q``, the arm
    angle changing at a fixed pose). Zero where the arm angle did not change or the
    pose is not reachable at the previous arm angle (all of it counted as task motion).

    Parameters
    ----------
    robot : Robot
    q, q_prev : array, shape (7,)
        Joints of this and the previous command, rad.
    dt : float
        The step's duration, s (> 0).
    config : int, optional
        Global configuration (default: ``q``'s).

    Returns
    -------
    qd_alpha : array, shape (7,)

    Examples
    --------
    The elbow turned about the shoulder-wrist axis by 0.01 rad, the flange still:

    >>> from elbowroom import Robot
    >>> robot = Robot.iiwa7()
    >>> q0 = np.array([0.1, 0.5, 0.2, -1.2, 0.3, 0.6, 0.0])
    >>> pose = robot.fk(q0)
    >>> q1 = np.array(robot.ik_q(pose, robot.arm_angle(q0) + 0.01, robot.config(q0))[0])
    >>> bool(np.allclose(arm_angle_part(robot, q1, q0, 0.05), (q1 - q0) / 0.05))
    True
    """
    q = as_float_array(q, "q", (7,))
    q_prev = as_float_array(q_prev, "q_prev", (7,))
    if q.shape != (7,) or q_prev.shape != (7,):
        raise InputError(f"q, q_prev: expected shape (7,), got {q.shape} and {q_prev.shape}")
    if not (np.isfinite(dt) and dt > 0.0):
        raise InputError(f"dt: must be > 0 s, got {dt!r}")
    a, a_prev = float(robot.arm_angle(q)), float(robot.arm_angle(q_prev))
    if a == a_prev:
        return np.zeros(7)
    cfg = robot.config(q) if config is None else int(config)
    q_task, status = robot.ik_q(robot.fk(q), a_prev, cfg)
    if status == _k.IKStatus.UNREACHABLE:
        return np.zeros(7)
    q_task = np.asarray(q_task, dtype=float)
    q_task = q_task - 2.0 * np.pi * np.round((q_task - q) / (2.0 * np.pi))  # unwrap towards q
    return (q - q_task) / dt
