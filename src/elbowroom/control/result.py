"""What one control step returns: :class:`StepResult`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["StepResult"]


@dataclass(frozen=True)
class StepResult:
    """What one control step commands and why.

    Attributes
    ----------
    q : array, shape (7,)
        Commanded joint angles, rad: the last safe command when the pose could not be
        solved, one step towards it at the speed limits when it cannot be reached in
        time (``"catching_up"``).
    alpha_c : float
        Avoidance arm angle :math:`\\alpha_c(n)`, rad.
    alpha_f : float
        Filtered arm angle :math:`\\alpha_f(n)` used for ``q``, rad.
    d_mc : float
        Allowed distance of the violated solid, m (0 when nothing is imminent).
    imminent : bool
        A collision was imminent at the evaluation posture.
    p_c, p_col : array, shape (3,)
        Nearest obstacle point and the robot point under imminent collision
        (when not imminent: the elbow), base frame, m.
    solid : int
        -1 none, 0 upper-arm cone, 1 forearm cone, 2 elbow sphere.
    margin : float
        Smallest signed margin (distance - allowed) of every obstacle element
        against the safety volume at the commanded posture, m (inf: no obstacle).
    clearance : float
        Smallest Euclidean distance of every obstacle element to the links
        shoulder-elbow and elbow-wrist at the commanded posture, m (inf: none).
    status : int
        :class:`~elbowroom.kinematics.closed_form.IKStatus` of the commanded posture.
    ok : bool
        The target pose was solved and ``q`` tracks it (False also while catching up).
    feasible : bool
        What the method knows about a safe arm angle at this pose: ``exact``: some arm
        angle is collision-free and within every joint limit; ``paper``: its rotation
        reaches ``d_mc`` (it sees one obstacle point and no joint limits); ``none``:
        the held arm angle violates no solid of the safety volume.
    stale : bool
        No fresh obstacle data for longer than ``obstacle_timeout``: the avoider
        holds its arm-angle target (conservative mode); the caller should slow
        down or stop.
    dropped : int
        Obstacle elements discarded this step (non-finite, out of range, at the
        origin, low confidence, malformed).
    flags : tuple of str
        Events of this step: ``"obstacles_dropped"``, ``"obstacles_held"``,
        ``"stale"``, ``"unclearable"``, ``"ik_failed"``, ``"unreachable"``,
        ``"singular"``, ``"bad_pose"``, ``"time_reversed"``, ``"dt_jitter"``,
        ``"speed_limited"``, ``"catching_up"`` (the pose cannot be reached within the
        joint speed limits this step: ``q`` moves towards it at the limits),
        ``"outside_joint_limits"`` (the command leaves a joint position limit: the
        real controller would stop), ``"bad_radius"`` (a frame's radii malformed: frame
        dropped), with ``whole_arm`` ``"wrist_contact"``, ``"tool_contact"``, and for the
        exact method ``"infeasible"``, ``"joint_limits_ignored"``, ``"clamped"``,
        ``"rate_limited"``, ``"escaping"``, ``"foreseen"``, ``"previewed"``, ``"bad_preview"``,
        ``"margin_unavoidable"`` (no collision-free arm angle within the joint limits: it
        stays within them at the arm angle with the best margin).
    offending : int
        Exact method, no feasible arm angle: the obstacle element that blocks
        (index into the step's cleaned obstacle set), else -1.
    alternatives : tuple of int
        Exact method with ``report_configs``, no feasible arm angle: the other
        configurations with a feasible arm angle at this pose (never switched to).
    fixed_margin : float
        With ``Avoider(whole_arm=True)``: smallest margin of every obstacle element
        against the wrist-flange link and the payload (which the arm angle cannot
        move), m; inf otherwise or with no obstacle. Negative: ``feasible`` is False,
        ``"wrist_contact"`` / ``"tool_contact"`` flagged, ``offending`` names the
        element (unless the method named one).
    latency : float
        With ``Avoider(latency=...)``: the age of this step's obstacle frame at the
        step's time (step time - capture time), s; 0 otherwise.
    """

    q: np.ndarray
    alpha_c: float
    alpha_f: float
    d_mc: float
    imminent: bool
    p_c: np.ndarray
    p_col: np.ndarray
    solid: int
    margin: float
    clearance: float
    status: int
    ok: bool
    feasible: bool
    stale: bool = False
    dropped: int = 0
    flags: tuple[str, ...] = ()
    offending: int = -1
    alternatives: tuple[int, ...] = ()
    fixed_margin: float = math.inf
    latency: float = 0.0
    compute_time: float = field(default=0.0, compare=False)

    @classmethod
    def _trusted(cls, **fields) -> StepResult:
        """The result with ``fields`` (every field, the step's own values): what the
        constructor builds, without its one ``object.__setattr__`` per field of a frozen
        dataclass (4 us of a control step; here 0.6 us). Tested equal to the
        constructor's (``tests/test_avoider_inputs.py``)."""
        out = _NEW(cls)
        out.__dict__.update(fields)
        return out


_NEW = object.__new__
