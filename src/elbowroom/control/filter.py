r"""Critically damped second-order digital filter for the arm angle (paper section 2).

Size: about 580 lines, half of it the derivation and numerics of the ZOH
coefficients (series for small m) and their tests' references in the docstrings.

The computed arm angle :math:`\alpha_c` (rad) jumps whenever an obstacle enters or
leaves the safety volume; the inverse kinematics is fed the filtered angle
:math:`\alpha_f` instead, the output of the critically damped low-pass (Eq. 1)

.. math::

    G(s) = \frac{p^2}{(s + p)^2},

with pole :math:`p` (1/s, time constant :math:`1/p`) and static gain 1. With sample
time :math:`T` (s) and :math:`m = pT`, its zero-order-hold (ZOH) equivalent (Eq. 2) is

.. math::

    G(z) = (1 - z^{-1})\,\mathcal{Z}\!\left\{\frac{G(s)}{s}\right\}
         = \frac{h_1 z^{-1} + h_2 z^{-2}}{1 - b_1 z^{-1} - b_2 z^{-2}},

    h_1 = 1 - e^{-m}(1 + m),\quad h_2 = e^{-m}(m - 1 + e^{-m}),\quad
    b_1 = 2 e^{-m},\quad b_2 = -e^{-2m},

run as the difference equation (Eq. 3)

.. math::

    \alpha_f(n) = h_1 \alpha_c(n-1) + h_2 \alpha_c(n-2)
                + b_1 \alpha_f(n-1) + b_2 \alpha_f(n-2).

Properties used by the code and checked by the tests:

* **Exact sampling of the continuous response.** The ZOH equivalent is step
  invariant: for a unit step at :math:`n = 0` from rest,
  :math:`\alpha_f(n) = 1 - e^{-mn}(1 + mn)`, the continuous step response at
  :math:`t = nT`.
* **One-sample delay.** :math:`G(z)` has no :math:`z^0` term in its numerator:
  :math:`\alpha_f(n)` depends on inputs up to :math:`n - 1` only, so the input given
  at sample :math:`n` first shows in the output of sample :math:`n + 1`. This is
  not an extra lag: it is what the continuous system does to a held input.
* **Unit DC gain**, :math:`h_1 + h_2 = (1 - e^{-m})^2 = 1 - b_1 - b_2`.
* **Stability** for every :math:`p, T > 0`: a double pole at
  :math:`z = e^{-m} \in (0, 1)`.
* **No overshoot.** The impulse response :math:`g(n) = s(n) - s(n-1)` of the
  step response :math:`s(t) = 1 - e^{-pt}(1 + pt)` is non-negative
  (:math:`\dot s = p^2 t e^{-pt} \ge 0`) and sums to 1, so from a steady state
  at :math:`v` the output
  :math:`\alpha_f(n) = (1 - s(n))\,v + \sum_k g(k)\,\alpha_c(n - k)` is a convex
  combination of :math:`v` and past inputs: it never leaves their range. (This
  does not hold for arbitrary initial conditions set with
  :meth:`CriticallyDampedFilter.reset`, e.g. outputs that are still rising.)

Differences to the paper
------------------------
* Eq. 2 writes :math:`\alpha_f(s)/\alpha_c(s)` on its left side; it means the
  z-domain ratio :math:`\alpha_f(z)/\alpha_c(z)` (erratum).
* :math:`h_1` and :math:`h_2` are computed without the cancellation of the
  printed formulas for small :math:`m` (at :math:`m = 10^{-6}` the printed
  :math:`1 - e^{-m}(1 + m)` loses 6 of 16 digits); see :func:`zoh_coefficients`.
* Eq. 3 is not evaluated as printed. Its denominator
  :math:`1 - b_1 z^{-1} - b_2 z^{-2} \approx (1 - z^{-1})^2` makes it sensitive to
  rounding as :math:`\varepsilon/m^2` (at 1 kHz and :math:`p = 0.2` 1/s,
  :math:`m = 2\cdot10^{-4}`: the DC gain of the rounded coefficients is off by
  ~1e-8). :meth:`CriticallyDampedFilter.step` and
  :meth:`~CriticallyDampedFilter.apply` run the same :math:`G(z)` as the cascade
  of its two first-order sections,

  .. math::

      w(n) = w(n-1) + c_1\,(x(n-1) - w(n-1)),\qquad
      y(n) = y(n-1) + g_1\,(w(n) - y(n-1)) + g_2\,(w(n-1) - y(n-1)),

  :math:`a = e^{-m}`, :math:`c_1 = 1 - a`, :math:`g_1 = h_1/(1 - a)`,
  :math:`g_2 = c_1 - g_1`, i.e.
  :math:`G(z) = \frac{c_1 z^{-1}}{1 - a z^{-1}}\cdot\frac{g_1 + g_2 z^{-1}}{1 - a z^{-1}}`.
  Each section has DC gain exactly 1 in its rounded coefficients, so a steady
  state stays exactly put, and rounding grows as :math:`\varepsilon/m`. The
  internal :math:`w(-1)` follows from the paper's initial conditions
  (:meth:`~CriticallyDampedFilter.reset`); :attr:`~CriticallyDampedFilter.state`
  still reports Eq. 3's :math:`(x(n-1), x(n-2), y(n-1), y(n-2))`.
* The paper leaves the initial conditions at :math:`n = -2, -1` open; the default
  here is the steady state at ``initial`` (0 rad unless given).

References
----------
.. [1] Simas, H.; Di Gregorio, R. Collision Avoidance for Redundant 7-DOF Robots
   Using a Critically Damped Dynamic Approach. Robotics 2022, 11, 93, section 2,
   Eq. 1-3. doi:10.3390/robotics11050093
"""

