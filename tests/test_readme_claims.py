"""The README's headline numbers, pinned (issue 19).

Each test recomputes what a README table or sentence states, with the command the
README names (``run_batch(paper_experiment(...))``, ``run(..., "exact")``,
``hindsight``), and checks it within half a unit of the last printed digit (named
tolerances below), so a change that moves a published number fails here. Where a
quantity can be checked independently of the code (margins, joint speeds, tracking)
the check is independent (tests/independent_margin.py, tests/reference_kinematics.py).

The 1000-scenario evaluation (14 min) is not rerun: its README tables are checked
against the committed run in docs/evaluation/ (summary.csv, targets.json), and its
per-scenario claims (exact within the joint speed limits, no false 'feasible') on a
few scenarios of the same generator.
"""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

import independent_margin as im
import reference_kinematics as ref
from elbowroom import paper_experiment, run, run_batch

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
MM = 1e-3
DEG = math.pi / 180.0

#: Half a unit of the last printed digit of each kind of README number.
PCT_1 = 0.05  # "63.8 %": percent, one decimal
MM_1 = 0.05e-3  # "-195.6 mm": m
MM_3 = 0.0005e-3  # "0.096 mm": m
RAD_S_3 = 0.0005  # "0.046 rad/s"
#: Tracking claimed at 3.2e-16 m / 4.4e-16 rad: pinned at this (a few roundings).
TRACKING = 1e-14


def _rates(q, dt):
    return np.abs(np.diff(q, axis=0)) / dt


@pytest.fixture(scope="module")
def paper():
    sc = paper_experiment()
    return sc, run_batch(sc)


@pytest.fixture(scope="module")
def exact():
    sc = paper_experiment()
    return sc, run(sc, "exact", hardware_stage=False)


# ------------------------------------------------------------- the paper's experiment


def test_paper_table(paper):
    """README "Results" table (p = 0.2 1/s)."""
    sc, rec = paper
    s = rec.summary()
    assert s["min_clearance_m"] == pytest.approx(0.096 * MM, abs=MM_3)
    assert s["min_margin_m"] == pytest.approx(-195.6 * MM, abs=MM_1)
    assert 100 * s["share_margin_negative"] == pytest.approx(63.8, abs=PCT_1)
    assert 100 * s["share_imminent"] == pytest.approx(59.7, abs=PCT_1)
    assert s["max_tracking_position_m"] <= TRACKING
    assert s["max_tracking_rotation_rad"] <= TRACKING
    frac = _rates(rec.q, sc.dt) / sc.robot.max_speed
    assert 100 * frac.max() == pytest.approx(27.5, abs=PCT_1)
    assert int(np.argmax(frac.max(axis=0))) == 0  # A1
    assert s["peak_abs_dalpha_f_rad_s"] == pytest.approx(0.046, abs=RAD_S_3)
    assert s["peak_abs_d2alpha_f_rad_s2"] == pytest.approx(0.050, abs=RAD_S_3)
    over = np.maximum(rec.q - sc.robot.upper, sc.robot.lower - rec.q)
    assert s["joints_outside_limits"] == [4]
    assert 100 * np.mean(over[:, 3] > 0) == pytest.approx(35.0, abs=PCT_1)
    assert over[:, 3].max() / DEG == pytest.approx(23.9, abs=0.05)
    assert np.all(np.isfinite(rec.q)) and np.all(np.isfinite(rec.margin))
    assert frac.max() < 1.0  # no joint jumps: the largest step is 27.5 % of v_max T


def test_paper_tracking_by_the_reference_fk(paper):
    """Tracking 3.2e-16 m, measured with the independent FK."""
    sc, rec = paper
    _, _, r7, pts = ref.fk_frames(sc.robot.geometry, rec.q)
    assert np.abs(pts[:, 3] - sc.poses[:, :3, 3]).max() <= TRACKING
    assert np.abs(r7 - sc.poses[:, :3, :3]).max() <= TRACKING


