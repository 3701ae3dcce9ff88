r"""Validation on the real iiwa model: replay in PyBullet, mesh-level clearance, limits.

The outputs are written by :mod:`~elbowroom.validation.outputs`, the renders made by
:mod:`~elbowroom.validation.render`, the ``validate`` command is
:mod:`~elbowroom.validation.command`, and the physics replay is
:mod:`~elbowroom.validation.dynamic`.

Our kinematics and safety volume are models. This module replays a run on
pybullet_data's ``kuka_iiwa/model.urdf`` (LBR iiwa 14 R820 geometry, the real
link meshes) and measures what the real robot's links do.

Procedure (:func:`validate_run`)
--------------------------------
1. **Joints for the URDF.** A run made with another geometry (the paper's
   iiwa 7 R800) would not track on the R820 URDF, so its joints are re-solved:
   ``q = Robot.iiwa14().ik(pose_n, alpha_f[n], config)`` for the run's target poses,
   commanded arm angles :math:`\alpha_f` and configuration. A run made with the
   R820 geometry is replayed as it is. Unreachable samples hold the last
   reachable command (as the controller does) and are counted.
2. **Replay.** DIRECT mode, fixed base, **gravity off** (the KUKA controller
   compensates gravity; this is a kinematic check), joint damping removed. At
   each sample the command is sent with ``setJointMotorControl2(POSITION_CONTROL,
   positionGain=1, velocityGain=1, maxVelocity=robot.max_speed)`` — the real
   joint speed limits of :class:`~elbowroom.kinematics.robot.Robot` (the URDF's
   ``velocity="10"`` are placeholders) — and simulated for one sample time
   ``dt`` in :data:`SUBSTEPS` steps; the state at the end of sample ``n`` is
   compared with target ``n``. The initial posture is the first command. The
   URDF's joint limits equal KUKA's, and PyBullet enforces them.
3. **Flange frame.** The URDF ends at link_7, 0.081 m past the wrist; the
   flange is 0.045 m further along link_7's z axis
   (:data:`~elbowroom.validation._bullet.FLANGE_FROM_LINK7`). We compare the *flange* pose
   (link_7 pose translated by ``robot.d_wf - 0.081`` along its z, then the
   robot's tool, if any) with the target: the run's poses are flange poses.
   With ``Robot.iiwa14(urdf_link7=True)`` the offset is 0 and link_7 is compared.
4. **Mesh clearance.** Each obstacle segment (a human arm's upper arm or forearm)
   becomes a capsule of radius ``capsule_radius`` (default :data:`ARM_RADIUS`);
   ``getClosestPoints`` gives the distance between it and every link's collision
   shape (link_0 to link_7, convex hulls with a 1 mm margin, so slightly
   conservative).
5. **Model vs mesh.** Our safety-volume margin
   (:meth:`~elbowroom.safety.volume.SafetyVolume.segment_margin`, the run's ``r_min``,
   ``r_max``) on the achieved posture's key points (R820 geometry) against the
   mesh distance: the smallest mesh distance where the margin is >= 0 says how
   conservative (positive) or unsafe (negative) the cones are, per link.

Outputs (when ``out_dir`` is given): ``validation.json``, ``links.csv`` and
``links.md`` (one row per link), ``validation.npz`` (per-sample arrays),
``mesh_distance.png``, ``tracking.png``, ``margin_vs_mesh.png``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._checks import as_float_array, joint_trajectory, positive_scalar
from ..errors import InputError
from ..kinematics.robot import URDF_LINK7_OFFSET, Robot
from .outputs import write_outputs

__all__ = [
    "ARM_RADIUS",
    "SUBSTEPS",
    "THRESHOLD",
    "Replay",
    "load_run",
    "replay",
    "resolve_joints",
    "validate_run",
]

#: Default capsule radius of a human upper arm / forearm, m. 0.045 m is the middle of
#: the 0.04-0.05 m range of ``elbowroom.experiments.scenarios`` (adult arm circumference about
#: 0.26-0.32 m, r = C / 2 pi). Adult mid-upper-arm circumferences in national surveys
#: (US NHANES anthropometric reference data) reach 0.32-0.35 m on average for men, so
#: a thick upper arm is ~0.055 m: pass ``capsule_radius=0.055`` for that case.
ARM_RADIUS = 0.045
#: Default "close" threshold on the mesh distance, m (shares below 0 and below this).
THRESHOLD = 0.05
#: Physics steps per sample. Measured on a slow trajectory at dt = 0.06 s: 4 steps
#: leave a servo lag of 9e-6 rad, 10 steps 2e-6 rad, 20 steps 2.5e-7 rad.
SUBSTEPS = 20
#: Achieved joints beyond a limit by more than this count as violations, rad
#: (PyBullet's limit constraint is soft to ~1e-6 rad).
LIMIT_TOL = 1e-4
#: Achieved speeds above (1 + SPEED_TOL) x the limit count as violations (the
#: servo's velocity cap is met to the solver's accuracy).
SPEED_TOL = 1e-3
#: Geometry agreement (m) under which a run's robot counts as the URDF's.
GEOMETRY_TOL = 1e-9
#: Scenario names accepted as ``run`` ("paper:<method>" picks the avoider method).
SCENARIOS = ("paper",)
#: The paper's scene iterations (Figures 5-6), rendered by the CLI when in range.
PAPER_ITERATIONS = (76, 179, 390, 407)
#: Missing obstacle elements (any NaN coordinate: tracker dropouts, a documented input)
#: are parked this far below the base for the replay, m: beyond ``_bullet.QUERY_DISTANCE``
#: (10 m), so they have no mesh distance (inf), as an absent obstacle has none.
PARK_DEPTH = 100.0
URDF_NOTE = (
    "pybullet_data kuka_iiwa/model.urdf: LBR iiwa 14 R820 geometry (the paper's robot is the"
    " iiwa 7 R800); joints solved with Robot.iiwa14() geometry"
)


def _require_pybullet() -> None:
    try:
        import pybullet  # noqa: F401
        import pybullet_data  # noqa: F401
    except ImportError as exc:  # pragma: no cover - the test environment has pybullet
        raise InputError(
            "validation: pybullet is not installed (pip install 'elbowroom[validation]')"
        ) from exc


# --------------------------------------------------------------------------- inputs


def load_run(run, robot: Robot | None = None):
    """The record, the URDF robot model and notes for a run argument.

    Parameters
    ----------
    run : RunRecord, path or str
        A record; a ``run.npz`` path (or a directory holding one); or a scenario
        name: ``"paper"`` (the paper's experiment on ``Robot.iiwa14()``, run with
        :func:`~elbowroom.experiments.simulation.run_batch`) or ``"paper:<method>"``.
    robot : Robot, optional
        The URDF's robot model; default ``Robot.iiwa14()``, or
        ``Robot.iiwa14(urdf_link7=True)`` when the run's flange is link_7.

    Returns
    -------
    record : RunRecord
    robot : Robot
    notes : list of str
    """
    from ..experiments.simulation import RunRecord

    notes: list[str] = []
    if isinstance(run, RunRecord):
        record = run
        notes.append("source: RunRecord")
    elif isinstance(run, str | Path):
        path = Path(run)
        if path.is_dir():
            if not (path / "run.npz").exists():
                raise InputError(f"run: the folder {str(path)!r} holds no run.npz")
            path = path / "run.npz"
        if path.exists():  # load_npz names what is wrong with anything but a run file
            record = RunRecord.load_npz(path)
            notes.append(f"source: {path}")
        elif str(run).split(":")[0] in SCENARIOS:
            record = _scenario_run(str(run))
            notes.append(f"source: scenario {run!r} built with Robot.iiwa14() geometry")
            notes.append(
                "the URDF is R820 geometry: the scenario was run on Robot.iiwa14()"
                " (the paper's iiwa 7 R800 would not match the URDF)"
            )
        else:
            raise InputError(
                f"run: expected a RunRecord, a run.npz path or a scenario name"
                f" {SCENARIOS} (optionally 'paper:<method>'), got {str(run)!r}"
                " (no such file)"
            )
    else:
        raise InputError(
            f"run: expected a RunRecord, a path or a scenario name, got {type(run).__name__}"
        )
    if robot is None:
        d_wf = float(record.meta["geometry"][3])
        robot = Robot.iiwa14(urdf_link7=abs(d_wf - URDF_LINK7_OFFSET) <= GEOMETRY_TOL)
    elif not isinstance(robot, Robot):
        raise InputError(f"robot: expected a Robot, got {type(robot).__name__}")
    ref = Robot.iiwa14().geometry[:3]
    if any(abs(a - b) > GEOMETRY_TOL for a, b in zip(robot.geometry[:3], ref, strict=True)):
        raise InputError(
            f"robot: the URDF has R820 lengths {ref} m; got {robot.geometry[:3]} m"
            " (use Robot.iiwa14())"
        )
    return record, robot, notes


def _scenario_run(name: str):
    from ..experiments.scenarios import paper_experiment
    from ..experiments.simulation import run as run_loop
    from ..experiments.simulation import run_batch

    _, _, method = name.partition(":")
    scenario = paper_experiment().replace(robot=Robot.iiwa14())
    if method in ("", "paper"):
        return run_batch(scenario)
    return run_loop(scenario, method)


def resolve_joints(record, robot: Robot) -> tuple[np.ndarray, dict]:
    """Joint commands for the URDF robot from a run.

    Re-solves ``robot.ik(poses, alpha_f, config)`` unless the run's geometry is
    the robot's (then the run's ``q`` is used as is). Unreachable samples hold
    the last reachable command.

    Returns
    -------
    q : array, shape (N, 7), rad
    info : dict
        ``resolved`` (bool), ``run_geometry``, ``unreachable_samples``,
        ``singular_samples``.
    """
    run_geom = tuple(float(v) for v in record.meta["geometry"])
    same = all(abs(a - b) <= GEOMETRY_TOL for a, b in zip(run_geom, robot.geometry, strict=True))
    info = {
        "resolved": not same,
        "run_geometry_m": list(run_geom),
        "unreachable_samples": 0,
        "singular_samples": 0,
    }
    if same:
        return np.array(record.q, dtype=float), info
    config = int(record.meta.get("config", 2))
    sol = robot.ik(record.poses, np.asarray(record.alpha_f, dtype=float), config)
    q = sol.q
    bad = ~sol.valid
    info["unreachable_samples"] = int(bad.sum())
    info["singular_samples"] = int(np.sum(sol.valid & ~sol.ok))
    if bad.all():
        raise InputError("run: no target pose is reachable by the R820 robot")
    if bad.any():
        idx = np.where(~bad, np.arange(len(q)), 0)
        first = int(np.argmax(~bad))
        idx[: first + 1] = first
        np.maximum.accumulate(idx, out=idx)
        q = q[idx]
    return q, info


# --------------------------------------------------------------------------- replay


@dataclass(frozen=True)
class Replay:
    """What the URDF robot did, one row per sample (state at the end of the sample).

    Attributes
    ----------
    q, qd : arrays, shape (N, 7)
        Achieved joint angles (rad) and velocities (rad/s).
    flange : array, shape (N, 4, 4)
        Achieved flange (or TCP) pose, base frame, m.
    distance : array, shape (N, L, K) or None
        Mesh distance of link l (link_0..link_7) to obstacle capsule k, m.
    on_robot, on_obstacle : arrays, shape (N, L, K, 3) or None
        The closest points, m.
    """

    q: np.ndarray
    qd: np.ndarray
    flange: np.ndarray
    distance: np.ndarray | None = None
    on_robot: np.ndarray | None = None
    on_obstacle: np.ndarray | None = None


def replay(
    q,
    dt: float,
    robot: Robot | None = None,
    *,
    obstacles=None,
    capsule_radius: float = ARM_RADIUS,
    substeps: int = SUBSTEPS,
) -> Replay:
    """Replay joint commands on the URDF robot in PyBullet (module docstring, steps 2-4).

    Parameters
    ----------
    q : array, shape (N, 7)
        Joint commands, rad, one per sample.
    dt : float
        Sample time, s.
    robot : Robot, optional
        Speed limits, flange offset and tool; default ``Robot.iiwa14()``.
    obstacles : array, shape (N, K, 2, 3), optional
        Obstacle segments per sample (base frame, m); when given, mesh distances
        are measured.
    capsule_radius : float
        Obstacle capsule radius, m.
    substeps : int
        Physics steps per sample.
    """
    from . import _bullet

    _require_pybullet()
    robot = Robot.iiwa14() if robot is None else robot
    q = joint_trajectory(q, "q", 1)
    dt = positive_scalar(dt, "dt")
    radius = positive_scalar(capsule_radius, "capsule_radius")
    if not isinstance(substeps, int | np.integer) or substeps < 1:
        raise InputError(f"substeps: expected an integer >= 1, got {substeps!r}")
    if obstacles is not None:
        obstacles = as_float_array(obstacles, "obstacles", (2, 3))
        if obstacles.ndim != 4 or len(obstacles) != len(q):
            raise InputError(
                f"obstacles: expected shape ({len(q)}, K, 2, 3), got {obstacles.shape}"
            )
    n = len(q)
    offset = np.eye(4)
    offset[2, 3] = robot.d_wf - URDF_LINK7_OFFSET
    if robot.tool is not None:
        offset = offset @ robot.tool
    qa, qd, flange = np.empty((n, 7)), np.empty((n, 7)), np.empty((n, 4, 4))
    dist = on_a = on_b = None
    if obstacles is not None:
        shape = (n, len(_bullet.LINKS), obstacles.shape[1])
        dist, on_a, on_b = np.empty(shape), np.empty((*shape, 3)), np.empty((*shape, 3))
    with _bullet.Scene(radius) as scene:
        scene.reset(q[0])
        for i in range(n):
            scene.servo(q[i], robot.max_speed, dt, int(substeps))
            qa[i], qd[i] = scene.joints()
            flange[i] = scene.link7_pose() @ offset
            if obstacles is not None:
                scene.set_obstacles(obstacles[i])
                dist[i], on_a[i], on_b[i] = scene.distances()
    return Replay(qa, qd, flange, dist, on_a, on_b)


def _present(obstacles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Obstacles (N, K, 2, 3) with missing elements parked (:data:`PARK_DEPTH`); mask (N, K)."""
    missing = ~np.isfinite(obstacles).all(axis=(-2, -1))
    parked = np.where(missing[..., None, None], np.array([0.0, 0.0, -PARK_DEPTH]), obstacles)
    return parked, missing


