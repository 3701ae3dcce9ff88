"""The fastest jerk-limited stop of one joint, in closed form.

From a state (velocity v, acceleration a) under an acceleration limit ``amax`` and a
jerk limit ``jmax`` the time-optimal stop to v = 0, a = 0 is at most three constant-jerk
pieces. :func:`stopping_distance` is the public distance from rest acceleration; the
private helpers give the pieces, the state at a time, the position extrema and a bound
on any stop's excursion, for the certified stops of
:class:`~elbowroom.control.hardware.HardwareStage` (checked against Ruckig's own
velocity-interface stop in ``tests/test_hardware_stage.py``).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["stopping_distance"]


def stopping_distance(speed, max_acceleration, max_jerk):
    r"""Distance of the fastest jerk-limited stop from ``speed`` at zero acceleration.

    .. math::

        d = \begin{cases} v \sqrt{v / j} & v \le a^2 / j \\
            \dfrac{v^2}{2a} + \dfrac{v a}{2j} & \text{otherwise} \end{cases}

    (the deceleration ramps to ``-min(a, sqrt(v j))`` and back at jerk ``j``; the
    profile is symmetric, so the distance is ``v`` times half its duration).

    Parameters
    ----------
    speed, max_acceleration, max_jerk : float or array, shape (...)
        ``|v|`` (rad/s), ``a`` > 0 (rad/s^2), ``j`` > 0 (rad/s^3).

    Returns
    -------
    float or array, shape (...), rad
    """
    v = np.abs(np.asarray(speed, dtype=float))
    a = np.asarray(max_acceleration, dtype=float)
    j = np.asarray(max_jerk, dtype=float)
    short = v <= a * a / j
    out = np.where(short, v * np.sqrt(v / j), v * v / (2.0 * a) + v * a / (2.0 * j))
    return float(out) if out.ndim == 0 else out


def _stopping_distance(v: float, a: float, j: float) -> float:
    """:func:`stopping_distance` of one speed ``v >= 0`` in plain floats (hot path)."""
    if v <= a * a / j:
        return v * math.sqrt(v / j)
    return v * v / (2.0 * a) + v * a / (2.0 * j)


def _stop_segments(v: float, a: float, amax: float, jmax: float) -> tuple[float, tuple]:
    r"""The fastest jerk-limited stop from velocity ``v`` and acceleration ``a`` (floats).

    The stop reaches velocity 0 and acceleration 0 in minimum time under
    ``|acceleration| <= amax`` and ``|jerk| <= jmax``. It brakes towards the sign
    ``s`` of :math:`v_r = v + a|a|/(2 j)` (the velocity once the acceleration is ramped
    to 0 at full jerk). In the frame where ``s = +1`` (``v, a`` times ``s``) the
    acceleration ramps at ``-j`` to :math:`-a_p`, :math:`a_p^2 = j v + a^2/2` (both
    signs of ``a``: the velocity change of the three pieces sums to ``-v``), and back
    at ``+j`` to 0; if :math:`a_p > a_{max}` it ramps to :math:`-a_{max}` (at ``+j``
    from an ``a`` beyond the limit, which the stage accepts within
    :data:`~elbowroom.control.stage_limits.LIMIT_RTOL`), holds it for
    :math:`(v_1 - a_{max}^2/(2j))/a_{max}` (``v_1``
    the velocity after the first ramp) and ramps back. ``v_r == 0``: the acceleration
    ramps to 0 only.

    Returns
    -------
    s : float
        +1.0 or -1.0.
    segments : tuple of (duration s, jerk rad/s^3)
        In the frame of ``s`` (physical jerk ``s * jerk``); after them the joint is at rest.
    """
    vr = v + a * abs(a) / (2.0 * jmax)
    if vr == 0.0:
        if a == 0.0:
            return 1.0, ()
        return 1.0, ((abs(a) / jmax, -jmax if a > 0.0 else jmax),)
    s = 1.0 if vr > 0.0 else -1.0
    v, a = s * v, s * a
    peak2 = jmax * v + 0.5 * a * a
    if peak2 <= amax * amax:
        ap = math.sqrt(peak2)
        return s, (((a + ap) / jmax, -jmax), (ap / jmax, jmax))
    if a >= -amax:
        t1, j1 = (a + amax) / jmax, -jmax
    else:
        t1, j1 = -(a + amax) / jmax, jmax
    v1 = v + 0.5 * (a - amax) * t1  # mean acceleration of the ramp times its duration
    t2 = max(0.0, (v1 - 0.5 * amax * amax / jmax) / amax)  # >= 0 but for rounding
    return s, ((t1, j1), (t2, 0.0), (amax / jmax, jmax))


def _stop_state(
    p: float, v: float, a: float, amax: float, jmax: float, t: float
) -> tuple[float, float, float]:
    """Position, velocity, acceleration at time ``t`` >= 0 on the stop of
    :func:`_stop_segments` from ``(p, v, a)``; at rest (exactly 0, 0) after it."""
    s, segments = _stop_segments(v, a, amax, jmax)
    x, vc, ac = 0.0, s * v, s * a
    for dur, jk in segments:
        if t <= dur:
            return (
                p + s * (x + t * (vc + t * (0.5 * ac + t * jk / 6.0))),
                s * (vc + t * (ac + 0.5 * jk * t)),
                s * (ac + jk * t),
            )
        x += dur * (vc + dur * (0.5 * ac + dur * jk / 6.0))
        vc += dur * (ac + 0.5 * jk * dur)
        ac += jk * dur
        t -= dur
    return p + s * x, 0.0, 0.0


def _stop_extrema(p: float, v: float, a: float, amax: float, jmax: float) -> tuple[float, float]:
    r"""Smallest and largest position of the stop of :func:`_stop_segments` from
    ``(p, v, a)``.

    In the braking frame (``s = +1``) the velocity is positive from where the
    acceleration crosses 0 to the end (it falls to 0 there), and it rises before; so the
    only interior extremum is a root of the velocity in the first ramp, where ``v < 0``
    and ``a > 0``: :math:`t = -2v / (a + \sqrt{a^2 + 2 j v})` (the stable form;
    :math:`a^2 + 2 j v = 2 j v_r \ge 0`, clamped at 0 against rounding). The extrema
    are the start, that root and the end.
    Non-finite inputs give NaN extrema (every comparison with them fails).
    """
    if not (p - p == 0.0 and v - v == 0.0 and a - a == 0.0):
        return math.nan, math.nan
    s, segments = _stop_segments(v, a, amax, jmax)
    x, vc, ac = 0.0, s * v, s * a
    lo = hi = 0.0
    if vc < 0.0 and ac > 0.0 and segments:
        t = -2.0 * vc / (ac + math.sqrt(max(0.0, ac * ac + 2.0 * jmax * vc)))
        lo = t * (vc + t * (0.5 * ac - t * jmax / 6.0))
    for dur, jk in segments:
        x += dur * (vc + dur * (0.5 * ac + dur * jk / 6.0))
        vc += dur * (ac + 0.5 * jk * dur)
        ac += jk * dur
    lo, hi = min(lo, x), max(hi, x)
    if s > 0.0:
        return p + lo, p + hi
    return p - hi, p - lo


def _stop_reach(vtol: float, atol: float, amax: float, jmax: float) -> float:
    """A bound on ``|position - p|`` along the stop from any ``(p, v, a)`` with
    ``|v| <= vtol`` and ``|a| <= atol`` (``atol`` >= ``amax`` by at most
    :data:`~elbowroom.control.stage_limits.LIMIT_RTOL`).

    In the braking frame the speed never exceeds ``vb = vtol + atol^2 / (2 jmax)`` (the
    velocity where the acceleration crosses 0). Where the acceleration first points
    away from the braking direction, it reaches 0 within ``atol / jmax`` (moving at most
    ``vb atol / jmax``, either way) at the velocity ``v_r <= vb``, and from there the
    stop is the one from rest acceleration, :func:`stopping_distance` ``(v_r) <=
    stopping_distance(vb)`` (increasing in the speed). Where it already brakes, the stop
    is the tail of the one from ``(v_r, 0)`` (same peak :math:`a_p`), shorter still.
    The sum of both terms therefore bounds the excursion.
    """
    vb = vtol + atol * atol / (2.0 * jmax)
    return _stopping_distance(vb, amax, jmax) + vb * atol / jmax
