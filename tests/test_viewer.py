"""The HTML viewer: its data (no browser), the page file, the CLI hook, and the page in
headless Chromium driven by Playwright (skipped only when no browser or no playwright).
"""

from __future__ import annotations

import argparse
import io
import json
import os
import re
import shutil

import numpy as np
import pytest

from elbowroom.errors import InputError
from elbowroom.experiments.scenarios import paper_experiment
from elbowroom.experiments.simulation import run_batch
from elbowroom.viz.viewer import (
    ANGLE_DECIMALS,
    LINK_RADIUS,
    POSITION_DECIMALS,
    register,
    scene_data,
    write_html,
)

#: Positions in the page are rounded to POSITION_DECIMALS of a metre.
POSITION_TOL = 0.5 * 10.0**-POSITION_DECIMALS + 1e-12
#: Angles (deg) in the page are rounded to ANGLE_DECIMALS.
ANGLE_TOL = 0.5 * 10.0**-ANGLE_DECIMALS + 1e-9
#: Arm angle recovered from rounded points: 0.1 mm over an elbow-circle radius of ~0.3 m.
ARM_ANGLE_TOL = 1e-3
#: The panel prints 2 decimals of values already rounded to 3.
PANEL_TOL = 0.005 + ANGLE_TOL
N_SHORT = 100
#: The shortest elbow-circle radius of the short run is ~0.2 m; below this the angle is noise.
MIN_CIRCLE_RADIUS = 0.05
#: The short run moves the elbow by ~0.038 rad (slow pole): enough to test the rotation.
MIN_ELBOW_TRAVEL = 0.02


@pytest.fixture(scope="module")
def record():
    return run_batch(paper_experiment(n_samples=N_SHORT))


@pytest.fixture(scope="module")
def empty_record():
    """A run with no obstacles: margin and clearance are +inf."""
    sc = paper_experiment(n_samples=20)
    sc = sc.replace(obstacles=np.zeros((20, 0, 2, 3)), obstacle_names=())
    return run_batch(sc)