from __future__ import annotations

import math
import operator
from typing import NamedTuple

import numpy as np

from .._checks import as_float_array, finite_scalar, positive_scalar
from ..errors import InputError

__all__ = [
    "CriticallyDampedFilter",
    "FilterState",
    "settling_time",
    "step_response",
    "zoh_coefficients",
]

# Below this m = pT, h1 and h2 are summed from their Taylor series (no cancellation);
# at and above it the printed formulas lose at most ~2 bits (e^-m (1 + m) <= 2/e).
SERIES_MAX_M = 1.0
# Series terms k = 2 .. SERIES_TERMS + 1: for m < 1 the first omitted term
# m^(k)/k! relative to the sum (>= m^2/3) is below 1e-18, under double rounding.
SERIES_TERMS = 20
#: Smallest m = pT of a :class:`CriticallyDampedFilter`. Its cascade uses a = e^-m and
#: 1 - a, which loses relative accuracy as eps/m (2e-7 here) and is exactly 0 below
#: m ~ 1.1e-16 (a rounds to 1: division by zero, no representable pole); at m = 1e-9 the
#: filter settles in ~6e9 samples (70 days of a 1 kHz loop), beyond any real use.
MIN_M = 1e-9


def _check_m(pole: float, dt: float) -> float:
    """m = pole * dt, finite and >= MIN_M, else an InputError naming both."""
    m = pole * dt
    if not math.isfinite(m):
        raise InputError(f"pole, dt: m = pole * dt overflows ({pole!r} * {dt!r})")
    if m < MIN_M:
        raise InputError(
            f"pole, dt: m = pole * dt = {m:.3g} is below {MIN_M:g} (filter.MIN_M: the filter"
            " would never settle and e^-m rounds to 1); raise the pole or the sample time"
        )
    return m


def _positive_array(value: object, name: str) -> np.ndarray:
    """Finite float64 array of values > 0 (any shape)."""
    arr = as_float_array(value, name, ())
    if np.any(arr <= 0.0):
        bad = arr[arr <= 0.0].ravel()[0]
        raise InputError(f"{name}: must be > 0, got {bad}")
    return arr


