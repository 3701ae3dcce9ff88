r"""``elbowroom evaluate --ssm``: the supervised methods on random scenarios (issue 13, item 5).

Every scenario of :func:`~elbowroom.experiments.evaluate.evaluate` (same seeds, same
:func:`~elbowroom.experiments.randomized.random_scenario`; its tasks stay within the
joint limits at the preferred arm angle at every sample, ``randomized._task_ok``) is run
under speed and separation monitoring (:func:`elbowroom.ssm.driver.run_supervised`,
default :class:`~elbowroom.ssm.SSMParameters`) with the methods of :data:`SSM_METHODS`:
``none+ssm`` (the arm angle held at the preferred one: the rigid-elbow industry
baseline), ``paper+ssm``, ``exact+ssm``.

Per method, computed from the commands ``q`` and the scenario's obstacles only (not
from the supervisor's flags); pairs are (robot link capsule i, human element j), S and
S_p from :func:`elbowroom.ssm.separation.separation` with the element's capsule radius:

- ``towards_inside``: samples :math:`k \ge 1` with a pair whose separation at the
  command, :math:`S_{ij}(q_k, H_k)`, is below its protective distance at the command's
  speed :math:`(q_k - q_{k-1})/\Delta t`, its arm-angle part split off by
  :func:`~elbowroom.ssm.separation.arm_angle_part` (ISO/TS 15066 S_p without the
  supervisor's braking plan: a lower bound of the supervisor's own) *and* below
  :math:`S_{ij}(q_{k-1}, H_k) -` :data:`CLOSER_TOL`: the robot's motion brought a point
  of link i closer to element j while S < S_p.
- ``negative_towards``: samples :math:`k \ge 1` whose safety-volume margin of the
  sample's obstacles at the command is negative and lower than at the previous command
  (same obstacles) by more than :data:`CLOSER_TOL`.
- ``stopped_share``: samples at rest in a protective stop (``stop == HALTED``);
  ``rest_share``: samples with rate 0 (also slowed to rest).
- ``throughput``: final progress over the nominal task time; ``lost`` = 1 - throughput.
- joint position excursions (samples outside the limits), the peak speed and
  acceleration fractions of :func:`elbowroom.control.limit_check.limit_excess` (above 1:
  beyond a limit), NaN count.
- ``wrist_forced_loss``: the part of ``lost`` (sum of 1 - rate over samples, over N)
  at samples where the wrist-flange link alone forbids progress: a pair of that link is
  inside its protective distance at rest and the next nominal step along the path
  brings it closer. The wrist-flange link is fixed by the pose (wrist and flange do
  not move with the arm angle), so no arm angle can remove those stops.
"""

from __future__ import annotations

import importlib.util
import json
import time
from pathlib import Path

import numpy as np

from ..control.limit_check import limit_excess
from ..kinematics.closed_form import IKStatus
from ..ssm.driver import run_supervised
from ..ssm.parameters import SSMParameters
from ..ssm.scaling import TaskPath
from ..ssm.separation import arm_angle_part, separation
from ..ssm.supervisor import HALTED
from .randomized import random_scenario, scenario_seed

__all__ = ["SSM_METHODS", "evaluate_ssm", "map_tasks", "markdown_ssm_summary", "ssm_metrics"]

#: The supervised methods and their inner arm-angle method.
SSM_METHODS = {"none+ssm": "none", "paper+ssm": "paper", "exact+ssm": "exact"}
#: A separation or margin lower than the previous command's by more than this (m) is
#: "closer": far below any tracker's resolution, above the IK's rounding (1e-12 m).
CLOSER_TOL = 1e-9
#: The link whose position the arm angle cannot change (index of ssm.separation's links).
WRIST_FLANGE = 3
#: The issue's throughput target: exact+ssm loses at most this share of none+ssm's loss.
TARGET_LOSS_RATIO = 1.0 / 3.0


def _pairs(robot, q, qd, segs, radius, params, qd_alpha=None):
    """S (4, K) and S_p (4, K) at q, qd (arm-angle part ``qd_alpha``) of the finite
    elements ``segs`` (K, 2, 3)."""
    res = separation(robot, q, qd, segs, params, radius, qd_alpha=qd_alpha)
    return res.separation, res.protective


