"""The validated settings of one :class:`~elbowroom.control.avoider.Avoider`.

:class:`AvoiderSettings` is the one place where the step's settings (all but the
robot) are checked and normalized: :meth:`AvoiderSettings.validated` takes the
settings as a user gives them (``Avoider(...)``'s keywords, or
:meth:`~elbowroom.control.avoider.Avoider.configure`'s changes merged into them) and
raises :class:`~elbowroom.errors.InputError` naming the first wrong field; the
avoider builds its parts from the result. The defaults are the ones of
``Avoider.__init__`` (a test compares the two signatures).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields

import numpy as np

from .._checks import finite_scalar, positive_scalar
from ..errors import InputError
from ..kinematics import closed_form as _k
from ..safety.volume import SafetyVolume
from .exact import LOOKAHEAD, REQUIRED_MARGIN, RETURN_POLE, SINGULARITY_MARGIN, TARGET_INSET
from .inputs import MAX_RANGE, OBSTACLE_TIMEOUT

__all__ = ["EXACT_OPTIONS", "METHODS", "AvoiderSettings"]

#: The arm-angle methods ``Avoider(..., method=...)`` accepts.
METHODS = ("paper", "exact", "none")

#: The settings only the exact method reads (its constructor's keywords).
EXACT_OPTIONS = (
    "required_margin", "joint_margin", "arc_tol", "max_alpha_rate", "max_alpha_accel",
    "report_configs", "target_inset", "lookahead", "singularity_margin", "return_pole",
)  # fmt: skip


@dataclass(frozen=True)
class AvoiderSettings:
    """Every setting of an avoider but its robot, validated and normalized.

    The fields and their meaning are ``Avoider``'s parameters. Normalized:
    ``config`` is an int, the scalars are floats, ``max_alpha_rate`` and
    ``max_alpha_accel`` are ``inf`` where given as None (no bound), and
    ``initial_alpha`` is ``preferred`` where given as None.
    """

    dt: float
    pole: float
    safety: SafetyVolume
    method: str = "paper"
    preferred: float = 0.0
    config: int = _k.ELBOW_UP
    initial_alpha: float | None = None
    strict: bool = False
    obstacle_timeout: float = OBSTACLE_TIMEOUT
    max_range: float = MAX_RANGE
    min_confidence: float = 0.0
    drop_origin: bool = True
    speed_guard: bool = True
    whole_arm: bool = False
    latency: object = None
    required_margin: float = REQUIRED_MARGIN
    joint_margin: float = 0.0
    arc_tol: float = 1e-4
    max_alpha_rate: float | None = None
    max_alpha_accel: float | None = None
    report_configs: bool = False
    target_inset: float = TARGET_INSET
    lookahead: float = LOOKAHEAD
    singularity_margin: float = SINGULARITY_MARGIN
    return_pole: float | None = RETURN_POLE
    hardware_stage: bool = True

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The settings' names, in ``Avoider.__init__``'s order."""
        return tuple(f.name for f in fields(cls))

    @classmethod
    def validated(cls, raw: Mapping) -> AvoiderSettings:
        """The settings ``raw`` (a mapping with every field) checked and normalized.

        Raises
        ------
        InputError
            ``"<field>: ..."`` for the first field with a wrong type or value.
        """
        safety, method, config = raw["safety"], raw["method"], raw["config"]
        if not isinstance(safety, SafetyVolume):
            raise InputError(f"safety: expected a SafetyVolume, got {type(safety).__name__}")
        if method not in METHODS:
            raise InputError(f"method: expected one of {METHODS}, got {method!r}")
        if isinstance(config, bool) or not (
            isinstance(config, int | np.integer) and 0 <= int(config) <= 7
        ):
            raise InputError(f"config: expected an integer 0..7, got {config!r}")
        if not isinstance(raw["hardware_stage"], bool | np.bool_):
            raise InputError(
                f"hardware_stage: expected True or False, got {raw['hardware_stage']!r}"
            )
        dt = positive_scalar(raw["dt"], "dt")
        pole = positive_scalar(raw["pole"], "pole")
        preferred = finite_scalar(raw["preferred"], "preferred")
        if not -math.pi <= preferred <= math.pi:
            raise InputError(f"preferred: expected an arm angle in [-pi, pi] rad, got {preferred}")
        obstacle_timeout = positive_scalar(raw["obstacle_timeout"], "obstacle_timeout")
        max_range = positive_scalar(raw["max_range"], "max_range")
        mc = finite_scalar(raw["min_confidence"], "min_confidence")
        if not 0.0 <= mc < 1.0:
            raise InputError(f"min_confidence: must be in [0, 1), got {mc}")
        exact = _exact_options(raw)
        initial = (
            preferred
            if raw["initial_alpha"] is None
            else finite_scalar(raw["initial_alpha"], "initial_alpha")
        )
        return cls(
            dt=dt, pole=pole, safety=safety, method=method, preferred=preferred,
            config=int(config), initial_alpha=initial, strict=bool(raw["strict"]),
            obstacle_timeout=obstacle_timeout, max_range=max_range, min_confidence=mc,
            drop_origin=bool(raw["drop_origin"]), speed_guard=bool(raw["speed_guard"]),
            whole_arm=bool(raw["whole_arm"]), latency=raw["latency"],
            hardware_stage=bool(raw["hardware_stage"]), **exact,
        )  # fmt: skip

    def exact_options(self) -> dict:
        """The exact method's keywords (:data:`EXACT_OPTIONS`), normalized."""
        return {name: getattr(self, name) for name in EXACT_OPTIONS}


def _optional_positive(value, name: str, none):
    """``none`` for None, else a positive float (InputError naming ``name``)."""
    return none if value is None else positive_scalar(value, name)


def _exact_options(raw: Mapping) -> dict:
    """The exact method's settings of ``raw`` checked (InputError naming the field)."""
    return {
        "required_margin": positive_scalar(
            raw["required_margin"], "required_margin", allow_zero=True
        ),
        "joint_margin": positive_scalar(raw["joint_margin"], "joint_margin", allow_zero=True),
        "arc_tol": positive_scalar(raw["arc_tol"], "arc_tol"),
        "max_alpha_rate": _optional_positive(raw["max_alpha_rate"], "max_alpha_rate", math.inf),
        "max_alpha_accel": _optional_positive(raw["max_alpha_accel"], "max_alpha_accel", math.inf),
        "report_configs": bool(raw["report_configs"]),
        "target_inset": positive_scalar(raw["target_inset"], "target_inset", allow_zero=True),
        "lookahead": positive_scalar(raw["lookahead"], "lookahead", allow_zero=True),
        "singularity_margin": positive_scalar(
            raw["singularity_margin"], "singularity_margin", allow_zero=True
        ),
        "return_pole": _optional_positive(raw["return_pole"], "return_pole", None),
    }
