"""The hardware stage inside ``Avoider.step``: its price and its cost (a script).

``python benchmarks/hardware_avoider.py [--scenarios N] [--no-dynamic]``: for the
paper experiment (exact method) and the first N scenarios of ``elbowroom evaluate
--seed 0`` (every method; exact with the task preview), runs with
``hardware_stage=False`` and ``True`` and prints the peak joint acceleration and jerk
as fractions of the limits (``limit_excess``, finite differences at the control rate),
the share of negative margins, the flange tracking error (p99 after the first 20
samples: the stage starts at rest) and the steps flagged ``accel_limited`` /
``accel_demanded`` / ``hardware_fallback``. Then the stage's cost per step inside
``Avoider.step`` on the paper experiment (exact): the acceleration guard and the stage
timed with ``perf_counter_ns`` around their calls, beside ssik's seeded IK
(``iiwa7_ik``, ``max_solutions=1``, seeded with the last command) solved on the same
pose in the same loop. Last, the 1 kHz PyBullet replay's flange tracking of the paper
experiment's exact commands with and without the stage (``validation.dynamic``).

``--price N [--offset I]``: the price itself on N scenarios from scenario I (default
0) instead (:func:`price_row`):
exact with the task preview, without and with the stage: the negative-margin share,
the samples outside the joint limits, with the stage the samples with a joint at a
position limit (the stage clips a command beyond it: the flange then leaves the task's
pose) and the flange tracking error, so that a lower share bought off the pose shows.

``--bound N``: the price's measured bound on the first N scenarios instead
(:func:`hindsight_shares`): the fewest negative-margin samples of any arm-angle path
in hindsight (the whole future known) on a grid, with the joint speed limits alone
and with the joint acceleration limits too; the difference is what the acceleration
limits cost a path that knows the future.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

#: The stage starts at rest while the task's path already moves: the first samples
#: catch up (reported apart from the tracking statistics).
START_SAMPLES = 20


def _row(name, rec, robot):
    from elbowroom.control.limit_check import limit_excess

    ex = limit_excess(rec.q, rec.dt, robot)
    tp = rec.tracking_position[START_SAMPLES:]
    m = rec.meta
    print(
        f"  {name:28s} acc {ex.acceleration.max():6.3f}  jerk {ex.jerk.max():6.3f}"
        f"  neg {100 * np.mean(rec.margin < 0):6.2f} %"
        f"  track p99 {1e3 * np.percentile(tp, 99):6.2f}"
        f" mm max {1e3 * tp.max():6.2f} mm  accel_limited {len(m.get('accel_limited_samples', []))}"
        f"  fallback {len(m.get('hardware_fallback_samples', []))}",
        flush=True,
    )
    return ex.acceleration.max(), ex.jerk.max(), float(np.mean(rec.margin < 0))


#: Grid of the hindsight bound (0.5 deg): the acceleration the iiwa's joints allow the
#: arm angle (median 7 rad/s^2 on the evaluation's scenarios) changes the step by
#: 0.025 rad = 2.9 cells per 60 ms sample.
BOUND_GRID = 720
#: Largest arm-angle rate of the bound's paths, rad/s (oracles.HINDSIGHT_RATE).
BOUND_RATE = 7.0


def hindsight_shares(scenario, grid=BOUND_GRID, accel_scale=1.0):
    r"""Negative-margin shares of the best hindsight paths, with and without the
    acceleration limits: (share_speed, share_accel).

    A dynamic program over states (arm angle on ``grid`` cells, velocity in cells per
    sample): from arm angle :math:`\alpha_i` at sample n the step :math:`k` (cells) is
    admissible where :math:`|k|\,h \le \dot\alpha_{max}(\alpha_i)\,\Delta t` (the joint
    speed limits through :math:`\partial q/\partial\alpha` at the pose,
    :func:`~elbowroom.safety.feasible.alpha_rate_bound`) and, with the acceleration
    limits, where it differs from the last step by at most
    :math:`\lceil \ddot\alpha_{max}(\alpha_i)\,\Delta t^2 / h\rceil` cells (the joint
    acceleration limits the same way; rounded up, so that the bound's path may
    accelerate a little more than the robot: the price it shows is not overstated).
    The pose's own joint motion is not counted against the limits (for both paths
    alike). Cost: negative-margin samples, then the summed depth, outside the joint
    limits above both (as :func:`~elbowroom.experiments.oracles.hindsight`). The path
    starts at rest at the preferred arm angle. ``accel_scale`` scales the acceleration
    limits (0: the path never leaves its start, the ``none`` method's arm angle).
    """
    from elbowroom.control.accel_plan import _limits_as_speed
    from elbowroom.experiments.oracles import grid_data
    from elbowroom.safety.feasible import alpha_rate_bound

    n, dt, robot = scenario.n_steps, scenario.dt, scenario.robot
    h = 2.0 * np.pi / grid
    base = np.linspace(-np.pi, np.pi, grid, endpoint=False)
    margin, valid, _ = grid_data(scenario, grid)
    depth = np.maximum(0.0, -margin)
    cost = (margin < 0.0) + depth / (n * (float(depth.max()) + 1.0)) + (n + 1.0) * ~valid
    flanges = robot._flange(scenario.poses)
    acc_robot = _limits_as_speed(robot, robot.max_acceleration)
    rate = np.empty((n, grid))
    acc = np.empty((n, grid))
    for t in range(n):
        rate[t] = alpha_rate_bound(robot, flanges[t], base, scenario.config)
        acc[t] = acc_robot[1] * alpha_rate_bound(acc_robot[0], flanges[t], base, scenario.config)
    kmax = int(np.ceil(BOUND_RATE * dt / h))
    kcap = np.floor(np.minimum(np.nan_to_num(rate, posinf=BOUND_RATE), BOUND_RATE) * dt / h)
    acells = np.ceil(accel_scale * np.nan_to_num(acc, posinf=1e9) * dt * dt / h)
    acells = np.minimum(acells, 2 * kmax).astype(int)
    ks = np.arange(-kmax, kmax + 1)
    start = int(np.argmin(np.abs(np.angle(np.exp(1j * (base - scenario.preferred))))))
    depart = (np.arange(grid)[:, None] - ks[None, :]) % grid
    out = []
    for limited in (False, True):
        v = np.full((grid, ks.size), np.inf)
        v[start, kmax] = cost[0, start]
        for t in range(1, n):
            if limited:
                # w[i, k]: best value at cell i arriving with any step within the
                # acceleration of cell i from step k (sliding minimum over k).
                a_here = acells[t - 1]
                w = np.full_like(v, np.inf)
                run = v.copy()
                for a in range(int(a_here.max()) + 1):
                    if a:
                        up = np.full_like(v, np.inf)
                        up[:, :-a] = v[:, a:]
                        dn = np.full_like(v, np.inf)
                        dn[:, a:] = v[:, :-a]
                        run = np.minimum(run, np.minimum(up, dn))
                    w = np.where((a_here == a)[:, None], run, w)
            else:
                w = np.broadcast_to(v.min(axis=1, keepdims=True), v.shape)
            new = np.empty_like(v)
            for j, k in enumerate(ks):
                new[:, j] = np.roll(w[:, j], k)  # from cell i - k with step k
            # the step k from cell i - k within that cell's rate bound
            ok = np.abs(ks)[None, :] <= kcap[t - 1][depart]
            new = np.where(ok, new, np.inf)
            v = new + cost[t][:, None]
        out.append(float(np.floor(v.min())) / n)
    return out[0], out[1]


#: A joint this close to a position limit (rad) counts as held there by the stage.
AT_LIMIT = 1e-4
#: Flange tracking error (m) above which a sample counts as off the task's pose here.
OFF_POSE = 1e-3


def price_row(scenario, hardware_stage):
    """Counts of one exact run (preview) of ``scenario``: dict with ``negative``,
    ``outside`` (joint limits), ``at_limit`` (a joint within AT_LIMIT of a limit),
    ``off_pose`` (tracking above OFF_POSE) samples and the tracking errors (N,), m."""
    from elbowroom import run

    rec = run(scenario, "exact", preview=True, hardware_stage=hardware_stage)
    robot = scenario.robot
    at = np.any((rec.q - robot.lower < AT_LIMIT) | (robot.upper - rec.q < AT_LIMIT), axis=1)
    return {
        "negative": int(np.sum(rec.margin < 0.0)),
        "outside": int(np.sum(~robot.within_limits(rec.q))),
        "at_limit": int(np.sum(at)),
        "off_pose": int(np.sum(rec.tracking_position > OFF_POSE)),
        "tracking": rec.tracking_position,
    }


def _price(n, offset=0):
    from elbowroom.experiments.randomized import (
        DEFAULT_DT,
        DEFAULT_SAMPLES,
        random_scenario,
        scenario_seed,
    )

    tot = {False: {}, True: {}}
    tracks = {False: [], True: []}
    samples = 0
    for child in scenario_seed(0).spawn(offset + n)[offset:]:
        rsc = random_scenario(child, DEFAULT_SAMPLES, DEFAULT_DT)
        samples += rsc.n_steps
        for hs in (False, True):
            row = price_row(rsc, hs)
            tracks[hs].append(row.pop("tracking"))
            for k, v in row.items():
                tot[hs][k] = tot[hs].get(k, 0) + v
    for hs in (False, True):
        t = tot[hs]
        tr = 1e3 * np.concatenate(tracks[hs])
        print(f"  exact, hardware_stage={hs!s:5s}: negative {100 * t['negative'] / samples:.2f} %,"
              f" outside the joint limits {100 * t['outside'] / samples:.2f} %, at a limit"
              f" {t['at_limit']}, off the pose (> {1e3 * OFF_POSE:g} mm) {t['off_pose']},"
              f" tracking p90 {np.percentile(tr, 90):.2f} mm, max {tr.max():.2f} mm")  # fmt: skip
    d = 100 * (tot[True]["negative"] - tot[False]["negative"]) / samples
    print(f"price over scenarios {offset}-{offset + n - 1} ({samples} samples): {d:+.2f} pp")


def _cost(scenario, passes):
    """Median and p99 (us) of the guard + stage per step, and ssik's seeded IK median."""
    from elbowroom import Avoider

    try:
        import ssik

        man = ssik.Manipulator.from_prebuilt("iiwa7_ik")
    except ImportError:
        man = None
    t_hw, t_ik, t_step = [], [], []
    for _ in range(passes):
        av = Avoider(scenario.robot, scenario.dt, scenario.pole, scenario.safety, "exact",
                     preferred=scenario.preferred, config=scenario.config)  # fmt: skip
        spent = [0]
        for name, obj in (("_execute", av), ("limit", av._accel)):
            fn = getattr(obj, name)

            def timed(*a, _fn=fn, _spent=spent, **k):
                t0 = time.perf_counter_ns()
                try:
                    return _fn(*a, **k)
                finally:
                    _spent[0] += time.perf_counter_ns() - t0

            setattr(obj, name, timed)
        last = None
        for i in range(scenario.n_steps):
            spent[0] = 0
            t0 = time.perf_counter_ns()
            res = av.step(scenario.poses[i], scenario.obstacles[i])
            t_step.append(time.perf_counter_ns() - t0)
            t_hw.append(spent[0])
            if man is not None:
                seed = res.q if last is None else last
                t0 = time.perf_counter_ns()
                man.solve(scenario.poses[i], max_solutions=1, q_seed=seed)
                t_ik.append(time.perf_counter_ns() - t0)
            last = res.q
    return np.asarray(t_hw) / 1e3, np.asarray(t_ik) / 1e3, np.asarray(t_step) / 1e3


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, default=10)
    ap.add_argument("--passes", type=int, default=3)
    ap.add_argument("--no-dynamic", action="store_true")
    ap.add_argument("--bound", type=int, default=0, metavar="N",
                    help="the hindsight bound of the price on N scenarios instead")  # fmt: skip
    ap.add_argument("--price", type=int, default=0, metavar="N",
                    help="the price: exact with and without the stage on N scenarios")  # fmt: skip
    ap.add_argument("--offset", type=int, default=0, metavar="I",
                    help="--price: start at scenario I (held-out sets)")  # fmt: skip
    args = ap.parse_args(argv)
    if args.price:
        _price(args.price, args.offset)
        return 0
    from elbowroom import paper_experiment, run
    from elbowroom.experiments.randomized import (
        DEFAULT_DT,
        DEFAULT_SAMPLES,
        random_scenario,
        scenario_seed,
    )

    if args.bound:
        shares = []
        for i, child in enumerate(scenario_seed(0).spawn(args.bound)):
            rsc = random_scenario(child, DEFAULT_SAMPLES, DEFAULT_DT)
            shares.append(hindsight_shares(rsc))
            print(f"  scenario {i}: hindsight negative-margin share, speed limits"
                  f" {100 * shares[-1][0]:5.2f} %, with the acceleration limits"
                  f" {100 * shares[-1][1]:5.2f} %", flush=True)  # fmt: skip
        s = 100 * np.mean(shares, axis=0)
        print(f"hindsight over {args.bound} scenarios: speed limits {s[0]:.2f} %,"
              f" acceleration limits too {s[1]:.2f} %, price {s[1] - s[0]:.2f} pp")  # fmt: skip
        return 0
    sc = paper_experiment()
    print("paper experiment, exact")
    recs = {}
    for hs in (False, True):
        recs[hs] = run(sc, "exact", hardware_stage=hs)
        _row(f"hardware_stage={hs}", recs[hs], sc.robot)
    agg: dict = {}
    for i, child in enumerate(scenario_seed(0).spawn(args.scenarios)):
        rsc = random_scenario(child, DEFAULT_SAMPLES, DEFAULT_DT)
        print(f"evaluation scenario {i} (seed 0)")
        for method in ("paper", "exact", "none"):
            for hs in (False, True):
                rec = run(rsc, method, hardware_stage=hs, preview=method == "exact")
                agg.setdefault((method, hs), []).append(
                    _row(f"{method} stage={hs}", rec, rsc.robot)
                )
    print(f"over {args.scenarios} scenarios: peak fractions (max over scenarios), mean share")
    for (method, hs), v in agg.items():
        v = np.asarray(v)
        print(
            f"  {method:6s} stage={hs!s:5s} acc max {v[:, 0].max():.3f}"
            f" jerk max {v[:, 1].max():.3f}"
            f"  negative-margin share mean {100 * v[:, 2].mean():.2f} %"
        )
    hw, ik, step = _cost(sc, args.passes)
    print(f"cost in Avoider.step (paper experiment, exact, {args.passes} passes, {len(hw)} steps):")
    print(f"  guard + stage: median {np.median(hw):.1f} us, p99 {np.percentile(hw, 99):.1f} us")
    print(f"  whole step:    median {np.median(step):.1f} us, p99 {np.percentile(step, 99):.1f} us")
    if ik.size:
        print(f"  ssik seeded IK, same loop: median {np.median(ik):.1f} us;"
              f" ratio of medians {np.median(hw) / np.median(ik):.2f}")  # fmt: skip
    if not args.no_dynamic:
        from elbowroom.validation.dynamic import dynamic_validation

        for hs, rec in recs.items():
            out = dynamic_validation(rec)
            for key in ("without_stage", "with_stage"):
                fp = out[key]["flange_position_error_m"]
                print(
                    f"  dynamic replay, avoider hardware_stage={hs}, 1 kHz stage {key}:"
                    f" flange p99 {1e3 * fp['p99']:.2f} mm, max {1e3 * fp['max']:.2f} mm"
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