# ------------------------------------------------------------------ scene data
@pytest.mark.parametrize("stride", [1, 7, N_SHORT, 1000])
def test_scene_data_shapes_and_stride(record, stride):
    d = scene_data(record, stride)
    m = -(-N_SHORT // stride)
    assert d["index"] == list(range(0, N_SHORT, stride))
    assert np.shape(d["robot"]) == (m, 5, 3)
    assert np.shape(d["reference"]) == (m, 3, 3)
    assert np.shape(d["obstacles"]) == (m, 4, 2, 3)
    assert np.shape(d["q"]) == (m, 7)
    assert np.shape(d["path"]) == (N_SHORT, 3)  # the path keeps every sample
    for key in ("t", "alpha_c", "alpha_f", "margin", "clearance", "imminent", "solid"):
        assert len(d[key]) == m, key
    assert d["link_radius"] == LINK_RADIUS
    json.dumps(d, allow_nan=False)


def test_scene_data_values(record):
    d = scene_data(record, 3)
    idx = np.array(d["index"])
    kp = record.key_points()[idx]
    robot = np.array(d["robot"])
    np.testing.assert_allclose(robot[:, 0], 0.0, atol=0)
    np.testing.assert_allclose(robot[:, 1:], kp, atol=POSITION_TOL, rtol=0)
    np.testing.assert_allclose(d["q"], np.degrees(record.q[idx]), atol=ANGLE_TOL, rtol=0)
    np.testing.assert_allclose(
        d["alpha_f"], np.degrees(record.alpha_f[idx]), atol=ANGLE_TOL, rtol=0
    )
    np.testing.assert_allclose(d["obstacles"], record.obstacles[idx], atol=POSITION_TOL, rtol=0)
    np.testing.assert_allclose(d["margin"], record.margin[idx] * 1e3, atol=0.005 + 1e-9)
    # P_col only while a collision is imminent.
    imm = record.imminent[idx]
    assert imm.any() and (~imm).any()
    for i, p in enumerate(d["p_col"]):
        if imm[i]:
            np.testing.assert_allclose(p, record.p_col[idx[i]], atol=POSITION_TOL)
        else:
            assert p == [None, None, None]
    box = np.array(d["box"])
    pts = np.concatenate([robot.reshape(-1, 3), np.array(d["obstacles"]).reshape(-1, 3)])
    assert np.all(pts >= box[:, 0]) and np.all(pts <= box[:, 1])


def test_reference_posture_is_at_the_preferred_arm_angle(record):
    """The dashed posture: same shoulder and wrist, elbow rotated by -(alpha_f - preferred)."""
    d = scene_data(record)
    robot = np.array(d["robot"])
    ref = np.array(d["reference"])
    np.testing.assert_allclose(ref[:, 0], robot[:, 1], atol=2 * POSITION_TOL)
    np.testing.assert_allclose(ref[:, 2], robot[:, 3], atol=2 * POSITION_TOL)
    ps, pe, pw, pr = robot[:, 1], robot[:, 2], robot[:, 3], ref[:, 1]
    u = (pw - ps) / np.linalg.norm(pw - ps, axis=-1, keepdims=True)

    def radial(p):
        v = p - ps
        return v - np.sum(v * u, -1, keepdims=True) * u

    a, b = radial(pe), radial(pr)
    assert np.linalg.norm(a, axis=-1).min() > MIN_CIRCLE_RADIUS
    angle = np.arctan2(np.sum(np.cross(b, a) * u, -1), np.sum(a * b, -1))
    expected = record.alpha_f - record.meta["preferred"]
    np.testing.assert_allclose(angle, expected, atol=ARM_ANGLE_TOL, rtol=0)
    assert np.ptp(expected) > MIN_ELBOW_TRAVEL  # the run does move the elbow
    geom = tuple(record.meta["geometry"])
    np.testing.assert_allclose(np.linalg.norm(pr - ps, axis=-1), geom[1], atol=2 * POSITION_TOL)


def test_scene_data_without_obstacles_has_null_margins(empty_record):
    d = scene_data(empty_record)
    assert d["margin"] == [None] * 20 and d["clearance"] == [None] * 20
    assert np.shape(d["obstacles"]) == (20, 0)
    assert d["p_col"] == [[None, None, None]] * 20
    json.dumps(d, allow_nan=False)


@pytest.mark.parametrize(
    ("stride", "shown"),
    [(0, "got 0"), (-2, "got -2"), (1.5, "got 1.5"), (True, "got True"), ("2", "got '2'")],
)
def test_stride_validation(record, tmp_path, stride, shown):
    message = "^" + re.escape(f"stride: expected a positive integer, {shown}")
    with pytest.raises(InputError, match=message):
        scene_data(record, stride)
    with pytest.raises(InputError, match=message):
        write_html(record, tmp_path / "never-written.html", stride=stride)
    assert not list(tmp_path.iterdir())


# ------------------------------------------------------------------ page file
def test_write_html_is_one_offline_file(record, tmp_path):
    out = write_html(record, tmp_path / "sub" / "run.html", stride=2)
    assert out == tmp_path / "sub" / "run.html"
    text = out.read_text("utf-8")
    assert "<script src" not in text.lower() and "<link" not in text.lower()
    assert "plotly.js v" in text  # the library itself is inlined
    assert "__ELBOWROOM_" not in text
    assert "<title>elbowroom: paper (paper)</title>" in text
    # the embedded data is the scene data (plus the title)
    start = text.index("const D = ") + len("const D = ")
    data = json.loads(text[start : text.index(";\n", start)])
    expected = scene_data(record, 2)
    expected["title"] = "elbowroom: paper (paper)"
    assert data == json.loads(json.dumps(expected))
    assert out.stat().st_size < 6e6


def test_write_html_escapes_title_and_names(record, tmp_path):
    rec = run_batch(paper_experiment(n_samples=10))
    rec.meta["obstacle_names"] = ["</script><script>alert(1)</script>"] * 4
    text = write_html(rec, tmp_path / "x.html", title="<b>run & co</b>").read_text("utf-8")
    assert "<title>&lt;b&gt;run &amp; co&lt;/b&gt;</title>" in text
    assert "</script><script>alert(1)" not in text
    assert "<\\/script><script>alert(1)<\\/script>" in text


# ------------------------------------------------------------------ CLI hook
def _parser():
    parser = argparse.ArgumentParser(prog="elbowroom")
    register(parser.add_subparsers(dest="command"))
    return parser


def test_cli_view_npz_default_out(record, tmp_path, capsys):
    npz = record.save_npz(tmp_path / "run.npz")
    args = _parser().parse_args(["view", str(npz), "--stride", "5", "--title", "T"])
    assert args.func(args) == 0
    out = tmp_path / "run.html"
    assert capsys.readouterr().out.strip() == str(out)
    assert "<title>T</title>" in out.read_text("utf-8")
    # A page that exists is replaced only with --overwrite.
    out.write_text("my page", "utf-8")
    again = _parser().parse_args(["view", str(npz), "--stride", "5"])
    assert again.func(again) == 2
    assert "exists; pass --overwrite to replace it" in capsys.readouterr().err
    assert out.read_text("utf-8") == "my page"
    forced = _parser().parse_args(["view", str(npz), "--stride", "5", "--overwrite"])
    assert forced.func(forced) == 0
    assert out.read_text("utf-8").startswith("<!DOCTYPE html>")


def test_cli_view_paper(tmp_path, capsys):
    args = _parser().parse_args(
        ["view", "paper", "--out", str(tmp_path / "p.html"), "--stride", "50"]
    )
    assert args.func(args) == 0
    text = (tmp_path / "p.html").read_text("utf-8")
    assert '"n_samples":1000' in text and '"stride":50' in text


def test_cli_view_paper_default_out(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    args = _parser().parse_args(["view", "paper", "--stride", "100"])
    assert args.func(args) == 0
    assert (tmp_path / "paper.html").is_file()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["view", "missing.npz"],
            "RUN: expected a run.npz file, a folder holding one, or 'paper', got 'missing.npz'",
        ),
        (["view", "paper", "--stride", "0"], "stride: expected a positive integer, got 0"),
    ],
)
def test_cli_view_errors(tmp_path, monkeypatch, capsys, argv, message):
    monkeypatch.chdir(tmp_path)
    args = _parser().parse_args(argv)
    assert args.func(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("elbowroom view: error: ") and message in err
    assert not list(tmp_path.glob("*.html"))


# ------------------------------------------------------------------ in a browser
#: Flags for Chromium on a machine without a display or network (see the README).
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
#: Loading the 4.8 MB page and the first WebGL frame in software rendering take ~5 s here.
LOAD_TIMEOUT_MS = 60_000
#: Robot links drawn in this orange (#e8771e) under lighting: pixels close to its hue.
MIN_ROBOT_PIXELS = 300
#: A rendered scene has shading; a blank canvas has one or two colours.
MIN_COLOURS = 200
#: Moving 60 samples moves the arm and the human arms: far more than 0.5 % of pixels change.
MIN_CHANGED_SHARE = 0.005


def _chromium() -> str | None:
    """$ELBOWROOM_CHROMIUM if set (only it), else Debian's chromium."""
    forced = os.environ.get("ELBOWROOM_CHROMIUM")
    if forced is not None:
        return shutil.which(forced)
    return shutil.which("chromium") or shutil.which("/usr/bin/chromium")


@pytest.fixture(scope="module")
def browser_page(record, tmp_path_factory):
    sync_api = pytest.importorskip(
        "playwright.sync_api",
        reason="playwright (pip install playwright) is not installed: no browser test",
    )
    exe = _chromium()
    if exe is None:
        if os.environ.get("ELBOWROOM_REQUIRE_BROWSER"):  # set by .ci/run where apt exists
            pytest.fail("no Chromium found although ELBOWROOM_REQUIRE_BROWSER is set")
        pytest.skip("no Chromium found (apt-get install chromium, or set ELBOWROOM_CHROMIUM)")
    page_path = write_html(record, tmp_path_factory.mktemp("viewer") / "run.html")
    console: list[tuple[str, str]] = []
    external: list[str] = []
    with sync_api.sync_playwright() as p:
        # launch() starts Chromium on a new, empty temporary --user-data-dir of its own
        # (playwright refuses the flag in args; launch_persistent_context starts slower).
        browser = p.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS, headless=True)
        page = browser.new_page(viewport={"width": 900, "height": 600})
        page.on("console", lambda m: console.append((m.type, m.text)))
        page.on("pageerror", lambda e: console.append(("pageerror", str(e))))

        def route(r):
            url = r.request.url
            if url.startswith(("file:", "data:", "blob:")):
                r.continue_()
            else:
                external.append(url)
                r.abort()

        page.route("**/*", route)
        page.goto(page_path.resolve().as_uri())
        page.wait_for_selector("body[data-ready='1']", timeout=LOAD_TIMEOUT_MS)
        yield page, console, external
        browser.close()


