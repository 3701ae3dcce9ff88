"""The supervised step's outputs against a recording of the code before its speed-up.

``tests/test_ssm_regression.npz`` holds, for the :data:`CASES` (scenes of
``evaluate --ssm``'s seed 0, SSM parameters, cycles) under each method, every output of
:meth:`elbowroom.ssm.Supervisor.step` (command, progress, rate, S, S_p, slack, pair,
stop state, flags, ok, limit joint), recorded from main at 7c725f8 (before the compiled
separation kernel, the closed-form slerp and the split of ``ssm/supervisor.py``) with
``PYTHONPATH=src:. python -m tests.test_ssm_regression``. The step's decisions (rates,
flags, stop states, pairs) must be equal; its numbers equal to :data:`VALUE_TOL`.
"""

from __future__ import annotations

import pathlib
import sys

import numpy as np
import pytest

from elbowroom.control.avoider import Avoider, ObstacleFrame
from elbowroom.experiments.randomized import (
    DEFAULT_DT,
    DEFAULT_SAMPLES,
    random_scenario,
    scenario_seed,
)
from elbowroom.ssm import SSMParameters, Supervisor, TaskPath

DATA = pathlib.Path(__file__).with_suffix(".npz")
#: The "lean" parameters of docs/ssm/lean.toml: with the default ones the robot is at
#: a protective stop in most cycles of these scenes; with these it slows, stops,
#: resumes, limits the elbow and meets joint limits ahead.
LEAN = SSMParameters(
    reaction_time=0.05, human_uncertainty=0.0, robot_uncertainty=0.0,
    link_radii=(0.0, 0.0, 0.0, 0.0), human_radius=0.0,
)  # fmt: skip
#: (scene: index into ``scenario_seed(0).spawn``, as evaluate --ssm and
#: benchmarks/ssm_step_timing.py draw them; parameters; cycles from the start). The
#: flags these exercise are asserted below, so that the recording keeps covering them.
CASES = (
    (0, "default", 150),
    (1, "default", 150),
    (0, "lean", 300),
    (3, "lean", 300),
    (7, "lean", 300),
)
PARAMETERS = {"default": SSMParameters(), "lean": LEAN}
METHODS = ("none", "paper", "exact")
#: Joints, rates, progress, S, S_p (rad, 1, s, m): the compiled kernels round
#: differently from numpy's vectorized reductions (a sum of 3 or 7 terms in another
#: order: a few ulp of values of order 1, ~1e-15), and a decision taken at a
#: bisection boundary could move the rate by its resolution (2^-12 of d_rate); none
#: does in the recording, so the values agree far below any physical meaning.
VALUE_TOL = 1e-9
COLUMNS = ("q", "progress", "rate", "separation", "protective", "slack")


def supervised_outputs(scene: int, params: str, steps: int, method: str) -> dict:
    """The first ``steps`` supervised cycles of ``scene`` under ``method``: arrays by
    output name."""
    seeds = scenario_seed(0).spawn(scene + 1)
    sc = random_scenario(seeds[scene], DEFAULT_SAMPLES, DEFAULT_DT)
    ref = Avoider(
        sc.robot, sc.dt, sc.pole, sc.safety, method, preferred=sc.preferred,
        config=sc.config, hardware_stage=False,
    )  # fmt: skip
    # recorded with the robot already at full rate at the start
    sup = Supervisor(ref, TaskPath.from_scenario(sc), PARAMETERS[params], initial_rate=1.0)
    rad = sc.obstacle_radius
    out_steps = []
    for k in range(steps):
        obst = sc.obstacles[k]
        out_steps.append(
            sup.step(obst if rad is None else ObstacleFrame(obst, radius=rad), k * sc.dt)
        )
    out = {c: np.asarray([getattr(r, c) for r in out_steps], dtype=float) for c in COLUMNS}
    out["pair"] = np.asarray([r.pair for r in out_steps], dtype=int)
    out["stop"] = np.asarray([r.stop for r in out_steps], dtype=int)
    out["ok"] = np.asarray([r.ok for r in out_steps], dtype=bool)
    out["limit_joint"] = np.asarray([r.limit_joint for r in out_steps], dtype=int)
    out["flags"] = np.asarray([",".join(r.flags) for r in out_steps], dtype=str)
    return out


def record(path: pathlib.Path = DATA) -> None:
    """Write the recording (atomically: a temporary file, then os.replace)."""
    import os

    arrays = {}
    for case in CASES:
        for method in METHODS:
            for key, val in supervised_outputs(*case, method).items():
                arrays[f"{_name(case, method)}/{key}"] = val
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    os.replace(tmp, path)


def _name(case, method) -> str:
    return f"{case[0]}/{case[1]}/{case[2]}/{method}"


@pytest.fixture(scope="module")
def recorded():
    with np.load(DATA) as data:
        return {k: data[k] for k in data.files}


def test_recording_exercises_the_branches(recorded):
    flags = ",".join(",".join(v) for k, v in recorded.items() if k.endswith("/flags"))
    for name in ("slowed", "protective_stop", "resumed", "limited", "joint_limit"):
        assert flags.count(name) > 0, name


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c[0]}-{c[1]}-{c[2]}")
def test_supervised_run_matches_the_recording(recorded, case, method):
    got = supervised_outputs(*case, method)
    name = _name(case, method)
    for key in ("stop", "ok", "limit_joint", "flags"):
        np.testing.assert_array_equal(got[key], recorded[f"{name}/{key}"], err_msg=key)
    for key in COLUMNS:
        want = recorded[f"{name}/{key}"]
        np.testing.assert_allclose(got[key], want, rtol=0.0, atol=VALUE_TOL, err_msg=key)
    # The closest pair: the same, or a tie of adjacent links at their shared end point
    # (a joint centre: the same S there, and at rest the same S_p, both equal to
    # VALUE_TOL as checked above; which one argmin reports is the rounding's choice).
    pair, want = got["pair"], recorded[f"{name}/pair"]
    differ = np.any(pair != want, axis=1)
    assert np.all(pair[differ, 1] == want[differ, 1])
    assert np.all(np.abs(pair[differ, 0] - want[differ, 0]) == 1)
    assert differ.sum() <= MAX_TIES


#: Cycles of one case whose closest pair may be the other link of a tie (see above):
#: 3 of the 300 of scene 7, lean, exact (the person nearest the shoulder, the robot
#: at rest).
MAX_TIES = 5


if __name__ == "__main__":
    record(pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else DATA)
