r"""Dynamic replay: a run's joint commands on the URDF robot with mass, torque limits, motors.

:func:`elbowroom.validate.replay` checks kinematics (a servo strong enough to follow
anything up to the speed limit). This module asks what the commands do to a robot
that has mass: PyBullet's rigid-body dynamics of pybullet_data's
``kuka_iiwa/model.urdf`` (LBR iiwa 14 R820 geometry, loaded by
:class:`elbowroom.validation._bullet.Scene`), stepped at :data:`PHYSICS_DT` = 1 ms, each joint
driven by PyBullet's ``POSITION_CONTROL`` motor.

Model (:func:`dynamic_replay`)
------------------------------
* **Commands.** The run gives one joint command per sample time ``dt`` (60 ms in
  the paper). A position interface fed that slowly interpolates to its servo rate;
  here the *reference* is the **linear interpolation** between consecutive
  commands with one sample of latency: over ``[t_n, t_n + dt]`` it moves from
  ``q[n-1]`` to ``q[n]`` at the constant velocity ``(q[n] - q[n-1]) / dt``, so
  command ``n`` is reached at ``t_n + dt`` (it was computed at ``t_n``). A
  zero-order hold is not used: its steps would ask for unbounded velocity at every
  sample, which no method intends (their speed limits hold over a sample).
* **Without the stage** the motors get the reference (position and its
  velocity): its velocity steps at every sample, its acceleration is an impulse.
* **With the stage** a :class:`~elbowroom.control.hardware.HardwareStage` runs at
  the physics rate (the rate of the robot's interface, where it belongs: run at
  the 60 ms sample time, its output would again need interpolating), its target
  the reference position and velocity at every tick, and the motors get its
  output. The stage uses the URDF robot's limits (``Robot.iiwa14()``: the
  R820's joint speeds, :data:`~elbowroom.kinematics.robot.IIWA_MAX_ACCELERATION`, jerk 400
  rad/s^3).
* **Motors.** ``setJointMotorControlArray(POSITION_CONTROL)`` with
  ``targetPosition`` and ``targetVelocity`` the setpoint, ``positionGain =
  PHYSICS_DT / time_constant`` and ``velocityGain`` 1, ``forces`` the URDF's joint
  effort limits (300 N m on every joint of this URDF; pass ``max_torque`` for
  others, e.g. :data:`KUKA_IIWA14_TORQUE`). Measured on this URDF: unsaturated,
  PyBullet's motor with velocityGain 1 follows the setpoint velocity in one step
  and removes the fraction ``positionGain`` of the position error per step, a
  first-order position loop of time constant ``time_constant``; default
  :data:`POSITION_TIME_CONSTANT` = 10 ms (a 16 Hz position loop: our choice, KUKA
  does not publish its servo bandwidth). The torque cap is where mass enters:
  a velocity step needs ``inertia x step / PHYSICS_DT``.
* **Scene.** Gravity off and joint damping removed as in
  :func:`elbowroom.validate.replay` (the KUKA controller compensates gravity); the
  URDF's link masses and inertias are pybullet_data's (approximate).

Errors are achieved minus reference at every physics tick, per joint (rad) and at
the flange (position m, rotation rad, by ``robot.fk`` of achieved and reference
joints), reported as p50, p99 and max; again over the ticks whose reference is
within the joint limits only (``within_limits``): where it is not, the URDF's limit
stops the joint whatever the commands, and a motor pushing against it saturates.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._checks import as_float_array, joint_trajectory, positive_scalar
from ..control.hardware import HardwareStage
from ..control.limit_check import limit_excess
from ..control.stage_result import StageFlag
from ..errors import InputError
from ..kinematics.robot import Robot

__all__ = [
    "KUKA_IIWA14_TORQUE",
    "PHYSICS_DT",
    "POSITION_TIME_CONSTANT",
    "DynamicReplay",
    "dynamic_replay",
    "dynamic_validation",
    "write_json",
]

#: Physics and servo step, s (the iiwa's fastest FRI period, 1 ms).
PHYSICS_DT = 0.001
#: Time constant of the position loop, s (module docstring: our choice).
POSITION_TIME_CONSTANT = 0.01
#: KUKA's maximum joint torques of the LBR iiwa 14 R820, N m (KUKA brochure, as recorded
#: in Drake's ``manipulation/models/iiwa_description/README.md``).
KUKA_IIWA14_TORQUE = (320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0)
#: A motor torque within this fraction of its cap counts as saturated.
SATURATION = 0.999
#: Sample times are multiples of the physics step to this relative tolerance.
RATE_RTOL = 1e-9
#: Percentiles reported.
PERCENTILES = (50.0, 99.0)


@dataclass(frozen=True)
class DynamicReplay:
    """One dynamic replay, one row per physics tick (state after the tick).

    Attributes
    ----------
    t : array, shape (M,)
        Tick times, s (the first command at 0).
    reference : array, shape (M, 7)
        The interpolated command (module docstring), rad.
    setpoint : array, shape (M, 7)
        What the motors got: the reference, or the stage's output, rad.
    q, qd : arrays, shape (M, 7)
        Achieved joint angles (rad) and velocities (rad/s).
    torque : array, shape (M, 7)
        Applied motor torques, N m.
    max_torque : array, shape (7,)
        The motors' torque caps, N m.
    flange_position_error, flange_rotation_error : arrays, shape (M,)
        Achieved flange vs the reference's flange, m and rad.
    stage_flags : array of int, shape (M,), or None
        :class:`~elbowroom.control.stage_result.StageFlag` values (None without the stage).
    """

    t: np.ndarray
    reference: np.ndarray
    setpoint: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    torque: np.ndarray
    max_torque: np.ndarray
    flange_position_error: np.ndarray
    flange_rotation_error: np.ndarray
    stage_flags: np.ndarray | None

    def summary(self, robot: Robot) -> dict:
        """Percentiles of the errors, limit use of the setpoints, torque saturation (JSON)."""

        def stats(x: np.ndarray, axis=0) -> dict:
            out = {f"p{p:g}": np.percentile(x, p, axis=axis) for p in PERCENTILES}
            out["max"] = np.max(x, axis=axis)
            return {k: np.round(v, 12).tolist() for k, v in out.items()}

        ex = limit_excess(self.setpoint, PHYSICS_DT, robot)
        frac = np.abs(self.torque) / self.max_torque
        inside = robot.within_limits(self.reference)
        return {
            "joint_error_rad": stats(np.abs(self.q - self.reference)),
            "flange_position_error_m": stats(self.flange_position_error),
            "flange_rotation_error_rad": stats(self.flange_rotation_error),
            "reference_within_limits_share": float(np.mean(inside)),
            "within_limits": None
            if not inside.any()
            else {
                "flange_position_error_m": stats(self.flange_position_error[inside]),
                "flange_rotation_error_rad": stats(self.flange_rotation_error[inside]),
                "torque_saturated_share": float(
                    np.mean(np.any(frac[inside] >= SATURATION, axis=1))
                ),
            },
            "setpoint_limit_excess": {
                "speed": ex.speed.round(6).tolist(),
                "acceleration": ex.acceleration.round(6).tolist(),
                "jerk": ex.jerk.round(6).tolist(),
            },
            "torque_peak_fraction": frac.max(axis=0).round(6).tolist(),
            "torque_saturated_share": float(np.mean(np.any(frac >= SATURATION, axis=1))),
            "stage_fallback_ticks": (
                None
                if self.stage_flags is None
                else int(np.count_nonzero(self.stage_flags & StageFlag.FALLBACK))
            ),
        }


def _reference(q: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation with one sample of latency (module docstring), k ticks a sample."""
    prev = np.concatenate([q[:1], q[:-1]])
    s = (np.arange(1, k + 1) / k)[None, :, None]
    ref = prev[:, None, :] + s * (q - prev)[:, None, :]
    vel = np.broadcast_to(((q - prev) / (k * PHYSICS_DT))[:, None, :], ref.shape)
    return ref.reshape(-1, 7), np.ascontiguousarray(vel.reshape(-1, 7))