def _wait_shown(page):
    page.wait_for_function(
        "window.elbowroomViewer.state.shown === +document.getElementById('slider').value"
        " && !window.elbowroomViewer.state.busy",
        timeout=LOAD_TIMEOUT_MS,
    )
    page.wait_for_timeout(200)  # let the WebGL frame reach the screen


def _scene_pixels(page) -> np.ndarray:
    from PIL import Image

    png = page.locator("#view3d").screenshot()
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def _panel(page, name: str) -> float:
    return float(page.inner_text(f"#v-{name}"))


def test_page_loads_offline_without_console_errors(browser_page):
    page, console, external = browser_page
    _wait_shown(page)
    errors = [m for m in console if m[0] in ("error", "pageerror")]
    assert errors == []
    assert external == []
    assert page.title() == "elbowroom: paper (paper)"
    # the panel: 7 rows of (label, value), 7 joint rows, every value filled (the two SSM
    # rows stay hidden for an unsupervised run)
    assert page.locator("#panel tr:not([hidden])").count() == 7
    assert page.locator("#panel tr[hidden]").count() == 2
    assert page.locator("#joints tr").count() == 7
    assert page.locator("#side tr:not([hidden]) td").count() == 2 * 14
    for cell in page.locator("#side tr:not([hidden]) td.v").all_inner_texts():
        assert cell.strip()


