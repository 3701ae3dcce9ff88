"""Reliability (issue 16): defects found by using the tools as a new user would.

Each test reproduces one defect of the issue (it failed before the fix): tracker dropouts,
output locations, input bounds, one-line errors, malformed run files, atomic outputs.
"""

from __future__ import annotations

import contextlib
import io
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from elbowroom import cli

#: Samples of the short scenarios below (enough for a dropout of ten samples).
N_SAMPLES = 40
#: Samples of the tracks left out (the tracker lost every point), indices.
GAP = range(10, 20)
DT = 0.06

SCENARIO = """
name = "gap"
[task]
type = "circle"
centre = [0.4, -0.2, 0.2]
radius = 0.1
rides = 1
samples = {n}
orientation = [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]

[filter]
dt = {dt}

[obstacles.tracks]
file = "arm.csv"
segments = [["sh", "el"], ["el", "ha"]]
timeout = 0.2
"""


def write_gap_scenario(folder: Path, n: int = N_SAMPLES, gap=GAP) -> Path:
    """A TOML scenario reading tracks with a dropout of every point over ``gap``."""
    rows = ["time,id,x,y,z"]
    for i in range(n):
        if i in gap:
            continue
        t = i * DT
        rows += [f"{t},sh,0.1,-0.6,0.6", f"{t},el,0.3,-0.5,0.6", f"{t},ha,0.45,-0.4,0.55"]
    (folder / "arm.csv").write_text("\n".join(rows) + "\n")
    path = folder / "s.toml"
    path.write_text(SCENARIO.format(n=n, dt=DT))
    return path


