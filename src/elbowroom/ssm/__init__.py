"""Speed and separation monitoring (ISO/TS 15066 clause 5.5.4) around the arm-angle avoider.

- :class:`SSMParameters` (:mod:`.parameters`): every parameter, validated, with sources;
- :func:`separation` (:mod:`.separation`): S and S_p per robot link and human element;
- :class:`TaskPath`, :func:`admissible`, :func:`limited_track` (:mod:`.scaling`);
- :class:`Supervisor`, :class:`SupervisorStep` (:mod:`.supervisor`; its rate
  candidates :mod:`.rates`, braking plans :mod:`.braking`, final-command fallbacks
  :mod:`.command`; compiled kernels :mod:`elbowroom._kernels.fastssm`, numpy references
  where numba cannot be imported);
- :func:`run_supervised`, :class:`SupervisedRun` (:mod:`.driver`).
"""

from .driver import SupervisedRun, run_supervised
from .parameters import HAND_ARM_SPEED, WALKING_SPEED, SSMParameters
from .scaling import TaskPath, admissible, limited_track
from .separation import LINK_NAMES, SeparationResult, separation
from .supervisor import BRAKING, HALTED, RUNNING, Supervisor, SupervisorStep

__all__ = [
    "BRAKING",
    "HALTED",
    "HAND_ARM_SPEED",
    "LINK_NAMES",
    "RUNNING",
    "WALKING_SPEED",
    "SSMParameters",
    "SeparationResult",
    "SupervisedRun",
    "Supervisor",
    "SupervisorStep",
    "TaskPath",
    "admissible",
    "limited_track",
    "run_supervised",
    "separation",
]
