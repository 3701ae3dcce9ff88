"""Per-step cost of the supervised step (elbowroom.ssm.Supervisor) beside ssik's seeded IK.

Usage: ``python benchmarks/ssm_step_timing.py [N_SCENARIOS] [METHOD] [--profile]``
(default 3 scenarios of ``evaluate --ssm``'s seed 0, method ``exact``, default SSM
parameters). Every ``Supervisor.step`` is timed with ``perf_counter_ns``; in the same
loop, before each step, ssik's seeded IK (``iiwa7_ik``, ``max_solutions=1``, seeded
with the previous command) solves the flange pose of the previous command, so both
run under the same load. Prints median, p90, p99 and max of both and the issue's
target (issue 13: the supervised exact step's p99 <= 60x ssik's median). With
``--profile``: cProfile's top functions by cumulative time (not timed).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from elbowroom.control.avoider import Avoider, ObstacleFrame
from elbowroom.experiments.randomized import (
    DEFAULT_DT,
    DEFAULT_SAMPLES,
    random_scenario,
    scenario_seed,
)
from elbowroom.ssm import SSMParameters, Supervisor, TaskPath

#: The issue's target: the step's p99 at most this many ssik seeded IK medians.
TARGET_RATIO = 60.0


def _supervisor(sc, method: str, params: SSMParameters) -> Supervisor:
    ref = Avoider(
        sc.robot, sc.dt, sc.pole, sc.safety, method, preferred=sc.preferred,
        config=sc.config, hardware_stage=False,
    )  # fmt: skip
    return Supervisor(ref, TaskPath.from_scenario(sc), params)


def _frames(sc):
    rad = sc.obstacle_radius
    for k in range(sc.n_steps):
        obst = sc.obstacles[k]
        yield k, (obst if rad is None else ObstacleFrame(obst, radius=rad))


def _stats(ns: list[int]) -> str:
    us = np.asarray(ns) / 1e3
    return (f"median {np.median(us):.0f} us, p90 {np.percentile(us, 90):.0f},"
            f" p99 {np.percentile(us, 99):.0f}, max {us.max():.0f} (n = {us.size})")  # fmt: skip


def main(argv: list[str]) -> int:
    profile = "--profile" in argv
    argv = [a for a in argv if a != "--profile"]
    n = int(argv[0]) if argv else 3
    method = argv[1] if len(argv) > 1 else "exact"
    params = SSMParameters()
    try:
        import ssik

        man = ssik.Manipulator.from_prebuilt("iiwa7_ik")
    except ImportError:
        man = None
    scenes = [random_scenario(s, DEFAULT_SAMPLES, DEFAULT_DT) for s in scenario_seed(0).spawn(n)]
    # Warm-up (numba kernels, caches): one short untimed run.
    sup = _supervisor(scenes[0], method, params)
    for k, frame in _frames(scenes[0]):
        if k >= 20:
            break
        sup.step(frame, k * scenes[0].dt)
    if profile:
        import cProfile
        import pstats

        prof = cProfile.Profile()
        prof.enable()
    t_step: list[int] = []
    t_ik: list[int] = []
    for sc in scenes:
        sup = _supervisor(sc, method, params)
        q_prev = None
        for k, frame in _frames(sc):
            if man is not None and q_prev is not None:
                pose = sc.robot.fk(q_prev)
                t0 = time.perf_counter_ns()
                man.solve(pose, max_solutions=1, q_seed=q_prev)
                t_ik.append(time.perf_counter_ns() - t0)
            t0 = time.perf_counter_ns()
            res = sup.step(frame, k * sc.dt)
            t_step.append(time.perf_counter_ns() - t0)
            q_prev = res.q
    if profile:
        prof.disable()
        pstats.Stats(prof).sort_stats("cumulative").print_stats(25)
        return 0
    print(f"{n} scenarios (evaluate --ssm, seed 0), {method}+ssm, default parameters")
    print(f"supervised step: {_stats(t_step)}")
    if man is not None:
        print(f"ssik seeded IK, same loop: {_stats(t_ik)}")
        ratio = np.percentile(t_step, 99) / np.median(t_ik)
        print(f"step p99 / ssik median: {ratio:.0f} (target <= {TARGET_RATIO:.0f}:"
              f" {'met' if ratio <= TARGET_RATIO else 'NOT met'})")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
