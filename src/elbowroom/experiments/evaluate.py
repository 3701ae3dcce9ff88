r"""Evaluation over many randomized scenarios: none, paper, exact, hindsight, oracle.

Size: about 610 lines: the methods, the metrics, the per-scenario task and the local
and Dask runners; the I/O is in ``_evaluation_io``, the command line in ``evaluate_cli``.

:func:`evaluate` draws ``n_scenarios`` scenarios
(:func:`~elbowroom.experiments.randomized.random_scenario`, scenario ``i`` from
``SeedSequence(seed).spawn(n)[i]``, so the seed decides everything and the result
does not depend on how the work is split), runs every method on each, and writes
per-sample results (Parquet with pyarrow, else CSV), per-scenario metrics, a
summary per method (Markdown and CSV), the issue's targets and plots.

Methods
-------
``none``, ``paper`` and ``exact`` run through the hardware stage by default
(``hardware_stage=True``, :class:`~elbowroom.control.avoider.Avoider`'s default: the
acceleration guard and the jerk-limited Ruckig stage): their joints and margins are
those of the *executed* commands, within the joint speed, acceleration and jerk limits.
The executed command lags the target pose where the stage limits it: it starts at rest at
the first command while the task's path already moves, and it follows within the limits
where the guard flags ``accel_demanded``. ``off_pose`` counts those samples; they are not
judged against the oracle's bound, which bounds postures on the pose.
``hardware_stage=False`` (``--no-hardware-stage``) gives the methods' own commands, as
before issue 14.

``none``
    :math:`\alpha` = preferred (0) at every sample: ``run(scenario, "none")``
    through the stage; without it, the IK at the preferred arm angle (vectorized).
    Margins measured against the real obstacles.
``paper``
    ``run(scenario, "paper")`` through the stage; without it
    :func:`~elbowroom.experiments.simulation.run_batch` (Algorithm 1 with the errata
    fixed, vectorized).
``exact``
    :func:`~elbowroom.experiments.simulation.run` with ``method="exact"`` and the task preview
    (``preview=True``: the robot's own planned poses over the next 1.5 s, which it
    uses near singularities; the human arms' motion stays unknown), run only when
    :class:`~elbowroom.control.avoider.Avoider` offers it (:func:`available_methods`).
``hindsight``
    The best arm-angle path within the joint speed limits, knowing the whole
    scenario in advance (:func:`~elbowroom.experiments.oracles.hindsight`): what the one
    degree of redundancy allows a speed-limited robot at all. A second hindsight
    path, which protects the samples where the oracle keeps 50 mm, gives the
    fewest such samples below -1 mm any speed-admissible path can have.
``oracle``
    Per sample, the arm angle that maximizes the smallest safety margin of all
    obstacle elements subject to the joint limits, ignoring dynamics (see
    :func:`~elbowroom.experiments.oracles.oracle`). Its margin is the per-sample upper bound
    for every method.

``hindsight`` and ``oracle`` never run through the hardware stage: they are bounds on
arm-angle paths (hindsight with the joint speed limits only, the oracle with none), so
their acceleration and jerk fractions are far above 1 and are not judged.

Metrics per method and scenario: share of samples with negative margin, minimum
and 1st-percentile margin, peak joint speed as a fraction of the limits, peak
:math:`|\dot\alpha|` and :math:`|\ddot\alpha|` (first-order differences of the
commanded arm angle, wrapped), largest tracking error, samples flagged infeasible,
non-finite values, samples outside the joint limits, samples above the oracle
bound, and (issue 14) peak joint acceleration and jerk as fractions of
``robot.max_acceleration`` / ``robot.max_jerk`` with the samples above each limit
(:func:`limit_fractions`), the samples the acceleration guard flagged
``accel_demanded`` (no arm angle near the request is within the limits: the pose's own
motion, or the stage's lag, asks for more; the stage then follows within the limits, off
the pose) and the samples off the pose (the executed command lags the target). The
paper's method is also run over :data:`SWEEP_POLES` on every scenario (clearance vs
smoothness; the filter's own commands,
:func:`~elbowroom.experiments.simulation.run_batch`, in both modes).

Parallel runs
-------------
``workers=1``: serial; ``workers > 1``: a local process pool; ``scheduler=
"tcp://host:port"`` (or a ``distributed.Client``): the scenarios run as tasks on a
Dask cluster whose workers have elbowroom installed (optional extra
``distributed``). The local default needs neither dask nor any set-up.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..control.avoider import Avoider
from ..control.limit_check import limit_excess
from ..errors import InputError
from .oracles import (
    HINDSIGHT_GRID,
    ORACLE_GRID,
    MethodResult,
    _direct,
    grid_data,
    hindsight,
    oracle,
)
from .randomized import DEFAULT_DT, DEFAULT_SAMPLES, random_scenario, scenario_seed
from .scenarios import Scenario
from .simulation import run, run_batch

__all__ = [
    "METHODS",
    "ORACLE_GRID",
    "SWEEP_POLES",
    "EvaluationResult",
    "MethodResult",
    "available_methods",
    "evaluate",
    "hindsight",
    "limit_fractions",
    "metrics",
    "oracle",
    "random_scenario",
    "run_method",
]

METHODS = ("none", "paper", "exact", "hindsight", "oracle")
#: Poles of the paper method's clearance-vs-smoothness sweep, 1/s.
SWEEP_POLES = (0.2, 0.5, 1.0, 2.0, 5.0, 10.0)
#: Margins (m) of the targets: where the oracle keeps >= 50 mm, exact may not go
#: below -1 mm (issue 4).
TARGET_ORACLE_MARGIN = 0.05
TARGET_EXACT_MARGIN = -1e-3
TARGET_TRACKING = 1e-9
#: A sample is on the pose where its flange is within TARGET_TRACKING (m) and
#: TARGET_ROTATION (rad) of the target: the stage's lag may keep the position and turn
#: the flange (scenario 122 of seed 0, paper: 0.157 rad at 1e-16 m).
TARGET_ROTATION = 1e-9
DEFAULT_OUT = Path("out") / "evaluate"
#: Most samples per scenario: the oracles hold grids of samples x ORACLE_GRID (720) arm
#: angles, 115 MB per float array at 20,000 samples, several arrays per worker (1e8
#: samples grew to 3.5 GB before a MemoryError).
MAX_SAMPLES = 20_000
#: Most scenarios of one evaluation (the README's campaign has 1000).
MAX_SCENARIOS = 100_000
#: Most local worker processes.
MAX_WORKERS = 256
#: A sample counts as above a joint acceleration or jerk limit when its finite-difference
#: fraction exceeds 1 by more than this (relative): the stage's Ruckig trajectories hold
#: their limits to 1e-12 absolute (its README), and rounding of q (~1e-16 rad) divided by
#: dt^2 or dt^3 at 50 ms stays below 1e-11 of the iiwa's limits; measured, paper and exact
#: through the stage peak at 1 + 1.1e-14 of the acceleration limits (30 scenarios of seed
#: 0). stage_limits.LIMIT_RTOL is the same allowance for the stage's own checks.
LIMIT_TOL = 1e-9


def available_methods() -> tuple[str, ...]:
    """The methods this installation can run (``exact`` needs it in ``Avoider.METHODS``)."""
    return tuple(m for m in METHODS if m != "exact" or "exact" in Avoider.METHODS)


# --------------------------------------------------------------------------- methods


def _from_record(method: str, record, t0, infeasible=True) -> MethodResult:
    """A run record as a :class:`MethodResult`; ``meta["accel_demanded"]``: a mask (N,) of
    the samples the stage flagged ``accel_demanded`` (None without the stage)."""
    demanded = None
    if record.meta.get("hardware_stage"):
        demanded = np.zeros(record.n_steps, bool)
        demanded[np.asarray(record.meta.get("accel_demanded_samples", []), int)] = True
    return MethodResult(
        method, np.asarray(record.alpha_f, float), record.q, record.margin,
        ~record.feasible if infeasible else None, record.tracking_position,
        record.tracking_rotation, runtime_s=time.perf_counter() - t0,
        meta={"hardware_stage": bool(record.meta.get("hardware_stage")),
              "accel_demanded": demanded},
    )  # fmt: skip


def run_method(scenario: Scenario, method: str, *, hardware_stage: bool = True) -> MethodResult:
    """Run one of :data:`METHODS` on a scenario.

    ``hardware_stage`` (none, paper, exact; default True): through the hardware stage,
    the executed commands (``run(scenario, method, hardware_stage=True)``); False: the
    methods' own commands (none and paper vectorized). hindsight and the oracle ignore it.
    """
    t0 = time.perf_counter()
    if method == "none":
        if hardware_stage:
            # The hold method never flags infeasible samples (as the vectorized path).
            return _from_record("none", run(scenario, "none"), t0, infeasible=False)
        alpha = np.full(scenario.n_steps, scenario.preferred)
        meta = {"hardware_stage": False, "accel_demanded": None}
        return _direct(scenario, "none", alpha, None, t0, meta=meta)
    if method == "paper":
        record = run(scenario, "paper") if hardware_stage else run_batch(scenario)
        return _from_record("paper", record, t0)
    if method == "exact":
        if "exact" not in Avoider.METHODS:
            raise InputError(
                f"method: 'exact' is not available in this installation (Avoider.METHODS ="
                f" {Avoider.METHODS})"
            )
        record = run(scenario, "exact", preview=True, hardware_stage=bool(hardware_stage))
        return _from_record("exact", record, t0)
    if method == "hindsight":
        return hindsight(scenario)
    if method == "oracle":
        return oracle(scenario)
    raise InputError(f"method: expected one of {METHODS}, got {method!r}")


# --------------------------------------------------------------------------- metrics


def _wrapped_diff(a: np.ndarray) -> np.ndarray:
    d = np.diff(a)
    return (d + math.pi) % (2.0 * math.pi) - math.pi


def speed_fraction(scenario: Scenario, q: np.ndarray) -> np.ndarray:
    """Per sample, the largest joint speed as a fraction of its limit (N,); first sample 0."""
    out = np.zeros(len(q))
    out[1:] = np.max(np.abs(np.diff(q, axis=0)) / (scenario.dt * scenario.robot.max_speed), axis=1)
    return out


def limit_fractions(scenario: Scenario, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r"""Per sample, the largest joint acceleration and jerk as fractions of the limits.

    Backward finite differences at ``scenario.dt``, as
    :func:`~elbowroom.control.limit_check.limit_excess` (and benchmarks/hardware_avoider.py):
    :math:`\max_j |q_{n,j} - 2 q_{n-1,j} + q_{n-2,j}| / (\Delta t^2 \ddot q_{max,j})` and
    :math:`\max_j |q_{n,j} - 3 q_{n-1,j} + 3 q_{n-2,j} - q_{n-3,j}| / (\Delta t^3
    \dddot q_{max,j})`. The first two (three) samples, where the difference is not
    defined, are 0: nothing is assumed before sample 0 (the task's path already moves
    there; a run through the hardware stage starts at rest at its first command).

    Parameters
    ----------
    scenario : Scenario
        Its ``dt`` and ``robot.max_acceleration``, ``robot.max_jerk``.
    q : array, shape (N, 7)
        Joint positions, rad.

    Returns
    -------
    acceleration, jerk : arrays, shape (N,)
    """
    dt, robot = scenario.dt, scenario.robot
    acc, jerk = np.zeros(len(q)), np.zeros(len(q))
    d2 = np.diff(q, n=2, axis=0)
    d3 = np.diff(d2, axis=0)
    acc[2:] = np.max(np.abs(d2) / (dt * dt * robot.max_acceleration), axis=1, initial=0.0)
    jerk[3:] = np.max(np.abs(d3) / (math.pow(dt, 3) * robot.max_jerk), axis=1, initial=0.0)
    return acc, jerk


def on_the_pose(tracking_m, tracking_rad) -> np.ndarray:
    """Samples whose executed flange is on the target pose (bool, same shape): within
    :data:`TARGET_TRACKING` m and :data:`TARGET_ROTATION` rad of it."""
    return (np.asarray(tracking_m) <= TARGET_TRACKING) & (
        np.asarray(tracking_rad) <= TARGET_ROTATION
    )


def metrics(scenario: Scenario, res: MethodResult, bound: MethodResult | None = None) -> dict:
    """Headline numbers of one method on one scenario (JSON-serializable).

    ``bound`` is the oracle's result, for ``above_oracle``: samples within the
    joint limits and on the pose (``off_pose``: samples whose flange is more than
    :data:`TARGET_TRACKING` from the target, where the hardware stage lags, e.g. its
    start from rest; the oracle bounds postures on the pose only) whose margin exceeds
    the oracle's by more than its ``bound_tol``.
    ``peak_joint_acceleration_fraction`` and ``peak_joint_jerk_fraction``:
    :func:`~elbowroom.control.limit_check.limit_excess` (0 below 4 samples);
    ``samples_above_acceleration`` / ``samples_above_jerk``: samples whose
    :func:`limit_fractions` exceed 1 by more than :data:`LIMIT_TOL`;
    ``accel_demanded``: samples the stage flagged so (None without the stage);
    ``hardware_stage``: whether ``res`` ran through it.
    """
    dt = scenario.dt
    acc, jerk = limit_fractions(scenario, res.q)
    if len(res.q) >= 4:
        ex = limit_excess(res.q, dt, scenario.robot)
        peak_acc, peak_jerk = float(ex.acceleration.max()), float(ex.jerk.max())
    else:  # limit_excess needs 4 samples; the jerk is not defined, the acceleration maybe
        peak_acc, peak_jerk = float(acc.max()), 0.0
    demanded = res.meta.get("accel_demanded")
    on_pose = on_the_pose(res.tracking_position, res.tracking_rotation)
    da = _wrapped_diff(res.alpha) / dt
    dda = np.diff(da) / dt
    finite = np.isfinite(res.margin)
    inside = scenario.robot.within_limits(res.q)
    nan = int(sum(np.count_nonzero(~np.isfinite(x)) for x in (res.q, res.alpha, res.margin)))
    out = {
        "samples": scenario.n_steps,
        "share_negative": float(np.mean(res.margin < 0.0)),
        "min_margin_m": float(np.min(res.margin[finite])) if finite.any() else math.nan,
        "p1_margin_m": float(np.percentile(res.margin[finite], 1)) if finite.any() else math.nan,
        "peak_joint_speed_fraction": float(np.max(speed_fraction(scenario, res.q))),
        "peak_dalpha_rad_s": float(np.max(np.abs(da))) if da.size else 0.0,
        "peak_d2alpha_rad_s2": float(np.max(np.abs(dda))) if dda.size else 0.0,
        "max_tracking_m": float(np.max(res.tracking_position)),
        "max_tracking_rad": float(np.max(res.tracking_rotation)),
        "infeasible": None if res.infeasible is None else int(np.count_nonzero(res.infeasible)),
        "nan_count": nan,
        "outside_limits": int(np.count_nonzero(~inside)),
        "above_oracle": None,
        "off_pose": int(np.count_nonzero(~on_pose)),
        "hardware_stage": bool(res.meta.get("hardware_stage", False)),
        "peak_joint_acceleration_fraction": peak_acc,
        "peak_joint_jerk_fraction": peak_jerk,
        "samples_above_acceleration": int(np.count_nonzero(acc > 1.0 + LIMIT_TOL)),
        "samples_above_jerk": int(np.count_nonzero(jerk > 1.0 + LIMIT_TOL)),
        "accel_demanded": None if demanded is None else int(np.count_nonzero(demanded)),
    }
    if bound is not None:
        above = inside & on_pose & (res.margin > bound.margin + bound.bound_tol)
        out["above_oracle"] = int(np.count_nonzero(above))
    return out


# --------------------------------------------------------------------------- one scenario


def _run_methods(sc: Scenario, methods, hardware_stage: bool = True) -> tuple[dict, int | None]:
    """Every method on one scenario; the oracle and hindsight share one grid;
    ``hardware_stage``: :func:`run_method`'s.

    Also returns the fewest samples below :data:`TARGET_EXACT_MARGIN` where the
    oracle keeps :data:`TARGET_ORACLE_MARGIN` that any joint-speed-admissible path
    can have (hindsight with those samples protected), or None without both.
    """
    both = "oracle" in methods and "hindsight" in methods
    shared = grid_data(sc, ORACLE_GRID) if both and ORACLE_GRID == 2 * HINDSIGHT_GRID else None
    sub = None if shared is None else tuple(x[:, ::2] for x in shared)  # hindsight's grid
    results = {}
    for m in methods:
        if shared is not None and m in ("oracle", "hindsight"):
            t0 = time.perf_counter()
            if m == "oracle":
                results[m] = oracle(sc, _grid_data=shared)
            else:
                results[m] = hindsight(sc, _grid_data=sub)
            results[m].runtime_s = time.perf_counter() - t0
        else:
            results[m] = run_method(sc, m, hardware_stage=hardware_stage)
    protected_bad = None
    if both:
        orc = results["oracle"].margin
        best = hindsight(sc, protect=orc >= TARGET_ORACLE_MARGIN,
                         protect_below=TARGET_EXACT_MARGIN, _grid_data=sub)  # fmt: skip
        protected_bad = int(np.count_nonzero(
            (orc >= TARGET_ORACLE_MARGIN) & (best.margin < TARGET_EXACT_MARGIN)))  # fmt: skip
    return results, protected_bad


def _scenario_info(index: int, sc: Scenario) -> dict:
    return {
        "scenario": index, "name": sc.name, "task": sc.meta["task"]["kind"],
        "arms": len(sc.meta["arms"]), "pole_per_s": sc.pole,
        "hand_speed_bound_m_s": max(sc.meta["hand_speed_bound"]),
    }  # fmt: skip


def _scenario_task(spec: dict) -> dict:
    """Evaluate every method on one scenario (runs in a worker); plain data out."""
    index = spec["index"]
    sc = random_scenario(spec["seed"], spec["n_samples"], spec["dt"])
    results, protected_bad = _run_methods(sc, spec["methods"], spec.get("hardware_stage", True))
    bound = results.get("oracle")
    info = _scenario_info(index, sc)
    rows = [{**info, "method": m, **metrics(sc, r, bound)} for m, r in results.items()]
    fractions = {m: limit_fractions(sc, r.q) for m, r in results.items()}
    samples = {
        m: {
            "alpha": r.alpha, "margin": r.margin,
            "infeasible": np.zeros(sc.n_steps, bool) if r.infeasible is None else r.infeasible,
            "within_limits": sc.robot.within_limits(r.q),
            "joint_speed_fraction": speed_fraction(sc, r.q),
            "joint_acceleration_fraction": fractions[m][0],
            "joint_jerk_fraction": fractions[m][1],
            "accel_demanded": np.zeros(sc.n_steps, bool)
            if r.meta.get("accel_demanded") is None else r.meta["accel_demanded"],
            "tracking_m": r.tracking_position,
            "tracking_rad": r.tracking_rotation,
        }
        for m, r in results.items()
    }  # fmt: skip
    sweep, sweep_time = [], 0.0
    for p in spec["poles"]:
        t0 = time.perf_counter()
        res = _from_record("paper", run_batch(sc.replace(pole=p)), t0)
        sweep_time += res.runtime_s
        mt = metrics(sc, res)
        sweep.append({"scenario": index, "pole_per_s": p, **{k: mt[k] for k in _SWEEP_KEYS}})
    return {
        "index": index, "rows": rows, "samples": samples, "t": sc.times,
        "oracle_margin": None if bound is None else bound.margin,
        "bound_tol": None if bound is None else bound.bound_tol,
        "sweep": sweep, "meta": sc.meta, "hindsight_protected_bad": protected_bad,
        "runtime_s": {**{m: r.runtime_s for m, r in results.items()}, "pole_sweep": sweep_time},
    }  # fmt: skip


_SWEEP_KEYS = ("share_negative", "min_margin_m", "p1_margin_m", "peak_joint_speed_fraction",
               "peak_dalpha_rad_s", "peak_d2alpha_rad_s2")  # fmt: skip


# --------------------------------------------------------------------------- execution


def _map(specs: list[dict], workers: int, scheduler, progress) -> list[dict]:
    """Run the scenario tasks serially, in a process pool or on a Dask cluster."""
    out = []

    def done(res):
        out.append(res)
        if progress is not None:
            progress(len(out), len(specs))

    if scheduler is not None:
        try:
            from distributed import Client, as_completed
        except ImportError as exc:
            raise InputError(
                f"scheduler: {scheduler!r} needs dask.distributed, which is not installed"
                " (pip install 'elbowroom[distributed]')"
            ) from exc
        own = not isinstance(scheduler, Client)
        client = Client(scheduler) if own else scheduler
        try:
            futures = client.map(_scenario_task, specs, pure=False)
            for fut in as_completed(futures):
                done(fut.result())
        finally:
            if own:
                client.close()
    elif workers == 1:
        for s in specs:
            done(_scenario_task(s))
    else:
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(max_workers=workers) as pool:
            for fut in as_completed([pool.submit(_scenario_task, s) for s in specs]):
                done(fut.result())
    return sorted(out, key=lambda r: r["index"])


@dataclass
class EvaluationResult:
    """What :func:`evaluate` wrote and measured.

    ``summary``: one row per method (the summary table); ``targets``: the
    issue's targets (value, target, passed); ``format``: ``"parquet"`` or
    ``"csv"``; ``files``: paths written; ``hardware_stage``: whether none, paper and
    exact ran through the hardware stage.
    """

    out_dir: Path
    format: str
    methods: tuple[str, ...]
    exact_available: bool
    n_scenarios: int
    n_samples: int
    summary: list[dict]
    targets: list[dict]
    files: list[Path] = field(default_factory=list)
    wall_time_s: float = 0.0
    hardware_stage: bool = True


def _check_int(value, name: str, low: int, high: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise InputError(f"{name}: expected an integer >= {low}, got {value!r}")
    if high is not None and value > high:
        raise InputError(f"{name}: at most {high}, got {value!r}")
    return int(value)


def evaluate(
    n_scenarios: int,
    seed: int = 0,
    workers: int = 1,
    scheduler=None,
    out_dir=DEFAULT_OUT,
    *,
    n_samples: int = DEFAULT_SAMPLES,
    dt: float = DEFAULT_DT,
    methods=None,
    poles=SWEEP_POLES,
    plots: bool = True,
    progress=None,
    hardware_stage: bool = True,
) -> EvaluationResult:
    """Run ``n_scenarios`` random scenarios with every method and write the results.

    Parameters
    ----------
    n_scenarios : int
        Number of scenarios (>= 1); scenario i is drawn from
        ``SeedSequence(seed).spawn(n_scenarios)[i]``.
    seed : int
        Decides everything (>= 0).
    workers : int
        Local worker processes (1: serial, no pool).
    scheduler : str or distributed.Client, optional
        Dask scheduler address (``"tcp://host:port"``) or a client: run the
        scenarios on that cluster instead (``workers`` is then ignored).
    out_dir : path
        Output directory (created).
    n_samples, dt : int, float
        Samples per scenario and sample time, s.
    methods : sequence of str, optional
        Default: :func:`available_methods`.
    poles : sequence of float
        Poles of the paper method's sweep, 1/s (empty: no sweep).
    plots : bool
        Write the PNG plots (needs matplotlib).
    progress : callable(done, total), optional
    hardware_stage : bool
        Run none, paper and exact through the hardware stage (default True: the
        executed commands, within the joint acceleration and jerk limits); False: the
        methods' own commands (the CLI's ``--no-hardware-stage``). hindsight and the
        oracle are bounds on arm-angle paths and never run through it.

    Returns
    -------
    EvaluationResult
    """
    t_start = time.perf_counter()
    n_scenarios = _check_int(n_scenarios, "n_scenarios", 1, MAX_SCENARIOS)
    seed = _check_int(seed, "seed", 0)
    workers = _check_int(workers, "workers", 1, MAX_WORKERS)
    n_samples = _check_int(n_samples, "n_samples", 3, MAX_SAMPLES)
    if not (isinstance(dt, int | float | np.floating) and math.isfinite(dt) and dt > 0):
        raise InputError(f"dt: expected a positive finite number, got {dt!r}")
    methods = available_methods() if methods is None else tuple(methods)
    for m in methods:
        if m not in available_methods():
            raise InputError(f"methods: expected some of {available_methods()}, got {m!r}")
    if not isinstance(hardware_stage, bool | np.bool_):
        raise InputError(f"hardware_stage: expected True or False, got {hardware_stage!r}")
    hardware_stage = bool(hardware_stage)
    poles = tuple(float(p) for p in poles)
    if any(not (math.isfinite(p) and p > 0) for p in poles):
        raise InputError(f"poles: expected positive finite numbers, got {poles!r}")
    children = scenario_seed(seed).spawn(n_scenarios)
    specs = [
        {"index": i, "seed": ss, "n_samples": n_samples, "dt": float(dt), "methods": methods,
         "poles": poles, "hardware_stage": hardware_stage}
        for i, ss in enumerate(children)
    ]  # fmt: skip
    results = _map(specs, workers, scheduler, progress)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    from . import _evaluation_io as io

    fmt, files = io.write_tables(out, results, methods)
    summary = io.summarize(results, methods)
    targets = io.targets(results, summary, methods)
    files += io.write_summary(out, summary, targets, results, methods, fmt, seed, n_samples, dt)
    if plots:
        files += io.write_plots(out, results, methods)
        files += _worst_pages(out, results, specs, methods, hardware_stage)
    wall = time.perf_counter() - t_start
    timing = {
        "wall_time_s": wall, "hardware_stage": hardware_stage, "workers": workers,
        "scheduler": None if scheduler is None else str(scheduler), "per_method_s": {
            k: float(sum(r["runtime_s"].get(k, 0.0) for r in results))
            for k in (*methods, "pole_sweep")},
    }  # fmt: skip
    from .._atomic import write_text

    write_text(out / "timing.json", json.dumps(timing, indent=2) + "\n")
    files.append(out / "timing.json")
    return EvaluationResult(
        out, fmt, methods, "exact" in methods, n_scenarios, n_samples, summary, targets,
        files, wall, hardware_stage,
    )  # fmt: skip


def _worst_pages(out: Path, results: list, specs: list, methods,
                 hardware_stage: bool = True) -> list[Path]:  # fmt: skip
    """The interactive page (:mod:`elbowroom.viz.viewer`) of the worst scenario per method
    with a run record ("paper", "exact"): the one with the largest share of negative
    margin, run as in the evaluation (``hardware_stage``). Skipped, with a note on
    stderr, when plotly is not installed."""
    try:
        from ..viz.viewer import write_html
    except ImportError:  # pragma: no cover - the viewer extra is optional
        return []
    pages = []
    for method in (m for m in methods if m in ("paper", "exact")):
        shares = [
            next(row["share_negative"] for row in r["rows"] if row["method"] == method)
            for r in results
        ]
        worst = int(np.argmax(shares))
        spec = next(sp for sp in specs if sp["index"] == results[worst]["index"])
        sc = random_scenario(spec["seed"], spec["n_samples"], spec["dt"])
        if method == "paper" and not hardware_stage:
            record = run_batch(sc)
        else:
            record = run(sc, method, preview=method == "exact", hardware_stage=hardware_stage)
        try:
            pages.append(write_html(record, out / f"worst_{method}.html",
                                    title=f"worst {method} scenario: {sc.name}"))  # fmt: skip
        except ImportError:
            return pages
    return pages
