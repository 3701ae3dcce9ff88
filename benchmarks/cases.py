"""elbowroom's own cases: single IK (two ways), ik_all, batch IK, batch FK, the
avoider's control step and the paper experiment (the last two only once their
modules exist: a missing name is reported as a skip)."""

from __future__ import annotations

import numpy as np

from . import Bench, Context, Skip, register

#: Solutions closer than this to the joint vector that made the pose (rad) count as
#: recovered exactly: the closed form is exact to rounding (~1e-15 rad here).
EXACT_Q = 1e-12
#: A pose error (max |T(q) - T_target| entrywise) below this counts as a success;
#: the same threshold is used for every peer.
SUCCESS_POSE = 1e-9
#: A looser "on target" threshold, also reported: PyBullet computes in single
#: precision (about 1e-7), so it cannot meet SUCCESS_POSE.
SUCCESS_LOOSE = 1e-6

#: Distinct poses the single-call cases cycle through.
N_SINGLE = 256


def workload(ctx: Context, n: int):
    """Random in-limit joint vectors, their poses, arm angles and configurations (iiwa 7)."""
    from elbowroom import Robot

    robot = Robot.iiwa7()
    lo, hi = robot.lower * 0.95, robot.upper * 0.95
    q = ctx.rng.uniform(lo, hi, size=(n, 7))
    poses = robot.fk(q)
    alpha = np.asarray(robot.arm_angle(q), dtype=float)
    config = np.asarray(robot.config(q), dtype=np.int64)
    return robot, q, poses, alpha, config


def pose_error(poses_a: np.ndarray, poses_b: np.ndarray) -> np.ndarray:
    """Max entrywise |A - B| of (..., 4, 4) poses (m for the position column)."""
    return np.abs(poses_a - poses_b).reshape(*poses_a.shape[:-2], 16).max(axis=-1)


def summarize(errors: np.ndarray, n_total: int, extra: dict | None = None) -> dict:
    """Success rate, max and median error over the solved items."""
    errors = np.asarray(errors, dtype=float)
    ok = np.isfinite(errors) & (errors <= SUCCESS_POSE)
    good = errors[np.isfinite(errors)]
    out = {
        "success_rate": float(np.count_nonzero(ok)) / max(n_total, 1),
        "success_rate_loose": float(
            np.count_nonzero(np.isfinite(errors) & (errors <= SUCCESS_LOOSE))
        )
        / max(n_total, 1),
        "max_error": float(good.max()) if good.size else float("nan"),
        "median_error": float(np.median(good)) if good.size else float("nan"),
    }
    if extra:
        out.update(extra)
    return out


def _single_args(ctx: Context):
    robot, q, poses, alpha, config = workload(ctx, N_SINGLE)
    args = [(poses[i], float(alpha[i]), int(config[i])) for i in range(N_SINGLE)]
    return robot, q, poses, args


@register("elbowroom Robot.ik, one pose", repeat=20000)
def _ik_single(ctx: Context) -> Bench:
    robot, q, poses, args = _single_args(ctx)

    def evaluate():
        sol = np.array([robot.ik(*a).q for a in args])
        dq = np.abs(sol - q).max()
        return summarize(
            pose_error(robot.fk(sol), poses), len(args), {"max_joint_error": float(dq)}
        )

    return Bench(robot.ik, args, 1, evaluate, note="validated, IKResult")


@register("elbowroom Robot.ik_q, one pose", repeat=20000)
def _ik_q_single(ctx: Context) -> Bench:
    robot, q, poses, args = _single_args(ctx)

    def evaluate():
        sol = np.array([robot.ik_q(*a)[0] for a in args])
        dq = np.abs(sol - q).max()
        return summarize(
            pose_error(robot.fk(sol), poses), len(args), {"max_joint_error": float(dq)}
        )

    return Bench(robot.ik_q, args, 1, evaluate, note="validated, (q tuple, status)")


