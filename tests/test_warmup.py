"""No compilation in the loop: after construction no step compiles a kernel.

Counted, not timed: the number of compiled signatures of every kernel before and
after a run must be equal (a new signature is a compilation, or a cache load, inside
the loop).
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import elbowroom._kernels as kernels
from elbowroom.control.avoider import Avoider
from elbowroom.experiments.scenarios import paper_experiment

HAVE_NUMBA = importlib.util.find_spec("numba") is not None
needs_numba = pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
KERNEL_MODULES = (
    "fastik", "fastgeom_numba", "fastarcs", "fastarcs_sets", "fastarcs_joints", "fastarcs_bounds",
    "fastarcs_refine", "fastdp", "fastinputs",
)  # fmt: skip
#: Steps of the paper experiment run after construction (its obstacles approach the
#: elbow and leave again in the first 400 samples).
N_STEPS = 400


def _signatures() -> dict[str, int]:
    out = {}
    for name in KERNEL_MODULES:
        mod = sys.modules.get(f"elbowroom._kernels.{name}")
        for key, value in vars(mod or {}).items() if mod else ():
            if hasattr(value, "signatures") and hasattr(value, "py_func"):
                out[f"{name}.{key}"] = len(value.signatures)
    return out


def _avoider(sc, method, **kw):
    return Avoider(sc.robot, sc.dt, sc.pole, sc.safety, method, preferred=sc.preferred,
                   config=sc.config, **kw)  # fmt: skip


def _run(av, sc, n=N_STEPS, preview=True):
    out = []
    for i in range(n):
        pv = sc.poses[i + 1 : i + 30] if preview else None
        out.append(av.step(sc.poses[i], sc.obstacles[i], preview=pv))
    return out


_SCRIPT = """
import sys
from elbowroom.control.avoider import Avoider
from elbowroom.experiments.randomized import random_scenario
from elbowroom.experiments.scenarios import paper_experiment
from tests.test_warmup import _avoider, _run, _signatures

method, scene, control = sys.argv[1], sys.argv[2], sys.argv[3] == "control"
if control:  # the control: without the warm-up the loop compiles
    Avoider.warmup = lambda self: 0.0
sc = paper_experiment(n_samples=400) if scene == "paper" else random_scenario(3)
av = _avoider(sc, method)
before = _signatures()
flags = sorted({f for r in _run(av, sc, n=min(400, sc.n_steps)) for f in r.flags})
after = _signatures()
print(sum(after.values()) - sum(before.values()), " ".join(flags))
"""


def _new_compilations(method, scene, control=False):
    """Kernel signatures added by a run after construction, in a fresh process."""
    root = str(Path(__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(root) / "src"), root])}
    out = subprocess.run(
        [sys.executable, "-c", _SCRIPT, method, scene, "control" if control else "warm"],
        capture_output=True, text=True, check=True, timeout=600, env=env,
    )  # fmt: skip
    count, *flags = out.stdout.split()
    return int(count), set(flags)


@needs_numba
@pytest.mark.parametrize(("method", "scene"), [("exact", "paper"), ("paper", "paper"),
                                               ("exact", "random")])  # fmt: skip
def test_no_kernel_compiles_after_construction(method, scene):
    count, _ = _new_compilations(method, scene)
    assert count == 0


@needs_numba
def test_without_the_warmup_the_loop_would_compile():
    count, flags = _new_compilations("exact", "random", control=True)
    assert count > 0
    assert "escaping" in flags, flags


def test_warmup_leaves_the_avoider_untouched():
    sc = paper_experiment(n_samples=120)
    plain = _run(_avoider(sc, "exact"), sc, n=120)
    av = _avoider(sc, "exact")
    warmed = []
    for i in range(120):
        if i == 60:
            assert av.warmup() > 0.0
        warmed.append(av.step(sc.poses[i], sc.obstacles[i], preview=sc.poses[i + 1 : i + 30]))
    for a, b in zip(plain, warmed, strict=True):
        assert np.array_equal(a.q, b.q) and a.alpha_f == b.alpha_f and a.flags == b.flags


@needs_numba
def test_configure_to_another_method_warms_it_up():
    sc = paper_experiment(n_samples=200)
    av = _avoider(sc, "none")
    av.configure(method="exact")
    before = _signatures()
    _run(av, sc, n=200)
    assert _signatures() == before


def test_numpy_fallback_warns_once(monkeypatch):
    from elbowroom._kernels import fastgeom

    monkeypatch.setitem(kernels._LOADED, "fastgeom_numba", (None, ImportError("no numba")))
    monkeypatch.setattr(kernels, "_WARNED", set())
    fastgeom._build.cache_clear()
    sc = paper_experiment(n_samples=20)
    try:
        with pytest.warns(kernels.FallbackWarning, match=r"^Avoider.step: numba cannot be"):
            av = _avoider(sc, "paper")
        assert av._fast.name == "numpy"
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            _avoider(sc, "paper")  # once only
    finally:
        fastgeom._build.cache_clear()


@needs_numba
def test_cli_warmup(capsys):
    from elbowroom.cli import EXIT_OK, main

    assert main(["warmup", "--method", "paper"]) == EXIT_OK
    out = capsys.readouterr().out
    assert out.startswith("elbowroom warmup: numba cache ") and "  paper: " in out


def test_cli_warmup_without_numba(monkeypatch, capsys):
    from elbowroom.cli import EXIT_USER_ERROR, main

    monkeypatch.setattr(kernels, "numba_available", lambda: False)
    assert main(["warmup", "--quiet"]) == EXIT_USER_ERROR
    assert "numba is not installed; nothing to compile" in capsys.readouterr().err


@needs_numba
def test_warmup_scores_the_foresights_candidates(monkeypatch):
    """The synthetic run's steady part reaches the foresight's candidate scoring (the
    interpreter has run that path before the first step), in every pass."""
    import elbowroom.control.foresight as fs
    from elbowroom.control import warmup

    kern = fs._foresee_kernel()
    sizes: list[int] = []

    def counted(*args):
        sizes.append(len(args[4]))
        return kern(*args)

    monkeypatch.setattr(fs, "_foresee_kernel", lambda: counted)
    sc = paper_experiment(n_samples=10)
    av = _avoider(sc, "exact")
    sizes.clear()
    av.warmup()
    assert warmup.WARMUP_PASSES >= 2
    assert sum(n > 1 for n in sizes) >= warmup.WARMUP_PASSES, sizes