def dynamic_replay(
    q,
    dt: float,
    robot: Robot | None = None,
    *,
    stage: bool = True,
    time_constant: float = POSITION_TIME_CONSTANT,
    max_torque=None,
) -> DynamicReplay:
    """Replay joint commands on the URDF robot with dynamics (module docstring).

    Parameters
    ----------
    q : array, shape (N, 7)
        Joint commands, rad, one per sample, for the URDF's geometry (see
        :func:`elbowroom.validation.replay.resolve_joints`).
    dt : float
        Sample time of the commands, s: a multiple of :data:`PHYSICS_DT`.
    robot : Robot, optional
        Limits for the stage and the flange for the errors; default ``Robot.iiwa14()``.
    stage : bool
        Put a :class:`~elbowroom.control.hardware.HardwareStage` between the
        reference and the motors.
    time_constant : float
        Position-loop time constant, s (positionGain = PHYSICS_DT / time_constant).
    max_torque : array, shape (7,), optional
        Motor torque caps, N m; default the URDF's effort limits.

    Returns
    -------
    DynamicReplay
    """
    from . import _bullet
    from .replay import _pose_errors, _require_pybullet

    _require_pybullet()
    robot = Robot.iiwa14() if robot is None else robot
    if not isinstance(robot, Robot):
        raise InputError(f"robot: expected a Robot, got {type(robot).__name__}")
    q = joint_trajectory(q, "q", 2)
    dt = positive_scalar(dt, "dt")
    k = round(dt / PHYSICS_DT)
    if k < 1 or abs(k * PHYSICS_DT - dt) > RATE_RTOL * dt:
        raise InputError(f"dt: expected a multiple of the physics step {PHYSICS_DT} s, got {dt}")
    tau = positive_scalar(time_constant, "time_constant")
    if tau < PHYSICS_DT:
        raise InputError(
            f"time_constant: must be >= the physics step {PHYSICS_DT} s (positionGain <= 1),"
            f" got {tau}"
        )
    gain = PHYSICS_DT / tau
    ref, ref_v = _reference(q, k)
    m = len(ref)
    setpoint, set_v = ref, ref_v
    flags = None
    if stage:
        hw = HardwareStage(robot, PHYSICS_DT)
        hw.reset(np.clip(q[0], robot.lower, robot.upper))
        states, flags = hw.run(ref, ref_v)
        setpoint, set_v = states[:, 0], states[:, 1]
    qa, qda, torque = np.empty((m, 7)), np.empty((m, 7)), np.empty((m, 7))
    joints = list(range(7))
    with _bullet.Scene(0.05) as scene:
        pb, cid, body = scene.pb, scene.cid, scene.body
        if max_torque is None:
            caps = np.array([pb.getJointInfo(body, j, physicsClientId=cid)[10] for j in joints])
        else:
            caps = as_float_array(max_torque, "max_torque", (7,))
            if caps.ndim != 1 or np.any(caps <= 0.0):
                raise InputError(f"max_torque: expected 7 positive torques in N m, got {caps}")
        forces = caps.tolist()
        pb.setTimeStep(PHYSICS_DT, physicsClientId=cid)
        scene.reset(q[0])
        gains_p, gains_v = [gain] * 7, [1.0] * 7
        for i in range(m):
            pb.setJointMotorControlArray(
                body,
                joints,
                pb.POSITION_CONTROL,
                targetPositions=setpoint[i].tolist(),
                targetVelocities=set_v[i].tolist(),
                forces=forces,
                positionGains=gains_p,
                velocityGains=gains_v,
                physicsClientId=cid,
            )
            pb.stepSimulation(physicsClientId=cid)
            st = pb.getJointStates(body, joints, physicsClientId=cid)
            qa[i] = [s[0] for s in st]
            qda[i] = [s[1] for s in st]
            torque[i] = [s[3] for s in st]
    pos, rot = _pose_errors(robot.fk(qa), robot.fk(ref))
    t = (np.arange(m) + 1) * PHYSICS_DT
    return DynamicReplay(t, ref, setpoint, qa, qda, torque, caps, pos, rot, flags)


