r"""An upper bound of the task progress any SSM controller reaches, whatever its arm angle.

Speed and separation monitoring (ISO/TS 15066 clause 5.5.4) forbids every motion that
brings a robot point closer to a person while their separation :math:`S` is below the
protective separation distance :math:`S_p`. The wrist-flange link (the wrist centre and
the flange) is fixed by the task pose: no arm angle moves it. So the rule restricted to
that link constrains the task progress :math:`s(t)` alone, the same for every arm-angle
method, and the best progress under that restriction bounds every supervised run's:
what the rigid elbow loses there, a free elbow loses too.

The relaxation (every step only weakens the supervisor's rule, so every compliant run
satisfies it). At cycle :math:`k \ge 1`, with the humans :math:`H_k` of that cycle and
the progress :math:`\sigma_{k-1} \to \sigma_k` (:math:`0 \le \sigma_k - \sigma_{k-1}
\le \Delta t`, :math:`\sigma_0 = 0`), a run is *forbidden* when for some human element
:math:`j`

.. math::

    S_j(\sigma_k, H_k) < S_{p,\mathrm{rest}} \quad\text{and}\quad
    S_j(\sigma_k, H_k) < S_j(\sigma_{k-1}, H_k) - \mathrm{tol},

with :math:`S_j(\sigma, H)` the capsule distance of the wrist-flange link at the path's
pose :math:`\sigma` and :math:`S_{p,\mathrm{rest}} = v_h T_r + C + Z_d + Z_r`, which no
speed-dependent term can lower (:mod:`elbowroom.ssm.separation`). This is the
``towards_inside`` count of :func:`~elbowroom.experiments.evaluate_ssm.ssm_metrics` for
one link and at the protective distance at rest: a run with zero such samples (every
supervised method, measured) is not forbidden at any cycle.

The bound is a dynamic programme over a progress grid :math:`s_i = i h`,
:math:`h = \Delta t / m` (``refine`` = m). A run's floor :math:`i_k = \lfloor \sigma_k
/ h \rfloor` moves by 0 to m grid steps per cycle, and its distances differ from the
grid's by at most :math:`\delta_i = L_i h`, :math:`L_i` the speed bound of the link's
end points per unit progress on the sample interval of :math:`s_i` (flange: the
interpolated position's speed plus the tool offset's turn; wrist centre: that plus
:math:`d_{wf}` times the slerp's angular rate). The programme forbids the move
:math:`i \to i'` only when

.. math::

    S_j(s_{i'}) < S_{p,\mathrm{rest}} - \delta_{i'} \quad\text{and}\quad
    S_j(s_{i'}) < S_j(s_i) - \mathrm{tol} - \delta_i - \delta_{i'},

which a forbidden run implies; so every compliant run's floor is a path of the
programme, and its final progress is below :math:`s_{i^*} + h`, :math:`i^*` the
programme's furthest final grid point. The bound ignores every other link, the joint
limits, the acceleration limits and the resume hysteresis: a true bound, not an
estimate of what is reachable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ..errors import InputError
from ..safety.geometry import _segment_segment
from ..ssm.parameters import SSMParameters
from .evaluate_ssm import CLOSER_TOL, WRIST_FLANGE, map_tasks  # the evaluation's rule
from .scenarios import Scenario

__all__ = [
    "DEFAULT_REFINE",
    "MAX_REFINE",
    "ThroughputBound",
    "evaluate_bound",
    "markdown_bound",
    "throughput_bound",
]

#: Grid points per sample interval (dt / 100 = 0.5 ms of task time at dt = 50 ms). The
#: grid's distance slack lets the programme creep by a few grid steps per cycle where a
#: run could not move at all (it cannot tell a slow approach within the slack from
#: none): a finer grid makes the bound tighter, never invalid.
DEFAULT_REFINE = 100
#: The largest ``refine`` accepted (the programme's cost grows with it).
MAX_REFINE = 1000


@dataclass(frozen=True)
class ThroughputBound:
    """The programme's result for one scenario.

    Attributes
    ----------
    progress : float
        Upper bound of the final task progress of any compliant run, s.
    duration : float
        The task's nominal duration, s.
    reach : array, shape (N,)
        Upper bound of the progress reached by each sample, s (non-decreasing).
    """

    progress: float
    duration: float
    reach: np.ndarray

    @property
    def throughput(self) -> float:
        """Upper bound of the throughput (final progress / nominal duration)."""
        return 1.0 if self.duration <= 0.0 else min(1.0, self.progress / self.duration)

    @property
    def loss(self) -> float:
        """Lower bound of the lost throughput, 1 - :attr:`throughput`."""
        return 1.0 - self.throughput


def throughput_bound(
    scenario: Scenario, params: SSMParameters | None = None, refine: int = DEFAULT_REFINE
) -> ThroughputBound:
    """The module docstring's bound for one scenario.

    Parameters
    ----------
    scenario : Scenario
        Its poses are the task path (the supervisor's :class:`~elbowroom.ssm.scaling.
        TaskPath`: positions linear, rotations slerped between samples), its obstacles
        and radii the human elements per sample.
    params : SSMParameters, optional
        Default ``SSMParameters()``.
    refine : int
        Grid points per sample interval, 1 to :data:`MAX_REFINE`.

    Returns
    -------
    ThroughputBound

    Raises
    ------
    InputError
        ``scenario``, ``params`` or ``refine`` of the wrong kind or range.
    """
    if not isinstance(scenario, Scenario):
        raise InputError(f"scenario: expected a Scenario, got {type(scenario).__name__}")
    params = SSMParameters() if params is None else params
    if not isinstance(params, SSMParameters):
        raise InputError(f"params: expected SSMParameters, got {type(params).__name__}")
    if isinstance(refine, bool) or not isinstance(refine, int | np.integer):
        raise InputError(f"refine: expected an integer, got {refine!r}")
    if not 1 <= refine <= MAX_REFINE:
        raise InputError(f"refine: must be in [1, {MAX_REFINE}], got {refine}")
    sc, m = scenario, int(refine)
    n, dt = sc.n_steps, sc.dt
    duration = (n - 1) * dt
    if n < 2:
        return ThroughputBound(0.0, 0.0, np.zeros(n))
    wrist, flange, delta = _link_on_grid(sc, m)
    h = dt / m
    s_p = (
        params.human_speed * params.reaction_time
        + params.intrusion
        + params.human_uncertainty
        + params.robot_uncertainty
    )
    r_link = params.link_radii[WRIST_FLANGE]
    n_grid = (n - 1) * m + 1
    reach = np.zeros(n_grid, bool)  # grid points some run may stand on
    reach[0] = True
    top = 0  # the furthest of them
    reach_s = np.zeros(n)
    radius = None if sc.obstacle_radius is None else np.asarray(sc.obstacle_radius, float)
    for k in range(1, n):
        hi = min(top + m, n_grid - 1)
        cand = np.flatnonzero(~reach[: hi + 1])  # grid points no run has stood on yet
        if cand.size == 0:
            reach_s[k] = _upper(top, h, n_grid, duration)
            continue
        segs = sc.obstacles[k]
        valid = np.all(np.isfinite(segs), axis=(1, 2)) if segs.shape[0] else np.zeros(0, bool)
        old = reach[: hi + 1].copy()  # one move per cycle: from last cycle's points
        if not valid.any():
            reach[: hi + 1] |= _spread(old, m)
        else:
            lo = max(0, int(cand[0]) - m)
            r_h = params.human_radius + (0.0 if radius is None else radius[valid])
            hseg = segs[valid]
            pair = _segment_segment(
                wrist[lo : hi + 1, None],
                flange[lo : hi + 1, None],
                hseg[None, :, 0],
                hseg[None, :, 1],
            )
            sep = pair.distance - r_link - r_h  # (hi + 1 - lo, J), row i - lo
            d = delta[lo : hi + 1, None]
            tgt = cand - lo
            inside = sep[tgt] < s_p - d[tgt]  # the target's pairs inside S_p (with slack)
            hit = np.zeros(cand.size, bool)
            for step in range(1, m + 1):
                src = tgt - step
                use = (src >= 0) & ~hit
                use[use] = old[src[use] + lo]
                if not use.any():
                    continue
                t_i, s_i = tgt[use], src[use]
                closer = sep[t_i] < sep[s_i] - CLOSER_TOL - d[s_i] - d[t_i]
                ok = ~np.any(inside[use] & closer, axis=1)
                hit[np.flatnonzero(use)[ok]] = True
            reach[cand[hit]] = True
        top = int(np.flatnonzero(reach)[-1])
        reach_s[k] = _upper(top, h, n_grid, duration)
    progress = _upper(top, h, n_grid, duration)
    return ThroughputBound(float(progress), float(duration), reach_s)


def _upper(top: int, h: float, n_grid: int, duration: float) -> float:
    """The progress bound of a run whose floor is at most grid point ``top``, s."""
    return duration if top >= n_grid - 1 else min(duration, (top + 1) * h)


def _spread(reach: np.ndarray, m: int) -> np.ndarray:
    """Grid points within m steps after a reached one (no constraint this cycle)."""
    out = reach.copy()
    for step in range(1, m + 1):
        out[step:] |= reach[:-step]
    return out


def _link_on_grid(sc: Scenario, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Wrist centre and flange (G, 3) at the grid's progress values, and the distance
    slack delta (G,) of each grid point (module docstring), m."""
    n, dt = sc.n_steps, sc.dt
    robot = sc.robot
    d_wf = robot.geometry[3]
    times = np.arange(n) * dt
    rot = Rotation.from_matrix(sc.poses[:, :3, :3])
    s = np.arange((n - 1) * m + 1) * (dt / m)
    k = np.minimum(np.arange(s.size) // m, n - 2)
    w = (s - times[k]) / dt
    pos = (1.0 - w)[:, None] * sc.poses[k, :3, 3] + w[:, None] * sc.poses[k + 1, :3, 3]
    rmat = Slerp(times, rot)(np.minimum(s, times[-1])).as_matrix()
    poses = np.zeros((s.size, 4, 4))
    poses[:, :3, :3] = rmat
    poses[:, :3, 3] = pos
    poses[:, 3, 3] = 1.0
    flange_pose = np.array([robot._flange(p) for p in poses])
    flange = flange_pose[:, :3, 3]
    wrist = flange - d_wf * flange_pose[:, :3, 2]
    tool = 0.0 if robot._tool_inv is None else float(np.linalg.norm(robot._tool_inv[:3, 3]))
    turn = (rot[:-1].inv() * rot[1:]).magnitude() / dt  # rad per s of progress
    speed = np.linalg.norm(np.diff(sc.poses[:, :3, 3], axis=0), axis=1) / dt
    lip = speed + (tool + d_wf) * turn  # (n - 1,): both end points' speed bound
    delta = lip[k] * (dt / m)
    return wrist, flange, delta


def evaluate_bound(
    n_scenarios: int,
    seed: int = 0,
    workers: int = 1,
    out_dir=None,
    n_samples: int | None = None,
    dt: float | None = None,
    params: SSMParameters | None = None,
    refine: int = DEFAULT_REFINE,
    progress=None,
) -> dict:
    """The bound on the scenarios of ``evaluate --ssm`` (same seeds and draws).

    The issue's throughput target asks ``exact+ssm`` to lose at most a third of what
    ``none+ssm`` loses. ``none+ssm`` loses at most 1 per scenario, so where the bound's
    summed loss exceeds ``n_scenarios / 3`` no compliant controller meets the target on
    these scenarios, whatever ``none+ssm`` loses (``"target_possible": False``).

    Writes ``ssm_bound.json`` and ``ssm_bound.md`` into ``out_dir`` (atomically; an
    existing file is replaced only when it is a previous bound's) when given.

    Returns
    -------
    dict
        ``rows`` (per scenario: index, name, loss bound, progress bound, duration),
        ``summary`` (sums), ``wall_time_s``.
    """
    import time

    from .randomized import DEFAULT_DT, DEFAULT_SAMPLES, scenario_seed

    params = SSMParameters() if params is None else params
    n_samples = DEFAULT_SAMPLES if n_samples is None else int(n_samples)
    dt = DEFAULT_DT if dt is None else float(dt)
    t0 = time.perf_counter()
    specs = [
        {"index": i, "seed": ss, "n_samples": n_samples, "dt": dt, "params": params,
         "refine": refine}
        for i, ss in enumerate(scenario_seed(seed).spawn(n_scenarios))
    ]  # fmt: skip
    rows = map_tasks(_bound_task, specs, workers, progress)
    rows.sort(key=lambda r: r["scenario"])
    total = math.fsum(r["loss_bound"] for r in rows)
    summary = {
        "scenarios": n_scenarios,
        "refine": refine,
        "loss_bound_sum": total,
        "loss_bound_mean": total / max(n_scenarios, 1),
        "target_budget_at_most": n_scenarios / 3.0,
        "target_possible": bool(total <= n_scenarios / 3.0),
    }
    wall = time.perf_counter() - t0
    doc = {"kind": BOUND_KIND, "seed": seed, "samples": n_samples, "dt": dt,
           "ssm": {k: list(v) if isinstance(v, tuple) else v
                   for k, v in params.__dict__.items()},
           "summary": summary, "rows": rows, "wall_time_s": wall}  # fmt: skip
    if out_dir is not None:
        _write_outputs(out_dir, doc)
    return {"rows": rows, "summary": summary, "wall_time_s": wall}


#: ``ssm_bound.json``'s ``kind``: an existing file is replaced only when it has it.
BOUND_KIND = "elbowroom.ssm_bound"


def markdown_bound(summary: dict) -> str:
    """The summary as Markdown lines."""
    s = summary
    verdict = (
        "possible as far as this bound knows"
        if s["target_possible"]
        else "impossible for every compliant controller"
    )
    return (
        f"SSM throughput bound over {s['scenarios']} scenarios (wrist-flange link, grid dt /"
        f" {s['refine']}): every compliant run loses at least {s['loss_bound_sum']:.2f}"
        f" (mean {s['loss_bound_mean']:.3f} per scenario). none+ssm loses at most"
        f" {s['scenarios']}, so the target (exact+ssm loses at most a third of none+ssm's"
        f" loss, at most {s['target_budget_at_most']:.2f}) is {verdict} on these scenarios."
    )


def _bound_task(spec: dict) -> dict:
    from .randomized import random_scenario

    sc = random_scenario(spec["seed"], spec["n_samples"], spec["dt"])
    b = throughput_bound(sc, spec["params"], spec["refine"])
    return {"scenario": spec["index"], "name": sc.name, "loss_bound": b.loss,
            "progress_bound": b.progress, "duration": b.duration}  # fmt: skip


def _write_outputs(out_dir, doc: dict) -> None:
    import json
    from pathlib import Path

    from .._atomic import atomic_path

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out: {str(out)!r} is a file, expected a folder")
    target = out / "ssm_bound.json"
    if target.exists() or (out / "ssm_bound.md").exists():
        try:
            kind = json.loads(target.read_text(encoding="utf-8")).get("kind")
        except (OSError, ValueError, AttributeError):
            kind = None
        if kind != BOUND_KIND:
            raise InputError(
                f"--out: {str(out)!r} holds ssm_bound.json or ssm_bound.md that a previous"
                " bound did not write; choose another folder"
            )
    out.mkdir(parents=True, exist_ok=True)
    for name, text in (
        ("ssm_bound.json", json.dumps(doc, indent=1)),
        ("ssm_bound.md", markdown_bound(doc["summary"])),
    ):
        with atomic_path(out / name) as tmp, tmp.open("w") as fh:
            fh.write(text + "\n")