def test_paper_min_margin_by_the_independent_margin(paper):
    sc, rec = paper
    i = int(np.argmin(rec.margin))
    kp = ref.fk_frames(sc.robot.geometry, rec.q[i])[3]
    m = min(
        im.segment_margin(s, kp[0], kp[1], kp[2], sc.safety.r_min, sc.safety.r_max)
        for s in sc.obstacles[i]
    )
    assert m == pytest.approx(-195.6 * MM, abs=MM_1)


#: README pole table: pole -> (min clearance mm, min margin mm, margin < 0 %,
#: peak |d alpha_f/dt| rad/s (its printed digits), peak joint speed % of limit).
POLE_TABLE = {
    0.2: (0.096, -195.6, 63.8, (0.046, 0.0005), 27.5),
    0.5: (0.465, -189.6, 66.3, (0.188, 0.0005), 32.1),
    1.0: (0.062, -195.7, 62.5, (0.420, 0.0005), 31.2),
    2.0: (0.389, -188.1, 56.9, (1.08, 0.005), 86.2),
    5.0: (0.207, -183.4, 52.1, (1.81, 0.005), 100.0),
    10.0: (0.057, -185.0, 51.2, (2.00, 0.005), 100.0),
}


@pytest.mark.parametrize("pole", sorted(POLE_TABLE))
def test_pole_table(pole):
    clearance, margin, negative, (dalpha, dalpha_tol), speed = POLE_TABLE[pole]
    sc = paper_experiment(pole=pole)
    s = run_batch(sc).summary()
    assert s["min_clearance_m"] == pytest.approx(clearance * MM, abs=MM_3)
    assert s["min_margin_m"] == pytest.approx(margin * MM, abs=MM_1)
    assert 100 * s["share_margin_negative"] == pytest.approx(negative, abs=PCT_1)
    assert s["peak_abs_dalpha_f_rad_s"] == pytest.approx(dalpha, abs=dalpha_tol)
    assert 100 * s["peak_joint_speed_fraction"] == pytest.approx(speed, abs=PCT_1)
    assert s["peak_joint_speed_fraction"] <= 1.0 + 1e-9  # the speed guard binds at 5, 10


