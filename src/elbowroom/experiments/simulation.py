"""Run a scenario through the avoider: the loop, a vectorized offline path, the record.

:func:`run` drives :class:`~elbowroom.control.avoider.Avoider` one step per sample (the
same code a control loop calls). For the paper's method, :func:`run_batch`
computes the same run without a Python loop per sample: Algorithm 1 evaluates
distances on the preferred-arm-angle posture, which does not depend on the
filter, so everything but the filter (a linear recursion, run by
``scipy.signal.lfilter``) is batched over time. Both give the same record (to
1e-12, tested). The step's sequential parts (the tie-break memory of
Algorithm 1, holding the last command when a target is unreachable, the
joint-speed guard, missing measurements) make :func:`run_batch` fall back to
:func:`run` for the runs that need them.
"""

from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..control.algorithm1 import algorithm1
from ..control.avoider import Avoider, ObstacleFrame
from ..control.filter import CriticallyDampedFilter
from ..kinematics import closed_form as _k
from ..safety.geometry import nearest_obstacle_point
from ..safety.volume import clearance as link_clearance
from .scenarios import Scenario

__all__ = ["RunRecord", "run", "run_batch", "tracking_errors"]


@dataclass
class RunRecord:
    """Everything a run produced, one row per sample (N samples, K obstacle elements).

    Arrays: ``t`` (N,) s; ``poses`` (N, 4, 4) targets; ``obstacles`` (N, K, 2, 3) m;
    ``q`` (N, 7) commanded joints, rad; ``alpha_c``, ``alpha_f`` (N,) rad;
    ``d_mc`` (N,) allowed distance of the violated solid (0 when nothing is
    imminent, as the paper's Figure 14); ``d_mcf`` (N,) distance from the nearest
    obstacle point P_c to the links at the commanded posture, m; ``imminent`` (N,);
    ``solid`` (N,) -1/0/1/2; ``p_c``, ``p_col`` (N, 3); ``margin`` (N,) smallest
    signed margin of all obstacle elements against the safety volume at the
    commanded posture, m; ``clearance`` (N,) smallest distance of all obstacle
    elements to the links at the commanded posture, m; ``tracking_position`` (N,) m
    and ``tracking_rotation`` (N,) rad between fk(q) and the target; ``status``
    (N,) IK status; ``feasible`` (N,).

    ``qd``, ``qdd``, ``jerk`` (N, 7): velocity (rad/s), acceleration (rad/s^2) and jerk
    (rad/s^3) of the executed command ``q``, its first, second and third backward
    differences at ``dt`` (the rows before the first defined difference are 0); given
    as None (a run file written before they existed) they are computed from ``q``.
    Supervised runs (``run(..., ssm=...)``) also have ``progress`` (N,) task time
    reached, s (equal to ``t`` when never slowed; ``poses`` are then the path's poses
    at ``progress``); ``rate`` (N,) ds/dt; ``separation``, ``protective`` (N,) m, S and
    S_p of the closest pair (inf and 0 without people); ``stop`` (N,) 0 running,
    1 braking, 2 at rest (:mod:`elbowroom.ssm`). None for an unsupervised run.
    """

    t: np.ndarray
    poses: np.ndarray
    obstacles: np.ndarray
    q: np.ndarray
    alpha_c: np.ndarray
    alpha_f: np.ndarray
    d_mc: np.ndarray
    d_mcf: np.ndarray
    imminent: np.ndarray
    solid: np.ndarray
    p_c: np.ndarray
    p_col: np.ndarray
    margin: np.ndarray
    clearance: np.ndarray
    tracking_position: np.ndarray
    tracking_rotation: np.ndarray
    status: np.ndarray
    feasible: np.ndarray
    meta: dict = field(default_factory=dict)
    qd: np.ndarray | None = None
    qdd: np.ndarray | None = None
    jerk: np.ndarray | None = None
    progress: np.ndarray | None = None
    rate: np.ndarray | None = None
    separation: np.ndarray | None = None
    protective: np.ndarray | None = None
    stop: np.ndarray | None = None

    #: Derived from ``q``, optional in a run file (older files lack them).
    _DERIVED = ("qd", "qdd", "jerk")

    def __post_init__(self) -> None:
        if self.qd is None or self.qdd is None or self.jerk is None:
            self.qd, self.qdd, self.jerk = command_derivatives(self.q, float(self.meta["dt"]))

    _ARRAYS = (
        "t", "poses", "obstacles", "q", "alpha_c", "alpha_f", "d_mc", "d_mcf", "imminent",
        "solid", "p_c", "p_col", "margin", "clearance", "tracking_position",
        "tracking_rotation", "status", "feasible",
    )  # fmt: skip
    _SSM_ARRAYS = ("progress", "rate", "separation", "protective", "stop")

    @property
    def n_steps(self) -> int:
        return int(self.t.shape[0])

    @property
    def dt(self) -> float:
        return float(self.meta["dt"])

    def key_points(self) -> np.ndarray:
        """Shoulder, elbow, wrist, flange per sample, shape (N, 4, 3)."""
        geom = tuple(self.meta["geometry"])
        return _k.key_points(geom, self.q)

    def joint_rates(self) -> np.ndarray:
        """First-order joint rates (N, 7), rad/s (first row 0), as the paper's Figure 12."""
        dq = np.zeros_like(self.q)
        dq[1:] = np.diff(self.q, axis=0) / self.dt
        return dq

    def joint_accelerations(self) -> np.ndarray:
        """Second differences of the joints (N, 7), rad/s^2, as the paper's Figure 13
        (first two rows 0: undefined)."""
        ddq = np.zeros_like(self.q)
        ddq[2:] = np.diff(self.q, 2, axis=0) / self.dt**2
        return ddq

    def summary(self) -> dict:
        """Headline numbers of the run (JSON-serializable)."""
        speed = np.asarray(self.meta["max_speed"])
        lower = np.asarray(self.meta["lower"])
        upper = np.asarray(self.meta["upper"])
        rates = np.abs(self.joint_rates())
        daf = np.diff(self.alpha_f) / self.dt
        ddaf = np.diff(daf) / self.dt
        outside = (self.q < lower) | (self.q > upper)
        finite_margin = np.isfinite(self.margin)
        return {
            "scenario": self.meta.get("scenario"),
            "method": self.meta.get("method"),
            "robot": self.meta.get("robot"),
            "samples": self.n_steps,
            "dt_s": self.dt,
            "pole_per_s": self.meta.get("pole"),
            "r_min_m": self.meta.get("r_min"),
            "r_max_m": self.meta.get("r_max"),
            "min_clearance_m": _finite_or_none(np.min(self.clearance)),
            "min_margin_m": float(np.min(self.margin[finite_margin]))
            if finite_margin.any()
            else None,
            "share_margin_negative": float(np.mean(self.margin < 0.0)),
            "share_imminent": float(np.mean(self.imminent)),
            "max_tracking_position_m": float(np.max(self.tracking_position)),
            "max_tracking_rotation_rad": float(np.max(self.tracking_rotation)),
            "peak_joint_speed_fraction": float(np.max(rates / speed)),
            "peak_joint_speed_fraction_per_joint": (rates / speed).max(axis=0).round(6).tolist(),
            "share_outside_joint_limits": float(np.mean(outside.any(axis=1))),
            "joints_outside_limits": [int(j + 1) for j in np.nonzero(outside.any(axis=0))[0]],
            "peak_abs_dalpha_f_rad_s": float(np.max(np.abs(daf))) if daf.size else 0.0,
            "peak_abs_d2alpha_f_rad_s2": float(np.max(np.abs(ddaf))) if ddaf.size else 0.0,
            "share_ik_not_ok": float(np.mean(self.status != 0)),
            "share_infeasible": float(np.mean(~self.feasible)),
            "runtime_s": self.meta.get("runtime_s"),
            **({} if self.rate is None else {"ssm": self._ssm_summary()}),
        }

    def _ssm_summary(self) -> dict:
        """Headline numbers of a supervised run (``summary()["ssm"]``)."""
        nominal = float(self.t[-1] - self.t[0])
        done = float(self.progress[-1] - self.progress[0])
        ok = np.isfinite(self.separation)
        return {
            "throughput": done / nominal if nominal > 0 else 1.0,
            "share_stopped": float(np.mean(self.stop == 2)),
            "share_at_rest": float(np.mean(self.rate == 0.0)),
            "share_below_protective": float(np.mean(self.separation[ok] < self.protective[ok]))
            if ok.any()
            else 0.0,
            "min_separation_m": _finite_or_none(np.min(self.separation)),
        }

    # ------------------------------------------------------------------ I/O
    def save_npz(self, path) -> Path:
        from .._atomic import atomic_path

        path = Path(path)
        with atomic_path(path) as tmp, tmp.open("wb") as fh:  # a file: no suffix added
            np.savez_compressed(
                fh,
                **{k: getattr(self, k) for k in (*self._ARRAYS, *self._DERIVED)},
                **{k: getattr(self, k) for k in self._SSM_ARRAYS if getattr(self, k) is not None},
                meta=json.dumps(self.meta),
            )
        return path

    @classmethod
    def load_npz(cls, path) -> RunRecord:
        """Read a run written by :meth:`save_npz`.

        Raises
        ------
        InputError
            Naming the file, for anything that is not such a run (checked from the
            ``.npy`` headers before anything large is loaded; see ``_runfile``).
        """
        from .._runfile import load_arrays

        arrays, meta = load_arrays(path, cls._ARRAYS, optional=(*cls._DERIVED, *cls._SSM_ARRAYS))
        return cls(**arrays, meta=meta)

    def save_csv(self, path) -> Path:
        """One row per sample: time, alphas, distances, flags, q1..q7 (rad), errors."""
        path = Path(path)
        cols = [
            "t", "alpha_c", "alpha_f", "d_mc", "d_mcf", "imminent", "solid", "margin",
            "clearance", "tracking_position", "tracking_rotation", "status", "feasible",
        ]  # fmt: skip
        from .._atomic import atomic_path

        with atomic_path(path) as tmp, tmp.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(cols + [f"q{j + 1}" for j in range(7)] + ["p_c_x", "p_c_y", "p_c_z"])
            for i in range(self.n_steps):
                row = [repr(float(getattr(self, c)[i])) for c in cols]
                row += [repr(float(v)) for v in self.q[i]] + [repr(float(v)) for v in self.p_c[i]]
                w.writerow(row)
        return path


