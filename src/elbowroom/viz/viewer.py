r"""Interactive 3-D viewer of a run: one self-contained, offline HTML page.

:func:`write_html` turns a :class:`~elbowroom.experiments.simulation.RunRecord` into a single
HTML file: the robot (links as cylinders, joint balls), the paper's safety volume
at the commanded posture (the two truncated cones and the elbow sphere, section
4.2, translucent; red while an obstacle is inside it), the human arms (the
obstacle segments), the nearest obstacle point :math:`P_c` and Algorithm 1's
colliding robot point :math:`P_{col}`, the elbow at the preferred arm angle (the
posture Algorithm 1 measures on) and the end-effector path; a time slider,
play/pause and a speed control; orbit and zoom with the mouse; a side panel with
:math:`\alpha_c`, :math:`\alpha_f`, the margin, the clearance and the seven joint
angles at the current sample; two small time plots (:math:`\alpha_c, \alpha_f`
and the margin) with a moving cursor.

The scene is drawn by plotly.js (WebGL ``scatter3d`` / ``mesh3d`` traces), which the
``plotly`` Python package ships (``plotly.offline.get_plotlyjs()``, ~4.8 MB) and
which is inlined into the page: no network, no CDN (install with
``pip install 'elbowroom[viewer]'``). Per sample the page holds the data of
:func:`scene_data` (key points, obstacle segments, :math:`P_c`, :math:`P_{col}`,
angles, margins; ~0.5 kB a sample, rounded to 0.1 mm and 0.001 deg); the page's
script places the cylinder, cone and sphere meshes on those points. A 1000-sample
run gives a page of about 5.5 MB.

Points are in the robot's base frame (z up), m; the page shows angles in degrees
and distances in mm (display units only).

Notes
-----
* :math:`P_{col}` is Algorithm 1's robot point, measured on the posture at the
  *preferred* arm angle (``RunRecord.p_col``), not on the commanded posture drawn
  as the robot: the page draws that reference posture as a dashed line so the
  point has its link. It is shown only while a collision is imminent.
* The human arms are drawn as lines, as the paper models them (zero radius; the
  arm's own radius is inside the safety volume's radii, see
  :mod:`elbowroom.experiments.scenarios`).
"""

from __future__ import annotations

import html
import json
import re
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import ElbowroomError, InputError
from ..kinematics import closed_form as _k

__all__ = ["LINK_RADIUS", "register", "scene_data", "write_html"]

#: Drawn radius of the robot's links, m: about the iiwa's link housings
#: (0.065-0.07 m, see :mod:`elbowroom.experiments.scenarios`) made thinner so that the safety
#: cones (radius r_min = 0.10 m at the ends in the paper run) stay visible around them.
LINK_RADIUS = 0.04
#: Rounding of positions in the page, decimals of m (0.1 mm: far below a pixel).
POSITION_DECIMALS = 4
#: Rounding of angles in the page, decimals of deg.
ANGLE_DECIMALS = 3
#: Rounding of margins and clearances in the page, decimals of mm.
DISTANCE_DECIMALS = 2
#: Padding of the fixed axis box around everything drawn, m.
BOX_PAD = 0.05

_SOLID_NAMES = {-1: "none", 0: "upper-arm cone", 1: "forearm cone", 2: "elbow sphere"}
_TEMPLATE = "viewer_template.html"
_PLACEHOLDER = re.compile(r"__ELBOWROOM_(TITLE|DATA|PLOTLYJS)__")


def _json_list(values: np.ndarray, decimals: int) -> list:
    """Rounded nested list; non-finite entries become ``None`` (JSON null)."""
    arr = np.round(np.asarray(values, dtype=float), decimals)
    if np.all(np.isfinite(arr)):
        return arr.tolist()
    obj = arr.astype(object)
    obj[~np.isfinite(arr)] = None
    return obj.tolist()


def _check_stride(stride: object) -> int:
    if isinstance(stride, bool) or not isinstance(stride, int | np.integer):
        raise InputError(f"stride: expected a positive integer, got {stride!r}")
    if stride < 1:
        raise InputError(f"stride: expected a positive integer, got {stride}")
    return int(stride)


def _reference_points(geom, q: np.ndarray, preferred: float, config: int) -> np.ndarray:
    """Shoulder, elbow, wrist at the preferred arm angle for the commanded flange poses.

    Returns shape (N, 3, 3), base frame, m (NaN where the pose is unreachable).
    """
    flange = _k.fk_pose(geom, q)
    q_ref, _ = _k.ik_vectorized(geom, flange, np.full(len(q), preferred), np.full(len(q), config))
    return _k.key_points(geom, q_ref)[:, :3]