def dynamic_validation(
    run,
    *,
    robot: Robot | None = None,
    time_constant: float = POSITION_TIME_CONSTANT,
    max_torque=None,
    samples: int | None = None,
) -> dict:
    """Dynamic replay of a run with and without the stage; the summary of each (JSON).

    Parameters
    ----------
    run : RunRecord, path or scenario name (see :func:`elbowroom.validation.replay.load_run`)
    robot, time_constant, max_torque
        As :func:`dynamic_replay`.
    samples : int, optional
        Replay only the first ``samples`` commands (>= 2).

    Returns
    -------
    dict
        ``settings`` and ``with_stage`` / ``without_stage`` summaries
        (:meth:`DynamicReplay.summary`).
    """
    from .replay import load_run, resolve_joints

    record, robot, notes = load_run(run, robot)
    q_cmd, info = resolve_joints(record, robot)
    if samples is not None:
        if not isinstance(samples, int | np.integer) or samples < 2:
            raise InputError(f"samples: expected an integer >= 2, got {samples!r}")
        q_cmd = q_cmd[: int(samples)]
    out = {
        "settings": {
            "physics_dt_s": PHYSICS_DT,
            "sample_dt_s": record.dt,
            "samples": len(q_cmd),
            "commands": "linear interpolation between consecutive commands, one sample of"
            " latency; stage at the physics rate",
            "position_gain": PHYSICS_DT / time_constant,
            "velocity_gain": 1.0,
            "position_time_constant_s": time_constant,
            "gravity": "off (compensated by the robot's controller)",
            "robot": robot.name,
            "notes": notes,
            "resolved_joints": info["resolved"],
        }
    }
    for key, use in (("without_stage", False), ("with_stage", True)):
        rep = dynamic_replay(
            q_cmd,
            record.dt,
            robot,
            stage=use,
            time_constant=time_constant,
            max_torque=max_torque,
        )
        out[key] = rep.summary(robot)
        out["settings"]["max_torque_Nm"] = rep.max_torque.tolist()
    return out


def write_json(data: dict, path) -> Path:
    """Write ``data`` as JSON atomically (a temporary file in the directory, then replace)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(data, fh, indent=2, allow_nan=False)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _format(result: dict) -> str:
    """Two lines for the CLI."""
    lines = []
    for key in ("without_stage", "with_stage"):
        s = result[key]
        fp = s["flange_position_error_m"]
        lines.append(
            f"dynamic {key.replace('_', ' ')}: flange error p50 {fp['p50'] * 1e3:.3g} mm,"
            f" p99 {fp['p99'] * 1e3:.3g} mm, max {fp['max'] * 1e3:.3g} mm;"
            f" torque saturated {s['torque_saturated_share']:.1%} of ticks"
        )
    return "\n".join(lines)
