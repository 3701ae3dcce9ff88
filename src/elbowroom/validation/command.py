"""The ``elbowroom validate`` command: a run replayed on the real iiwa model
(:func:`~elbowroom.validation.replay.validate_run`, the renders of
:mod:`~elbowroom.validation.render`, or with ``--dynamic`` the physics replay of
:mod:`~elbowroom.validation.dynamic`)."""

from __future__ import annotations

import math
from pathlib import Path

from .._atomic import check_run_folder
from ..errors import InputError
from .render import real_animation, render_real
from .replay import (
    ARM_RADIUS,
    PAPER_ITERATIONS,
    THRESHOLD,
    _require_pybullet,
    load_run,
    validate_run,
)

__all__ = ["register"]

#: What ``validate --overwrite`` does to a non-empty output directory.
_REPLACES = "the files of this run's names are replaced, other files are kept"


def register(subparsers) -> None:
    """Add the ``validate`` command to an argparse subparsers object."""
    p = subparsers.add_parser(
        "validate",
        help="replay a run on the real iiwa URDF in PyBullet: tracking, limits, mesh clearance",
        description=(
            "Replay RUN (a run.npz, a directory holding one, or a scenario name such as"
            " 'paper' or 'paper:<method>') on pybullet_data's kuka_iiwa URDF (LBR iiwa 14"
            " R820 geometry) and write validation.json, a per-link table, plots and renders."
        ),
    )
    p.add_argument("run", metavar="RUN")
    p.add_argument(
        "--out",
        default=None,
        help="output directory (default: RUN's directory/validation, or"
        " validation-<name> for a scenario)",
    )
    p.add_argument(
        "--radius",
        type=float,
        default=ARM_RADIUS,
        help=f"human arm capsule radius, m (default {ARM_RADIUS})",
    )
    p.add_argument(
        "--threshold",
        type=float,
        default=THRESHOLD,
        help=f"'close' mesh distance, m (default {THRESHOLD})",
    )
    p.add_argument(
        "--stride",
        type=int,
        default=10,
        help="animation stride in samples; 0: no animation (default 10)",
    )
    p.add_argument(
        "--iterations",
        default=None,
        help="comma-separated iterations to render (default: the closest"
        " approach, and the paper's 76,179,390,407 when in range)",
    )
    p.add_argument(
        "--dynamic",
        action="store_true",
        help="instead: dynamic replay at 1 kHz (motors, torque limits, mass) with and"
        " without the hardware stage; writes dynamic.json",
    )
    p.add_argument(
        "--samples",
        type=int,
        default=None,
        help="with --dynamic: replay only the first SAMPLES commands",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="write into a non-empty output directory, replacing the files of the same"
        " names (default: refuse it, so that no file there is replaced)",
    )
    p.set_defaults(func=_handler)


def _default_out(run: str) -> Path:
    path = Path(run)
    if path.is_dir():
        return path / "validation"
    if path.is_file():
        return path.parent / "validation"
    return Path(f"validation-{run.replace(':', '-')}")


def _handler(args) -> int:
    import sys

    try:
        _require_pybullet()
        if args.stride < 0:
            raise InputError(f"--stride: expected an integer >= 0, got {args.stride}")
        out = Path(args.out) if args.out else _default_out(args.run)
        check_run_folder(out, getattr(args, "overwrite", False), _REPLACES)
        record, robot, _ = load_run(args.run)
        if args.dynamic:
            from . import dynamic

            result = dynamic.dynamic_validation(record, robot=robot, samples=args.samples)
            path = dynamic.write_json(result, out / "dynamic.json")
            print(dynamic._format(result))
            print(f"wrote {path}")
            return 0
        result = validate_run(
            record, out, capsule_radius=args.radius, threshold=args.threshold, robot=robot
        )
        if args.iterations:
            try:
                its = [int(s) for s in args.iterations.split(",") if s.strip()]
            except ValueError:
                raise InputError(
                    f"--iterations: expected comma-separated integers, got {args.iterations!r}"
                ) from None
        else:
            its = [i for i in PAPER_ITERATIONS if i < record.n_steps]
            if result["mesh"] is not None:
                its = sorted({*its, int(result["mesh"]["sample"])})
        render_real(record, its, out, capsule_radius=args.radius, robot=robot)
        if args.stride:
            real_animation(
                record, out / "real.gif", args.stride, capsule_radius=args.radius, robot=robot
            )
    except (InputError, OSError) as exc:
        message = " ".join(str(exc).split())  # one line, as the other subcommands
        print(f"elbowroom validate: error: {message}", file=sys.stderr)
        return 2
    tr, mesh = result["tracking"], result["mesh"]
    print(f"{result['robot']} ({result['urdf']})")
    print(
        f"tracking: max {tr['max_position_m'] * 1e3:.3g} mm, "
        f"{math.degrees(tr['max_rotation_rad']):.3g} deg"
    )
    jl = result["joint_limits"]
    print(
        f"joint limits: commanded outside {jl['commanded_share_outside']:.1%} of samples,"
        f" achieved {jl['achieved_share_outside']:.1%}"
    )
    sl = result["speed_limits"]
    print(
        f"speed limits: commanded above {sl['commanded_share_above']:.1%} of samples,"
        f" achieved {sl['achieved_share_above']:.1%}"
    )
    if mesh is not None:
        print(
            f"mesh: min {mesh['min_distance_m'] * 1e3:.1f} mm ({mesh['closest_link']},"
            f" {mesh['closest_obstacle']}, t = {mesh['t_s']:.2f} s); below 0:"
            f" {mesh['share_below_0']:.1%}"
        )
    print(f"wrote {out}")
    return 0
