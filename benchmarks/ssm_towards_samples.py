"""Every sample an ``evaluate --ssm`` run counted as moving towards a person inside S_p,
re-run and described.

    python benchmarks/ssm_towards_samples.py out/evaluate/ssm.json [--json OUT]

For each scenario and method whose row in ``ssm.json`` has ``towards_inside > 0`` the
supervised run is repeated (the evaluation's seed and draws, default SSM parameters)
and each such sample is printed: the cycle k, the link, S and S_p, how much closer the
command came, the rate and stop state before and after, whether the element had just
appeared, the person's speed, the joints' acceleration as a fraction of their limits
(from the commands; NaN at k = 1, where the run's initial velocity is not a command),
and the supervisor's flags. The criterion is the evaluation's own
(``evaluate_ssm.ssm_metrics``).
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from elbowroom.experiments.evaluate_ssm import CLOSER_TOL, _pairs
from elbowroom.experiments.randomized import random_scenario, scenario_seed
from elbowroom.ssm.driver import run_supervised
from elbowroom.ssm.parameters import SSMParameters
from elbowroom.ssm.separation import arm_angle_part


def describe(job: tuple) -> list[dict]:
    """The towards-inside samples of one (scenario index, method, seed, n, samples, dt)."""
    idx, method, seed, n_scenarios, n_samples, dt = job
    params = SSMParameters()
    sc = random_scenario(scenario_seed(seed).spawn(n_scenarios)[idx], n_samples, dt)
    run = run_supervised(sc, method, params)
    q, amax = run.q, sc.robot.max_acceleration
    out = []
    for k in range(1, len(q)):
        segs = sc.obstacles[k]
        valid = np.all(np.isfinite(segs), axis=(1, 2))
        if not valid.any():
            continue
        qd = (q[k] - q[k - 1]) / dt
        qa = arm_angle_part(sc.robot, q[k], q[k - 1], dt, sc.config)
        s_now, sp_now = _pairs(sc.robot, q[k], qd, segs[valid], None, params, qa)
        s_prev, _ = _pairs(sc.robot, q[k - 1], np.zeros(7), segs[valid], None, params)
        bad = (s_now < sp_now) & (s_now < s_prev - CLOSER_TOL)
        if not bad.any():
            continue
        i, j = np.argwhere(bad)[0]
        e = np.flatnonzero(valid)[j]
        seen = bool(np.all(np.isfinite(sc.obstacles[k - 1][e])))
        speed = np.linalg.norm(segs[e] - sc.obstacles[k - 1][e], axis=-1).max() / dt
        accel = np.nan
        if k >= 2:
            accel = float(np.max(np.abs(q[k] - 2 * q[k - 1] + q[k - 2]) / dt**2 / amax))
        out.append({
            "scenario": idx, "method": method, "k": k, "link": int(i),
            "S": float(s_now[i, j]), "S_p": float(sp_now[i, j]),
            "closer": float(s_prev[i, j] - s_now[i, j]),
            "rate": [float(run.rate[k - 1]), float(run.rate[k])],
            "stop": [int(run.stop[k - 1]), int(run.stop[k])], "appeared": not seen,
            "human_speed": float(speed) if seen else None, "accel_fraction": accel,
            "flags": list(run.flags[k]),
        })  # fmt: skip
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("ssm_json", help="an evaluate --ssm run's ssm.json")
    ap.add_argument("--json", default=None, help="also write the samples to this file")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    with open(args.ssm_json, encoding="utf-8") as fh:
        doc = json.load(fh)
    jobs = [
        (r["scenario"], r["method"].split("+")[0], doc["seed"], doc["scenarios"],
         doc["samples"], doc["dt"])
        for r in doc["rows"] if r["towards_inside"] > 0
    ]  # fmt: skip
    rows: list[dict] = []
    with ProcessPoolExecutor(args.workers) as pool:
        for found in pool.map(describe, jobs):
            rows.extend(found)
    for r in rows:
        print(
            f"{r['scenario']:4d} {r['method']:5s} k {r['k']:3d} link {r['link']}"
            f" S {r['S']:.3f} S_p {r['S_p']:.3f} closer {r['closer']:.1e} m"
            f" rate {r['rate'][0]:.3f}->{r['rate'][1]:.3f} stop {r['stop']}"
            f" appeared {r['appeared']} person {r['human_speed']} m/s"
            f" accel {r['accel_fraction']:.3f} {r['flags']}"
        )
    first = sum(r["k"] == 1 for r in rows)
    print(f"{len(rows)} samples, {first} of them in the first cycle (k = 1)")
    if args.json:
        with open(args.json, "x", encoding="utf-8") as fh:  # never replaces a file
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
