"""The paper's avoider: the clearing rotation, Algorithm 1 branch by branch, the step."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from elbowroom import Robot
from elbowroom.control.algorithm1 import (
    SOLID_FORE,
    SOLID_NONE,
    SOLID_SPHERE,
    SOLID_UPPER,
    algorithm1,
    paper_printed_rotation,
    rotation_to_clear,
)
from elbowroom.control.avoider import Avoider
from elbowroom.control.filter import CriticallyDampedFilter
from elbowroom.errors import InputError, UnreachableError
from elbowroom.safety.volume import SafetyVolume

EXACT = 1e-12
#: Brute-force search resolution over the rotation (rad) and its refinement tolerance.
GRID = 20001
BRUTE = 1e-9

SV = SafetyVolume(0.1, 0.2)
POSE = np.array([[-1.0, 0, 0, 0.5], [0, 1, 0, -0.2], [0, 0, -1, 0.2], [0, 0, 0, 1]])


def rotate(x, origin, axis, angle):
    u = axis / np.linalg.norm(axis)
    v = x - origin
    return (
        origin
        + v * np.cos(angle)
        + np.cross(u, v) * np.sin(angle)
        + u * np.dot(u, v) * (1 - np.cos(angle))
    )


def brute_force_rotation(p_col, p_c, ps, pw, required):
    """Smallest |delta| with |R(delta) p_col - p_c| >= required, by dense search + bisection."""
    deltas = np.linspace(-np.pi, np.pi, GRID)
    axis = (pw - ps) / np.linalg.norm(pw - ps)
    v = p_col - ps
    c, s = np.cos(deltas)[:, None], np.sin(deltas)[:, None]
    moved = ps + v * c + np.cross(axis, v) * s + axis * np.dot(axis, v) * (1 - c)
    clear = np.linalg.norm(moved - p_c, axis=1) >= required
    if not clear.any():
        return None
    best = None
    for side in (deltas > 0.0, deltas < 0.0):  # both ways: they can differ by < the grid
        if not (clear & side).any():
            continue
        d = deltas[clear & side][np.argmin(np.abs(deltas[clear & side]))]
        lo, hi = 0.0, d  # bisection between a violating 0 and a clear d
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            ok = np.linalg.norm(rotate(p_col, ps, axis, mid) - p_c) >= required
            lo, hi = (lo, mid) if ok else (mid, hi)
        if best is None or abs(hi) < abs(best):
            best = hi
    return best


@given(
    st.floats(0.05, 0.4), st.floats(-0.3, 0.3), st.floats(0.02, 0.4), st.floats(-np.pi, np.pi),
    st.floats(0.0, 0.2), st.floats(0.05, 0.3),
)  # fmt: skip
def test_rotation_to_clear_is_exact_and_minimal(r_x, dh, r_c, beta, h, extra):
    ps, pw = np.zeros(3), np.array([0.0, 0.0, 1.0])
    p_col = np.array([r_x, 0.0, h])
    p_c = np.array([r_c * np.cos(beta), r_c * np.sin(beta), h + dh])
    d0 = np.linalg.norm(p_col - p_c)
    required = d0 + extra  # violated at delta = 0
    delta, _side, clearable, tie = rotation_to_clear(p_col, p_c, ps, pw, required)
    farthest = np.sqrt(dh**2 + (r_x + r_c) ** 2)
    if required > farthest:
        assert not clearable
        assert (
            abs(abs(delta - beta) - np.pi) < 1e-9
            or abs(abs(delta - beta) - np.pi) > 2 * np.pi - 1e-9
        )
        return
    assert clearable and bool(tie) == (r_x * p_c[1] == 0.0)  # beta computes to exactly 0
    moved = rotate(p_col, ps, pw - ps, float(delta))
    assert np.linalg.norm(moved - p_c) == pytest.approx(required, abs=1e-10)
    ref = brute_force_rotation(p_col, p_c, ps, pw, required)
    assert abs(abs(float(delta)) - abs(ref)) < 1e-7


def test_rotation_no_motion_when_clear_and_on_axis():
    ps, pw = np.zeros(3), np.array([0.0, 0.0, 1.0])
    d, _, ok, _ = rotation_to_clear(np.array([0.1, 0, 0.5]), np.array([0.5, 0, 0.5]), ps, pw, 0.2)
    assert d == 0.0 and ok
    # obstacle on the axis: no rotation helps
    d, _, ok, _ = rotation_to_clear(np.array([0.1, 0, 0.5]), np.array([0.0, 0, 0.5]), ps, pw, 0.2)
    assert d == 0.0 and not ok


def test_rotation_tie_break_uses_hint():
    ps, pw = np.zeros(3), np.array([0.0, 0.0, 1.0])
    p_col, p_c = np.array([0.2, 0, 0.5]), np.array([0.25, 0, 0.5])  # beta = 0 exactly
    d_plus, s_plus, _, tie = rotation_to_clear(p_col, p_c, ps, pw, 0.1, side_hint=1.0)
    d_minus, s_minus, _, _ = rotation_to_clear(p_col, p_c, ps, pw, 0.1, side_hint=-1.0)
    assert tie and s_plus == 1.0 and s_minus == -1.0
    assert d_plus == pytest.approx(-d_minus, abs=EXACT) and d_plus < 0


def test_paper_printed_formula_exact_when_no_axial_offset():
    """Eq. 19 as printed agrees with the exact rotation when P_col = P_e (sphere case) and
    P_c shares the elbow's axial position; it deviates once an axial offset h appears."""
    ps, pw = np.zeros(3), np.array([0.0, 0.0, 1.0])
    pe = np.array([0.3, 0.0, 0.5])
    for beta in (0.3, -0.7, 1.2):
        p_c = np.array([0.35 * np.cos(beta), 0.35 * np.sin(beta), 0.5])
        exact, *_ = rotation_to_clear(pe, p_c, ps, pw, 0.4)
        printed = paper_printed_rotation(pe, p_c, pe, ps, pw, 0.4)
        assert printed == pytest.approx(float(exact), abs=EXACT)
    p_c = np.array([0.35 * np.cos(0.3), 0.35 * np.sin(0.3), 0.6])  # h = 0.1 m
    exact, *_ = rotation_to_clear(pe, p_c, ps, pw, 0.4)
    printed = paper_printed_rotation(pe, p_c, pe, ps, pw, 0.4)
    assert abs(printed - exact) > 1e-3


