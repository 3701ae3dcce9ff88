"""The exact avoider in closed loop: it stays in the feasible set, within the joint speeds,
and says when nothing is feasible."""

import numpy as np
import pytest

from elbowroom import Avoider, Robot, SafetyVolume
from elbowroom.control.exact import ExactMethod
from elbowroom.control.speed_guard import SpeedGuard
from elbowroom.errors import InputError
from elbowroom.safety.feasible import feasible_set

DT = 0.01
SV = SafetyVolume(0.1, 0.2)
ROBOT = Robot.iiwa7()
POSE = np.array([[-1.0, 0, 0, 0.5], [0, 1, 0, -0.2], [0, 0, -1, 0.2], [0, 0, 0, 1]])
#: Margin slack for the certified arcs (their resolution arc_tol times the elbow's
#: distance from the axis, ~0.3 m) plus rounding.
MARGIN_SLACK = 1e-4
SPEED_SLACK = 1e-9


def exact(**kw):
    kw.setdefault("pole", 5.0)
    kw.setdefault("hardware_stage", False)  # the method itself (the stage: test_hardware_avoider)
    return Avoider(ROBOT, dt=DT, safety=SV, method="exact", **kw)


def elbow_dir():
    q = ROBOT.ik(POSE, 0.0).q
    ps, pe, pw, _ = ROBOT.key_points(q)
    n = np.cross(pe - ps, pw - pe)
    return pe, n / np.linalg.norm(n)


def check_speeds(qs):
    steps = np.abs(np.diff(np.asarray(qs), axis=0))
    assert np.all(steps <= ROBOT.max_speed * DT * (1 + SPEED_SLACK))


def test_obstacle_sweeping_towards_the_elbow_never_enters():
    pe, n = elbow_dir()
    av = exact()
    qs = []
    for i in range(300):
        p = pe + (0.6 - 0.002 * i) * n  # 0.2 m/s towards the elbow, ending 0.0 m from it
        res = av.step(POSE, p[None])
        qs.append(res.q)
        fs = feasible_set(ROBOT, POSE, p[None], SV, ROBOT.config(res.q))
        assert fs.clearance.contains(res.alpha_f), i  # never leaves the feasible set
        assert res.margin >= -MARGIN_SLACK, (i, res.margin)
        assert res.feasible and res.ok
        assert ROBOT.config(res.q) == av.config  # never switches configuration
    check_speeds(qs)
    assert res.margin > 0.0 and abs(res.alpha_f) > 0.3  # the elbow moved aside


def test_obstacle_appearing_suddenly_is_escaped_at_admissible_speed():
    pe, n = elbow_dir()
    av = exact()
    for _ in range(5):
        av.step(POSE, np.empty((0, 3)))
    qs, flags, margins = [], [], []
    for _ in range(200):
        res = av.step(POSE, (pe + 0.05 * n)[None])  # inside the elbow sphere at once
        qs.append(res.q)
        flags.append(res.flags)
        margins.append(res.margin)
    assert "escaping" in flags[0]
    assert margins[0] < 0.0 and margins[-1] >= -MARGIN_SLACK
    first_clear = next(i for i, m in enumerate(margins) if m >= 0.0)
    assert all(m >= -MARGIN_SLACK for m in margins[first_clear:])  # once out, it stays out
    check_speeds(qs)


def test_obstacle_at_the_wrist_is_reported_infeasible():
    q = ROBOT.ik(POSE, 0.0).q
    ps, _, pw, _ = ROBOT.key_points(q)
    u = (pw - ps) / np.linalg.norm(pw - ps)
    # A segment through the wrist centre along the shoulder-wrist axis: inside the
    # forearm cone next to the wrist at every arm angle (the elbow cannot help there).
    wrist_bar = np.stack([pw - 0.05 * u, pw + 0.05 * u])
    far = np.full((2, 3), 2.0)
    av = exact(report_configs=True)
    first = av.step(POSE, np.empty((0, 3)))
    res = av.step(POSE, np.stack([far, wrist_bar]))
    assert not res.feasible and "infeasible" in res.flags
    assert res.offending == 1
    assert res.alternatives == ()  # the wrist is the same in every configuration
    assert np.all(np.isfinite(res.q)) and res.ok
    np.testing.assert_allclose(res.alpha_f, first.alpha_f, atol=1e-12)  # holds


