r"""Latency compensation: obstacle frames captured at one time, used at a later one.

A tracker's frame reaches the control step ``L = now - capture`` seconds after the
camera saw it (exposure, inference, transport: typically 30-150 ms at 15-60 Hz). In
that time a hand moves up to :math:`v_h L`. :class:`LatencyCompensator` brings each
frame to the control time in one of three ways:

``"predict"``
    Each element end moves by its tracked velocity (finite differences of the last two
    frames, speed clipped to ``human_speed``) over the latency,
    :math:`p + v L`, and is inflated by what a bounded acceleration can add on top,
    :math:`\tfrac12 a_{max} L^2` (the reachable set around the constant-velocity
    prediction). A new element (no previous frame) is inflated by
    :math:`v_h L` instead (its velocity is unknown).
``"inflate"``
    Elements stay where they were seen and are inflated by the reachable distance
    :math:`v_h L` (ISO 13855's 2.0 m/s hand approach speed by default), as
    reachable-set methods (e.g. sara-shield's measurement delay) do.
``"none"``
    Elements unchanged, inflation 0 (the uncompensated reference).

The inflation is per element, m; :func:`inflated_volume` adds it to a safety volume's
radii (the avoider treats elements as lines, so a capsule of radius r is the same as
the line against a volume grown by r).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import ObstacleFrame, SafetyVolume  # public names: the same in every layout
from .._checks import positive_scalar
from ..errors import InputError

__all__ = [
    "HUMAN_SPEED",
    "MAX_HUMAN_ACCELERATION",
    "MAX_LATENCY",
    "MIN_TRACK_DT",
    "LatencyCompensator",
    "LatencyResult",
    "inflated_volume",
]

#: ISO 13855 approach speed of the hand and arm, m/s (docs/ssm/sources.md).
HUMAN_SPEED = 2.0
#: Bound on the change of a hand's velocity, m/s^2, for the prediction's uncertainty.
#: Not from a standard: a hand that reverses a 2 m/s approach within 0.4 s. Configure
#: it for the motions of the task.
MAX_HUMAN_ACCELERATION = 10.0
#: Frames older than this (s) are not extrapolated (the prediction would be guesswork);
#: the avoider's ``obstacle_timeout`` (0.2 s) then treats them as stale.
MAX_LATENCY = 0.2
#: Frames closer than this (s) to the velocity reference do not replace it: a burst of
#: frames 1 ms apart would turn 1 mm of tracker noise into 1 m/s.
MIN_TRACK_DT = 0.005
#: A capture time this far (s) after the control time is a clock error, not jitter.
FUTURE_TOL = 1e-3

MODES = ("predict", "inflate", "none")


@dataclass(frozen=True)
class LatencyResult:
    """One frame brought to the control time.

    Attributes
    ----------
    elements : array, shape (K, 2, 3), base frame, m (NaN kept where missing)
    confidence : array, shape (K,) or None
    inflation : array, shape (K,), m
    latency : float
        ``now - capture time``, s (the measured latency).
    capture_time : float, s
    extrapolated : bool
        False where the frame was too old to extrapolate (``latency > max_latency``).
    reordered : bool
        The frame was captured before the newest frame seen (arrived out of order); it
        is compensated with the velocity tracked so far and does not update it.
    """

    elements: np.ndarray
    confidence: np.ndarray | None
    inflation: np.ndarray
    latency: float
    capture_time: float
    extrapolated: bool
    reordered: bool = False

    def frame(self) -> ObstacleFrame:
        """An :class:`~elbowroom.ObstacleFrame` of the compensated elements, stamped with
        the capture time (so the avoider's staleness check still sees the frame's age)."""
        return ObstacleFrame(self.elements, timestamp=self.capture_time, confidence=self.confidence)


def inflated_volume(volume: SafetyVolume, inflation) -> SafetyVolume:
    """``volume`` with both radii grown by the largest finite inflation, m."""
    inf = np.asarray(inflation, dtype=float)
    d = float(np.max(inf[np.isfinite(inf)], initial=0.0))
    return SafetyVolume(volume.r_min + d, volume.r_max + d)


class LatencyCompensator:
    """Bring obstacle frames from their capture time to the control time.

    Parameters
    ----------
    mode : {"predict", "inflate", "none"}
    human_speed : float
        Speed bound of a human limb, m/s (default :data:`HUMAN_SPEED`).
    max_acceleration : float
        Acceleration bound for ``"predict"``, m/s^2 (default
        :data:`MAX_HUMAN_ACCELERATION`).
    max_latency : float
        Frames older than this, s, are passed on unchanged (``extrapolated=False``).

    Examples
    --------
    >>> comp = LatencyCompensator("predict")
    >>> seg = np.array([[[0.5, 0.0, 0.5], [0.5, 0.0, 0.5]]])
    >>> _ = comp.compensate(ObstacleFrame(seg, timestamp=0.0), now=0.1)
    >>> out = comp.compensate(ObstacleFrame(seg - [0.02, 0, 0], timestamp=0.01), now=0.11)
    >>> out.elements[0, 0].round(6).tolist(), round(out.latency, 6), out.inflation.round(6).tolist()
    ([0.28, 0.0, 0.5], 0.1, [0.05])
    """

    def __init__(
        self,
        mode: str = "predict",
        *,
        human_speed: float = HUMAN_SPEED,
        max_acceleration: float = MAX_HUMAN_ACCELERATION,
        max_latency: float = MAX_LATENCY,
    ) -> None:
        if mode not in MODES:
            raise InputError(f"mode: expected one of {MODES}, got {mode!r}")
        self.mode = mode
        self.human_speed = positive_scalar(human_speed, "human_speed")
        self.max_acceleration = positive_scalar(max_acceleration, "max_acceleration")
        self.max_latency = positive_scalar(max_latency, "max_latency")
        self.reset()

    def reset(self) -> None:
        """Forget the tracked velocities."""
        self._prev: np.ndarray | None = None
        self._prev_time = -math.inf
        self._velocity: np.ndarray | None = None
        self._last_time = -math.inf
        self._newest = -math.inf

    def _track(self, elements: np.ndarray, capture: float) -> np.ndarray:
        """Velocity per end, shape (K, 2, 3), m/s (NaN where unknown).

        The reference frame for the finite difference is replaced only by a frame at
        least :data:`MIN_TRACK_DT` newer (bursts of frames do not turn tracker noise into
        speed); a frame compensated again at a later step, or an out-of-order frame,
        keeps the tracked velocity.
        """
        if capture <= self._last_time and self._velocity is not None:
            return self._velocity
        k = elements.shape[0]
        vel = np.full((k, 2, 3), np.nan)
        if self._prev is not None and self._prev.shape == elements.shape:
            dt = capture - self._prev_time
            if dt < MIN_TRACK_DT:
                self._last_time = capture
                return self._velocity if self._velocity is not None else vel
            vel = (elements - self._prev) / dt
            speed = np.linalg.norm(vel, axis=-1, keepdims=True)
            with np.errstate(invalid="ignore", divide="ignore"):
                scale = np.where(speed > self.human_speed, self.human_speed / speed, 1.0)
            vel = vel * scale
        self._prev, self._prev_time = elements.copy(), capture
        self._velocity, self._last_time = vel, capture
        return vel

    def compensate(self, frame: ObstacleFrame, now: float) -> LatencyResult:
        """Elements of ``frame`` at time ``now`` (s, the frame's timestamp clock).

        Parameters
        ----------
        frame : ObstacleFrame
            Segments (K, 2, 3) or points (K, 3), base frame, m, with the capture time as
            ``timestamp`` (None: captured now).
        now : float
            The control step's time, s.

        Raises
        ------
        InputError
            ``now`` not finite, the capture time after ``now``, or elements of a wrong
            shape.
        """
        if not isinstance(frame, ObstacleFrame):
            raise InputError(f"frame: expected an ObstacleFrame, got {type(frame).__name__}")
        now = float(now)
        if not math.isfinite(now):
            raise InputError(f"now: must be finite, got {now}")
        capture = now if frame.timestamp is None else float(frame.timestamp)
        if not math.isfinite(capture):
            raise InputError(f"frame.timestamp: must be finite, got {frame.timestamp}")
        latency = now - capture
        if latency < -FUTURE_TOL:
            raise InputError(f"frame.timestamp: {capture} is after the control time {now}")
        latency = max(latency, 0.0)
        el = np.asarray(frame.elements, dtype=float)
        if el.ndim == 2 and el.shape[1:] == (3,):
            el = np.repeat(el[:, None, :], 2, axis=1)
        if el.ndim != 3 or el.shape[1:] != (2, 3):
            raise InputError(f"frame.elements: expected (K, 3) or (K, 2, 3), got {el.shape}")
        conf = None if frame.confidence is None else np.asarray(frame.confidence, dtype=float)
        k = el.shape[0]
        reordered = capture < self._newest
        self._newest = max(self._newest, capture)
        vel = self._track(el, capture) if self.mode == "predict" else None
        if vel is not None and vel.shape != el.shape:
            vel = np.full(el.shape, np.nan)  # an out-of-order frame with another K
        if latency > self.max_latency or self.mode == "none":
            return LatencyResult(el, conf, np.zeros(k), latency, capture, False, reordered)
        if self.mode == "inflate":
            inflation = np.full(k, self.human_speed * latency)
            return LatencyResult(el, conf, inflation, latency, capture, True, reordered)
        known = np.all(np.isfinite(vel), axis=(1, 2))
        out = np.where(known[:, None, None], el + vel * latency, el)
        inflation = np.where(
            known, 0.5 * self.max_acceleration * latency**2, self.human_speed * latency
        )
        return LatencyResult(out, conf, inflation, latency, capture, True, reordered)
