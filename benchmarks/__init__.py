"""Benchmarks of elbowroom and its peers, run side by side: ``python -m benchmarks``.

A benchmark *case* is a function registered with :func:`register`. It receives a
:class:`Context` (quick mode, seeded RNG) and returns a :class:`Bench`: the call to
time, its argument tuples (cycled), the number of IK solves (items) per call and an
optional ``evaluate()`` that reports success rate and accuracy outside the timed
loop. A case that cannot run here (peer not installed, an API not written yet)
raises :class:`Skip` (or ImportError / AttributeError, which count as skips).

Adding a case::

    from benchmarks import Bench, register

    @register("my case", group="ours")
    def _my_case(ctx):
        return Bench(fn=my_function, args=[(1.0,)], items=1)

Timing protocol (:func:`run_case`): ``warmup`` untimed calls, then ``repeat``
calls each timed alone with :func:`time.perf_counter_ns` (its own overhead,
tens of ns, is reported in the machine description), stopped early after
``max_seconds``. Median and 99th percentile are per call; ``per item`` divides
by the items per call (batch cases).
"""

from __future__ import annotations

import math
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "CASES",
    "Bench",
    "Case",
    "Context",
    "Result",
    "Skip",
    "machine_info",
    "register",
    "run_case",
]


class Skip(Exception):
    """Raised by a case that cannot run here; the message says why."""


@dataclass
class Context:
    """What a case gets: quick mode (tiny sizes) and a seeded RNG."""

    quick: bool = False
    seed: int = 0
    rng: np.random.Generator = field(init=False)

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.seed)

    def n(self, full: int, quick: int) -> int:
        """A size: ``full`` normally, ``quick`` in quick mode."""
        return quick if self.quick else full


@dataclass
class Bench:
    """One thing to time.

    Attributes
    ----------
    fn : callable
        The timed call, ``fn(*args[i % len(args)])``.
    args : sequence of tuples
        Argument tuples, cycled (several poses, so no single input is special).
    items : int
        IK solves (or poses) per call; per-item times divide by it.
    evaluate : callable, optional
        Untimed, returns a dict with ``success_rate`` (0..1) and ``max_error``
        / ``median_error`` (pose error, max |T - T_target| entrywise; m and
        dimensionless rotation entries), plus anything else worth reporting.
    repeat, warmup : int, optional
        Timed and untimed calls (defaults from the runner).
    note : str
        Shown in the table and JSON (the setup, the tolerance used).
    """

    fn: Callable
    args: Sequence[tuple] = ((),)
    items: int = 1
    evaluate: Callable[[], dict] | None = None
    repeat: int | None = None
    warmup: int | None = None
    note: str = ""


@dataclass(frozen=True)
class Case:
    name: str
    group: str
    setup: Callable[[Context], Bench]
    repeat: int
    quick_repeat: int


#: The registry, in registration order: name -> Case.
CASES: dict[str, Case] = {}


def register(name: str, *, group: str = "ours", repeat: int = 2000, quick_repeat: int = 3):
    """Decorator adding a case ``setup(ctx) -> Bench`` to :data:`CASES`.

    ``group`` is ``"ours"`` or ``"peer"``; ``repeat`` the timed calls in a full run.
    """

    def deco(setup: Callable[[Context], Bench]) -> Callable[[Context], Bench]:
        CASES[name] = Case(name, group, setup, repeat, quick_repeat)
        return setup

    return deco


@dataclass
class Result:
    """Timings (seconds) and evaluation of one case, or why it was skipped."""

    name: str
    group: str
    items: int = 1
    n_calls: int = 0
    median: float = math.nan
    p99: float = math.nan
    mean: float = math.nan
    min: float = math.nan
    note: str = ""
    skipped: str | None = None
    evaluation: dict = field(default_factory=dict)
    #: Median (s) of the reference call (ssik's seeded IK) timed in blocks alternating
    #: with this case's (:func:`run_case`'s ``reference``), or NaN without one.
    ref_median: float = math.nan

    @property
    def median_item(self) -> float:
        return self.median / self.items

    @property
    def p99_item(self) -> float:
        return self.p99 / self.items

    def as_dict(self) -> dict:
        return {
            "name": self.name,
            "group": self.group,
            "skipped": self.skipped,
            "items_per_call": self.items,
            "calls_timed": self.n_calls,
            "median_s": _num(self.median),
            "p99_s": _num(self.p99),
            "mean_s": _num(self.mean),
            "min_s": _num(self.min),
            "median_per_item_s": _num(self.median_item),
            "p99_per_item_s": _num(self.p99_item),
            "note": self.note,
            "ssik_seeded_in_loop_median_s": _num(self.ref_median),
            **{k: _num(v) if isinstance(v, float) else v for k, v in self.evaluation.items()},
        }