@register("elbowroom Robot.ik_all, one pose (8 solutions)", repeat=5000)
def _ik_all(ctx: Context) -> Bench:
    robot, _, _, args = _single_args(ctx)
    args2 = [(p, a) for p, a, _ in args]

    def evaluate():
        res = [robot.ik_all(*a) for a in args2]
        errs = [
            pose_error(robot.fk(r.q[r.valid]), np.broadcast_to(a[0], (int(r.valid.sum()), 4, 4)))
            for r, a in zip(res, args2, strict=True)
        ]
        return summarize(np.concatenate(errs), sum(int(r.valid.sum()) for r in res))

    return Bench(robot.ik_all, args2, 1, evaluate, note="all 8 configurations")


@register("elbowroom Robot.ik, batch (per pose)", repeat=30)
def _ik_batch(ctx: Context) -> Bench:
    n = ctx.n(100_000, 1000)
    robot, q, poses, alpha, config = workload(ctx, n)

    def evaluate():
        sol = robot.ik(poses, alpha, config)
        return summarize(
            pose_error(robot.fk(sol.q), poses), n,
            {"max_joint_error": float(np.abs(sol.q - q).max())},
        )  # fmt: skip

    return Bench(
        robot.ik, [(poses, alpha, config)], n, evaluate, warmup=2, note=f"{n} poses per call"
    )


@register("elbowroom Robot.fk, batch (per pose)", repeat=30)
def _fk_batch(ctx: Context) -> Bench:
    n = ctx.n(100_000, 1000)
    robot, q, _, _, _ = workload(ctx, n)
    return Bench(robot.fk, [(q,)], n, warmup=2, note=f"{n} joint vectors per call")


def _avoider_case(ctx: Context, method: str, hardware_stage: bool = True) -> Bench:
    from elbowroom.control.avoider import Avoider
    from elbowroom.experiments.scenarios import paper_experiment

    sc = paper_experiment()
    if method not in getattr(Avoider, "METHODS", ()):
        raise Skip(f"Avoider has no method {method!r} yet")
    av = Avoider(
        sc.robot, sc.dt, sc.pole, sc.safety, method, preferred=sc.preferred, config=sc.config,
        hardware_stage=hardware_stage,
    )  # fmt: skip
    n = sc.n_steps
    args = [(sc.poses[i], sc.obstacles[i]) for i in range(n)]
    k = sc.obstacles.shape[1]
    stage = "" if hardware_stage else ", hardware_stage=False"
    return Bench(av.step, args, 1, note=f"paper scene, {k} obstacle segments, {method}{stage}")


@register("elbowroom Avoider.step, exact", repeat=5000)
def _step_exact(ctx: Context) -> Bench:
    return _avoider_case(ctx, "exact")


@register("elbowroom Avoider.step, paper", repeat=5000)
def _step_paper(ctx: Context) -> Bench:
    return _avoider_case(ctx, "paper")


@register("elbowroom Avoider.step, paper, no hardware stage", repeat=5000)
def _step_paper_nostage(ctx: Context) -> Bench:
    return _avoider_case(ctx, "paper", hardware_stage=False)


@register("elbowroom Avoider.step, exact, no hardware stage", repeat=5000)
def _step_exact_nostage(ctx: Context) -> Bench:
    return _avoider_case(ctx, "exact", hardware_stage=False)


@register("elbowroom paper experiment, 1000 steps, run_batch", repeat=10, quick_repeat=1)
def _paper_batch(ctx: Context) -> Bench:
    from elbowroom.experiments.scenarios import paper_experiment
    from elbowroom.experiments.simulation import run_batch

    sc = paper_experiment(n_samples=ctx.n(1000, 20))
    note = f"simulation.run_batch (vectorized over time), {sc.n_steps} steps; paper: 3.68 s"
    return Bench(lambda: run_batch(sc), [()], 1, warmup=1, note=note)


@register("elbowroom paper experiment, 1000 steps, step loop", repeat=10, quick_repeat=1)
def _paper_run(ctx: Context) -> Bench:
    from elbowroom.experiments.scenarios import paper_experiment
    from elbowroom.experiments.simulation import run

    sc = paper_experiment(n_samples=ctx.n(1000, 20))
    note = f"simulation.run (one Avoider.step per sample), {sc.n_steps} steps"
    return Bench(lambda: run(sc), [()], 1, warmup=1, note=note)