@pytest.fixture(scope="module")
def posture():
    r = Robot.iiwa7()
    q = r.ik(POSE, 0.0).q
    ps, pe, pw, _ = r.key_points(q)
    return ps, pe, pw


def _normal(ps, pe, pw):
    n = np.cross(pe - ps, pw - pe)
    return n / np.linalg.norm(n)


def test_algorithm1_upper_arm_branch(posture):
    ps, pe, pw = posture
    mid = ps + 0.5 * (pe - ps)
    p_c = mid + 0.12 * _normal(ps, pe, pw)  # radius at u1 = 0.5 is 0.15
    a = algorithm1(SV, ps, pe, pw, p_c, np.bool_(True))
    assert a.imminent and a.solid == SOLID_UPPER
    assert a.d_mc == pytest.approx(0.15, abs=EXACT)
    np.testing.assert_allclose(a.p_col, mid, atol=EXACT)


def test_algorithm1_forearm_branch_uses_eq17_radius(posture):
    ps, pe, pw = posture
    p = pe + 0.8 * (pw - pe)
    p_c = p + 0.11 * _normal(ps, pe, pw)  # Eq. 17: radius 0.2 - 0.8 * 0.1 = 0.12
    a = algorithm1(SV, ps, pe, pw, p_c, np.bool_(True))
    assert a.imminent and a.solid == SOLID_FORE
    assert a.d_mc == pytest.approx(0.12, abs=EXACT)  # Algorithm 1's printed radius: 0.18
    np.testing.assert_allclose(a.p_col, p, atol=EXACT)


def test_algorithm1_sphere_branch_stores_allowed_distance(posture):
    ps, pe, pw = posture
    out = (pe - ps) / np.linalg.norm(pe - ps) + (pe - pw) / np.linalg.norm(pe - pw)
    p_c = pe + 0.15 * out / np.linalg.norm(out)  # beyond both cones, inside the sphere
    a = algorithm1(SV, ps, pe, pw, p_c, np.bool_(True))
    assert a.imminent and a.solid == SOLID_SPHERE
    assert a.d_mc == pytest.approx(SV.r_max, abs=EXACT)  # not the measured 0.15
    np.testing.assert_allclose(a.p_col, pe, atol=EXACT)


