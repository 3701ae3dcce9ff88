"""Evaluation over random scenarios: scenarios, oracle, metrics, outputs, CLI, Dask path."""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np
import pytest

from elbowroom.cli import main as cli_main
from elbowroom.control.avoider import Avoider
from elbowroom.errors import InputError
from elbowroom.experiments import _evaluation_io as io
from elbowroom.experiments import evaluate as ev
from elbowroom.experiments import oracles
from elbowroom.experiments.randomized import (
    JOINT_MARGIN,
    MAX_HAND_SPEED,
    START_MARGIN,
    TASK_SPEED_SHARE,
    random_scenario,
)
from elbowroom.kinematics import closed_form as _k
from elbowroom.safety.feasible import joint_limit_arcs

#: Tracking error of the closed-form IK (issue 4 target), m.
TRACKING_TOL = 1e-9
#: Rounding allowance on top of the oracle's stated grid tolerance, m.
BOUND_ROUNDING = 1e-12
#: Finite-difference step for measuring the hand speed, s; the relative error of a
#: central difference of a sinusoid of period >= 1 s is below (2 pi h)^2 / 6 ~ 7e-7.
FD_STEP = 1e-4
N_SCENARIOS, N_SAMPLES, SEED = 3, 30, 11
POLES = (0.5, 5.0)
#: Relative rounding of the hand-made records' finite differences (q up to ~30 rad, its
#: third difference ~0.1 rad: rounding ~1e-14 of it).
FD_ROUNDING = 1e-9
#: Methods the hardware stage runs (the others are bounds on arm-angle paths).
STAGED = ("none", "paper", "exact")


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    out = tmp_path_factory.mktemp("ev_local")
    return ev.evaluate(N_SCENARIOS, SEED, out_dir=out, n_samples=N_SAMPLES, poles=POLES)


def _sample_arrays(res):
    """The per-sample table as numpy columns, from Parquet or CSV."""
    if res.format == "parquet":
        import pyarrow.parquet as pq

        table = pq.read_table(res.out_dir / "samples.parquet").to_pydict()
        return {k: np.asarray(v) for k, v in table.items()}
    import csv

    with (res.out_dir / "samples.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    out = {}
    for k in rows[0]:
        col = [r[k] for r in rows]
        if k == "method":
            out[k] = np.asarray(col)
        elif k in ("infeasible", "within_limits", "accel_demanded"):
            out[k] = np.asarray([c == "True" for c in col])
        else:
            out[k] = np.asarray(col, dtype=float)
    return out


# --------------------------------------------------------------------------- scenarios


def test_random_scenario_seed_decides_everything():
    a, b = random_scenario(5, n_samples=40), random_scenario(5, n_samples=40)
    c = random_scenario(6, n_samples=40)
    assert np.array_equal(a.poses, b.poses) and np.array_equal(a.obstacles, b.obstacles)
    assert a.pole == b.pole and json.dumps(a.meta) == json.dumps(b.meta) and a.name == b.name
    assert not np.array_equal(a.poses, c.poses)
    child = np.random.SeedSequence(5).spawn(2)[1]
    d = random_scenario(child, n_samples=40)
    assert d.name == "random-5-1"
    assert np.array_equal(d.obstacles, random_scenario(child, n_samples=40).obstacles)


@pytest.mark.parametrize("seed", range(8))
def test_random_scenario_task_is_within_reach_and_limits(seed):
    sc = random_scenario(seed, n_samples=60)
    res = sc.robot.ik(sc.poses, sc.preferred, sc.config)
    assert np.all(res.status == _k.IKStatus.OK)
    assert np.all(sc.robot.within_limits(res.q, JOINT_MARGIN))
    rates = np.abs(np.diff(res.q, axis=0)) / sc.dt
    assert np.all(rates <= TASK_SPEED_SHARE * sc.robot.max_speed)
    assert sc.obstacles.shape == (60, 2 * len(sc.meta["arms"]), 2, 3)
    assert sc.safety.r_min == 0.10 and sc.safety.r_max == 0.20
    pts = sc.robot.key_points(res.q[0])
    first = sc.safety.segment_margin(pts[0], pts[1], pts[2], sc.obstacles[0]).margin
    assert first.min() >= START_MARGIN  # the run starts in a safe state
    json.dumps(sc.meta)  # serializable


@pytest.mark.parametrize("seed", range(6))
def test_hand_speed_is_bounded(seed):
    sc = random_scenario(seed, n_samples=20)
    from elbowroom.experiments.randomized import ReachingArm

    for params in sc.meta["arms"]:
        arm = ReachingArm(**{**params, "base": tuple(params["base"])})
        t = np.linspace(0.0, 20.0, 4001)
        v = (arm.points(t + FD_STEP) - arm.points(t - FD_STEP)) / (2 * FD_STEP)
        speed = np.linalg.norm(v[:, 2], axis=-1)
        assert speed.max() <= arm.hand_speed_bound * (1 + 1e-6) <= MAX_HAND_SPEED * (1 + 1e-6)
        # the scenario's obstacles are this arm's segments
    assert np.all(np.isfinite(sc.obstacles))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"seed": -1}, "seed: expected an integer >= 0"),
        ({"seed": 1.5}, "seed: expected"),
        ({"seed": True}, "seed: expected"),
        ({"seed": 1, "n_samples": 2}, "n_samples: expected an integer >= 3, got 2"),
        ({"seed": 1, "dt": 0.0}, "dt: expected a positive finite number, got 0.0"),
        ({"seed": 1, "dt": math.nan}, "dt: expected a positive"),
    ],
)
def test_random_scenario_rejects_bad_input(kwargs, match):
    with pytest.raises(InputError, match=match):
        random_scenario(**kwargs)


