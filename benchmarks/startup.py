"""Issue 15's rows: construction (cold and warm numba cache), the first step, numba vs
the numpy fallback, and the exact step vs the number of obstacle segments.

Cold and warm construction run in a fresh process each (a cold one with an empty
``NUMBA_CACHE_DIR``): the timed call is the whole subprocess, and the process itself
reports ``Avoider(...)``'s time and its first and later steps (shown in ``note`` and
the JSON ``evaluation``). The cold case compiles everything (minutes on a loaded
2-core machine): it runs once, and not at all with ``--quick``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from . import Bench, Context, Skip, register

#: Steps the subprocess times after the first one (its median and p99).
LATER_STEPS = 300

_CHILD = r"""
import json, sys, time
import numpy as np
t0 = time.perf_counter()
from elbowroom.control.avoider import Avoider
from elbowroom.experiments.scenarios import paper_experiment
sc = paper_experiment()
t1 = time.perf_counter()
av = Avoider(sc.robot, sc.dt, sc.pole, sc.safety, sys.argv[1], preferred=sc.preferred,
             config=sc.config)
t2 = time.perf_counter()
steps = []
for i in range(int(sys.argv[2]) + 1):
    s = time.perf_counter()
    av.step(sc.poses[i], sc.obstacles[i])
    steps.append(time.perf_counter() - s)
later = np.array(steps[1:])
print(json.dumps({"import_s": t1 - t0, "construct_s": t2 - t1, "first_step_s": steps[0],
                  "later_median_s": float(np.median(later)),
                  "later_p99_s": float(np.percentile(later, 99))}))
"""


def _child(method: str, cache_dir: str | None) -> dict:
    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root / "src"), str(root)])}
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, method, str(LATER_STEPS)], capture_output=True,
        text=True, check=True, timeout=1800, env=env,
    )  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def _startup_case(method: str, cold: bool) -> Bench:
    reports: list[dict] = []

    def call():
        if cold:
            with tempfile.TemporaryDirectory(prefix="elbowroom-numba-") as d:
                reports.append(_child(method, d))
        else:
            reports.append(_child(method, None))

    def evaluate():
        keys = reports[0].keys()
        return {k: float(np.median([r[k] for r in reports])) for k in keys}

    kind = "empty NUMBA_CACHE_DIR" if cold else "numba's cache filled"
    note = (f"fresh process, {kind}: the call is the whole process; evaluation has "
            "construct_s, first_step_s, later_median_s / later_p99_s")  # fmt: skip
    return Bench(call, [()], 1, evaluate, warmup=0 if cold else 1, note=note)


@register("elbowroom new process, Avoider exact, cold cache", repeat=1, quick_repeat=1)
def _cold_exact(ctx: Context) -> Bench:
    if ctx.quick:
        raise Skip("compiles every kernel (minutes); not with --quick")
    return _startup_case("exact", cold=True)


@register("elbowroom new process, Avoider exact, warm cache", repeat=5, quick_repeat=1)
def _warm_exact(ctx: Context) -> Bench:
    return _startup_case("exact", cold=False)


@register("elbowroom new process, Avoider paper, warm cache", repeat=5, quick_repeat=1)
def _warm_paper(ctx: Context) -> Bench:
    return _startup_case("paper", cold=False)


_FLOOR_MODULE = """
import time
t0 = time.perf_counter()
import numba
t1 = time.perf_counter()

@numba.njit(cache=True)
def one(x):
    return x + 1.0