def scene_data(record, stride: int = 1) -> dict:
    """Per-sample data the page draws, JSON-serializable.

    Parameters
    ----------
    record : RunRecord
        A run (:func:`elbowroom.experiments.simulation.run`,
        :func:`~elbowroom.experiments.simulation.run_batch`
        or :meth:`~elbowroom.experiments.simulation.RunRecord.load_npz`), N samples, K obstacles.
    stride : int
        Keep every ``stride``-th sample (samples 0, stride, 2 stride, ...; M of them).

    Returns
    -------
    dict
        ``index`` (M,) sample numbers; ``t`` (M,) s; ``robot`` (M, 5, 3) base,
        shoulder, elbow, wrist, flange, base frame, m; ``reference`` (M, 3, 3)
        shoulder, elbow, wrist at the preferred arm angle, m; ``obstacles``
        (M, K, 2, 3) m; ``p_c`` (M, 3) m; ``p_col`` (M, 3) m, null where no
        collision is imminent; ``path`` (N, 3) flange positions of every sample, m;
        ``alpha_c``, ``alpha_f`` (M,) deg; ``q`` (M, 7) deg; ``margin``,
        ``clearance`` (M,) mm (null where infinite: no obstacles); ``imminent``
        (M,) 0/1; ``solid`` (M,) names; ``lower``, ``upper`` (7,) deg; ``r_min``,
        ``r_max``, ``link_radius`` m; ``box`` (3, 2) fixed axis ranges, m; and
        ``scenario``, ``method``, ``robot``, ``obstacle_names``.

    Raises
    ------
    InputError
        ``stride`` not a positive integer.
    """
    stride = _check_stride(stride)
    meta = record.meta
    geom = tuple(meta["geometry"])
    idx = np.arange(0, record.n_steps, stride)
    q = np.asarray(record.q, dtype=float)[idx]
    pts = _k.key_points(geom, q)  # (M, 4, 3)
    robot = np.concatenate([np.zeros((len(idx), 1, 3)), pts], axis=1)
    ref = _reference_points(geom, q, float(meta.get("preferred", 0.0)), int(meta["config"]))
    obstacles = np.asarray(record.obstacles, dtype=float)[idx]
    imminent = np.asarray(record.imminent, dtype=bool)[idx]
    p_col = np.where(imminent[:, None], np.asarray(record.p_col, dtype=float)[idx], np.nan)
    path = _k.key_points(geom, np.asarray(record.q, dtype=float))[:, 3]
    r_max = float(meta["r_max"])
    drawn = np.concatenate(
        [robot.reshape(-1, 3), obstacles.reshape(-1, 3), path, np.zeros((1, 3))], axis=0
    )
    drawn = drawn[np.all(np.isfinite(drawn), axis=1)]
    pad = max(r_max, LINK_RADIUS) + BOX_PAD
    box = np.stack([drawn.min(axis=0) - pad, drawn.max(axis=0) + pad], axis=1)
    box[2, 0] = min(box[2, 0], 0.0)
    deg = np.degrees
    rate, stop = getattr(record, "rate", None), getattr(record, "stop", None)
    return {
        "scenario": meta.get("scenario"),
        "method": meta.get("method"),
        "robot_name": meta.get("robot"),
        "obstacle_names": list(meta.get("obstacle_names", [])),
        "n_samples": int(record.n_steps),
        "stride": stride,
        "index": idx.tolist(),
        "t": _json_list(np.asarray(record.t)[idx], 6),
        "robot": _json_list(robot, POSITION_DECIMALS),
        "reference": _json_list(ref, POSITION_DECIMALS),
        "obstacles": _json_list(obstacles, POSITION_DECIMALS),
        "p_c": _json_list(np.asarray(record.p_c)[idx], POSITION_DECIMALS),
        "p_col": _json_list(p_col, POSITION_DECIMALS),
        "path": _json_list(path, POSITION_DECIMALS),
        "alpha_c": _json_list(deg(np.asarray(record.alpha_c)[idx]), ANGLE_DECIMALS),
        "alpha_f": _json_list(deg(np.asarray(record.alpha_f)[idx]), ANGLE_DECIMALS),
        "q": _json_list(deg(q), ANGLE_DECIMALS),
        "margin": _json_list(np.asarray(record.margin)[idx] * 1e3, DISTANCE_DECIMALS),
        "clearance": _json_list(np.asarray(record.clearance)[idx] * 1e3, DISTANCE_DECIMALS),
        "imminent": imminent.astype(int).tolist(),
        "solid": [_SOLID_NAMES.get(int(s), str(int(s))) for s in np.asarray(record.solid)[idx]],
        "lower": _json_list(deg(np.asarray(meta["lower"])), ANGLE_DECIMALS),
        "upper": _json_list(deg(np.asarray(meta["upper"])), ANGLE_DECIMALS),
        "r_min": float(meta["r_min"]),
        "r_max": r_max,
        "link_radius": LINK_RADIUS,
        "box": _json_list(box, POSITION_DECIMALS),
        # A supervised run's task rate and stop state (elbowroom.ssm), else null.
        "rate": None if rate is None else _json_list(np.asarray(rate)[idx], 4),
        "stop": None if stop is None else np.asarray(stop)[idx].astype(int).tolist(),
    }