def ssm_metrics(sc, run, params: SSMParameters) -> dict:
    """The module docstring's numbers of one supervised run of scenario ``sc``."""
    robot, dt = sc.robot, sc.dt
    q = run.q
    n = len(q)
    segs_all = sc.obstacles
    rad_all = sc.obstacle_radius
    towards = np.zeros(n, bool)
    forced = np.zeros(n, bool)
    path = TaskPath.from_scenario(sc)
    for k in range(n):
        valid = np.all(np.isfinite(segs_all[k]), axis=(1, 2)) if segs_all.shape[1] else None
        if valid is None or not valid.any():
            continue
        segs = segs_all[k][valid]
        radius = None if rad_all is None else np.asarray(rad_all)[valid]
        if k >= 1:
            qd = (q[k] - q[k - 1]) / dt
            qd_alpha = arm_angle_part(robot, q[k], q[k - 1], dt, sc.config)
            s_now, sp_now = _pairs(robot, q[k], qd, segs, radius, params, qd_alpha)
            s_prev, _ = _pairs(robot, q[k - 1], np.zeros(7), segs, radius, params)
            towards[k] = bool(np.any((s_now < sp_now) & (s_now < s_prev - CLOSER_TOL)))
        if run.rate[k] < 1.0 and run.progress[k] < path.duration:
            # The wrist-flange link at this pose and one nominal step on (any arm angle).
            q_next, status = robot.ik_q(
                path.pose(min(run.progress[k] + dt, path.duration)), sc.preferred, sc.config
            )
            if status != IKStatus.UNREACHABLE:
                s_here, sp_rest = _pairs(robot, q[k], np.zeros(7), segs, radius, params)
                s_on, _ = _pairs(robot, np.asarray(q_next), np.zeros(7), segs, radius, params)
                w = WRIST_FLANGE
                forced[k] = bool(
                    np.any((s_here[w] < sp_rest[w]) & (s_on[w] < s_here[w] - CLOSER_TOL))
                )
    margin = run.margin
    prev_margin = _margins_at_previous(sc, q)
    negative_towards = (margin < 0.0) & (margin < prev_margin - CLOSER_TOL)
    negative_towards[0] = False
    excess = limit_excess(q, dt, robot)
    lost = 1.0 - run.throughput
    return {
        "samples": n,
        "towards_inside": int(np.count_nonzero(towards)),
        "negative_towards": int(np.count_nonzero(negative_towards)),
        "share_negative": float(np.mean(margin < 0.0)),
        "stopped_share": float(np.mean(run.stop == HALTED)),
        "rest_share": float(np.mean(run.rate == 0.0)),
        "throughput": run.throughput,
        "lost": lost,
        "wrist_forced_loss": float(np.sum((1.0 - run.rate) * forced) / max(n - 1, 1)),
        "outside_limits": int(np.count_nonzero(~robot.within_limits(q))),
        "peak_speed_fraction": float(excess.speed.max()),
        "peak_acceleration_fraction": float(excess.acceleration.max()),
        "nan_count": int(np.count_nonzero(~np.isfinite(q))),
        "blocking_link_at_rest": [
            int(np.count_nonzero((run.rate == 0.0) & (run.pair[:, 0] == i))) for i in range(4)
        ],
        "runtime_s": float(run.meta["runtime_s"]),
    }


def _margins_at_previous(sc, q: np.ndarray) -> np.ndarray:
    """Margin of sample k's obstacles at command k-1 (first sample: inf)."""
    from ..kinematics import closed_form as _k

    segs = sc.obstacles
    out = np.full(len(q), np.inf)
    if not segs.shape[1] or len(q) < 2:
        return out
    pts = _k.key_points(sc.robot.geometry, q[:-1])
    valid = np.all(np.isfinite(segs[1:]), axis=(-2, -1))
    segs_f = np.where(valid[..., None, None], segs[1:], 0.0)
    m = sc.safety.segment_margin(pts[:, 0], pts[:, 1], pts[:, 2], segs_f, sc.obstacle_radius)
    out[1:] = np.where(valid, m.margin, np.inf).min(axis=-1)
    return out


def _task(spec: dict) -> dict:
    sc = random_scenario(spec["seed"], spec["n_samples"], spec["dt"])
    params = spec["params"]
    rows = []
    for name, inner in SSM_METHODS.items():
        run = run_supervised(sc, inner, params)
        rows.append({"scenario": spec["index"], "name": sc.name, "method": name,
                     **ssm_metrics(sc, run, params)})  # fmt: skip
    return {"index": spec["index"], "rows": rows}


def summarize(rows: list[dict]) -> list[dict]:
    """One row per method: sums and shares over the scenarios."""
    out = []
    for m in SSM_METHODS:
        r = [x for x in rows if x["method"] == m]
        samples = sum(x["samples"] for x in r)
        w = [x["samples"] / samples for x in r]
        out.append({
            "method": m, "scenarios": len(r), "samples": samples,
            "towards_inside": sum(x["towards_inside"] for x in r),
            "negative_towards": sum(x["negative_towards"] for x in r),
            "share_negative": sum(x["share_negative"] * wi for x, wi in zip(r, w, strict=True)),
            "stopped_share": sum(x["stopped_share"] * wi for x, wi in zip(r, w, strict=True)),
            "rest_share": sum(x["rest_share"] * wi for x, wi in zip(r, w, strict=True)),
            "mean_throughput": float(np.mean([x["throughput"] for x in r])),
            "lost_sum": sum(x["lost"] for x in r),
            "wrist_forced_loss_sum": sum(x["wrist_forced_loss"] for x in r),
            "outside_limits": sum(x["outside_limits"] for x in r),
            "peak_speed_fraction": max(x["peak_speed_fraction"] for x in r),
            "peak_acceleration_fraction": max(x["peak_acceleration_fraction"] for x in r),
            "nan_count": sum(x["nan_count"] for x in r),
            "blocking_link_at_rest": np.sum([x["blocking_link_at_rest"] for x in r], 0).tolist(),
            "p99_step_ms": None,
            "mean_step_ms": 1e3 * sum(x["runtime_s"] for x in r) / samples,
        })  # fmt: skip
    return out


