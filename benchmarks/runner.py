"""Command line: run the registered cases, print a table, write JSON."""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
import time
from pathlib import Path

from . import CASES, Context, Result, machine_info, run_case
from . import cases as _cases  # noqa: F401 - registers elbowroom's cases
from . import peers as _peers  # noqa: F401 - registers the peers
from . import startup as _startup  # noqa: F401 - registers issue 15's rows

#: The case every ratio is taken against (ssik's seeded single-solution call), and
#: the one standing for "our single IK".
SSIK_SEEDED = "ssik seeded, max_solutions=1"
OURS_SINGLE = "elbowroom Robot.ik_q, one pose"
#: Issue 5's targets: (case, minimum speed-up per item over ssik seeded).
TARGETS = (
    ("elbowroom Robot.ik_q, one pose", 3.0),
    ("elbowroom Robot.ik, one pose", 3.0),
    ("elbowroom Robot.ik, batch (per pose)", 20.0),
)


def _fmt_time(t: float) -> str:
    if t is None or not math.isfinite(t):
        return "-"
    if t < 1e-6:
        return f"{t * 1e9:.0f} ns"
    if t < 1e-3:
        return f"{t * 1e6:.2f} us"
    if t < 1.0:
        return f"{t * 1e3:.2f} ms"
    return f"{t:.2f} s"


def _ratios(results: list[Result]) -> dict[str, dict]:
    by = {r.name: r for r in results if r.skipped is None}
    ssik = by.get(SSIK_SEEDED)
    ours = by.get(OURS_SINGLE)
    out = {}
    for r in results:
        d = {}
        if r.skipped is None:
            if math.isfinite(r.ref_median):  # ssik timed in blocks alternating with r's
                d["speedup_vs_ssik_seeded"] = r.ref_median / r.median_item
            elif ssik is not None:
                d["speedup_vs_ssik_seeded"] = ssik.median_item / r.median_item
            if ours is not None and r.group == "peer":
                d["time_vs_ours_single"] = r.median_item / ours.median_item
        out[r.name] = d
    return out


def _rows(results: list[Result], ratios: dict[str, dict]) -> list[list[str]]:
    rows = []
    for r in results:
        if r.skipped is not None:
            rows.append([r.name, r.group, "skipped", "", "", "", "", "", "", r.skipped])
            continue
        ev = r.evaluation
        rat = ratios[r.name]
        sr = ev.get("success_rate")
        rows.append([
            r.name, r.group, _fmt_time(r.median), _fmt_time(r.p99),
            _fmt_time(r.median_item) if r.items > 1 else "",
            "-" if sr is None else f"{100 * sr:.0f} / {100 * ev['success_rate_loose']:.0f} %",
            "-" if ev.get("max_error") is None else f"{ev['max_error']:.1e}",
            f"{rat['speedup_vs_ssik_seeded']:.2f}x" if "speedup_vs_ssik_seeded" in rat else "-",
            f"{rat['time_vs_ours_single']:.1f}x" if "time_vs_ours_single" in rat else "",
            r.note,
        ])  # fmt: skip
    return rows


HEADER = [
    "case", "group", "median/call", "p99/call", "median/item", "success 1e-9/1e-6",
    "max pose err",
    "ssik/this", "this/ours", "note",
]  # fmt: skip