def command_derivatives(q, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Backward differences of joint commands ``q`` (N, 7) at sample time ``dt`` (s).

    Returns (qd, qdd, jerk), each (N, 7): ``(q[n] - q[n-1]) / dt``,
    ``(q[n] - 2 q[n-1] + q[n-2]) / dt^2``, ``(q[n] - 3 q[n-1] + 3 q[n-2] - q[n-3]) / dt^3``
    (rad/s, rad/s^2, rad/s^3); the first 1, 2, 3 rows (undefined) are 0.
    """
    q = np.asarray(q, dtype=float)
    out = []
    d = q
    for k in (1, 2, 3):
        d = np.diff(d, axis=0)
        full = np.zeros_like(q)
        full[k:] = d / dt**k
        out.append(full)
    return out[0], out[1], out[2]


def _finite_or_none(x) -> float | None:
    """JSON has no Infinity: report a missing quantity (no obstacle) as null."""
    x = float(x)
    return x if np.isfinite(x) else None


def tracking_errors(geom, q: np.ndarray, poses: np.ndarray, tool=None):
    """Position (m) and rotation (rad) error between fk(q) and target poses, shape (N,)."""
    fk = _k.fk_pose(geom, q)
    if tool is not None:
        fk = fk @ tool
    pos = np.linalg.norm(fk[..., :3, 3] - poses[..., :3, 3], axis=-1)
    rel = np.swapaxes(fk[..., :3, :3], -1, -2) @ poses[..., :3, :3]
    cos = np.clip((np.trace(rel, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    # arccos is ill-conditioned near 0: use the skew part for small angles.
    skew = np.stack([rel[..., 2, 1] - rel[..., 1, 2], rel[..., 0, 2] - rel[..., 2, 0],
                     rel[..., 1, 0] - rel[..., 0, 1]], -1)  # fmt: skip
    ang = np.arctan2(0.5 * np.linalg.norm(skew, axis=-1), cos)
    return pos, ang


def _meta(scenario: Scenario, method: str, runtime: float) -> dict:
    r = scenario.robot
    return {
        "scenario": scenario.name, "method": method, "robot": r.name, "dt": scenario.dt,
        "pole": scenario.pole, "r_min": scenario.safety.r_min, "r_max": scenario.safety.r_max,
        "config": scenario.config, "preferred": scenario.preferred,
        "geometry": list(r.geometry), "max_speed": r.max_speed.tolist(),
        "max_acceleration": r.max_acceleration.tolist(), "max_jerk": r.max_jerk.tolist(),
        "lower": r.lower.tolist(), "upper": r.upper.tolist(),
        "obstacle_names": list(scenario.obstacle_names), "runtime_s": runtime,
    }  # fmt: skip


def _finish(
    scenario,
    method,
    runtime,
    q,
    alpha_c,
    alpha_f,
    d_mc,
    imminent,
    solid,
    p_c,
    p_col,
    status,
    feasible,
    poses=None,
) -> RunRecord:
    """The record of a run's commands (``poses``: the targets, default the scenario's)."""
    poses = scenario.poses if poses is None else poses
    robot = scenario.robot
    geom = robot.geometry
    pts = _k.key_points(geom, q)
    ps, pe, pw = pts[:, 0], pts[:, 1], pts[:, 2]
    segs = scenario.obstacles
    if segs.shape[1]:
        # Missing measurements (NaN) do not count; they are computed on a placeholder.
        valid = np.all(np.isfinite(segs), axis=(-2, -1))
        segs_f = np.where(valid[..., None, None], segs, 0.0)
        rad = scenario.obstacle_radius  # (K,) capsule radii or None
        margin = np.where(
            valid, scenario.safety.segment_margin(ps, pe, pw, segs_f, rad).margin, np.inf
        ).min(axis=-1)
        clearance = np.where(valid, link_clearance(ps, pe, pw, segs_f, rad), np.inf).min(axis=-1)
        d_mcf = link_clearance(ps, pe, pw, np.repeat(p_c[:, None, None, :], 2, 2))[:, 0]
    else:
        margin = np.full(len(q), np.inf)
        clearance = np.full(len(q), np.inf)
        d_mcf = np.full(len(q), np.inf)
    flange_poses = poses if robot._tool_inv is None else poses @ robot._tool_inv
    pos, rot = tracking_errors(geom, q, flange_poses)
    return RunRecord(
        t=scenario.times, poses=poses, obstacles=segs, q=q, alpha_c=alpha_c,
        alpha_f=alpha_f, d_mc=d_mc, d_mcf=d_mcf, imminent=imminent, solid=solid, p_c=p_c,
        p_col=p_col, margin=margin, clearance=clearance, tracking_position=pos,
        tracking_rotation=rot, status=status, feasible=feasible,
        meta=_meta(scenario, method, runtime),
    )  # fmt: skip


def _check_elements(scenario: Scenario) -> None:
    """At most :data:`~elbowroom.safety.geometry.MAX_ELEMENTS` obstacle elements per sample."""
    from ..errors import InputError
    from ..safety.geometry import MAX_ELEMENTS

    k = scenario.obstacles.shape[1] if scenario.obstacles.ndim == 4 else 0
    if k > MAX_ELEMENTS:
        raise InputError(
            f"scenario.obstacles: at most {MAX_ELEMENTS} elements per sample"
            f" (geometry.MAX_ELEMENTS), got {k}"
        )


def run(
    scenario: Scenario,
    method: str = "paper",
    *,
    preview: bool = False,
    hardware_stage: bool = True,
    ssm=None,
    **avoider_options,
) -> RunRecord:
    """Run the scenario one :meth:`Avoider.step` per sample (the control-loop path).

    ``hardware_stage`` is the avoider's (default True: the executed, limit-obeying
    command; False: the method's command as it is). ``meta`` records it and, as sample
    indices, the steps flagged ``"accel_limited"``, ``"accel_demanded"`` and
    ``"hardware_fallback"``.

    With ``preview=True`` each step also gets the task's next poses over the avoider's
    preview horizon (``Avoider.step(..., preview=...)``; the exact method uses them
    near singularities): the robot's own planned trajectory, not the human arms'.

    With ``ssm`` (True for the defaults, or an :class:`~elbowroom.ssm.SSMParameters`)
    the run is supervised by speed and separation monitoring
    (:func:`elbowroom.ssm.driver.run_record`): the record has ``progress``, ``rate``,
    ``separation``, ``protective`` and ``stop``; it starts at rest unless
    ``initial_rate`` (in [0, 1], passed on) says otherwise.
    """
    _check_elements(scenario)
    if ssm is not None and ssm is not False:
        from ..errors import InputError
        from ..ssm.driver import run_record
        from ..ssm.parameters import SSMParameters

        if ssm is True:
            ssm = SSMParameters()
        if not isinstance(ssm, SSMParameters):
            raise InputError(f"ssm: expected True, False or SSMParameters, got {ssm!r}")
        if preview:
            raise InputError("preview: a supervised run (ssm) takes no preview")
        return run_record(scenario, method, ssm, **avoider_options)
    av = Avoider(
        scenario.robot, scenario.dt, scenario.pole, scenario.safety, method,
        preferred=scenario.preferred, config=scenario.config, hardware_stage=hardware_stage,
        **avoider_options,
    )  # fmt: skip
    n = scenario.n_steps
    hw_flags: dict[str, list] = {"accel_limited": [], "accel_demanded": [], "hardware_fallback": []}
    cols: dict[str, list] = {k: [] for k in (
        "q", "alpha_c", "alpha_f", "d_mc", "imminent", "solid", "p_c", "p_col", "status",
        "feasible")}  # fmt: skip
    t0 = time.perf_counter()
    from ..control.avoider import PREVIEW_HORIZON

    ahead = max(1, math.ceil(PREVIEW_HORIZON / scenario.dt)) if preview else 0
    rad = scenario.obstacle_radius
    for i in range(n):
        pv = scenario.poses[i + 1 : i + 1 + ahead] if i + 1 < n and ahead else None
        obst = scenario.obstacles[i] if rad is None else ObstacleFrame(scenario.obstacles[i],
                                                                       radius=rad)  # fmt: skip
        res = av.step(scenario.poses[i], obst, preview=pv)
        for k in cols:
            cols[k].append(getattr(res, k))
        for k, where in hw_flags.items():
            if k in res.flags:
                where.append(i)
    runtime = time.perf_counter() - t0
    arr = {k: np.asarray(v) for k, v in cols.items()}
    rec = _finish(scenario, method, runtime, **arr)
    rec.meta["hardware_stage"] = bool(hardware_stage)
    rec.meta.update({f"{k}_samples": v for k, v in hw_flags.items()})
    return rec


def run_batch(scenario: Scenario) -> RunRecord:
    """The paper's method over the whole run, vectorized over time (see module docstring);
    the method's commands, without the hardware stage (``run(..., hardware_stage=False)``)."""
    _check_elements(scenario)
    if not np.all(np.isfinite(scenario.obstacles)) or scenario.obstacle_radius is not None:
        # Missing measurements: the step's input contract handles them; capsules: the
        # step's nearest surface and grown volume.
        return run(scenario, hardware_stage=False)
    import scipy.signal  # noqa: F401  (the filter's lazy import: not part of the timed run)

    t0 = time.perf_counter()
    robot = scenario.robot
    geom = robot.geometry
    poses = scenario.poses
    flange = poses if robot._tool_inv is None else poses @ robot._tool_inv
    n = len(poses)
    pref = np.full(n, scenario.preferred)
    cfg = np.full(n, scenario.config)
    q0, st0 = _k.ik_vectorized(geom, flange, pref, cfg)
    if np.any(st0 == _k.IKStatus.UNREACHABLE):
        first = int(np.nonzero(st0 == _k.IKStatus.UNREACHABLE)[0][0])
        from ..errors import UnreachableError

        raise UnreachableError(f"poses: sample {first} is out of reach")
    pts0 = _k.key_points(geom, q0)
    ps, pe, pw = pts0[:, 0], pts0[:, 1], pts0[:, 2]
    segs = scenario.obstacles
    has = np.full(n, segs.shape[1] > 0)
    p_c = nearest_obstacle_point(ps, pe, pw, segs)[0] if segs.shape[1] else pe.copy()
    a1 = algorithm1(scenario.safety, ps, pe, pw, p_c, has, 1.0)
    if np.any(a1.imminent & a1.tie):
        return run(scenario, hardware_stage=False)  # exact ties need the sequential side memory
    alpha_c = scenario.preferred + a1.delta
    filt = CriticallyDampedFilter(scenario.pole, scenario.dt, scenario.preferred)
    alpha_f = filt.apply(alpha_c)
    q, status = _k.ik_vectorized(geom, flange, alpha_f, cfg)
    if np.any(status == _k.IKStatus.UNREACHABLE) or np.any(
        np.abs(np.diff(q, axis=0)) > robot.max_speed * scenario.dt
    ):
        return run(
            scenario, hardware_stage=False
        )  # held commands and the speed guard are sequential
    runtime = time.perf_counter() - t0
    return _finish(
        scenario,
        "paper",
        runtime,
        q,
        alpha_c,
        alpha_f,
        a1.d_mc,
        a1.imminent,
        a1.solid,
        p_c,
        a1.p_col,
        status,
        a1.clearable,
    )
