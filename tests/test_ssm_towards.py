"""No supervised command moves a robot point towards a person inside S_p (the rule of
``evaluate --ssm``'s ``towards_inside``), on the two scenarios of the 1000-scenario run
whose samples were not forced by the start (docs/ssm/evaluate_1000.md):

- scenario 833, method ``"none"``, cycles 161, 202, 203: the robot halted, the
  ``"limited"`` fallback moved the arm angle back towards the preferred one with the
  shoulder-elbow link 0.12-0.18 mm closer at S = 0.38-0.39 m < S_p = 0.39 m (the
  supervisor counted that elbow motion as task motion, S_p 0.376 m);
- scenario 675, every method, cycle 31: the wrist-flange link at full rate inside S_p
  receding by 5e-5 m per cycle; the person's next frame turned the path towards them
  and the stop at the acceleration limits still moved it 0.03 mm closer; started at rest
  (the default since), cycle 31 again: the protective stop's first-order rate floor
  (0.0027) moved it 2.3e-7 m closer where holding the pose was admissible.

The criterion is recomputed from the commands and the scenario's elements only
(``evaluate_ssm._pairs``, ``CLOSER_TOL``), not from the supervisor's flags.
"""

from __future__ import annotations

import numpy as np
import pytest

from elbowroom.control.avoider import Avoider, ObstacleFrame
from elbowroom.experiments.evaluate_ssm import CLOSER_TOL, _pairs
from elbowroom.experiments.randomized import random_scenario, scenario_seed
from elbowroom.ssm import SSMParameters, Supervisor, TaskPath
from elbowroom.ssm.separation import arm_angle_part

#: The evaluation's run: seed 0, 1000 scenarios, 300 samples of 0.05 s.
N_SCENARIOS, SAMPLES, DT = 1000, 300, 0.05


def supervised_q(scene: int, method: str, cycles: int, initial_rate: float = 1.0):
    """The scenario and the first ``cycles`` commands (cycles, 7) of its supervised run
    (as ``run_supervised``: default parameters; initial rate 1 as in the run of
    docs/ssm/evaluate_1000.md unless given)."""
    sc = random_scenario(scenario_seed(0).spawn(N_SCENARIOS)[scene], SAMPLES, DT)
    ref = Avoider(
        sc.robot, sc.dt, sc.pole, sc.safety, method, preferred=sc.preferred,
        config=sc.config, hardware_stage=False,
    )  # fmt: skip
    sup = Supervisor(ref, TaskPath.from_scenario(sc), SSMParameters(), initial_rate=initial_rate)
    rad = sc.obstacle_radius
    q = []
    for k in range(cycles):
        obst = sc.obstacles[k]
        step = sup.step(obst if rad is None else ObstacleFrame(obst, radius=rad), k * sc.dt)
        q.append(step.q)
    return sc, np.asarray(q)


def towards_inside(sc, q, k: int) -> bool:
    """``ssm_metrics``' towards-inside rule at cycle ``k`` (its own computation)."""
    params = SSMParameters()
    segs = sc.obstacles[k]
    valid = np.all(np.isfinite(segs), axis=(1, 2))
    if not valid.any():
        return False
    radius = None if sc.obstacle_radius is None else np.asarray(sc.obstacle_radius)[valid]
    qd = (q[k] - q[k - 1]) / sc.dt
    qa = arm_angle_part(sc.robot, q[k], q[k - 1], sc.dt, sc.config)
    s_now, sp_now = _pairs(sc.robot, q[k], qd, segs[valid], radius, params, qa)
    s_prev, _ = _pairs(sc.robot, q[k - 1], np.zeros(7), segs[valid], radius, params)
    return bool(np.any((s_now < sp_now) & (s_now < s_prev - CLOSER_TOL)))


def test_halted_rigid_elbow_fallback_does_not_approach():
    sc, q = supervised_q(833, "none", 206)
    bad = [k for k in range(150, 206) if towards_inside(sc, q, k)]
    assert bad == []


@pytest.mark.parametrize("initial_rate", [1.0, 0.0])
@pytest.mark.parametrize("method", ["none", "paper", "exact"])
def test_task_inside_protective_distance_can_stop_in_time(method, initial_rate):
    # Started at rest, the run reaches cycle 31 at rate 0.61 with every joint slow enough
    # to stop within a cycle; the protective stop's rate floor (0.0027) still moved the
    # wrist-flange link 2.3e-7 m closer until the stop took rate 0 where it is admissible.
    sc, q = supervised_q(675, method, 40, initial_rate)
    bad = [k for k in range(2, 40) if towards_inside(sc, q, k)]
    assert bad == []