def test_random_scenario_gives_up_after_max_draws(monkeypatch):
    import elbowroom.experiments.randomized as rz

    monkeypatch.setattr(rz, "MAX_DRAWS", 3)
    monkeypatch.setattr(rz, "_task_ok", lambda *a: False)
    with pytest.raises(InputError, match="seed: no acceptable task in 3 draws"):
        rz.random_scenario(1, n_samples=10)
    monkeypatch.undo()
    monkeypatch.setattr(rz, "MAX_DRAWS", 20)  # seed 1 accepts its 8th task draw
    monkeypatch.setattr(rz, "START_MARGIN", 10.0)  # no arm can keep 10 m
    with pytest.raises(InputError, match="seed: no human arms clear of the start posture"):
        rz.random_scenario(1, n_samples=60)


# --------------------------------------------------------------------------- oracle


def test_oracle_is_an_upper_bound_at_random_arm_angles():
    sc = random_scenario(3, n_samples=12)
    orc = ev.oracle(sc)
    rng = np.random.default_rng(0)
    alpha = rng.uniform(-math.pi, math.pi, size=(sc.n_steps, 300))
    margin, valid = oracles._chunked(sc, alpha)
    best_random = np.where(valid, margin, -np.inf).max(axis=1)
    assert np.all(best_random <= orc.margin + orc.bound_tol + BOUND_ROUNDING)
    assert np.all(orc.bound_tol > 0) and np.all(orc.bound_tol < 0.01)
    assert np.all(sc.robot.within_limits(orc.q))  # alpha = 0 is always within limits here
    assert np.array_equal(orc.infeasible, orc.margin < 0)


def test_coarse_oracle_is_within_its_tolerance_of_the_fine_one():
    """The tolerance statement of :func:`oracle`, on an 8-angle grid against 720."""
    sc = random_scenario(3, n_samples=12)
    coarse = ev.oracle(sc, grid=8)
    fine = ev.oracle(sc, grid=720)
    assert np.all(coarse.margin <= fine.margin + coarse.bound_tol + BOUND_ROUNDING)
    assert np.all(coarse.bound_tol > fine.bound_tol)


def test_oracle_finds_an_in_limit_arc_narrower_than_its_grid():
    """A case found by the 200-scenario run (seed 0, scenario 51, samples 187-188): the
    only good arm angles are in joint-limit arcs of 0.36 and 0.08 deg, between
    out-of-limit grid angles 0.5 deg apart."""
    sc = random_scenario(np.random.SeedSequence(0).spawn(200)[51])
    sub = sc.replace(poses=sc.poses[187:189], obstacles=sc.obstacles[187:189])
    orc = ev.oracle(sub)
    for i in range(2):
        iv = joint_limit_arcs(sub.robot, sub.poses[i], sub.config).intervals
        narrow = iv[(iv[:, 1] - iv[:, 0]) < 2 * math.pi / ev.ORACLE_GRID]
        assert len(narrow) == 1
        assert narrow[0, 0] <= orc.alpha[i] <= narrow[0, 1]
    assert np.all(sub.robot.within_limits(orc.q)) and np.all(orc.margin > 0.045)


