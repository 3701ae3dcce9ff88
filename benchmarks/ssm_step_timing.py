"""Per-step cost of the supervised step (elbowroom.ssm.Supervisor) beside ssik's seeded IK.

Usage: ``python benchmarks/ssm_step_timing.py [N_SCENARIOS] [METHOD] [--profile]``
(default 3 scenarios of ``evaluate --ssm``'s seed 0, method ``exact``, default SSM
parameters). Every ``Supervisor.step`` is timed with ``perf_counter_ns`` (wall) and
``thread_time_ns`` (this thread's CPU time: without the time the scheduler gives other
processes, which on a loaded machine puts 4 ms ticks into any percentile above the
share of preempted calls); in the same loop, before each step, ssik's seeded IK
(``iiwa7_ik``, ``max_solutions=1``, seeded with the previous command) solves the flange
pose of the previous command, so both run under the same load. Also timed: the
avoider's own step inside the supervised one (the reference, not the supervisor's
work). Prints median, p90, p99 and max and the issue's target (issue 13: the
supervised exact step's p99 <= 60x ssik's median), for wall and CPU time. With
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
    wall, cpu = time.perf_counter_ns, time.thread_time_ns
    t_step: dict[str, list[int]] = {"wall": [], "cpu": []}
    t_ik: dict[str, list[int]] = {"wall": [], "cpu": []}
    t_ref: dict[str, list[int]] = {"wall": [], "cpu": []}
    for sc in scenes:
        sup = _supervisor(sc, method, params)
        inner = sup.reference.step
        spent = [0, 0]

        def timed_reference(*args, _inner=inner, _spent=spent, **kwargs):
            w0, c0 = wall(), cpu()
            out = _inner(*args, **kwargs)
            _spent[0] += wall() - w0
            _spent[1] += cpu() - c0
            return out

        sup.reference.step = timed_reference
        q_prev = None
        for k, frame in _frames(sc):
            if man is not None and q_prev is not None:
                pose = sc.robot.fk(q_prev)
                w0, c0 = wall(), cpu()
                man.solve(pose, max_solutions=1, q_seed=q_prev)
                t_ik["cpu"].append(cpu() - c0)
                t_ik["wall"].append(wall() - w0)
            spent[0] = spent[1] = 0
            w0, c0 = wall(), cpu()
            res = sup.step(frame, k * sc.dt)
            t_step["cpu"].append(cpu() - c0)
            t_step["wall"].append(wall() - w0)
            t_ref["wall"].append(spent[0])
            t_ref["cpu"].append(spent[1])
            q_prev = res.q
    if profile:
        prof.disable()
        pstats.Stats(prof).sort_stats("cumulative").print_stats(25)
        return 0
    print(f"{n} scenarios (evaluate --ssm, seed 0), {method}+ssm, default parameters")
    for clock in ("wall", "cpu"):
        print(f"[{clock}] supervised step: {_stats(t_step[clock])}")
        own = np.subtract(t_step[clock], t_ref[clock])
        print(f"[{clock}]   of it the avoider's step: {_stats(t_ref[clock])}")
        print(f"[{clock}]   the rest (the supervisor's own): {_stats(own)}")
        if man is not None:
            print(f"[{clock}] ssik seeded IK, same loop: {_stats(t_ik[clock])}")
            base = np.median(t_ik[clock])
            ratio = np.percentile(t_step[clock], 99) / base
            print(f"[{clock}] step p99 / ssik median: {ratio:.0f} (target <= {TARGET_RATIO:.0f}:"
                  f" {'met' if ratio <= TARGET_RATIO else 'NOT met'}); median / ssik median:"
                  f" {np.median(t_step[clock]) / base:.0f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
