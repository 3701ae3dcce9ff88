"""Smoke test of the benchmark command in quick mode (no timing assertions).

Runs ``python -m benchmarks --quick --json ...`` in-process: every registered case
either runs (elbowroom's own always do) or reports why it was skipped (peers not
installed, modules not written yet); the JSON holds the machine description.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import benchmarks  # noqa: E402
from benchmarks import Bench, Context, Skip, run_case  # noqa: E402
from benchmarks.runner import main  # noqa: E402

#: Cases that must run wherever elbowroom is installed.
CORE = (
    "elbowroom Robot.ik, one pose",
    "elbowroom Robot.ik_q, one pose",
    "elbowroom Robot.ik_all, one pose (8 solutions)",
    "elbowroom Robot.ik, batch (per pose)",
    "elbowroom Robot.fk, batch (per pose)",
)


def test_quick_run_writes_json_and_a_table(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["--quick", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "case" in printed and "target:" in printed
    doc = json.loads(out.read_text())
    assert doc["quick"] is True
    machine = doc["machine"]
    for key in ("cpu", "logical_cores", "python", "versions", "env", "timer_overhead_s"):
        assert key in machine
    assert machine["versions"]["numpy"]
    assert "OPENBLAS_NUM_THREADS" in machine["env"]
    results = {r["name"]: r for r in doc["results"]}
    assert set(results) == set(benchmarks.CASES)
    for name in CORE:
        r = results[name]
        assert r["skipped"] is None, r["skipped"]
        assert r["calls_timed"] >= 1 and math.isfinite(r["median_s"]) and r["p99_s"] >= 0
    for name in CORE[:4]:
        assert results[name]["success_rate"] == 1.0
        assert results[name]["max_error"] <= 1e-12
    for r in doc["results"]:
        assert r["skipped"] is None or isinstance(r["skipped"], str)
    assert [t["case"] for t in doc["targets"]]


def test_only_filter_and_skips(capsys):
    assert main(["--quick", "--only", "Robot.ik_q"]) == 0
    printed = capsys.readouterr().out
    assert "Robot.ik_q" in printed and "pinocchio" not in printed


@pytest.mark.parametrize("error", [Skip("not here"), ImportError("no module"), AttributeError("x")])
def test_a_case_that_cannot_run_is_a_skip(error):
    def setup(ctx):
        raise error

    case = benchmarks.Case("probe", "ours", setup, 10, 2)
    res = run_case(case, Context(quick=True))
    assert res.skipped is not None and res.n_calls == 0
    assert res.as_dict()["median_s"] is None


def test_registered_case_is_timed_and_evaluated():
    calls = []

    @benchmarks.register("probe: append", repeat=7, quick_repeat=4)
    def _probe(ctx):
        return Bench(calls.append, [(1,), (2,)], 2, lambda: {"success_rate": 1.0}, warmup=1)

    try:
        res = run_case(benchmarks.CASES["probe: append"], Context(quick=True))
    finally:
        del benchmarks.CASES["probe: append"]
    assert res.n_calls == 4 and calls == [1, 1, 2, 1, 2]
    assert res.median_item == res.median / 2 and res.evaluation == {"success_rate": 1.0}


def test_reference_alternates_in_blocks_and_sets_the_ratio():
    """A case run with a reference calls it in blocks of REFERENCE_BLOCK after each block
    of its own calls; the row's ratio is then the reference's in-loop median over the
    case's median (not the reference's own row)."""
    from benchmarks import REFERENCE_BLOCK, Case, Result
    from benchmarks.runner import SSIK_SEEDED, _ratios

    log: list[str] = []
    case = Case(
        "probe", "ours", lambda ctx: Bench(lambda: log.append("c"), [()]), 2 * REFERENCE_BLOCK, 1
    )
    ref = Bench(lambda: log.append("r"), [()])
    res = run_case(case, Context(quick=False, seed=0), warmup=0, reference=ref)
    assert "".join(log) == ("c" * REFERENCE_BLOCK + "r" * REFERENCE_BLOCK) * 2
    assert res.n_calls == 2 * REFERENCE_BLOCK and math.isfinite(res.ref_median)
    assert res.as_dict()["ssik_seeded_in_loop_median_s"] == res.ref_median
    log.clear()  # fewer calls than a block: one block of the reference after them
    short = Case("short", "ours", lambda ctx: Bench(lambda: log.append("c"), [()]), 3, 1)
    assert math.isfinite(
        run_case(short, Context(quick=False, seed=0), warmup=0, reference=ref).ref_median
    )
    assert "".join(log) == "ccc" + "r" * REFERENCE_BLOCK
    res.median, res.ref_median = 2.0, 0.5
    own = Result(SSIK_SEEDED, "peer", median=1.0)
    assert _ratios([own, res])["probe"]["speedup_vs_ssik_seeded"] == 0.25
    res.ref_median = math.nan  # no reference in the loop: ssik's own row
    assert _ratios([own, res])["probe"]["speedup_vs_ssik_seeded"] == 0.5