# --------------------------------------------------------------------------- fast step geometry


def _fastgeom_workload(ctx: Context, backend: str):
    """The backend (warmed up: compiled outside the timing) and the paper scene's steps."""
    from elbowroom._kernels import fastgeom as _fastgeom
    from elbowroom.experiments.scenarios import paper_experiment

    if backend == "numba" and not _fastgeom.numba_available():
        raise Skip("numba not installed (optional extra 'fast')")
    be = _fastgeom.get_backend(backend).warmup()
    sc = paper_experiment(n_samples=ctx.n(1000, 20))
    return be, sc


def _fastgeom_step_args(be, sc):
    geom, r_min, r_max = sc.robot.geometry, sc.safety.r_min, sc.safety.r_max
    return [
        (geom, sc.poses[i], sc.preferred, sc.config, sc.obstacles[i], r_min, r_max, 1.0)
        for i in range(sc.n_steps)
    ]


def _fastgeom_geometry_case(ctx: Context, backend: str) -> Bench:
    be, sc = _fastgeom_workload(ctx, backend)
    k = sc.obstacles.shape[1]
    note = f"paper scene, K={k}, IK at alpha_p + nearest point + Algorithm 1"
    return Bench(be.paper_step_geometry, _fastgeom_step_args(be, sc), 1, note=note)


def _fastgeom_margins_case(ctx: Context, backend: str) -> Bench:
    be, sc = _fastgeom_workload(ctx, backend)
    geom, r_min, r_max = sc.robot.geometry, sc.safety.r_min, sc.safety.r_max
    args = [
        (geom, be.paper_step_geometry(*a).q, a[4], r_min, r_max)
        for a in _fastgeom_step_args(be, sc)
    ]
    k = sc.obstacles.shape[1]
    return Bench(be.margins, args, 1, note=f"paper scene, K={k}, segment margin + clearance")


@register("fastgeom paper_step_geometry, K=4, numba", repeat=20000)
def _fg_geometry_numba(ctx: Context) -> Bench:
    return _fastgeom_geometry_case(ctx, "numba")


@register("fastgeom paper_step_geometry, K=4, numpy", repeat=2000)
def _fg_geometry_numpy(ctx: Context) -> Bench:
    return _fastgeom_geometry_case(ctx, "numpy")


@register("fastgeom margins, K=4, numba", repeat=20000)
def _fg_margins_numba(ctx: Context) -> Bench:
    return _fastgeom_margins_case(ctx, "numba")


@register("fastgeom margins, K=4, numpy", repeat=2000)
def _fg_margins_numpy(ctx: Context) -> Bench:
    return _fastgeom_margins_case(ctx, "numpy")


def fastgeom_paper_step(be, sc):
    """A complete paper step built from a backend, as a closure over its state.

    IK at the preferred arm angle + nearest point + Algorithm 1
    (``paper_step_geometry``), the critically damped filter, the IK at alpha_f and the
    margins at the commanded posture: what ``Avoider.step`` computes for the paper
    method, without its input validation, obstacle cleaning and result object.
    """
    from elbowroom.control.filter import CriticallyDampedFilter

    flt = CriticallyDampedFilter(sc.pole, sc.dt, sc.preferred)
    geom, cfg, pref = sc.robot.geometry, sc.config, sc.preferred
    r_min, r_max = sc.safety.r_min, sc.safety.r_max
    geometry, ik, margins = be.paper_step_geometry, be.ik, be.margins
    state = [1.0]

    def step(pose, segs):
        g = geometry(geom, pose, pref, cfg, segs, r_min, r_max, state[0])
        if g.imminent:
            state[0] = g.side
        alpha_f = flt.step(pref + g.delta)
        q, status = ik(geom, pose, alpha_f, cfg)
        return q, status, margins(geom, q, segs, r_min, r_max)

    return step


@register("fastgeom complete paper step (hypothetical), K=4, numba", repeat=20000)
def _fg_step_numba(ctx: Context) -> Bench:
    be, sc = _fastgeom_workload(ctx, "numba")
    args = [(sc.poses[i], sc.obstacles[i]) for i in range(sc.n_steps)]
    return Bench(fastgeom_paper_step(be, sc), args, 1,
                 note="geometry + filter + IK at alpha_f + margins, no validation")  # fmt: skip


