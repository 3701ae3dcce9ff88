"""The command line end to end, headless: reproduce, simulate, errors, extension hook."""

from __future__ import annotations

import contextlib
import io
import json
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from elbowroom import cli
from elbowroom.experiments import report
from elbowroom.experiments.simulation import RunRecord

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "paper.toml"
#: The issue's bound on the tracking error at every sample, m.
TRACKING_TOL = 1e-9
STRIDE = "50"
EXPECTED = (
    "fig07_alpha.png",
    "fig08_alpha_rate.png",
    "fig09_alpha_acceleration.png",
    "fig10_joints_123.png",
    "fig11_joints_4567.png",
    "fig12_joint_rates.png",
    "fig13_joint_accelerations.png",
    "fig14_distances.png",
    "margin_over_time.png",
    "fig05_scene_0390.png",
    "fig06_scene_0076.png",
    "fig06_scene_0179.png",
    "fig06_scene_0407.png",
    "run.csv",
    "run.npz",
    "summary.json",
    "tradeoff.png",
    "viewer.html",
    "tradeoff.json",
    "run.mcap",
)


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = cli.main(["reproduce", "--out", str(out), "--animation-stride", STRIDE])
    return code, out, buf.getvalue()


def test_reproduce_writes_every_output(reproduced):
    code, out, _ = reproduced
    assert code == 0
    for name in EXPECTED:
        assert (out / name).stat().st_size > 0, name
    anim = [p for p in out.iterdir() if p.stem == "animation"]
    assert len(anim) == 1 and anim[0].suffix in (".mp4", ".gif")
    assert anim[0].stat().st_size > 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["outputs"]) == {*EXPECTED, anim[0].name}


def test_reproduce_record_is_sound(reproduced):
    _, out, _ = reproduced
    rec = RunRecord.load_npz(out / "run.npz")
    assert rec.n_steps == 1000
    assert np.all(rec.tracking_position <= TRACKING_TOL)
    for name in rec._ARRAYS:
        arr = getattr(rec, name)
        if arr.dtype.kind == "f":
            assert not np.isnan(arr).any(), name
    # No joint jumps: per-sample change within the speed limit times T, or reported.
    speed = np.asarray(rec.meta["max_speed"])
    over = (np.abs(np.diff(rec.q, axis=0)) > speed * rec.dt).any(axis=1)
    checks = json.loads((out / "summary.json").read_text())["checks"]
    assert checks["joint_jump_count"] == int(over.sum())
    assert checks["nan_fields"] == []
    csv_rows = (out / "run.csv").read_text().strip().splitlines()
    assert len(csv_rows) == 1001


def test_reproduce_summary_and_table(reproduced):
    _, out, printed = reproduced
    summary = json.loads((out / "summary.json").read_text())
    for key in (
        "min_clearance_m",
        "min_margin_m",
        "share_imminent",
        "max_tracking_position_m",
        "peak_joint_speed_fraction",
        "peak_abs_dalpha_f_rad_s",
        "peak_abs_d2alpha_f_rad_s2",
        "runtime_s",
    ):
        assert summary[key] is not None, key
    assert summary["pole_per_s"] == 0.2 and summary["samples"] == 1000
    for row in (
        "minimum clearance",
        "minimum margin",
        "imminent collision",
        "tracking error",
        "peak joint speed",
        "peak |d alpha_f/dt|",
        "peak |d2 alpha_f/dt2|",
        "runtime",
        "joint-limit excursions",
        "joint jumps",
    ):
        assert row in printed, row
    study = json.loads((out / "tradeoff.json").read_text())
    assert [s["pole_per_s"] for s in study] == list(cli.DEFAULT_POLES)
    assert study[0]["min_clearance_m"] == pytest.approx(summary["min_clearance_m"])


def test_simulate_example_matches_reproduce(reproduced, tmp_path):
    _, out_rep, _ = reproduced
    code = cli.main(
        [
            "simulate",
            str(EXAMPLE),
            "--out",
            str(tmp_path),
            "--no-animation",
            "--pole",
            "0.2",
            "--quiet",
        ]
    )
    assert code == 0
    for name in EXPECTED:
        assert (tmp_path / name).stat().st_size > 0, name
    assert not any(p.stem == "animation" for p in tmp_path.iterdir())
    a = RunRecord.load_npz(tmp_path / "run.npz")
    b = RunRecord.load_npz(out_rep / "run.npz")
    np.testing.assert_array_equal(a.alpha_f, b.alpha_f)
    np.testing.assert_array_equal(a.q, b.q)


