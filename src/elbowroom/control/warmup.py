r"""No compilation in the loop: run every path of the step once, outside the loop.

numba compiles a kernel (or loads it from its on-disk cache) on the first call with
each new combination of argument types. :func:`warm_up` makes that happen at
construction: it runs a *twin* of the avoider (same robot and settings, its own
state) through a short synthetic run that reaches every kernel the step can call:

* the paper step's geometry and margins, with no obstacle, with a point and with
  segments, the obstacle crossing the elbow (Algorithm 1 imminent);
for the avoider's method (:meth:`~elbowroom.control.avoider.Avoider.configure` warms
up again when the method changes):

* the exact method's feasible sets, the rate bound, the escape (an obstacle that
  makes the current arm angle infeasible), the configurations report;
* the preview check (poses passing near a wrist singularity, with a preview: the
  batch IK and the backward recursion);
* the speed guard (a pose jump that must be limited), an unreachable pose (the hold);
* the exact method's foresight: a second part of the run keeps one element closing
  on the elbow, so the predictor's window fills and the candidates are scored; its
  predictor and stop candidates are also called directly
  (:func:`~elbowroom.control.foresight.warm_foresight`) with both layouts of the fit.

The run is made :data:`WARMUP_PASSES` times, each with a fresh twin: the first loads
the kernels, the second finds the processor's caches warm for the step's own code
and data. The twins' results are discarded; the avoider itself is untouched.
Afterwards the first step of a run costs what any step costs (``benchmarks``:
"first step").
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import ElbowroomError

__all__ = ["WARMUP_STEPS", "warm_up"]

#: Steps of the synthetic run: enough for the filter to move the arm angle and for
#: the preview's horizon to pass the singularity.
WARMUP_STEPS = 24
#: Passes of the synthetic run, each with a fresh twin. The first loads (or compiles)
#: every kernel: numba's cache is megabytes read and linked, which leaves the
#: processor's caches full of the loading. The second runs the step's code and data in
#: the steady state, so the avoider's first step finds them warm. Measured on the paper
#: experiment (exact method, fresh processes, warm numba cache): first step 710-880 us
#: against a median step of 380-470 us with one pass, 340-500 us with two; the second
#: pass adds about 50 ms to the construction.
WARMUP_PASSES = 2
#: Steps of the synthetic run's second part, one element closing on the elbow
#: (the foresight's predictor needs FORESEE_MIN_FRAMES frames of one element count).
STEADY_STEPS = 20

#: The synthetic run's base posture (rad): an ordinary iiwa posture in front of the
#: robot, with the wrist near its singularity (q6 small) for the preview path.
_Q0 = np.array([0.2, 0.7, 0.1, -1.3, 0.2, 0.04, 0.0])


def _run(twin, robot) -> None:
    """The synthetic run (module docstring) on ``twin``; errors of single steps are
    part of the run (an unreachable pose with ``strict``) and ignored."""
    n = WARMUP_STEPS
    t = np.linspace(0.0, 1.0, n + 8)
    qs = _Q0 + np.outer(np.sin(2.0 * np.pi * t), [0.05, 0.03, 0.0, 0.04, 0.05, -0.08, 0.05])
    poses = robot.fk(qs)
    kp = robot.key_points(qs)
    elbow = kp[:, 1]
    wrist = kp[:, 2]
    side = np.cross(wrist - kp[:, 0], [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    far = poses[0].copy()
    far[:3, 3] = [3.0, 0.0, 0.5]  # beyond reach
    for i in range(n):
        mode = i % 6
        if mode == 0:
            obst = np.empty((0, 3))
        elif mode == 1:
            obst = elbow[i][None] + 0.05 * side[i][None]  # one point at the elbow
        elif mode == 2:  # segments crossing the upper arm and the forearm
            mid = 0.5 * (elbow[i] + wrist[i])
            obst = np.stack([
                np.stack([elbow[i] - 0.3 * side[i], elbow[i] + 0.3 * side[i]]),
                np.stack([mid - 0.3 * side[i], mid + 0.3 * side[i]]),
            ])  # fmt: skip
        elif mode == 3:  # a person's arm near, but not on, the elbow
            obst = np.stack([np.stack([elbow[i] + 0.15 * side[i], wrist[i] + 0.2 * side[i]])])
        else:
            obst = np.stack([np.stack([elbow[i] + 0.6 * side[i], elbow[i] + 0.7 * side[i]])])
        pose = poses[i]
        if i == n - 3:
            pose = poses[(i + n // 2) % n]  # a jump: the speed guard limits it
        elif i == n - 2:
            pose = far
        _step(twin, pose, obst, poses[i + 1 : i + 8])
    # A person's forearm closing on the elbow at a steady element count: the exact
    # method's foresight fills its predictor's window and scores its candidates, so
    # that path has run too before the first step.
    twin.reset()
    for i in range(STEADY_STEPS):
        k = i % n
        s = 0.3 - 0.25 * i / STEADY_STEPS
        obst = np.stack([np.stack([elbow[k] + s * side[k], wrist[k] + (s + 0.05) * side[k]])])
        _step(twin, poses[k], obst, poses[k + 1 : k + 8])


def _step(twin, pose, obst, preview) -> None:
    """One step of the synthetic run; its errors (an unreachable pose with ``strict``)
    are part of the run."""
    try:
        twin.step(pose, obst, preview=preview)
    except ElbowroomError:
        pass


def warm_up(avoider) -> float:
    """Compile or load every kernel ``avoider.step`` can reach; returns the seconds taken.

    Parameters
    ----------
    avoider : Avoider
        Left untouched: a twin with the same robot and settings runs the synthetic
        run (module docstring).
    """
    from .avoider import Avoider

    t0 = time.perf_counter()
    robot = avoider.robot
    settings = avoider.settings
    if avoider.method == "exact":  # once, before the passes (they leave the caches warm)
        from .foresight import warm_foresight

        warm_foresight()
    for _ in range(WARMUP_PASSES):
        twin = Avoider.__new__(Avoider)
        twin.robot = robot
        twin._set(Avoider._build(robot, settings), settings)
        twin._fast = avoider._fast
        twin.reset()
        _run(twin, robot)
    return time.perf_counter() - t0