#: Brute-force feasibility of a configuration: arm angles on this grid, with joint
#: limits and margins kept by BRUTE_SLACK (rad, m) so that boundary rounding cannot decide.
BRUTE_ALPHAS = np.linspace(-np.pi, np.pi, 3600, endpoint=False)
BRUTE_SLACK = 1e-6


def _brute_feasible(pose, obst, config):
    """Some grid arm angle with every joint within limits and every element clear (IK +
    SafetyVolume margins, no feasible_set)."""
    sol = ROBOT.ik(np.broadcast_to(pose, (BRUTE_ALPHAS.size, 4, 4)), BRUTE_ALPHAS, config)
    kp = ROBOT.key_points(sol.q)
    segs = np.repeat(obst[:, None, :], 2, axis=1)
    margin = SV.segment_margin(kp[:, 0], kp[:, 1], kp[:, 2], segs[None]).margin.min(axis=-1)
    ok = ROBOT.within_limits(sol.q, BRUTE_SLACK) & (margin > BRUTE_SLACK) & sol.valid
    return bool(ok.any())


def test_alternatives_are_consistent_with_feasible_sets():
    """Config 5 blocked (obstacle points at the elbow wherever its joints are within
    limits), other configurations feasible: the step lists exactly those, by brute force."""
    q = np.array([2.5168559043741205, -0.37707545922317265, -0.3572081115856247,
                  1.80493339768547, -1.4993791280692848, -1.6046431528258316,
                  1.1650783548298094])  # fmt: skip
    pose, config = ROBOT.fk(q), int(ROBOT.config(q))
    assert config == 5
    grid = np.linspace(-np.pi, np.pi, 721, endpoint=False)
    sol = ROBOT.ik(np.broadcast_to(pose, (grid.size, 4, 4)), grid, config)
    obst = ROBOT.key_points(sol.q)[:, 1][sol.within_limits][::4]
    av = Avoider(ROBOT, dt=DT, pole=5.0, safety=SV, method="exact", config=config,
                 report_configs=True, joint_margin=0.0, required_margin=0.0, singularity_margin=0.0,
                 initial_alpha=float(ROBOT.arm_angle(q)))  # fmt: skip
    res = av.step(pose, obst)
    assert res.feasible is False
    assert len(res.alternatives) > 0  # the loop below runs
    assert not _brute_feasible(pose, obst, config)
    for c in res.alternatives:
        assert c != config and _brute_feasible(pose, obst, c), c
    for c in set(range(8)) - set(res.alternatives) - {config}:
        assert not _brute_feasible(pose, obst, c), c


def test_alpha_limits_are_honoured():
    pe, n = elbow_dir()
    av = exact(max_alpha_rate=0.5, max_alpha_accel=5.0)
    alphas = [av.step(POSE, (pe + 0.1 * n)[None]).alpha_f for _ in range(100)]
    rate = np.diff(alphas) / DT
    assert np.all(np.abs(rate) <= 0.5 + 1e-9)
    assert np.all(np.abs(np.diff(rate)) / DT <= 5.0 + 1e-6)


def test_paper_scenario_exact_beats_paper():
    from elbowroom import paper_experiment, run, run_batch

    sc = paper_experiment(n_samples=300, pole=2.0)
    ex = run(sc, "exact", hardware_stage=False)
    pa = run_batch(sc)
    assert np.mean(ex.margin < 0) < 0.25 * np.mean(pa.margin < 0)
    assert np.all(np.isfinite(ex.q))
    assert ex.tracking_position.max() <= 1e-9
    assert np.all(np.abs(np.diff(ex.q, axis=0)) <= sc.robot.max_speed * sc.dt * (1 + 1e-9))