def test_canvas_is_not_blank(browser_page):
    page, _, _ = browser_page
    _wait_shown(page)
    assert page.locator("#view3d canvas").count() >= 1
    px = _scene_pixels(page)
    r, g, b = px[..., 0], px[..., 1], px[..., 2]
    orange = (r > 150) & (g > 50) & (g < 0.75 * r) & (b < 0.45 * r)
    assert orange.sum() >= MIN_ROBOT_PIXELS
    colours = np.unique(px.reshape(-1, 3), axis=0)
    assert len(colours) >= MIN_COLOURS


def test_slider_moves_scene_panel_and_cursor(browser_page, record):
    page, console, _ = browser_page
    page.evaluate("window.elbowroomViewer.show(0)")
    _wait_shown(page)
    before = _scene_pixels(page)
    alpha_before = page.inner_text("#v-alpha_f")
    # Click the slider at 60 % of its width, as a user would.
    box = page.locator("#slider").bounding_box()
    page.mouse.click(box["x"] + 0.6 * box["width"], box["y"] + box["height"] / 2)
    _wait_shown(page)
    n = int(page.eval_on_selector("#slider", "e => e.value"))
    assert abs(n - 0.6 * (N_SHORT - 1)) <= 3
    after = _scene_pixels(page)
    changed = np.any(before != after, axis=-1).mean()
    assert changed > MIN_CHANGED_SHARE
    # the panel shows sample n
    assert page.inner_text("#v-sample") == f"{n} / {N_SHORT - 1}"
    assert page.inner_text("#v-alpha_f") != alpha_before
    assert abs(_panel(page, "alpha_f") - np.degrees(record.alpha_f[n])) <= PANEL_TOL
    assert abs(_panel(page, "alpha_c") - np.degrees(record.alpha_c[n])) <= PANEL_TOL
    assert abs(_panel(page, "margin") - 1e3 * record.margin[n]) <= 0.05 + 0.005
    for j in range(7):
        assert abs(_panel(page, f"q{j + 1}") - np.degrees(record.q[n, j])) <= PANEL_TOL
    # the scene holds sample n's elbow, and both plots' cursors sit at t[n]
    elbow = page.evaluate(
        "(() => { const t = document.getElementById('view3d').data"
        ".find((d) => d.name.startsWith('joints')); return [t.x[2], t.y[2], t.z[2]]; })()"
    )
    np.testing.assert_allclose(elbow, record.key_points()[n, 1], atol=POSITION_TOL)
    for plot in ("plot-alpha", "plot-margin"):
        x0 = page.evaluate(f"document.getElementById('{plot}').layout.shapes[0].x0")
        assert x0 == pytest.approx(record.t[n], abs=1e-6)
    # one key press steps one sample
    page.focus("#slider")
    page.keyboard.press("ArrowRight")
    _wait_shown(page)
    assert page.inner_text("#v-sample") == f"{n + 1} / {N_SHORT - 1}"
    assert [m for m in console if m[0] in ("error", "pageerror")] == []


