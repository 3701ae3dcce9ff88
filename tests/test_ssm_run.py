"""Supervised runs through the public API: run(..., ssm=...), the record's optional SSM
arrays (saved and loaded), the TOML [ssm] table, the SSM plots, evaluate --ssm's metrics
against hand-built trajectories."""

import numpy as np
import pytest

import elbowroom
from elbowroom import ConfigError, InputError, RunRecord
from elbowroom.experiments.config import scenario_from_dict
from elbowroom.experiments.evaluate_ssm import markdown_ssm_summary, ssm_metrics, summarize
from elbowroom.experiments.randomized import random_scenario
from elbowroom.ssm import HALTED, RUNNING, SSMParameters
from elbowroom.ssm.driver import SupervisedRun

P = SSMParameters()
N = 40
RATE_TOL = 1e-9  # the last cycle's rate is (end - s) / dt: rounding only


@pytest.fixture(scope="module")
def empty_scenario():
    sc = random_scenario(3, n_samples=N)
    return sc.replace(obstacles=np.empty((sc.n_steps, 0, 2, 3)))


def test_run_ssm_without_people_is_the_nominal_task(empty_scenario, tmp_path):
    sc = empty_scenario
    rec = elbowroom.run(sc, "none", ssm=True, initial_rate=1.0)  # already moving
    np.testing.assert_allclose(rec.progress, sc.times, atol=1e-12)
    np.testing.assert_allclose(rec.rate, 1.0, atol=RATE_TOL)
    assert np.all(rec.stop == RUNNING)
    assert np.all(np.isinf(rec.separation)) and np.all(rec.protective == 0.0)
    # The poses are the path's at the progress reached: here the scenario's own.
    np.testing.assert_allclose(rec.poses, sc.poses, atol=1e-12)
    assert rec.summary()["ssm"]["throughput"] == pytest.approx(1.0, abs=1e-12)
    back = RunRecord.load_npz(rec.save_npz(tmp_path / "run.npz"))
    for k in ("progress", "rate", "separation", "protective", "stop"):
        np.testing.assert_array_equal(getattr(back, k), getattr(rec, k))


def test_unsupervised_record_has_no_ssm_arrays(empty_scenario, tmp_path):
    rec = elbowroom.run(empty_scenario, "none")
    assert rec.progress is None and rec.stop is None and "ssm" not in rec.summary()
    back = RunRecord.load_npz(rec.save_npz(tmp_path / "run.npz"))
    assert back.progress is None and back.rate is None


def test_run_ssm_parameters_and_errors(empty_scenario):
    rec = elbowroom.run(empty_scenario, "exact", ssm=SSMParameters(reaction_time=0.1))
    assert rec.meta["ssm"]["reaction_time"] == 0.1 and rec.meta["supervised"]
    with pytest.raises(InputError, match="ssm: expected True, False or SSMParameters"):
        elbowroom.run(empty_scenario, "none", ssm="yes")
    with pytest.raises(InputError, match="preview: a supervised run"):
        elbowroom.run(empty_scenario, "exact", ssm=True, preview=True)


def test_run_file_with_a_bad_optional_array_is_refused(empty_scenario, tmp_path):
    rec = elbowroom.run(empty_scenario, "none", ssm=True)
    rec.stop = rec.stop.astype(float)  # must be an integer state
    path = rec.save_npz(tmp_path / "run.npz")
    with pytest.raises(InputError, match="array 'stop' has dtype float64"):
        RunRecord.load_npz(path)
    rec.stop, rec.rate = rec.stop.astype(int), rec.rate[:-1]
    path = rec.save_npz(tmp_path / "run2.npz")
    with pytest.raises(InputError, match=f"array 'rate' has {N - 1} samples"):
        RunRecord.load_npz(path)


TASK = {"centre": [0.4, -0.2, 0.2], "radius": 0.2, "samples": 20}


