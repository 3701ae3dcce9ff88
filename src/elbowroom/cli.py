"""The ``elbowroom`` command line.

The parsers and handlers of ``reproduce``, ``simulate`` and ``warmup`` (the others
register from their own modules); the run's checks and summary tables are
:mod:`elbowroom.experiments.report`.

``elbowroom reproduce`` runs the paper's experiment (Simas and Di Gregorio 2022,
section 5) and writes its Figures 5-14, an animation, the run (CSV, NPZ), a
summary and a study of the filter pole; ``elbowroom simulate CONFIG.toml`` does
the same for a scenario file (:mod:`elbowroom.experiments.config`).

Other modules add subcommands: each module named in :data:`EXTENSIONS` that can
be imported provides ``register(subparsers)``, which adds its parser with
``set_defaults(func=handler)``, ``handler(args) -> int``. A missing module is
skipped silently. This module imports only the standard library at import time;
numpy-based modules load when a command runs, matplotlib when one plots.

Exit codes: 0 success, 2 bad usage or user error (bad input, invalid scenario
file, unreachable pose), printed as one line on stderr without a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import re
import sys
import time
from pathlib import Path

from .errors import InputError

__all__ = ["DEFAULT_POLES", "EXTENSIONS", "build_parser", "main"]

#: Modules that may add subcommands (``register(subparsers)``), imported when the parser is built.
EXTENSIONS = (
    "elbowroom.validation.command",
    "elbowroom.viz.viewer",
    "elbowroom.experiments.evaluate_cli",
)
#: Poles of the trade-off study, 1/s (the paper's 0.2 first).
DEFAULT_POLES = (0.2, 0.5, 1.0, 2.0, 5.0, 10.0)
#: Samples of the untimed warm-up run before the paper experiment (compiles the kernels).
PAPER_WARMUP_SAMPLES = 8
#: Default output directory of ``reproduce``.
DEFAULT_OUT = Path("out") / "paper"
#: Longest folder name taken from a scenario's ``name`` (a portable file-name length).
MAX_NAME_CHARS = 64
EXIT_OK, EXIT_USER_ERROR = 0, 2
#: Exit code after Ctrl-C (128 + SIGINT, the shell convention).
EXIT_INTERRUPTED = 130


class _Reporter:
    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet

    def __call__(self, msg: str) -> None:
        if not self.quiet:
            print(msg, flush=True)


# ---------------------------------------------------------------------- outputs
def _write_outputs(record, scenario, args, say, executed=None) -> dict:
    """Every output of ``reproduce``/``simulate`` into ``args.out``; returns the summary.

    The files are written into a staging folder and moved into ``args.out`` only when
    all are complete (:func:`elbowroom._atomic.stage_run`): an interruption leaves the
    previous run as it was, a success leaves exactly the files ``summary.json`` lists.
    """
    from ._atomic import stage_run

    with stage_run(args.out) as stage:
        return _write_staged(record, scenario, args, say, stage, executed)


def _write_staged(record, scenario, args, say, out: Path, executed=None) -> dict:
    from ._atomic import atomic_path, write_text
    from .experiments import report
    from .viz import plots, render

    t_start = time.perf_counter()
    final = Path(args.out)
    written: list[Path] = []
    written.append(record.save_npz(out / "run.npz"))
    written.append(record.save_csv(out / "run.csv"))
    from .io.rosbag import write_run

    # The same run as a ROS 2 bag (MCAP): `ros2 bag play`, Foxglove and RViz open it.
    with atomic_path(out / "run.mcap") as tmp:
        tmp.unlink()  # write_run never overwrites: it makes the file itself
        write_run(record, tmp)
    written.append(out / "run.mcap")
    say(f"  run.npz, run.csv, run.mcap ({record.n_steps} samples)")
    written += plots.save_figures(record, out, executed=executed)
    say("  Figures 7-14 and the margin plot")
    iterations = [i for i in render.PAPER_ITERATIONS if i < record.n_steps] or sorted(
        {0, record.n_steps // 3, 2 * record.n_steps // 3, record.n_steps - 1}
    )
    written += render.render_iterations(record, iterations, out)
    say(f"  scene renders at iterations {', '.join(map(str, iterations))}")
    if not args.no_animation:
        anim = render.write_animation(record, out / "animation.mp4", stride=args.animation_stride)
        written.append(anim)
        say(f"  animation: {anim.name}")
    if getattr(record, "rate", None) is not None:
        from .viz.ssm_plots import save_ssm_figure

        written.append(save_ssm_figure(record, out / "ssm.png"))
        say("  ssm.png: task rate, S vs S_p")
    page = _viewer_page(record, out / "viewer.html")
    if page is not None:
        written.append(page)
        say(f"  interactive viewer: {page.name}")
    method = scenario.meta.get("method", "paper")
    study = report.pole_study(scenario, args.pole, method) if args.pole else []
    if study:
        write_text(out / "tradeoff.json", json.dumps(study, indent=2) + "\n")
        axes = plots.pole_tradeoff(study)
        with atomic_path(out / "tradeoff.png") as tmp:
            axes[0].figure.savefig(tmp, dpi=plots.DPI)
        written += [out / "tradeoff.json", out / "tradeoff.png"]
        say(f"  pole trade-off over p = {', '.join(f'{p:g}' for p in args.pole)} 1/s")
    summary = record.summary()
    checks = report.checks(record)
    summary["checks"] = checks
    summary["outputs_wall_time_s"] = time.perf_counter() - t_start
    summary["outputs"] = [*sorted(p.name for p in written), "summary.json"]
    write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    say(f"  summary.json -> {len(summary['outputs'])} files in {final}")
    if not args.quiet:
        report.print_tables(summary, checks, study)
    return summary


def _viewer_page(record, path: Path) -> Path | None:
    """The interactive HTML page of the run, when the viewer extra (plotly) is installed."""
    try:
        from .viz.viewer import write_html

        return write_html(record, path)
    except ImportError:
        print("viewer: plotly is not installed (pip install elbowroom[viewer]); skipped",
              file=sys.stderr)  # fmt: skip
        return None


def _validate(record_path: Path, out: Path) -> int:
    try:
        validate = importlib.import_module("elbowroom.validation.replay")
    except ModuleNotFoundError as exc:
        if exc.name != "elbowroom.validation.replay":
            raise
        validate = None
    fn = getattr(validate, "validate_run", None)
    if fn is None:
        print(
            "--validate: elbowroom.validation.replay.validate_run is not available in this"
            " installation; skipped",
            file=sys.stderr,
        )
        return EXIT_OK
    try:
        result = fn(record_path, out)
    except InputError as exc:  # e.g. pybullet not installed
        print(f"--validate: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    print(f"validation (elbowroom.validation.replay) written to {out}")
    return int(result) if isinstance(result, int) and not isinstance(result, bool) else EXIT_OK


def _cmd_reproduce(args) -> int:
    from ._atomic import check_run_folder
    from .experiments.scenarios import paper_experiment
    from .experiments.simulation import run, run_batch

    say = _Reporter(args.quiet)
    if args.cell is not None:  # a shared cell (elbowroom.experiments.cell)
        from .experiments.cell import reproduce_cell

        check_run_folder(args.out, args.overwrite)
        say(f"elbowroom reproduce --cell {args.cell} -> {args.out}")
        reproduce_cell(args.cell, args.out, say)
        return EXIT_OK
    check_run_folder(args.out, args.overwrite)
    scenario = paper_experiment()
    if getattr(args, "ssm", False):  # supervised, method exact (elbowroom.ssm)
        say(f"elbowroom reproduce --ssm (exact, speed and separation monitoring) -> {args.out}")
        scenario.meta["method"] = "exact"
        record = run(scenario, "exact", ssm=True)
        _write_outputs(record, scenario, args, say)
    else:
        say(f"elbowroom reproduce -> {args.out}")
        # Compile (or load from numba's cache) the batch kernels outside the timed run:
        # the reported runtime is the simulation's, not the compiler's.
        run_batch(paper_experiment(n_samples=PAPER_WARMUP_SAMPLES))
        record = run_batch(scenario)
        # The paper's filter output in Figures 7-9, the executed arm angle (the hardware
        # stage, elbowroom.control.hardware) beside it.
        executed = run(scenario, "paper", hardware_stage=True)
        _write_outputs(record, scenario, args, say, executed)
    if args.validate:
        return _validate(Path(args.out) / "run.npz", Path(args.out) / "validation")
    return EXIT_OK


def safe_folder_name(name: str) -> str:
    """A scenario ``name`` as one harmless folder name under the current directory.

    A scenario file may come from anyone: its name must not choose where files go
    (``"/etc"``, ``"../../x"``, ``"~"``). Characters other than letters, digits, ``.``,
    ``_`` and ``-`` become ``_``, leading dots are dropped (no ``..``, no hidden
    folder), the result is at most :data:`MAX_NAME_CHARS` long; ``"scenario"`` if
    nothing is left.

    >>> safe_folder_name("../../x"), safe_folder_name("/etc/cron.d"), safe_folder_name("..")
    ('x', 'etc_cron.d', 'scenario')
    """
    text = re.sub(r"[^A-Za-z0-9._-]+", "_", str(name)).lstrip("._")
    text = text[:MAX_NAME_CHARS].rstrip("._")
    return text or "scenario"


def _cmd_warmup(args) -> int:
    """Compile every kernel of the control step into numba's on-disk cache."""
    import os
    import time

    from . import _kernels
    from .control.avoider import Avoider
    from .experiments.scenarios import paper_experiment

    say = _Reporter(args.quiet)
    if not _kernels.numba_available():
        print("elbowroom warmup: numba is not installed; nothing to compile"
              " (the numpy reference runs: pip install numba)", file=sys.stderr)  # fmt: skip
        return EXIT_USER_ERROR
    where = os.environ.get("NUMBA_CACHE_DIR") or "__pycache__ beside the kernels (or the user's)"
    say(f"elbowroom warmup: numba cache {where}")
    sc = paper_experiment(n_samples=50)
    for method in args.method:
        t0 = time.perf_counter()
        Avoider(sc.robot, sc.dt, sc.pole, sc.safety, method, preferred=sc.preferred,
                config=sc.config)  # fmt: skip
        say(f"  {method}: {time.perf_counter() - t0:.2f} s")
    return EXIT_OK