def test_play_pause_and_speed(browser_page):
    page, console, _ = browser_page
    last = N_SHORT - 1
    page.evaluate(f"window.elbowroomViewer.show({last})")
    _wait_shown(page)
    # Slow playback (the 6 s run lasts 24 s): the pause below comes long before the end.
    page.select_option("#speed", "0.25")
    assert page.evaluate("parseFloat(document.getElementById('speed').value)") == 0.25
    # Play at the last sample starts over from the first, then advances.
    page.click("#play")
    assert page.inner_text("#play") == "Pause"
    page.wait_for_function(
        f"(s => s.shown > 0 && s.shown < {last})(window.elbowroomViewer.state)",
        timeout=LOAD_TIMEOUT_MS,
    )
    page.keyboard.press("Space")  # focus is on the button: its own key toggles it
    assert page.inner_text("#play") == "Play"
    assert page.evaluate("window.elbowroomViewer.state.playing") is False
    paused_at = page.inner_text("#v-sample")
    assert 0 < int(paused_at.split(" /")[0]) < last
    page.wait_for_timeout(300)
    assert page.inner_text("#v-sample") == paused_at  # paused: nothing moves
    assert [m for m in console if m[0] in ("error", "pageerror")] == []


def test_cli_view_accepts_a_run_folder(tmp_path, monkeypatch):
    """``view DIR`` takes the run folder that ``simulate``/``reproduce`` write (and
    ``validate`` accepts), and writes DIR/viewer.html."""
    from elbowroom import paper_experiment, run_batch

    run_dir = tmp_path / "run"
    run_dir.mkdir()
    run_batch(paper_experiment(n_samples=12)).save_npz(run_dir / "run.npz")
    monkeypatch.chdir(tmp_path)
    args = _parser().parse_args(["view", str(run_dir)])
    assert args.func(args) == 0
    assert (run_dir / "viewer.html").is_file()
