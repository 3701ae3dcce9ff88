"""Simulation driver: a :class:`~elbowroom.Scenario` run under the :class:`Supervisor`.

The scenario's poses are the task path on its nominal timeline (sample ``k`` at task
time ``k dt``); its obstacles stay on the wall clock (sample ``k`` at ``t = k dt``).
Methods: ``"paper"`` and ``"exact"`` (an :class:`~elbowroom.Avoider`), ``"none"`` (the
arm angle held at the preferred one: ``Avoider(..., method="none")``, the rigid-elbow
baseline).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..control.avoider import Avoider, ObstacleFrame
from ..errors import InputError
from ..kinematics import closed_form as _k
from .parameters import SSMParameters
from .scaling import TaskPath
from .supervisor import HALTED, Supervisor

__all__ = ["METHODS", "SupervisedRun", "run_record", "run_supervised"]

METHODS = ("none", "paper", "exact")


@dataclass
class SupervisedRun:
    """Per-sample arrays of a supervised run (N samples).

    ``t`` (N,) s; ``progress`` (N,) task time reached, s (equal to ``t`` when never
    slowed); ``rate`` (N,); ``separation``, ``protective``, ``slack`` (N,) m (S and S_p
    of the closest pair, min S - S_p); ``stop`` (N,) stop state; ``q``, ``qd`` (N, 7);
    ``margin`` (N,) smallest safety-volume margin of the sample's obstacles at the
    command, m (inf: none); ``ok`` (N,); ``flags`` list of N tuples; ``meta``.
    """

    t: np.ndarray
    progress: np.ndarray
    rate: np.ndarray
    separation: np.ndarray
    protective: np.ndarray
    slack: np.ndarray
    stop: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    margin: np.ndarray
    ok: np.ndarray
    flags: list
    meta: dict = field(default_factory=dict)
    pair: np.ndarray | None = None  # (N, 2) link, element of the closest pair (-1: none)

    @property
    def throughput(self) -> float:
        """Final progress over the nominal task time (1: never slowed)."""
        nominal = self.t[-1] - self.t[0]
        return float((self.progress[-1] - self.progress[0]) / nominal) if nominal > 0 else 1.0

    @property
    def stopped_share(self) -> float:
        """Share of samples at rest in a protective stop."""
        return float(np.mean(self.stop == HALTED))

    def flag_count(self, name: str) -> int:
        return sum(name in f for f in self.flags)


def run_supervised(
    scenario,
    method: str = "exact",
    ssm: SSMParameters | None = None,
    *,
    initial_rate: float = 0.0,
    **avoider_options,
) -> SupervisedRun:
    """Run ``scenario`` under speed and separation monitoring.

    Parameters
    ----------
    scenario : Scenario
    method : {"none", "paper", "exact"}
    ssm : SSMParameters, optional
        Default ``SSMParameters()``.
    initial_rate : float
        Rate at the first sample (default 0: at rest, as a real task starts; 1: already
        on the nominal trajectory).
    **avoider_options
        Passed to :class:`~elbowroom.Avoider`.
    """
    steps, runtime, _ = _loop(scenario, method, ssm, initial_rate, avoider_options)
    ssm = SSMParameters() if ssm is None else ssm
    col = {k: np.asarray([getattr(r, k) for r in steps]) for k in _COLUMNS}
    q = col["q"]
    return SupervisedRun(
        t=scenario.times, progress=col["progress"], rate=col["rate"],
        separation=col["separation"], protective=col["protective"], slack=col["slack"],
        stop=col["stop"], q=q, qd=col["qd"], margin=_margins(scenario, q), ok=col["ok"],
        flags=[r.flags for r in steps], pair=np.asarray([r.pair for r in steps]),
        meta={"scenario": scenario.name, "method": method, "runtime_s": runtime,
              "ssm": ssm.__dict__.copy()},
    )  # fmt: skip


_COLUMNS = ("progress", "rate", "separation", "protective", "slack", "stop", "q", "qd", "ok")


def _loop(scenario, method, ssm, initial_rate, avoider_options):
    """The supervised steps of ``scenario`` (one per sample), the loop's runtime (s),
    the task path."""
    if method not in METHODS:
        raise InputError(f"method: expected one of {METHODS}, got {method!r}")
    ssm = SSMParameters() if ssm is None else ssm
    # The supervisor itself keeps every command within the position, speed and
    # acceleration limits (its time scaling and final-command check); the avoider's own
    # hardware stage would filter the reference it scales a second time.
    avoider_options.setdefault("hardware_stage", False)
    ref = Avoider(
        scenario.robot, scenario.dt, scenario.pole, scenario.safety, method,
        preferred=scenario.preferred, config=scenario.config, **avoider_options,
    )  # fmt: skip
    path = TaskPath.from_scenario(scenario)
    sup = Supervisor(ref, path, ssm, initial_rate=initial_rate)
    rad = scenario.obstacle_radius
    steps = []
    t0 = time.perf_counter()
    for k in range(scenario.n_steps):
        obst = scenario.obstacles[k]
        if rad is not None:
            obst = ObstacleFrame(obst, radius=rad)
        steps.append(sup.step(obst, k * scenario.dt))
    return steps, time.perf_counter() - t0, path


def run_record(
    scenario,
    method: str = "exact",
    ssm: SSMParameters | None = None,
    *,
    initial_rate: float = 0.0,
    **options,
):
    """``scenario`` supervised, as an :class:`~elbowroom.RunRecord` with the optional
    arrays ``progress``, ``rate``, ``separation``, ``protective``, ``stop`` (what
    ``elbowroom.run(scenario, method, ssm=...)`` returns; ``initial_rate`` as
    :func:`run_supervised`, at rest by default). ``poses`` are the path's
    poses at the progress reached; the arm-angle columns are the reference's."""
    from ..experiments.simulation import _finish

    ssm = SSMParameters() if ssm is None else ssm
    steps, runtime, path = _loop(scenario, method, ssm, initial_rate, options)
    refs = [r.reference for r in steps]
    arr = {
        k: np.asarray([getattr(x, k) for x in refs])
        for k in ("alpha_c", "alpha_f", "d_mc", "imminent", "solid", "p_c", "p_col", "status",
                  "feasible")
    }  # fmt: skip
    col = {k: np.asarray([getattr(r, k) for r in steps]) for k in _COLUMNS}
    poses = np.stack([path.pose(p) for p in col["progress"]])
    rec = _finish(scenario, method, runtime, col["q"], poses=poses, **arr)
    rec.progress, rec.rate = col["progress"].astype(float), col["rate"].astype(float)
    rec.separation = col["separation"].astype(float)
    rec.protective = col["protective"].astype(float)
    rec.stop = col["stop"].astype(np.int64)
    rec.meta["ssm"] = {k: (list(v) if isinstance(v, tuple) else v)
                       for k, v in ssm.__dict__.items()}  # fmt: skip
    rec.meta["supervised"] = True
    return rec


def _margins(scenario, q: np.ndarray) -> np.ndarray:
    """Smallest safety-volume margin of each sample's finite obstacles at the command, m."""
    segs = scenario.obstacles
    if not segs.shape[1]:
        return np.full(len(q), np.inf)
    pts = _k.key_points(scenario.robot.geometry, q)
    valid = np.all(np.isfinite(segs), axis=(-2, -1))
    segs_f = np.where(valid[..., None, None], segs, 0.0)
    m = scenario.safety.segment_margin(
        pts[:, 0], pts[:, 1], pts[:, 2], segs_f, scenario.obstacle_radius
    ).margin
    return np.where(valid, m, np.inf).min(axis=-1)