def test_oracle_without_any_angle_in_limits(monkeypatch):
    sc = random_scenario(3, n_samples=12)
    monkeypatch.setattr(type(sc.robot), "within_limits", lambda self, q, margin=0.0: np.zeros(
        np.shape(q)[:-1], bool))  # fmt: skip
    orc = ev.oracle(sc)
    assert np.all(orc.infeasible) and np.all(np.isfinite(orc.margin))


def test_run_method_rejects_unknown_and_unavailable(monkeypatch):
    sc = random_scenario(1, n_samples=10)
    with pytest.raises(InputError, match="method: expected one of"):
        ev.run_method(sc, "magic")
    monkeypatch.setattr(Avoider, "METHODS", ("paper",))
    assert "exact" not in ev.available_methods()
    with pytest.raises(InputError, match="method: 'exact' is not available"):
        ev.run_method(sc, "exact")


def test_metrics_of_the_no_avoidance_baseline():
    sc = random_scenario(2, n_samples=20)
    res = ev.run_method(sc, "none", hardware_stage=False)
    m = ev.metrics(sc, res)
    assert m["peak_dalpha_rad_s"] == 0.0 and m["peak_d2alpha_rad_s2"] == 0.0
    assert m["infeasible"] is None and m["above_oracle"] is None and m["nan_count"] == 0
    assert m["max_tracking_m"] <= TRACKING_TOL
    assert m["peak_joint_speed_fraction"] <= TASK_SPEED_SHARE
    assert m["share_negative"] == np.mean(res.margin < 0)
    assert m["hardware_stage"] is False and m["accel_demanded"] is None
    # Through the stage (the default): the executed commands, at rest at the start.
    staged = ev.run_method(sc, "none")
    ms = ev.metrics(sc, staged)
    assert ms["hardware_stage"] is True and ms["infeasible"] is None
    assert ms["accel_demanded"] == 0  # the preferred angle's path is within the limits here
    assert ms["samples_above_acceleration"] == ms["samples_above_jerk"] == 0
    assert np.array_equal(staged.alpha, res.alpha)  # alpha = preferred either way
    assert np.all(np.abs(staged.q[0] - res.q[0]) <= TRACKING_TOL)  # starts at the first IK


def _cubic_record(sc, k):
    """Joint 1 on q = c t^3 with c = k max_jerk / 6: its jerk is k times the limit."""
    n = sc.n_steps
    t = np.arange(n) * sc.dt
    q = np.zeros((n, 7))
    q[:, 0] = k * sc.robot.max_jerk[0] / 6.0 * t**3
    z = np.zeros(n)
    return oracles.MethodResult("hand", z, q, z + 1.0, None, z, z)


@pytest.mark.parametrize("k", [0.1, 2.0])
def test_acceleration_and_jerk_fractions_of_a_hand_made_record(k):
    """q = c t^3: third difference 6 c dt^3 (jerk k of the limit from sample 3), second
    difference 6 c dt^3 (n - 1) (acceleration k j dt (n - 1) / a from sample 2)."""
    sc = random_scenario(2, n_samples=12)
    res = _cubic_record(sc, k)
    a, j, dt = sc.robot.max_acceleration[0], sc.robot.max_jerk[0], sc.dt
    n = np.arange(sc.n_steps)
    want_acc = np.where(n >= 2, k * j * dt * (n - 1) / a, 0.0)
    want_jerk = np.where(n >= 3, k, 0.0)
    assert np.min(np.abs(want_acc - 1.0)) > 1e-3  # no sample at the threshold
    acc, jerk = ev.limit_fractions(sc, res.q)
    np.testing.assert_allclose(acc, want_acc, rtol=FD_ROUNDING, atol=FD_ROUNDING)
    np.testing.assert_allclose(jerk, want_jerk, rtol=FD_ROUNDING, atol=FD_ROUNDING)
    m = ev.metrics(sc, res)
    assert m["peak_joint_acceleration_fraction"] == pytest.approx(want_acc.max(), rel=FD_ROUNDING)
    assert m["peak_joint_jerk_fraction"] == pytest.approx(k, rel=FD_ROUNDING)
    assert m["samples_above_acceleration"] == int(np.count_nonzero(want_acc > 1.0))
    assert m["samples_above_jerk"] == (sc.n_steps - 3 if k > 1.0 else 0)
    assert m["accel_demanded"] is None and m["hardware_stage"] is False
    # the peaks are limit_excess's (the stage's own check), the per-sample maxima agree
    assert m["peak_joint_acceleration_fraction"] == acc.max()
    assert m["peak_joint_jerk_fraction"] == jerk.max()