def markdown_ssm_summary(summary: list[dict]) -> str:
    head = ("| method | towards while S < S_p | neg. margin towards | stopped | at rest |"
            " throughput (mean) | lost (sum) | wrist-forced loss (sum) | outside limits |"
            " peak speed / limit | peak acc. / limit | NaN | step ms (mean) |")  # fmt: skip
    lines = [head, "|" + "---|" * 13]
    for s in summary:
        lines.append(
            f"| {s['method']} | {s['towards_inside']} | {s['negative_towards']} |"
            f" {100 * s['stopped_share']:.1f} % | {100 * s['rest_share']:.1f} % |"
            f" {s['mean_throughput']:.3f} | {s['lost_sum']:.2f} |"
            f" {s['wrist_forced_loss_sum']:.2f} | {s['outside_limits']} |"
            f" {s['peak_speed_fraction']:.3f} | {s['peak_acceleration_fraction']:.3f} |"
            f" {s['nan_count']} | {s['mean_step_ms']:.1f} |"
        )
    by = {s["method"]: s for s in summary}
    if "none+ssm" in by and "exact+ssm" in by and by["none+ssm"]["lost_sum"] > 0:
        ratio = by["exact+ssm"]["lost_sum"] / by["none+ssm"]["lost_sum"]
        lines.append("")
        lines.append(
            f"exact+ssm loses {ratio:.3f} of the throughput none+ssm loses (target <="
            f" {TARGET_LOSS_RATIO:.3f}): {'met' if ratio <= TARGET_LOSS_RATIO else 'NOT met'}"
        )
    return "\n".join(lines)


def evaluate_ssm(
    n_scenarios: int, seed: int = 0, workers: int = 1, out_dir="out/evaluate",
    n_samples: int | None = None, dt: float | None = None, progress=None,
    params: SSMParameters | None = None, plots: bool = True,
) -> dict:  # fmt: skip
    """Run :data:`SSM_METHODS` on ``n_scenarios`` random scenarios; write ssm.json,
    ssm.md and (``plots``, with matplotlib) ssm.png
    (:func:`~elbowroom.viz.ssm_plots.ssm_evaluation`) into ``out_dir`` (atomically);
    return {"rows", "summary", "wall_time_s", "files"}. ``params``: the SSM parameters
    (default ``SSMParameters()``)."""
    params = SSMParameters() if params is None else params
    from .randomized import DEFAULT_DT, DEFAULT_SAMPLES

    n_samples = DEFAULT_SAMPLES if n_samples is None else int(n_samples)
    dt = DEFAULT_DT if dt is None else float(dt)
    t0 = time.perf_counter()
    children = scenario_seed(seed).spawn(n_scenarios)
    specs = [{"index": i, "seed": ss, "n_samples": n_samples, "dt": dt, "params": params}
             for i, ss in enumerate(children)]  # fmt: skip
    results = map_tasks(_task, specs, workers, progress)
    rows = [r for res in sorted(results, key=lambda x: x["index"]) for r in res["rows"]]
    summary = summarize(rows)
    wall = time.perf_counter() - t0
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    doc = {"seed": seed, "scenarios": n_scenarios, "samples": n_samples, "dt": dt,
           "ssm": {k: list(v) if isinstance(v, tuple) else v
                   for k, v in params.__dict__.items()},
           "summary": summary, "rows": rows, "wall_time_s": wall}  # fmt: skip
    _write(out / "ssm.json", json.dumps(doc, indent=1, default=_plain))
    _write(out / "ssm.md", markdown_ssm_summary(summary) + "\n")
    files = [out / "ssm.json", out / "ssm.md"]
    if plots and importlib.util.find_spec("matplotlib") is not None:
        from ..viz.ssm_plots import save_ssm_evaluation_figure

        files.append(save_ssm_evaluation_figure(rows, out / "ssm.png"))
    return {"rows": rows, "summary": summary, "wall_time_s": wall, "files": files}


def map_tasks(task, specs: list, workers: int, progress=None) -> list:
    """``task(spec)`` for every spec, in this process (``workers`` <= 1) or in a pool of
    worker processes (``task`` a module-level function); results in completion order,
    ``progress(done, total)`` after each."""
    results: list = []
    if workers <= 1:
        for spec in specs:
            results.append(task(spec))
            if progress:
                progress(len(results), len(specs))
        return results
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(max_workers=workers) as pool:
        for fut in as_completed([pool.submit(task, spec) for spec in specs]):
            results.append(fut.result())
            if progress:
                progress(len(results), len(specs))
    return results


def _plain(x):
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(type(x).__name__)


def _write(path: Path, text: str) -> None:
    from .._atomic import atomic_path

    with atomic_path(path) as tmp, tmp.open("w") as fh:
        fh.write(text)