def _series_tails(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r"""Return :math:`e^m - 1 - m` and :math:`e^{-m} - 1 + m`, as :math:`\sum_{k\ge2}(\pm m)^k/k!`.

    Truncated after ``SERIES_TERMS`` terms; meant for ``m < SERIES_MAX_M``.
    """
    term = m * m / 2.0
    plus = term.copy()
    minus = term.copy()
    sign = 1.0
    for k in range(3, SERIES_TERMS + 2):
        term = term * m / k
        sign = -sign
        plus = plus + term
        minus = minus + sign * term
    return plus, minus


def _zoh_parts(m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Return :math:`e^{-m}`, :math:`h_1` and :math:`k = m - 1 + e^{-m}`.

    :math:`h_2 = e^{-m} k`; all to full relative accuracy for any :math:`m > 0`.
    """
    e = np.exp(-m)
    small = m < SERIES_MAX_M
    plus, minus = _series_tails(np.where(small, m, 0.0))
    h1 = np.where(small, e * plus, 1.0 - e * (1.0 + m))
    k = np.where(small, minus, m - 1.0 + e)
    return e, h1, k


def zoh_coefficients(pole: object, dt: object) -> tuple[np.ndarray, ...]:
    r"""Coefficients of Eq. 2-3, the ZOH discretization of :math:`p^2/(s+p)^2`.

    With :math:`m = pT`, :math:`h_1 = 1 - e^{-m}(1+m) = e^{-m}(e^m - 1 - m)` and
    :math:`h_2 = e^{-m}(m - 1 + e^{-m})`; for :math:`m <` ``SERIES_MAX_M`` the
    brackets are summed from their Taylor series
    :math:`\sum_{k \ge 2} (\pm m)^k / k!`, so both keep full relative accuracy
    down to tiny :math:`m` (they are :math:`\approx m^2/2`).

    Parameters
    ----------
    pole : float or array_like, shape (...)
        Pole :math:`p` of :math:`G(s)`, 1/s, finite and > 0.
    dt : float or array_like, shape (...)
        Sample time :math:`T`, s, finite and > 0. Broadcast against ``pole``.

    Returns
    -------
    h1, h2, b1, b2 : float64 or array, broadcast shape of ``pole`` and ``dt``
        Numpy scalars for scalar inputs.

    Raises
    ------
    InputError
        If ``pole`` or ``dt`` is not a finite number > 0 (the message names it).

    Examples
    --------
    >>> h1, h2, b1, b2 = zoh_coefficients(0.2, 0.06)   # the paper's m = 0.012
    >>> round(float(h1 + h2 + b1 + b2), 12)
    1.0
    """
    p, t = _positive_array(pole, "pole"), _positive_array(dt, "dt")
    with np.errstate(over="ignore"):
        m = p * t
    if not np.all(np.isfinite(m)):
        raise InputError("pole, dt: m = pole * dt overflows")
    e, h1, k = _zoh_parts(m)
    return h1[()], (e * k)[()], (2.0 * e)[()], (-(e * e))[()]


def step_response(pole: object, dt: object, n: int) -> np.ndarray:
    r"""Filter output at samples ``0 .. n-1`` for a unit step at :math:`n = 0` from rest.

    Runs Eq. 3 (via :func:`scipy.signal.lfilter`) with all initial conditions 0 and
    :math:`\alpha_c(n) = 1` for :math:`n \ge 0`. By step invariance of the ZOH this
    equals :math:`1 - e^{-pt}(1 + pt)` at :math:`t = nT` (in particular
    ``y[0] == 0``, the one-sample delay).

    Parameters
    ----------
    pole : float
        Pole, 1/s, > 0.
    dt : float
        Sample time, s, > 0.
    n : int
        Number of samples, >= 0.

    Returns
    -------
    array, shape (n,)
        Dimensionless step response.
    """
    f = CriticallyDampedFilter(pole, dt, 0.0)
    return f.step_response(n)


def settling_time(pole: object, tolerance: float = 0.02) -> float:
    r"""Time after which the continuous step response stays within ``tolerance`` of 1.

    Solves :math:`e^{-\tau}(1 + \tau) = \varepsilon` for :math:`\tau = pt > 0`:
    :math:`\tau = -1 - W_{-1}(-\varepsilon/e)` (Lambert W, lower branch); the response
    is monotone, so it stays within the band afterwards. For 2 %, :math:`\tau \approx
    5.83`, i.e. 29 s at the paper's :math:`p = 0.2` 1/s.

    Parameters
    ----------
    pole : float
        Pole, 1/s, > 0.
    tolerance : float
        Band half-width :math:`\varepsilon`, in (0, 1).

    Returns
    -------
    float
        Settling time, s.
    """
    from scipy.special import lambertw

    p = positive_scalar(pole, "pole")
    eps = positive_scalar(tolerance, "tolerance")
    if eps >= 1.0:
        raise InputError(f"tolerance: must be < 1, got {eps}")
    tau = -1.0 - float(lambertw(-eps / math.e, k=-1).real)
    return tau / p


class FilterState(NamedTuple):
    """The filter's state: last two inputs ``x1 = x(n-1)``, ``x2 = x(n-2)`` and
    outputs ``y1 = y(n-1)``, ``y2 = y(n-2)``, rad (a tuple: ``state[2] == state.y1``)."""

    x1: float
    x2: float
    y1: float
    y2: float


def _pair(value: object, name: str) -> tuple[float, float]:
    if type(value) is tuple and len(value) == 2:  # two finite floats: as they are
        a, b = value
        if type(a) is float and type(b) is float and a - a == 0.0 and b - b == 0.0:
            return a, b
    arr = as_float_array(value, name, (2,))
    if arr.ndim != 1:
        raise InputError(f"{name}: expected shape (2,) = (n-1, n-2), got {arr.shape}")
    return float(arr[0]), float(arr[1])


class CriticallyDampedFilter:
    r"""Critically damped filter :math:`p^2/(s+p)^2`, ZOH-discretized, with explicit state.

    Realizes Eq. 3,
    :math:`y(n) = h_1 x(n-1) + h_2 x(n-2) + b_1 y(n-1) + b_2 y(n-2)`, with
    :math:`x = \alpha_c` (computed arm angle, rad) and :math:`y = \alpha_f` (filtered
    arm angle, rad), in the better-conditioned cascade form given in the module
    docstring (same transfer function, same initial conditions). See there for the
    equations, the one-sample delay and the differences to the paper.

    Parameters
    ----------
    pole : float
        Pole :math:`p`, 1/s, finite and > 0 (the paper uses 0.2).
    dt : float
        Sample time :math:`T`, s, finite and > 0 (the paper uses 0.06).
    initial : float
        Steady state the filter starts in: :math:`x(-1) = x(-2) = y(-1) = y(-2)`
        = ``initial`` (rad).

    Raises
    ------
    InputError
        If ``pole`` or ``dt`` is not a finite number > 0, ``pole * dt`` is below
        :data:`MIN_M` or overflows, or ``initial`` is not finite.

    Examples
    --------
    >>> f = CriticallyDampedFilter(pole=0.2, dt=0.06)
    >>> [round(f.step(1.0), 6) for _ in range(3)]   # y(0) = 0: one-sample delay
    [0.0, 7.1e-05, 0.000283]
    >>> f.state == (1.0, 1.0, f.state[2], f.state[3])
    True
    """

    __slots__ = (
        "_a",
        "_b1",
        "_b2",
        "_c1",
        "_dt",
        "_g1",
        "_g2",
        "_h1",
        "_h2",
        "_pole",
        "_q",
        "_w1",
        "_x1",
        "_x2",
        "_y1",
        "_y2",
    )

    def __init__(self, pole: float, dt: float, initial: float = 0.0) -> None:
        self._pole = positive_scalar(pole, "pole")
        self._dt = positive_scalar(dt, "dt")
        m = _check_m(self._pole, self._dt)
        e, h1, k = (float(v) for v in _zoh_parts(np.asarray(m)))
        self._h1, self._h2, self._b1, self._b2 = h1, e * k, 2.0 * e, -(e * e)
        # Cascade form (module docstring): a = e^-m, c1 = 1 - a, g1 + g2 = c1, so both
        # sections have DC gain exactly 1 in the float coefficients (1 - a and c1 - g1
        # are exact by Sterbenz' lemma: a >= 1/2 or c1 > 1/2, and g1/c1 = h1/(h1 + h2)
        # is in [1/2, 1]). q = h2/(a (1 - a)) = k/(1 - a) stays finite when a
        # underflows to 0 (m > 745), where the cascade becomes y(n) = x(n-1).
        self._a = e
        self._c1 = 1.0 - e
        self._g1 = h1 / self._c1
        self._g2 = self._c1 - self._g1
        self._q = k / self._c1
        self._x1 = self._x2 = self._y1 = self._y2 = self._w1 = 0.0
        self.reset(initial)

    def __repr__(self) -> str:
        return (
            f"CriticallyDampedFilter(pole={self._pole!r}, dt={self._dt!r}) "
            f"with state (x1, x2, y1, y2) = {self.state!r}"
        )

    # -- parameters ---------------------------------------------------------------
    @property
    def pole(self) -> float:
        """Pole :math:`p`, 1/s."""
        return self._pole

    @property
    def dt(self) -> float:
        """Sample time :math:`T`, s."""
        return self._dt

    @property
    def m(self) -> float:
        """Dimensionless :math:`m = pT`."""
        return self._pole * self._dt

    @property
    def time_constant(self) -> float:
        """Time constant :math:`1/p`, s."""
        return 1.0 / self._pole

    @property
    def coefficients(self) -> tuple[float, float, float, float]:
        """``(h1, h2, b1, b2)`` of Eq. 2-3, see :func:`zoh_coefficients`."""
        return self._h1, self._h2, self._b1, self._b2

    def settling_time(self, tolerance: float = 0.02) -> float:
        """Settling time to within ``tolerance`` of a step, s; see :func:`settling_time`."""
        return settling_time(self._pole, tolerance)

    # -- state --------------------------------------------------------------------
    @property
    def state(self) -> FilterState:
        """(x(n-1), x(n-2), y(n-1), y(n-2)): last two inputs and outputs, rad.

        Restore it with :meth:`load`.
        """
        return FilterState(self._x1, self._x2, self._y1, self._y2)

    def load(self, state: tuple[float, float, float, float]) -> None:
        """Restore a :attr:`state` (of this or another filter)."""
        self.reset(inputs=(state[0], state[1]), outputs=(state[2], state[3]))

    def replace_output(self, y: float) -> None:
        """The last output was not commanded: ``y`` was (after a clamp or a limit).

        The next steps continue from ``y``; the inputs and the earlier output stay.
        """
        self.reset(inputs=(self._x1, self._x2), outputs=(y, self._y2))

    def override(self, x: float, y: float) -> None:
        """Record a step the filter did not compute: input ``x``, commanded output ``y``.

        Equivalent to :meth:`step` with input ``x`` followed by
        :meth:`replace_output` ``(y)``, without computing the filter's own output.
        """
        self.reset(inputs=(x, self._x1), outputs=(y, self._y1))

    def rest_at(self, y: float, x: float | None = None) -> None:
        """Restart from rest at output ``y``, its inputs held at ``x`` (default ``y``)."""
        x = y if x is None else x
        self.reset(inputs=(x, x), outputs=(y, y))

    def reset(
        self,
        value: float = 0.0,
        *,
        inputs: tuple[float, float] | None = None,
        outputs: tuple[float, float] | None = None,
    ) -> None:
        """Set the initial conditions for :math:`n = -1, -2`.

        Parameters
        ----------
        value : float
            Steady-state value, rad, used for whichever of ``inputs`` / ``outputs``
            is not given.
        inputs : (float, float), optional
            ``(x(-1), x(-2))``, rad. Default ``(value, value)``.
        outputs : (float, float), optional
            ``(y(-1), y(-2))``, rad. Default ``(value, value)``.

        Notes
        -----
        Only states the filter can reach by itself (e.g. a steady state) carry the
        no-overshoot guarantee; outputs that are still moving, e.g.
        ``outputs=(1, 0)`` with ``inputs=(1, 1)``, overshoot.

        The cascade's internal :math:`w(-1)` solves
        :math:`y(-1) = a y(-2) + g_1 w(-1) + g_2 w(-2)`,
        :math:`w(-1) = a w(-2) + c_1 x(-2)`:
        :math:`w(-1) = (y(-1) - a y(-2) + q c_1 x(-2)) / (g_1 + q)` with
        :math:`q = g_2/a = (m - 1 + e^{-m})/(1 - e^{-m})`, evaluated relative to
        :math:`y(-1)` so that a steady state gives exactly :math:`w(-1) = y(-1)`.
        """
        v = finite_scalar(value, "value")
        x1, x2 = (v, v) if inputs is None else _pair(inputs, "inputs")
        y1, y2 = (v, v) if outputs is None else _pair(outputs, "outputs")
        q = self._q
        w1 = y1 + (q * self._c1 * (x2 - y1) - self._a * (y2 - y1)) / (self._g1 + q)
        self._x1, self._x2, self._y1, self._y2, self._w1 = x1, x2, y1, y2, w1

    # -- running ------------------------------------------------------------------
    def step(self, x: float) -> float:
        r"""Advance one sample: return :math:`y(n)`, then store ``x`` as :math:`x(n)`.

        :math:`y(n)` depends on :math:`x(n-1), x(n-2)` only; ``x`` affects the
        output of the *next* call (one-sample delay). Plain-float arithmetic, no
        numpy, for real-time loops.

        Parameters
        ----------
        x : float
            Input :math:`x(n) = \alpha_c(n)`, rad, finite.

        Returns
        -------
        float
            Output :math:`y(n) = \alpha_f(n)`, rad.
        """
        try:
            x = float(x)
        except (TypeError, ValueError) as exc:
            raise InputError(f"x: expected a number, got {x!r}") from exc
        if not math.isfinite(x):
            raise InputError(f"x: must be finite, got {x}")
        # Eq. 3 as a cascade of two first-order sections (module docstring).
        y1 = self._y1
        w1 = self._w1
        w = w1 + self._c1 * (self._x1 - w1)
        y = y1 + (self._g1 * (w - y1) + self._g2 * (w1 - y1))
        self._w1 = w
        self._x2 = self._x1
        self._x1 = x
        self._y2 = y1
        self._y1 = y
        return y

    def apply(self, x: object, axis: int = -1) -> np.ndarray:
        r"""Run the filter over sequences from the current state, **without** changing it.

        Every sequence along ``axis`` starts from :attr:`state`, as if
        :meth:`step` were called on its samples in order; the filter's own state is
        left as it was (call :meth:`reset` with the last values to continue, or use
        :meth:`step`).

        Runs :func:`scipy.signal.lfilter` on the two first-order sections of the
        cascade form (module docstring),
        :math:`\frac{c_1 z^{-1}}{1 - a z^{-1}}` then
        :math:`\frac{g_1 + g_2 z^{-1}}{1 - a z^{-1}}`, each with the
        direct-form-II-transposed initial state (what :func:`scipy.signal.lfiltic`
        gives) built from the stored past :math:`x(-1), w(-1), y(-1)`, on signals
        offset by :math:`y(-1)` (exact for unit DC gain). Deviation: a single
        ``lfilter`` with ``b = [0, h1, h2]``, ``a = [1, -b1, -b2]`` is the same
        system but rounds as :math:`\varepsilon/m^2` (2e-10 from the exact output
        at :math:`m = 10^{-4}` over 30000 samples, against 7e-15 for the cascade).

        Parameters
        ----------
        x : array_like, shape (..., N)
            Input sequences :math:`\alpha_c`, rad, finite; time along ``axis``.
        axis : int
            Time axis of ``x``.

        Returns
        -------
        array, shape of ``x``
            Output sequences :math:`\alpha_f`, rad.
        """
        from scipy.signal import lfilter

        arr = as_float_array(x, "x", ())
        if arr.ndim == 0:
            raise InputError("x: expected an array with a time axis, got a scalar")
        try:
            ax = operator.index(axis)
        except TypeError as exc:
            raise InputError(f"axis: expected an int, got {axis!r}") from exc
        if not -arr.ndim <= ax < arr.ndim:
            raise InputError(f"axis: out of range for x of shape {arr.shape}, got {axis}")
        ax %= arr.ndim
        if arr.shape[ax] == 0:
            return arr.copy()
        # Offset everything by c = y(-1) (exact for unit DC gain): a steady state at c
        # becomes all zeros and stays exactly put.
        c = self._y1
        x1, w1 = self._x1 - c, self._w1 - c
        a, c1, g1, g2 = self._a, self._c1, self._g1, self._g2
        # Direct form II transposed states at n = 0 (what scipy.signal.lfiltic gives):
        # section 1, b = [0, c1], a = [1, -a]; section 2, b = [g1, g2], a = [1, -a].
        zshape = list(arr.shape)
        zshape[ax] = 1
        zi1 = np.full(zshape, c1 * x1 + a * w1)
        zi2 = np.full(zshape, g2 * w1)  # + a * y(-1), which is 0 after the offset
        w, _ = lfilter([0.0, c1], [1.0, -a], arr - c, axis=ax, zi=zi1)
        y, _ = lfilter([g1, g2], [1.0, -a], w, axis=ax, zi=zi2)
        return y + c

    def step_response(self, n: int) -> np.ndarray:
        """Unit-step response from rest at samples ``0 .. n-1`` (state not used nor changed).

        See :func:`step_response`.
        """
        try:
            count = int(n)
        except (TypeError, ValueError) as exc:
            raise InputError(f"n: expected an int, got {n!r}") from exc
        if count != n or count < 0:
            raise InputError(f"n: expected an int >= 0, got {n!r}")
        rest = CriticallyDampedFilter(self._pole, self._dt, 0.0)
        return rest.apply(np.ones(count))