def test_toml_ssm_table():
    sc = scenario_from_dict({"task": TASK, "ssm": {"reaction_time": 0.2, "human_speed": 1.6}})
    assert sc.meta["ssm"] == SSMParameters(reaction_time=0.2, human_speed=1.6)
    assert "ssm" not in scenario_from_dict({"task": TASK}).meta
    with pytest.raises(ConfigError, match=r"ssm\.reaction_tme: unknown parameter"):
        scenario_from_dict({"task": TASK, "ssm": {"reaction_tme": 0.2}})
    with pytest.raises(ConfigError, match=r"ssm\.human_speed"):
        scenario_from_dict({"task": TASK, "ssm": {"human_speed": -1.0}})
    with pytest.raises(ConfigError, match="ssm: expected a table"):
        scenario_from_dict({"task": TASK, "ssm": 3})


def test_ssm_plots_take_and_return_axes(empty_scenario, tmp_path):
    pytest.importorskip("matplotlib")
    from elbowroom.viz.plots import new_axes
    from elbowroom.viz.ssm_plots import save_ssm_figure, ssm_rate, ssm_separation

    rec = elbowroom.run(empty_scenario, "none", ssm=True)
    ax = new_axes()
    assert ssm_rate(rec, ax) is ax
    assert ssm_separation(rec) is not None
    assert save_ssm_figure(rec, tmp_path / "ssm.png").stat().st_size > 0
    with pytest.raises(InputError, match="record: not a supervised run"):
        ssm_rate(elbowroom.run(empty_scenario, "none"))


# ----------------------------------------------------------------- evaluate --ssm metrics
def _fake_run(sc, q, rate):
    """A SupervisedRun of commands ``q`` (hand-built, not a supervisor's)."""
    n = len(q)
    progress = np.concatenate([[0.0], np.cumsum(rate[1:]) * sc.dt])
    return SupervisedRun(
        t=sc.times, progress=progress, rate=rate, separation=np.full(n, np.inf),
        protective=np.zeros(n), slack=np.full(n, np.inf),
        stop=np.where(rate == 0.0, HALTED, RUNNING), q=q, qd=np.zeros_like(q),
        margin=np.full(n, np.inf), ok=np.ones(n, bool), flags=[()] * n,
        meta={"runtime_s": 0.0}, pair=np.zeros((n, 2), int),
    )  # fmt: skip


def test_metrics_count_motion_towards_a_person_inside_s_p(empty_scenario):
    # The commands turn joint 1 by 0.01 rad per sample for samples 10..19, else rest.
    # A point obstacle sits 0.2 m from the flange, on the side the flange turns to:
    # S (about 0.2 - 0.1 - 0.055 m) is far below S_p (>= v_h T_r = 0.3 m), and each of
    # the 10 moving samples brings the flange closer: exactly 10 samples, by hand.
    sc = empty_scenario
    robot = sc.robot
    q0 = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.9, 0.0])
    turn = np.clip(np.arange(N) - 9, 0, 10) * 0.01
    q = np.repeat(q0[None], N, 0)
    q[:, 0] += turn
    flange = robot.fk(q0)[:3, 3]
    towards = np.cross([0.0, 0.0, 1.0], flange)  # the flange's velocity direction at +q1
    point = flange + 0.2 * towards / np.linalg.norm(towards)
    obst = np.repeat(np.repeat(point[None, None, None], 2, 2), N, 0)  # (N, 1, 2, 3)
    sc = sc.replace(obstacles=obst)
    rate = np.ones(N)
    m = ssm_metrics(sc, _fake_run(sc, q, rate), P)
    assert m["towards_inside"] == 10
    assert m["outside_limits"] == 0 and m["nan_count"] == 0
    assert m["throughput"] == pytest.approx(1.0)
    # Turning away from it: none.
    q_away = np.repeat(q0[None], N, 0)
    q_away[:, 0] -= turn
    assert ssm_metrics(sc, _fake_run(sc, q_away, rate), P)["towards_inside"] == 0