def _cmd_simulate(args) -> int:
    from .experiments.config import load_scenario
    from .experiments.simulation import run, run_batch

    say = _Reporter(args.quiet)
    if args.tracks is None and args.topic is None:
        scenario = load_scenario(args.config)
    else:
        scenario = _scenario_with_tracks(args)
    out = args.out or str(Path("out") / safe_folder_name(scenario.name))
    args.out = out
    from ._atomic import check_run_folder

    check_run_folder(out, args.overwrite)
    method = scenario.meta.get("method", "paper")
    say(f"elbowroom simulate {args.config} ({scenario.n_steps} samples, method {method}) -> {out}")
    ssm = scenario.meta.get("ssm")
    if ssm is not None:
        record = run(scenario, method, ssm=ssm)
    else:
        record = run_batch(scenario) if method == "paper" else run(scenario, method)
    _write_outputs(record, scenario, args, say)
    return EXIT_OK


def _scenario_with_tracks(args):
    """The scenario of ``args.config`` with ``--tracks`` / ``--topic`` in its
    ``[obstacles.tracks]`` table (segments and timeout kept from the file)."""
    import tomllib

    from .errors import ConfigError
    from .experiments.config import scenario_from_dict

    config = Path(args.config)
    try:
        data = tomllib.loads(config.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError("file", f"cannot read {str(config)!r} as TOML: {exc}") from None
    table = data.setdefault("obstacles", {}).setdefault("tracks", {})
    if args.tracks is not None:
        table["file"] = str(Path(args.tracks).resolve())
    elif "file" not in table:
        raise ConfigError("--topic", "needs --tracks or an [obstacles.tracks] file")
    if args.topic is not None:
        table["topic"] = args.topic
    return scenario_from_dict(data, default_name=config.stem, base_dir=config.parent)


# ---------------------------------------------------------------------- parser
def _positive_float(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(x) and x > 0.0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return x


def _positive_int(text: str) -> int:
    try:
        x = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if x < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return x


def _output_options() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument(
        "--pole",
        type=_positive_float,
        nargs="+",
        metavar="P",
        default=list(DEFAULT_POLES),
        help="filter poles (1/s) of the trade-off study (default:"
        f" {' '.join(f'{p:g}' for p in DEFAULT_POLES)})",
    )
    common.add_argument(
        "--animation-stride",
        type=_positive_int,
        default=2,
        metavar="K",
        help="animate every K-th sample (default 2: 8.3 frames/s, real time)",
    )
    common.add_argument("--no-animation", action="store_true", help="skip the animation")
    common.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the run in a non-empty output folder (its previous outputs, as listed"
        " in its summary.json, are removed; other files are kept)",
    )
    common.add_argument("--quiet", "-q", action="store_true", help="print nothing but errors")
    return common


def build_parser() -> argparse.ArgumentParser:
    """The argument parser, with the subcommands of every importable extension."""
    parser = argparse.ArgumentParser(
        prog="elbowroom",
        description="Smooth, collision-free arm-angle control of 7-DOF SRS arms"
        " (Simas & Di Gregorio 2022).",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"elbowroom {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    common = _output_options()
    rep = sub.add_parser(
        "reproduce",
        parents=[common],
        help="run the paper's experiment and write its figures, animation, data and summary",
    )
    rep.add_argument(
        "--out",
        default=str(DEFAULT_OUT),
        metavar="DIR",
        help=f"output directory (default {DEFAULT_OUT})",
    )
    rep.add_argument(
        "--validate",
        action="store_true",
        help="also run elbowroom.validation.replay on the record (if installed)",
    )
    rep.add_argument(
        "--cell",
        choices=["two-robots"],
        default=None,
        help="run a shared cell instead (two iiwa 7 and a human arm; experiments.cell)",
    )
    rep.add_argument(
        "--ssm",
        action="store_true",
        help="run it supervised (method exact, speed and separation monitoring, default"
        " parameters; also writes ssm.png: rate and S vs S_p over time)",
    )
    rep.set_defaults(func=_cmd_reproduce)
    sim = sub.add_parser("simulate", parents=[common], help="run a scenario file (TOML)")
    sim.add_argument(
        "config", metavar="CONFIG.toml", help="scenario file (see elbowroom.experiments.config)"
    )
    sim.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="output directory (default out/<scenario name> as a safe folder name)",
    )
    sim.add_argument(
        "--tracks", default=None, metavar="PATH",
        help="obstacle tracks (CSV, NPZ or ROS 2 bag) replacing the file of [obstacles.tracks]",
    )  # fmt: skip
    sim.add_argument("--topic", default=None, metavar="NAME", help="topic of the --tracks bag")
    sim.set_defaults(func=_cmd_simulate)
    warm = sub.add_parser(
        "warmup",
        help="compile the control step's kernels into numba's cache (once after installing;"
        " NUMBA_CACHE_DIR chooses the folder)",
    )
    warm.add_argument(
        "--method", nargs="+", choices=("paper", "exact"), default=["paper", "exact"],
        help="the methods to compile for (default both)",
    )  # fmt: skip
    warm.add_argument("--quiet", action="store_true", help="print nothing")
    warm.set_defaults(func=_cmd_warmup)
    for name in EXTENSIONS:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue  # not installed / not written yet: skip silently
            print(f"elbowroom: extension {name} not loaded: {exc}", file=sys.stderr)
            continue
        register = getattr(module, "register", None)
        if callable(register):
            register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``elbowroom`` console script; returns the exit code."""
    from .errors import ElbowroomError

    try:
        parser = build_parser()
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help, --version or a usage error
        return exc.code if isinstance(exc.code, int) else EXIT_USER_ERROR
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help(sys.stderr)
        return EXIT_USER_ERROR
    try:
        return int(func(args))
    except KeyboardInterrupt:  # Ctrl-C: every output is atomic, nothing is half-written
        out = getattr(args, "out", None)
        where = f"; {out} holds what it held before" if out and args.command in (
            "reproduce", "simulate") else ""  # fmt: skip
        print(f"elbowroom {args.command}: interrupted{where}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (ElbowroomError, OSError) as exc:  # user errors; anything else is a bug: traceback
        message = " ".join(str(exc).split())  # one line
        print(f"elbowroom {args.command}: error: {message}", file=sys.stderr)
        return EXIT_USER_ERROR
