"""Per-step cost of the jerk-limited hardware stage beside ssik's seeded IK (a script).

``python benchmarks/hardware_stage.py [--passes N]``: runs ``run(paper_experiment(),
"exact")`` once, then steps two :class:`~elbowroom.control.hardware.HardwareStage`
through its joint commands at the run's sample time (60 ms) and solves ssik's seeded
IK (``iiwa7_ik``, ``max_solutions=1``, seed the previous command) on the run's target
poses -- the three calls interleaved sample by sample so they share the machine's
load, each timed alone with ``perf_counter_ns``. The stages: as ``Avoider._execute``
drives it (``arrive_in_cycle=True``, :meth:`HardwareStage.follow_cubic`: target velocity
and acceleration of the cubic through the last four commands), and time-optimal
(``arrive_in_cycle=False``, target velocity the command's backward difference). Also:
the stage at 1 kHz on the linearly interpolated commands (the dynamic replay's use),
and the stage's fallbacks and the commands' limit use (finite differences) with and
without it.

Then (``--avoider-passes N``, default 3; 0 skips it) the stage inside ``Avoider.step``:
four avoiders on the paper experiment (``exact`` and ``paper``, ``hardware_stage`` on
and off) stepped sample by sample in one loop beside ssik's seeded IK (seeded with the
exact avoider's last command, as ``benchmarks/hardware_avoider.py``), each call timed
alone: ``Avoider.step`` per configuration, and with the stage on its parts
(``Avoider._execute``, which holds the stage, and ``AccelGuard.limit``, timed by
wrappers around them; Ruckig's ``update`` inside the stage timed by a proxy: the floor
the Python around it cannot go below).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks import machine_info


def _stats(ns: list[int]) -> str:
    us = np.asarray(ns) / 1e3
    return f"median {np.median(us):.2f} us, p99 {np.percentile(us, 99):.2f} us (n={len(us)})"


class _TimedRuckig:
    """Stands in for the stage's ``Ruckig``: its ``update``, timed."""

    def __init__(self, otg, spent: list) -> None:
        self._otg, self._spent = otg, spent

    def update(self, inp, out):
        t0 = time.perf_counter_ns()
        try:
            return self._otg.update(inp, out)
        finally:
            self._spent[2] += time.perf_counter_ns() - t0


def _timed(obj, name: str, spent: list, k: int) -> None:
    """Replace ``obj.name`` by a wrapper adding its time to ``spent[k]``."""
    fn = getattr(obj, name)

    def timed(*a, **kw):
        t0 = time.perf_counter_ns()
        try:
            return fn(*a, **kw)
        finally:
            spent[k] += time.perf_counter_ns() - t0

    setattr(obj, name, timed)


def avoider_loop(passes: int) -> dict:
    """``Avoider.step`` of the paper experiment with the stage on and off, beside ssik
    (module docstring). Returns per-step times in us: ``"ssik"`` and, per
    ``(method, stage)``, ``"step"``; with the stage also ``"execute"``, ``"accel"``,
    ``"ruckig"`` and ``"stage"`` (execute + accel)."""
    import ssik

    from elbowroom import Avoider, paper_experiment

    sc = paper_experiment()
    man = ssik.Manipulator.from_prebuilt("iiwa7_ik")
    keys = [("exact", True), ("exact", False), ("paper", True), ("paper", False)]
    out: dict = {"ssik": []}
    for k in keys:
        out[k] = {"step": [], "execute": [], "accel": [], "ruckig": []}
    for _ in range(passes):
        avs = {}
        for method, stage in keys:
            av = Avoider(sc.robot, sc.dt, sc.pole, sc.safety, method, preferred=sc.preferred,
                         config=sc.config, hardware_stage=stage)  # fmt: skip
            spent = [0, 0, 0]
            if stage:
                _timed(av, "_execute", spent, 0)
                _timed(av._accel, "limit", spent, 1)
                av._stage._otg = _TimedRuckig(av._stage._otg, spent)
            avs[method, stage] = av, spent
        last = None
        for i in range(sc.n_steps):
            for k, (av, spent) in avs.items():
                spent[:] = [0, 0, 0]
                t0 = time.perf_counter_ns()
                res = av.step(sc.poses[i], sc.obstacles[i])
                rec = out[k]
                rec["step"].append(time.perf_counter_ns() - t0)
                if k[1]:
                    rec["execute"].append(spent[0])
                    rec["accel"].append(spent[1])
                    rec["ruckig"].append(spent[2])
                if k == ("exact", True):
                    q = res.q
            seed = q if last is None else last
            t0 = time.perf_counter_ns()
            man.solve(sc.poses[i], max_solutions=1, q_seed=seed)
            out["ssik"].append(time.perf_counter_ns() - t0)
            last = q
    out["ssik"] = np.asarray(out["ssik"]) / 1e3
    for k in keys:
        rec = out[k]
        for name in list(rec):
            rec[name] = np.asarray(rec[name]) / 1e3
        if k[1]:
            rec["stage"] = rec["execute"] + rec["accel"]
    return out


def _us(x) -> str:
    return f"median {np.median(x):7.2f} us, p99 {np.percentile(x, 99):9.2f} us"


