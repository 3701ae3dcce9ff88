"""TOML scenario files: the paper example, every section, every validation error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from elbowroom.errors import ConfigError
from elbowroom.experiments.config import (
    MAX_CONFIG_BYTES,
    MAX_OBSTACLES,
    load_scenario,
    scenario_from_dict,
)
from elbowroom.experiments.scenarios import TOOL_DOWN, paper_experiment

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "paper.toml"
#: The example writes the paper's millimetres as metres by hand; the scenario module
#: multiplies by 1e-3. Both round to the same double here, but allow an ulp or so.
EXACT = 1e-12


def _base(**sections) -> dict:
    d = {"task": {"type": "circle", "centre": [0.4, -0.2, 0.2], "radius": 0.2, "samples": 20}}
    d.update(sections)
    return d


def _raises(d, field, match):
    with pytest.raises(ConfigError, match=match) as info:
        scenario_from_dict(d)
    assert info.value.field == field
    return info.value


# ---------------------------------------------------------------------- the paper example
def test_example_equals_paper_experiment():
    got = load_scenario(EXAMPLE)
    ref = paper_experiment()
    assert got.name == ref.name == "paper"
    assert got.description == ref.description
    assert got.n_steps == ref.n_steps
    np.testing.assert_allclose(got.poses, ref.poses, rtol=0, atol=EXACT)
    np.testing.assert_allclose(got.obstacles, ref.obstacles, rtol=0, atol=EXACT)
    assert got.obstacle_names == ref.obstacle_names
    assert got.dt == ref.dt and got.pole == ref.pole
    assert got.safety == ref.safety
    assert got.config == ref.config and got.preferred == ref.preferred
    assert got.robot.name == ref.robot.name
    assert got.robot.geometry == ref.robot.geometry
    for attr in ("lower", "upper", "max_speed"):
        np.testing.assert_array_equal(getattr(got.robot, attr), getattr(ref.robot, attr))
    assert got.meta["duration"] == ref.meta["duration"]
    assert got.meta["method"] == "paper"


def test_defaults_are_the_papers():
    sc = scenario_from_dict(_base())
    ref = paper_experiment()
    assert (sc.pole, sc.dt, sc.safety, sc.config, sc.preferred) == (
        ref.pole,
        ref.dt,
        ref.safety,
        ref.config,
        ref.preferred,
    )
    assert sc.robot.name == "LBR iiwa 7 R800"
    assert sc.obstacles.shape == (20, 0, 2, 3)
    np.testing.assert_array_equal(sc.poses[:, :3, :3], np.broadcast_to(TOOL_DOWN, (20, 3, 3)))
    assert sc.name == "custom"


# ---------------------------------------------------------------------- sections
def test_robot_preset_with_override_and_custom():
    sc = scenario_from_dict(_base(robot={"preset": "iiwa14", "max_speed": [1.0] * 7}))
    assert sc.robot.geometry == (0.36, 0.42, 0.40, 0.126)
    np.testing.assert_array_equal(sc.robot.max_speed, np.ones(7))
    custom = {
        "name": "arm",
        "lengths": [0.3, 0.4, 0.4, 0.1],
        "lower": [-2.0] * 7,
        "upper": [2.0] * 7,
        "max_speed": [1.5] * 7,
    }
    sc = scenario_from_dict(_base(robot=custom))
    assert sc.robot.name == "arm" and sc.robot.geometry == (0.3, 0.4, 0.4, 0.1)


def test_waypoints_constant_speed():
    task = {
        "type": "waypoints",
        "positions": [[0.5, 0, 0.3], [0.5, 0.3, 0.3], [0.2, 0.3, 0.3]],
        "samples": 13,
    }
    sc = scenario_from_dict({"task": task})
    pos = sc.poses[:, :3, 3]
    np.testing.assert_allclose(pos[0], [0.5, 0, 0.3], atol=EXACT)
    np.testing.assert_allclose(pos[-1], [0.2, 0.3, 0.3], atol=EXACT)
    np.testing.assert_allclose(pos[6], [0.5, 0.3, 0.3], atol=EXACT)  # the corner, halfway
    step = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    np.testing.assert_allclose(step[:6], 0.05, atol=EXACT)


def test_poses_task():
    pose = np.eye(4)
    pose[:3, :3] = TOOL_DOWN
    pose[:3, 3] = [0.5, 0.0, 0.3]
    sc = scenario_from_dict({"task": {"type": "poses", "poses": [pose.tolist()] * 3}})
    np.testing.assert_array_equal(sc.poses, np.broadcast_to(pose, (3, 4, 4)))


def test_static_obstacles_and_arms():
    arm = {
        "base": [0, -0.25, 0.5],
        "base_radius": 0.05,
        "base_turns": 1,
        "shoulder_range": 0.4,
        "shoulder_offset": 0.4,
        "shoulder_turns": 1,
        "elbow_range": 0.4,
        "elbow_offset": 0.0,
        "elbow_turns": 1,
        "name": "left",
    }
    obs = {
        "points": [[0.5, 0, 0.6]],
        "segments": [[[0.3, 0.3, 0.5], [0.6, 0.3, 0.5]]],
        "human_arms": [arm],
    }
    sc = scenario_from_dict(_base(obstacles=obs))
    assert sc.obstacles.shape == (20, 4, 2, 3)
    assert sc.obstacle_names == ("left upper", "left fore", "segment 0", "point 0")
    np.testing.assert_array_equal(sc.obstacles[:, 3], np.full((20, 2, 3), [0.5, 0, 0.6]))
    upper = np.linalg.norm(sc.obstacles[:, 0, 1] - sc.obstacles[:, 0, 0], axis=-1)
    np.testing.assert_allclose(upper, 0.3196, atol=EXACT)


# ---------------------------------------------------------------------- errors
def test_unknown_keys():
    _raises(_base(filer={}), "filer", "unknown key")
    _raises(_base(safety={"r_mn": 0.1}), "safety.r_mn", r"unknown key \(allowed: r_max, r_min\)")
    arm = {"base": [0, 0, 0.5], "colour": "red"}
    _raises(_base(obstacles={"human_arms": [arm]}), "obstacles.human_arms[0].colour", "unknown")
    _raises({"task": {"type": "poses", "poses": [], "radius": 1}}, "task.radius", "unknown key")


def test_non_finite_and_negative_numbers():
    _raises(_base(filter={"pole": float("nan")}), "filter.pole", "must be finite, got nan")
    _raises(_base(filter={"pole": -1.0}), "filter.pole", r"must be > 0.0, got -1.0")
    _raises(_base(filter={"pole": 0}), "filter.pole", r"must be > 0.0, got 0")
    _raises(_base(filter={"dt": float("inf")}), "filter.dt", "must be finite, got inf")
    _raises(_base(safety={"r_min": -0.1}), "safety.r_min", "must be >= 0.0, got -0.1")
    _raises(_base(filter={"pole": "fast"}), "filter.pole", "expected a number, got 'fast'")
    _raises(_base(filter={"pole": True}), "filter.pole", "expected a number, got True")
    bad = _base()
    bad["task"]["centre"] = [0.4, float("nan"), 0.2]
    _raises(bad, "task.centre[1]", "must be finite, got nan")


def test_r_min_above_r_max():
    _raises(
        _base(safety={"r_min": 0.3, "r_max": 0.2}),
        "safety.r_min",
        r"must be <= safety.r_max \(0.2\), got 0.3",
    )


def test_wrong_shapes():
    bad = _base()
    bad["task"]["centre"] = [0.4, 0.2]
    _raises(bad, "task.centre", r"expected an array of shape \(3,\), got 2 entries")
    bad = _base()
    bad["task"]["orientation"] = [[1, 0, 0], [0, 1, 0], [0, 0, 2]]
    _raises(bad, "task.orientation", "expected a rotation matrix")
    bad["task"]["orientation"] = [[1, 0, 0], [0, 1, 0], [0, 0, -1]]
    _raises(bad, "task.orientation", "det")
    _raises(
        _base(robot={"preset": "iiwa7", "lower": [0.0] * 6}),
        "robot.lower",
        r"shape \(7,\), got 6 entries",
    )
    _raises(
        _base(obstacles={"segments": [[[0, 0, 0], [1, 1]]]}),
        "obstacles.segments",
        r"shape \(N, 2, 3\)",
    )
    _raises(_base(obstacles={"points": [1, 2, 3]}), "obstacles.points", r"shape \(N, 3\)")
    _raises(
        {"task": {"type": "poses", "poses": [np.eye(3).tolist()]}},
        "task.poses",
        r"shape \(N, 4, 4\)",
    )
    bad_pose = np.eye(4)
    bad_pose[3, 0] = 1.0
    _raises({"task": {"type": "poses", "poses": [bad_pose.tolist()]}}, "task.poses[0]", "last row")
    _raises(_base(robot="iiwa7"), "robot", "expected a table, got 'iiwa7'")


def test_choices_and_ranges():
    _raises(_base(robot={"preset": "ur5"}), "robot.preset", "expected one of .* got 'ur5'")
    _raises(_base(avoider={"method": "magic"}), "avoider.method", "got 'magic'")
    _raises(_base(avoider={"config": 9}), "avoider.config", r"integer in \[0, 7\], got 9")
    _raises(_base(avoider={"config": 2.0}), "avoider.config", "expected an integer, got 2.0")
    bad = _base()
    bad["task"]["samples"] = 1
    _raises(bad, "task.samples", r"\[2, 200000\], got 1")
    _raises({"task": {"type": "spiral"}}, "task.type", "got 'spiral'")
    _raises({}, "task", "is required")
    _raises({"task": {"type": "circle", "radius": 0.1}}, "task.centre", "is required")
    _raises({"task": {"type": "waypoints"}}, "task.positions", "is required")
    _raises({"task": {"type": "poses"}}, "task.poses", "is required")
    _raises(_base(robot={"lengths": [0.3, 0.4, 0.4, 0.1]}), "robot.lower", "without a preset")
    _raises(
        _base(robot={"preset": "iiwa7", "lengths": [0.3, 0.0, 0.4, 0.1]}),
        "robot.lengths",
        r"index 1 \(d_se\): must be a positive finite length in m, got 0.0",
    )
    _raises(
        _base(robot={"preset": "iiwa7", "lower": [3.0] * 7}),
        "robot.lower",
        r"lower limit of joint 1 \(3\) must be below its upper limit",
    )
    _raises(
        _base(robot={"preset": "iiwa7", "max_speed": [0.0] * 7}),
        "robot.max_speed",
        "speed limit of joint 1 must be > 0",
    )
    arm = {"base": [0, 0, 0.5]}
    _raises(
        _base(obstacles={"human_arms": [arm]}), "obstacles.human_arms[0].base_radius", "is required"
    )
    _raises(_base(obstacles={"human_arms": {}}), "obstacles.human_arms", "array of tables")


def test_degenerate_geometry():
    bad = _base()
    bad["task"]["normal"] = [0, 0, 0]
    _raises(bad, "task.normal", "non-zero vector")
    bad["task"]["normal"] = [1, 0, 0]
    _raises(bad, "task.start", "parallel to task.normal")
    task = {"type": "waypoints", "positions": [[0.5, 0, 0.3], [0.5, 0, 0.3]]}
    _raises({"task": task}, "task.positions", "span no distance")
    _raises(
        {"task": {"type": "waypoints", "positions": [[0.5, 0, 0.3]]}},
        "task.positions",
        "expected 2 to",
    )


def test_too_many_obstacles():
    pts = [[1.0, 0.0, 0.0]] * (MAX_OBSTACLES + 1)
    _raises(_base(obstacles={"points": pts}), "obstacles", f"at most {MAX_OBSTACLES}")


def test_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="file: cannot read") as info:
        load_scenario(tmp_path / "missing.toml")
    assert info.value.field == "file"
    bad = tmp_path / "bad.toml"
    bad.write_text("[task\nradius = 1\n")
    with pytest.raises(ConfigError, match="is not valid TOML"):
        load_scenario(bad)
    bad.write_bytes(b"name = '\xff'\n")
    with pytest.raises(ConfigError, match="is not UTF-8"):
        load_scenario(bad)
    bad.write_bytes(b"#" * (MAX_CONFIG_BYTES + 1))
    with pytest.raises(ConfigError, match="larger than"):
        load_scenario(bad)
    good = tmp_path / "cell.toml"
    good.write_text(
        "[task]\ncentre = [0.4, -0.2, 0.2]\nradius = 0.2\nsamples = 10\n[filter]\npole = nan\n"
    )
    with pytest.raises(ConfigError, match=r"filter\.pole: must be finite, got nan"):
        load_scenario(good)
    good.write_text("[task]\ncentre = [0.4, -0.2, 0.2]\nradius = 0.2\nsamples = 10\n")
    assert load_scenario(good).name == "cell"  # default name: the file's stem
