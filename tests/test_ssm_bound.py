"""The SSM throughput bound (experiments.ssm_bound): a hand-computed stop in front of a
person, no people, brute force over every rate sequence of a short scene (distances
from the supervisor's own path, the closed-form IK and ssm.separation, not from the
bound's code), the wrist centre from the pose against the FK, and the errors."""

import itertools
import math

import numpy as np
import pytest

from elbowroom import InputError
from elbowroom.experiments.evaluate_ssm import CLOSER_TOL, WRIST_FLANGE
from elbowroom.experiments.randomized import random_scenario, scenario_seed
from elbowroom.experiments.ssm_bound import MAX_REFINE, _link_on_grid, throughput_bound
from elbowroom.kinematics.closed_form import IKStatus
from elbowroom.ssm import SSMParameters
from elbowroom.ssm.scaling import TaskPath
from elbowroom.ssm.separation import separation

P = SSMParameters()
#: S_p at rest of the default parameters: v_h T_r + C + Z_d + Z_r, m.
SP_REST = 2.0 * 0.15 + 0.0 + 0.05 + 0.01
#: Rounding of the grid's poses against TaskPath.pose and the FK, m.
POSE_TOL = 1e-12
#: Brute force: the bound's grid steps per cycle, and the rates tried per cycle (every
#: sequence of them: the grid's own rates).
REFINE = 8
RATES = tuple(i / REFINE for i in range(REFINE + 1))
#: Bound minus the brute force's best progress on the short scene, s (measured 0.009 s
#: at the default grid, 0.14 s at REFINE = 8: the creep scales with the grid step).
TIGHT = 0.02
#: Brute force: samples of the short scene (4 cycles: 9^4 sequences).
SHORT = 5


def _straight_scene(person_x: float, n: int = 40, speed: float = 0.2):
    """The flange moving along +x at ``speed`` (m/s), its z axis pointing down; a point
    person at ``person_x`` level with the middle of the wrist-flange link."""
    base = random_scenario(7, n_samples=n)
    d_wf = base.robot.geometry[3]
    rot = np.diag([1.0, -1.0, -1.0])  # flange z axis = -z of the base
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, :3] = rot
    poses[:, 0, 3] = 0.3 + speed * base.dt * np.arange(n)
    poses[:, 2, 3] = 0.5
    person = np.array([person_x, 0.0, 0.5 + d_wf / 2.0])
    obst = np.tile(person, (n, 1, 2, 1))  # (n, 1, 2, 3): a zero-length segment
    return base.replace(poses=poses, obstacles=obst, obstacle_radius=None)


def test_stops_where_the_person_enters_s_p():
    speed, person_x = 0.2, 0.3 + 0.9
    sc = _straight_scene(person_x, speed=speed)
    # S(s) = person_x - x_f(s) - r_link - r_h; the flange may not pass S = S_p.
    s_star = (person_x - 0.3 - P.link_radii[WRIST_FLANGE] - P.human_radius - SP_REST) / speed
    assert 0.0 < s_star < (sc.n_steps - 1) * sc.dt  # the person is in the way
    b = throughput_bound(sc, P, refine=20)
    h = sc.dt / 20
    slack = h * speed  # the grid's distance slack on this path (no rotation)
    assert s_star <= b.progress <= s_star + 2 * h + 2 * slack / speed
    assert b.loss == pytest.approx(1.0 - b.progress / b.duration)
    # Until the person binds, the bound is the nominal time (plus the grid step).
    t = sc.times
    free = t < s_star - sc.dt
    np.testing.assert_allclose(b.reach[free][1:], t[free][1:] + h, atol=POSE_TOL)


def test_no_people_bounds_nothing():
    sc = _straight_scene(1.0)
    sc = sc.replace(obstacles=np.full_like(sc.obstacles, np.nan))  # none seen
    b = throughput_bound(sc, P)
    assert b.progress == pytest.approx(b.duration) and b.loss == pytest.approx(0.0)
    empty = sc.replace(obstacles=np.empty((sc.n_steps, 0, 2, 3)))
    assert throughput_bound(empty, P).loss == pytest.approx(0.0)


def test_person_far_away_bounds_nothing():
    sc = _straight_scene(20.0)
    assert throughput_bound(sc, P).loss == pytest.approx(0.0)


def test_single_sample_has_no_progress():
    sc = _straight_scene(1.0, n=3)
    sc = sc.replace(poses=sc.poses[:1], obstacles=sc.obstacles[:1])
    b = throughput_bound(sc, P)
    assert (b.progress, b.duration, b.throughput) == (0.0, 0.0, 1.0)


def _short_scene():
    sc = random_scenario(scenario_seed(0).spawn(1)[0])
    return sc.replace(poses=sc.poses[:SHORT], obstacles=sc.obstacles[:SHORT])


def _wrist_separation(sc, path, s, k):
    """S of the wrist-flange link's pairs at progress s and the humans of sample k,
    through the supervisor's path, the closed-form IK and ssm.separation."""
    q, status = sc.robot.ik_q(path.pose(s), sc.preferred, sc.config)
    assert status != IKStatus.UNREACHABLE
    segs = sc.obstacles[k]
    segs = segs[np.all(np.isfinite(segs), axis=(1, 2))]
    res = separation(sc.robot, np.asarray(q), np.zeros(7), segs, P)
    assert math.isclose(float(res.protective.min()), SP_REST, abs_tol=POSE_TOL)
    return res.separation[WRIST_FLANGE]