one(1.0)
t2 = time.perf_counter()
print('{"import_s": %r, "construct_s": %r}' % (t1 - t0, t2 - t0))
"""


@register("numba's floor: new process, import numba + one cached trivial kernel", repeat=5,
          quick_repeat=1)  # fmt: skip
def _numba_floor(ctx: Context) -> Bench:
    """What any numba-compiled library pays in a fresh process before its first kernel
    runs: ``import numba`` and numba's target set-up on the first cached function (a
    one-line kernel from a warm cache). Its ``construct_s`` is the bound below the
    warm-cache construction rows above."""
    tmp = tempfile.mkdtemp(prefix="elbowroom-floor-")
    mod = Path(tmp) / "floor_kernel.py"
    mod.write_text(_FLOOR_MODULE)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp) / "cache")}
    reports: list[dict] = []

    def call():
        out = subprocess.run([sys.executable, str(mod)], capture_output=True, text=True,
                             check=True, timeout=600, env=env)  # fmt: skip
        reports.append(json.loads(out.stdout.strip().splitlines()[-1]))

    def evaluate():
        return {k: float(np.median([r[k] for r in reports[1:] or reports])) for k in reports[0]}

    note = "fresh process, numba's cache filled by the warm-up run: import + first call"
    return Bench(call, [()], 1, evaluate, warmup=1, note=note)


# --------------------------------------------------------------------------- fallback


def _without_numba(fn):
    """``fn`` run with every kernel module reported missing (the numpy fallback)."""
    import elbowroom._kernels as kernels

    names = ("fastik", "fastgeom_numba", "fastarcs", "fastdp", "fastinputs")

    def call(*args):
        saved = {n: kernels._LOADED.get(n) for n in names}
        for n in names:
            kernels._LOADED[n] = (None, ImportError("benchmark: the numpy fallback"))
        try:
            return fn(*args)
        finally:
            for n, v in saved.items():
                if v is None:
                    kernels._LOADED.pop(n, None)
                else:
                    kernels._LOADED[n] = v

    return call


def _paper_scene_step(method: str, fallback: bool) -> Bench:
    import warnings

    from elbowroom._kernels import FallbackWarning
    from elbowroom.control.avoider import Avoider
    from elbowroom.experiments.scenarios import paper_experiment

    sc = paper_experiment()

    def build():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FallbackWarning)
            return Avoider(sc.robot, sc.dt, sc.pole, sc.safety, method, preferred=sc.preferred,
                           config=sc.config)  # fmt: skip

    if fallback:
        from elbowroom._kernels import fastgeom

        av = _without_numba(build)()
        fastgeom._build.cache_clear()
        fn = _without_numba(av.step)
    else:
        av = build()
        fn = av.step
    args = [(sc.poses[i], sc.obstacles[i]) for i in range(sc.n_steps)]
    what = "numpy fallback (no kernel)" if fallback else "numba"
    return Bench(fn, args, 1, note=f"paper scene, 4 segments, {method}, {what}")


@register("elbowroom Avoider.step, paper, numpy fallback", repeat=2000)
def _paper_fallback(ctx: Context) -> Bench:
    return _paper_scene_step("paper", True)


@register("elbowroom Avoider.step, exact, numpy fallback", repeat=200)
def _exact_fallback(ctx: Context) -> Bench:
    return _paper_scene_step("exact", True)


# --------------------------------------------------------------------------- segments

#: Segment counts of the scaling rows.
SEGMENTS = (1, 4, 16, 32, 64, 100)
#: Segment counts also measured without the hardware stage (the exact step's own sets
#: and fallbacks, without the stage's planning and foresight, issue 15).
SEGMENTS_NO_STAGE = (32, 64)


def _exact_segments(
    ctx: Context, k: int, preview: bool, stage: bool = True, reach: tuple = (0.05, 0.4)
) -> Bench:
    """The exact step on the paper's task with the paper's 4 arm segments plus random
    segments near the arm (seeded; shifted ``reach`` m), K in total; with the task's
    preview or without; with the hardware stage (the default) or without (``stage``:
    the feasible sets and their fallbacks without the stage's planning and foresight)."""
    from elbowroom.control.avoider import Avoider
    from elbowroom.experiments.scenarios import paper_experiment

    sc = paper_experiment()
    rng = np.random.default_rng(1000 + k)
    n = sc.n_steps
    base = sc.obstacles[:, : min(k, 4)]
    extra = max(0, k - 4)
    if extra:
        # Copies of the paper's moving arm segments, shifted 0.05-0.4 m: a crowd
        # around the same arm, moving with it.
        src = rng.integers(0, 4, size=extra)
        shift = rng.normal(size=(extra, 3))
        shift *= rng.uniform(*reach, (extra, 1)) / np.linalg.norm(shift, axis=1, keepdims=True)
        crowd = sc.obstacles[:, src] + shift[None, :, None, :]
        obst = np.concatenate([base, crowd], axis=1)
    else:
        obst = base
    av = Avoider(sc.robot, sc.dt, sc.pole, sc.safety, "exact", preferred=sc.preferred,
                 config=sc.config, hardware_stage=stage)  # fmt: skip
    horizon = 30
    args = [
        (sc.poses[i], np.ascontiguousarray(obst[i]), None,
         sc.poses[i + 1 : i + 1 + horizon] if preview and i + 1 < n else None)
        for i in range(n)
    ]  # fmt: skip

    def step(pose, segs, t, pv):
        return av.step(pose, segs, t, preview=pv)

    note = f"paper task, K={k}, preview {'on' if preview else 'off'}"
    if reach != (0.05, 0.4):
        note += f", {extra} segments {reach[0]}-{reach[1]} m away"
    return Bench(step, args, 1, note=note + ("" if stage else ", hardware_stage=False"))


def _register_segments():
    for k in SEGMENTS:
        for preview in (False, True):
            name = f"elbowroom Avoider.step, exact, K={k}, preview {'on' if preview else 'off'}"

            def setup(ctx, k=k, preview=preview):
                return _exact_segments(ctx, k, preview)

            register(name, repeat=1000 if k <= 32 else 300)(setup)
    for k in SEGMENTS_NO_STAGE:
        name = f"elbowroom Avoider.step, exact, K={k}, preview off, no hardware stage"

        def setup(ctx, k=k):
            return _exact_segments(ctx, k, False, stage=False)

        register(name, repeat=1000 if k <= 32 else 300)(setup)
    # A person's far parts (head, torso, legs; another robot): fastarcs' screen skips them.
    name = "elbowroom Avoider.step, exact, K=32 (28 far), preview off, no hardware stage"

    def far(ctx):
        return _exact_segments(ctx, 32, False, stage=False, reach=(0.6, 1.2))

    register(name, repeat=1000)(far)


_register_segments()