def _print_avoider(out: dict, passes: int) -> None:
    ik = float(np.median(out["ssik"]))
    print(f"Avoider.step on the paper experiment, {passes} passes, interleaved with ssik")
    print(f"  ssik seeded IK:             {_us(out['ssik'])}")
    for method in ("exact", "paper"):
        on, off = out[method, True], out[method, False]
        print(f"  {method} step, stage on:      {_us(on['step'])}")
        print(f"  {method} step, stage off:     {_us(off['step'])}")
        parts = ("execute", "_execute"), ("accel", "accel guard"), ("stage", "_execute + guard")
        for name, label in (*parts, ("ruckig", "Ruckig update")):
            x = on[name]
            print(f"    {label + ':':24s}{_us(x)}  ({np.median(x) / ik:.2f}x ssik's median)")
        diff = float(np.median(on["step"]) - np.median(off["step"]))
        label = "step on - off (medians):"
        print(f"    {label:24s}{diff:7.2f} us  ({diff / ik:.2f}x ssik's median)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--passes", type=int, default=5, help="passes over the run's 1000 samples")
    ap.add_argument("--avoider-passes", type=int, default=3,
                    help="passes of the Avoider.step loop (0: skip it)")  # fmt: skip
    args = ap.parse_args(argv)
    from elbowroom import Robot, paper_experiment, run
    from elbowroom.control.hardware import HardwareStage
    from elbowroom.control.limit_check import limit_excess
    from elbowroom.control.stage_result import StageFlag
    from elbowroom.validation.dynamic import PHYSICS_DT, _reference

    scenario = paper_experiment()
    record = run(scenario, "exact")
    robot = scenario.robot
    q, poses, dt = np.asarray(record.q), np.asarray(record.poses), scenario.dt
    qd = np.vstack([np.zeros((1, 7)), np.diff(q, axis=0) / dt])
    try:
        import ssik

        man = ssik.Manipulator.from_prebuilt("iiwa7_ik")
    except ImportError:
        man = None
    stage = HardwareStage(robot, dt)
    avoider_stage = HardwareStage(robot, dt, arrive_in_cycle=True)
    t_stage: list[int] = []
    t_av: list[int] = []
    t_ik: list[int] = []
    fallbacks = av_fallbacks = 0
    out = np.empty_like(q)
    for _ in range(args.passes):
        stage.reset(q[0])
        avoider_stage.reset(q[0])
        for i in range(len(q)):
            if man is not None:
                seed = q[i - 1] if i else q[0]
                t0 = time.perf_counter_ns()
                man.solve(poses[i], max_solutions=1, q_seed=seed)
                t_ik.append(time.perf_counter_ns() - t0)
            qi, vi = q[i], qd[i]
            t0 = time.perf_counter_ns()
            res = stage.step(qi, vi)
            t_stage.append(time.perf_counter_ns() - t0)
            fallbacks += bool(res.flags & StageFlag.FALLBACK)
            out[i] = res.q
            if i >= 3:
                q1, q2, q3 = q[i - 1], q[i - 2], q[i - 3]
                t0 = time.perf_counter_ns()
                _, ok = avoider_stage.follow_cubic(qi, q1, q2, q3)
                t_av.append(time.perf_counter_ns() - t0)
            else:
                ok = avoider_stage.step(qi, vi).ok
            av_fallbacks += not ok
    print(machine_info() if callable(machine_info) else "")
    print(f"paper experiment, exact method, {len(q)} samples at dt = {dt} s, {args.passes} passes")
    print(f"stage step as in Avoider:      {_stats(t_av)}; fallbacks {av_fallbacks}")
    print(f"stage step, time-optimal:      {_stats(t_stage)}; fallbacks {fallbacks}")
    if man is not None:
        print(f"ssik seeded IK, same loop:     {_stats(t_ik)}")
        print(
            "ratio of medians to ssik's: as in Avoider"
            f" {np.median(t_av) / np.median(t_ik):.2f}, time-optimal"
            f" {np.median(t_stage) / np.median(t_ik):.2f}"
        )
    raw, staged = limit_excess(q, dt, robot), limit_excess(out, dt, robot)
    for name, ex in (("commands", raw), ("stage output", staged)):
        print(
            f"{name}: peak speed/acc/jerk fraction of the limits"
            f" {ex.speed.max():.3f} / {ex.acceleration.max():.3f} / {ex.jerk.max():.3f}"
        )
    urdf = Robot.iiwa14()
    ref, ref_v = _reference(q, round(dt / PHYSICS_DT))
    fast = HardwareStage(urdf, PHYSICS_DT)
    fast.reset(np.clip(q[0], urdf.lower, urdf.upper))
    t_fast = []
    n_fast = min(len(ref), 12000)
    for i in range(n_fast):
        t0 = time.perf_counter_ns()
        fast.step(ref[i], ref_v[i])
        t_fast.append(time.perf_counter_ns() - t0)
    print(f"stage step at 1 kHz (interpolated commands, iiwa 14 limits): {_stats(t_fast)}")
    if args.avoider_passes > 0 and man is not None:
        _print_avoider(avoider_loop(args.avoider_passes), args.avoider_passes)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