def test_fractions_of_a_record_too_short_for_a_jerk():
    """3 samples (evaluate's minimum): one acceleration, no jerk (limit_excess needs 4)."""
    sc = random_scenario(2, n_samples=3)
    res = _cubic_record(sc, 2.0)
    acc, jerk = ev.limit_fractions(sc, res.q)
    a, j, dt = sc.robot.max_acceleration[0], sc.robot.max_jerk[0], sc.dt
    np.testing.assert_allclose(acc, [0.0, 0.0, 2.0 * j * dt / a], rtol=FD_ROUNDING)
    assert np.array_equal(jerk, np.zeros(3))
    m = ev.metrics(sc, res)
    assert m["peak_joint_acceleration_fraction"] == acc.max() and m["peak_joint_jerk_fraction"] == 0
    assert m["samples_above_acceleration"] == 1 and m["samples_above_jerk"] == 0


# --------------------------------------------------------------------------- evaluate


def test_outputs_exist_and_are_consistent(local):
    out = local.out_dir
    fmt = local.format
    assert fmt == ("parquet" if io._have_pyarrow() else "csv")
    names = [f"samples.{fmt}", f"scenarios.{fmt}", f"poles.{fmt}", "summary.md", "summary.csv",
             "targets.json", "margins.png", "pole_tradeoff.png", "timing.json",
             "poles_summary.csv", "scenarios.json"]  # fmt: skip
    names += ["worst_paper.html", "worst_exact.html"]  # the viewer's pages (issue 8)
    for name in names:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert set(local.methods) == set(ev.available_methods())
    by = {row["method"]: row for row in local.summary}
    assert all(by[m]["samples"] == N_SCENARIOS * N_SAMPLES for m in local.methods)
    s = _sample_arrays(local)
    assert len(s["margin_m"]) == N_SCENARIOS * N_SAMPLES * len(local.methods)
    for m in local.methods:
        sel = s["method"] == m
        assert by[m]["share_negative"] == pytest.approx(np.mean(s["margin_m"][sel] < 0), abs=0)
        assert by[m]["min_margin_m"] == s["margin_m"][sel].min()
        assert by[m]["max_tracking_m"] == s["tracking_m"][sel].max()
        if m not in STAGED:  # the staged methods' executed commands lag (start from rest)
            assert by[m]["max_tracking_m"] <= TRACKING_TOL
        assert by[m]["nan_count"] == 0
        # the summary's acceleration and jerk columns are the per-sample columns'
        acc, jerk = s["joint_acceleration_fraction"][sel], s["joint_jerk_fraction"][sel]
        assert by[m]["peak_joint_acceleration_fraction"] == acc.max()
        assert by[m]["peak_joint_jerk_fraction"] == jerk.max()
        assert by[m]["samples_above_acceleration"] == np.count_nonzero(acc > 1 + ev.LIMIT_TOL)
        assert by[m]["samples_above_jerk"] == np.count_nonzero(jerk > 1 + ev.LIMIT_TOL)
        assert by[m]["hardware_stage"] is (m in STAGED)
        on = ev.on_the_pose(s["tracking_m"][sel], s["tracking_rad"][sel])
        assert by[m]["off_pose"] == np.count_nonzero(~on)
        if m in STAGED:
            assert by[m]["accel_demanded"] == np.count_nonzero(s["accel_demanded"][sel])
        else:
            assert by[m]["accel_demanded"] is None and not s["accel_demanded"][sel].any()
    assert np.all(np.isfinite(s["margin_m"])) and np.all(np.isfinite(s["alpha_rad"]))


