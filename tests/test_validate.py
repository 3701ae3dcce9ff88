"""Validation on the URDF robot: replay tracking, mesh distances, the validate command."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from elbowroom import InputError, Robot
from elbowroom.experiments.scenarios import circle_poses, paper_experiment
from elbowroom.experiments.simulation import run_batch

pybullet = pytest.importorskip("pybullet", reason="pybullet (extra 'validation') is not installed")
pybullet_data = pytest.importorskip("pybullet_data", reason="pybullet_data is not installed")

from elbowroom.validation import _bullet, command, render  # noqa: E402
from elbowroom.validation import replay as validate  # noqa: E402

#: Tracking required of a replay whose speed limits do not bind (the issue's bound).
TRACK_TOL = 1e-5
#: Mesh distance vs the hand-derived value: GJK's accuracy on a float32 convex hull.
MESH_TOL = 1e-4
#: The flange is where link_7's mesh ends: its top face is 21 um proud of 0.045 m.
STL_TOL = 5e-5
SHORT = 60


def stl_vertices(path) -> np.ndarray:
    """Vertices (M, 3) of a binary STL file, m."""
    data = open(path, "rb").read()
    n = int(np.frombuffer(data[80:84], np.uint32)[0])
    rec = np.frombuffer(
        data[84 : 84 + 50 * n],
        dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]),
    )
    return rec["v"].reshape(-1, 3).astype(float)


@pytest.fixture(scope="module")
def short_run():
    """A short paper run on the R820 geometry (the URDF's)."""
    return run_batch(paper_experiment(n_samples=SHORT).replace(robot=Robot.iiwa14()))


def test_replay_tracks_slow_trajectory():
    robot = Robot.iiwa14()
    n, dt = 100, 0.06
    poses = circle_poses((0.5, -0.1, 0.4), 0.05, 1, n)  # 0.26 m in 6 s
    alpha = 1.0 + 0.3 * np.sin(2 * np.pi * np.arange(n) / n)
    sol = robot.ik(poses, alpha, 2)
    assert np.all(sol.ok) and np.all(sol.within_limits)
    speed = np.abs(np.diff(sol.q, axis=0)) / dt
    assert (speed / robot.max_speed).max() < 0.25  # the speed limits do not bind
    rep = validate.replay(sol.q, dt, robot)
    pos, rot = validate._pose_errors(rep.flange, poses)
    assert pos.max() <= TRACK_TOL, pos.max()
    assert rot.max() <= TRACK_TOL, rot.max()
    # link_7 frame (urdf_link7 model): same motion, 0.045 m shorter flange.
    link7 = validate.replay(sol.q, dt, Robot.iiwa14(urdf_link7=True))
    fk7 = Robot.iiwa14(urdf_link7=True).fk(sol.q)
    assert validate._pose_errors(link7.flange, fk7)[0].max() <= TRACK_TOL


def test_speed_limit_binds():
    """A step beyond one sample's reach at the speed limit is clamped to the limit."""
    robot = Robot.iiwa14()
    q = np.zeros((3, 7))
    q[1:, 0] = 1.0  # 1 rad in 0.06 s: 16.7 rad/s, far above A1's 1.48 rad/s
    rep = validate.replay(q, 0.06, robot)
    moved = rep.q[1, 0] - rep.q[0, 0]
    assert moved == pytest.approx(robot.max_speed[0] * 0.06, rel=1e-2)


def test_flange_is_end_of_link7_mesh():
    verts = stl_vertices(f"{pybullet_data.getDataPath()}/kuka_iiwa/meshes/link_7.stl")
    assert verts[:, 2].max() == pytest.approx(_bullet.FLANGE_FROM_LINK7, abs=STL_TOL)


@pytest.mark.parametrize("gap", [0.01, 0.05, 0.2])
def test_mesh_distance_hand_placed(gap):
    """A vertical capsule above the upright arm's flange: distance = gap - hull margin."""
    robot = Robot.iiwa14()
    verts = stl_vertices(f"{pybullet_data.getDataPath()}/kuka_iiwa/meshes/link_7.stl")
    top = robot.d_bs + robot.d_se + robot.d_ew + 0.081 + verts[:, 2].max()  # q = 0: upright
    radius = 0.045
    bottom = top + gap + radius  # lowest point of the segment (capsule axis)
    seg = np.array([[[0.0, 0.0, bottom], [0.0, 0.0, bottom + 0.3]]])
    rep = validate.replay(np.zeros((1, 7)), 0.06, robot, obstacles=seg[None], capsule_radius=radius)
    d = rep.distance[0, :, 0]
    assert d.argmin() == 7  # link_7
    assert d[7] == pytest.approx(gap - _bullet.COLLISION_MARGIN, abs=MESH_TOL)
    # The closest point on the robot lies on the flange face (within the margin).
    assert rep.on_robot[0, 7, 0, 2] == pytest.approx(top + _bullet.COLLISION_MARGIN, abs=MESH_TOL)


def test_point_obstacle_is_a_sphere():
    robot = Robot.iiwa14()
    top = robot.d_bs + robot.d_se + robot.d_ew + 0.081 + _bullet.FLANGE_FROM_LINK7
    p = np.array([0.0, 0.0, top + 0.1])
    seg = np.stack([p, p])[None, None]
    rep = validate.replay(np.zeros((1, 7)), 0.06, robot, obstacles=seg, capsule_radius=0.02)
    assert rep.distance[0, 7, 0] == pytest.approx(0.08 - _bullet.COLLISION_MARGIN, abs=MESH_TOL)


def test_validate_writes_outputs(short_run, tmp_path):
    out = validate.validate_run(short_run, tmp_path)
    for name in out["files"]:
        assert (tmp_path / name).is_file(), name
    saved = json.loads((tmp_path / "validation.json").read_text())
    assert saved["samples"] == SHORT
    assert saved["resolved"] is False
    assert len(saved["mesh"]["per_link"]) == 8
    assert saved["mesh"]["closest_link"] in _bullet.LINK_NAMES
    assert "R820" in saved["urdf"]
    md = (tmp_path / "links.md").read_text().splitlines()
    assert len(md) == 2 + 8
    arrays = np.load(tmp_path / "validation.npz")
    assert arrays["mesh_distance"].shape == (SHORT, 8, 4)
    share = (arrays["position_error"] > 1e-3).mean()
    assert saved["tracking"]["share_position_above_1mm"] == pytest.approx(share)
    # 5 rides in 60 samples are faster than the joints: the step never commands beyond
    # the speed limits (it catches up at the limits), so the pose is not tracked.
    assert saved["speed_limits"]["commanded_share_above"] == 0.0
    assert saved["tracking"]["share_position_above_1mm"] > 0.0
    assert saved["speed_limits"]["achieved_share_above"] == 0.0


def test_iiwa7_run_is_resolved():
    rec = run_batch(paper_experiment(n_samples=20))
    out = validate.validate_run(rec)
    assert out["resolved"] is True
    assert out["run_geometry_m"] == list(Robot.iiwa7().geometry)
    assert "files" not in out


def test_link7_run_compares_link7(short_run):
    rec = run_batch(paper_experiment(n_samples=10).replace(robot=Robot.iiwa14(urdf_link7=True)))
    out = validate.validate_run(rec)
    assert out["geometry_m"][3] == pytest.approx(0.081)
    assert out["settings"]["compared_frame"].startswith("flange: link_7 + 0.000")


def test_run_without_obstacles():
    rec = run_batch(paper_experiment(n_samples=10).replace(robot=Robot.iiwa14()))
    rec.obstacles = rec.obstacles[:, :0]
    out = validate.validate_run(rec)
    assert out["mesh"] is None


def test_load_run_errors(tmp_path):
    with pytest.raises(InputError, match=r"run: expected a RunRecord.*'nope'"):
        validate.load_run("nope")
    with pytest.raises(InputError, match="run: expected a RunRecord, a path"):
        validate.load_run(42)
    rec = run_batch(paper_experiment(n_samples=5))
    with pytest.raises(InputError, match="robot: the URDF has R820 lengths"):
        validate.load_run(rec, Robot.iiwa7())
    with pytest.raises(InputError, match="robot: expected a Robot"):
        validate.load_run(rec, "iiwa14")
    path = rec.save_npz(tmp_path / "run.npz")
    loaded, robot, notes = validate.load_run(tmp_path)  # a directory holding run.npz
    assert loaded.n_steps == 5 and robot.name == "LBR iiwa 14 R820"
    assert notes[0].startswith(f"source: {path}")


def test_argument_errors():
    with pytest.raises(InputError, match="q: expected shape"):
        validate.replay(np.zeros((0, 7)), 0.06)
    with pytest.raises(InputError, match="substeps"):
        validate.replay(np.zeros((2, 7)), 0.06, substeps=0)
    with pytest.raises(InputError, match="obstacles: expected shape"):
        validate.replay(np.zeros((2, 7)), 0.06, obstacles=np.zeros((3, 1, 2, 3)))
    with pytest.raises(InputError, match="capsule_radius: must be > 0"):
        validate.validate_run("paper", capsule_radius=0.0)


def test_renders(short_run, tmp_path):
    paths = render.render_real(short_run, [0, 30], tmp_path, width=160, height=120)
    assert [p.name for p in paths] == ["real_0000.png", "real_0030.png"]
    import imageio.v3 as iio

    img = iio.imread(paths[1])
    assert img.ndim == 3 and img.shape[1] == 160
    assert img.std() > 10  # not a blank frame
    gif = render.real_animation(short_run, tmp_path / "a.gif", 20, width=96, height=72)
    assert gif.is_file()
    with pytest.raises(InputError, match="iterations: expected indices"):
        render.render_real(short_run, [SHORT], tmp_path)
    with pytest.raises(InputError, match="stride: expected an integer >= 1"):
        render.real_animation(short_run, tmp_path / "a.gif", 0)
    with pytest.raises(InputError, match=r"path: expected a \.gif or \.mp4"):
        render.real_animation(short_run, tmp_path / "a.avi", 5)


def _parser():
    parser = argparse.ArgumentParser(prog="elbowroom")
    command.register(parser.add_subparsers(dest="command"))
    return parser


def test_cli(short_run, tmp_path, capsys):
    path = short_run.save_npz(tmp_path / "run.npz")
    args = _parser().parse_args(["validate", str(path), "--stride", "0", "--iterations", "3"])
    assert args.func(args) == 0
    assert (tmp_path / "validation" / "validation.json").is_file()
    assert (tmp_path / "validation" / "real_0003.png").is_file()
    assert "mesh: min" in capsys.readouterr().out
    bad = _parser().parse_args(["validate", str(tmp_path / "missing.npz")])
    assert bad.func(bad) == 2
    assert "run: expected" in capsys.readouterr().err
    again = _parser().parse_args(["validate", str(path), "--stride", "0"])
    assert again.func(again) == 2  # the folder holds the first run: refused, kept
    err = capsys.readouterr().err
    assert "validation' is not empty" in err and "pass --overwrite" in err
    assert (tmp_path / "validation" / "real_0003.png").is_file()
    bad = _parser().parse_args(["validate", str(path), "--iterations", "a,b", "--overwrite"])
    assert bad.func(bad) == 2
    assert "--iterations" in capsys.readouterr().err
