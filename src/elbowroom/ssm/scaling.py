r"""Task time scaling: the task path as a function of task time, and the joint limits.

A supervised run follows a task path :math:`T(s)` (flange pose as a function of the
task time :math:`s`, s) with progress :math:`s(t)` whose rate :math:`\dot s \in [0, 1]` is
chosen every cycle. This module holds the pieces that do not depend on people:

- :class:`TaskPath`: poses sampled at task times, interpolated on SE(3) (position
  linearly, orientation by spherical linear interpolation: between samples
  :math:`R_i` and :math:`R_{i+1}`, :math:`R(w) = R_i \exp(w\,\log(R_i^T R_{i+1}))`, the
  rotation vector of each interval taken from :class:`scipy.spatial.transform.Slerp`,
  the product in closed form on quaternions, as Slerp computes it, to rounding): exact
  at the samples, constant speed and constant angular velocity between them; held at
  the ends.
- :func:`admissible`: whether a joint command keeps every joint within its position,
  speed and acceleration limits, and able to stop before a position limit.
- :func:`limited_track`: the command nearest a reference that is admissible (per-joint
  speed- and acceleration-limited tracking that can always stop at the reference).

Discrete limits (the command stream :math:`q_k`, period :math:`\Delta t`):
:math:`\dot q_k = (q_k - q_{k-1})/\Delta t`, :math:`|\dot q_k| \le \dot q_{max}`,
:math:`|\dot q_k - \dot q_{k-1}| \le \ddot q_{max} \Delta t`, :math:`q_{min} \le q_k \le
q_{max}`, and the braking distance at full deceleration,
:math:`|\dot q_k| \Delta t + \dot q_k^2 / (2 \ddot q_{max})`, fits before the limit the
joint moves towards (an upper bound of :math:`\Delta t \sum_{n \ge 1} (|\dot q_k| -
n \ddot q_{max} \Delta t)^+`), so that a stop is always possible inside the limits.
"""

from __future__ import annotations

import math

import numpy as np

from .._checks import as_float_array, as_pose
from ..errors import InputError
from ..kinematics.robot import Robot

__all__ = ["LIMIT_TOL", "TaskPath", "admissible", "limited_track"]

#: Rotation angle (rad) up to which a rotation vector's quaternion uses the Taylor
#: series of sin(x/2)/x (scipy's Rotation.from_rotvec switches at the same angle:
#: the series' error there is below 1e-19, the division's rounding is not).
SMALL_ANGLE = 1e-3

#: Relative tolerance of the speed and acceleration checks, and absolute one (rad) of
#: the position check: floating-point rounding of commands built to meet the limits
#: exactly (1e-9 of a limit is far below any controller's resolution).
LIMIT_TOL = 1e-9