def test_oracle_bounds_every_method_per_sample(local):
    s = _sample_arrays(local)
    # The oracle bounds postures on the pose; the stage's executed commands lag it where it
    # limits them (its start from rest): off the pose, a margin above the bound is no error.
    inside = s["within_limits"] & ev.on_the_pose(s["tracking_m"], s["tracking_rad"])
    above = inside & (s["margin_m"] > s["oracle_margin_m"] + s["bound_tol_m"] + BOUND_ROUNDING)
    assert not above.any()
    assert all(row["above_oracle"] == 0 for row in local.summary)
    orc = s["method"] == "oracle"
    assert np.array_equal(s["margin_m"][orc], s["oracle_margin_m"][orc])


def test_summary_markdown_and_targets(local):
    md = (local.out_dir / "summary.md").read_text()
    assert "## Per method" in md and "## Targets (issues 4 and 14)" in md
    assert "none, paper, exact ran through the hardware stage" in md
    assert "hindsight and oracle are bounds on arm-angle paths" in md
    labels = ("peak joint accel / limit", "peak joint jerk / limit", "hardware stage",
              "samples above accel limit", "samples above jerk limit")  # fmt: skip
    for label in labels:
        assert f"| {label} " in md, label
    assert "Parquet (pyarrow)" in md or "CSV (pyarrow not installed)" in md
    for m in local.methods:
        assert f"| {m} |" in md
    targets = json.loads((local.out_dir / "targets.json").read_text())
    assert targets == json.loads(json.dumps(local.targets))
    assert "exact" in local.methods  # the fixture runs it: the checks below do run
    by_name = {t["target"]: t for t in targets}
    (ff,) = [t for n, t in by_name.items() if "false feasible" in n]
    assert ff["passed"] is True and ff["value"] == 0  # no 'feasible' where the oracle has none
    (nan,) = [t for n, t in by_name.items() if n.startswith("NaN values")]
    assert nan["passed"] is True and nan["value"] == 0
    (above,) = [t for n, t in by_name.items() if n.startswith("samples above the oracle")]
    assert above["passed"] is True and above["value"] == 0


def test_stage_on_no_staged_method_exceeds_the_acceleration_or_jerk_limits(local):
    """Issue 14's target on the tiny run: zero samples above the joint acceleration and
    jerk limits for every method through the hardware stage (the default)."""
    assert local.hardware_stage is True
    by = {row["method"]: row for row in local.summary}
    for m in STAGED:
        assert by[m]["samples_above_acceleration"] == 0, m
        assert by[m]["samples_above_jerk"] == 0, m
        assert by[m]["peak_joint_acceleration_fraction"] <= 1.0 + ev.LIMIT_TOL, m
        assert by[m]["peak_joint_jerk_fraction"] <= 1.0 + ev.LIMIT_TOL, m
    rows = [t for t in local.targets if "samples above the joint" in t["target"]]
    assert len(rows) == 2 * len(STAGED)
    assert all(t["passed"] is True and t["required"] == "== 0" for t in rows)
    (track,) = [t for t in local.targets if "tracking" in t["target"]]
    assert track["passed"] is None and "executed" in track["target"]  # the stage's lag
    timing = json.loads((local.out_dir / "timing.json").read_text())
    assert timing["hardware_stage"] is True