def _num(x: float) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


#: Calls per block when a case alternates with the reference (:func:`run_case`).
REFERENCE_BLOCK = 32


def run_case(
    case: Case,
    ctx: Context,
    *,
    max_seconds: float = 3.0,
    warmup: int | None = None,
    reference: Bench | None = None,
) -> Result:
    """Set up, warm up, time and evaluate one case (never raises for a skip).

    With a ``reference`` (ssik's seeded IK), blocks of REFERENCE_BLOCK timed calls of
    the case alternate with blocks of the reference's calls, and the reference's median
    is kept (``Result.ref_median``): the ratio of the two is then measured at the same
    moments, which a machine whose speed drifts between cases (this 2-core machine: up
    to 1.5x within one run) does not bias."""
    res = Result(case.name, case.group)
    try:
        bench = case.setup(ctx)
    except (Skip, ImportError, AttributeError) as exc:
        res.skipped = f"{type(exc).__name__}: {exc}" if not isinstance(exc, Skip) else str(exc)
        return res
    res.items = bench.items
    res.note = bench.note
    repeat = bench.repeat or (case.quick_repeat if ctx.quick else case.repeat)
    n_warm = warmup if warmup is not None else (bench.warmup or (1 if ctx.quick else 20))
    args = list(bench.args)
    fn = bench.fn
    k = len(args)
    for i in range(n_warm):
        fn(*args[i % k])
    clock = time.perf_counter_ns
    times = np.empty(repeat)
    ref_times: list[int] = []
    deadline = time.perf_counter() + max_seconds
    n = 0
    for i in range(repeat):
        a = args[i % k]
        t0 = clock()
        fn(*a)
        times[i] = clock() - t0
        n += 1
        if reference is not None and i % REFERENCE_BLOCK == REFERENCE_BLOCK - 1:
            _reference_block(reference, ref_times)
        if not ctx.quick and (i & 63) == 63 and time.perf_counter() > deadline and n >= 30:
            break
    if reference is not None and not ref_times:  # fewer calls than a block: one after
        _reference_block(reference, ref_times)
    if ref_times:
        res.ref_median = float(np.median(ref_times)) * 1e-9
    t = times[:n] * 1e-9
    res.n_calls = n
    res.median = float(np.median(t))
    res.p99 = float(np.percentile(t, 99))
    res.mean = float(np.mean(t))
    res.min = float(np.min(t))
    if bench.evaluate is not None:
        res.evaluation = dict(bench.evaluate())
    return res


def _reference_block(reference: Bench, times: list[int]) -> None:
    """REFERENCE_BLOCK timed calls of ``reference`` (its arguments cycled on from where
    ``times`` left them), appended to ``times`` (ns)."""
    fn, args, clock = reference.fn, reference.args, time.perf_counter_ns
    for j in range(REFERENCE_BLOCK):
        a = args[(len(times) + j) % len(args)]
        t0 = clock()
        fn(*a)
        times.append(clock() - t0)


def timed(fn, args, repeat: int, warm: int = 200) -> tuple[float, float]:
    """Median and p99 in microseconds of ``repeat`` calls ``fn(*args[i % len(args)])``,
    after ``warm`` untimed calls (for the stand-alone timing scripts)."""
    for a in args[: min(len(args), warm)]:
        fn(*a)
    clock = time.perf_counter_ns
    t = np.empty(repeat)
    for i in range(repeat):
        a = args[i % len(args)]
        t0 = clock()
        fn(*a)
        t[i] = clock() - t0
    return float(np.median(t) * 1e-3), float(np.percentile(t, 99) * 1e-3)


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _timer_overhead() -> float:
    clock = time.perf_counter_ns
    d = np.empty(2000)
    for i in range(d.size):
        t0 = clock()
        d[i] = clock() - t0
    return float(np.median(d)) * 1e-9


def machine_info() -> dict:
    """CPU, cores, OS, Python and library versions, BLAS/thread environment."""
    from importlib import metadata

    versions = {}
    for dist in (
        "elbowroom", "numpy", "scipy", "numba", "ssik", "roboticstoolbox-python",
        "pin", "pybullet", "rich",
    ):  # fmt: skip
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            versions[dist] = None
    env = {
        k: os.environ.get(k)
        for k in (
            "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
            "NUMBA_NUM_THREADS", "OPENBLAS_CORETYPE",
        )
    }  # fmt: skip
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        affinity = None
    return {
        "cpu": _cpu_model(),
        "logical_cores": os.cpu_count(),
        "usable_cores": affinity,
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "implementation": platform.python_implementation(),
        "versions": versions,
        "env": env,
        "timer_overhead_s": _timer_overhead(),
    }
