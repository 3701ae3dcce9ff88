r"""The control step: :class:`Avoider`, one pure step per control cycle.

Size: about 650 lines: the composition of the step's parts (inputs, method, speed and
acceleration guards, hardware stage, warm-up), its run state and the parameter docs;
the parts live in their own modules, the settings' validation in
:mod:`~elbowroom.control.settings`.

The avoider composes, per step:

1. the input contract (:class:`~elbowroom.control.inputs.InputReader`): time, pose and
   obstacle frame checked once, the obstacle memory and the clock;
2. the reference posture at the preferred arm angle and the paper's query on it
   (one compiled call, :mod:`elbowroom._kernels.fastgeom`): reachability, the
   fallback command, the nearest obstacle point reported in :class:`StepResult`;
3. one arm-angle method behind one interface
   (:class:`~elbowroom.control.method.ArmAngleMethod`): ``paper``
   (:mod:`~elbowroom.control.paper`), ``exact`` (:mod:`~elbowroom.control.exact`),
   ``none`` (:mod:`~elbowroom.control.hold`), each advancing the critically damped
   filter (:mod:`~elbowroom.control.filter`);
4. the IK at the commanded arm angle and the speed guard
   (:class:`~elbowroom.control.speed_guard.SpeedGuard`);
5. with ``hardware_stage`` (the default): the acceleration guard
   (:class:`~elbowroom.control.accel_guard.AccelGuard`), which bounds the arm angle so
   that every joint stays within its acceleration limit, then the jerk-limited
   trajectory stage (:class:`~elbowroom.control.hardware.HardwareStage`, Ruckig) on the
   joint command: the executed command is within the position, speed, acceleration and
   jerk limits;
6. the margins of the executed command.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .._checks import as_float_array, finite_scalar
from .._kernels import fastgeom as _fastgeom
from .._kernels import warn_fallback
from ..errors import ConfigError, InputError
from ..kinematics import closed_form as _k
from ..kinematics.robot import Robot
from ..safety.fixed_links import fixed_link_margins_at_flange
from ..safety.volume import SafetyVolume
from .accel_guard import AccelGuard
from .algorithm1 import SOLID_NONE
from .exact import (  # noqa: F401  (re-exported: the exact method's defaults)
    LOOKAHEAD,
    RATE_FRACTION,
    REQUIRED_MARGIN,
    RETURN_POLE,
    SINGULARITY_MARGIN,
    TARGET_INSET,
    ExactMethod,
)
from .filter import CriticallyDampedFilter
from .hardware import HardwareStage
from .hold import HoldMethod
from .inputs import MAX_RANGE, OBSTACLE_TIMEOUT, InputReader, ObstacleFrame
from .method import ArmAngleMethod, StepContext
from .paper import PaperMethod
from .preview import (  # noqa: F401  (re-exported: the exact method's defaults)
    PREVIEW_GRID,
    PREVIEW_HORIZON,
    PREVIEW_STEP,
    PREVIEW_WATCH,
    PREVIEW_WIDTH,
)
from .result import StepResult
from .settings import METHODS, AvoiderSettings
from .speed_guard import SpeedGuard

__all__ = ["METHODS", "Avoider", "ObstacleFrame", "StepResult"]

#: The settings an avoider mirrors as attributes (``av.pole``, ``av.method``, ...).
_PUBLIC = tuple(n for n in AvoiderSettings.names() if n not in ("initial_alpha", "latency"))


class Avoider:
    """Arm-angle collision avoider for one robot (a pure step; the loop is yours).

    Parameters
    ----------
    robot : Robot
    dt : float
        Sample time T, s (> 0).
    pole : float
        Filter pole p, 1/s (> 0); the paper uses 0.2.
    safety : SafetyVolume
        Cone and sphere radii.
    method : {"paper", "exact", "none"}
        ``"paper"``: Algorithm 1 with the errata fixed
        (:mod:`~elbowroom.control.paper`, :mod:`~elbowroom.control.algorithm1`).
        ``"exact"``: the exact feasible arm-angle set of every obstacle element and
        the joint limits (:mod:`~elbowroom.control.exact`). ``"none"``: the arm
        angle held at ``preferred`` (:mod:`~elbowroom.control.hold`), the baseline.
    preferred : float
        Preferred arm angle, rad (default 0: the paper's reference plane).
    config : int
        Global configuration 0..7 (default ELBOW_UP, the paper's branch).
    initial_alpha : float, optional
        Initial filter state (alpha_c and alpha_f at n = -1, -2); default ``preferred``.
    strict : bool
        Raise on bad input, reversed time or a failed IK instead of reporting and
        holding the last safe command.
    obstacle_timeout : float
        Age, s, beyond which obstacle data is stale (default 0.2 s).
    max_range : float
        Obstacle elements farther than this from the base origin are dropped, m.
    min_confidence : float
        Elements with confidence <= this are dropped (default 0: drop zero confidence).
    drop_origin : bool
        Drop elements with an end exactly at (0, 0, 0), the "missing keypoint"
        value of many skeleton trackers (it lies inside the robot's base).
    speed_guard : bool
        Limit the change of the arm angle so that no joint exceeds its speed
        limit between two commands (default True).
    whole_arm : bool
        Also check the links the arm angle cannot move, the wrist-flange link and
        ``robot.payload`` (:func:`~elbowroom.safety.fixed_links.fixed_link_margins`,
        allowed distance ``safety.r_min``): a negative margin there flags
        ``"wrist_contact"`` / ``"tool_contact"``, makes the step infeasible and names
        the element in ``offending``; ``StepResult.fixed_margin`` reports the smallest
        (default False: the paper's volume only, ``fixed_margin`` is inf).
    latency : {"predict", "inflate", "none"}, LatencyCompensator or None
        Bring every timestamped :class:`ObstacleFrame` from its capture time to the
        step's time (:class:`~elbowroom.io.latency.LatencyCompensator`: prediction by
        the tracked velocity with bounded acceleration, or inflation by the human
        speed bound times the latency); ``StepResult.latency`` reports the latency,
        flags ``"latency_compensated"``, ``"frame_reordered"`` (default None: off).
    required_margin, joint_margin, arc_tol : float
        Exact method: margin to keep beyond the safety volume where possible (m),
        distance kept from the joint limits (rad), resolution of the arcs (rad).
    max_alpha_rate, max_alpha_accel : float, optional
        Exact method: extra limits on the arm angle's rate (rad/s) and acceleration
        (rad/s^2).
    report_configs : bool
        Exact method: when infeasible, list the other configurations that are
        feasible at this pose (``StepResult.alternatives``); never switched to.
    target_inset : float
        Exact method: how far inside a feasible arc to aim, rad.
    singularity_margin : float
        Exact method: keep q2, q4, q6 at least this far from 0 (rad), where a moving
        pose would ask joints for more than their speed limits (0 disables).
    lookahead : float
        Exact method: also avoid where each obstacle element will be after this
        time (s) at its current velocity (0 disables).
    return_pole : float or None
        Exact method: pole (1/s) of the smoothing while the arm angle moves back
        towards the preferred one, when below ``pole`` (default 0.2; None: the
        pole). Away from an obstacle the elbow moves at ``pole``, back slowly: an
        elbow that hurries back is caught by the next pass of the arm.
    hardware_stage : bool
        Make every command executable by the robot (default True): the acceleration
        guard bounds the arm angle so that every joint stays within
        ``robot.max_acceleration`` (flag ``"accel_limited"`` when it changed the arm
        angle; ``"accel_demanded"`` when no arm angle near the request is within the
        limits, the pose's own motion or the stage's lag asks for more: the request
        stands and the stage follows it within the limits, off the pose), then a
        jerk-limited trajectory stage (Ruckig,
        :class:`~elbowroom.control.hardware.HardwareStage`) turns the joint command
        into the next state of a trajectory within the position, speed,
        acceleration and jerk limits (``max_jerk``); a Ruckig error or a state that
        could not stop inside the limits follows the stage's certified stop (flag
        ``"hardware_fallback"``). ``StepResult.q`` and the margins are the executed
        command's. False: the commands of the method and the speed guard as they are.

    Online input contract
    ---------------------
    ``step(pose, obstacles, t=None)``: ``obstacles`` is an array of points
    (K, 3) or segments (K, 2, 3), an :class:`ObstacleFrame` (with timestamp and
    confidence), or ``None`` (no new frame this cycle). ``t`` is the step's time,
    s (default: the step count times ``dt``).

    - Missing or stale frame (``None``, or a timestamp older than
      ``obstacle_timeout``): the last good obstacle set is held
      (``"obstacles_held"``) until it is older than ``obstacle_timeout``; then
      the step is ``stale``: the arm-angle target is frozen (the filter glides to
      it, no jump) and the margins are computed against the last known set.
    - Garbage elements (NaN/Inf, beyond ``max_range``, at the origin, low
      confidence, malformed shapes) are dropped and counted; an empty set is
      valid (nothing to avoid).
    - Target pose unreachable or malformed: the step reports it and returns the
      last safe command (``ok=False``); it raises only with ``strict=True`` or at
      the very first step, when no safe command exists yet (use :meth:`reset`
      with the measured joints to provide one).
    - Time: ``t`` must increase; a reversed or repeated ``t`` is rejected
      (``"time_reversed"``, the last command is held). The filter runs at the
      nominal ``dt``; an interval off by more than 50 % is flagged ``"dt_jitter"``.
    - Joint speeds: with ``speed_guard`` the arm-angle step is shortened (and the
      filter state set to the shortened value) so that every joint stays within
      its speed limit, flagged ``"speed_limited"``. Where holding the arm angle is
      already too fast for the new pose (near a shoulder or wrist singularity),
      the nearest arm angle within 0.05 rad that is within the limits is taken;
      speed demanded by the target pose at every such angle cannot be removed by
      the arm angle and is reported the same way.

    Examples
    --------
    >>> from elbowroom import Robot, SafetyVolume
    >>> av = Avoider(Robot.iiwa7(), dt=0.06, pole=0.2, safety=SafetyVolume(0.1, 0.2))
    >>> pose = np.array([[-1.0, 0, 0, 0.5], [0, 1, 0, -0.2], [0, 0, -1, 0.2], [0, 0, 0, 1]])
    >>> res = av.step(pose, np.empty((0, 3)))
    >>> res.ok, res.imminent, res.alpha_f
    (True, False, 0.0)
    """

    METHODS = METHODS

    def __init__(
        self,
        robot: Robot,
        dt: float,
        pole: float,
        safety: SafetyVolume,
        method: str = "paper",
        *,
        preferred: float = 0.0,
        config: int = _k.ELBOW_UP,
        initial_alpha: float | None = None,
        strict: bool = False,
        obstacle_timeout: float = OBSTACLE_TIMEOUT,
        max_range: float = MAX_RANGE,
        min_confidence: float = 0.0,
        drop_origin: bool = True,
        speed_guard: bool = True,
        whole_arm: bool = False,
        latency=None,
        required_margin: float = REQUIRED_MARGIN,
        joint_margin: float = 0.0,
        arc_tol: float = 1e-4,
        max_alpha_rate: float | None = None,
        max_alpha_accel: float | None = None,
        report_configs: bool = False,
        target_inset: float = TARGET_INSET,
        lookahead: float = LOOKAHEAD,
        singularity_margin: float = SINGULARITY_MARGIN,
        return_pole: float | None = RETURN_POLE,
        hardware_stage: bool = True,
    ) -> None:
        settings = {k: v for k, v in locals().items() if k not in ("self", "robot")}
        if not isinstance(robot, Robot):
            raise InputError(f"robot: expected a Robot, got {type(robot).__name__}")
        self.robot = robot
        self._set(self._build(robot, settings), settings)
        # Compiled step geometry (numba, a dependency), else the numpy reference with a
        # FallbackWarning; compiled (or loaded from numba's cache) here, not in a step.
        self._fast = _fastgeom.get_backend("auto").warmup()
        if self._fast.name == "numpy":
            warn_fallback("Avoider.step")
        self.reset()
        self.warmup()

    def warmup(self) -> float:
        """Compile (or load from numba's cache) every kernel :meth:`step` can reach.

        The constructor calls it; so does :meth:`configure` when the method changes.
        A twin of the avoider runs a short synthetic run through every path of the
        step (:mod:`~elbowroom.control.warmup`); this avoider's state is untouched.
        Afterwards the first step costs what any step costs.

        Returns
        -------
        float
            The seconds it took (about 0.1-0.5 s with numba's cache filled, tens of
            seconds the first time after an installation: ``elbowroom warmup``).
        """
        from .warmup import warm_up

        return warm_up(self)

    # ------------------------------------------------------------------ settings
    @staticmethod
    def _build(robot: Robot, s: dict) -> dict:
        """Validate the settings ``s`` (:class:`AvoiderSettings`) and build the step's
        parts (raises InputError naming the field)."""
        st = AvoiderSettings.validated(s)
        dt, config, strict = st.dt, st.config, st.strict
        arm: ArmAngleMethod
        if st.method == "exact":
            arm = ExactMethod(
                robot, st.safety, dt=dt, pole=st.pole, preferred=st.preferred, config=config,
                strict=strict, max_range=st.max_range, plan_acceleration=st.hardware_stage,
                **st.exact_options(),
            )  # fmt: skip
        elif st.method == "paper":
            arm = PaperMethod(st.preferred)
        else:
            arm = HoldMethod(st.preferred)
        stage = st.hardware_stage
        public = {name: getattr(st, name) for name in _PUBLIC}
        return {
            **public,
            "initial": st.initial_alpha,
            "_arm": arm,
            "_inputs": InputReader(
                dt, strict, st.obstacle_timeout, st.max_range, st.min_confidence, st.drop_origin
            ),
            "_guard": SpeedGuard(robot, dt, config),
            "_accel": AccelGuard(robot, dt, config) if stage else None,
            "_stage": HardwareStage(robot, dt, arrive_in_cycle=True) if stage else None,
            "_filter": CriticallyDampedFilter(st.pole, dt, st.initial_alpha),
            "_compensator": _compensator(st.latency),
        }

    def _set(self, parts: dict, settings: dict) -> None:
        """Install validated parts; the public attributes mirror the settings."""
        self._arm: ArmAngleMethod = parts.pop("_arm")
        self._inputs: InputReader = parts.pop("_inputs")
        self._guard: SpeedGuard = parts.pop("_guard")
        self._inputs.compensator = parts.pop("_compensator")
        self._accel: AccelGuard | None = parts.pop("_accel")
        self._stage: HardwareStage | None = parts.pop("_stage")
        self._last_target: np.ndarray | None = None
        self._last_target2: np.ndarray | None = None
        self._last_target3: np.ndarray | None = None
        self._alphas = (0.0, 0.0)  # the last two commanded arm angles (hardware stage)
        self.filter: CriticallyDampedFilter = parts.pop("_filter")
        self._initial = parts.pop("initial")
        for name, value in parts.items():
            setattr(self, name, value)
        self._settings = settings

    @property
    def settings(self) -> dict:
        """The constructor's settings (all but ``robot``), as given."""
        return dict(self._settings)

    def configure(self, **changes) -> None:
        """Change settings during a run, atomically.

        Every change is validated first, together with the unchanged settings; on
        any error (:class:`~elbowroom.errors.ConfigError` naming ``avoider.<field>``
        and the value) the avoider is left exactly as it was. The run state (filter
        state, last command, obstacle memory, clock; the method's own state when the
        method stays) is kept; a new ``dt`` or ``pole`` continues the filter from its
        current state.

        >>> from elbowroom import Robot, SafetyVolume
        >>> av = Avoider(Robot.iiwa7(), dt=0.01, pole=1.0, safety=SafetyVolume(0.1, 0.2))
        >>> av.configure(pole=5.0)
        >>> av.pole
        5.0
        >>> av.configure(pole=-1.0)
        Traceback (most recent call last):
        ...
        elbowroom.errors.ConfigError: avoider.pole: must be > 0, got -1.0
        """
        unknown = sorted(set(changes) - set(self._settings))
        if unknown:
            raise ConfigError(
                f"avoider.{unknown[0]}", f"unknown setting (value {changes[unknown[0]]!r})"
            )
        merged = {**self._settings, **changes}
        try:
            parts = self._build(self.robot, merged)
        except InputError as exc:
            field, _, message = str(exc).partition(": ")
            raise ConfigError(f"avoider.{field}", message) from exc
        old_settings_latency = self._settings["latency"]
        old_arm, old_inputs, old_guard, state = (
            self._arm,
            self._inputs,
            self._guard,
            self.filter.state,
        )
        old_accel, old_stage = self._accel, self._stage
        old_targets = (self._last_target, self._last_target2, self._last_target3)
        old_alphas = self._alphas
        self._set(parts, merged)
        self._alphas = old_alphas
        self.filter.load(state)
        self._inputs.adopt(old_inputs)
        if merged["latency"] is old_settings_latency:
            self._inputs.compensator = old_inputs.compensator  # keep its velocity track
        self._guard.last_q = old_guard.last_q
        if self._stage is not None:
            if old_stage is not None and old_stage.dt == self._stage.dt:
                self._stage, self._accel = old_stage, old_accel
                self._last_target, self._last_target2, self._last_target3 = old_targets
            elif old_guard.last_q is not None:
                # The stage starts at rest at the last command.
                self._stage.reset(self._clip(old_guard.last_q))
                self._accel.push(old_guard.last_q)
                self._last_target = old_guard.last_q.copy()
                self._last_target2 = self._last_target3 = None
        if type(self._arm) is type(old_arm):
            self._arm.adopt(old_arm)
        else:
            self.warmup()

    # ------------------------------------------------------------------ run state
    @property
    def _last_q(self) -> np.ndarray | None:
        """The last safe command, rad (None before the first step)."""
        return self._guard.last_q

    def _remember(self, q: np.ndarray | None) -> None:
        self._guard.last_q = q
        if self._accel is not None and q is None:
            self._accel.push(None)
        if isinstance(self._arm, ExactMethod):
            self._arm.last_q = q

    def reset(self, alpha: float | None = None, *, q_measured=None) -> None:
        """Start a new run.

        Parameters
        ----------
        alpha : float, optional
            Filter at rest at this arm angle (default: the initial arm angle).
        q_measured : array, shape (7,), optional
            The robot's measured joints on resume: the filter is set at rest at
            their arm angle and they become the last safe command, so the first
            command continues from them (no teleport). Their configuration must be
            the avoider's.
        """
        self._arm.reset()
        self._inputs.reset()
        if self._inputs.compensator is not None:
            self._inputs.compensator.reset()
        self._remember(None)
        self._last_alpha_c: float | None = None
        self._last_target = self._last_target2 = self._last_target3 = None
        if self._stage is not None:
            self._stage = HardwareStage(self.robot, self.dt, arrive_in_cycle=True)
        if q_measured is not None:
            q = as_float_array(q_measured, "q_measured", (7,))
            if q.shape != (7,):
                raise InputError(f"q_measured: expected shape (7,), got {q.shape}")
            cfg = int(self.robot.config(q))
            if cfg != self.config:
                raise InputError(
                    f"q_measured: configuration {cfg} differs from the avoider's {self.config}"
                )
            a = float(self.robot.arm_angle(q))
            self.filter.reset(a)
            self._alphas = (a, a)
            self._remember(q.copy())
            self._last_alpha_c = a
            if self._stage is not None:
                self._stage.reset(self._clip(q))  # the robot at rest at its joints
                self._last_target = q.copy()
                self._accel.push(q)
            return
        a = self._initial if alpha is None else finite_scalar(alpha, "alpha")
        self.filter.reset(a)
        self._alphas = (a, a)

    # ------------------------------------------------------------------ step
    def step(self, pose, obstacles, t: float | None = None, *, preview=None) -> StepResult:
        """One control cycle: target pose and current obstacles -> command.

        Parameters
        ----------
        pose : array, shape (4, 4)
            Target flange (or TCP) pose in the base frame.
        obstacles : array (K, 3) points or (K, 2, 3) segments, ObstacleFrame, or None
            Base frame, m; K may be 0; None means no new measurement this cycle.
            Capsules and spheres: an :class:`ObstacleFrame` with ``radius``.
        t : float, optional
            Time of this step, s (must increase); default: steps times ``dt``.
        preview : array, shape (H, 4, 4), optional
            Exact method: the task's next target poses, ``dt`` apart (``preview[0]``
            is the next step's pose), when the robot's trajectory is planned ahead.
            Near a shoulder or wrist singularity the step then keeps only arm angles
            from which the planned poses can be followed within the joint speed
            limits over the next PREVIEW_HORIZON s (flag ``"previewed"`` when that
            moved the command). A malformed preview is ignored (``"bad_preview"``;
            raised with ``strict``). The human arms' motion stays unknown.
        """
        t0 = time.perf_counter()
        flags: list[str] = []
        inputs = self._inputs
        now = inputs.advance_time(t, flags)
        if now is None:
            return self._hold(flags, t0)
        try:
            pose = inputs.pose(pose)
        except InputError:
            if self.strict or self._last_q is None:
                raise
            inputs.done(now, counted=False)
            return self._hold([*flags, "bad_pose"], t0)
        obst = inputs.obstacles_at(obstacles, now, flags)
        segs = obst.segments

        robot = self.robot
        geom = robot.geometry
        sv = self.safety
        fast = self._fast
        flange = robot._flange(pose)
        rows = flange.tolist()  # for the speed guard
        g = fast.paper_step_geometry(
            geom, flange, self.preferred, self.config, segs, sv.r_min, sv.r_max,
            self._arm.side_hint, obst.radius,
        )  # fmt: skip
        if g.status == _k.IKStatus.UNREACHABLE:
            if self.strict or self._last_q is None:
                # No safe command to hold yet: raise with the solver's message.
                robot.ik(pose, self.preferred, self.config)
            inputs.done(now, counted=False)
            return self._hold([*flags, "ik_failed", "unreachable"], t0, advance_filter=True)
        alpha_prev = self.filter.state.y1
        ctx = StepContext(pose, flange, segs, obst.stale, g, self._last_alpha_c, flags, obst.radius)
        out = self._arm.step(ctx, self.filter)
        self._last_alpha_c = out.alpha_c
        alpha_f = self._arm.refine(ctx, self.filter, alpha_prev, out.alpha_f, preview)
        q, status = fast.ik(geom, flange, alpha_f, self.config)
        guard = self._guard
        # Unwrapped, and its speed and position checks in the same pass (valid while the
        # command is this q_checked: a guard or the stage replaces it by another array).
        q, checks = guard.screen(q)
        q_checked = q
        if self.speed_guard and self._last_q is not None and status != _k.IKStatus.UNREACHABLE:
            alpha_f, q, status, limited = guard.limit(
                self.filter, rows, alpha_prev, alpha_f, q, status,
                None if checks is None else checks[0],
            )  # fmt: skip
            if limited:
                flags.append("speed_limited")
        accel = self._accel
        if accel is not None and accel.active and status != _k.IKStatus.UNREACHABLE:
            # The commanded arm angles (not the filter's state: a method may restart the
            # filter from rest, the commands keep their speed).
            a1, a2 = self._alphas
            alpha_f, q, status, limited, within = accel.limit(
                self.filter, rows, a1, a2, alpha_f, q, status, guard.continuous, guard.last_q
            )
            if limited:
                flags.append("accel_limited")
            if not within:
                flags.append("accel_demanded")  # by the pose at every arm angle near
        ok = status != _k.IKStatus.UNREACHABLE
        if not ok:
            flags.append("ik_failed")
            if self.strict:
                robot.ik(pose, alpha_f, self.config)
            qa = self._last_q if self._last_q is not None else np.asarray(g.q)
            if self._stage is not None:
                qa = self._execute(self._last_target if self._last_target is not None else qa,
                                   flags)  # fmt: skip
                self._remember(qa)
        else:
            if status != _k.IKStatus.OK:
                flags.append("singular")
            qa = np.asarray(q)
            mine = checks is not None and qa is q_checked
            if (
                self.speed_guard
                and self._last_q is not None
                and not (checks[1] if mine else guard.within(qa))
            ):
                # No arm angle reaches the pose within the speed limits this step:
                # approach it at the limits, never jump, and say the pose is not tracked.
                qa = guard.toward(qa)
                ok = False
                flags.append("catching_up")
            if self._stage is not None:
                qa = self._execute(qa, flags)
                self._alphas = (alpha_f, self._alphas[0])
            self._remember(qa)
        if not (checks[2] if checks is not None and qa is q_checked else
                guard.inside_position_limits(qa)):  # fmt: skip
            flags.append("outside_joint_limits")  # never silent: the robot would stop
        inputs.done(now)
        margin, clearance = self._margins(qa, segs, obst.radius)
        feasible, offending, fixed = out.feasible, out.offending, math.inf
        if self.whole_arm and segs.shape[0]:
            feasible, offending, fixed = self._fixed_links(flange, obst, out, flags)
        return StepResult._trusted(
            q=qa.copy(),
            alpha_c=out.alpha_c,
            alpha_f=alpha_f,
            d_mc=out.d_mc,
            imminent=out.imminent,
            p_c=np.asarray(g.p_c, dtype=float),
            p_col=np.asarray(out.p_col, dtype=float),
            solid=out.solid,
            margin=margin,
            clearance=clearance,
            status=int(status),
            ok=ok,
            feasible=feasible,
            stale=obst.stale,
            dropped=obst.dropped,
            flags=tuple(flags),
            offending=offending,
            alternatives=out.alternatives,
            fixed_margin=fixed,
            latency=inputs.latency,
            compute_time=time.perf_counter() - t0,
        )

    def _clip(self, q) -> np.ndarray:
        """``q`` (7,) clipped into the joint limits (the stage's start must lie inside)."""
        return np.clip(np.asarray(q, dtype=float), self.robot.lower, self.robot.upper)

    def _execute(self, target: np.ndarray, flags: list) -> np.ndarray:
        """The hardware stage's next state towards the joint command ``target`` (7,):
        the executed command (shape (7,)). The first command starts the stage at rest
        there; the target velocity is the commands' backward difference."""
        stage = self._stage
        target = np.asarray(target, dtype=float)
        last, last2, last3 = self._last_target, self._last_target2, self._last_target3
        self._last_target, self._last_target2, self._last_target3 = target.copy(), last, last2
        # The acceleration guard bounds the command stream (the stage's input), not the
        # stage's output: a lag of the stage does not feed back into the arm angle.
        self._accel.push(target)
        if last is None or stage._state is None:
            q0 = self._clip(target)
            stage.reset(q0)
            return q0
        dt = self.dt
        if last2 is None or last3 is None:
            res = stage.step(target, (target - last) * (1.0 / dt))
        else:
            # Velocity and acceleration at the target of the cubic through the last four
            # commands (third-order backward differences). Measured on sinusoids at 50 ms
            # (peak accelerations 0.5-0.8 of the limits, periods 0.6-2 s): the stage then
            # passes through the commands to 1e-8 rad; with the first-order velocity alone
            # it lags up to 0.14 rad, with the second-order pair up to 0.38 rad.
            # (follow_cubic: step_cubic's differences in plain floats, bitwise equal, and
            # only the positions of its StageResult; _follow_own reuses the lists of the
            # three commands before, which are this avoider's own unchanged copies.)
            q, ok = stage._follow_own(self._last_target, last, last2, last3)  # own copies
            if not ok:
                flags.append("hardware_fallback")
            return q
        if not res.ok:
            flags.append("hardware_fallback")
        return res.q

    def _fixed_links(self, flange, obst, out, flags) -> tuple[bool, int, float]:
        """Feasibility, offending element and smallest margin with the fixed links
        (``whole_arm``): the wrist-flange link and the payload at the target flange."""
        m = fixed_link_margins_at_flange(
            self.robot, flange, obst.segments, obst.radius, self.safety.r_min
        )
        both = m.margin
        k = int(np.argmin(both))
        if both[k] >= 0.0:
            return out.feasible, out.offending, float(both[k])
        if np.min(m.wrist) < 0.0:
            flags.append("wrist_contact")
        if np.min(m.tool) < 0.0:
            flags.append("tool_contact")
        return False, out.offending if out.offending >= 0 else k, float(both[k])

    def _margins(self, q, segs, radius=None) -> tuple[float, float]:
        """Smallest segment margin and clearance of ``segs`` (radii ``radius`` (K,) or
        None) at the joints ``q`` (7,), m."""
        sv = self.safety
        return self._fast.margins(self.robot.geometry, q, segs, sv.r_min, sv.r_max, radius)

    def _hold(self, flags, t0, advance_filter=False) -> StepResult:
        """Report and keep the last safe command (there is one: checked by the callers)."""
        q = self._last_q
        if q is None:
            raise InputError("step: no safe command to hold yet; call reset(q_measured=...)")
        if advance_filter:
            self.filter.step(self.filter.state.x1)
        if self._stage is not None and self._last_target is not None:
            # The robot has speed: the stage brings it to the held command smoothly.
            q = self._execute(self._last_target, flags)
            self._remember(q)
        af = float(self.filter.state.y1)
        pts = _k.key_points(self.robot.geometry, q)
        margin, clearance = self._margins(q, self._inputs.obstacles, self._inputs.radius)
        return StepResult(
            q=q.copy(), alpha_c=float(self.filter.state.x1), alpha_f=af, d_mc=0.0,
            imminent=False, p_c=pts[1].copy(), p_col=pts[1].copy(), solid=SOLID_NONE,
            margin=margin, clearance=clearance, status=int(_k.IKStatus.UNREACHABLE),
            ok=False, feasible=False, stale=False, dropped=0, flags=tuple(flags),
            compute_time=time.perf_counter() - t0,
        )  # fmt: skip


def _compensator(latency):
    """The latency compensator a setting names (None: off); raises InputError."""
    if latency is None:
        return None
    if isinstance(latency, str):
        from ..io.latency import LatencyCompensator

        return LatencyCompensator(latency)  # its own error names the mode
    if callable(getattr(latency, "compensate", None)) and callable(getattr(latency, "reset", None)):
        return latency
    raise InputError(
        "latency: expected None, 'predict', 'inflate', 'none' or an object with"
        f" compensate(frame, now) and reset(), got {type(latency).__name__}"
    )
