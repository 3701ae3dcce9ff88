r"""The exact method's foresight (with the hardware stage): predict the obstacles, and where
the planned step meets one, take the step of the jerk-limited candidate motion with the
fewest predicted negative margins (then the smallest summed depth of them, then the best
worst margin) inside the elbow's joint-limit arc (flag ``"foreseen"``).

:class:`Foresight` holds the predictor's state; an
:class:`~elbowroom.control.exact.ExactMethod` with ``plan_acceleration`` holds one and
asks it once per step (:meth:`Foresight.choose`, where the candidates and their score
are). Each obstacle coordinate is predicted by a linear (autoregressive) model fitted
to the last FORESEE_WINDOW frames (:func:`_ar_horizon`), with :math:`y_t` the frame
de-meaned over the window and one coefficient vector for every coordinate,

.. math::

    y_t = \sum_{i=1}^{p} c_i\, y_{t-i}, \qquad p = \mathrm{FORESEE\_ORDER},

fitted by least squares (:func:`_ar_fit_numpy`), each point at most FORESEE_MAX_SPEED
fast (:func:`_ar_predict_numpy`; both compiled in ``_kernels/fastgeom_numba``).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .._kernels import fastgeom as _fastgeom
from ..kinematics import closed_form as _k
from .accel_plan import ACCEL_PLAN_FRACTION, _bound, _brake_step

__all__ = ["Foresight", "warm_foresight"]

#: With the hardware stage: the exact method's foresight (:meth:`Foresight.choose`)
#: looks this many samples ahead, the obstacles extrapolated with their observed
#: velocity and acceleration (the last three frames). Measured, exact with preview and
#: the stage, scenarios 0-199 of the evaluation (seed 0), share of negative margins:
#: without the foresight 9.18 %, 5: 8.40 %, 8: 8.34 %, 12: 8.15 %, 16: 8.31 %, 20: 8.20 %
#: (candidates without jerk ramps and without the joint-limit check, which bought
#: clearance by steering into the stage's clipping at a joint limit: 898 samples at a
#: limit on scenarios 0-49 where the method without foresight had 168); as here, with
#: both: 8: 8.49 %, 12: 8.53 %, 16: 8.75 %, 20: 9.16 % (differences below ~0.3 pp are
#: noise). Scenarios 200-399: 13.09 % without, 12.47 % with it (without the stage
#: 11.09 %). The task's preview poses as the horizon's flanges instead of the current
#: one: 8.75 % on 0-199 (not kept). (These with the quadratic extrapolation and the
#: FORESEE_GAINS candidates alone; the predictor and the stop candidates below.)
FORESEE_STEPS = 12
#: The foresight's candidate motions: ramp the arm-angle acceleration to these shares of
#: the planned one (ACCEL_PLAN_FRACTION's) and hold it (the rate within its bound).
FORESEE_GAINS = (-1.0, -0.5, 0.0, 0.5, 1.0)
#: Share of the arm-angle jerk the joint jerk limits allow that a candidate's
#: acceleration may change by per sample: the acceleration guard's JERK_FRACTION
#: (control/accel_guard.py), so that a candidate is a stream the stage can follow.
FORESEE_JERK_FRACTION = 0.15
#: Further candidates: this many arm angles spread evenly over the part of the elbow's
#: joint-limit arc it could reach at its rate bound within the horizon, each approached
#: with the planned acceleration and braked to a stop there
#: (:func:`~elbowroom.control.accel_plan._brake_step`), kept TARGET_INSET inside the arc's
#: ends (not parked at a joint limit). Measured, exact with preview and the stage,
#: scenarios 0-99 (seed 0), share of negative margins with the quadratic extrapolation:
#: without them 9.41 %, 9: 9.05 %, 15 and a stop where it is: 9.32 % (noise ~0.3 pp
#: there).
FORESEE_TARGETS = 9
#: The foresight's obstacle predictor: an autoregressive model of this order, its
#: coefficients shared by every coordinate of every element (de-meaned over the window),
#: fitted by least squares to the last FORESEE_WINDOW frames (from FORESEE_MIN_FRAMES on;
#: before that, the quadratic extrapolation from the last three frames). A linear
#: predictor of this order follows the sums of a few oscillations that a person's
#: repeated motions are (a sinusoid is an AR(2) sequence exactly). Measured on the
#: evaluation's scenarios 0-19 (seed 0), mean error of the predicted end points 12
#: samples ahead: quadratic 229 mm, linear 182 mm, held 123 mm, AR(6) over 40 frames
#: 34 mm, AR(10)/60 22 mm. Share of negative margins, exact with preview and the stage,
#: scenarios 0-99: quadratic 9.05 %, AR(6)/40 8.96 %, AR(10)/60 8.80 %, AR(14)/80
#: 8.69 %; with the true future instead of any prediction 8.47 % (without the stage
#: 8.15 %). As here (benchmarks/hardware_avoider.py --price 200 [--offset 200]):
#: scenarios 0-199 8.01 % (without the stage 7.67 %, +0.33 points; the quadratic
#: extrapolation with the FORESEE_GAINS candidates alone 8.53 %), 200-399 11.71 %
#: (11.09 %, +0.62; before 12.47 %), 0-999 9.25 % (8.69 %, +0.56; before 9.85 %).
FORESEE_ORDER = 14
FORESEE_WINDOW = 80
FORESEE_MIN_FRAMES = 8
#: The fit uses at most this many of the elements' end points (spread over them; the
#: coefficients are shared, and the fit's cost grows with the points). Measured, exact
#: with preview and the stage, share of negative margins on scenarios 0-199 / 200-399:
#: 8 points 7.99 / 11.71 %, 4 points 8.01 / 11.71 % (samples at a joint limit 516 / 971
#: and 445 / 1149) at half the fit's cost with 4 segments.
FORESEE_FIT_POINTS = 4
#: Ridge of the predictor's normal equations, relative to their mean diagonal: keeps
#: them solvable where the window barely moves (a standing person), far below the
#: fit's own terms.
FORESEE_RIDGE = 1e-9
#: A window whose coordinates move less than this about their means (rms, m) stands
#: still: no fit (zero coefficients, the prediction holds the elements where they are),
#: rather than a fit to the rounding of their means.
FORESEE_STILL = 1e-9
#: A predicted point moves at most this fast from its last position (m/s): ISO 13855's
#: hand and arm approach speed (the scenarios' largest hand speed), so that a poor fit
#: never predicts a person faster than a person moves.
FORESEE_MAX_SPEED = 2.0


class Foresight:
    """The foresight of one :class:`~elbowroom.control.exact.ExactMethod` (module
    docstring): the predictor's window, the frame and the step it remembers.

    ``robot``, ``safety``, ``config``, ``dt`` are the method's; ``accel_robot`` and
    ``jerk_robot`` its robot with the acceleration (jerk) limits as speed limits and
    their scale (:func:`~elbowroom.control.accel_plan._limits_as_speed`; None without
    the plan, :meth:`choose` is then not called); ``inset`` (rad, TARGET_INSET) keeps
    the stop candidates' targets inside the joint-limit arc's ends.
    """

    def __init__(self, robot, safety, config, dt, accel_robot, jerk_robot, inset) -> None:
        self.robot, self.safety, self.config, self.dt = robot, safety, config, dt
        self._accel_robot, self._jerk_robot, self._inset = accel_robot, jerk_robot, inset
        self.reset()

    def reset(self) -> None:
        """Forget the observed frames and steps (a new run)."""
        #: The obstacle frame of the step before the last and the filter's step before
        #: the last (the acceleration estimates of the obstacles and of the arm angle).
        self._prev2: np.ndarray | None = None
        self._last_step: float | None = None
        #: The predictor: the last FORESEE_WINDOW obstacle frames as rows
        #: (FORESEE_WINDOW, 6 K), the newest last, and how many of them are filled.
        self._frames: np.ndarray | None = None
        self._n_frames = 0

    def copy_from(self, other: Foresight) -> None:
        """Take over ``other``'s state (the foresight of the method this one's replaces;
        the window is copied, it changes in place)."""
        self._prev2 = other._prev2
        self._last_step = other._last_step
        self._frames = None if other._frames is None else other._frames.copy()
        self._n_frames = other._n_frames

    def choose(self, ctx, prev, alpha_prev, alpha_prev2, step, lim, within) -> float:
        r"""The first step of the arm-angle motion with the fewest predicted negative
        margins over the next FORESEE_STEPS samples (``plan_acceleration`` only).

        The obstacle elements are predicted from past observations only (causal): from
        FORESEE_MIN_FRAMES frames on by the AR(FORESEE_ORDER) model fitted to the last
        FORESEE_WINDOW frames (:func:`_ar_horizon`: coefficients shared by every
        coordinate, each point at most FORESEE_MAX_SPEED from its last position), before
        that (or where that prediction is not finite) extrapolated from the last three
        frames (:math:`p_h = p + h\,\Delta p + \tfrac12 h^2 \Delta^2 p` at sample
        :math:`h` ahead). The planned ``step`` held for the horizon is kept if none of its
        predicted margins is negative. Otherwise candidate motions are scored: the
        arm-angle acceleration ramps from the last one to each of FORESEE_GAINS times the
        planned acceleration by at most FORESEE_JERK_FRACTION of the jerk the joints allow
        per sample, the step within ``lim``; or, for FORESEE_TARGETS arm angles spread
        over the part of ``within`` reachable at ``lim`` in the horizon (``inset``,
        TARGET_INSET, inside its ends), the step that brakes to a stop there with the
        planned acceleration (:func:`~elbowroom.control.accel_plan._brake_step`), under the
        same acceleration and jerk bounds. A candidate that leaves ``within`` (the
        joint-limit arc the elbow is in, unwrapped bounds) or an unreachable arm angle
        is out. The key is (negative samples, their summed depth, -worst margin), at the
        current target pose; ties keep ``step`` (and, among the candidates, the earlier
        one).

        Parameters
        ----------
        ctx : StepContext
        prev : array, shape (K, 2, 3), or None
            The obstacle frame of the last step (the velocity estimate).
        alpha_prev, alpha_prev2 : float
            The filter's last two arm angles, rad.
        step : float
            The planned step (:meth:`ExactMethod._plan_step
            <elbowroom.control.exact.ExactMethod._plan_step>`), rad.
        lim : float
            The rate-limited step bound, rad.
        within : (float, float)
            Unwrapped bounds of the joint-limit arc, rad (+-inf: none).

        Returns
        -------
        float
            The step, rad.
        """
        segs, prev2 = ctx.segments, self._prev2
        self._prev2 = prev
        prev_step = alpha_prev - alpha_prev2
        last_step, self._last_step = self._last_step, prev_step
        fast = _fastgeom.get_backend("auto")
        frames = self._remember_frame(segs)
        if prev is None or prev.shape != segs.shape or not segs.size:
            return step
        horizon = None
        if frames is not None:
            horizon = _ar_horizon(frames, fast.name == "numba", self.dt, segs.shape)
        if horizon is None:
            vel = segs - prev
            if prev2 is not None and prev2.shape == segs.shape:
                accel = segs - 2.0 * prev + prev2
            else:
                accel = np.zeros_like(segs)
            hs = np.arange(1, FORESEE_STEPS + 1, dtype=float)[:, None, None, None]
            horizon = segs + vel * hs + accel * (0.5 * hs * hs)  # (H, K, 2, 3)
        geom, sv, cfg, flange = self.robot.geometry, self.safety, self.config, ctx.flange
        radius = ctx.radius
        lo_j, hi_j = within
        if fast.name == "numba":  # the same loop compiled (fastgeom_numba.foresee_scores)
            kern = _foresee_kernel()
            rows = np.ascontiguousarray(flange, dtype=np.float64)
            rad = np.zeros(segs.shape[0]) if radius is None else np.asarray(radius, float)
            hz = np.ascontiguousarray(horizon)

            def scores(cands, best=(FORESEE_STEPS + 1, math.inf, math.inf)):
                # ``best``: the key to beat; rows that cannot beat it stop early (their
                # key is then (H + 1, inf, inf): the same choice as the full scores).
                neg, deep, key = kern(geom, rows, int(cfg), float(alpha_prev),
                                      np.asarray(cands), hz, rad, float(sv.r_min),
                                      float(sv.r_max), float(lo_j), float(hi_j),
                                      int(best[0]), float(best[1]), float(best[2]))  # fmt: skip
                return list(zip(neg.tolist(), deep.tolist(), key.tolist(), strict=True))
        else:
            scores = None

        # The key (count, summed depth of the negative margins, -worst margin): the
        # depth before the worst margin. Measured, exact with preview and the stage
        # (benchmarks/hardware_avoider.py --price), share of negative margins with
        # (count, -worst) / (count, depth) / this key: scenarios 0-199 8.01 / 7.82 /
        # 7.91 %, 200-399 11.71 / 11.64 / 11.47 %, 0-999 9.25 / 9.14 / 9.15 % (without
        # the stage 7.67, 11.09, 8.69 %); samples at a joint limit 445 / 520 / 533,
        # 1149 / 840 / 1292, 3145 / 3245 / 3802. (count, depth) alone takes the first
        # candidate that is predicted clear, however close it passes: on the obstacle
        # accelerating head-on (tests/test_hardware_avoider.py) it let the margin fall to
        # -161 mm (-173 mm without any foresight). Also on 0-199: the depth below 10 or
        # 20 mm instead of 0 7.95 / 7.98 %, negatives counted 0.9^h at sample h 7.93 %;
        # a count of margins below 10, 20 or 40 mm (worst-margin tie break) 7.97, 7.88,
        # 7.97 % with 564, 765, 1127 samples at a joint limit (noise ~0.1-0.15 pp per 200
        # scenarios, paired; 0.06 pp on 0-999).
        def score(steps):
            a, neg, depth, worst = alpha_prev, 0, 0.0, math.inf
            for s, obst in zip(steps, horizon, strict=True):
                a += s
                if not lo_j <= a <= hi_j:
                    return (FORESEE_STEPS + 1, math.inf, math.inf)
                q, st = fast.ik(geom, flange, a, cfg)
                if st == _k.IKStatus.UNREACHABLE:
                    return (FORESEE_STEPS + 1, math.inf, math.inf)
                m, _ = fast.margins(geom, q, obst, sv.r_min, sv.r_max, radius)
                if m < 0.0:
                    neg += 1
                    depth -= m
                worst = min(worst, m)
            return (neg, depth, -worst)

        def ramp(target):
            s, a, out = prev_step, a0, []
            for _ in range(FORESEE_STEPS):
                a = min(max(target, a - dj), a + dj)
                s = min(max(s + a, -lim), lim)
                out.append(s)
            return out

        def stop_at(x):
            p, s, a, out = alpha_prev, prev_step, a0, []
            for _ in range(FORESEE_STEPS):
                d = x - p
                want = math.copysign(min(lim, _brake_step(abs(d), dv)), d)
                a = min(max(min(max(want - s, -dv), dv), a - dj), a + dj)
                s = min(max(s + a, -lim), lim)
                p += s
                out.append(s)
            return out

        nominal = [step] * FORESEE_STEPS
        best, best_key = step, (score(nominal) if scores is None else scores([nominal])[0])
        if best_key[0] == 0:
            return step
        # The candidates' bounds, only where the plan is predicted to meet an obstacle
        # (where a bound is not finite and positive no candidate is tried).
        pose = ctx.pose
        acc = _bound(self._accel_robot, pose, alpha_prev, self.config)
        jerk = _bound(self._jerk_robot, pose, alpha_prev, self.config)
        if not (math.isfinite(acc) and acc > 0.0 and math.isfinite(jerk) and jerk > 0.0):
            return step
        dt = self.dt
        dv = ACCEL_PLAN_FRACTION * acc * dt * dt
        dj = FORESEE_JERK_FRACTION * jerk * dt * dt * dt
        a0 = 0.0 if last_step is None else prev_step - last_step
        cands = [ramp(c * dv) for c in FORESEE_GAINS]
        reach = FORESEE_STEPS * lim
        t_lo = max(alpha_prev - reach, lo_j + self._inset)
        t_hi = min(alpha_prev + reach, hi_j - self._inset)
        if t_lo <= t_hi:
            targets = np.linspace(t_lo, t_hi, FORESEE_TARGETS)
            if scores is None:
                cands += [stop_at(x) for x in targets.tolist()]
            else:  # the same loop compiled (fastgeom_numba.foresee_stops)
                stops = _predict_kernels()[2](float(alpha_prev), float(prev_step), float(a0),
                                              targets, float(lim), float(dv), float(dj),
                                              FORESEE_STEPS)  # fmt: skip
                cands += stops.tolist()
        keys = [score(c) for c in cands] if scores is None else scores(cands, best_key)
        for steps, key in zip(cands, keys, strict=True):
            if key < best_key:
                best, best_key = steps[0], key
        return best

    def _remember_frame(self, segs):
        """Append the obstacle frame ``segs`` (K, 2, 3) to the predictor's window (a new
        element count starts it again); the filled rows (n, 6 K), oldest first, once
        there are FORESEE_MIN_FRAMES of them, else None."""
        width = segs.size
        buf = self._frames
        if buf is None or buf.shape[1] != width or not width:
            buf = self._frames = np.empty((FORESEE_WINDOW, width))
            self._n_frames = 0
        if not width:
            return None
        buf[:-1] = buf[1:]
        buf[-1] = segs.reshape(-1)
        self._n_frames = n = min(self._n_frames + 1, FORESEE_WINDOW)
        return buf[FORESEE_WINDOW - n :] if n >= FORESEE_MIN_FRAMES else None


def _ar_fit_numpy(frames, order, ridge, still):
    """Reference of :func:`elbowroom._kernels.fastgeom_numba.foresee_fit`: the AR
    coefficients (order,) shared by the de-meaned coordinates of ``frames`` (n, N)."""
    y = frames - frames.mean(axis=0)
    n = y.shape[0]
    lags = np.stack([y[order - 1 - i : n - 1 - i] for i in range(order)])  # (p, n-p, N)
    a = lags.reshape(order, -1)
    g = a @ a.T
    diag = float(np.trace(g))
    if not diag > a.size * still * still:
        return np.zeros(order)
    g[np.diag_indices(order)] += ridge * diag / order
    try:
        low = np.linalg.cholesky(g)
    except np.linalg.LinAlgError:
        return np.zeros(order)
    z = np.linalg.solve(low, a @ y[order:].reshape(-1))
    return np.linalg.solve(low.T, z)


def _ar_predict_numpy(frames, coef, n_ahead, max_step):
    """Reference of :func:`elbowroom._kernels.fastgeom_numba.foresee_predict`: the next
    ``n_ahead`` rows (n_ahead, N) of ``frames`` (n, N), each point within ``max_step`` * h
    of its last position."""
    mu = frames.mean(axis=0)
    p = coef.size
    buf = list(frames[-p:] - mu)
    out = np.empty((n_ahead, frames.shape[1]))
    for h in range(n_ahead):
        nxt = sum(c * buf[-1 - i] for i, c in enumerate(coef.tolist()))
        buf.append(nxt)
        out[h] = nxt + mu
    last = frames[-1].reshape(-1, 3)
    disp = out.reshape(n_ahead, -1, 3) - last
    norm = np.linalg.norm(disp, axis=2, keepdims=True)
    cap = max_step * np.arange(1, n_ahead + 1, dtype=float)[:, None, None]
    scale = np.where(norm > cap, cap / np.where(norm > cap, norm, 1.0), 1.0)
    return (last + disp * scale).reshape(n_ahead, -1)


def _ar_horizon(frames, compiled, dt, shape):
    """The foresight's predicted obstacle frames (FORESEE_STEPS, *shape) from the window
    ``frames`` (n, 6 K) (:data:`FORESEE_ORDER`), or None where the prediction is not
    finite. ``compiled``: the numba kernels, else their numpy references."""
    order = min(FORESEE_ORDER, frames.shape[0] - FORESEE_MIN_FRAMES // 2)
    step = FORESEE_MAX_SPEED * dt
    kern = _predict_kernels() if compiled else None
    # The coefficients are shared: a few points fit them (the kernel reads the columns
    # in place, the reference takes them as a copy).
    cols = _fit_columns(frames.shape[1] // 3)
    if kern is not None:
        coef = kern[0](frames, cols, order, FORESEE_RIDGE, FORESEE_STILL)
    else:
        coef = _ar_fit_numpy(frames[:, cols], order, FORESEE_RIDGE, FORESEE_STILL)
    if kern is not None:
        out = kern[1](frames, coef, FORESEE_STEPS, step)
    else:
        out = _ar_predict_numpy(frames, coef, FORESEE_STEPS, step)
    if not math.isfinite(float(out.sum())):  # (a sum is finite only if every term is)
        return None
    return out.reshape((FORESEE_STEPS, *shape))


@functools.cache
def _fit_columns(points: int) -> np.ndarray:
    """The coordinates (int64 array) of the end points that the predictor's fit uses:
    FORESEE_FIT_POINTS of them spread over ``points``, or all of them where there are
    no more."""
    if points <= FORESEE_FIT_POINTS:
        return np.arange(3 * points, dtype=np.int64)
    pick = np.linspace(0, points - 1, FORESEE_FIT_POINTS).round().astype(np.int64)
    return (3 * pick[:, None] + np.arange(3)).ravel()


@functools.cache
def _predict_kernels():
    """The compiled predictor and stop candidates of :meth:`Foresight.choose` (numba
    backend only)."""
    from .._kernels import load

    mod = load("fastgeom_numba", "numba", "backend")
    return mod.foresee_fit, mod.foresee_predict, mod.foresee_stops


def warm_foresight() -> None:
    """Compile (or load) the foresight's predictor and stop candidates with the argument
    types :meth:`Foresight.choose` passes (numba backend only; a no-op otherwise).
    The warm-up's synthetic run changes its element count too often for the predictor's
    window to fill, so :func:`~elbowroom.control.warmup.warm_up` calls this."""
    if _fastgeom.get_backend("auto").name != "numba":
        return
    n = FORESEE_WINDOW
    t = np.arange(n, dtype=float)[:, None]
    # One segment (the fit takes every point) and four (the fit takes FORESEE_FIT_POINTS
    # of them).
    for k in (1, 4):
        frames = np.sin(0.1 * t + np.arange(6.0 * k)) * 0.2  # k segments moving: (n, 6 k)
        _ar_horizon(frames, True, 0.05, (k, 2, 3))
    targets = np.linspace(-0.1, 0.1, FORESEE_TARGETS)
    _predict_kernels()[2](0.0, 0.01, 0.0, targets, 0.02, 1e-3, 1e-4, FORESEE_STEPS)


@functools.cache
def _foresee_kernel():
    """The compiled scoring loop of :meth:`Foresight.choose` (numba backend only)."""
    from .._kernels import load

    return load("fastgeom_numba", "numba", "backend").foresee_scores
