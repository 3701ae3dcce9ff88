"""The result of one cycle of the jerk-limited stage
(:class:`~elbowroom.control.hardware.HardwareStage`): :class:`StageResult`, its
:class:`StageFlag` values and :data:`RESULT_RAISED`."""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

__all__ = ["RESULT_RAISED", "StageFlag", "StageResult"]

#: Ruckig result code used for a calculation that raised ``RuckigError``.
RESULT_RAISED = -1


class StageFlag(enum.IntFlag):
    """What a :meth:`HardwareStage.step <elbowroom.control.hardware.HardwareStage.step>`
    did besides following its target."""

    NONE = 0
    #: The target position was outside the position limits (minus the margin): clipped.
    TARGET_CLIPPED = 1
    #: The target velocity was reduced (speed limit, clipped position, unstoppable).
    VELOCITY_CLIPPED = 2
    #: Ruckig returned or raised an error while planning to the target.
    RUCKIG_ERROR = 4
    #: The candidate could not stop inside the position limits.
    POSITION_LIMIT = 8
    #: The stop from the candidate could not be computed. Not raised since the stop is
    #: computed in closed form (it cannot fail); kept so that stored flag values keep
    #: their meaning.
    STOP_ERROR = 16
    #: The candidate's velocity or acceleration exceeded a limit.
    LIMIT_EXCEEDED = 32
    #: The step followed the committed stop instead of the plan to the target.
    FALLBACK = 64


#: Every combination of the flags, built once (IntFlag construction is slow in a hot path).
_FLAGS = tuple(StageFlag(i) for i in range(2 * max(StageFlag)))


@dataclass(frozen=True)
class StageResult:
    """The stage's state after one cycle.

    Attributes
    ----------
    q, qd, qdd : arrays, shape (7,)
        Joint positions (rad), velocities (rad/s) and accelerations (rad/s^2).
    jerk : array, shape (7,)
        Mean jerk over the cycle, (qdd - previous qdd) / dt, rad/s^3.
    flags : StageFlag
    ok : bool
        True when the step followed the plan to its target (no ``FALLBACK``).
    result : int
        Ruckig's result code of the plan to the target (0 Working, 1 Finished,
        negative: an error; :data:`RESULT_RAISED` when it raised).
    """

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    jerk: np.ndarray
    flags: StageFlag
    ok: bool
    result: int


def _stage_result(q, qd, qdd, jerk, flags, ok, result) -> StageResult:
    """``StageResult(...)`` without the frozen dataclass's ``__init__`` (its
    ``object.__setattr__`` calls are a tenth of a step)."""
    res = object.__new__(StageResult)
    d = res.__dict__
    d["q"], d["qd"], d["qdd"], d["jerk"] = q, qd, qdd, jerk
    d["flags"], d["ok"], d["result"] = _FLAGS[flags], ok, result
    return res