def test_reading_of_table_1(paper):
    """At alpha = 0 the arms violate the volume in 62 % of the samples; at 100 % some of
    145 arm angles clears them (joint limits aside); A4 folds to 144 deg in 35 %."""
    sc, _ = paper
    alphas = np.linspace(-math.pi, math.pi, 145)
    n = sc.n_steps
    poses = np.broadcast_to(sc.poses[:, None], (n, alphas.size, 4, 4))
    sol = sc.robot.ik(poses, np.broadcast_to(alphas, (n, alphas.size)), sc.config)
    kp = sc.robot.key_points(sol.q)
    m = sc.safety.segment_margin(
        kp[..., 0, :], kp[..., 1, :], kp[..., 2, :], sc.obstacles[:, None]
    ).margin.min(axis=-1)
    at_zero = m[:, alphas.size // 2]
    assert alphas[alphas.size // 2] == 0.0
    assert 100 * np.mean(at_zero < 0) == pytest.approx(62, abs=0.5)
    assert np.all(np.any(m >= 0.0, axis=1))
    q4 = np.abs(sol.q[:, 0, 3]) / DEG
    assert q4.max() == pytest.approx(144, abs=0.5)
    assert 100 * np.mean(q4 > 120) == pytest.approx(35.0, abs=PCT_1)


# --------------------------------------------------------------------- the exact method


def test_exact_table(exact):
    """README table "method, pole": exact at 0.2 1/s."""
    _, rec = exact
    s = rec.summary()
    assert 100 * s["share_margin_negative"] == pytest.approx(1.6, abs=PCT_1)
    assert s["min_margin_m"] == pytest.approx(-79.2 * MM, abs=MM_1)
    assert s["min_clearance_m"] == pytest.approx(120.8 * MM, abs=MM_1)
    assert 100 * s["peak_joint_speed_fraction"] == pytest.approx(81, abs=0.5)
    assert s["peak_abs_dalpha_f_rad_s"] == pytest.approx(1.79, abs=0.005)
    assert s["peak_abs_d2alpha_f_rad_s2"] == pytest.approx(30, abs=0.5)
    assert 100 * s["share_outside_joint_limits"] == pytest.approx(35.0, abs=PCT_1)
    assert s["joints_outside_limits"] == [4]
    assert s["max_tracking_position_m"] <= TRACKING  # "below 3e-16 m for both"
    # "flags 35 % of the samples feasible=False"
    assert 100 * np.mean(~rec.feasible) == pytest.approx(35, abs=0.5)


def test_exact_only_the_first_16_samples_are_negative(exact):
    sc, rec = exact
    np.testing.assert_array_equal(np.flatnonzero(rec.margin < 0.0), np.arange(16))
    assert 16 * sc.dt == pytest.approx(0.96)


def test_exact_at_pole_2_is_the_same():
    """README: the exact method's row at 2 1/s equals its row at 0.2 1/s."""
    s = run(paper_experiment(pole=2.0), "exact", hardware_stage=False).summary()
    assert 100 * s["share_margin_negative"] == pytest.approx(1.6, abs=PCT_1)
    assert s["min_margin_m"] == pytest.approx(-79.2 * MM, abs=MM_1)
    assert s["min_clearance_m"] == pytest.approx(120.8 * MM, abs=MM_1)


def test_paper_at_pole_2_row():
    s = run_batch(paper_experiment(pole=2.0)).summary()
    assert s["peak_abs_d2alpha_f_rad_s2"] == pytest.approx(6.7, abs=0.05)
    assert s["min_clearance_m"] == pytest.approx(0.4 * MM, abs=0.05 * MM)


def test_hindsight_needs_9_samples():
    """README: the best speed-admissible path has 9 negative samples (0.9 %).

    Measured: samples 0-1 and 27-33, not all "at the start" as the README's sentence
    reads (reported; the count and share are pinned, and where they are).
    """
    from elbowroom.experiments.oracles import hindsight

    res = hindsight(paper_experiment())
    negative = np.flatnonzero(res.margin < 0.0)
    assert negative.size == 9 and 100 * negative.size / res.margin.size == 0.9
    np.testing.assert_array_equal(negative, [0, 1, 27, 28, 29, 30, 31, 32, 33])
    assert res.meta["speed_violations"] == 0
    frac = _rates(res.q, 0.06) / paper_experiment().robot.max_speed
    assert frac.max() <= 1.0 + 1e-9  # speed-admissible, measured on its joints


# ------------------------------------------------------------------- the evaluation


def _readme_eval_table():
    start = README.index("| method | margin < 0 | min margin | 1st pct margin")
    rows = {}
    for line in README[start:].splitlines()[2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows[cells[0]] = cells
    return rows


def test_evaluation_table_is_the_committed_run():
    """The README's evaluation table states what docs/evaluation/summary.csv holds."""
    with (ROOT / "docs/evaluation/summary.csv").open() as fh:
        summary = {r["method"]: r for r in csv.DictReader(fh)}
    rows = _readme_eval_table()
    assert set(rows) == {"none", "paper", "exact", "hindsight", "oracle"}
    for method, cells in rows.items():
        s = summary[method]
        assert float(cells[1].rstrip(" %")) == pytest.approx(
            100 * float(s["share_negative"]), abs=0.005
        )
        assert float(cells[2].removesuffix(" mm")) == pytest.approx(
            1e3 * float(s["min_margin_m"]), abs=0.05
        )
        assert float(cells[4]) == pytest.approx(float(s["peak_joint_speed_fraction"]), rel=5e-3)
        assert int(cells[10]) == int(s["nan_count"]) == 0
        assert int(cells[12]) == int(s["above_oracle"]) == 0
    targets = json.loads((ROOT / "docs/evaluation/targets.json").read_text())
    by = {t["target"]: t for t in targets}
    (ff,) = [t for n, t in by.items() if "false feasible" in n]
    assert ff["value"] == 0 and ff["passed"]
    assert "| exact 'feasible' where the oracle finds none (false feasible) | 0 |" in README
    assert re.search(r"peak 1\.00 of the limit", README)
    assert float(summary["exact"]["peak_joint_speed_fraction"]) <= 1.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_evaluation_claims_hold_per_scenario(seed):
    """Exact with the task preview keeps every joint within its speed limit (the README's
    "peak 1.00" in all 1000 scenarios), on scenarios of the same generator."""
    from elbowroom.experiments.randomized import random_scenario

    sc = random_scenario(seed)
    rec = run(sc, "exact", preview=True, hardware_stage=False)
    frac = _rates(rec.q, sc.dt) / sc.robot.max_speed
    assert frac.max() <= 1.0 + 1e-9
    _, _, _, pts = ref.fk_frames(sc.robot.geometry, rec.q)
    assert np.abs(pts[:, 3] - sc.poses[:, :3, 3]).max() <= TRACKING


# ------------------------------------------------------------------- PyBullet meshes

#: Samples of the paper experiment replayed on the URDF meshes (of 1000; ~10 s here).
MESH_SAMPLES = 400


def test_no_mesh_contact_where_the_margin_is_non_negative():
    """README: "no mesh contact at any sample with a non-negative margin" (PyBullet,
    the iiwa 14 URDF, human arms as 45 mm capsules), on the first MESH_SAMPLES samples.

    The mesh distances are PyBullet's; the margin is the independent one on the
    achieved posture (reference FK of the R820 geometry), refined where it is near 0.
    """
    pytest.importorskip("pybullet", reason="pybullet (extra 'validation') is not installed")
    from elbowroom import Robot
    from elbowroom.validation import replay as validate

    robot = Robot.iiwa14()
    sc = paper_experiment(n_samples=MESH_SAMPLES).replace(robot=robot)
    rec = run_batch(sc)
    rep = validate.replay(
        rec.q, sc.dt, robot, obstacles=sc.obstacles, capsule_radius=validate.ARM_RADIUS
    )
    mesh = rep.distance.min(axis=(1, 2))  # (N,) closest link to any human arm, m
    kp = ref.fk_frames(robot.geometry, rep.q)[3]
    grid = im.grid_margins(kp, sc.obstacles, sc.safety.r_min, sc.safety.r_max)
    margin = grid.min(axis=-1)
    for i in np.flatnonzero(np.abs(margin) < 0.003):  # where the grid could misjudge the sign
        margin[i] = min(
            im.segment_margin(s, kp[i, 0], kp[i, 1], kp[i, 2], sc.safety.r_min, sc.safety.r_max)
            for s in sc.obstacles[i]
        )
    safe = margin >= 0.0
    assert safe.any() and (mesh < 0.0).any()  # both kinds of sample occur
    assert np.all(mesh[safe] > 0.0), mesh[safe].min()


def test_exact_method_is_deterministic():
    """Two runs of the exact method give the same record, bit for bit."""
    sc = paper_experiment(n_samples=150)
    a, b = run(sc, "exact"), run(sc, "exact")
    for name in ("q", "alpha_f", "margin", "clearance", "feasible", "status"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


SSM_RUN = ROOT / "docs" / "ssm" / "evaluate_1000_rest" / "ssm.json"


def test_ssm_table_is_the_committed_1000_scenario_run():
    # The README's SSM table (`evaluate --ssm --scenarios 1000 --seed 0`) against the
    # committed run's summary, and that summary against its 3000 rows.
    run = json.loads(SSM_RUN.read_text())
    assert (run["scenarios"], run["samples"], run["seed"]) == (1000, 300, 0)
    for s in run["summary"]:
        rows = [r for r in run["rows"] if r["method"] == s["method"]]
        assert len(rows) == 1000
        for key in ("towards_inside", "negative_towards", "outside_limits", "nan_count"):
            assert sum(r[key] for r in rows) == s[key] == 0
        assert sum(r["lost"] for r in rows) == pytest.approx(s["lost_sum"], abs=1e-9)
        line = re.search(rf"^\| {re.escape(s['method'])} \| (.*)\|$", README, re.M)
        assert line is not None, s["method"]
        cells = [c.strip() for c in line.group(1).split("|")]
        assert cells[:2] == ["0", "0"]
        assert cells[2] == f"{100 * s['stopped_share']:.1f} %"
        assert cells[3] == f"{s['mean_throughput']:.3f}"
        assert cells[4] == f"{s['lost_sum']:.2f}"
        assert cells[5] == f"{s['wrist_forced_loss_sum']:.2f}"
        assert cells[6] == "0" and cells[-1] == "0"
