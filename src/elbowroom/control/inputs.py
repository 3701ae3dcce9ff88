"""The online input contract of the control step: the only place where the target pose,
the obstacle frames and the clock are checked, once per step.

Rules (see :class:`~elbowroom.control.avoider.Avoider`, "Online input contract"):
a missing or stale frame holds the last good obstacle set until it is older than
``obstacle_timeout`` (then the step is *stale*); garbage elements (NaN/Inf, beyond
``max_range``, at the origin, low confidence, malformed) are dropped and counted; time
must increase; a malformed pose is reported (or raised with ``strict``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .._checks import as_pose
from ..errors import InputError
from ..kinematics.robot import _fast_rows
from ..safety.geometry import MAX_ELEMENTS, as_obstacles, as_radius

__all__ = ["DT_JITTER", "MAX_RANGE", "OBSTACLE_TIMEOUT", "InputReader", "ObstacleFrame"]

#: Defaults of the online input contract (see :class:`~elbowroom.control.avoider.Avoider`).
OBSTACLE_TIMEOUT = 0.2  # s: a hand at 2 m/s moves 0.4 m; about a human reaction time
MAX_RANGE = 5.0  # m from the base: beyond any cell the iiwa (0.8 m reach) shares
DT_JITTER = 0.5  # relative deviation of the step interval that is flagged


@dataclass(frozen=True)
class ObstacleFrame:
    """One obstacle measurement, as a sensor or skeleton tracker delivers it.

    Parameters
    ----------
    elements : array, shape (K, 3) points or (K, 2, 3) segments, base frame, m
        May contain garbage (NaN, Inf, absurd values, keypoints at exactly
        (0, 0, 0)): such elements are dropped and counted by the step.
    timestamp : float, optional
        Time of the measurement, s, on the clock of the ``t`` given to
        :meth:`Avoider.step`. Default: the step's time (fresh).
    confidence : array, shape (K,), optional
        Per-element confidence in [0, 1]; elements at or below the avoider's
        ``min_confidence`` are dropped.
    radius : array, shape (K,), optional
        Per-element radius, m (finite, >= 0): element k is the capsule (segment) or
        sphere (point) of that radius, and every margin of it is its core's minus
        ``radius[k]``. A radius is dropped with its element; a malformed radius array
        drops the whole frame (raised with ``strict``). Default: zero radius.
    """

    elements: object
    timestamp: float | None = None
    confidence: object = None
    radius: object = None


class Obstacles(NamedTuple):
    """The obstacle set a step works with (a named tuple: a quarter of a frozen
    dataclass's construction cost, once per step).

    ``segments`` (K, 2, 3) m; ``stale``: no fresh data for longer than the timeout;
    ``dropped``: elements discarded from this step's frame; ``radius`` (K,) m, or None
    (zero radius).
    """

    segments: np.ndarray
    stale: bool
    dropped: int
    radius: np.ndarray | None = None


class InputReader:
    """Checks a step's time, pose and obstacle frame; keeps the obstacle memory and clock.

    Parameters are the :class:`~elbowroom.control.avoider.Avoider`'s, already validated.
    """

    def __init__(
        self,
        dt: float,
        strict: bool,
        obstacle_timeout: float,
        max_range: float,
        min_confidence: float,
        drop_origin: bool,
    ) -> None:
        self.dt = dt
        self.strict = strict
        self.obstacle_timeout = obstacle_timeout
        self.max_range = max_range
        self.min_confidence = min_confidence
        self.drop_origin = drop_origin
        self.reset()
        # The compiled range test and pose check (numba), or None: plain floats.
        from .._kernels import load

        self._kernel = load("fastinputs")
        if self._kernel is not None:
            one = np.zeros((1, 2, 3))
            self._kernel.in_range(one, 1.0, True, np.empty(1, dtype=bool))  # (warm up)
        fastik = load("fastik")
        self._pose_ok = None if fastik is None else fastik.pose_ok

    def reset(self) -> None:
        """Forget the obstacle memory and the clock."""
        self.obstacles = np.empty((0, 2, 3))
        self.radius: np.ndarray | None = None
        self.obstacle_time: float | None = None
        self.time: float | None = None
        self.count = 0

    def adopt(self, other: InputReader) -> None:
        """Take over another reader's run state (obstacle memory, clock)."""
        self.obstacles = other.obstacles
        self.radius = other.radius
        self.obstacle_time = other.obstacle_time
        self.time = other.time
        self.count = other.count

    # ------------------------------------------------------------------ clock
    def advance_time(self, t, flags: list[str]) -> float | None:
        """The step's time; None when it must be rejected (reversed or invalid)."""
        if t is None:
            now = self.count * self.dt if self.time is None else self.time + self.dt
        else:
            try:
                now = float(t)
            except (TypeError, ValueError):
                now = math.nan
            if not math.isfinite(now) or (self.time is not None and now <= self.time):
                if self.strict:
                    raise InputError(f"t: must increase, got {t!r} after {self.time!r}")
                flags.append("time_reversed")
                return None
            if self.time is not None and abs((now - self.time) - self.dt) > DT_JITTER * self.dt:
                flags.append("dt_jitter")
        return now

    def done(self, now: float, counted: bool = True) -> None:
        """Close the step at time ``now`` (``counted``: a command was computed)."""
        self.time = now
        if counted:
            self.count += 1

    # ------------------------------------------------------------------ pose
    def pose(self, pose) -> np.ndarray:
        """The target pose, checked; raises InputError naming ``pose``."""
        # The compiled check of an aligned writeable C-contiguous float64 (4, 4) pose, else
        # the plain-float one (robot._fast_rows; the same predicate, _ik_core.pose_ok);
        # anything they are unsure about goes through the full check and its messages.
        ok = self._pose_ok
        if (
            ok is not None
            and type(pose) is np.ndarray
            and pose.shape == (4, 4)
            and pose.dtype == np.float64
            and pose.flags.carray
            and ok(pose)
        ):
            return pose
        if _fast_rows(pose, 0.0, 0, None) is None:
            pose = as_pose(pose)
            if pose.shape != (4, 4):
                raise InputError(f"pose: expected shape (4, 4), got {pose.shape}")
        return pose

    # ------------------------------------------------------------------ obstacles
    #: Latency compensation of timestamped frames (an object with
    #: ``compensate(frame, now)`` and ``reset()``, e.g.
    #: :class:`~elbowroom.io.latency.LatencyCompensator`), or None.
    compensator = None
    #: The last compensated frame's latency (control time - capture time), s.
    latency = 0.0

    def obstacles_at(self, obstacles, now: float, flags: list[str]) -> Obstacles:
        """The step's obstacle set: the fresh frame, or the held one (maybe stale)."""
        obstacles = self._compensate(obstacles, now, flags)
        fresh, dropped, measured, radius = self._clean(obstacles, now, flags)
        if fresh is not None:
            self.obstacles = fresh
            self.radius = radius
            self.obstacle_time = measured
            return Obstacles(fresh, False, dropped, radius)
        age = math.inf if self.obstacle_time is None else now - self.obstacle_time
        if age <= self.obstacle_timeout:
            flags.append("obstacles_held")
            return Obstacles(self.obstacles, False, dropped, self.radius)
        flags.append("stale")
        return Obstacles(self.obstacles, True, dropped, self.radius)

    def _compensate(self, obstacles, now: float, flags: list[str]):
        """A timestamped frame brought from its capture time to ``now`` (the compensator's
        prediction or inflation); anything else unchanged. The capture time is kept as
        the frame's timestamp, so the staleness rules still see the frame's age."""
        self.latency = 0.0
        comp = self.compensator
        if comp is None or not isinstance(obstacles, ObstacleFrame) or obstacles.timestamp is None:
            return obstacles
        try:
            res = comp.compensate(obstacles, now)
        except (InputError, TypeError, ValueError):
            if self.strict:
                raise
            return obstacles  # the contract's own checks decide (stale, future, malformed)
        self.latency = float(res.latency)
        flags.append("latency_compensated")
        if res.reordered:
            flags.append("frame_reordered")
        radius = obstacles.radius
        inflation = np.asarray(res.inflation, dtype=float)
        if np.any(inflation > 0.0):
            try:
                base = 0.0 if radius is None else np.asarray(radius, dtype=float).reshape(-1)
                radius = base + inflation
            except (TypeError, ValueError):
                pass  # a malformed radius: the frame is dropped by the contract below
        return ObstacleFrame(
            res.elements, timestamp=res.capture_time, confidence=res.confidence, radius=radius
        )

    def _clean(self, obstacles, now: float, flags: list[str]):
        """Validated elements of a frame (None: no fresh data), drop count, measurement
        time, radii (None: zero)."""
        if obstacles is None:
            return None, 0, now, None
        confidence = None
        radius = None
        measured = now
        if isinstance(obstacles, ObstacleFrame):
            confidence = obstacles.confidence
            radius = obstacles.radius
            ts = obstacles.timestamp
            if ts is not None:
                try:
                    ts = float(ts)
                except (TypeError, ValueError):
                    ts = math.nan
                if not math.isfinite(ts) or now - ts > self.obstacle_timeout or ts > now + self.dt:
                    if self.strict:
                        raise InputError(
                            f"obstacles: timestamp {ts} is stale or invalid at t={now}"
                        )
                    return None, 0, now, None
                measured = min(ts, now)
            obstacles = obstacles.elements
        try:
            if (
                not self.strict
                and type(obstacles) is np.ndarray
                and obstacles.dtype == np.float64
                and obstacles.ndim == 3
                and obstacles.shape[1:] == (2, 3)
                and obstacles.shape[0] <= MAX_ELEMENTS
            ):
                segs = obstacles  # the common case; finiteness is checked with the range below
            else:
                segs = as_obstacles(obstacles)
            if segs.ndim != 3:
                raise InputError(f"obstacles: expected (K, 3) or (K, 2, 3), got {segs.shape}")
            dropped = 0
            finite = None
        except InputError:
            if self.strict:
                raise
            segs, dropped, finite = _finite_elements(obstacles)
        keep, bad = self._in_range(segs)
        if segs.shape[0]:
            if confidence is not None:
                bad = None  # (counted below)
                try:
                    conf = np.asarray(confidence, dtype=float).reshape(-1)
                except (TypeError, ValueError):
                    conf = np.zeros(segs.shape[0])
                if conf.shape[0] != segs.shape[0]:
                    if self.strict:
                        raise InputError(
                            f"confidence: expected {segs.shape[0]} values, got {conf.shape[0]}"
                        )
                    conf = np.zeros(segs.shape[0])
                keep &= np.nan_to_num(conf, nan=0.0) > self.min_confidence
        if radius is not None:
            try:
                if finite is None:
                    radius = as_radius(radius, segs.shape[0])
                else:  # non-finite elements were removed: drop their radii with them
                    radius = as_radius(radius, finite.shape[0])[finite] if finite.size else None
            except InputError:
                if self.strict:
                    raise
                flags.append("bad_radius")
                return None, dropped + segs.shape[0], now, None
        dropped += int(np.count_nonzero(~keep)) if bad is None else bad
        if dropped:
            flags.append("obstacles_dropped")
        if not dropped:
            return np.ascontiguousarray(segs), 0, measured, radius
        return (
            np.ascontiguousarray(segs[keep]),
            dropped,
            measured,
            None if radius is None else radius[keep],
        )

    def _in_range(self, segs: np.ndarray) -> tuple[np.ndarray, int | None]:
        """Elements that are finite, within ``max_range`` and (with ``drop_origin``) have
        no end exactly at the origin (:func:`element_kept`), shape (K,) bool, and how many
        are not (None: not counted). Compiled where numba is
        (``_kernels.fastinputs.in_range``, an aligned writeable C-contiguous float64
        array), else plain floats for the few elements of a control step, numpy for
        many."""
        k = segs.shape[0]
        limit = self.max_range
        kern = self._kernel
        if kern is not None and segs.dtype == np.float64 and segs.flags.carray:
            keep = np.empty(k, dtype=bool)
            return keep, kern.in_range(segs, limit, self.drop_origin, keep)
        if k > 16:
            keep = np.all(np.abs(segs) <= limit, axis=(1, 2))  # NaN compares False
            if self.drop_origin:
                keep &= ~np.any(np.all(segs == 0.0, axis=2), axis=1)
            return keep, None
        out = np.ones(k, dtype=bool)
        bad = 0
        drop = self.drop_origin
        for i, (a, b, c, d, e, f) in enumerate(segs.reshape(k, 6).tolist()):
            if not element_kept(a, b, c, d, e, f, limit, drop):
                out[i] = False
                bad += 1
        return out, bad


def element_kept(a, b, c, d, e, f, limit, drop_origin) -> bool:
    """The range test of one element with ends (a, b, c) and (d, e, f), m: every
    coordinate within ``limit`` (False for a NaN) and, with ``drop_origin``, no end
    exactly at the origin. Plain floats; compiled as it is in
    :mod:`elbowroom._kernels.fastinputs`."""
    if not (
        -limit <= a <= limit
        and -limit <= b <= limit
        and -limit <= c <= limit
        and -limit <= d <= limit
        and -limit <= e <= limit
        and -limit <= f <= limit
    ):
        return False
    return not (drop_origin and ((a == b == c == 0.0) or (d == e == f == 0.0)))


def _finite_elements(obstacles) -> tuple[np.ndarray, int, np.ndarray]:
    """The well-formed, finite elements of a malformed obstacle set, how many were
    dropped, and which of the given elements were kept (K,) bool (empty if none could
    be read)."""
    try:
        raw = np.asarray(obstacles)
        if raw.dtype.kind not in "iuf" or raw.size > 6 * MAX_ELEMENTS:
            # bool, complex, strings, objects are no coordinates; too many elements
            # (beyond MAX_ELEMENTS) are no frame to pick from: the whole frame is dropped.
            raise TypeError(raw.dtype)
        arr = raw.astype(float)
    except (TypeError, ValueError):
        return np.empty((0, 2, 3)), 1, np.zeros(0, dtype=bool)
    if arr.ndim == 2 and arr.shape[-1] == 3:
        arr = np.repeat(arr[:, None, :], 2, axis=1)
    if arr.ndim != 3 or arr.shape[1:] != (2, 3):
        return (
            np.empty((0, 2, 3)),
            max(1, int(arr.shape[0]) if arr.ndim else 1),
            np.zeros(0, dtype=bool),
        )
    keep = np.all(np.isfinite(arr), axis=(1, 2))
    return np.ascontiguousarray(arr[keep]), int(np.count_nonzero(~keep)), keep