def test_exact_options_validated():
    with pytest.raises(InputError, match="required_margin"):
        exact(required_margin=-1.0)
    with pytest.raises(InputError, match="arc_tol"):
        exact(arc_tol=0.0)
    with pytest.raises(InputError, match="max_alpha_rate"):
        exact(max_alpha_rate=float("nan"))


def _random(index):
    from elbowroom.experiments.randomized import random_scenario

    return random_scenario(np.random.SeedSequence(0).spawn(1000)[index])


def _closed_loop(sc, steps=None, **options):
    options.setdefault("hardware_stage", False)
    av = Avoider(sc.robot, sc.dt, sc.pole, sc.safety, "exact", preferred=sc.preferred,
                 config=sc.config, **options)  # fmt: skip
    out = []
    for k in range(sc.n_steps if steps is None else steps):
        res = av.step(sc.poses[k], sc.obstacles[k])
        out.append((res, av.filter.state))
    return out


def _shortest_escape(self, pose, arcs, alpha_prev, offset, start):
    return offset, start, -np.inf, np.inf


def _speed_fraction(sc, qs):
    return np.max(np.abs(np.diff(np.asarray(qs), axis=0)) / (sc.robot.max_speed * sc.dt))


def test_filter_continues_from_the_commanded_arm_angle():
    """After a clamp, rate limit or escape the filter's output state is the command
    (a clamped step once left the filter's unclamped output in its state: it then
    overshot the arc and chattered). Scenario 10 of the README's evaluation clamps."""
    steps = _closed_loop(_random(10), 150)
    assert any("clamped" in r.flags for r, _ in steps)
    assert any("escaping" in r.flags for r, _ in steps)
    for k, (res, state) in enumerate(steps):
        assert state[2] == res.alpha_f, k


def test_escape_keeps_out_of_the_singular_bands(monkeypatch):
    """Scenario 11 of the README's evaluation (with a 50 mm buffer): the shortest way
    out crosses the wrist's singular band (q6 -> 0), where q5 and q7 then turn at 7.5x
    their limits; the band rule takes the other way or stops at the band's edge."""
    sc = _random(11)
    steps = _closed_loop(sc, required_margin=0.05)
    assert _speed_fraction(sc, [r.q for r, _ in steps]) <= 1.0 + SPEED_SLACK
    assert not any("catching_up" in r.flags for r, _ in steps)
    # The shortest way: the pose can no longer be followed within the speed limits; the
    # command then approaches it at the limits (never faster) and says so.
    monkeypatch.setattr(ExactMethod, "_escape_way", _shortest_escape)
    steps = _closed_loop(sc, required_margin=0.05)
    assert _speed_fraction(sc, [r.q for r, _ in steps]) <= 1.0 + SPEED_SLACK
    assert any("catching_up" in r.flags and not r.ok for r, _ in steps)


def test_speed_guard_finds_the_admissible_arm_angle_near_a_singularity(monkeypatch):
    """Scenario 19 of the README's evaluation, escaping by the shortest way, passes close
    to a singularity where holding alpha is already too fast for the next pose; an arm
    angle a few mrad away is admissible, and the guard (the line of defence behind the
    escape's band rule) takes it."""
    monkeypatch.setattr(ExactMethod, "_escape_way", _shortest_escape)
    sc = _random(19)
    steps = _closed_loop(sc)
    assert _speed_fraction(sc, [r.q for r, _ in steps]) <= 1.0 + SPEED_SLACK
    assert any("speed_limited" in r.flags for r, _ in steps)
    assert not any("catching_up" in r.flags for r, _ in steps)
    # Without the search the same run loses the pose (it cannot be followed within the
    # limits, and the command only catches up at the limits): the test can fail.
    monkeypatch.setattr(SpeedGuard, "_anchor", lambda self, *a: None)
    steps = _closed_loop(sc)
    assert _speed_fraction(sc, [r.q for r, _ in steps]) <= 1.0 + SPEED_SLACK
    assert any("catching_up" in r.flags for r, _ in steps)


