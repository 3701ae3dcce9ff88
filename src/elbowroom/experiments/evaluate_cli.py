"""``elbowroom evaluate``: the command line of :mod:`~elbowroom.experiments.evaluate`
(and of its ``--ssm`` and ``--robots 2`` variants)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from ..control.avoider import Avoider
from .evaluate import (
    DEFAULT_OUT,
    MAX_SAMPLES,
    MAX_SCENARIOS,
    MAX_WORKERS,
    available_methods,
    evaluate,
)
from .randomized import DEFAULT_DT, DEFAULT_SAMPLES

__all__ = ["register"]


def register(subparsers) -> None:
    """Add ``elbowroom evaluate`` to an ``argparse`` subparsers object.

    ``elbowroom evaluate [--scenarios N] [--seed S] [--workers W] [--scheduler ADDRESS]
    [--out DIR] [--samples M] [--no-hardware-stage]``; the handler returns 0.
    """
    p = subparsers.add_parser(
        "evaluate",
        help="evaluate the avoiders on random scenarios (local or on a Dask cluster)",
        description="Run N random scenarios with no avoidance, the paper's method, exact"
        " (when available), hindsight (the best joint-speed-admissible path, knowing the"
        " future) and the oracle (the best angle per sample, ignoring dynamics); write"
        " per-sample results (Parquet or CSV), a summary table (Markdown, CSV), the targets"
        " and plots. none, paper and exact run through the hardware stage (acceleration"
        " guard and jerk-limited Ruckig stage) unless --no-hardware-stage; hindsight and the"
        " oracle are bounds on arm-angle paths (joint speed limits only) and never do.",
    )
    p.add_argument(
        "--scenarios",
        type=_int_at_least(1, MAX_SCENARIOS),
        default=50,
        metavar="N",
        help=f"number of scenarios (default 50, at most {MAX_SCENARIOS})",
    )
    p.add_argument(
        "--seed",
        type=_non_negative,
        default=0,
        metavar="S",
        help="seed that decides everything (default 0)",
    )
    p.add_argument(
        "--workers",
        type=_int_at_least(1, MAX_WORKERS),
        default=None,
        metavar="W",
        help=f"local worker processes (default: CPU count, at most {MAX_WORKERS})",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="Dask scheduler address, e.g. tcp://host:8786 (needs dask.distributed)",
    )
    p.add_argument(
        "--out",
        default=str(DEFAULT_OUT),
        metavar="DIR",
        help=f"output directory (default {DEFAULT_OUT})",
    )
    p.add_argument(
        "--samples",
        type=_int_at_least(3, MAX_SAMPLES),
        default=DEFAULT_SAMPLES,
        metavar="M",
        help=f"samples per scenario (default {DEFAULT_SAMPLES}, dt {DEFAULT_DT} s,"
        f" 3 to {MAX_SAMPLES})",
    )
    p.add_argument(
        "--robots",
        type=_int_at_least(1),
        default=1,
        metavar="R",
        help="1 (default): one robot; 2: random two-robot cells with a person"
        " (experiments.evaluate_cell; uses --scenarios, --seed, --out)",
    )
    p.add_argument(
        "--ssm",
        action="store_true",
        help="the supervised methods none+ssm, paper+ssm, exact+ssm (speed and separation"
        " monitoring, experiments.evaluate_ssm; writes ssm.json, ssm.md)",
    )
    p.add_argument(
        "--ssm-params",
        default=None,
        metavar="FILE",
        help="with --ssm: a TOML file whose [ssm] table sets the SSM parameters (default:"
        " SSMParameters())",
    )
    p.add_argument(
        "--ssm-bound",
        action="store_true",
        help="instead of running methods: the upper bound of any compliant SSM run's"
        " throughput from the wrist-flange link, which no arm angle moves"
        " (experiments.ssm_bound; with --ssm-params; writes ssm_bound.json, ssm_bound.md)",
    )
    p.add_argument(
        "--no-hardware-stage",
        dest="hardware_stage",
        action="store_false",
        help="none, paper and exact without the hardware stage: the methods' own commands"
        " (default: through it, the executed commands within the joint acceleration and"
        " jerk limits; hindsight and the oracle never run through it)",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="write into a non-empty --out folder, replacing the files of the same names"
        " (default: refuse it, so that no file there is replaced)",
    )
    p.add_argument("--quiet", "-q", action="store_true", help="print nothing but errors")
    p.set_defaults(func=_cmd_evaluate)  # fmt: skip


def _int_at_least(low: int, high: int | None = None):
    def parse(text: str) -> int:
        try:
            x = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if x < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {text!r}")
        if high is not None and x > high:
            raise argparse.ArgumentTypeError(f"must be <= {high}, got {text!r}")
        return x

    return parse


_non_negative = _int_at_least(0)


#: What ``evaluate --overwrite`` does to a non-empty ``--out`` folder.
_REPLACES = "the files of this run's names are replaced, other files are kept"


def _cmd_evaluate(args) -> int:
    from .._atomic import check_run_folder

    say = (lambda *a: None) if args.quiet else print
    # Before any scenario runs: a user's files in --out are never replaced unasked.
    check_run_folder(args.out, getattr(args, "overwrite", False), _REPLACES)
    if args.robots != 1:
        return _cmd_evaluate_cells(args, say)
    workers = args.workers or min(os.cpu_count() or 1, args.scenarios)
    if getattr(args, "ssm_bound", False):
        return _cmd_evaluate_bound(args, say, workers)
    if getattr(args, "ssm", False):
        return _cmd_evaluate_ssm(args, say, workers)
    where = f"Dask scheduler {args.scheduler}" if args.scheduler else f"{workers} worker(s)"
    methods = available_methods()
    stage = getattr(args, "hardware_stage", True)
    say(f"elbowroom evaluate: {args.scenarios} scenarios x {args.samples} samples, seed"
        f" {args.seed}, methods {', '.join(methods)}, on {where} -> {args.out}")  # fmt: skip
    if stage:
        say("  hardware stage: on for none, paper, exact (hindsight and oracle are bounds"
            " with the joint speed limits only and never run through it)")  # fmt: skip
    else:
        say("  hardware stage: off (--no-hardware-stage): the methods' own commands")
    if "exact" not in methods:
        say(f"  exact: not available (Avoider.METHODS = {Avoider.METHODS}); skipped")

    def progress(done, total):
        if not args.quiet and (done == total or done % max(1, total // 10) == 0):
            print(f"  {done}/{total} scenarios", flush=True)

    res = evaluate(args.scenarios, args.seed, workers, args.scheduler, args.out,
                   n_samples=args.samples, progress=progress, hardware_stage=stage)  # fmt: skip
    from . import _evaluation_io as io

    say(io.markdown_summary(res.summary))
    say(io.markdown_targets(res.targets))
    fmt = "Parquet (pyarrow)" if res.format == "parquet" else "CSV (pyarrow not installed)"
    say(f"results: {fmt}; {len(res.files)} files in {res.out_dir} ({res.wall_time_s:.1f} s)")
    return 0


def _cmd_evaluate_cells(args, say) -> int:
    """``evaluate --robots 2``: random two-robot cells (:mod:`.evaluate_cell`)."""
    from ..errors import ConfigError
    from .evaluate_cell import evaluate_cells, markdown_cell_summary

    if args.robots != 2:
        raise ConfigError("--robots", f"only 1 or 2 robots are supported, got {args.robots}")
    say(f"elbowroom evaluate --robots 2: {args.scenarios} random cells, seed {args.seed}"
        f" -> {args.out}")  # fmt: skip

    def progress(done, total):
        if done == total or done % max(1, total // 10) == 0:
            say(f"  {done}/{total} cells")

    res = evaluate_cells(args.scenarios, args.seed, args.out, progress)
    say(markdown_cell_summary(res["summary"]))
    say(f"cells.json, cells.md in {args.out} ({res['wall_time_s']:.1f} s)")
    return 0


def _cmd_evaluate_ssm(args, say, workers) -> int:
    """``evaluate --ssm``: the supervised methods (:mod:`.evaluate_ssm`)."""
    from .evaluate_ssm import SSM_METHODS, evaluate_ssm, markdown_ssm_summary

    say(f"elbowroom evaluate --ssm: {args.scenarios} scenarios x {args.samples} samples,"
        f" seed {args.seed}, methods {', '.join(SSM_METHODS)}, {workers} worker(s)"
        f" -> {args.out}")  # fmt: skip

    def progress(done, total):
        if done == total or done % max(1, total // 10) == 0:
            say(f"  {done}/{total} scenarios")

    params = _ssm_params(args)
    res = evaluate_ssm(args.scenarios, args.seed, workers, args.out, args.samples,
                       progress=progress, params=params)  # fmt: skip
    say(markdown_ssm_summary(res["summary"]))
    names = ", ".join(f.name for f in res["files"])
    say(f"{names} in {args.out} ({res['wall_time_s']:.1f} s)")
    return 0


def _ssm_params(args):
    """The ``--ssm-params`` file's SSM parameters, or None (the defaults)."""
    if args.ssm_params is None:
        return None
    import tomllib

    from ..errors import ConfigError
    from ..ssm.parameters import SSMParameters

    try:
        data = tomllib.loads(Path(args.ssm_params).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError("--ssm-params", f"cannot read {args.ssm_params!r}: {exc}") from None
    return SSMParameters.from_dict(data.get("ssm", {}))


def _cmd_evaluate_bound(args, say, workers) -> int:
    """``evaluate --ssm-bound``: the throughput bound (:mod:`.ssm_bound`)."""
    from .ssm_bound import evaluate_bound, markdown_bound

    say(f"elbowroom evaluate --ssm-bound: {args.scenarios} scenarios x {args.samples}"
        f" samples, seed {args.seed}, {workers} worker(s) -> {args.out}")  # fmt: skip

    def progress(done, total):
        if done == total or done % max(1, total // 10) == 0:
            say(f"  {done}/{total} scenarios")

    res = evaluate_bound(args.scenarios, args.seed, workers, args.out, args.samples,
                         params=_ssm_params(args), progress=progress)  # fmt: skip
    say(markdown_bound(res["summary"]))
    say(f"ssm_bound.json, ssm_bound.md in {args.out} ({res['wall_time_s']:.1f} s)")
    return 0