def print_report(machine: dict, results: list[Result], ratios: dict, targets: list) -> None:
    rows = _rows(results, ratios)
    title = (
        f"{machine['cpu']}, {machine['usable_cores']} cores, Python {machine['python']}, "
        f"numpy {machine['versions']['numpy']}, OPENBLAS_NUM_THREADS="
        f"{machine['env']['OPENBLAS_NUM_THREADS']}"
    )
    try:
        from rich.console import Console
        from rich.table import Table
    except ImportError:
        print(title)
        widths = [max(len(str(x)) for x in col) for col in zip(HEADER, *rows, strict=True)]
        for row in [HEADER, *rows]:
            print("  ".join(str(x).ljust(w) for x, w in zip(row, widths, strict=True)))
    else:
        table = Table(title=title)
        for h in HEADER:
            table.add_column(h, justify="left" if h in ("case", "group", "note") else "right")
        for row in rows:
            table.add_row(*row)
        Console(width=200).print(table)
    for r in results:  # the fresh-process rows (benchmarks/startup.py): what the process saw
        ev = r.evaluation if r.skipped is None else {}
        if "construct_s" in ev and "first_step_s" not in ev:
            print(f"startup: {r.name}: {ev['construct_s']:.2f} s (import {ev['import_s']:.2f} s)")
        elif "construct_s" in ev:
            first, med, p99 = ev["first_step_s"], ev["later_median_s"], ev["later_p99_s"]
            print(f"startup: {r.name}: construction {ev['construct_s']:.2f} s, first step "
                  f"{_fmt_time(first)}, later steps median {_fmt_time(med)} / p99 "
                  f"{_fmt_time(p99)}")  # fmt: skip
    for name, need, got, ok in targets:
        state = "met" if ok else ("MISSED" if got is not None else "not measured")
        val = "-" if got is None else f"{got:.2f}x"
        print(f"target: {name} >= {need:g}x faster than ssik seeded: {val} ({state})")


def _targets(ratios: dict) -> list:
    out = []
    for name, need in TARGETS:
        got = ratios.get(name, {}).get("speedup_vs_ssik_seeded")
        out.append((name, need, got, got is not None and got >= need))
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the benchmarks; returns the process exit code (0)."""
    ap = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__)
    ap.add_argument("--quick", action="store_true", help="tiny sizes and repetitions (CI smoke)")
    ap.add_argument("--json", metavar="PATH", help="write the results as JSON")
    ap.add_argument("--only", metavar="TEXT", action="append",
                    help="run the cases whose name contains TEXT (repeatable)")  # fmt: skip
    ap.add_argument("--max-seconds", type=float, default=3.0,
                    help="time budget per case for the timed loop (default 3)")  # fmt: skip
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-interleave", dest="interleave", action="store_false",
                    help="time every case alone; the ratios then use ssik's own row "
                         "(default: ssik's seeded IK alternates with each case)")  # fmt: skip
    args = ap.parse_args(argv)
    ctx = Context(quick=args.quick, seed=args.seed)
    selected = [c for c in CASES.values() if not args.only or any(t in c.name for t in args.only)]
    machine = machine_info()
    t0 = time.perf_counter()
    reference = _reference(ctx) if args.interleave else None
    results = [
        run_case(c, Context(quick=ctx.quick, seed=ctx.seed), max_seconds=args.max_seconds,
                 reference=None if c.name == SSIK_SEEDED else reference)
        for c in selected
    ]  # fmt: skip
    ratios = _ratios(results)
    targets = _targets(ratios)
    print_report(machine, results, ratios, targets)
    if args.json:
        doc = {
            "command": "python -m benchmarks" + (" --quick" if args.quick else ""),
            "quick": args.quick,
            "seed": args.seed,
            "wall_time_s": time.perf_counter() - t0,
            "machine": machine,
            "results": [{**r.as_dict(), **ratios[r.name]} for r in results],
            "targets": [
                {"case": n, "min_speedup_vs_ssik_seeded": need, "measured": got, "met": ok}
                for n, need, got, ok in targets
            ],
        }
        _write_json(args.json, doc)
    return 0


def _reference(ctx: Context):
    """ssik's seeded case (the ratios' reference) set up once, or None without ssik."""
    from . import Skip

    case = CASES.get(SSIK_SEEDED)
    if case is None:
        return None
    try:
        bench = case.setup(Context(quick=ctx.quick, seed=ctx.seed))
    except (Skip, ImportError, AttributeError):
        return None
    for a in list(bench.args)[:20]:  # warm
        bench.fn(*a)
    return bench


def _write_json(path: str, doc: dict) -> None:
    """``doc`` as JSON at ``path``, atomically (a temporary file beside it, then renamed)."""
    target = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent or ".")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(doc, fh, indent=2)
        os.replace(tmp, target)
    except BaseException:
        os.unlink(tmp)
        raise
