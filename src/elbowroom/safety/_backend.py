"""Backend selection and input checks shared by the arm-angle set modules (private).

:mod:`~elbowroom.safety.joint_limits`, :mod:`~elbowroom.safety.clearance` and
:mod:`~elbowroom.safety.feasible` each take ``backend`` and a robot, pose and
configuration; the loader call, the pose checks of the compiled path and the
unreachable-pose error live here once.
"""

from __future__ import annotations

import numpy as np

from .. import _kernels as _kernel_package
from .._checks import as_pose
from ..errors import InputError, UnreachableError
from .arcs import ArcSet


def _kernels(backend):
    """The compiled kernels module for ``backend``, or None for the numpy reference.

    Raises
    ------
    InputError
        For an unknown backend name.
    ImportError
        For ``"numba"`` when numba cannot be imported.
    """
    return _kernel_package.load("fastarcs", backend)


def _fast_flange(robot, pose, config):
    """(flange (4, 4) C-contiguous float64, config) after the checks of ``_check_robot_pose``.

    A float64 (4, 4) pose with an ``int`` configuration goes through the plain-float
    check of :meth:`Robot.ik_q` (no numpy calls); anything else through
    :func:`_check_robot_pose`, which raises with its messages or accepts.
    """
    if (
        type(pose) is np.ndarray
        and pose.shape == (4, 4)
        and pose.dtype == np.float64
        and type(config) is int
        and 0 <= config <= 7
        and _pose_ok()(np.ascontiguousarray(pose))
    ):
        flange = pose if robot._tool_inv is None else pose @ robot._tool_inv
    else:
        pose, config = _check_robot_pose(robot, pose, config)
        flange = robot._flange(pose)
    return np.ascontiguousarray(flange, dtype=np.float64), config


def _pose_ok():
    """The compiled pose check (imported on first use: it imports numba)."""
    global _POSE_OK
    if _POSE_OK is None:
        from .._kernels.fastik import pose_ok

        _POSE_OK = pose_ok
    return _POSE_OK


_POSE_OK = None


def _unreachable(flange: np.ndarray) -> UnreachableError:
    return UnreachableError(
        f"pose: wrist centre out of reach (flange position {flange[:3, 3].round(4).tolist()} m)"
    )


def _arcset(iv: np.ndarray) -> ArcSet:
    """An ArcSet from a kernel's canonical (sorted, merged) intervals."""
    return ArcSet._from_canonical(iv)


def _check_robot_pose(robot, pose, config):
    pose = as_pose(pose)
    if pose.shape != (4, 4):
        raise InputError(f"pose: expected a single pose of shape (4, 4), got {pose.shape}")
    if isinstance(config, bool) or not isinstance(config, int | np.integer) or not 0 <= config <= 7:
        raise InputError(f"config: expected an integer 0..7, got {config!r}")
    return pose, int(config)