def test_metrics_throughput_and_summary(empty_scenario):
    sc = empty_scenario
    q = np.repeat(np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.9, 0.0])[None], N, 0)
    rate = np.ones(N)
    rate[N // 2 :] = 0.0  # stopped half way: progress (N/2 - 1) dt of (N - 1) dt
    m = ssm_metrics(sc, _fake_run(sc, q, rate), P)
    assert m["throughput"] == pytest.approx((N // 2 - 1) / (N - 1))
    assert m["stopped_share"] == pytest.approx(0.5) and m["rest_share"] == pytest.approx(0.5)
    assert m["towards_inside"] == 0 and m["wrist_forced_loss"] == 0.0  # nobody there
    rows = [{"method": k, **m} for k in ("none+ssm", "paper+ssm", "exact+ssm")]
    summary = summarize(rows)
    assert [s["lost_sum"] for s in summary] == pytest.approx([1.0 - m["throughput"]] * 3)
    assert "NOT met" in markdown_ssm_summary(summary)  # equal losses: ratio 1 > 1/3


def test_cli_evaluate_ssm_writes_its_files_and_keeps_a_users(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    from elbowroom.cli import main

    out = tmp_path / "ssm"
    args = ["evaluate", "--ssm", "--scenarios", "1", "--samples", "40", "--workers", "1",
            "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    assert "ssm.json, ssm.md, ssm.png in" in capsys.readouterr().out
    assert {p.name for p in out.iterdir()} == {"ssm.json", "ssm.md", "ssm.png"}
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "ssm.md").write_text("my notes")
    assert main([*args[:-1], str(mine)]) == 2
    err = capsys.readouterr().err
    assert "is not empty (1 entries); pass --overwrite" in err
    assert "the files of this run's names are replaced, other files are kept" in err
    assert (mine / "ssm.md").read_text() == "my notes"
    assert main([*args[:-1], str(mine), "--overwrite"]) == 0
    assert (mine / "ssm.md").read_text().startswith("| method |")


def test_ssm_evaluation_plot_and_its_errors(tmp_path):
    pytest.importorskip("matplotlib")
    from elbowroom.viz.ssm_plots import save_ssm_evaluation_figure, ssm_evaluation

    rows = [{"scenario": i, "method": m, "lost": x}
            for i, (a, b) in enumerate([(1.0, 0.5), (0.6, 0.2)])
            for m, x in (("none+ssm", a), ("exact+ssm", b))]  # fmt: skip
    bound = [{"scenario": 1, "loss_bound": 0.1}, {"scenario": 0, "loss_bound": 0.3}]
    ax_c, ax_b = ssm_evaluation(rows, bound)
    heights = [p.get_height() for p in ax_b.patches]
    np.testing.assert_allclose(heights, [1.6, 0.7])  # the losses summed per method
    labels = [t.get_text() for t in ax_b.get_legend().get_texts()]
    assert labels == ["target: none+ssm / 3 = 0.5", "bound: least loss of any compliant run = 0.4"]
    # ECDF of the throughput: per method (and the bound), sorted.
    np.testing.assert_allclose(ax_c.lines[0].get_xdata(), [0.0, 0.4])
    np.testing.assert_allclose(ax_c.lines[2].get_xdata(), [0.7, 0.9])
    assert save_ssm_evaluation_figure(rows, tmp_path / "e.png", bound).stat().st_size > 0
    with pytest.raises(InputError, match="rows: empty"):
        ssm_evaluation([])
    with pytest.raises(InputError, match="rows: expected evaluate --ssm rows"):
        ssm_evaluation([{"method": "none+ssm"}])
    with pytest.raises(InputError, match="bound_rows: 1 scenarios, the rows have 2"):
        ssm_evaluation(rows, bound[:1])