def _run(argv, capsys):
    code = cli.main(argv)
    err = capsys.readouterr().err
    return code, err


def test_user_errors_are_one_line_exit_2(tmp_path, capsys):
    code, err = _run(["simulate", str(tmp_path / "nope.toml"), "--out", str(tmp_path)], capsys)
    assert code == 2 and "file: cannot read" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    bad = tmp_path / "bad.toml"
    bad.write_text("[task]\ncentre = [0.4, -0.2, 0.2]\nradius = 0.2\n[safety]\nr_min = 0.5\n")
    code, err = _run(["simulate", str(bad), "--out", str(tmp_path)], capsys)
    assert code == 2 and "safety.r_min: must be <= safety.r_max (0.2), got 0.5" in err
    assert len(err.strip().splitlines()) == 1
    far = tmp_path / "far.toml"
    far.write_text("[task]\ncentre = [3.0, 0.0, 0.2]\nradius = 0.2\nsamples = 10\n")
    out = str(tmp_path / "out")  # a non-empty folder is refused before the run (issue 16)
    code, err = _run(["simulate", str(far), "--out", out, "--quiet"], capsys)
    assert code == 2 and "out of reach" in err and "Traceback" not in err


def test_usage_errors(capsys):
    assert cli.main([]) == 2
    assert cli.main(["reproduce", "--pole", "-1"]) == 2
    assert "must be a finite number > 0" in capsys.readouterr().err
    assert cli.main(["reproduce", "--animation-stride", "0"]) == 2
    assert cli.main(["frobnicate"]) == 2
    assert cli.main(["--help"]) == 0


def test_extension_hook(monkeypatch, capsys):
    mod = types.ModuleType("elbowroom_fake_ext")
    calls = []

    def register(subparsers):
        p = subparsers.add_parser("fake")
        p.add_argument("--x", type=int, default=1)
        p.set_defaults(func=lambda args: calls.append(args.x) or 7)

    mod.register = register
    monkeypatch.setitem(sys.modules, "elbowroom_fake_ext", mod)
    monkeypatch.setattr(cli, "EXTENSIONS", ("elbowroom_fake_ext", "elbowroom_not_there_at_all"))
    assert cli.main(["fake", "--x", "3"]) == 7
    assert calls == [3]
    assert capsys.readouterr().err == ""  # the missing module is skipped silently


def test_validate_missing_prints_a_message(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(
        sys.modules, "elbowroom.validation.replay", types.ModuleType("elbowroom.validation.replay")
    )
    assert cli._validate(tmp_path / "run.npz", tmp_path) == 0
    assert "validate_run is not available" in capsys.readouterr().err


def test_validate_called_when_present(monkeypatch, tmp_path, capsys):
    mod = types.ModuleType("elbowroom.validation.replay")
    seen = []
    mod.validate_run = lambda path, out: seen.append((path, out)) or {"ok": True}
    monkeypatch.setitem(sys.modules, "elbowroom.validation.replay", mod)
    assert cli._validate(tmp_path / "run.npz", tmp_path / "v") == 0
    assert seen == [(tmp_path / "run.npz", tmp_path / "v")]


def test_plain_table_without_rich(reproduced, monkeypatch, capsys):
    _, out, _ = reproduced
    summary = json.loads((out / "summary.json").read_text())
    study = json.loads((out / "tradeoff.json").read_text())
    monkeypatch.setitem(sys.modules, "rich", None)
    monkeypatch.setitem(sys.modules, "rich.console", None)
    monkeypatch.setitem(sys.modules, "rich.table", None)
    report.print_tables(summary, summary["checks"], study)
    text = capsys.readouterr().out
    assert "minimum clearance (links)" in text and "pole (1/s)" in text
    assert "┃" not in text  # plain text, not a rich table


def test_reproduce_writes_the_run_as_a_ros2_bag(reproduced):
    """run.mcap beside run.npz: the joint commands read back bitwise (issue 18)."""
    from elbowroom.experiments.simulation import RunRecord
    from elbowroom.io.rosbag import read_run

    _, out, _ = reproduced
    bag = read_run(out / "run.mcap")
    rec = RunRecord.load_npz(out / "run.npz")
    np.testing.assert_array_equal(bag["q"], rec.q)
