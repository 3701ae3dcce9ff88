r"""Parameters of speed and separation monitoring (ISO/TS 15066 clause 5.5.4), validated once.

:class:`SSMParameters` holds every number the protective separation distance

.. math::

    S_p = S_h + S_r + S_s + C + Z_d + Z_r

and the supervisor's stop and resume logic use. Defaults and their sources:

===================  ========  ======================================================
field                default   source / reason
===================  ========  ======================================================
reaction_time T_r    0.15 s    CNR-STIIMA-IRAS/ssm_safety's default reaction time
                               (docs/ssm/sources.md); must cover the sensing latency plus
                               one control cycle (the supervisor reacts one cycle late)
human_speed v_h      2.0 m/s   ISO 13855 hand and arm approach speed
                               (:data:`HAND_ARM_SPEED`; walking: :data:`WALKING_SPEED`
                               1.6 m/s, applicable above 0.5 m separation)
intrusion C          0.0 m     the human elements are capsules (``human_radius``), so
                               nothing of the arm is undetected; ISO 13855's
                               C = 8 (d - 14 mm) applies to a sensor of detection
                               capability d (a light curtain, a scanner)
human_uncertainty    0.05 m    assumed position error of a skeleton tracker's joints
  Z_d                          (a cell measures its own)
robot_uncertainty    0.01 m    assumed: command-to-position tracking error of a
  Z_r                          position-controlled arm; the iiwa's repeatability
                               (0.1 mm) is far below it
resume_margin        0.05 m    hysteresis: a stopped robot resumes only once S exceeds
                               S_p by this much ...
resume_delay         0.5 s     ... for this long (a hand hovering at the threshold does
                               not make the robot start and stop every cycle)
braking_share        0.5       share of each joint's ``Robot.max_acceleration`` the
                               task-time scaling may use to change the rate (braking
                               and speeding up); the rest is left for the path's own
                               curvature and the arm angle's motion
link_radii           0.10 m x4 base-shoulder, shoulder-elbow, elbow-wrist,
                               wrist-flange capsules: the paper's safety volume's
                               smallest radius d_cmin = 0.10 m around the link axes
                               (Simas & Di Gregorio 2022, section 5)
human_radius         0.055 m   a thick adult upper arm (mid-upper-arm circumference
                               0.32-0.35 m, :data:`elbowroom.validation.replay.ARM_RADIUS`'s
                               note)
===================  ========  ======================================================

References
----------
ISO/TS 15066:2016, Robots and robotic devices -- Collaborative robots, clause 5.5.4.
ISO 13855:2010, Safety of machinery -- Positioning of safeguards with respect to the
approach speeds of parts of the human body.
J. A. Marvel, R. Norcross, "Implementing speed and separation monitoring in
collaborative robot workcells", Robotics and Computer-Integrated Manufacturing 44
(2017) 144-155.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from ..errors import ConfigError

__all__ = ["HAND_ARM_SPEED", "WALKING_SPEED", "SSMParameters"]

#: ISO 13855 approach speeds, m/s: hand and arm; walking (above 0.5 m separation).
HAND_ARM_SPEED = 2.0
WALKING_SPEED = 1.6
#: Number of robot links monitored (base-shoulder, shoulder-elbow, elbow-wrist,
#: wrist-flange: the segments between consecutive ``Robot.key_points`` and the base).
N_LINKS = 4
#: Upper bounds that catch unit mistakes (mm for m, ms for s), not physics.
_MAX_TIME = 10.0  # s
_MAX_LENGTH = 5.0  # m (the avoider's MAX_RANGE)
_MAX_SPEED = 20.0  # m/s


@dataclass(frozen=True)
class SSMParameters:
    """All parameters of speed and separation monitoring (module docstring for sources).

    Parameters
    ----------
    reaction_time : float
        T_r, s (> 0): time from a person's motion to the robot starting to brake.
    human_speed : float
        v_h, m/s (> 0): the person's assumed approach speed.
    intrusion : float
        C, m (>= 0).
    human_uncertainty, robot_uncertainty : float
        Z_d and Z_r, m (>= 0).
    resume_margin : float
        m (>= 0): a protective stop ends when S >= S_p + resume_margin ...
    resume_delay : float
        s (>= 0): ... has held this long.
    braking_share : float
        In (0, 1]: share of each joint's acceleration limit the rate may use.
    link_radii : tuple of 4 floats
        Capsule radii of the links base-shoulder, shoulder-elbow, elbow-wrist,
        wrist-flange, m (>= 0).
    human_radius : float
        Capsule radius of every human element (segment or point), m (>= 0).

    Raises
    ------
    ConfigError
        Naming the field (``"ssm.<field>"``) and the value received.

    Examples
    --------
    >>> SSMParameters().human_speed
    2.0
    >>> SSMParameters(reaction_time=-1.0)
    Traceback (most recent call last):
    ...
    elbowroom.errors.ConfigError: ssm.reaction_time: must be > 0 s, got -1.0
    """

    reaction_time: float = 0.15
    human_speed: float = HAND_ARM_SPEED
    intrusion: float = 0.0
    human_uncertainty: float = 0.05
    robot_uncertainty: float = 0.01
    resume_margin: float = 0.05
    resume_delay: float = 0.5
    braking_share: float = 0.5
    link_radii: tuple[float, float, float, float] = (0.10, 0.10, 0.10, 0.10)
    human_radius: float = 0.055

    def __post_init__(self) -> None:
        spec = {
            "reaction_time": ("s", False, _MAX_TIME),
            "human_speed": ("m/s", False, _MAX_SPEED),
            "intrusion": ("m", True, _MAX_LENGTH),
            "human_uncertainty": ("m", True, _MAX_LENGTH),
            "robot_uncertainty": ("m", True, _MAX_LENGTH),
            "resume_margin": ("m", True, _MAX_LENGTH),
            "resume_delay": ("s", True, _MAX_TIME),
            "human_radius": ("m", True, _MAX_LENGTH),
        }
        for name, (unit, zero_ok, upper) in spec.items():
            object.__setattr__(self, name, _number(getattr(self, name), name, unit, zero_ok, upper))
        share = _number(self.braking_share, "braking_share", "", False, 1.0)
        object.__setattr__(self, "braking_share", share)
        radii = self.link_radii
        try:
            radii = tuple(radii)
        except TypeError:
            raise ConfigError(
                "ssm.link_radii", f"expected {N_LINKS} radii in m, got {radii!r}"
            ) from None
        if len(radii) != N_LINKS:
            raise ConfigError("ssm.link_radii", f"expected {N_LINKS} radii in m, got {len(radii)}")
        radii = tuple(
            _number(r, f"link_radii[{i}]", "m", True, _MAX_LENGTH) for i, r in enumerate(radii)
        )
        object.__setattr__(self, "link_radii", radii)

    @classmethod
    def from_dict(cls, table: dict) -> SSMParameters:
        """Parameters from a mapping (a TOML ``[ssm]`` table), unknown keys rejected."""
        if not isinstance(table, dict):
            raise ConfigError("ssm", f"expected a table, got {type(table).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(table) - known)
        if unknown:
            raise ConfigError(f"ssm.{unknown[0]}", f"unknown parameter (known: {sorted(known)})")
        return cls(**table)


def _number(value, name: str, unit: str, zero_ok: bool, upper: float) -> float:
    """``value`` as a finite float in (0 or [0), upper]; ConfigError naming ``ssm.name``."""
    field = f"ssm.{name}"
    if isinstance(value, bool):
        raise ConfigError(field, f"expected a number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ConfigError(field, f"expected a number, got {value!r}") from None
    unit_s = f" {unit}" if unit else ""
    if not math.isfinite(x):
        raise ConfigError(field, f"must be finite, got {x}")
    if zero_ok and x < 0.0:
        raise ConfigError(field, f"must be >= 0{unit_s}, got {x}")
    if not zero_ok and x <= 0.0:
        raise ConfigError(field, f"must be > 0{unit_s}, got {x}")
    if x > upper:
        raise ConfigError(field, f"must be <= {upper:g}{unit_s} (a unit mistake?), got {x}")
    return x