def test_return_pole_slows_the_way_back_only():
    """Away from the obstacle at the pole, back towards the preferred angle at
    return_pole: with return_pole=None the way back is faster."""
    pe, n = elbow_dir()
    near = (pe + 0.12 * n)[None]

    def run(**kw):
        av = exact(**kw)
        out = [av.step(POSE, near).alpha_f for _ in range(150)]
        away = abs(out[-1])
        out += [av.step(POSE, np.empty((0, 3))).alpha_f for _ in range(100)]
        return away, abs(out[-1])

    away_slow, back_slow = run()
    away_fast, back_fast = run(return_pole=None)
    assert away_slow == pytest.approx(away_fast, abs=1e-12)  # same way out
    assert away_slow > 0.1 and back_fast < back_slow  # the default comes back slower
    with pytest.raises(InputError, match="return_pole: must be > 0"):
        exact(return_pole=0.0)


def test_task_preview_keeps_the_joint_speeds_through_a_wrist_singularity():
    """Scenario 318 of the README's evaluation: a wrist singularity band forms at the
    elbow's arm angle; without the task's next poses the elbow is caught in it (the pose
    would ask 21x the speed limits: the command catches up at the limits and loses the
    pose for a while), with them it crosses early and every joint stays within its limit."""
    from elbowroom.experiments.simulation import run

    sc = _random(318)
    plain = run(sc, "exact", hardware_stage=False)
    assert _speed_fraction(sc, plain.q) <= 1.0 + SPEED_SLACK
    assert np.max(plain.tracking_position) > 1e-3
    rec = run(sc, "exact", preview=True, hardware_stage=False)
    assert _speed_fraction(sc, rec.q) <= 1.0 + SPEED_SLACK
    assert np.max(rec.tracking_position) < 1e-9


def test_bad_preview_is_ignored_and_reported():
    av = exact()
    av.step(POSE, np.empty((0, 3)))
    res = av.step(POSE, np.empty((0, 3)), preview=np.full((3, 4, 4), np.nan))
    assert res.ok and "bad_preview" in res.flags
    res = av.step(POSE, np.empty((0, 3)), preview=np.zeros((3, 3)))
    assert res.ok and "bad_preview" in res.flags
    strict = exact(strict=True)
    strict.step(POSE, np.empty((0, 3)))
    with pytest.raises(InputError, match=r"preview: expected shape \(\.\.\., 4, 4\)"):
        strict.step(POSE, np.empty((0, 3)), preview=np.zeros((3, 3)))
    with pytest.raises(InputError, match="preview: contains 48 non-finite"):
        strict.step(POSE, np.empty((0, 3)), preview=np.full((3, 4, 4), np.nan))


def test_preview_far_from_singularities_changes_nothing():
    """Away from q2 = 0 and q6 = 0 the preview is not used: the same commands."""
    pe, n = elbow_dir()
    obs = (pe + 0.15 * n)[None]
    a, b = exact(), exact()
    for _ in range(50):
        ra = a.step(POSE, obs)
        rb = b.step(POSE, obs, preview=np.repeat(POSE[None], 20, axis=0))
        assert ra.alpha_f == rb.alpha_f and "previewed" not in rb.flags


def test_compiled_preview_check_equals_the_numpy_reference():
    pytest.importorskip("numba")
    from elbowroom._kernels.fastdp import viable_first
    from elbowroom.control import preview as avoidance

    rng = np.random.default_rng(3)
    for _ in range(50):
        h, g = rng.integers(2, 6), rng.integers(3, 12)
        qg = rng.uniform(-4.0, 4.0, (h, g, 7))
        valid = rng.random((h, g)) < 0.9
        step_lim = rng.uniform(0.5, 6.0, 7)
        q_last = rng.uniform(-4.0, 4.0, 7)
        first_lim = rng.uniform(0.5, 6.0, 7)
        ref = avoidance._viable_first_numpy(qg, valid, step_lim, q_last, first_lim)
        assert np.array_equal(viable_first(qg, valid, step_lim, q_last, first_lim), ref)