def _median_finite(a: np.ndarray, b: np.ndarray) -> float | None:
    """Median of the finite entries of a - b (inf - inf where obstacles are missing), or None."""
    with np.errstate(invalid="ignore"):
        x = a - b
    x = x[np.isfinite(x)]
    return round(float(np.median(x)), 6) if x.size else None


def _pose_errors(achieved: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position (m) and rotation (rad) errors, accurate near 0 (Frobenius form)."""
    pos = np.linalg.norm(achieved[:, :3, 3] - target[:, :3, 3], axis=-1)
    frob = np.linalg.norm(achieved[:, :3, :3] - target[:, :3, :3], axis=(-2, -1))
    rot = 2.0 * np.arcsin(np.minimum(1.0, frob / (2.0 * math.sqrt(2.0))))
    return pos, rot


# --------------------------------------------------------------------------- validation


def validate_run(
    run,
    out_dir=None,
    *,
    capsule_radius: float = ARM_RADIUS,
    threshold: float = THRESHOLD,
    robot: Robot | None = None,
    substeps: int = SUBSTEPS,
) -> dict:
    """Replay a run on the URDF robot and measure tracking, limits and mesh clearance.

    Parameters
    ----------
    run : RunRecord, path to run.npz, or scenario name (see :func:`load_run`)
    out_dir : path, optional
        Where to write the outputs (module docstring); nothing is written if None.
    capsule_radius : float
        Human arm capsule radius, m (default :data:`ARM_RADIUS`).
    threshold : float
        Mesh distance reported as "close", m (shares below 0 and below it).
    robot : Robot, optional
        The URDF robot model (default ``Robot.iiwa14()``).
    substeps : int
        Physics steps per sample.

    Returns
    -------
    dict
        The content of ``validation.json`` (JSON-serializable).
    """
    from ._bullet import COLLISION_MARGIN, MOTOR_FORCE

    radius = positive_scalar(capsule_radius, "capsule_radius")
    threshold = positive_scalar(threshold, "threshold", allow_zero=True)
    record, robot, notes = load_run(run, robot)
    q_cmd, solve_info = resolve_joints(record, robot)
    dt = record.dt
    obstacles = np.asarray(record.obstacles, dtype=float)
    has_obstacles = obstacles.ndim == 4 and obstacles.shape[1] > 0
    if has_obstacles:
        obstacles, missing = _present(obstacles)
        if missing.any():
            notes.append(
                f"{missing.mean():.1%} of the obstacle elements' samples are missing (NaN:"
                " tracker dropouts): absent for mesh distances and margins"
            )
    rep = replay(
        q_cmd,
        dt,
        robot,
        obstacles=obstacles if has_obstacles else None,
        capsule_radius=radius,
        substeps=substeps,
    )
    n = len(q_cmd)
    t = np.asarray(record.t, dtype=float)

    pos_err, rot_err = _pose_errors(rep.flange, np.asarray(record.poses, dtype=float))
    lower, upper, vmax = robot.lower, robot.upper, robot.max_speed
    excess_cmd = np.maximum(q_cmd - upper, lower - q_cmd)  # > 0 outside
    excess_ach = np.maximum(rep.q - upper, lower - rep.q)
    speed_cmd = np.zeros_like(q_cmd)
    speed_cmd[1:] = np.abs(np.diff(q_cmd, axis=0)) / dt
    speed_ach = np.zeros_like(q_cmd)
    speed_ach[1:] = np.abs(np.diff(rep.q, axis=0)) / dt
    frac_cmd, frac_ach, frac_inst = speed_cmd / vmax, speed_ach / vmax, np.abs(rep.qd) / vmax

    def per_joint(a, agg):
        return [round(float(v), 9) for v in agg(a, axis=0)]

    out: dict = {
        "run": {
            k: record.meta.get(k) for k in ("scenario", "method", "robot", "pole", "r_min", "r_max")
        },
        "samples": n,
        "dt_s": dt,
        "urdf": URDF_NOTE,
        "robot": robot.name,
        "geometry_m": list(robot.geometry),
        "notes": notes,
        **solve_info,
        "settings": {
            "capsule_radius_m": radius,
            "threshold_m": threshold,
            "substeps": int(substeps),
            "gravity": "off",
            "motor_force_Nm": MOTOR_FORCE,
            "collision_margin_m": COLLISION_MARGIN,
            "compared_frame": f"flange: link_7 + {robot.d_wf - URDF_LINK7_OFFSET:.3f} m along z",
        },
        "tracking": {
            "max_position_m": float(pos_err.max()),
            "max_rotation_rad": float(rot_err.max()),
            "median_position_m": float(np.median(pos_err)),
            "share_position_above_1mm": float(np.mean(pos_err > 1e-3)),
        },
        "joint_limits": {
            "commanded_share_outside": float(np.mean((excess_cmd > 0).any(axis=1))),
            "commanded_max_excess_rad": per_joint(np.maximum(excess_cmd, 0.0), np.max),
            "achieved_share_outside": float(np.mean((excess_ach > LIMIT_TOL).any(axis=1))),
            "achieved_max_excess_rad": per_joint(np.maximum(excess_ach, 0.0), np.max),
        },
        "speed_limits": {
            "commanded_share_above": float(np.mean((frac_cmd > 1.0).any(axis=1))),
            "commanded_peak_fraction": per_joint(frac_cmd, np.max),
            "achieved_share_above": float(np.mean((frac_ach > 1.0 + SPEED_TOL).any(axis=1))),
            "achieved_peak_fraction": per_joint(frac_ach, np.max),
            "achieved_peak_instantaneous_fraction": per_joint(frac_inst, np.max),
        },
    }
    arrays = {
        "t": t,
        "q_commanded": q_cmd,
        "q_achieved": rep.q,
        "qd_achieved": rep.qd,
        "position_error": pos_err,
        "rotation_error": rot_err,
        "max_speed": vmax,
    }
    rows: list[dict] = []
    if has_obstacles:
        mesh, rows, arrays_mesh = _mesh_summary(
            record, robot, rep, radius, threshold, t, obstacles, missing
        )
        out["mesh"] = mesh
        arrays.update(arrays_mesh)
    else:
        out["mesh"] = None
        notes.append("the run has no obstacles: no mesh distances")
    if out_dir is not None:
        out["files"] = write_outputs(Path(out_dir), out, rows, arrays)
    return out


def _obstacle_names(record, k: int) -> list[str]:
    names = list(record.meta.get("obstacle_names") or [])
    return names if len(names) == k else [f"obstacle {j}" for j in range(k)]


def _mesh_summary(record, robot, rep: Replay, radius, threshold, t, obstacles, missing):
    from ..kinematics import closed_form as _k
    from ..safety.volume import SafetyVolume
    from ._bullet import LINK_NAMES

    dist = rep.distance  # (N, L, K)
    names = _obstacle_names(record, dist.shape[2])
    per_link = dist.min(axis=2)  # (N, L)
    overall = per_link.min(axis=1)  # (N,)
    i_min = int(np.argmin(overall))
    l_min = int(np.argmin(per_link[i_min]))
    k_min = int(np.argmin(dist[i_min, l_min]))
    r_min = record.meta.get("r_min") or 0.10
    r_max = record.meta.get("r_max") or 0.20
    vol = SafetyVolume(r_min, r_max)
    pts = _k.key_points(robot.geometry, rep.q)
    margin = vol.segment_margin(pts[:, 0], pts[:, 1], pts[:, 2], obstacles).margin
    margin = np.where(missing, np.inf, margin).min(-1)
    safe = margin >= 0.0

    def share(x):
        return float(np.mean(x))

    rows = []
    for li, name in enumerate(LINK_NAMES):
        d = per_link[:, li]
        i = int(np.argmin(d))
        rows.append(
            {
                "link": name,
                "min_distance_m": round(float(d[i]), 6),
                "sample": i,
                "t_s": round(float(t[i]), 4),
                "obstacle": names[int(np.argmin(dist[i, li]))],
                "share_below_0": round(share(d < 0.0), 6),
                f"share_below_{threshold:g}": round(share(d < threshold), 6),
                "min_where_margin_ge_0_m": round(float(d[safe].min()), 6) if safe.any() else None,
                "median_distance_minus_margin_m": _median_finite(d, margin),
            }
        )
    mesh = {
        "min_distance_m": float(overall[i_min]),
        "sample": i_min,
        "t_s": float(t[i_min]),
        "closest_link": LINK_NAMES[l_min],
        "closest_obstacle": names[k_min],
        "share_below_0": share(overall < 0.0),
        "share_below_threshold": share(overall < threshold),
        "per_link": rows,
        "safety_volume": {
            "r_min_m": r_min,
            "r_max_m": r_max,
            "min_margin_m": float(margin.min()),
            "share_margin_negative": share(~safe),
            "run_min_margin_m": float(np.min(record.margin)),
            "min_mesh_where_margin_ge_0_m": float(overall[safe].min()) if safe.any() else None,
            "share_contact_while_margin_ge_0": share(safe & (overall < 0.0)),
            "share_margin_negative_while_mesh_ge_threshold": share(~safe & (overall >= threshold)),
            "note": "margin on the achieved posture's key points (R820); positive minimum mesh"
            " distance where margin >= 0: the cones are conservative by that much",
        },
    }
    arrays = {
        "mesh_distance": dist,
        "margin": margin,
        "closest_on_robot": rep.on_robot[i_min],
        "closest_on_obstacle": rep.on_obstacle[i_min],
    }
    return mesh, rows, arrays