def test_no_hardware_stage_gives_the_methods_own_commands(tmp_path):
    res = ev.evaluate(1, 4, out_dir=tmp_path, n_samples=12, methods=STAGED, poles=(),
                      plots=False, hardware_stage=False)  # fmt: skip
    assert res.hardware_stage is False
    for row in res.summary:
        assert row["hardware_stage"] is False and row["accel_demanded"] is None
        assert row["max_tracking_m"] <= TRACKING_TOL  # the IK's commands, no lag
    limit_rows = [t for t in res.targets if "samples above the joint" in t["target"]]
    assert len(limit_rows) == 2 * len(STAGED)
    assert all(t["passed"] is None and "no hardware stage" in t["target"] for t in limit_rows)
    assert "ran without the hardware stage (--no-hardware-stage)" in (
        tmp_path / "summary.md").read_text()  # fmt: skip
    sc = random_scenario(np.random.SeedSequence(4).spawn(1)[0], n_samples=12)
    from elbowroom.experiments.simulation import run, run_batch

    # today's fast paths without the stage; run(...) through it
    assert np.array_equal(ev.run_method(sc, "paper", hardware_stage=False).q, run_batch(sc).q)
    assert np.array_equal(ev.run_method(sc, "paper").q, run(sc, "paper").q)
    assert np.array_equal(ev.run_method(sc, "none").q, run(sc, "none").q)
    off = ev.run_method(sc, "exact", hardware_stage=False)
    assert np.array_equal(off.q, run(sc, "exact", preview=True, hardware_stage=False).q)
    assert np.array_equal(ev.run_method(sc, "exact").q, run(sc, "exact", preview=True).q)


def test_markdown_summary_of_a_summary_without_the_new_columns():
    """A summary row written before issue 14 (no acceleration columns): n/a there."""
    new = ("peak_joint_acceleration_fraction", "peak_joint_jerk_fraction",
           "samples_above_acceleration", "samples_above_jerk", "accel_demanded", "off_pose",
           "hardware_stage")  # fmt: skip
    old = {k: 0 for k in io._LABELS if k not in new}
    old["method"] = "exact"
    line = io.markdown_summary([old]).splitlines()[2]
    assert line.endswith("| 0 | " + " | ".join(["n/a"] * 7) + " |")


def test_same_seed_same_table_with_a_process_pool(local, tmp_path):
    ev.evaluate(
        N_SCENARIOS, SEED, workers=2, out_dir=tmp_path, n_samples=N_SAMPLES, poles=POLES,
        plots=False,
    )  # fmt: skip
    for name in ("summary.csv", "summary.md", "targets.json", "poles_summary.csv"):
        assert (tmp_path / name).read_bytes() == (local.out_dir / name).read_bytes(), name
    suffix = local.format
    assert (tmp_path / f"scenarios.{suffix}").is_file()


def test_dask_cluster_gives_the_same_table(local, tmp_path):
    pytest.importorskip("distributed")
    from distributed import Client, LocalCluster

    with LocalCluster(processes=False, n_workers=1, threads_per_worker=2,
                      dashboard_address=None) as cluster:  # fmt: skip
        addr = cluster.scheduler_address
        res = ev.evaluate(
            N_SCENARIOS, SEED, scheduler=addr, out_dir=tmp_path / "a",
            n_samples=N_SAMPLES, poles=POLES, plots=False,
        )  # fmt: skip
        with Client(cluster) as client:
            res_b = ev.evaluate(
                1, SEED, scheduler=client, out_dir=tmp_path / "b", n_samples=N_SAMPLES,
                poles=(), plots=False,
            )  # fmt: skip
    assert (res.out_dir / "summary.csv").read_bytes() == (
        local.out_dir / "summary.csv"
    ).read_bytes()
    timing = json.loads((tmp_path / "a" / "timing.json").read_text())
    assert timing["scheduler"] == addr  # inproc:// in-process
    assert res_b.n_scenarios == 1 and not (tmp_path / "b" / "pole_tradeoff.png").exists()


def test_scheduler_without_dask_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import raises ImportError
    with pytest.raises(
        InputError, match=r"scheduler: 'tcp://127\.0\.0\.1:1' needs dask\.distributed"
    ):
        ev.evaluate(1, 0, scheduler="tcp://127.0.0.1:1", out_dir=tmp_path, n_samples=10)