def test_algorithm1_none_and_no_obstacle(posture):
    ps, pe, pw = posture
    far = pe + np.array([0.0, 0.0, 1.0])
    a = algorithm1(SV, ps, pe, pw, far, np.bool_(True))
    assert not a.imminent and a.solid == SOLID_NONE and a.d_mc == 0.0 and a.delta == 0.0
    a = algorithm1(SV, ps, pe, pw, pe, np.bool_(False))
    assert not a.imminent and a.delta == 0.0


def test_algorithm1_several_solids_takes_smallest_distance(posture):
    ps, pe, pw = posture
    # Near the elbow on the normal: inside both cones and the sphere; the cones measure
    # the normal distance (0.05), the sphere the distance to P_e (0.05) - the upper cone
    # comes first among equals; move slightly towards the forearm to make it the smallest.
    p_c = pe + 0.05 * _normal(ps, pe, pw) + 0.01 * (pw - pe) / np.linalg.norm(pw - pe)
    a = algorithm1(SV, ps, pe, pw, p_c, np.bool_(True))
    assert a.imminent and a.solid == SOLID_FORE
    assert a.distance == pytest.approx(0.05, abs=1e-12)


def test_algorithm1_batched_equals_single(posture):
    ps, pe, pw = posture
    rng = np.random.default_rng(3)
    pcs = pe + rng.normal(scale=0.15, size=(50, 3))
    batch = algorithm1(SV, np.broadcast_to(ps, (50, 3)), np.broadcast_to(pe, (50, 3)),
                       np.broadcast_to(pw, (50, 3)), pcs, np.ones(50, bool))  # fmt: skip
    for i in range(50):
        one = algorithm1(SV, ps, pe, pw, pcs[i], np.bool_(True))
        assert one.solid == batch.solid[i]
        assert one.delta == pytest.approx(batch.delta[i], abs=EXACT)


def _avoider(**kw):
    kw.setdefault("hardware_stage", False)  # the method itself
    return Avoider(Robot.iiwa7(), dt=0.06, pole=0.2, safety=SV, **kw)


def test_step_without_obstacles_tracks_reference():
    av = _avoider()
    res = av.step(POSE, np.empty((0, 3)))
    assert res.ok and not res.imminent and res.alpha_c == 0.0 and res.alpha_f == 0.0
    np.testing.assert_allclose(res.q, Robot.iiwa7().ik(POSE, 0.0).q, atol=EXACT)
    assert res.margin == np.inf and res.clearance == np.inf


def test_step_moves_away_and_filter_follows(posture):
    ps, pe, pw = posture
    av = _avoider()
    obstacle = pe + 0.1 * _normal(ps, pe, pw)
    first = av.step(POSE, obstacle[None])
    assert first.imminent and first.alpha_c != 0.0
    assert first.alpha_f == 0.0  # Eq. 3: the current alpha_c acts from the next sample
    second = av.step(POSE, obstacle[None])
    h1, *_ = CriticallyDampedFilter(0.2, 0.06).coefficients
    assert second.alpha_f == pytest.approx(h1 * first.alpha_c, abs=EXACT)
    # the commanded elbow moves away from the obstacle (the rotation's sign is right)
    for _ in range(400):
        last = av.step(POSE, obstacle[None])
    pe_new = Robot.iiwa7().key_points(last.q)[1]
    assert np.linalg.norm(pe_new - obstacle) > np.linalg.norm(pe - obstacle) + 0.05


def test_reset_restores_initial_state():
    av = _avoider(initial_alpha=0.3)
    av.step(POSE, np.empty((0, 3)))
    av.reset()
    assert av.filter.state == (0.3, 0.3, 0.3, 0.3)
    av.reset(alpha=-0.1)
    assert av.filter.state == (-0.1, -0.1, -0.1, -0.1)


def test_constructor_validation():
    with pytest.raises(InputError, match="method"):
        _avoider(method="magic")
    with pytest.raises(InputError, match="config"):
        _avoider(config=9)
    with pytest.raises(InputError, match="dt"):
        Avoider(Robot.iiwa7(), dt=0.0, pole=0.2, safety=SV)
    with pytest.raises(InputError, match="pole"):
        Avoider(Robot.iiwa7(), dt=0.06, pole=float("nan"), safety=SV)
    with pytest.raises(InputError, match="robot"):
        Avoider("iiwa", dt=0.06, pole=0.2, safety=SV)
    with pytest.raises(InputError, match="safety"):
        Avoider(Robot.iiwa7(), dt=0.06, pole=0.2, safety=(0.1, 0.2))


