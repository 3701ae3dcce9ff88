r"""Scenario files: a TOML format for ``elbowroom simulate``.

Size: about 640 lines: the TOML schema of a scenario, one validator per table, each
error naming its field.

A file is read with :mod:`tomllib` (data only: no code is evaluated), at most
:data:`MAX_CONFIG_BYTES` long, and validated completely before any object is
built. Every error is a :class:`~elbowroom.errors.ConfigError` whose ``field``
is the dotted name of the offending entry (``"safety.r_min"``,
``"obstacles.human_arms[1].base"``) and whose message says what was received.
Unknown keys are errors (a typo must not silently fall back to a default).

Units are SI throughout (m, rad, s, rad/s), positions in the robot's base frame
(z up). Format (every table optional except ``task``):

.. code-block:: toml

    name = "my cell"                  # optional
    description = "..."               # optional

    [robot]
    preset = "iiwa7"                  # "iiwa7" | "iiwa14"; or omit and give all of:
    # lengths = [0.34, 0.40, 0.40, 0.126]   # d_bs, d_se, d_ew, d_wf, m
    # lower = [...7...]  upper = [...7...]  # rad
    # max_speed = [...7...]                 # rad/s
    # (with a preset, any of these overrides the preset's value)

    [task]
    type = "circle"                   # "circle" | "waypoints" | "poses"
    centre = [0.4, -0.2, 0.2]         # circle: m
    radius = 0.2                      # m
    rides = 5                         # turns over the run
    samples = 1000
    normal = [0.0, 0.0, 1.0]          # circle axis (direction of travel by right hand)
    start = [1.0, 0.0, 0.0]           # direction centre -> first sample
    orientation = [[-1, 0, 0], [0, 1, 0], [0, 0, -1]]   # flange rotation, constant
    # waypoints: positions = [[x, y, z], ...] (>= 2), samples, orientation:
    #   the flange moves along the polyline at constant speed.
    # poses: poses = [4x4, ...], one per sample.

    [filter]
    pole = 0.2                        # 1/s
    dt = 0.06                         # s

    [safety]
    r_min = 0.10                      # m
    r_max = 0.20                      # m

    [avoider]
    method = "paper"
    preferred = 0.0                   # rad
    config = 2                        # 0..7, 2 = ELBOW_UP

    [obstacles]
    points = [[0.5, 0.0, 0.6]]        # static points, m
    segments = [[[0.3, 0.3, 0.5], [0.6, 0.3, 0.5]]]   # static segments, m
    points_radius = [0.1]             # optional: spheres, one radius per point, m
    segments_radius = [0.05]          # optional: capsules, one radius per segment, m

    [[obstacles.human_arms]]          # moving arm (scenarios.HumanArm, Table 1's laws)
    name = "arm1"
    base = [-0.05, -0.25, 0.5]
    base_radius = 0.05
    base_turns = 5
    shoulder_range = 0.4
    shoulder_offset = 0.4
    shoulder_turns = 9
    elbow_range = 0.4
    elbow_offset = 0.4
    elbow_turns = 7
    # upper_length = 0.3196, fore_length = 0.2465 (defaults)
    # radius = 0.05                   # optional: the arm's capsule radius, m (default 0)

    [obstacles.tracks]                # recorded tracks (elbowroom.experiments.tracks schema)
    file = "tracks.csv"               # CSV or NPZ, relative to this file, or a ROS 2 bag
    # topic = "/body_tracking_data"   # with a bag: PoseArray or MarkerArray topic
    segments = [["shoulder", "elbow"], ["elbow", "hand"]]   # point-id pairs
    timeout = 0.2                     # s; older measurements count as missing

Plausibility bounds (each refusal names the field): ``filter.dt`` in
[:data:`MIN_DT`, :data:`MAX_DT`] s and ``pole * dt`` >= ``filter.MIN_M``; robot
lengths and joint limits as :class:`~elbowroom.Robot` checks them (lengths <= 10 m, joint
speeds in [1e-3, 100] rad/s);
``avoider.preferred`` in [-pi, pi] rad; ``task.rides`` and human-arm ``*_turns`` at
most one turn per :data:`MIN_SAMPLES_PER_TURN` samples; human-arm lengths <=
:data:`MAX_ARM_LENGTH` m and angles within +-:data:`MAX_ARM_ANGLE` rad; coordinates
within +-1e6 m; at most :data:`MAX_OBSTACLES` obstacle elements, tracks included.

Defaults are the paper's (filter, safety volume of
:mod:`elbowroom.experiments.scenarios`, method "paper", arm angle 0, ELBOW_UP).
``examples/paper.toml`` reproduces :func:`~elbowroom.experiments.scenarios.paper_experiment`.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np

from .._checks import MAX_COORDINATE, ORTHONORMAL_TOL
from .._safeio import regular_file
from ..control.avoider import Avoider
from ..control.filter import MIN_M
from ..errors import ConfigError
from ..kinematics.closed_form import ELBOW_UP
from ..kinematics.robot import Robot
from ..safety.volume import SafetyVolume
from .scenarios import (
    PAPER_DT,
    PAPER_POLE,
    PAPER_R_MAX,
    PAPER_R_MIN,
    TOOL_DOWN,
    HumanArm,
    Scenario,
    circle_poses,
)

__all__ = [
    "MAX_CONFIG_BYTES",
    "MAX_OBSTACLES",
    "MAX_SAMPLES",
    "load_scenario",
    "scenario_from_dict",
]

#: Largest scenario file read (1 MiB: a 1000-pose "poses" task is ~100 kB).
MAX_CONFIG_BYTES = 1 << 20
#: Largest number of samples (a 2-hour run at 30 Hz; keeps memory < ~1 GB).
MAX_SAMPLES = 200_000
#: Largest number of obstacle elements (segments + points + 2 per human arm + tracks).
MAX_OBSTACLES = 256
#: Minimum total path length of a waypoint task, m (below it the polyline is a point).
MIN_PATH_LENGTH = 1e-9
#: Sample time bounds, s: 1e-5 s (100 kHz) is 25x faster than any arm controller (KUKA
#: FRI runs at 1 kHz at most); above 1 s a moving human arm (~1 m/s) is not followed.
#: Outside them the filter divides by zero (1e-300) or the times overflow (1e308).
MIN_DT, MAX_DT = 1e-5, 1.0
#: Largest human-arm dimension (base_radius, upper_length, fore_length), m: an adult's
#: upper arm is ~0.32 m; 2 m admits a tracked tool or pole held by the person.
MAX_ARM_LENGTH = 2.0
#: Largest angle of a human-arm law (shoulder/elbow range and offset), rad.
MAX_ARM_ANGLE = 2.0 * math.pi
#: At least this many samples per turn of a circle task or a human-arm law: fewer
#: alias the motion (a "circle" of 1e300 turns is rounding noise).
MIN_SAMPLES_PER_TURN = 4

_TOP = {
    "name", "description", "robot", "task", "filter", "safety", "avoider", "obstacles", "ssm"
}  # fmt: skip
_ROBOT = {"preset", "name", "lengths", "lower", "upper", "max_speed"}
_PRESETS = {"iiwa7": Robot.iiwa7, "iiwa14": Robot.iiwa14}
_TASK = {
    "circle": {"type", "centre", "radius", "rides", "samples", "normal", "start", "orientation"},
    "waypoints": {"type", "positions", "samples", "orientation"},
    "poses": {"type", "poses"},
}
_ARM_REQUIRED = (
    "base",
    "base_radius",
    "base_turns",
    "shoulder_range",
    "shoulder_offset",
    "shoulder_turns",
    "elbow_range",
    "elbow_offset",
    "elbow_turns",
)
_ARM = {*_ARM_REQUIRED, "name", "upper_length", "fore_length", "radius"}


# ---------------------------------------------------------------------- primitives
def _show(value) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _table(value, field: str, allowed: set[str], required=()) -> dict:
    if not isinstance(value, dict):
        raise ConfigError(field or "file", f"expected a table, got {_show(value)}")
    unknown = sorted(set(value) - allowed)
    if unknown:
        key = unknown[0]
        where = f"{field}.{key}" if field else key
        raise ConfigError(where, f"unknown key (allowed: {', '.join(sorted(allowed))})")
    for key in required:
        if key not in value:
            where = f"{field}.{key}" if field else key
            raise ConfigError(where, "is required")
    return value


def _number(value, field: str, *, low=None, low_open=False, integer=False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        kind = "an integer" if integer else "a number"
        raise ConfigError(field, f"expected {kind}, got {_show(value)}")
    if integer and not isinstance(value, int):
        raise ConfigError(field, f"expected an integer, got {_show(value)}")
    x = float(value)
    if not math.isfinite(x):
        raise ConfigError(field, f"must be finite, got {_show(value)}")
    if low is not None and (x < low or (low_open and x == low)):
        raise ConfigError(field, f"must be {'>' if low_open else '>='} {low}, got {_show(value)}")
    return x


def _integer(value, field: str, low: int, high: int) -> int:
    x = int(_number(value, field, integer=True))
    if not low <= x <= high:
        raise ConfigError(field, f"must be an integer in [{low}, {high}], got {_show(value)}")
    return x


def _string(value, field: str, choices=None) -> str:
    if not isinstance(value, str):
        raise ConfigError(field, f"expected a string, got {_show(value)}")
    if choices is not None and value not in choices:
        raise ConfigError(field, f"expected one of {sorted(choices)}, got {_show(value)}")
    return value


def _array(value, field: str, shape: tuple) -> np.ndarray:
    """Nested lists of numbers of the given shape (None: any length >= 1) -> float array."""

    def walk(v, depth, where):
        if depth == len(shape):
            x = _number(v, where)
            if abs(x) > MAX_COORDINATE:  # no cell is 1000 km wide; keeps squares finite
                raise ConfigError(where, f"must be within +-{MAX_COORDINATE:g}, got {_show(v)}")
            return x
        if not isinstance(v, list):
            raise ConfigError(
                field, f"expected an array of shape {_shape_text(shape)}, got {_show(value)}"
            )
        want = shape[depth]
        if (want is None and not v) or (want is not None and len(v) != want):
            raise ConfigError(
                field,
                f"expected an array of shape {_shape_text(shape)}, got"
                f" {len(v)} entries at depth {depth} in {_show(value)}",
            )
        return [walk(x, depth + 1, f"{where}[{k}]") for k, x in enumerate(v)]

    # Every level's length is checked, so the nested lists are rectangular.
    return np.array(walk(value, 0, field), dtype=float).reshape(
        tuple(len(value) if s is None else s for s in shape)
    )


def _shape_text(shape) -> str:
    parts = ["N" if s is None else str(s) for s in shape]
    return "(" + ", ".join(parts) + ("," if len(parts) == 1 else "") + ")"


def _rotation(value, field: str) -> np.ndarray:
    r = _array(value, field, (3, 3))
    err = float(np.abs(r.T @ r - np.eye(3)).max())
    if err > ORTHONORMAL_TOL or np.linalg.det(r) < 0.0:
        raise ConfigError(
            field,
            f"expected a rotation matrix (orthonormal, det +1), got"
            f" {_show(value)} (max |R^T R - I| = {err:.3g})",
        )
    return r


def _unit(value, field: str) -> np.ndarray:
    v = _array(value, field, (3,))
    n = float(np.linalg.norm(v))
    if n == 0.0:
        raise ConfigError(field, f"must be a non-zero vector, got {_show(value)}")
    return v / n


# ---------------------------------------------------------------------- sections
#: Robot's length fields, in the order of ``robot.lengths``.
_LENGTH_FIELDS = ("d_bs", "d_se", "d_ew", "d_wf")


def _robot(d) -> Robot:
    """The ``[robot]`` table as a :class:`Robot`; its checks are the Robot's own, with the
    fields named as in the file (``robot.lower``, ``robot.lengths`` and its index)."""
    d = _table(d, "robot", _ROBOT)
    preset = d.get("preset")
    if preset is not None:
        base = _PRESETS[_string(preset, "robot.preset", set(_PRESETS))]()
    else:
        missing = [k for k in ("lengths", "lower", "upper", "max_speed") if k not in d]
        if missing:
            raise ConfigError(
                f"robot.{missing[0]}",
                "is required without a preset (or set robot.preset to 'iiwa7' or 'iiwa14')",
            )
        base = None
    lengths = (
        _array(d["lengths"], "robot.lengths", (4,)) if "lengths" in d else np.array(base.geometry)
    )
    limits = {
        key: _array(d[key], f"robot.{key}", (7,)) if key in d else np.array(getattr(base, key))
        for key in ("lower", "upper", "max_speed")
    }
    name = (
        _string(d["name"], "robot.name")
        if "name" in d
        else (base.name if base is not None else "custom SRS arm")
    )
    try:
        return Robot(name, *lengths.tolist(), limits["lower"], limits["upper"], limits["max_speed"])
    except ConfigError as exc:
        message = str(exc).split(": ", 1)[1]
        if exc.field in _LENGTH_FIELDS:
            k = _LENGTH_FIELDS.index(exc.field)
            raise ConfigError("robot.lengths", f"index {k} ({exc.field}): {message}") from None
        raise ConfigError(f"robot.{exc.field}", message) from None


def _task(d) -> np.ndarray:
    if not isinstance(d, dict):
        raise ConfigError("task", f"expected a table, got {_show(d)}")
    kind = _string(d.get("type", "circle"), "task.type", set(_TASK))
    d = _table(d, "task", _TASK[kind])
    if kind == "poses":
        if "poses" not in d:
            raise ConfigError("task.poses", "is required for task.type = 'poses'")
        if not isinstance(d["poses"], list) or len(d["poses"]) > MAX_SAMPLES:
            raise ConfigError(
                "task.poses",
                f"expected a list of at most {MAX_SAMPLES} 4x4 poses, got {_show(d['poses'])}",
            )
        poses = _array(d["poses"], "task.poses", (None, 4, 4))
        for i, p in enumerate(poses):
            if np.abs(p[3] - [0.0, 0.0, 0.0, 1.0]).max() > ORTHONORMAL_TOL:
                raise ConfigError(
                    f"task.poses[{i}]", f"last row must be [0, 0, 0, 1], got {p[3].tolist()}"
                )
            _rotation(p[:3, :3].tolist(), f"task.poses[{i}]")
        return poses
    samples = _integer(d.get("samples", 1000), "task.samples", 2, MAX_SAMPLES)
    rot = _rotation(d["orientation"], "task.orientation") if "orientation" in d else TOOL_DOWN
    if kind == "circle":
        for key in ("centre", "radius"):
            if key not in d:
                raise ConfigError(f"task.{key}", "is required for task.type = 'circle'")
        centre = _array(d["centre"], "task.centre", (3,))
        radius = _number(d["radius"], "task.radius", low=0.0, low_open=True)
        rides = _number(d.get("rides", 1.0), "task.rides", low=0.0, low_open=True)
        if rides > samples / MIN_SAMPLES_PER_TURN:
            raise ConfigError(
                "task.rides",
                f"at most {samples / MIN_SAMPLES_PER_TURN:g} turns ({MIN_SAMPLES_PER_TURN}"
                f" samples per turn, {samples} samples), got {_show(d.get('rides'))}",
            )
        normal = _unit(d.get("normal", [0.0, 0.0, 1.0]), "task.normal")
        start = _array(d.get("start", [1.0, 0.0, 0.0]), "task.start", (3,))
        if np.linalg.norm(start - np.dot(start, normal) * normal) < 1e-9 * max(
            1.0, float(np.linalg.norm(start))
        ):
            raise ConfigError(
                "task.start", f"must not be parallel to task.normal, got {_show(d.get('start'))}"
            )
        return circle_poses(centre, radius, rides, samples, rot, normal, start)
    if "positions" not in d:
        raise ConfigError("task.positions", "is required for task.type = 'waypoints'")
    if not isinstance(d["positions"], list) or not 2 <= len(d["positions"]) <= MAX_SAMPLES:
        raise ConfigError(
            "task.positions",
            f"expected 2 to {MAX_SAMPLES} points [x, y, z], got {_show(d['positions'])}",
        )
    pts = _array(d["positions"], "task.positions", (None, 3))
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] < MIN_PATH_LENGTH:
        raise ConfigError(
            "task.positions", f"the waypoints span no distance, got {_show(d['positions'])}"
        )
    u = np.linspace(0.0, s[-1], samples)
    pos = np.stack([np.interp(u, s, pts[:, k]) for k in range(3)], axis=-1)
    poses = np.zeros((samples, 4, 4))
    poses[:, :3, :3] = rot
    poses[:, :3, 3] = pos
    poses[:, 3, 3] = 1.0
    return poses


def _tracks(d, n: int, dt: float, base_dir, budget: int = MAX_OBSTACLES):
    """Recorded tracks (:mod:`elbowroom.experiments.tracks`) sampled at the scenario's instants.

    ``budget`` is the number of obstacle elements left (:data:`MAX_OBSTACLES` minus the
    static ones), checked before the tracks are sampled.
    """
    from .tracks import load_tracks

    d = _table(d, "obstacles.tracks", {"file", "segments", "timeout", "topic"}, ("file",))
    name = _string(d["file"], "obstacles.tracks.file")
    path = Path(name) if base_dir is None or Path(name).is_absolute() else Path(base_dir) / name
    pairs = d.get("segments", [])
    if not isinstance(pairs, list) or not all(
        isinstance(pr, list) and len(pr) == 2 and all(isinstance(x, str) for x in pr)
        for pr in pairs
    ):
        raise ConfigError(
            "obstacles.tracks.segments", f"expected pairs of point ids, got {_show(pairs)}"
        )
    timeout = (
        _number(d["timeout"], "obstacles.tracks.timeout", low=0.0, low_open=True)
        if "timeout" in d
        else math.inf
    )
    topic = _string(d["topic"], "obstacles.tracks.topic") if "topic" in d else None
    tracks = load_tracks(path, topic=topic)
    in_pairs = {x for pr in pairs for x in pr}
    k = len(pairs) + sum(1 for i in tracks.ids if i not in in_pairs)
    if k > budget:
        raise ConfigError(
            "obstacles.tracks",
            f"at most {MAX_OBSTACLES} obstacle elements in all, {budget} left for the tracks;"
            f" {name} gives {k} ({len(tracks.ids)} point ids)",
        )
    pairs = [tuple(pr) for pr in pairs]
    obs, _, names = tracks.sample(np.arange(n) * dt, pairs, timeout)
    radius = tracks.element_radius(pairs) if tracks.radius is not None else None
    return obs, tuple(f"track {nm}" for nm in names), radius


def _obstacles(d, n: int, dt: float, base_dir=None):
    d = _table(
        d,
        "obstacles",
        {"points", "segments", "human_arms", "tracks", "points_radius", "segments_radius"},
    )
    arms = d.get("human_arms", [])
    if not isinstance(arms, list):
        raise ConfigError("obstacles.human_arms", f"expected an array of tables, got {_show(arms)}")
    points = (
        _array(d["points"], "obstacles.points", (None, 3))
        if d.get("points")
        else (np.empty((0, 3)))
    )
    segs = (
        _array(d["segments"], "obstacles.segments", (None, 2, 3))
        if d.get("segments")
        else np.empty((0, 2, 3))
    )
    if len(points) + len(segs) + 2 * len(arms) > MAX_OBSTACLES:
        raise ConfigError(
            "obstacles",
            f"at most {MAX_OBSTACLES} obstacle elements, got"
            f" {len(points) + len(segs) + 2 * len(arms)}",
        )
    human = []
    for k, a in enumerate(arms):
        f = f"obstacles.human_arms[{k}]"
        a = _table(a, f, _ARM, _ARM_REQUIRED)
        kw = {"base": tuple(_array(a["base"], f"{f}.base", (3,)).tolist())}
        for key in _ARM_REQUIRED[1:]:
            kw[key] = _number(a[key], f"{f}.{key}", low=0.0 if key == "base_radius" else None)
            if key.endswith("turns") and abs(kw[key]) > n / MIN_SAMPLES_PER_TURN:
                raise ConfigError(
                    f"{f}.{key}",
                    f"at most {n / MIN_SAMPLES_PER_TURN:g} turns ({MIN_SAMPLES_PER_TURN} samples"
                    f" per turn, {n} samples), got {_show(a[key])}",
                )
            if key.endswith(("range", "offset")) and abs(kw[key]) > MAX_ARM_ANGLE:
                raise ConfigError(
                    f"{f}.{key}", f"must be within +-{MAX_ARM_ANGLE:.6g} rad, got {_show(a[key])}"
                )
        for key in ("upper_length", "fore_length"):
            if key in a:
                kw[key] = _number(a[key], f"{f}.{key}", low=0.0, low_open=True)
        for key in ("base_radius", "upper_length", "fore_length"):
            if kw.get(key, 0.0) > MAX_ARM_LENGTH:
                raise ConfigError(
                    f"{f}.{key}", f"must be at most {MAX_ARM_LENGTH:g} m, got {_show(a[key])}"
                )
        name = _string(a["name"], f"{f}.name") if "name" in a else f"arm{k + 1}"
        arm_radius = _number(a.get("radius", 0.0), f"{f}.radius", low=0.0)
        human.append((name, HumanArm(**kw), arm_radius))
    given = any(k in d for k in ("points_radius", "segments_radius")) or any(
        "radius" in a for a in arms
    )
    seg_r = _radii(d, "segments_radius", len(segs))
    pt_r = _radii(d, "points_radius", len(points))
    t = np.arange(n) * dt
    parts, names, radii = [], [], []
    for name, arm, arm_radius in human:
        parts.append(arm.segments(t, n * dt))
        names += [f"{name} upper", f"{name} fore"]
        radii += [arm_radius, arm_radius]
    if len(segs):
        parts.append(np.broadcast_to(segs, (n, *segs.shape)))
        names += [f"segment {k}" for k in range(len(segs))]
        radii += seg_r
    if len(points):
        pp = np.repeat(points[:, None, :], 2, axis=1)
        parts.append(np.broadcast_to(pp, (n, *pp.shape)))
        names += [f"point {k}" for k in range(len(points))]
        radii += pt_r
    if "tracks" in d:
        budget = MAX_OBSTACLES - len(points) - len(segs) - 2 * len(arms)
        tr, tr_names, tr_radius = _tracks(d["tracks"], n, dt, base_dir, budget)
        parts.append(tr)
        names += list(tr_names)
        given = given or tr_radius is not None
        radii += [0.0] * len(tr_names) if tr_radius is None else tr_radius.tolist()
    obstacles = np.concatenate(parts, axis=1) if parts else np.empty((n, 0, 2, 3))
    radius = np.asarray(radii, dtype=float) if given else None  # None: today's zero radius
    return np.ascontiguousarray(obstacles, dtype=float), tuple(names), radius


def _radii(d, key: str, count: int) -> list:
    """``obstacles.<key>``: one radius (m, >= 0) per static element, default zeros."""
    if key not in d:
        return [0.0] * count
    values = d[key]
    if not isinstance(values, list) or len(values) != count:
        raise ConfigError(f"obstacles.{key}", f"expected {count} radii (m), got {_show(values)}")
    return [_number(v, f"obstacles.{key}[{k}]", low=0.0) for k, v in enumerate(values)]


# ---------------------------------------------------------------------- public
def scenario_from_dict(d: dict, *, default_name: str = "custom", base_dir=None) -> Scenario:
    """Build a :class:`~elbowroom.experiments.scenarios.Scenario` from a parsed scenario table.

    The avoider method is stored in ``scenario.meta["method"]``; an ``[ssm]`` table
    (:meth:`elbowroom.ssm.SSMParameters.from_dict`, every field optional) in
    ``scenario.meta["ssm"]`` (``simulate`` then runs supervised).

    Raises
    ------
    ConfigError
        Naming the dotted field and the value received; nothing is built before
        the whole table is valid.

    Examples
    --------
    >>> sc = scenario_from_dict({"task": {"centre": [0.4, -0.2, 0.2], "radius": 0.2,
    ...                                   "samples": 50}})
    >>> sc.n_steps, sc.pole, sc.meta["method"]
    (50, 0.2, 'paper')
    >>> scenario_from_dict({"task": {"radius": 0.2, "centre": [0, 0, 0]}, "filer": {}})
    Traceback (most recent call last):
    ...
    elbowroom.errors.ConfigError: filer: unknown key (allowed: avoider, description, ...
    """
    d = _table(d, "", _TOP, ("task",))
    name = _string(d.get("name", default_name), "name")
    description = _string(d.get("description", ""), "description")
    robot = _robot(d.get("robot", {"preset": "iiwa7"}))
    poses = _task(d["task"])
    f = _table(d.get("filter", {}), "filter", {"pole", "dt"})
    pole = _number(f.get("pole", PAPER_POLE), "filter.pole", low=0.0, low_open=True)
    dt = _number(f.get("dt", PAPER_DT), "filter.dt", low=0.0, low_open=True)
    if not MIN_DT <= dt <= MAX_DT:
        raise ConfigError("filter.dt", f"must be in [{MIN_DT:g}, {MAX_DT:g}] s, got {_show(dt)}")
    if pole * dt < MIN_M:
        raise ConfigError(
            "filter.pole",
            f"pole * dt = {pole * dt:.3g} is below {MIN_M:g} (filter.MIN_M: the filter would"
            f" never settle), got pole = {_show(pole)}",
        )
    s = _table(d.get("safety", {}), "safety", {"r_min", "r_max"})
    r_min = _number(s.get("r_min", PAPER_R_MIN), "safety.r_min", low=0.0)
    r_max = _number(s.get("r_max", PAPER_R_MAX), "safety.r_max", low=0.0, low_open=True)
    if r_min > r_max:
        raise ConfigError("safety.r_min", f"must be <= safety.r_max ({r_max}), got {r_min}")
    a = _table(d.get("avoider", {}), "avoider", {"method", "preferred", "config"})
    method = _string(a.get("method", "paper"), "avoider.method", set(Avoider.METHODS))
    preferred = _number(a.get("preferred", 0.0), "avoider.preferred")
    if abs(preferred) > math.pi:
        raise ConfigError(
            "avoider.preferred",
            f"an arm angle in [-pi, pi] rad, got {_show(a.get('preferred'))}",
        )
    config = _integer(a.get("config", ELBOW_UP), "avoider.config", 0, 7)
    n = len(poses)
    obstacles, names, radius = _obstacles(d.get("obstacles", {}), n, dt, base_dir)
    ssm = None
    if "ssm" in d:  # speed and separation monitoring: simulate runs supervised
        from ..ssm.parameters import SSMParameters

        ssm = SSMParameters.from_dict(d["ssm"])
    # Everything is valid: build the scenario.
    return Scenario(
        name=name,
        robot=robot,
        dt=dt,
        poses=poses,
        obstacles=obstacles,
        safety=SafetyVolume(r_min, r_max),
        pole=pole,
        config=config,
        preferred=preferred,
        obstacle_names=names,
        description=description,
        meta={"duration": n * dt, "method": method, **({"ssm": ssm} if ssm else {})},
        obstacle_radius=radius,
    )


def load_scenario(path) -> Scenario:
    """Read and validate a TOML scenario file (see the module docstring).

    Raises
    ------
    ConfigError
        ``file`` for an unreadable, oversized or malformed file; the dotted field
        otherwise.
    """
    p = Path(path)
    regular_file(p, "file")  # a FIFO or device would block or never end
    try:
        with p.open("rb") as fh:
            raw = fh.read(MAX_CONFIG_BYTES + 1)
    except OSError as exc:
        raise ConfigError("file", f"cannot read {str(p)!r}: {exc.strerror or exc}") from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError("file", f"{str(p)!r} is larger than {MAX_CONFIG_BYTES} bytes")
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ConfigError("file", f"{str(p)!r} is not UTF-8 text ({exc.reason})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError("file", f"{str(p)!r} is not valid TOML: {exc}") from None
    return scenario_from_dict(data, default_name=p.stem, base_dir=p.parent)
