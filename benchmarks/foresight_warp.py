"""The exact method's price of the hardware stage on human motion that is not periodic.

Usage: ``python benchmarks/foresight_warp.py [N] [--offset I] [--plain]``.

The random scenarios (``evaluate --seed 0``) move the human arms by sums of sinusoids,
which the foresight's linear predictor (``Foresight.choose``, control/foresight.py) suits. Here each
scenario's arm motion is time-warped: the arms follow the same paths, but in segments of
0.3-1.5 s that pause (30 %) or run at 0.3-1x their speed, so that the motion is neither
periodic nor faster than the original. The script runs the exact method with the task
preview with and without the stage on scenarios I..I+N-1 and prints both negative-margin
shares (the executed commands' margins) and their difference, the price. ``--plain``
runs the scenarios as they are, for comparison.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from elbowroom.experiments.randomized import random_scenario, scenario_seed
from elbowroom.experiments.simulation import run
from elbowroom.ssm.driver import _margins

#: The evaluation's draws: seed 0, 1000 scenarios of 300 samples at 0.05 s.
SEED, SCENARIOS, SAMPLES, DT = 0, 1000, 300, 0.05
#: Segment durations (s), the share of pauses and the speed factors of the warp.
SEGMENT_S, PAUSE_SHARE, SPEEDS = (0.3, 1.5), 0.3, (0.3, 1.0)


def warped(sc, rng: np.random.Generator):
    """``sc`` with its obstacle motion time-warped (module docstring): sample k shows the
    original motion at time g(t_k), g' in {0} U [0.3, 1], interpolated linearly."""
    n, dt = sc.n_steps, sc.dt
    rate = np.empty(n)
    k = 0
    while k < n:
        seg = max(1, int(rng.uniform(*SEGMENT_S) / dt))
        rate[k : k + seg] = 0.0 if rng.random() < PAUSE_SHARE else rng.uniform(*SPEEDS)
        k += seg
    src = np.concatenate([[0.0], np.cumsum(rate[1:])])  # original sample index, float
    i0 = np.clip(np.floor(src).astype(int), 0, n - 1)
    i1 = np.minimum(i0 + 1, n - 1)
    w = (src - i0)[:, None, None, None]
    obs = np.asarray(sc.obstacles)
    return sc.replace(obstacles=(1.0 - w) * obs[i0] + w * obs[i1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("n", nargs="?", type=int, default=100)
    ap.add_argument("--offset", type=int, default=0)
    ap.add_argument("--plain", action="store_true", help="the scenarios as they are")
    args = ap.parse_args()
    children = scenario_seed(SEED).spawn(SCENARIOS)
    neg = {True: 0, False: 0}
    total = 0
    t0 = time.perf_counter()
    for i in range(args.offset, args.offset + args.n):
        sc = random_scenario(children[i], SAMPLES, DT)
        if not args.plain:
            sc = warped(sc, np.random.default_rng(1000 + i))
        for stage in (True, False):
            rec = run(sc, "exact", preview=True, hardware_stage=stage)
            neg[stage] += int(np.count_nonzero(_margins(sc, rec.q) < 0.0))
        total += sc.n_steps
    kind = "as drawn" if args.plain else "time-warped"
    with_s, without = 100.0 * neg[True] / total, 100.0 * neg[False] / total
    print(f"scenarios {args.offset}-{args.offset + args.n - 1}, human motion {kind}, exact"
          f" with the preview: negative-margin share {without:.2f} % without the stage,"
          f" {with_s:.2f} % with it (price {with_s - without:+.2f} points;"
          f" {time.perf_counter() - t0:.0f} s)")  # fmt: skip


if __name__ == "__main__":
    main()