def test_csv_fallback_without_pyarrow(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(io, "_have_pyarrow", lambda: False)
    (tmp_path / "samples.parquet").write_bytes(b"stale")
    res = ev.evaluate(1, 3, out_dir=tmp_path, n_samples=12, methods=("none", "oracle"),
                      poles=(), plots=False)  # fmt: skip
    assert res.format == "csv" and not (tmp_path / "samples.parquet").exists()
    import csv

    with (tmp_path / "samples.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 * 12 and set(rows[0]) == set(io.SAMPLE_COLUMNS)
    assert rows[0]["infeasible"] in ("True", "False")
    assert "CSV (pyarrow not installed)" in (tmp_path / "summary.md").read_text()
    assert res.targets[0]["passed"] is None  # exact/paper not run: nothing to judge


def test_without_exact_the_summary_says_so(monkeypatch, tmp_path):
    monkeypatch.setattr(Avoider, "METHODS", ("paper",))
    res = ev.evaluate(1, 4, out_dir=tmp_path, n_samples=12, poles=(), plots=False)
    assert res.methods == ("none", "paper", "hindsight", "oracle") and not res.exact_available
    assert "`exact` was not available" in (tmp_path / "summary.md").read_text()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_scenarios": 0}, "n_scenarios: expected an integer >= 1, got 0"),
        ({"n_scenarios": 1, "seed": -2}, "seed: expected an integer >= 0, got -2"),
        ({"n_scenarios": 1, "workers": 0}, "workers: expected an integer >= 1, got 0"),
        ({"n_scenarios": 1, "n_samples": 2}, "n_samples: expected an integer >= 3"),
        ({"n_scenarios": 1, "dt": -1.0}, "dt: expected a positive finite number, got -1.0"),
        ({"n_scenarios": 1, "methods": ("magic",)}, "methods: expected some of"),
        ({"n_scenarios": 1, "poles": (0.0,)}, "poles: expected positive finite numbers"),
        ({"n_scenarios": 1, "hardware_stage": "no"}, "hardware_stage: expected True or False"),
    ],
)
def test_evaluate_rejects_bad_arguments(kwargs, match, tmp_path):
    with pytest.raises(InputError, match=match):
        ev.evaluate(out_dir=tmp_path, **kwargs)


# --------------------------------------------------------------------------- CLI


def test_cli_evaluate(tmp_path, capsys):
    code = cli_main(["evaluate", "--scenarios", "1", "--samples", "12", "--seed", "2",
                     "--workers", "1", "--out", str(tmp_path)])  # fmt: skip
    text = capsys.readouterr().out
    assert code == 0
    assert "elbowroom evaluate: 1 scenarios x 12 samples, seed 2" in text
    assert ("Parquet (pyarrow)" in text) or ("CSV (pyarrow not installed)" in text)
    assert "| method |" in text and (tmp_path / "summary.md").is_file()


def test_cli_evaluate_quiet_and_bad_flags(tmp_path, capsys):
    assert cli_main(["evaluate", "--scenarios", "1", "--samples", "10", "--out", str(tmp_path),
                     "-q"]) == 0  # fmt: skip
    assert capsys.readouterr().out == ""
    assert cli_main(["evaluate", "--scenarios", "0"]) == 2
    assert "must be >= 1, got '0'" in capsys.readouterr().err
    assert cli_main(["evaluate", "--seed", "x"]) == 2
    assert "expected an integer, got 'x'" in capsys.readouterr().err


def test_register_adds_the_parser():
    from elbowroom.experiments import evaluate_cli

    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command")
    evaluate_cli.register(sub)
    args = parser.parse_args(["evaluate", "--scheduler", "tcp://h:8786", "--seed", "0"])
    assert args.func is evaluate_cli._cmd_evaluate and args.scheduler == "tcp://h:8786"
    assert args.scenarios == 50 and args.workers is None and args.seed == 0
    assert args.hardware_stage is True
    assert parser.parse_args(["evaluate", "--no-hardware-stage"]).hardware_stage is False


def test_cli_evaluate_without_the_hardware_stage(tmp_path, capsys):
    code = cli_main(["evaluate", "--scenarios", "1", "--samples", "10", "--seed", "2",
                     "--workers", "1", "--out", str(tmp_path), "--no-hardware-stage"])  # fmt: skip
    text = capsys.readouterr().out
    assert code == 0 and "hardware stage: off (--no-hardware-stage)" in text
    assert json.loads((tmp_path / "timing.json").read_text())["hardware_stage"] is False


def test_on_the_pose_needs_position_and_rotation():
    """A flange at the target's position but turned (the stage's lag can do that) is off
    the pose: the oracle's bound does not hold there."""
    pos = np.array([0.0, 1e-16, 2e-9, 0.0])
    rot = np.array([0.0, 0.157, 0.0, 5e-10])
    assert ev.on_the_pose(pos, rot).tolist() == [True, False, False, True]
