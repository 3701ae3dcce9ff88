"""Dynamic replay of the evaluation's worst scenario, with and without the stage (a script).

``python benchmarks/dynamic_worst.py [--scenarios N] [--seed S] [--index I] [--json PATH]``

1. **Choice.** Draws the first N scenarios of ``elbowroom evaluate --seed S``
   exactly as ``evaluate`` does (scenario i from ``scenario_seed(S).spawn(N)[i]``,
   :data:`~elbowroom.experiments.randomized.DEFAULT_SAMPLES` samples at
   :data:`~elbowroom.experiments.randomized.DEFAULT_DT`), runs the exact method as
   ``evaluate`` runs it (``preview=True``, ``hardware_stage=False``) and picks the
   scenario whose commands have the largest peak joint acceleration as a fraction of
   the limits (:func:`~elbowroom.control.limit_check.limit_excess`, finite differences at
   the sample time; ties: the lower index). ``--index`` skips the choice.
2. **Replay.** The chosen scenario on the URDF's robot (``scenario.replace(robot=
   Robot.iiwa14())``, as ``elbowroom validate --dynamic paper`` builds the paper's
   experiment: the replayed joints are then the run's own commands, not re-solved),
   its exact run without the Avoider's stage (as evaluated) and with it
   (``hardware_stage=True``), each replayed by
   :func:`~elbowroom.validation.dynamic.dynamic_replay` (PyBullet at 1 kHz) without
   and with the 1 kHz stage: four replays. Printed: the commands' peak acceleration
   and jerk fractions and their flange tracking of the task (the run's
   ``tracking_position``), then per replay the flange position error (achieved vs the
   interpolated commands) p99 and max, the 1 kHz stage's own lag (its output's flange
   vs the interpolated commands'), torque saturation, per-joint error p99 and max, and
   the end-to-end error: the achieved flange vs the task's (``scenario.poses``) at the
   tick where the reference reaches each sample's command (the replay's one sample of
   latency left out), so a lag of the Avoider's stage behind the task counts too.

``--paper`` replays the paper's experiment the same way (no choice, no preview).

Defaults: N = 100, S = 0 (the choice takes about a minute, each replay a few seconds,
one core). ``--json`` writes every number (atomically; an existing file is replaced
only with ``--force``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

#: Scenarios listed in the choice's table (the largest peak acceleration first).
TOP = 5
#: The Avoider's stage starts at rest while the task already moves: the end-to-end
#: error leaves out the first samples (as benchmarks/hardware_avoider.py does).
START_SAMPLES = 20


def choose(n: int, seed: int, progress=None) -> tuple[int, list[tuple[int, float, float]]]:
    """Index of the scenario with the largest peak joint acceleration fraction (module
    docstring, step 1) and the ``(index, acceleration, jerk)`` peak fractions of all."""
    from elbowroom import run
    from elbowroom.control.limit_check import limit_excess
    from elbowroom.experiments.randomized import (
        DEFAULT_DT,
        DEFAULT_SAMPLES,
        random_scenario,
        scenario_seed,
    )

    rows = []
    for i, child in enumerate(scenario_seed(seed).spawn(n)):
        sc = random_scenario(child, DEFAULT_SAMPLES, DEFAULT_DT)
        rec = run(sc, "exact", preview=True, hardware_stage=False)
        ex = limit_excess(rec.q, rec.dt, sc.robot)
        rows.append((i, float(ex.acceleration.max()), float(ex.jerk.max())))
        if progress is not None:
            progress(i + 1, n)
    best = max(rows, key=lambda r: (r[1], -r[0]))[0]
    return best, rows


def replay(index: int | None, n: int, seed: int, paper: bool = False) -> dict:
    """The four replays of scenario ``index`` (module docstring, step 2), JSON-ready;
    ``paper``: of the paper's experiment instead (``run`` without the preview, as
    benchmarks/hardware_avoider.py runs it)."""
    from elbowroom import run
    from elbowroom.control.limit_check import limit_excess
    from elbowroom.experiments.randomized import (
        DEFAULT_DT,
        DEFAULT_SAMPLES,
        random_scenario,
        scenario_seed,
    )
    from elbowroom.kinematics.robot import Robot
    from elbowroom.validation.dynamic import PHYSICS_DT, dynamic_replay

    if paper:
        from elbowroom import paper_experiment

        sc = paper_experiment()
        name = "the paper's experiment"
    else:
        sc = random_scenario(scenario_seed(seed).spawn(n)[index], DEFAULT_SAMPLES, DEFAULT_DT)
        name = f"scenario {index} of the first {n} (seed {seed})"
    sc = sc.replace(robot=Robot.iiwa14())
    robot = sc.robot
    out = {"scenario": {"name": name, "seed": seed, "index": index, "of": n,
                        "samples": sc.n_steps, "dt_s": sc.dt, "robot": robot.name,
                        "preview": not paper}}  # fmt: skip
    for hs in (False, True):
        rec = run(sc, "exact", preview=not paper, hardware_stage=hs)
        ex = limit_excess(rec.q, rec.dt, robot)
        tp = np.asarray(rec.tracking_position)
        res = {
            "commands_peak_fraction": {
                "acceleration": float(ex.acceleration.max()),
                "jerk": float(ex.jerk.max()),
                "acceleration_per_joint": ex.acceleration.round(6).tolist(),
            },
            "commands_task_tracking_m": {
                "p99": float(np.percentile(tp[START_SAMPLES:], 99)),
                "max": float(tp[START_SAMPLES:].max()),
            },
            "hardware_fallback_samples": len(rec.meta.get("hardware_fallback_samples", [])),
        }
        for key, use in (("without_stage", False), ("with_stage", True)):
            rep = dynamic_replay(rec.q, rec.dt, robot, stage=use)
            summ = rep.summary(robot)
            lag = np.linalg.norm(robot.fk(rep.setpoint)[:, :3, 3]
                                 - robot.fk(rep.reference)[:, :3, 3], axis=1)  # fmt: skip
            summ["stage_lag_flange_m"] = {
                "p99": float(np.percentile(lag, 99)),
                "max": float(lag.max()),
            }
            k = round(rec.dt / PHYSICS_DT)
            at = np.arange(len(rec.q)) * k + (k - 1)  # the reference equals q[n] there
            task = np.linalg.norm(
                robot.fk(rep.q[at])[:, :3, 3] - np.asarray(sc.poses)[:, :3, 3], axis=1
            )[START_SAMPLES:]
            summ["end_to_end_flange_m"] = {
                "p99": float(np.percentile(task, 99)),
                "max": float(task.max()),
            }
            res[key] = summ
        out[f"avoider_stage_{hs}"] = res
    return out


def _print(out: dict) -> None:
    s = out["scenario"]
    print(
        f"{s['name']} on {s['robot']}, {s['samples']} samples at {s['dt_s']} s, exact method"
        f" {'with' if s['preview'] else 'without'} the task preview"
    )
    for hs in (False, True):
        res = out[f"avoider_stage_{hs}"]
        c = res["commands_peak_fraction"]
        print(
            f"Avoider hardware_stage={hs}: commands' peak acceleration {c['acceleration']:.3f}"
            f" and jerk {c['jerk']:.3f} of the limits (per joint acc"
            f" {' '.join(f'{x:.2f}' for x in c['acceleration_per_joint'])});"
            f" fallbacks {res['hardware_fallback_samples']}; commands' flange vs the task"
            f" (after sample {START_SAMPLES}):"
            f" p99 {1e3 * res['commands_task_tracking_m']['p99']:.3f} mm,"
            f" max {1e3 * res['commands_task_tracking_m']['max']:.3f} mm"
        )
        for key in ("without_stage", "with_stage"):
            r = res[key]
            fp, je = r["flange_position_error_m"], r["joint_error_rad"]
            print(
                f"  1 kHz stage {key.split('_')[0]:7s}: flange p99 {1e3 * fp['p99']:7.3f} mm,"
                f" max {1e3 * fp['max']:7.3f} mm; torque saturated"
                f" {100 * r['torque_saturated_share']:5.2f} % of ticks; stage lag p99"
                f" {1e3 * r['stage_lag_flange_m']['p99']:7.3f} mm;"
                f" stage fallbacks {r['stage_fallback_ticks']}"
            )
            e2e = r["end_to_end_flange_m"]
            print(
                f"    end to end (achieved vs the task): p99 {1e3 * e2e['p99']:7.3f} mm,"
                f" max {1e3 * e2e['max']:7.3f} mm"
            )
            print("    joint error p99 mrad " + " ".join(f"{1e3 * x:7.3f}" for x in je["p99"]))
            print("    joint error max mrad " + " ".join(f"{1e3 * x:7.3f}" for x in je["max"]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, default=100, help="scenarios to choose from")
    ap.add_argument("--seed", type=int, default=0, help="evaluate's seed")
    ap.add_argument("--index", type=int, default=None, help="replay this scenario, no choice")
    ap.add_argument("--paper", action="store_true", help="replay the paper's experiment instead")
    ap.add_argument("--json", type=Path, default=None, help="write every number here")
    ap.add_argument("--force", action="store_true", help="replace an existing --json file")
    args = ap.parse_args(argv)
    if args.scenarios < 1:
        ap.error("--scenarios: expected at least 1")
    if args.index is not None and not 0 <= args.index < args.scenarios:
        ap.error(f"--index: expected 0 <= index < --scenarios ({args.scenarios})")
    if args.json is not None and args.json.exists() and not args.force:
        ap.error(f"--json: {args.json} exists; pass --force to replace it")
    rows = None
    index = args.index
    if index is None and not args.paper:
        index, rows = choose(args.scenarios, args.seed)
        print(f"peak joint acceleration of the exact commands as a fraction of the limits,"
              f" the {TOP} largest of {args.scenarios} scenarios (seed {args.seed}):")  # fmt: skip
        for i, acc, jerk in sorted(rows, key=lambda r: (-r[1], r[0]))[:TOP]:
            print(f"  scenario {i:4d}: acceleration {acc:.3f}, jerk {jerk:.3f}")
    out = replay(index, args.scenarios, args.seed, paper=args.paper)
    if rows is not None:
        out["choice"] = [{"index": i, "acceleration": a, "jerk": j} for i, a, j in rows]
    _print(out)
    if args.json is not None:
        from elbowroom.validation.dynamic import write_json

        write_json(out, args.json)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