def _plotly_js() -> str:
    try:
        from plotly.offline import get_plotlyjs
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "elbowroom.viz.viewer needs plotly, which ships the page's plotly.js: "
            "pip install 'elbowroom[viewer]'"
        ) from exc
    return get_plotlyjs()


def write_html(record, path, *, stride: int = 1, title: str | None = None) -> Path:
    """Write the run as one self-contained HTML page (module docstring) and return its path.

    Parameters
    ----------
    record : RunRecord
        The run to show.
    path : str or Path
        Output file (its folder is created if missing).
    stride : int
        Show every ``stride``-th sample (the end-effector path keeps all of them).
    title : str, optional
        Page title; default ``"elbowroom: <scenario> (<method>)"``.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    InputError
        ``stride`` not a positive integer.
    ImportError
        plotly is not installed.
    """
    data = scene_data(record, stride)
    if title is None:
        title = f"elbowroom: {data['scenario']} ({data['method']})"
    data["title"] = str(title)
    template = resources.files("elbowroom.viz").joinpath("data", _TEMPLATE).read_text("utf-8")
    # "</" inside a <script> element would end it; JSON allows the escaped form.
    parts = {
        "TITLE": html.escape(str(title)),
        "DATA": json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/"),
        "PLOTLYJS": _plotly_js(),
    }
    page = _PLACEHOLDER.sub(lambda m: parts[m.group(1)], template)
    path = Path(path)
    from .._atomic import write_text

    return write_text(path, page)


# ---------------------------------------------------------------------- CLI
def _load_run(run: str):
    """A RunRecord from a run.npz path, or the paper run for ``"paper"``."""
    from ..experiments.simulation import RunRecord, run_batch

    if run == "paper":
        from ..experiments.scenarios import paper_experiment

        return run_batch(paper_experiment())
    p = Path(run)
    if p.is_dir():
        p = p / "run.npz"  # a run folder, as simulate and reproduce write it
        if not p.is_file():
            raise InputError(f"RUN: {run!r} is a folder without a run.npz")
    if not p.exists():
        raise InputError(
            f"RUN: expected a run.npz file, a folder holding one, or 'paper', got {run!r}"
            " (no such file)"
        )
    return RunRecord.load_npz(p)


def _default_out(run: str) -> Path:
    if run == "paper":
        return Path("paper.html")
    p = Path(run)
    return p / "viewer.html" if p.is_dir() else p.with_suffix(".html")


def _cmd_view(args) -> int:
    import sys

    try:
        target = Path(args.out or _default_out(args.run))
        if target.exists() and not getattr(args, "overwrite", False):
            raise InputError(
                f"--out: {str(target)!r} exists; pass --overwrite to replace it, or choose"
                " another file"
            )
        record = _load_run(args.run)
        out = write_html(record, target, stride=args.stride, title=args.title)
    except (ElbowroomError, OSError, KeyError, ValueError) as exc:
        print(f"elbowroom view: error: {exc}", file=sys.stderr)
        return 2
    print(out)
    return 0


def register(subparsers) -> None:
    """Add the ``view`` command to an ``argparse`` subparsers object.

    ``elbowroom view RUN [--out FILE.html] [--stride K] [--title TEXT] [--overwrite]``
    (an existing page is replaced only with ``--overwrite``): RUN is a
    run.npz written by :meth:`~elbowroom.experiments.simulation.RunRecord.save_npz` or ``paper``
    (runs :func:`~elbowroom.experiments.simulation.run_batch` on
    :func:`~elbowroom.experiments.scenarios.paper_experiment`). The handler returns 0, or 2 with
    a message on stderr.
    """
    p = subparsers.add_parser(
        "view",
        help="write an interactive 3-D HTML viewer of a run",
        description="Write one self-contained HTML page (works offline) to scrub through a "
        "run: robot, safety volume, human arms, P_c/P_col, angles and margins.",
    )
    p.add_argument(
        "run", metavar="RUN", help="a run.npz file, a run folder, or 'paper' for the paper run"
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="FILE.html",
        help="output page (default: RUN with .html, RUN/viewer.html for a folder, or paper.html)",
    )
    p.add_argument(
        "--stride", type=int, default=1, metavar="K", help="show every K-th sample (default 1)"
    )
    p.add_argument("--title", default=None, help="page title")
    p.add_argument("--overwrite", action="store_true", help="replace the output page if it exists")
    p.set_defaults(func=_cmd_view)
