r"""Clearance arm-angle sets: certified branch and bound on the safety volume's indicator.

Size: about 510 lines: the elbow circle, the indicator's exact minimum along a
segment, its Lipschitz bound and the branch and bound that certifies each obstacle
element's arcs (numpy reference; the compiled twin is
:mod:`elbowroom._kernels.fastarcs`). Joint limits are in
:mod:`~elbowroom.safety.joint_limits`, the combined set in
:mod:`~elbowroom.safety.feasible`.

For one flange pose the arm angle :math:`\alpha` is the only free parameter; this
module computes, as an :class:`~elbowroom.safety.arcs.ArcSet`, the angles at which
every obstacle element keeps the required margin against the paper's safety volume
(certified to ``tol``).

Clearance arcs (certified)
--------------------------
The margin of an obstacle element :math:`X` against the robot at :math:`\alpha`
equals the margin of :math:`\mathrm{Rot}(u, -\alpha) X` against the robot at
:math:`\alpha = 0`, and :math:`|d/d\alpha\ \mathrm{Rot}(u, -\alpha)X| = \rho(X)`,
the distance of :math:`X` from the shoulder-wrist axis.

The safety volume's margin (:mod:`elbowroom.safety.volume`) is *discontinuous* where a
point leaves a cone through its end disc at the shoulder (:math:`u_1 = 0`) or at
the wrist (:math:`u_2 = 1`): the cone stops applying and the margin jumps to the
elbow sphere's. A Lipschitz bound on it would not certify anything there. We use
instead, per solid, the continuous indicator

.. math::

    \phi_{cone}(Y) = \max\big(d(Y) - r(u) - m_{req},\ -u L,\ (u - 1) L\big),\qquad
    \phi_{sphere}(Y) = \|Y - P_e\| - r_{max} - m_{req},

:math:`\phi = \min(\phi_{upper}, \phi_{fore}, \phi_{sphere})`, which is
:math:`\ge 0` exactly where the safety margin is :math:`\ge m_{req}` (up to the
measure-zero end planes). Each term is Lipschitz in :math:`Y`: the radial term with
:math:`\sqrt{1 + ((r_{max} - r_{min})/L)^2}` (gradient: a unit vector normal to the
axis plus :math:`(r_{max} - r_{min})/L` along it), the slab terms with 1. So with
:math:`L_\phi = \sqrt{1 + ((r_{max} - r_{min}) / \min(d_{se}, d_{ew}))^2}`,

.. math::

    |\Phi_k(\alpha) - \Phi_k(\alpha')| \le L_\phi\, \rho_{max,k}\, |\alpha - \alpha'|,

:math:`\Phi_k(\alpha) = \min_{t} \phi(X_k(t))` for a segment :math:`X_k` (points
are zero-length segments) and :math:`\rho_{max,k}` the largest distance of the
segment from the axis (at an end point: distance to a line is convex).
:math:`\Phi_k` is evaluated exactly: along a segment each :math:`\phi_{solid}` is
convex in :math:`t` (a norm minus affine terms, maxed with affine terms), so its
minimum is at an end point, the radial term's stationary point, or a crossing of
two terms (roots of quadratics), all in closed form.

Branch and bound: cells of a uniform grid are evaluated at their midpoints;
a cell of half-width :math:`h` is certified feasible when
:math:`\Phi_k - L_\phi \rho_{max,k} h > \epsilon` and infeasible when
:math:`\Phi_k + L_\phi \rho_{max,k} h < -\epsilon`; the others are split until
their width is at most ``tol / 2`` and then labelled by the sign at their
midpoint (so are cells whose bound :math:`L_\phi \rho_{max,k} h` is below
:math:`\epsilon` = ``CERT_SLACK``: there the function varies by less than the
rounding of its evaluation, e.g. for an obstacle on the shoulder-wrist axis).
**Guarantee**: every misclassified angle lies in a leaf cell that
contains a true boundary point, so it is within ``tol / 2`` of a boundary of some
element's feasible set; no feasible or infeasible arc wider than ``tol`` is missed,
and reported boundaries are within ``tol / 2`` of the true ones.

References
----------
.. [2] Simas, H., Di Gregorio, R. (2022). Robotics 11(5), 93 (safety volume,
   section 4.2).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from .._checks import finite_scalar, positive_scalar
from ..errors import InputError, UnreachableError
from ..kinematics import closed_form as _k
from ._backend import _arcset, _check_robot_pose, _fast_flange, _kernels, _unreachable
from .arcs import TWO_PI, ArcSet
from .geometry import MAX_ELEMENTS, _dot, as_obstacles, as_radius

__all__ = [
    "CERT_SLACK",
    "DEFAULT_TOL",
    "clearance_arcs",
    "element_clearance_arcs",
]

#: Default resolution of the clearance arcs, rad (5.7e-5 deg; at 0.4 m from the
#: axis the elbow moves 4e-7 m over it).
DEFAULT_TOL = 1e-6

#: Slack of the branch-and-bound certificates, m. The margins are computed from
#: squared distances of metre-scale vectors (rounding ~1e-15 m^2), so a distance
#: near zero is off by up to sqrt(1e-15) ~ 3e-8 m (and by 1e-15 / (2 d) at distance
#: d): 1e-7 m covers it.
CERT_SLACK = 1e-7

#: Cells of the first branch-and-bound level and children per split. 32 x 32-way
#: reaches 1e-6 rad leaves in 5 levels (the Python overhead per level dominates).
_N_COARSE = 32
_SPLIT = 32

#: Denominator a (a - k^2) of the radial term's stationary point, m^4, below which
#: the term is treated as monotone on the segment (end points are then minimizers
#: to within 1e-12 m), as in :mod:`elbowroom.safety.volume`.
_DEN_TINY = 1e-48

#: Most 32-way levels the compiled branch and bound takes: its finest grid,
#: 2**(5 + 5 * levels) cells, is indexed with int64 (tol down to ~1e-17 rad).
_MAX_FAST_LEVELS = 11


@functools.lru_cache(maxsize=64)  # called twice per feasible set with the same tol
def _levels(tol: float) -> int:
    """32-way refinement levels of the branch and bound for resolution ``tol``, rad."""
    return max(0, math.ceil(math.log(TWO_PI / (_N_COARSE * 0.5 * tol)) / math.log(_SPLIT)))


def _fast_obstacles(fa, obstacles) -> np.ndarray:
    """Obstacles as C-contiguous float64 (K, 2, 3) segments, validated like ``as_obstacles``."""
    if (
        type(obstacles) is np.ndarray
        and obstacles.dtype == np.float64
        and obstacles.ndim == 3
        and obstacles.shape[1:] == (2, 3)
        and obstacles.shape[0] <= MAX_ELEMENTS  # larger: as_obstacles raises
    ):
        segs = np.ascontiguousarray(obstacles)
        if fa.finite(segs):
            return segs
    segs = as_obstacles(obstacles)
    if segs.ndim != 3:
        raise InputError(f"obstacles: expected shape (K, 2, 3) or (K, 3), got {segs.shape}")
    return np.ascontiguousarray(segs)


def _l_phi(robot, safety) -> float:
    """L_phi of the module docstring (the indicator's Lipschitz constant in Y)."""
    _, d_se, d_ew, _ = robot.geometry
    return math.sqrt(1.0 + ((safety.r_max - safety.r_min) / min(d_se, d_ew)) ** 2)


@dataclass(frozen=True)
class _Circle:
    """The elbow circle of one pose: P_e(alpha) = centre + radius (cos v0 + sin w0)."""

    shoulder: np.ndarray
    wrist: np.ndarray
    axis: np.ndarray  # unit u
    centre: np.ndarray
    radius: float
    v0: np.ndarray
    w0: np.ndarray

    def elbow(self, alpha: np.ndarray) -> np.ndarray:
        a = alpha[..., None]
        return self.centre + self.radius * (np.cos(a) * self.v0 + np.sin(a) * self.w0)


def _elbow_circle(robot, pose: np.ndarray) -> _Circle:
    """The elbow circle (kinematics module docstring), same formulas as the IK."""
    return _flange_circle(robot.geometry, robot._flange(pose))


def _flange_circle(geometry, flange: np.ndarray) -> _Circle:
    """:func:`_elbow_circle` of a flange pose (4, 4); ``geometry`` (d_bs, d_se, d_ew, d_wf), m."""
    d_bs, d_se, d_ew, d_wf = geometry
    ps = np.array([0.0, 0.0, d_bs])
    pw = flange[:3, 3] - d_wf * flange[:3, 2]
    x = pw - ps
    l2 = float(x @ x)
    length = math.sqrt(l2)
    c4 = (l2 - d_se * d_se - d_ew * d_ew) / (2.0 * d_se * d_ew)
    if length == 0.0 or abs(c4) > 1.0 + _k.REACH_TOL:
        raise UnreachableError(
            f"pose: wrist centre out of reach (flange position {flange[:3, 3].round(4).tolist()} m)"
        )
    s4 = math.sqrt(max(0.0, 1.0 - min(1.0, c4 * c4)))
    if s4 < _k.SINGULAR_TOL:  # the IK's singular band: elbow exactly on the axis
        s4 = 0.0
    u = x / length
    v0, _ = _k._reference_direction(u)
    axial = (l2 + d_se * d_se - d_ew * d_ew) / (2.0 * length)
    radius = d_se * d_ew * s4 / length
    return _Circle(ps, pw, u, ps + axial * u, radius, v0, np.cross(u, v0))


def _quad_roots(a2, b2, c2):
    """Candidate real roots of a2 t^2 + b2 t + c2 = 0 (numerically stable form).

    ``c2 / qq`` is also the root of the linear equation when ``a2 = 0``. Extra or
    inaccurate candidates are harmless to the callers (they only evaluate a function
    there); the caller replaces non-finite values.
    """
    disc = np.maximum(b2 * b2 - 4.0 * a2 * c2, 0.0)
    qq = -0.5 * (b2 + np.copysign(np.sqrt(disc), b2))
    return qq / a2, c2 / qq


def _cone_phi_min(s0, sd, ww, wd, dd, length, r0, r1):
    """min over t in [0, 1] of the cone indicator phi (module docstring).

    All arguments broadcast; for the segment ``w0 + t d`` relative to the cone's
    base: ``s0 = w0.e``, ``sd = d.e`` (e the unit axis), ``ww = |w0|^2``,
    ``wd = w0.d``, ``dd = |d|^2``; ``length`` the cone's axis length, ``r0, r1`` its
    radii at base and end with the required margin already added.
    """
    a = np.maximum(dd - sd * sd, 0.0)  # |d_perp|^2
    b = 2.0 * (wd - s0 * sd)  # 2 w_perp.d_perp
    c = np.maximum(ww - s0 * s0, 0.0)  # |w_perp|^2
    k = (r1 - r0) / length
    kd = k * sd
    c1 = r0 + k * s0  # radial term: sqrt(c + b t + a t^2) - c1 - kd t
    # Stationary point of the radial term.
    den = a * (a - kd * kd)
    stat = den > _DEN_TINY
    t0 = -0.5 * b / np.where(stat, a, 1.0)
    h = np.sqrt(np.maximum(c + t0 * (b + a * t0), 0.0))
    t_stat = np.where(stat, t0 + kd * h / np.sqrt(np.where(stat, den, 1.0)), 0.0)
    cands = [np.zeros_like(a), np.ones_like(a), t_stat]
    # Crossings of the radial term with the slab terms: sqrt(q(t)) = al + be t.
    for al, be in ((c1 - s0, kd - sd), (c1 + s0 - length, kd + sd)):
        cands.extend(_quad_roots(a - be * be, b - 2.0 * al * be, c - al * al))
    cands.append((0.5 * length - s0) / sd)  # the two slab terms cross
    t = np.stack(cands, axis=-1)
    t = np.clip(np.where(np.isfinite(t), t, 0.0), 0.0, 1.0)
    a, b, c, c1, kd, s0, sd = (x[..., None] for x in (a, b, c, c1, kd, s0, sd))
    s = s0 + sd * t
    radial = np.sqrt(np.maximum(c + t * (b + a * t), 0.0)) - c1 - kd * t
    phi = np.maximum(np.maximum(radial, -s), s - length[..., None])
    return phi.min(axis=-1)


@dataclass(frozen=True)
class _Elements:
    r"""Alpha-independent scalars of the obstacle segments against the elbow circle.

    With origin :math:`P_s`, :math:`E(\alpha) = P_e(\alpha) - P_s` and
    :math:`W = P_w - P_s`, every quantity the margin needs is a dot product of the
    segment's start :math:`X_0 - P_s`, its direction :math:`D`, :math:`E` and
    :math:`W`; those with :math:`E` are sinusoids in alpha (coefficients here).
    """

    p0e: np.ndarray  # (K, 3): X0.E = p0e . (cos, sin, 1)
    de: np.ndarray  # (K, 3): D.E
    pp: np.ndarray  # |X0|^2
    pd: np.ndarray  # X0.D
    dd: np.ndarray  # |D|^2
    pw: np.ndarray  # X0.W
    dw: np.ndarray  # D.W
    ew: float  # E.W (constant)
    l1: float  # |E| = d_se
    l2: float  # |W - E| = d_ew


def _elements(circle: _Circle, segs: np.ndarray) -> _Elements:
    p0 = segs[:, 0, :] - circle.shoulder
    d = segs[:, 1, :] - segs[:, 0, :]
    w = circle.wrist - circle.shoulder
    axial = float((circle.centre - circle.shoulder) @ circle.axis)
    r = circle.radius
    basis = np.stack([r * circle.v0, r * circle.w0, axial * circle.axis], axis=-1)  # (3, 3)
    l1 = math.hypot(axial, r)
    l2 = float(np.linalg.norm(w - (circle.centre - circle.shoulder + r * circle.v0)))
    return _Elements(
        p0 @ basis, d @ basis, _dot(p0, p0), _dot(p0, d), _dot(d, d), p0 @ w, d @ w,
        axial * float(np.linalg.norm(w)), l1, l2,
    )  # fmt: skip


def _segment_phi(el: _Elements, elem: np.ndarray, alpha: np.ndarray, r_min, r_max) -> np.ndarray:
    """Phi_k(alpha) (module docstring) for pairs (element index, alpha), shape (n,).

    Radii with the required margin added. Distances come from squared distances, so
    near zero distance their rounding is up to ~sqrt(eps) m (see CERT_SLACK).
    """
    cs = np.stack([np.cos(alpha), np.sin(alpha), np.ones_like(alpha)], axis=-1)
    xe = np.sum(el.p0e[elem] * cs, axis=-1)  # X0.E
    de = np.sum(el.de[elem] * cs, axis=-1)  # D.E
    pp, pd, dd = el.pp[elem], el.pd[elem], el.dd[elem]
    l1, l2 = el.l1, el.l2
    # Radii per pair (capsules: element arrays indexed by ``elem``) or one scalar each.
    r_lo = np.broadcast_to(r_min, alpha.shape) if np.ndim(r_min) else np.array([r_min])
    r_hi = np.broadcast_to(r_max, alpha.shape) if np.ndim(r_max) else np.array([r_max])
    # Forearm and sphere: w0 = X0 - E.
    ww2 = pp - 2.0 * xe + l1 * l1
    wd2 = pd - de
    with np.errstate(divide="ignore", invalid="ignore"):
        cones = _cone_phi_min(
            np.stack([xe / l1, (el.pw[elem] - xe - el.ew + l1 * l1) / l2]),
            np.stack([de / l1, (el.dw[elem] - de) / l2]),
            np.stack([pp, ww2]),
            np.stack([pd, wd2]),
            np.stack([dd, dd]),
            np.array([[l1], [l2]]),
            np.stack([r_lo, r_hi]),
            np.stack([r_hi, r_lo]),
        )
        t = np.clip(-wd2 / np.where(dd > 0.0, dd, 1.0), 0.0, 1.0)
    sphere = np.sqrt(np.maximum(ww2 + t * (2.0 * wd2 + t * dd), 0.0)) - r_max
    return np.minimum(np.minimum(cones[0], cones[1]), sphere)


def _lipschitz(robot, safety, circle: _Circle, segs: np.ndarray) -> np.ndarray:
    """L_phi rho_max per element (K,), m/rad (module docstring)."""
    l_phi = _l_phi(robot, safety)
    rel = segs - circle.shoulder
    along = _dot(rel, circle.axis)
    perp = rel - along[..., None] * circle.axis
    rho = np.sqrt(_dot(perp, perp)).max(axis=-1)
    return l_phi * rho


def _branch_and_bound(evaluate, lips: np.ndarray, tol: float) -> list[ArcSet]:
    """Per element, the certified set {alpha : Phi_k(alpha) >= 0} (module docstring)."""
    n_elem = lips.shape[0]
    levels = max(0, math.ceil(math.log(TWO_PI / (_N_COARSE * 0.5 * tol)) / math.log(_SPLIT)))
    fine = _N_COARSE * _SPLIT**levels
    elem = np.repeat(np.arange(n_elem), _N_COARSE)
    idx = np.tile(np.arange(_N_COARSE, dtype=np.int64), n_elem)
    kept_e, kept_lo, kept_hi = [], [], []
    for level in range(levels + 1):
        if elem.size == 0:
            break
        width = TWO_PI / (_N_COARSE * _SPLIT**level)
        value = evaluate(elem, -math.pi + (idx + 0.5) * width)
        if level == levels:
            good = value >= 0.0
            undecided = np.zeros_like(good)
        else:
            bound = lips[elem] * (0.5 * width)
            # Below the rounding of the evaluation a bound certifies nothing more:
            # such cells (elements on or near the axis) are labelled by their midpoint.
            flat = bound <= CERT_SLACK
            good = (value - bound > CERT_SLACK) | (flat & (value >= 0.0))
            undecided = ~good & ~flat & (value + bound >= -CERT_SLACK)
        scale = _SPLIT ** (levels - level)
        kept_e.append(elem[good])
        kept_lo.append(idx[good] * scale)
        kept_hi.append((idx[good] + 1) * scale)
        elem = np.repeat(elem[undecided], _SPLIT)
        idx = (idx[undecided, None] * _SPLIT + np.arange(_SPLIT)).ravel()
    e_all = np.concatenate(kept_e)
    if e_all.size == 0:  # no feasible cell for any element
        return [ArcSet.empty() for _ in range(n_elem)]
    lo_all = np.concatenate(kept_lo)
    hi_all = np.concatenate(kept_hi)
    order = np.lexsort((lo_all, e_all))
    e_all, lo_all, hi_all = e_all[order], lo_all[order], hi_all[order]
    # Merge touching cells exactly, in integer (finest-cell) coordinates.
    new = np.ones(e_all.size, dtype=bool)
    new[1:] = (e_all[1:] != e_all[:-1]) | (lo_all[1:] != hi_all[:-1])
    starts = np.nonzero(new)[0]
    ends = np.append(starts[1:], e_all.size) - 1
    step = TWO_PI / fine
    lo_ang = np.maximum(-math.pi + lo_all[starts] * step, -math.pi)
    hi_ang = np.minimum(-math.pi + hi_all[ends] * step, math.pi)
    hi_ang = np.where(hi_all[ends] == fine, math.pi, hi_ang)
    owner = e_all[starts]
    out = []
    for k in range(n_elem):
        sel = owner == k
        out.append(ArcSet._from_intervals(np.stack([lo_ang[sel], hi_ang[sel]], axis=-1)))
    return out


def _prepare_clearance(robot, pose, config, safety, obstacles, required, tol):
    pose, config = _check_robot_pose(robot, pose, config)
    for name in ("r_min", "r_max"):
        if not hasattr(safety, name):
            raise InputError(f"safety: expected a SafetyVolume (with r_min, r_max), got {safety!r}")
    segs = as_obstacles(obstacles)
    if segs.ndim != 3:
        raise InputError(f"obstacles: expected shape (K, 2, 3) or (K, 3), got {segs.shape}")
    required = finite_scalar(required, "required")
    tol = positive_scalar(tol, "tol")
    return pose, config, segs, required, tol


def _element_arcs(robot, pose, safety, segs, required, tol, radius=None) -> list[ArcSet]:
    circle = _elbow_circle(robot, pose)
    if segs.shape[0] == 0:
        return []
    lips = _lipschitz(robot, safety, circle, segs)  # radii shift phi: same Lipschitz bound
    el = _elements(circle, segs)
    r_min = safety.r_min + required
    r_max = safety.r_max + required
    if radius is not None:  # capsules: the required distance of element k grows by r_k
        r_min, r_max = r_min + radius, r_max + radius

    def evaluate(elem, alpha):
        if radius is None:
            return _segment_phi(el, elem, alpha, r_min, r_max)
        return _segment_phi(el, elem, alpha, r_min[elem], r_max[elem])

    return _branch_and_bound(evaluate, lips, tol)


def _fast_prepare(fa, robot, pose, config, safety, obstacles, required, tol):
    """``_prepare_clearance`` for the compiled path (same checks, same order)."""
    flange, config = _fast_flange(robot, pose, config)
    for name in ("r_min", "r_max"):
        if not hasattr(safety, name):
            raise InputError(f"safety: expected a SafetyVolume (with r_min, r_max), got {safety!r}")
    segs = _fast_obstacles(fa, obstacles)
    required = finite_scalar(required, "required")
    tol = positive_scalar(tol, "tol")
    return flange, config, segs, required, tol


def _zero_radius(segs, radius) -> np.ndarray:
    """The kernels' radius argument: C-contiguous (K,), zeros for None."""
    return np.zeros(segs.shape[0]) if radius is None else np.ascontiguousarray(radius)


def _fast_clearance(fa, robot, flange, safety, segs, required, tol, radius=None):
    """(element intervals, offsets (K + 1) list, clearance intervals) from the kernel."""
    status, elem, off, clear, _ = fa.clearance(
        robot.geometry, flange, segs, _zero_radius(segs, radius), safety.r_min + required,
        safety.r_max + required, _l_phi(robot, safety), _levels(tol), segs,
    )  # fmt: skip
    if status == _k.IKStatus.UNREACHABLE:
        raise _unreachable(flange)
    return elem, off.tolist(), clear


def _split(elem: np.ndarray, off: list) -> list[ArcSet]:
    return [_arcset(elem[off[k] : off[k + 1]]) for k in range(len(off) - 1)]


def element_clearance_arcs(
    robot, pose, config, safety, obstacles, required: float = 0.0, tol: float = DEFAULT_TOL,
    *, backend: str = "auto", radius=None,
) -> list[ArcSet]:  # fmt: skip
    """Per obstacle element, the arm angles at which it keeps ``margin >= required``.

    Same parameters as :func:`clearance_arcs`; returns a list of K ArcSets.
    """
    fa = _kernels(backend)
    if fa is not None:
        flange, _, segs, req, res = _fast_prepare(
            fa, robot, pose, config, safety, obstacles, required, tol
        )
        rad = as_radius(radius, segs.shape[0])
        if _levels(res) <= _MAX_FAST_LEVELS:
            return _split(*_fast_clearance(fa, robot, flange, safety, segs, req, res, rad)[:2])
    pose, config, segs, required, tol = _prepare_clearance(
        robot, pose, config, safety, obstacles, required, tol
    )
    rad = as_radius(radius, segs.shape[0])
    return _element_arcs(robot, pose, safety, segs, required, tol, rad)


def clearance_arcs(
    robot, pose, config, safety, obstacles, required: float = 0.0, tol: float = DEFAULT_TOL,
    *, backend: str = "auto", radius=None,
) -> ArcSet:  # fmt: skip
    """Arm angles at which every obstacle element keeps ``margin >= required``.

    Parameters
    ----------
    robot : Robot
    pose : array, shape (4, 4)
        Flange (or TCP) pose in the base frame.
    config : int
        Global configuration 0..7 (checked only: the elbow circle, hence the
        safety volume, is the same for every configuration).
    safety : SafetyVolume
        Provides ``r_min`` and ``r_max``, m; the margin is its radial margin.
    obstacles : array, shape (K, 2, 3) segments or (K, 3) points
        Base frame, m (:func:`~elbowroom.safety.geometry.as_obstacles`).
    required : float
        Margin to keep, m (may be negative).
    tol : float
        Resolution, rad: boundaries within ``tol / 2``, no arc wider than ``tol``
        missed (module docstring).
    backend : {"auto", "numba", "numpy"}
        Compiled or reference code (module docstring, "Backends").
    radius : array, shape (K,), optional
        Per-element radii, m (capsules and spheres,
        :func:`~elbowroom.safety.geometry.as_radius`): element k's margin is its
        segment's minus ``radius[k]``, so its required distance (both cone radii and
        the sphere's) grows by ``radius[k]``; the certificate is unchanged (the
        indicator's Lipschitz constant depends on the radii's difference only).

    Returns
    -------
    ArcSet
        Full when K = 0.

    Raises
    ------
    UnreachableError
        If the pose is out of reach.
    """
    fa = _kernels(backend)
    if fa is not None:
        flange, _, segs, req, res = _fast_prepare(
            fa, robot, pose, config, safety, obstacles, required, tol
        )
        rad = as_radius(radius, segs.shape[0])
        if _levels(res) <= _MAX_FAST_LEVELS:
            return _arcset(_fast_clearance(fa, robot, flange, safety, segs, req, res, rad)[2])
    out = ArcSet.full()
    for arcs in element_clearance_arcs(
        robot, pose, config, safety, obstacles, required, tol, backend="numpy", radius=radius
    ):
        out = out.intersect(arcs)
    return out