def test_compiled_preview_trigger_equals_the_numpy_reference(monkeypatch):
    """The preview check's trigger (some reachable preview pose with |q2| or |q6| below
    PREVIEW_WATCH at the current arm angle): the compiled loop against the batched
    numpy IK, on poses near the wrist singularity, far from it, and unreachable."""
    pytest.importorskip("numba")
    import elbowroom._kernels as kernels
    from elbowroom.control import preview

    rng = np.random.default_rng(5)
    geom = ROBOT.geometry
    cases = []
    for _ in range(60):
        q = rng.uniform(ROBOT.lower, ROBOT.upper)
        q[5] = rng.choice([rng.uniform(-0.5, 0.5), rng.uniform(0.6, 2.0)])
        flanges = ROBOT.fk(q + rng.normal(0.0, 0.05, (4, 7)))
        if rng.random() < 0.2:
            flanges[rng.integers(0, 4), :3, 3] = [3.0, 0.0, 0.5]  # beyond reach
        cases.append((np.ascontiguousarray(flanges), float(rng.uniform(-3.0, 3.0))))
    far = ROBOT.fk(np.tile([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], (2, 1)))
    far[:, :3, 3] = [3.0, 0.0, 0.5]
    cases.append((far, 0.0))  # nothing reachable: no trigger
    compiled = [preview._near_singularity(geom, f, a, 2) for f, a in cases]
    for name in ("fastdp", "fastik"):  # the numpy IK (ik_vectorized) and numpy's min
        monkeypatch.setitem(kernels._LOADED, name, (None, ImportError("no numba")))
    reference = [preview._near_singularity(geom, f, a, 2) for f, a in cases]
    assert compiled == reference
    assert any(compiled) and not all(compiled) and not compiled[-1]


#: The best-margin search tries BEST_MARGIN_GRID angles 2.5 deg apart: between two of
#: them the margin of an element 0.3 m from the axis changes by at most ~13 mm.
BEST_MARGIN_GRID_SLACK = 0.015


def test_no_collision_free_angle_within_the_limits_stays_within_them():
    """An obstacle ring around the elbow's circle leaves no collision-free arm angle: the
    step stays within every joint limit, at the arm angle with the best margin (brute
    force over the joint-limit arcs, with an independent margin per angle), and says so."""
    from elbowroom.safety.feasible import joint_limit_arcs

    q0 = ROBOT.ik(POSE, 0.0).q
    ps, pe, pw, _ = ROBOT.key_points(q0)
    u = (pw - ps) / np.linalg.norm(pw - ps)
    centre = ps + np.dot(pe - ps, u) * u
    radial = pe - centre
    ring = [centre + np.cos(a) * radial + np.sin(a) * np.cross(u, radial) for a in
            np.linspace(0.0, 2.0 * np.pi, 24, endpoint=False)]  # fmt: skip
    obstacles = np.array(ring)
    av = exact()
    for _ in range(300):
        res = av.step(POSE, obstacles)
        assert ROBOT.within_limits(res.q), res.flags
        assert "outside_joint_limits" not in res.flags
    assert "margin_unavoidable" in res.flags and "infeasible" in res.flags
    assert not res.feasible and res.offending >= 0
    arcs = joint_limit_arcs(ROBOT, POSE, av.config)
    grid = np.linspace(-np.pi, np.pi, 2000)
    best = max(
        np.min(SV.segment_margin(*ROBOT.key_points(ROBOT.ik(POSE, a).q)[:3],
                                 np.repeat(obstacles[:, None], 2, axis=1)).margin)
        for a in grid if arcs.contains(a)
    )  # fmt: skip
    assert res.margin >= best - BEST_MARGIN_GRID_SLACK
    assert res.margin < 0.0  # the negative margin it cannot avoid is reported