class TaskPath:
    """Flange poses as a function of task time, interpolated on SE(3).

    Parameters
    ----------
    times : array, shape (N,)
        Strictly increasing task times, s (N >= 1).
    poses : array, shape (N, 4, 4)
        Flange (or TCP) poses in the base frame at those times.

    Examples
    --------
    >>> p = np.eye(4); q = np.eye(4); q[0, 3] = 1.0
    >>> path = TaskPath([0.0, 2.0], [p, q])
    >>> float(path.pose(0.5)[0, 3]), path.duration
    (0.25, 2.0)
    """

    def __init__(self, times, poses) -> None:
        from scipy.spatial.transform import Rotation, Slerp

        t = as_float_array(times, "times", ())
        if t.ndim != 1 or t.size < 1:
            raise InputError(f"times: expected shape (N,) with N >= 1, got {t.shape}")
        if np.any(np.diff(t) <= 0.0):
            raise InputError("times: must be strictly increasing")
        p = as_pose(poses, "poses")
        if p.shape != (t.size, 4, 4):
            raise InputError(f"poses: expected shape ({t.size}, 4, 4), got {p.shape}")
        self.times = t
        self.poses = p.copy()
        self._rot = Rotation.from_matrix(p[:, :3, :3])
        self._slerp = Slerp(t, self._rot) if t.size > 1 else None
        if self._slerp is not None:
            # Per interval: the start's quaternion (x, y, z, w) and Slerp's rotation vector
            # to the end, as plain floats for pose()'s closed form.
            quat = np.ascontiguousarray(self._rot.as_quat()[:-1], dtype=float)
            rotvec = np.ascontiguousarray(self._slerp.rotvecs, dtype=float)
            self._quat, self._rotvec = quat.tolist(), rotvec.tolist()
            #: The same as arrays, for the compiled path_pose (elbowroom._kernels.fastssm).
            self.arrays = (np.ascontiguousarray(t), np.ascontiguousarray(self.poses), quat, rotvec)
        else:
            self.arrays = None

    @classmethod
    def from_scenario(cls, scenario) -> TaskPath:
        """The path of a :class:`~elbowroom.Scenario`: its poses at its sample times."""
        return cls(scenario.times, scenario.poses)

    @property
    def start(self) -> float:
        return float(self.times[0])

    @property
    def duration(self) -> float:
        """Task time of the last sample, s."""
        return float(self.times[-1])

    def pose(self, s: float) -> np.ndarray:
        """The pose at task time ``s`` (clamped to the sampled range), shape (4, 4)."""
        s = min(max(float(s), self.start), self.duration)
        if self._slerp is None:
            return self.poses[0].copy()
        i = int(np.searchsorted(self.times, s, side="right")) - 1
        i = min(max(i, 0), self.times.size - 2)
        t0, t1 = self.times[i], self.times[i + 1]
        w = (s - t0) / (t1 - t0)
        out = np.eye(4)
        if w <= 0.0:
            return self.poses[i].copy()
        if w >= 1.0:
            return self.poses[i + 1].copy()
        out[:3, :3] = _slerp_matrix(self._quat[i], self._rotvec[i], w)
        out[:3, 3] = (1.0 - w) * self.poses[i, :3, 3] + w * self.poses[i + 1, :3, 3]
        return out


def _slerp_matrix(quat, rotvec, w: float) -> list[list[float]]:
    """The rotation matrix of ``quat * exp(w rotvec)`` (quaternions (x, y, z, w), plain
    floats): Slerp's interpolant in closed form (module docstring). Rows, (3, 3)."""
    vx, vy, vz = w * rotvec[0], w * rotvec[1], w * rotvec[2]
    angle = math.sqrt(vx * vx + vy * vy + vz * vz)
    if angle <= SMALL_ANGLE:
        a2 = angle * angle
        scale = 0.5 - a2 / 48.0 + a2 * a2 / 3840.0
    else:
        scale = math.sin(0.5 * angle) / angle
    bx, by, bz, bw = scale * vx, scale * vy, scale * vz, math.cos(0.5 * angle)
    ax, ay, az, aw = quat
    # Hamilton product a b.
    x = aw * bx + bw * ax + (ay * bz - az * by)
    y = aw * by + bw * ay + (az * bx - ax * bz)
    z = aw * bz + bw * az + (ax * by - ay * bx)
    r = aw * bw - (ax * bx + ay * by + az * bz)
    n = math.sqrt(x * x + y * y + z * z + r * r)
    x, y, z, r = x / n, y / n, z / n, r / n
    x2, y2, z2, r2 = x * x, y * y, z * z, r * r
    xy, zr, xz, yr, yz, xr = x * y, z * r, x * z, y * r, y * z, x * r
    return [
        [x2 - y2 - z2 + r2, 2.0 * (xy - zr), 2.0 * (xz + yr)],
        [2.0 * (xy + zr), -x2 + y2 - z2 + r2, 2.0 * (yz - xr)],
        [2.0 * (xz - yr), 2.0 * (yz + xr), -x2 - y2 + z2 + r2],
    ]


