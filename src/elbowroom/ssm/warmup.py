"""Compile (or load from numba's cache) the supervisor's kernels before its first cycle.

:func:`warm_up` calls every kernel of :mod:`elbowroom._kernels.fastssm` that a
:class:`~elbowroom.ssm.Supervisor` can reach once, with the argument types of a step,
so that numba compiles or loads it in the constructor and not in the first cycle that
meets a person (a load from the cache measured 0.1-0.25 s per kernel at load 5 here;
a compilation takes longer).
"""

from __future__ import annotations

import numpy as np

from .braking import HOLD_TOL, MARGIN_LIPSCHITZ, PLAN_SAMPLES, VETO_TOL
from .scaling import admissible
from .separation import separation, separation_compiled

__all__ = ["warm_up"]


def warm_up(sup) -> None:
    """Call every compiled kernel ``sup`` (a :class:`~elbowroom.ssm.Supervisor`) uses
    once (nothing without numba); its state is not changed."""
    if sup._kern is None:
        return
    q, z = np.zeros(7), np.zeros(7)
    humans = np.zeros((1, 2, 3))
    humans[0, :, 0] = 1.0
    separation_compiled(
        sup._kern, sup.robot.geometry, q, z, z, humans, sup.ssm, sup._radii,
        np.zeros(1), sup._levers, sup.robot.max_acceleration, 0.0,
    )  # fmt: skip
    sup._kern.elbow_speed(sup.robot.geometry, q, z)
    sup._kern.arm_angle_yx(sup.robot.geometry, q)
    res = separation(sup.robot, q, z, humans, sup.ssm, backend="numba")
    sup._kern.separation_rule(
        res.separation, res.protective, res.separation, res.protective, VETO_TOL
    )
    sup._kern.margin_rule(np.zeros(1), np.zeros(1), VETO_TOL)
    if sup._path_arrays is not None:
        s0, robot, p = sup.path.start, sup.robot, sup.ssm
        sup._kern.ik_at(
            *sup._path_arrays, s0, robot.geometry, 0.0, sup.config, robot.lower,
            robot.upper, q, True,
        )  # fmt: skip
        sup._kern.grid_commands(
            *sup._path_arrays, s0, robot.geometry, np.zeros(2), sup.config, robot.lower,
            robot.upper, q, True, q, z, sup.dt, robot.max_speed, robot.max_acceleration,
        )  # fmt: skip
        if sup._volume is not None:  # the elbow plan's argument types (braking.py)
            one = np.zeros(1)
            sup._kern.elbow_plan(
                *sup._path_arrays, sup.path.duration, robot.geometry, sup.config,
                robot.lower, robot.upper, q, True, np.ones(1), 0.0, 0.0, 1.0, 0.0, s0,
                0.0, 0.0, VETO_TOL, humans, sup._radii, one, sup._levers,
                robot.max_acceleration, p.braking_share, p.human_speed, p.reaction_time,
                0.0, np.zeros((4, 1)), one, one, *sup._volume,
            )  # fmt: skip
            sup._kern.elbow_stop(
                *sup._path_arrays, sup.path.duration, robot.geometry, sup.config,
                robot.lower, robot.upper, q, True, q, z, 0.0, 0.0, sup.dt, s0, 0.0, 1.0,
                0.0, humans, sup._radii, one, sup._levers, robot.max_acceleration,
                p.braking_share, p.human_speed, p.reaction_time, 0.0, 0.0, 0.0,
                np.zeros((4, 1)), np.zeros((4, 1)), one, *sup._volume, VETO_TOL,
                PLAN_SAMPLES, MARGIN_LIPSCHITZ, HOLD_TOL,
            )  # fmt: skip
            sup._kern.command_rules(
                *sup._path_arrays, sup.path.duration, robot.geometry, sup.config,
                robot.lower, robot.upper, q, q, z, z, 0.0, 0.0, sup.dt, s0, 0.0, 1.0, 0.0,
                0.0, humans, sup._radii, one, sup._levers, robot.max_acceleration,
                p.braking_share, p.human_speed, p.reaction_time, 0.0, 0.0, 0.0,
                np.zeros((4, 1)), np.zeros((4, 1)), one, one, *sup._volume, VETO_TOL,
                PLAN_SAMPLES, MARGIN_LIPSCHITZ, HOLD_TOL, False, q, False, True,
            )  # fmt: skip
            sup._kern.grid_search(
                *sup._path_arrays, sup.path.duration, robot.geometry, sup.config,
                robot.lower, robot.upper, q, np.zeros(1, dtype=np.int64), np.zeros((1, 7)),
                np.zeros(1, dtype=bool), np.zeros(1), q, True, 0.0, sup.dt, s0, 0.0, 1.0,
                0.0, 0.0, humans, sup._radii, one, sup._levers, robot.max_acceleration,
                p.braking_share, p.human_speed, p.reaction_time, 0.0, 0.0, 0.0,
                np.zeros((4, 1)), np.zeros((4, 1)), one, one, *sup._volume, VETO_TOL,
                PLAN_SAMPLES, MARGIN_LIPSCHITZ, HOLD_TOL, False, True,
            )  # fmt: skip
    if sup._volume is not None:
        sup._kern.element_margins(sup.robot.geometry, q, humans, np.zeros(1), *sup._volume)
    admissible(sup.robot, q, q, z, sup.dt)