def test_brute_force_every_rate_sequence_stays_below_the_bound():
    sc = _short_scene()
    path = TaskPath.from_scenario(sc)
    b = throughput_bound(sc, P, refine=REFINE)
    assert b.loss > 0.1  # the scene's person binds
    best = 0.0
    cache: dict = {}

    def sep(s, k):
        key = (round(s, 12), k)
        if key not in cache:
            cache[key] = _wrist_separation(sc, path, s, k)
        return cache[key]

    for rates in itertools.product(RATES, repeat=SHORT - 1):
        s = 0.0
        compliant = True
        for k, r in enumerate(rates, start=1):
            s_new = s + r * sc.dt
            now, before = sep(s_new, k), sep(s, k)
            if np.any((now < SP_REST) & (now < before - CLOSER_TOL)):
                compliant = False
                break
            s = s_new
        if compliant:
            best = max(best, s)
    assert best <= b.progress
    # The grid's creep (ssm_bound.DEFAULT_REFINE) shrinks with the grid step: on the
    # default grid the bound is within TIGHT of the brute force's best here.
    assert throughput_bound(sc, P).progress - best <= TIGHT


def test_wrist_centre_from_the_pose_is_the_fk_s():
    sc = random_scenario(scenario_seed(0).spawn(2)[1], n_samples=12)
    wrist, flange, delta = _link_on_grid(sc, 4)
    path = TaskPath.from_scenario(sc)
    for i in (0, 5, 17, 44):
        s = i * sc.dt / 4
        np.testing.assert_allclose(flange[i], path.pose(s)[:3, 3], atol=POSE_TOL)
        q, _ = sc.robot.ik_q(path.pose(s), sc.preferred, sc.config)
        kp = sc.robot.key_points(np.asarray(q))
        np.testing.assert_allclose(wrist[i], kp[2], atol=1e-9)
        np.testing.assert_allclose(flange[i], kp[3], atol=1e-9)
    # The slack bounds the end points' motion over one grid step.
    step = np.maximum(
        np.linalg.norm(np.diff(wrist, axis=0), axis=1),
        np.linalg.norm(np.diff(flange, axis=0), axis=1),
    )
    assert np.all(step <= delta[:-1] + POSE_TOL)


def test_bad_arguments_name_themselves():
    sc = _straight_scene(1.0, n=5)
    with pytest.raises(InputError, match="scenario: expected a Scenario"):
        throughput_bound("scene")
    with pytest.raises(InputError, match="params: expected SSMParameters"):
        throughput_bound(sc, {"human_speed": 2.0})
    with pytest.raises(InputError, match="refine: expected an integer"):
        throughput_bound(sc, P, refine=True)
    with pytest.raises(InputError, match="refine: expected an integer"):
        throughput_bound(sc, P, refine=2.5)
    with pytest.raises(InputError, match=rf"refine: must be in \[1, {MAX_REFINE}\]"):
        throughput_bound(sc, P, refine=0)


def test_evaluate_bound_writes_its_files_and_keeps_a_users(tmp_path):
    from elbowroom.experiments.ssm_bound import evaluate_bound

    out = tmp_path / "bound"
    res = evaluate_bound(3, seed=0, workers=1, out_dir=out, n_samples=20, refine=10)
    rows, summary = res["rows"], res["summary"]
    assert [r["scenario"] for r in rows] == [0, 1, 2]
    # Each row is the scenario's own bound (evaluate --ssm's draws: seed 0's children).
    for r, ss in zip(rows, scenario_seed(0).spawn(3), strict=True):
        sc = random_scenario(ss, 20)
        assert r["loss_bound"] == pytest.approx(throughput_bound(sc, P, 10).loss, abs=0.0)
    assert summary["loss_bound_sum"] == pytest.approx(sum(r["loss_bound"] for r in rows))
    assert summary["target_possible"] == (summary["loss_bound_sum"] <= 1.0)
    assert {p.name for p in out.iterdir()} == {"ssm_bound.json", "ssm_bound.md"}
    assert "every compliant run loses at least" in (out / "ssm_bound.md").read_text()
    evaluate_bound(1, seed=0, workers=1, out_dir=out, n_samples=20, refine=10)  # its own
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "ssm_bound.md").write_text("my notes")
    with pytest.raises(InputError, match="that a previous bound did not write"):
        evaluate_bound(1, seed=0, workers=1, out_dir=mine, n_samples=20)
    assert (mine / "ssm_bound.md").read_text() == "my notes"


def test_cli_ssm_bound(tmp_path, capsys):
    from elbowroom.cli import main

    out = tmp_path / "b"
    assert main(["evaluate", "--ssm-bound", "--scenarios", "2", "--samples", "12",
                 "--workers", "1", "--out", str(out)]) == 0  # fmt: skip
    text = capsys.readouterr().out
    assert "SSM throughput bound over 2 scenarios" in text
    assert (out / "ssm_bound.json").is_file()


def test_worker_processes_give_the_same_rows():
    from elbowroom.experiments.ssm_bound import evaluate_bound

    one = evaluate_bound(2, seed=0, workers=1, n_samples=12, refine=10)
    two = evaluate_bound(2, seed=0, workers=2, n_samples=12, refine=10)
    assert one["rows"] == two["rows"] and one["summary"] == two["summary"]
