r"""Feasible arm-angle sets: joint-limit arcs and certified clearance arcs combined.

Size: about 620 lines: :func:`feasible_set` and its result type with lazily
computed diagnostics, the exact method's target rule and its compiled helpers. The two factors are
computed in :mod:`~elbowroom.safety.joint_limits` (exact, closed form) and
:mod:`~elbowroom.safety.clearance` (certified to ``tol``); their public names are
re-exported here, where callers have always imported them.

For one flange pose and configuration the arm angle :math:`\alpha` is the only free
parameter. :func:`feasible_set` computes, as an :class:`~elbowroom.safety.arcs.ArcSet`,
the angles at which every joint is within its limits (exact) and every obstacle
element keeps the required margin against the paper's safety volume (certified to
``tol``), with per-element diagnostics.

Backends
--------
Every function that computes arcs takes ``backend``: ``"numpy"`` is the reference
code of this module; ``"numba"`` runs the same computation compiled
(:mod:`elbowroom._kernels.fastarcs`: joint-limit arcs, clearance
branch and bound, their intersections and the rate bound in one call each, ~50x
faster); ``"auto"`` (the default) is numba when it can be imported, else numpy.
``import elbowroom`` never imports numba: the first call with ``"auto"`` or
``"numba"`` does (and compiles or loads the kernels from numba's cache). Both give
the same arcs: the compiled branch and bound refines depth first by halving to the
reference's finest grid, labels the same leaves by the same midpoints and so
returns the same intervals up to the last-bit rounding of sin/cos
(``tests/test_fastarcs.py``).

Predicted positions
-------------------
``feasible_set(..., predicted=...)`` lets one element stand for its current position
:math:`A` and its predicted one :math:`B` (same radius). The margin of the union
:math:`A \cup B` is the smaller of the two margins (a distance to a union is the
minimum of the distances), so its indicator is :math:`\min(\Phi_A, \Phi_B)`
(:mod:`~elbowroom.safety.clearance`) and its feasible set is
:math:`\{\Phi_A \ge 0\} \cap \{\Phi_B \ge 0\}`. A lower bound of the minimum
over a cell is the minimum of the two lower bounds (:math:`\Phi_A - L_A h`,
:math:`\Phi_B - L_B h`, each with its own :math:`L = L_\phi \rho_{max}`), so
certifying the union cell by cell is conservative exactly where certifying each
position is: a cell is certified feasible when both positions are, infeasible when
either is. The compiled branch and bound (``_kernels.fastarcs._refine``) keeps the six
terms (three solids per position) in one mask and takes for each position the
decision that position's own refinement would take at that cell, so a finest leaf
is feasible iff it is for both: the intersection of the two certified sets, with the
same guarantee (every misclassified angle within ``tol / 2`` of a true boundary of
one of the two). It saves the refinement of one position's boundary wherever the
other is certified infeasible. ``tests/test_feasible.py`` checks the result against
the two positions passed separately and against dense sampling of the margin with
:class:`~elbowroom.safety.volume.SafetyVolume`.

References
----------
.. [1] Shimizu, M. et al. (2008). Analytical inverse kinematic computation for
   7-DOF redundant manipulators with joint limits. IEEE Trans. Robotics 24(5).
.. [2] Simas, H., Di Gregorio, R. (2022). Robotics 11(5), 93 (safety volume,
   section 4.2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._checks import finite_scalar, numeric_array, positive_scalar
from .._kernels import BACKENDS
from ..errors import InputError
from ..kinematics import closed_form as _k
from ._backend import _arcset, _kernels, _unreachable
from .arcs import ArcSet

# The two factors' public names are re-exported (callers import them from here), and
# so are the private ones the tests reach through this module, where they lived
# before the split (noqa: the unused ones are the re-exports).
from .clearance import (  # noqa: F401
    _DEN_TINY,
    _MAX_FAST_LEVELS,
    _N_COARSE,
    _SPLIT,
    CERT_SLACK,
    DEFAULT_TOL,
    _branch_and_bound,
    _Circle,
    _cone_phi_min,
    _elbow_circle,
    _element_arcs,
    _Elements,
    _elements,
    _fast_clearance,
    _fast_obstacles,
    _fast_prepare,
    _flange_circle,
    _l_phi,
    _levels,
    _lipschitz,
    _prepare_clearance,
    _quad_roots,
    _segment_phi,
    _split,
    _zero_radius,
    clearance_arcs,
    element_clearance_arcs,
)
from .geometry import as_radius
from .joint_limits import (  # noqa: F401
    JointSinusoids,
    _angle_band,
    _cos_band,
    _fast_joint_arcs,
    _joint_arcs,
    _joint_sinusoids,
    _superlevel,
    alpha_rate_bound,
    clearance_within_joint_limits,
    joint_limit_arcs,
    joint_limit_arcs_by_joint,
    joint_sinusoids,
)

__all__ = [
    "BACKENDS",
    "CERT_SLACK",
    "DEFAULT_TOL",
    "FeasibleResult",
    "JointSinusoids",
    "alpha_rate_bound",
    "best_margin_angle",
    "clearance_arcs",
    "clearance_within_joint_limits",
    "element_clearance_arcs",
    "exact_target",
    "feasible_set",
    "joint_limit_arcs",
    "joint_limit_arcs_by_joint",
    "joint_sinusoids",
]

#: Arm angles at which :class:`FeasibleResult` reports each element's best margin.
_N_REPORT = 128


class _Deferred:
    """A field value computed on first access (see :class:`_LazyField`)."""

    __slots__ = ("compute",)

    def __init__(self, compute) -> None:
        self.compute = compute


class _LazyField:
    """Data descriptor of a dataclass field whose value may be a :class:`_Deferred`.

    The informational fields of :class:`FeasibleResult` (best margins over a grid of
    arm angles, the offending element) cost more than the arcs of the compiled path;
    they are computed when first read and then stored. Assigning works as for a plain
    field (the frozen dataclass's ``__init__`` assigns through ``object.__setattr__``).
    """

    def __set_name__(self, owner, name) -> None:
        self.name = name

    def __get__(self, obj, objtype=None):
        if obj is None:  # class access: the field has no default (dataclasses docs)
            raise AttributeError(self.name)
        value = obj.__dict__[self.name]
        if isinstance(value, _Deferred):
            value = value.compute()
            obj.__dict__[self.name] = value
        return value

    def __set__(self, obj, value) -> None:
        obj.__dict__[self.name] = value


@dataclass(frozen=True)
class FeasibleResult:
    """Feasible arm angles of one pose, with per-obstacle-element diagnostics.

    Attributes
    ----------
    arcs : ArcSet
        ``clearance`` intersected with ``joint_limits``.
    clearance, joint_limits : ArcSet
        The two factors.
    element_arcs : tuple of ArcSet
        Per obstacle element k, the angles at which it alone keeps the margin
        (built when first read on the compiled path).
    blocked : ndarray of bool, shape (K,)
        Element k alone leaves no feasible angle (at the wrist, the tool or the
        shoulder, where alpha cannot help). On the compiled path built with
        ``element_arcs`` when first read (also through ``reason`` or ``offending``).
    binding : ndarray of bool, shape (K,)
        Element k removes some angles (its arcs are not the full circle); as
        ``blocked``.
    best_margin, best_alpha : ndarray, shape (K,)
        The largest safety margin of element k over arm angles and where, m and
        rad: maximum over a grid of 128 angles (informational; a lower bound).
        Computed when first read.
    offending : int
        Index of the element that makes ``arcs`` empty (the blocked element with the
        smallest best margin, or, if no single element is blocked but together they
        leave nothing, the one with the smallest best margin); -1 otherwise.
        Computed when first read.
    reason : str
        ``"feasible"``, ``"joint_limits"`` (no angle within the joint limits),
        ``"obstacle"`` (an element is blocked), ``"obstacles"`` (no single element
        is blocked, together they are) or ``"combined"`` (clearance and joint-limit
        arcs are disjoint).
    """

    arcs: ArcSet
    clearance: ArcSet
    joint_limits: ArcSet
    element_arcs: tuple[ArcSet, ...] = _LazyField()  # type: ignore[assignment]
    blocked: np.ndarray = _LazyField()  # type: ignore[assignment]
    binding: np.ndarray = _LazyField()  # type: ignore[assignment]
    best_margin: np.ndarray = _LazyField()  # type: ignore[assignment]
    best_alpha: np.ndarray = _LazyField()  # type: ignore[assignment]
    offending: int = _LazyField()  # type: ignore[assignment]
    reason: str = _LazyField()  # type: ignore[assignment]

    @property
    def feasible(self) -> bool:
        """Some arm angle is feasible."""
        return not self.arcs.is_empty


def feasible_set(
    robot,
    pose,
    obstacles,
    safety,
    config: int = _k.ELBOW_UP,
    joint_margin: float = 0.0,
    required: float = 0.0,
    tol: float = DEFAULT_TOL,
    *,
    backend: str = "auto",
    radius=None,
    predicted=None,
) -> FeasibleResult:
    """Arm angles that keep every obstacle element clear and every joint within limits.

    Parameters
    ----------
    robot : Robot
    pose : array, shape (4, 4)
        Flange (or TCP) pose in the base frame.
    obstacles : array, shape (K, 2, 3) segments or (K, 3) points
        Base frame, m.
    safety : SafetyVolume
    config : int
        Global configuration 0..7.
    joint_margin : float
        Distance kept from each joint limit, rad (>= 0).
    required : float
        Safety margin to keep, m.
    tol : float
        Resolution of the clearance arcs, rad (:func:`clearance_arcs`).
    backend : {"auto", "numba", "numpy"}
        Compiled or reference code (module docstring, "Backends"); the same arcs.
    radius : array, shape (K,), optional
        Per-element radii, m (capsules and spheres, :func:`clearance_arcs`).
    predicted : array, shape (K, 2, 3) or (K, 3), optional
        Where each element will be (e.g. after a look-ahead time at its current
        velocity), base frame, m, same shape as ``obstacles``, same radii. Element
        k then stands for both positions: its arcs (``element_arcs[k]``) are the
        arm angles at which both keep the margin, which is the intersection of the
        two positions' certified arcs (module docstring, "Predicted positions"); a row equal to
        the element's own costs nothing. The result is the one of both positions
        passed as 2K elements, up to the per-element diagnostics (K of them, each
        over both positions) and a zero-width arc where one position's certified
        set ends exactly where the other's begins.

    Returns
    -------
    FeasibleResult

    Raises
    ------
    UnreachableError
        If the pose is out of reach.
    InputError
        ``predicted: ...`` if it is not of the obstacles' shape or not finite.
    """
    fa = _kernels(backend)
    if fa is not None:
        flange, config, segs, req, res = _fast_prepare(
            fa, robot, pose, config, safety, obstacles, required, tol
        )
        margin = positive_scalar(joint_margin, "joint_margin", allow_zero=True)
        rad = as_radius(radius, segs.shape[0])
        ahead = _as_predicted(predicted, segs, check_finite=False)  # the kernel checks
        if _levels(res) <= _MAX_FAST_LEVELS:
            return _fast_feasible(
                fa, robot, flange, config, safety, segs, margin, req, res, rad, ahead
            )
    pose, config, segs, required, tol = _prepare_clearance(
        robot, pose, config, safety, obstacles, required, tol
    )
    rad = as_radius(radius, segs.shape[0])
    ahead = _as_predicted(predicted, segs)
    joint_margin = positive_scalar(joint_margin, "joint_margin", allow_zero=True)
    joints = ArcSet.full()
    for arcs in _joint_arcs(robot, _joint_sinusoids(robot, pose, config), joint_margin):
        joints = joints.intersect(arcs)
    elements = tuple(_element_arcs(robot, pose, safety, segs, required, tol, rad))
    if ahead is not None:  # the reference of the union: both positions, intersected
        later = _element_arcs(robot, pose, safety, ahead, required, tol, rad)
        elements = tuple(a.intersect(b) for a, b in zip(elements, later, strict=True))
    clear = ArcSet.full()
    for arcs in elements:
        clear = clear.intersect(arcs)
    flange = robot._flange(pose)
    return _result(
        robot.geometry, flange, safety, segs, clear.intersect(joints), clear, joints, elements,
        radius=rad, predicted=ahead,
    )  # fmt: skip


def _as_predicted(predicted, segs: np.ndarray, check_finite: bool = True) -> np.ndarray | None:
    """``predicted`` as C-contiguous float64 segments of ``segs``' shape, or None
    (``check_finite=False``: the compiled kernel checks them, InputError from its status)."""
    if predicted is None:
        return None
    if (
        not check_finite
        and type(predicted) is np.ndarray
        and predicted.dtype == np.float64
        and predicted.shape == segs.shape
        and predicted.flags.c_contiguous
    ):
        return predicted
    arr = numeric_array(predicted, "predicted")
    if arr.ndim == 2 and arr.shape[1:] == (3,):
        arr = np.repeat(arr[:, None, :], 2, axis=1)
    if arr.shape != segs.shape:
        raise InputError(
            f"predicted: expected the obstacles' shape {segs.shape} (or (K, 3) points), "
            f"got {np.shape(predicted)}"
        )
    if not np.isfinite(arr).all():
        raise InputError("predicted: expected finite coordinates, got NaN or Inf")
    return np.ascontiguousarray(arr, dtype=np.float64)


def _limits(robot, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """(lower + margin, upper - margin) of ``robot``, rad, kept for the last robots seen.

    A Robot is frozen and its limit arrays are read-only, so the pair can be reused.
    """
    key = (id(robot), margin)
    hit = _LIMITS.get(key)
    if hit is not None and hit[0] is robot:
        return hit[1], hit[2]
    lo = np.asarray(robot.lower, dtype=float) + margin
    hi = np.asarray(robot.upper, dtype=float) - margin
    if len(_LIMITS) >= _LIMITS_KEPT:
        _LIMITS.clear()
    _LIMITS[key] = (robot, lo, hi)
    return lo, hi


#: Robots (with joint margins) whose tightened limits :func:`_limits` keeps.
_LIMITS_KEPT = 16
_LIMITS: dict = {}


def _fast_feasible(
    fa, robot, flange, config, safety, segs, margin, required, tol, radius=None, predicted=None
):
    """:func:`feasible_set` on the compiled path: the arcs from one branch and bound over
    all elements (``fastarcs.union_clearance``), the per-element sets and flags from
    ``fastarcs.clearance`` only when read (also through ``reason`` or ``offending`` of
    an infeasible result)."""
    lo, hi = _limits(robot, margin)
    args = _union_args(robot, flange, safety, segs, required, tol, radius, predicted)
    status, iv, counts = fa.feasible_union(*args[:2], config, lo, hi, *args[2:])
    if status == _k.IKStatus.UNREACHABLE:
        raise _unreachable(args[1])
    if status == fa.BAD_OBSTACLE:  # the obstacles were checked: the prediction is not finite
        raise InputError("predicted: expected finite coordinates, got NaN or Inf")
    nj, nc, _ = counts.tolist()
    return _union_result(fa, robot, config, safety, lo, hi, args, iv, nj, nc, radius, predicted)


def _union_args(robot, flange, safety, segs, required, tol, radius, predicted) -> tuple:
    """The arguments of ``fastarcs.feasible_union`` after ``(config, lo, hi)``, on copies
    of the caller's arrays (the lazy diagnostics of the result share them)."""
    flange, segs = flange.copy(), segs.copy()
    rad = np.zeros(segs.shape[0]) if radius is None else np.array(radius, dtype=np.float64)
    ahead = segs if predicted is None else predicted.copy()
    return (
        robot.geometry, flange, segs, rad, safety.r_min + required, safety.r_max + required,
        _l_phi(robot, safety), _levels(tol), ahead,
    )  # fmt: skip


def _union_result(fa, robot, config, safety, lo, hi, args, iv, nj, nc, radius, predicted):
    """The :class:`FeasibleResult` of ``fastarcs.feasible_union``'s intervals ``iv`` (the
    joint-limit set ``iv[:nj]``, the clearance set, their intersection) computed with
    ``args`` (:func:`_union_args`)."""
    flange, segs, rad, ahead = args[1], args[2], args[3], args[8]
    arcs, joints = _arcset(iv[nj + nc :]), _arcset(iv[:nj])
    per = _PerElement(fa, args)
    if not _WARM:  # the first call of the process: compile (or load) the lazy kernels too,
        _WARM.append(True)  # outside the control loop (control/warmup.py runs this first)
        per.elements()
        fa.element_tests(*args, fa.STOP_GOOD)
        one = np.zeros((1, 2, 3))  # (also where this call has no element)
        fa.best_margins(robot.geometry, flange, one, np.zeros(1), one, 0.1, 0.2, _N_REPORT)
        fa.weakest(robot.geometry, flange, one, np.zeros(1), one, 0.1, 0.2, _N_REPORT,
                   np.zeros(1, dtype=np.int64))  # fmt: skip
        fa.best_margin_angle(robot.geometry, flange, config, np.zeros(1), 0.0, one, 0.1, 0.2)
        fa.joint_cut(robot.geometry, flange, config, lo, hi, np.array([[-1.0, 1.0]]), 1)
    elements, blocked, binding = (
        _Deferred(per.elements), _Deferred(per.blocked), _Deferred(per.binding)
    )  # fmt: skip
    return _result(
        robot.geometry, flange, safety, segs, arcs, _arcset(iv[nj : nj + nc]), joints, elements,
        blocked, binding, None if radius is None else rad, None if predicted is None else ahead,
        fa, copied=True,
    )  # fmt: skip


class ExactSets:
    """The sets and rate bounds of one exact-method step (:func:`exact_sets`).

    Attributes
    ----------
    arcs, clearance, joint_limits : ArcSet
        As :class:`FeasibleResult`'s.
    cut : ArcSet or None
        ``clearance_within_joint_limits`` of ``clearance`` (computed where the exact
        method takes it: ``joint_limits`` and ``arcs`` empty, ``clearance`` not), else
        None.
    bounds : list of float
        :func:`alpha_rate_bound` at the step's arm angle, one per row of ``speeds``.
    """

    __slots__ = ("_full", "_make", "arcs", "bounds", "clearance", "cut", "joint_limits")

    def __init__(self, arcs, clearance, joint_limits, cut, bounds, make) -> None:
        self.arcs, self.clearance, self.joint_limits = arcs, clearance, joint_limits
        self.cut, self.bounds = cut, bounds
        self._make, self._full = make, None

    @property
    def result(self) -> FeasibleResult:
        """The :class:`FeasibleResult` of the same sets (its diagnostics: ``offending``,
        ``reason``, ...), built on first read, without another branch and bound."""
        if self._full is None:
            self._full = self._make()
        return self._full

    @property
    def offending(self) -> int:
        """:attr:`FeasibleResult.offending`."""
        return self.result.offending


#: No rate bound asked (:func:`exact_sets`' ``speeds``).
_NO_SPEEDS = np.empty((0, 7))


def exact_sets(
    robot, flange, config, safety, segs, margin, required, tol, radius=None, predicted=None,
    alpha=0.0, speeds=_NO_SPEEDS,
) -> ExactSets | None:  # fmt: skip
    """:func:`feasible_set`, the cut of ``clearance_within_joint_limits`` and
    :func:`alpha_rate_bound` of one exact-method step in one compiled call, or None.

    Trusted arguments, checked by the caller once per step (the control step's input
    contract): ``flange`` (4, 4) float64 C-contiguous, a reachable pose; ``config`` int
    0..7; ``segs`` (K, 2, 3) float64 C-contiguous and finite; ``margin``, ``required``
    finite floats, ``tol`` > 0; ``radius`` (K,) float64 or None; ``predicted`` segments
    of ``segs``' shape or None; ``alpha`` a finite float, rad; ``speeds`` (S, 7) float64
    C-contiguous, the limits whose :func:`alpha_rate_bound` at ``alpha`` is wanted (a
    robot's ``max_speed`` for its own: the bound uses the geometry of ``robot``).

    The same arcs (bit for bit) as ``feasible_set(robot, pose, segs, safety, config,
    margin, required, tol, radius=radius, predicted=predicted)`` and the same bounds as
    ``alpha_rate_bound`` (``fastarcs.exact_sets``: the same kernels from one IK).
    None where the compiled path does not apply (no numba, a resolution finer than the
    compiled one) or the kernel reports a status the caller must raise for (an
    unreachable pose, a non-finite prediction): the caller then runs the public
    functions, which raise or compute the same result their way.
    """
    kernel = ExactSetsKernel(robot, config, safety, margin, tol)
    return kernel(flange, segs, radius, predicted, 0.0, 0.0, required, alpha, speeds)


class ExactSetsKernel:
    """:func:`exact_sets` for one robot, configuration, volume, joint margin and
    resolution, with the constants of the call computed once (the exact method keeps
    one: a control step pays only the call).

    Calling it: ``(flange, segs, radius, partner, lead, max_range, required, alpha,
    speeds)``, as :func:`exact_sets`, with ``partner`` the predicted positions (``lead``
    0) or the previous frame (``lead`` > 0: the predicted positions are
    ``_kernels.fastarcs.extrapolate(segs, partner, lead, max_range)``, the exact
    method's look-ahead). Returns :class:`ExactSets` or None (see :func:`exact_sets`).
    """

    __slots__ = ("_geometry", "_hi", "_l_phi", "_levels", "_lo", "_robot", "_safety", "_tol",
                 "config", "margin")  # fmt: skip

    def __init__(self, robot, config: int, safety, margin: float, tol: float) -> None:
        self._robot, self.config, self._safety, self.margin, self._tol = (
            robot, config, safety, margin, tol
        )  # fmt: skip
        self._levels = _levels(tol)
        self._geometry = robot.geometry
        self._lo, self._hi = _limits(robot, margin)
        self._l_phi = _l_phi(robot, safety)

    def __call__(self, flange, segs, radius, partner, lead, max_range, required, alpha, speeds):
        fa = _kernels("auto")  # (looked up per call, as every "auto": a process may switch)
        if fa is None or not _WARM or self._levels > _MAX_FAST_LEVELS:
            return None  # (_WARM: the process's first feasible_set warms the lazy kernels)
        k = segs.shape[0]
        rad = np.zeros(k) if radius is None else np.ascontiguousarray(radius, np.float64)
        safety = self._safety
        status, iv, counts, bounds = fa.exact_sets(
            self._geometry, flange, self.config, self._lo, self._hi, segs, rad,
            safety.r_min + required, safety.r_max + required, self._l_phi, self._levels,
            segs if partner is None else partner, lead, max_range, alpha, speeds,
        )  # fmt: skip
        if status == _k.IKStatus.UNREACHABLE or status == fa.BAD_OBSTACLE:
            return None
        nj, nc, na, ncut = counts.tolist()
        end = nj + nc + na

        def make() -> FeasibleResult:
            predicted = partner
            if partner is not None and lead > 0.0:
                predicted = fa.extrapolate(segs, partner, lead, max_range)
            robot, config = self._robot, self.config
            args = _union_args(robot, flange, safety, segs, required, self._tol, radius,
                               predicted)  # fmt: skip
            return _union_result(fa, robot, config, safety, self._lo, self._hi, args,
                                 iv[:end], nj, nc, radius, predicted)  # fmt: skip

        return ExactSets(
            _arcset(iv[nj + nc : end]), _arcset(iv[nj : nj + nc]), _arcset(iv[:nj]),
            _arcset(iv[end:]) if ncut else None, bounds.tolist(), make,
        )  # fmt: skip


#: Set by the first compiled :func:`feasible_set` of the process (:func:`_fast_feasible`).
_WARM: list = []


class _PerElement:
    """Per-element sets and flags of a compiled result, computed once on first request
    (``fastarcs.clearance`` with the arguments of the result's branch and bound, whose
    arrays are the result's own copies). The flags alone (``blocked``, ``binding``:
    what ``reason`` and ``offending`` need) come from ``fastarcs.element_tests``, which
    stops each element's search once its answer is known (``blocked``: at its first
    feasible cell; ``binding``: at its first infeasible cell)."""

    __slots__ = ("args", "done", "empty", "fa", "partial")

    def __init__(self, fa, args) -> None:
        self.fa = fa
        self.args = args
        self.done = None
        self.empty = None
        self.partial = None

    def elements(self) -> tuple[ArcSet, ...]:
        if self.done is None:
            _, elem, off, _, _ = self.fa.clearance(*self.args)
            self.done = tuple(_split(elem, off.tolist()))
        return self.done

    def blocked(self) -> np.ndarray:
        if self.empty is None:
            if self.done is not None:
                self.empty = np.array([a.is_empty for a in self.done], dtype=bool)
            else:
                self.empty = self.fa.element_tests(*self.args, self.fa.STOP_GOOD)[1]
        return self.empty

    def binding(self) -> np.ndarray:
        if self.partial is None:
            if self.done is not None:
                self.partial = np.array([not a.is_full for a in self.done], dtype=bool)
            else:
                self.partial = self.fa.element_tests(*self.args, self.fa.STOP_BAD)[1]
        return self.partial


def _result(
    geometry, flange, safety, segs, arcs, clear, joints, elements, blocked=None, binding=None,
    radius=None, predicted=None, fa=None, copied=False,
) -> FeasibleResult:  # fmt: skip
    """FeasibleResult with its diagnostics (best margins and the offender on first read).

    ``elements``, ``blocked`` and ``binding`` may be deferred (:class:`_Deferred`)
    when ``blocked`` and ``binding`` are given. ``copied``: the arrays are already
    the result's own (else copied here).
    """
    if blocked is None:
        blocked = np.array([a.is_empty for a in elements], dtype=bool)
        binding = np.array([not a.is_full for a in elements], dtype=bool)
    if not arcs.is_empty:
        reason = "feasible"
    elif joints.is_empty:
        reason = "joint_limits"
    else:  # the blocked elements decide (computed when first read on the compiled path)
        reason = _Deferred(lambda: _reason(result))

    if not copied:  # the caller's arrays may be reused
        flange, segs = flange.copy(), segs.copy()
        radius = None if radius is None else radius.copy()
        predicted = None if predicted is None else predicted.copy()
    diag = _Diagnostics(geometry, flange, safety, segs, radius, predicted, fa)
    result = FeasibleResult(
        arcs, clear, joints, elements, blocked, binding,
        _Deferred(diag.margin), _Deferred(diag.alpha),
        -1 if isinstance(reason, str) else _Deferred(lambda: _offending(result, diag)),
        reason,
    )  # fmt: skip
    return result


def best_margin_angle(geometry, flange, config, alphas, alpha_prev, segs, r_min, r_max):
    """The compiled loop of the exact method's best-margin fallback, or NotImplemented.

    The angle of ``alphas`` (float64 (n,), rad) with the largest smallest margin of
    ``segs`` ((K, 2, 3) float64, m) against the safety volume ``(r_min, r_max)`` at the
    IK of ``flange`` (4, 4) in ``config``; ties: nearest ``alpha_prev``; None if every
    angle is unreachable (``fastarcs.best_margin_angle``: the same IK and margin
    kernels and comparisons as the Python loop of
    ``ExactMethod._best_margin_angle``, so the same angle). NotImplemented without
    numba (the caller's loop then runs).
    """
    fa = _kernels("auto")
    if fa is None:
        return NotImplemented
    # (C-contiguous, writeable float64: the one signature compiled at the warm-up)
    req = ("C", "W")
    found, alpha = fa.best_margin_angle(
        geometry, np.require(flange, np.float64, req), int(config),
        np.require(alphas, np.float64, req), float(alpha_prev),
        np.require(segs, np.float64, req), float(r_min), float(r_max),
    )  # fmt: skip
    return alpha if found else None


def _reason(res: FeasibleResult) -> str:
    """:attr:`FeasibleResult.reason` of an empty result within the joint limits.

    A clearance set that is not empty is within every element's set (their
    intersection), so no element is blocked then: the per-element flags are read only
    where the clearance set is empty."""
    if not res.clearance.is_empty:
        return "combined"
    if res.blocked.any():
        return "obstacle"
    return "obstacles"


class _Diagnostics:
    """The best margins of a result's elements, computed once on first request."""

    __slots__ = ("args", "best")

    def __init__(self, *args) -> None:
        self.args = args
        self.best = None

    def _get(self):
        if self.best is None:
            self.best = _best_margins(*self.args)
        return self.best

    def margin(self) -> np.ndarray:
        return self._get()[0]

    def margin_of(self, idx: np.ndarray) -> np.ndarray:
        """The best margins of the elements ``idx`` (each element's alone: the same
        values as in the full array)."""
        if self.best is not None:
            return self.best[0][idx]
        geometry, flange, safety, segs, radius, predicted, fa = self.args
        return _best_margins(
            geometry, flange, safety, np.ascontiguousarray(segs[idx]),
            None if radius is None else np.ascontiguousarray(radius[idx]),
            None if predicted is None else np.ascontiguousarray(predicted[idx]), fa,
        )[0]  # fmt: skip

    def alpha(self) -> np.ndarray:
        return self._get()[1]

    def weakest(self, idx: np.ndarray) -> int:
        """``idx[np.argmin(self.margin_of(idx))]``: the element of ``idx`` (int64, not
        empty) with the smallest best margin, the first on a tie (compiled:
        ``fastarcs.weakest``, which leaves a candidate once it cannot be the smallest,
        from the same values)."""
        geometry, flange, safety, segs, radius, predicted, fa = self.args
        if self.best is not None or fa is None:
            return int(idx[np.argmin(self.margin_of(idx))])
        ok, k = fa.weakest(
            geometry, flange, segs, _zero_radius(segs, radius),
            segs if predicted is None else predicted, safety.r_min, safety.r_max, _N_REPORT,
            np.ascontiguousarray(idx, dtype=np.int64),
        )  # fmt: skip
        if not ok:
            raise _unreachable(flange)
        return int(k)


def _offending(res: FeasibleResult, diag: _Diagnostics) -> int:
    """The offending element of an infeasible result (FeasibleResult.offending): the
    best margins of the candidates only (the blocked or the binding elements), unless
    all are known already."""
    if res.reason == "combined":
        return -1
    cand = np.flatnonzero(res.blocked if res.reason == "obstacle" else res.binding)
    if cand.size == 0:  # (no binding element: argmin over all-inf margins)
        return 0
    return diag.weakest(cand)


def _best_margins(geometry, flange, safety, segs, radius=None, predicted=None, fa=None):
    """Largest safety margin of each element over a grid of arm angles (K,), and where
    (with ``predicted``: of the smaller of its two positions' margins); with ``fa``
    (the compiled path) ``fastarcs.best_margins``, equal to rounding."""
    if segs.shape[0] == 0:
        return np.empty(0), np.empty(0)
    if fa is not None:
        ok, best, where = fa.best_margins(
            geometry, flange, segs, _zero_radius(segs, radius),
            segs if predicted is None else predicted, safety.r_min, safety.r_max, _N_REPORT,
        )  # fmt: skip
        if not ok:
            raise _unreachable(flange)
        return best, where
    circle = _flange_circle(geometry, flange)
    alpha = np.linspace(-math.pi, math.pi, _N_REPORT, endpoint=False)
    elbow = circle.elbow(alpha)
    margin = safety.segment_margin(circle.shoulder, elbow, circle.wrist, segs[None], radius).margin
    if predicted is not None:
        later = safety.segment_margin(circle.shoulder, elbow, circle.wrist, predicted[None], radius)
        margin = np.minimum(margin, later.margin)
    best = np.argmax(margin, axis=0)
    return margin[best, np.arange(segs.shape[0])], alpha[best]


def exact_target(fset: ArcSet, alpha_f: float, preferred: float) -> tuple[float, bool]:
    """Target arm angle for the exact avoider.

    Rule:

    * ``alpha_f`` feasible: the member nearest ``preferred`` inside the arc that
      contains ``alpha_f`` (the elbow never sweeps through an infeasible angle);
    * ``alpha_f`` infeasible, set not empty: first the feasible angle nearest
      ``alpha_f`` (the shortest way out), then the member nearest ``preferred``
      inside that angle's arc;
    * empty set: ``(alpha_f, False)``, hold.

    Parameters
    ----------
    fset : ArcSet
        Feasible arm angles.
    alpha_f : float
        Current (filtered) arm angle, rad.
    preferred : float
        Preferred arm angle, rad.

    Returns
    -------
    target : float
        rad, in (-pi, pi] (``alpha_f`` unchanged when holding).
    feasible : bool
        False when the set is empty.

    Examples
    --------
    >>> s = ArcSet([(-1.0, -0.5), (0.5, 1.0)])
    >>> exact_target(s, 0.7, -0.8)
    (0.5, True)
    >>> exact_target(ArcSet.empty(), 0.3, 0.0)
    (0.3, False)
    """
    alpha_f = finite_scalar(alpha_f, "alpha_f")
    preferred = finite_scalar(preferred, "preferred")
    if not isinstance(fset, ArcSet):
        raise InputError(f"fset: expected an ArcSet, got {type(fset).__name__}")
    if fset.is_empty:
        return alpha_f, False
    return _exact_target(fset, alpha_f, preferred), True


def _exact_target(fset: ArcSet, alpha_f: float, preferred: float) -> float:
    """:func:`exact_target`'s target of a non-empty ``fset`` and finite floats (unchecked:
    the exact method's step, whose arguments are its own)."""
    start = alpha_f if fset.contains(alpha_f) else fset.nearest(alpha_f)
    return float(fset.nearest_in_component(preferred, start))
