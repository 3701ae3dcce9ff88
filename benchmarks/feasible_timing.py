"""Timings of elbowroom.safety.feasible (a script): python benchmarks/feasible_timing.py.

Two parts. First, single calls on a fixed pose (``feasible_set``, ``clearance_arcs``,
``alpha_rate_bound``). Second (``--scenes``), the exact method's own feasible-set calls
as the Avoider makes them on the paper scene (K = 4 arm segments) and on the K = 32
scaling row of ``python -m benchmarks`` (``benchmarks/startup.py``), each element with its
look-ahead position, timed in one process in three ways:

* ``2K per element``: current and predicted positions as 2K elements, each element's
  arcs refined on its own (``fastarcs.feasible``, what the exact step did before the
  predicted positions were folded in);
* ``K per element``: each element standing for both positions (``predicted=``), still
  refined element by element (``fastarcs.feasible`` with ``partner``);
* ``union``: one branch and bound over all elements (``fastarcs.feasible_union``, what
  ``feasible_set`` calls now);

with ssik's seeded solve timed in the same process (the ratio this project's targets
are stated in). Per call the minimum over ``--runs`` passes (the machine is shared:
the minimum is the call's cost without the other processes), then median and 99th
percentile over the calls.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from elbowroom import Robot
from elbowroom.safety import feasible as F
from elbowroom.safety.volume import SafetyVolume


def best_of(fn, repeat=200):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return np.median(times) * 1e6, np.min(times) * 1e6


def single_calls() -> None:
    robot = Robot.iiwa7()
    safety = SafetyVolume(0.05, 0.15)
    rng = np.random.default_rng(0)
    q = np.array([0.1, 0.5, -0.2, -1.2, 0.3, 0.8, 0.0])
    pose = robot.fk(q)
    elbow = robot.key_points(q)[1]
    segs4 = elbow + rng.normal(size=(4, 2, 3)) * 0.15
    pts4 = elbow + rng.normal(size=(4, 3)) * 0.15
    far4 = np.full((4, 2, 3), 3.0) + rng.normal(size=(4, 2, 3)) * 0.1
    ahead4 = segs4 + rng.normal(size=(4, 1, 3)) * 0.05
    cases = {
        "joint_limit_arcs": lambda: F.joint_limit_arcs(robot, pose, 2, 0.05),
        "alpha_rate_bound": lambda: F.alpha_rate_bound(robot, pose, 0.3, 2),
        "clearance_arcs, 4 segments near the elbow, tol 1e-6": lambda: F.clearance_arcs(
            robot, pose, 2, safety, segs4
        ),
        "clearance_arcs, 4 segments, tol 1e-4": lambda: F.clearance_arcs(
            robot, pose, 2, safety, segs4, tol=1e-4
        ),
        "clearance_arcs, 4 points, tol 1e-6": lambda: F.clearance_arcs(
            robot, pose, 2, safety, pts4
        ),
        "clearance_arcs, 4 far segments": lambda: F.clearance_arcs(robot, pose, 2, safety, far4),
        "feasible_set, 4 segments": lambda: F.feasible_set(robot, pose, segs4, safety),
        "feasible_set, 4 segments with predicted positions": lambda: F.feasible_set(
            robot, pose, segs4, safety, predicted=ahead4
        ),
    }
    for name, fn in cases.items():
        fn()
        med, low = best_of(fn)
        print(f"{name:55s} median {med:8.0f} us   min {low:8.0f} us")


def _scene_calls(k: int) -> list[tuple]:
    """The kernel arguments of every feasible-set call of the exact Avoider on the scene
    with K elements (paper scene for 4, the scaling row's crowd for more)."""
    from benchmarks import Context
    from benchmarks.startup import _exact_segments

    fa = F._kernels("numba")
    calls = []

    class Recorder:
        def __getattr__(self, name):
            return getattr(fa, name)

        def feasible_union(self, *a):
            calls.append(tuple(x.copy() if isinstance(x, np.ndarray) else x for x in a))
            return fa.feasible_union(*a)

    saved = F._kernels
    F._kernels = lambda backend: Recorder()
    try:
        bench = _exact_segments(Context(quick=False, seed=0), k, False)
        for args in bench.args:
            bench.fn(*args)
    finally:
        F._kernels = saved
    return calls


def _per_call(fn, calls, runs) -> np.ndarray:
    low = np.full(len(calls), np.inf)
    for _ in range(runs):
        for i, a in enumerate(calls):
            t = time.perf_counter()
            fn(a)
            low[i] = min(low[i], time.perf_counter() - t)
    return low * 1e6


def _ssik_median() -> float:
    import ssik

    from benchmarks import Context
    from benchmarks.cases import workload

    _, q, poses, _, _ = workload(Context(quick=False, seed=0), 1000)
    seeds = q + np.random.default_rng(0).normal(0.0, 0.05, q.shape)
    man = ssik.Manipulator.from_prebuilt("iiwa7_ik")
    times = []
    for i in range(len(poses)):
        t = time.perf_counter()
        man.solve(poses[i], max_solutions=1, q_seed=seeds[i])
        times.append(time.perf_counter() - t)
    return float(np.median(times)) * 1e6


def scenes(runs: int) -> None:
    fa = F._kernels("numba")
    try:
        ssik_us = _ssik_median()
    except ImportError:
        ssik_us = float("nan")
    print(f"ssik seeded solve, median {ssik_us:.2f} us (the ratios below are to it)")
    for k in (4, 32):
        calls = _scene_calls(k)

        def separate(a):
            segs, part = a[5], a[11]
            moved = ~np.all((segs == part).reshape(len(segs), 6), axis=1)
            both = np.concatenate([segs, part[moved]])
            rad = np.concatenate([a[6], a[6][moved]])
            return fa.feasible(*a[:5], both, rad, *a[7:11], both)

        ways = {
            "2K per element": separate,
            "K per element": lambda a: fa.feasible(*a),
            "union": lambda a: fa.feasible_union(*a),
        }
        for name, fn in ways.items():
            t = _per_call(fn, calls, runs)
            med, p99 = np.median(t), np.percentile(t, 99)
            print(
                f"K={k:2d}, {len(calls)} calls, {name:15s} median {med:7.1f} us "
                f"({med / ssik_us:5.1f}x)   p99 {p99:7.1f} us ({p99 / ssik_us:5.1f}x)"
            )


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", action="store_true", help="the exact method's scene calls")
    ap.add_argument("--runs", type=int, default=5, help="passes over the scene calls")
    args = ap.parse_args(argv)
    if args.scenes:
        scenes(args.runs)
    else:
        single_calls()


if __name__ == "__main__":
    main()