def stopping_room(robot: Robot, q: np.ndarray, qd: np.ndarray, dt: float) -> np.ndarray:
    """Distance (rad) left before the limit each joint moves towards, minus its braking
    distance at full deceleration (module docstring); >= 0 where a stop fits. Shape (7,)."""
    brake = np.abs(qd) * dt + qd * qd / (2.0 * robot.max_acceleration)
    room = np.where(qd > 0.0, robot.upper - q, np.where(qd < 0.0, q - robot.lower, np.inf))
    return room - brake


def admissible(robot: Robot, q, q_prev, qd_prev, dt: float) -> tuple[bool, str]:
    """Whether the command ``q`` after ``q_prev`` (at joint velocity ``qd_prev``) is
    within every limit; (ok, name of the first violated limit or "").

    Compiled (:func:`elbowroom._kernels.fastssm.admissible_code`, the same checks in
    the same order) where numba can be imported, else :func:`_admissible_numpy`."""
    q = np.asarray(q, dtype=float)
    if q.shape != (7,):
        return False, "nonfinite"
    kern = _FASTSSM[0] if _FASTSSM else _fastssm()
    if kern is None:
        return _admissible_numpy(robot, q, q_prev, qd_prev, dt)
    code = kern.admissible_code(
        q, np.asarray(q_prev, dtype=float), np.asarray(qd_prev, dtype=float), float(dt),
        robot.lower, robot.upper, robot.max_speed, robot.max_acceleration,
    )  # fmt: skip
    return code == 0, LIMIT_NAMES[code]


#: admissible's names of the violated limit, by the compiled kernel's code.
LIMIT_NAMES = ("", "nonfinite", "position", "speed", "acceleration", "stopping")
_FASTSSM: list = []


def _fastssm():
    """The compiled kernels (``load("fastssm")``), or None; loaded once."""
    from .._kernels import load

    _FASTSSM.append(load("fastssm"))
    return _FASTSSM[0]


def _admissible_numpy(robot: Robot, q, q_prev, qd_prev, dt: float) -> tuple[bool, str]:
    """:func:`admissible`'s numpy reference."""
    q = np.asarray(q, dtype=float)
    if q.shape != (7,) or not np.all(np.isfinite(q)):
        return False, "nonfinite"
    if np.any(q < robot.lower - LIMIT_TOL) or np.any(q > robot.upper + LIMIT_TOL):
        return False, "position"
    qd = (q - q_prev) / dt
    if np.any(np.abs(qd) > robot.max_speed * (1.0 + LIMIT_TOL)):
        return False, "speed"
    if np.any(np.abs(qd - qd_prev) > robot.max_acceleration * dt * (1.0 + LIMIT_TOL)):
        return False, "acceleration"
    if np.any(stopping_room(robot, q, qd, dt) < -LIMIT_TOL):
        return False, "stopping"
    return True, ""


def limited_track(robot: Robot, target, q_prev, qd_prev, dt: float) -> np.ndarray:
    r"""The next command towards ``target`` within every limit, shape (7,).

    Per joint: the target is clamped into the position limits; the desired speed is
    the largest :math:`v` with :math:`2 v \Delta t + v^2/(2 \ddot q_{max}) \le |e|`
    (after this step's motion :math:`v \Delta t` it can still stop at the target,
    the braking bound of :func:`admissible`), capped at the speed limit, signed towards the
    target; the speed change is then clipped to :math:`\pm \ddot q_{max} \Delta t`.
    Where the previous command was admissible (it could stop inside the limits), so
    is this one.
    """
    a = robot.max_acceleration
    tgt = np.clip(np.asarray(target, dtype=float), robot.lower, robot.upper)
    tgt = np.where(np.isfinite(tgt), tgt, q_prev)
    e = tgt - q_prev
    v_stop = a * (np.sqrt(4.0 * dt * dt + 2.0 * np.abs(e) / a) - 2.0 * dt)
    v_des = np.sign(e) * np.minimum(v_stop, robot.max_speed)
    qd = np.clip(v_des, qd_prev - a * dt, qd_prev + a * dt)
    qd = np.clip(qd, -robot.max_speed, robot.max_speed)
    return q_prev + qd * dt