# --------------------------------------------------------------------------- exact method
# The feasible arm-angle set (elbowroom.safety.feasible) on its two backends: the compiled
# kernels of elbowroom._kernels.fastarcs ("numba", what backend="auto" picks when numba is
# installed) and the numpy reference.


def _feasible_workload(ctx: Context, backend: str):
    """Paper scene; the feasible_set arguments of the exact Avoider's first call per step."""
    from elbowroom.control.avoider import REQUIRED_MARGIN, Avoider
    from elbowroom.experiments.scenarios import paper_experiment
    from elbowroom.safety import feasible as F

    if backend == "numba":
        try:
            F._kernels("numba")
        except ImportError as exc:
            raise Skip(str(exc)) from exc
    sc = paper_experiment()
    tol = Avoider.__init__.__kwdefaults__["arc_tol"]
    args = [(sc.poses[i], sc.obstacles[i]) for i in range(sc.n_steps)]
    return F, sc, REQUIRED_MARGIN, tol, args


def _feasible_case(ctx: Context, backend: str) -> Bench:
    F, sc, required, tol, args = _feasible_workload(ctx, backend)
    robot, safety, cfg = sc.robot, sc.safety, sc.config

    def call(pose, segs):
        return F.feasible_set(robot, pose, segs, safety, cfg, 0.0, required, tol, backend=backend)

    k = sc.obstacles.shape[1]
    return Bench(call, args, 1, note=f"paper scene, K={k}, required {required} m, tol {tol} rad")


@register("feasible_set, K=4, numba", repeat=5000)
def _feasible_numba(ctx: Context) -> Bench:
    return _feasible_case(ctx, "numba")


@register("feasible_set, K=4, numpy", repeat=300)
def _feasible_numpy(ctx: Context) -> Bench:
    return _feasible_case(ctx, "numpy")


def _rate_case(ctx: Context, backend: str) -> Bench:
    F, sc, _, _, args = _feasible_workload(ctx, backend)
    robot, cfg = sc.robot, sc.config

    def call(pose, segs):
        return F.alpha_rate_bound(robot, pose, 0.3, cfg, backend=backend)

    return Bench(call, args, 1, note="paper scene poses, one arm angle")


@register("alpha_rate_bound, numba", repeat=20000)
def _rate_numba(ctx: Context) -> Bench:
    return _rate_case(ctx, "numba")


@register("alpha_rate_bound, numpy", repeat=2000)
def _rate_numpy(ctx: Context) -> Bench:
    return _rate_case(ctx, "numpy")


def numpy_feasible(fn):
    """``fn`` run with backend="auto" resolving to the numpy reference (restored after)."""
    import elbowroom._kernels as kernels

    def call(*args):
        saved = kernels._LOADED.get("fastarcs")
        kernels._LOADED["fastarcs"] = (None, ImportError("benchmark: the numpy reference"))
        try:
            return fn(*args)
        finally:
            if saved is None:
                kernels._LOADED.pop("fastarcs", None)
            else:
                kernels._LOADED["fastarcs"] = saved

    return call


@register("elbowroom Avoider.step, exact, feasible set on numpy", repeat=300)
def _step_exact_numpy(ctx: Context) -> Bench:
    bench = _avoider_case(ctx, "exact")
    bench.fn = numpy_feasible(bench.fn)
    bench.note += " (feasible.py's numpy reference)"
    return bench


@register("elbowroom paper experiment, 1000 steps, step loop, exact", repeat=5, quick_repeat=1)
def _paper_run_exact(ctx: Context) -> Bench:
    from elbowroom.experiments.scenarios import paper_experiment
    from elbowroom.experiments.simulation import run

    sc = paper_experiment(n_samples=ctx.n(1000, 20))
    note = f"simulation.run(sc, 'exact'), {sc.n_steps} steps"
    return Bench(lambda: run(sc, "exact"), [()], 1, warmup=1, note=note)