def test_strict_and_lenient_bad_input():
    strict = _avoider(strict=True)
    with pytest.raises(InputError, match="obstacles"):
        strict.step(POSE, np.array([[np.nan, 0, 0]]))
    with pytest.raises(InputError, match="pose"):
        strict.step(POSE[:3], np.empty((0, 3)))
    lenient = _avoider()
    ok = lenient.step(POSE, np.empty((0, 3)))
    res = lenient.step(POSE, np.array([[np.nan, 0, 0], [2.0, 2.0, 2.0]]))
    assert res.ok and "obstacles_dropped" in res.flags and np.all(np.isfinite(res.q))
    held = lenient.step(np.full((4, 4), np.nan), np.empty((0, 3)))
    assert not held.ok and "bad_pose" in held.flags
    np.testing.assert_array_equal(held.q, ok.q)


def test_unreachable_target_first_step_raises_then_holds():
    far = POSE.copy()
    far[:3, 3] = [2.0, 0.0, 0.3]
    av = _avoider()
    with pytest.raises(UnreachableError, match="reach"):
        av.step(far, np.empty((0, 3)))
    good = av.step(POSE, np.empty((0, 3)))
    held = av.step(far, np.empty((0, 3)))
    assert not held.ok and "unreachable" in held.flags
    np.testing.assert_array_equal(held.q, good.q)
    assert np.all(np.isfinite(held.q))


def test_none_method_holds_the_preferred_arm_angle():
    """``method="none"``: the rigid elbow of every comparison; the filter glides from
    another initial arm angle to the preferred one without jumping."""
    from elbowroom import paper_experiment

    sc = paper_experiment()  # its first 40 samples
    av = Avoider(sc.robot, sc.dt, 5.0, sc.safety, "none", preferred=0.2, initial_alpha=0.0,
                 hardware_stage=False)  # fmt: skip
    out = [av.step(sc.poses[i], sc.obstacles[i]) for i in range(40)]
    alphas = np.array([r.alpha_f for r in out])
    assert all(r.alpha_c == 0.2 for r in out)
    assert np.all(np.diff(alphas) >= 0.0) and alphas[-1] > 0.19
    assert all(r.imminent == (not r.feasible) for r in out)
    assert all(r.ok for r in out)


def test_unknown_method_names_the_choices():
    from elbowroom import Robot, SafetyVolume

    with pytest.raises(InputError, match=r"method: expected one of \('paper', 'exact', 'none'\)"):
        Avoider(Robot.iiwa7(), 0.01, 1.0, SafetyVolume(0.1, 0.2), "fast")


def test_avoider_signature_defaults_are_the_settings_defaults():
    """``Avoider.__init__`` documents the settings; ``AvoiderSettings`` validates them:
    the two lists of names and defaults must be the same."""
    import dataclasses
    import inspect

    from elbowroom.control.settings import AvoiderSettings

    params = list(inspect.signature(Avoider.__init__).parameters.values())[2:]  # self, robot
    fields = dataclasses.fields(AvoiderSettings)
    assert [p.name for p in params] == [f.name for f in fields]
    for p, f in zip(params, fields, strict=True):
        expected = inspect.Parameter.empty if f.default is dataclasses.MISSING else f.default
        assert p.default == expected, p.name


def test_settings_validated_normalizes_and_names_the_field():
    from elbowroom.control.settings import AvoiderSettings

    base = {f: getattr(AvoiderSettings, f, None) for f in AvoiderSettings.names()}
    base.update(dt=0.01, pole=1, safety=SafetyVolume(0.1, 0.2), config=np.int64(3))
    st = AvoiderSettings.validated(base)
    assert (st.config, type(st.config)) == (3, int)
    assert st.max_alpha_rate == math.inf and st.initial_alpha == st.preferred == 0.0
    with pytest.raises(InputError, match=r"^max_alpha_accel: "):
        AvoiderSettings.validated({**base, "max_alpha_accel": -2.0})
    with pytest.raises(InputError, match=r"^min_confidence: must be in \[0, 1\), got 1.0"):
        AvoiderSettings.validated({**base, "min_confidence": 1.0})