def run_cli(*argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


FAST = ("--no-animation", "--pole", "0.2", "-q")


# ---------------------------------------------------------------------- 1 dropouts
def test_tracker_dropout_runs_through_every_tool(tmp_path):
    """Defect 1: a tracker dropout (NaN points) ran into a traceback in render._limits."""
    scenario = write_gap_scenario(tmp_path)
    out = tmp_path / "out"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # e.g. matplotlib's log scale of zero rates
        code, _, err = run_cli("simulate", scenario, "--out", out, *FAST)
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["checks"]["nan_fields"] == []  # missing points are not a defect of the run
    # 2 elements, samples from the end of the timeout (0.2 s after sample 9) to sample 19.
    assert summary["checks"]["missing_obstacle_samples"] > 0
    assert (out / "scene_0013.png").is_file() and (out / "viewer.html").is_file()
    assert (out / "tradeoff.png").is_file()  # rates of 0 (no avoidance): a linear axis


def test_renderer_view_ignores_missing_points():
    """The scene box spans the finite points only (all-NaN obstacles at some samples)."""
    pytest.importorskip("matplotlib")
    from elbowroom.experiments.scenarios import paper_experiment
    from elbowroom.experiments.simulation import run_batch
    from elbowroom.viz.render import SceneRenderer

    sc = paper_experiment(n_samples=20)
    obs = sc.obstacles.copy()
    obs[5:12] = np.nan
    rec = run_batch(sc.replace(obstacles=obs))
    r = SceneRenderer(rec)
    lo, hi = r.ax.get_xlim()
    assert np.isfinite([lo, hi]).all() and hi > lo
    r.draw(7)  # a sample with every obstacle missing


def test_validate_handles_missing_points(tmp_path):
    """validate refused a run with dropouts ("obstacles: contains N non-finite value(s)")."""
    pytest.importorskip("pybullet")
    from elbowroom.experiments.config import load_scenario
    from elbowroom.experiments.simulation import run_batch
    from elbowroom.validation.replay import validate_run

    rec = run_batch(load_scenario(write_gap_scenario(tmp_path, n=24, gap=range(4, 16))))
    assert np.isnan(rec.obstacles).any()
    res = validate_run(rec, tmp_path / "val", substeps=2)
    assert any("missing" in note for note in res["notes"])
    assert res["mesh"]["min_distance_m"] > 0.0
    text = (tmp_path / "val" / "validation.json").read_text()
    json.loads(text, parse_constant=pytest.fail)  # strict JSON: no NaN / Infinity


# ---------------------------------------------------------------------- 2 output folder
TINY = """
name = {name}
[task]
type = "circle"
centre = [0.4, -0.2, 0.2]
radius = 0.1
samples = 12
"""


@pytest.mark.parametrize("name", ["../../escape", "/tmp/elbowroom-escape-abs", "~", ".."])
def test_scenario_name_cannot_choose_the_output_folder(tmp_path, monkeypatch, name):
    """Defect 2: ``name = "../../x"`` or an absolute path wrote the outputs there."""
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    (work / "s.toml").write_text(TINY.format(name=json.dumps(name)))
    monkeypatch.chdir(work)
    code, _, err = run_cli("simulate", "s.toml", *FAST)
    assert code == 0, err
    (folder,) = (work / "out").iterdir()
    assert (folder / "summary.json").is_file()
    assert folder.name == cli.safe_folder_name(name) and "/" not in folder.name
    assert not (tmp_path / "escape").exists()
    assert not Path("/tmp/elbowroom-escape-abs").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a"]


# ---------------------------------------------------------------------- 3 element counts
def test_tracks_with_many_ids_are_refused_before_sampling(tmp_path):
    """Defect 3: 20,000 ids in a 588 kB CSV gave obstacles of (200, 20000, 2, 3), 3 GB."""
    from elbowroom.errors import ConfigError
    from elbowroom.experiments.config import MAX_OBSTACLES, load_scenario
    from elbowroom.experiments.tracks import load_tracks
    from elbowroom.safety.geometry import MAX_ELEMENTS

    ids = MAX_ELEMENTS + 1
    rows = ["time,id,x,y,z", *(f"0.0,p{i},0.5,0.5,0.5" for i in range(ids))]
    (tmp_path / "arm.csv").write_text("\n".join(rows) + "\n")
    with pytest.raises(ConfigError, match=rf"at most {MAX_ELEMENTS} obstacle elements"):
        load_tracks(tmp_path / "arm.csv").sample(np.arange(3) * DT)
    (tmp_path / "s.toml").write_text(SCENARIO.format(n=10, dt=DT).replace(
        '[["sh", "el"], ["el", "ha"]]', "[]"))  # fmt: skip
    with pytest.raises(ConfigError, match=rf"obstacles\.tracks: at most {MAX_OBSTACLES}"):
        load_scenario(tmp_path / "s.toml")
    # At the limit: accepted (static points use part of the budget).
    rows = ["time,id,x,y,z", *(f"0.0,p{i},0.5,0.5,0.5" for i in range(MAX_OBSTACLES))]
    (tmp_path / "arm.csv").write_text("\n".join(rows) + "\n")
    assert load_scenario(tmp_path / "s.toml").obstacles.shape == (10, MAX_OBSTACLES, 2, 3)


def test_api_element_bound(tmp_path):
    """Defect 3: the API had no cap (one exact step took 3.4 s with 1e4 segments)."""
    from elbowroom import Robot, SafetyVolume
    from elbowroom.errors import InputError
    from elbowroom.experiments.scenarios import paper_experiment
    from elbowroom.experiments.simulation import run, run_batch
    from elbowroom.safety.feasible import feasible_set
    from elbowroom.safety.geometry import MAX_ELEMENTS, as_obstacles

    many = np.full((MAX_ELEMENTS + 1, 2, 3), 0.5)
    assert as_obstacles(many[:MAX_ELEMENTS]).shape == (MAX_ELEMENTS, 2, 3)
    with pytest.raises(InputError, match=rf"obstacles: at most {MAX_ELEMENTS} elements"):
        as_obstacles(many)
    with pytest.raises(InputError, match="MAX_ELEMENTS"):
        as_obstacles(many[:, 0])  # points
    robot = Robot.iiwa7()
    pose = paper_experiment(n_samples=2).poses[0]
    with pytest.raises(InputError, match="obstacles: at most"):
        feasible_set(robot, pose, many, SafetyVolume(0.1, 0.2))
    from elbowroom import Avoider

    strict = Avoider(robot, dt=DT, pole=0.2, safety=SafetyVolume(0.1, 0.2), strict=True)
    with pytest.raises(InputError, match="obstacles: at most"):
        strict.step(pose, many)
    sc = paper_experiment(n_samples=3)
    sc = sc.replace(obstacles=np.broadcast_to(many, (3, *many.shape)))
    for fn in (run, run_batch):
        with pytest.raises(InputError, match=r"scenario\.obstacles: at most"):
            fn(sc)


# ---------------------------------------------------------------------- 4 one-line errors
ARM = """
[[obstacles.human_arms]]
base = [-0.05, -0.25, 0.5]
base_radius = {base_radius}
base_turns = 1
shoulder_range = 0.4
shoulder_offset = 0.4
shoulder_turns = 1
elbow_range = 0.4
elbow_offset = 0.4
elbow_turns = 1
upper_length = {upper_length}
"""


def _one_line_error(capsys_err: str, code: int, pattern: str) -> None:
    import re

    assert code == 2, capsys_err
    lines = capsys_err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in capsys_err, capsys_err
    assert re.search(pattern, lines[0]), lines[0]
    assert lines[0].startswith("elbowroom simulate: error: ")


@pytest.mark.parametrize(
    ("case", "pattern"),
    [
        ("binary_csv", r"tracks line 1: arm\.csv: .*binary"),
        ("object_npz", r"tracks: arm\.npz: array 'id' holds Python objects"),
        ("dev_zero", r"not a regular file"),
        ("dt_tiny", r"filter\.dt: must be in \[1e-05, 1\] s, got 1e-300"),
        ("dt_huge", r"filter\.dt: must be in .* got 1e\+308"),
        ("pole_tiny", r"filter\.pole: pole \* dt = .* below 1e-09"),
        ("upper_length", r"human_arms\[0\]\.upper_length: must be at most 2 m, got 1e\+300"),
        ("base_radius", r"human_arms\[0\]\.base_radius: must be at most 2 m, got 1e\+300"),
    ],
)
def test_simulate_gives_one_line_errors(tmp_path, case, pattern):
    """Defect 4: tracebacks (UnicodeDecodeError, ValueError, ZeroDivisionError, LinAlgError)."""
    scenario = write_gap_scenario(tmp_path, n=10, gap=())
    text = scenario.read_text()
    if case == "binary_csv":
        (tmp_path / "arm.csv").write_bytes(bytes(range(256)) * 8)
    elif case == "object_npz":
        np.savez(tmp_path / "arm.npz", time=np.zeros(1), id=np.array([{}], dtype=object),
                 x=np.zeros(1), y=np.zeros(1), z=np.zeros(1))  # fmt: skip
        text = text.replace('"arm.csv"', '"arm.npz"')
    elif case == "dev_zero":
        (tmp_path / "arm.csv").unlink()
        (tmp_path / "arm.csv").symlink_to("/dev/zero")
    elif case.startswith("dt"):
        text = text.replace(f"dt = {DT}", "dt = 1e-300" if case == "dt_tiny" else "dt = 1e308")
    elif case == "pole_tiny":
        text = text.replace(f"dt = {DT}", f"dt = {DT}\npole = 1e-12")
    else:
        big = {"upper_length": 0.3, "base_radius": 0.05, case: 1e300}
        text = text.split("[obstacles.tracks]")[0] + ARM.format(**big)
    scenario.write_text(text)
    code, _, err = run_cli("simulate", scenario, "--out", tmp_path / "o", *FAST)
    _one_line_error(err, code, pattern)
    assert not (tmp_path / "o").exists()  # refused before any output


def test_filter_refuses_unrepresentable_pole_times_dt():
    """Defect 4: Avoider(..., dt=1e-20, pole=5) raised a raw ZeroDivisionError."""
    from elbowroom import Avoider, CriticallyDampedFilter, Robot, SafetyVolume
    from elbowroom.control.filter import MIN_M, zoh_coefficients
    from elbowroom.errors import InputError

    with pytest.raises(InputError, match=r"pole, dt: m = pole \* dt = 5e-20 is below 1e-09"):
        Avoider(Robot.iiwa7(), dt=1e-20, pole=5, safety=SafetyVolume(0.1, 0.2))
    with pytest.raises(InputError, match="overflows"):
        CriticallyDampedFilter(1e200, 1e200)
    with pytest.raises(InputError, match="overflows"):
        zoh_coefficients(1e200, 1e200)
    f = CriticallyDampedFilter(MIN_M, 1.0, 0.0)  # the bound itself: a working filter
    f.step(1.0)  # one sample of delay
    assert 0.0 < f.step(1.0) < 1e-15 and np.isfinite(f.coefficients).all()  # ~ m^2 / 2


# ---------------------------------------------------------------------- 5 malformed run files
@pytest.fixture(scope="module")
def good_run(tmp_path_factory):
    from elbowroom.experiments.scenarios import paper_experiment
    from elbowroom.experiments.simulation import run_batch

    rec = run_batch(paper_experiment(n_samples=12))
    return {k: getattr(rec, k) for k in rec._ARRAYS}, rec.meta


def _write_malformed(folder: Path, case: str, good_run) -> Path:
    import zipfile

    arrays, meta = good_run
    path = folder / f"{case}.npz"
    if case == "text":
        path.write_text("time,id,x,y,z\n")
    elif case == "object":
        np.savez(path, **{**arrays, "q": np.array([None] * 12, dtype=object)},
                 meta=json.dumps(meta))  # fmt: skip
    elif case == "meta_not_json":
        np.savez(path, **arrays, meta="{not json")
    elif case == "missing_array":
        np.savez(path, **{k: v for k, v in arrays.items() if k != "q"}, meta=json.dumps(meta))
    elif case == "missing_meta_key":
        np.savez(
            path, **arrays, meta=json.dumps({k: v for k, v in meta.items() if k != "geometry"})
        )
    elif case == "q_shape":
        np.savez(path, **{**arrays, "q": arrays["q"][:, :6]}, meta=json.dumps(meta))
    elif case == "huge_header":  # an .npy header claiming 5 TiB, no data behind it
        buf = io.BytesIO()
        np.lib.format.write_array_header_1_0(
            buf, {"descr": "<f8", "fortran_order": False, "shape": (5 * 2**40 // 8,)}
        )
        np.savez(path, **arrays, meta=json.dumps(meta))
        with zipfile.ZipFile(path, "a") as zf:
            zf.writestr("t_big.npy", buf.getvalue())
    return path


MALFORMED = {
    "text": "not a readable NPZ file",
    "object": "array 'q' holds Python objects",
    "meta_not_json": "'meta' is not JSON",
    "missing_array": r"missing array\(s\) \['q'\]",
    "missing_meta_key": "'meta' lacks the key 'geometry'",
    "q_shape": r"array 'q' has shape \(12, 6\), expected \(N, 7\)",
    "huge_header": "beyond 2147483648 bytes",
}


@pytest.mark.parametrize("command", ["validate", "view"])
@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_run_files_give_one_clear_error(tmp_path, good_run, command, case):
    """Defect 5: tracebacks (KeyError, IndexError, MemoryError) or raw one-liners."""
    import re

    if command == "validate":
        pytest.importorskip("pybullet")
    path = _write_malformed(tmp_path, case, good_run)
    code, _, err = run_cli(command, path, "--out", tmp_path / "o")
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("pybullet build")]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"elbowroom {command}: error: run file "), lines[0]
    assert str(path) in lines[0] and re.search(MALFORMED[case], lines[0]), lines[0]
    assert not (tmp_path / "o").exists()


def test_load_npz_checks_before_loading(tmp_path, good_run):
    """The same checks on the API: RunRecord.load_npz raises InputError naming the file."""
    from elbowroom.errors import InputError
    from elbowroom.experiments.simulation import RunRecord

    for case, pattern in MALFORMED.items():
        path = _write_malformed(tmp_path, case, good_run)
        with pytest.raises(InputError, match=pattern):
            RunRecord.load_npz(path)
    arrays, meta = good_run
    np.savez(tmp_path / "ok.npz", **arrays, meta=json.dumps(meta))
    assert RunRecord.load_npz(tmp_path / "ok.npz").n_steps == 12


# ---------------------------------------------------------------------- 6 sizes and counts
def test_sizes_are_checked_on_what_is_read(tmp_path):
    """Defect 6: a .csv symlink to /dev/zero passed the stat size check and was read on."""
    import os

    from elbowroom._safeio import MAX_LINE_BYTES, text_lines
    from elbowroom.errors import ConfigError
    from elbowroom.experiments.tracks import load_tracks

    fifo = tmp_path / "fifo.csv"
    os.mkfifo(fifo)
    with pytest.raises(ConfigError, match="not a regular file"):
        load_tracks(fifo)  # would block on open
    with pytest.raises(ConfigError, match="is a directory"):
        load_tracks(tmp_path)
    big = tmp_path / "big.csv"
    big.write_text("time,id,x,y,z\n" + "0.0,a,0.1,0.2,0.3\n" * 100)
    with pytest.raises(ConfigError, match="more than 1000 bytes"):
        list(text_lines(big, "tracks", 1000))  # counted while reading, not from stat
    assert len(list(text_lines(big, "tracks", 10_000))) == 101
    long = tmp_path / "long.csv"
    long.write_bytes(b"time,id,x,y,z\n" + b"1" * (MAX_LINE_BYTES + 10))
    with pytest.raises(ConfigError, match=r"tracks line 2: long\.csv: line longer than 4096"):
        load_tracks(long)


def test_evaluate_counts_are_bounded():
    """Defect 6: evaluate --samples 1e8 grew to 3.5 GB, then a MemoryError traceback."""
    from elbowroom.errors import InputError
    from elbowroom.experiments.evaluate import MAX_SAMPLES, MAX_SCENARIOS, MAX_WORKERS, evaluate

    for kwargs, pattern in (
        ({"n_samples": MAX_SAMPLES + 1}, "n_samples: at most 20000"),
        ({"n_scenarios": MAX_SCENARIOS + 1}, "n_scenarios: at most"),
        ({"workers": MAX_WORKERS + 1}, "workers: at most"),
    ):
        args = {"n_scenarios": 1, "out_dir": None, **kwargs}
        with pytest.raises(InputError, match=pattern):
            evaluate(args.pop("n_scenarios"), **args)
    code, _, err = run_cli("evaluate", "--samples", "100000000", "--out", "unused")
    assert code == 2 and "must be <= 20000, got '100000000'" in err


# ---------------------------------------------------------------------- 7 atomic outputs
def _snapshot(folder: Path) -> dict[str, str]:
    import hashlib

    return {
        p.name: hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "<dir>"
        for p in sorted(folder.iterdir())
    }


def _tiny(folder: Path, samples: int) -> Path:
    path = folder / f"tiny{samples}.toml"
    path.write_text(TINY.format(name='"tiny"').replace("samples = 12", f"samples = {samples}"))
    return path


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """A folder with a complete run A, and the snapshots of runs A and B (another run)."""
    base = tmp_path_factory.mktemp("runs")
    a, b = _tiny(base, 12), _tiny(base, 9)  # B renders other iterations: A's are stale
    ref_b = base / "ref_b"
    assert run_cli("simulate", b, "--out", ref_b, *FAST)[0] == 0
    return base, a, b, _snapshot(ref_b)


def _fresh_run_a(base: Path, a: Path, name: str) -> tuple[Path, dict]:
    out = base / name
    assert run_cli("simulate", a, "--out", out, *FAST)[0] == 0
    return out, _snapshot(out)


def test_rerun_is_refused_without_overwrite_and_keeps_user_files(two_runs):
    """Defect 7: a re-run silently replaced run.csv/summary.json and left stale files."""
    base, a, b, snap_b = two_runs
    out, snap_a = _fresh_run_a(base, a, "refuse")
    code, _, err = run_cli("simulate", b, "--out", out, *FAST)
    assert code == 2 and "is not empty (a previous run); pass --overwrite" in err
    assert _snapshot(out) == snap_a
    (out / "notes.txt").write_text("the user's own file")
    code, _, err = run_cli("simulate", b, "--out", out, *FAST, "--overwrite")
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert sorted(summary["outputs"]) == sorted(snap_b)  # the run's files, listed
    assert sorted(p.name for p in out.iterdir()) == sorted([*snap_b, "notes.txt"])
    assert "scene_0011.png" in snap_a and not (out / "scene_0011.png").exists()  # stale: gone
    assert (out / "notes.txt").read_text() == "the user's own file"  # never listed: kept
    assert run_cli("simulate", b, "--out", base / "afile.txt", *FAST)[0] == 0  # new folder
    (base / "plain").write_text("x")
    code, _, err = run_cli("simulate", b, "--out", base / "plain", *FAST)
    assert code == 2 and "is a file, expected a folder" in err


def test_ctrl_c_during_the_simulation_exits_130(two_runs, monkeypatch):
    """Defect 7: Ctrl-C gave a KeyboardInterrupt traceback."""
    import elbowroom.experiments.simulation as sim

    base, a, _, _ = two_runs

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(sim, "run_batch", interrupted)
    code, _, err = run_cli("simulate", a, "--out", base / "never", *FAST)
    assert code == 130 and err.strip() == (
        f"elbowroom simulate: interrupted; {base / 'never'} holds what it held before"
    )
    assert not (base / "never").exists()


def _count_commits(monkeypatch) -> list[int]:
    import elbowroom._atomic as atomic

    calls, real = [0], atomic._commit

    def counting(tmp, path):
        calls[0] += 1
        real(tmp, path)

    monkeypatch.setattr(atomic, "_commit", counting)
    return calls


@pytest.fixture(scope="module")
def files_of_run_b(two_runs):
    base, _, b, _ = two_runs
    with pytest.MonkeyPatch.context() as mp:
        calls = _count_commits(mp)
        out = base / "count"
        assert run_cli("simulate", b, "--out", out, *FAST)[0] == 0
    return calls[0]


def test_interrupt_at_random_points_leaves_a_complete_run(two_runs, files_of_run_b):
    """Defect 7 (property): interrupted at any file of run B, the folder holds all of
    run A, byte for byte, and nothing else; then run B completes into exactly its files."""
    from hypothesis import example, given, settings
    from hypothesis import strategies as st

    import elbowroom._atomic as atomic

    base, a, b, snap_b = two_runs
    n_files = files_of_run_b
    assert n_files == len(snap_b)  # every output goes through the atomic helper
    out, snap_a = _fresh_run_a(base, a, "interrupt")
    real = atomic._commit

    @settings(max_examples=4, deadline=None)
    @given(k=st.integers(0, n_files - 1), during=st.booleans())
    @example(k=0, during=False)
    @example(k=n_files - 1, during=True)
    def interrupted_at(k, during):
        calls = [0]

        def commit(tmp, path):
            if calls[0] == k:
                if during:  # half of the content, as a signal in the middle of a write
                    tmp.write_bytes(tmp.read_bytes()[: tmp.stat().st_size // 2])
                raise KeyboardInterrupt
            calls[0] += 1
            real(tmp, path)

        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(atomic, "_commit", commit)
            code, _, err = run_cli("simulate", b, "--out", out, *FAST, "--overwrite")
        assert code == 130 and "interrupted" in err
        assert _snapshot(out) == snap_a  # the previous run, complete; no temporary file

    interrupted_at()
    code, _, err = run_cli("simulate", b, "--out", out, *FAST, "--overwrite")
    assert code == 0, err
    now = _snapshot(out)
    assert sorted(now) == sorted(snap_b)
    assert all((out / name).stat().st_size > 0 for name in now)


def test_atomic_writers_leave_no_partial_file(tmp_path, monkeypatch):
    """Every writer of a run goes through _atomic: an error inside one leaves nothing."""
    import elbowroom._atomic as atomic
    from elbowroom.experiments.scenarios import paper_experiment
    from elbowroom.experiments.simulation import run_batch

    rec = run_batch(paper_experiment(n_samples=5))
    rec.save_npz(tmp_path / "run.npz")
    before = _snapshot(tmp_path)

    def broken(tmp, path):
        raise KeyboardInterrupt

    monkeypatch.setattr(atomic, "_commit", broken)
    for write in (rec.save_npz, rec.save_csv):
        with pytest.raises(KeyboardInterrupt):
            write(tmp_path / "run.npz" if write == rec.save_npz else tmp_path / "run.csv")
    assert _snapshot(tmp_path) == before


# ---------------------------------------------------------------------- 8 plausibility
@pytest.mark.parametrize(
    ("section", "entry", "pattern"),
    [
        ("avoider", "preferred = 1e300", r"avoider\.preferred: an arm angle in \[-pi, pi\]"),
        (
            "robot",
            "lengths = [1e6, 1e6, 1e6, 1e6]",
            r"robot\.lengths: index 0 \(d_bs\): must be at most 10 m",
        ),
        (
            "robot",
            "max_speed = [1e-300, 1, 1, 1, 1, 1, 1]",
            r"robot\.max_speed: speed limit of joint 1 must be in",
        ),
        (
            "robot",
            "max_speed = [1, 1, 1, 1, 1, 1, 1e6]",
            r"robot\.max_speed: speed limit of joint 7 must be in",
        ),
        ("task", "rides = 1e300", r"task\.rides: at most 3 turns \(4 samples per turn, 12"),
        ("filter", 'dt = "0.001"', r"filter\.dt: expected a number, got '0\.001'"),
        ("filter", "dt = true", r"filter\.dt: expected a number, got True"),
    ],
)
def test_absurd_scenario_values_name_the_field(tmp_path, section, entry, pattern):
    """Defect 8: absurd values were accepted silently (avoidance off, 0.68 m error, ...)."""
    from elbowroom.errors import ConfigError
    from elbowroom.experiments.config import load_scenario

    text = TINY.format(name='"x"')
    if section == "task":
        text = text.replace("samples = 12", f"samples = 12\n{entry}")
    else:
        extra = 'preset = "iiwa7"\n' if section == "robot" else ""
        text += f"\n[{section}]\n{extra}{entry}\n"
    (tmp_path / "s.toml").write_text(text)
    with pytest.raises(ConfigError, match=pattern):
        load_scenario(tmp_path / "s.toml")


def test_api_refuses_bool_complex_string_inputs():
    """Defect 8: complex obstacles accepted even with strict=True; bools as coordinates;
    dt = "0.001" and dt = True accepted; absurd robot lengths and speeds."""
    from elbowroom import Avoider, Robot, SafetyVolume
    from elbowroom.errors import ConfigError, InputError
    from elbowroom.experiments.scenarios import paper_experiment
    from elbowroom.safety.geometry import as_obstacles

    robot = Robot.iiwa7()
    pose = paper_experiment(n_samples=2).poses[0]
    vol = SafetyVolume(0.1, 0.2)
    for dt in ("0.001", True, np.bool_(True), b"1"):
        with pytest.raises(InputError, match=r"dt: expected a number, got"):
            Avoider(robot, dt=dt, pole=0.2, safety=vol)
    strict = Avoider(robot, dt=DT, pole=0.2, safety=vol, strict=True)
    segs = np.full((1, 2, 3), 0.5)
    for bad, what in (
        (segs + 0j, "complex numbers"),
        (segs > 0, "booleans"),
        (segs.astype(str), "strings"),
        ([[0.5, 0.5, None]], "Python objects"),
    ):
        with pytest.raises(InputError, match=f"obstacles: expected real numbers, got {what}"):
            strict.step(pose, bad)
        with pytest.raises(InputError, match=what):
            as_obstacles(bad)
    assert strict.step(pose, segs.astype(np.int64)).ok  # integers are numbers
    with pytest.raises(InputError, match=r"pose: expected real numbers, got booleans"):
        robot.ik(np.eye(4) > 0, 0.0)
    base = {k: getattr(robot, k) for k in ("lower", "upper", "max_speed")}
    with pytest.raises(ConfigError, match=r"d_se: must be at most 10 m \(MAX_LINK_LENGTH\)"):
        Robot("big", 0.34, 1e6, 0.4, 0.126, **base)
    with pytest.raises(ConfigError, match=r"max_speed: speed limit of joint 1 must be in"):
        Robot("slow", 0.34, 0.4, 0.4, 0.126, base["lower"], base["upper"], np.full(7, 1e-300))


# ---------------------------------------------------------------------- 9 messages
def test_messages_say_what_is_wrong(tmp_path):
    """Defect 9: "no such file" for a folder without run.npz, "pickled (object) data" for
    a text file, "non-finite value(s)" for ik(pose, None), no ``error:`` in validate."""
    from elbowroom import Robot
    from elbowroom.errors import InputError
    from elbowroom.experiments.scenarios import paper_experiment

    code, _, err = run_cli("view", tmp_path)
    assert code == 2 and "is a folder without a run.npz" in err
    text = tmp_path / "notes.npz"
    text.write_text("hello\n")
    code, _, err = run_cli("view", text)
    assert code == 2 and "not a readable NPZ file" in err and "pickled" not in err
    pose = paper_experiment(n_samples=2).poses[0]
    with pytest.raises(InputError, match="arm_angle: expected an array of numbers, got None"):
        Robot.iiwa7().ik(pose, None)
    pytest.importorskip("pybullet")
    code, _, err = run_cli("validate", tmp_path)
    line = err.strip().splitlines()[-1]
    assert code == 2 and line == (
        f"elbowroom validate: error: run: the folder {str(tmp_path)!r} holds no run.npz"
    )
    code, _, err = run_cli("validate", text)
    assert err.strip().splitlines()[-1].startswith("elbowroom validate: error: run file ")


def test_atomic_files_have_the_usual_permissions(tmp_path):
    """The temporary file must not leave outputs readable by the owner only (mkstemp: 0600)."""
    import os

    from elbowroom._atomic import write_text

    umask = os.umask(0o022)
    os.umask(umask)
    write_text(tmp_path / "a.json", "{}")
    assert (tmp_path / "a.json").stat().st_mode & 0o777 == 0o666 & ~umask


def test_staging_folders_of_live_runs_are_kept(tmp_path):
    """A run must not delete the staging folder of another run writing into the same
    folder (found by two concurrent runs); a dead run's leftover is removed."""
    import os
    import subprocess
    import sys

    from elbowroom._atomic import STAGING_PREFIX, stage_run

    done = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    dead_pid = int(done.stdout)  # exited: no such process (pids are not reused this fast)
    live = tmp_path / f"{STAGING_PREFIX}{os.getpid()}-abc"
    dead = tmp_path / f"{STAGING_PREFIX}{dead_pid}-def"
    live.mkdir()
    dead.mkdir()
    with stage_run(tmp_path) as stage:
        (stage / "summary.json").write_text('{"outputs": ["summary.json"]}')
    assert live.is_dir() and not dead.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([live.name, "summary.json"])
