"""Renders of a run on the real iiwa model (PyBullet's TinyRenderer, headless): scene
images at chosen samples (:func:`render_real`) and an animation (:func:`real_animation`).
The robot's meshes at the replay's achieved posture, the human arms as capsules, and the
nearest pair of points between them."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._atomic import atomic_path
from .._checks import positive_scalar
from ..errors import InputError
from ..kinematics.robot import Robot
from .replay import (
    ARM_RADIUS,
    SUBSTEPS,
    _obstacle_names,
    _present,
    load_run,
    replay,
    resolve_joints,
)

__all__ = ["real_animation", "render_real"]


def _scene_frames(run, iterations, *, capsule_radius, robot, substeps, width, height):
    """Yield (iteration, caption, rgb) for the achieved postures at the given iterations."""
    from . import _bullet

    radius = positive_scalar(capsule_radius, "capsule_radius")
    record, robot, _ = load_run(run, robot)
    q_cmd, _ = resolve_joints(record, robot)
    n = len(q_cmd)
    its = [int(i) for i in np.atleast_1d(np.asarray(iterations))]
    bad = [i for i in its if not 0 <= i < n]
    if bad:
        raise InputError(f"iterations: expected indices in [0, {n - 1}], got {bad}")
    if not its:
        return
    last = max(its) + 1
    rep = replay(q_cmd[:last], record.dt, robot, capsule_radius=radius, substeps=substeps)
    obstacles = np.asarray(record.obstacles, dtype=float)
    names = _obstacle_names(record, obstacles.shape[1] if obstacles.ndim == 4 else 0)
    if obstacles.ndim == 4:
        obstacles, _ = _present(obstacles)
    with _bullet.Scene(radius, visual=True) as scene:
        scene.add_floor()
        for i in its:
            scene.reset(rep.q[i])
            caption = f"iteration {i}, t = {record.t[i]:.2f} s"
            if obstacles.ndim == 4 and obstacles.shape[1]:
                scene.set_obstacles(obstacles[i])
                dist, on_a, on_b = scene.distances()
                li, ki = np.unravel_index(int(np.argmin(dist)), dist.shape)
                scene.mark(on_a[li, ki], on_b[li, ki])
                caption += (
                    f"   nearest: {_bullet.LINK_NAMES[li]} - {names[ki]},"
                    f" {dist[li, ki] * 1e3:.0f} mm"
                )
            yield i, caption, scene.render(width, height)


def _captioned(rgb: np.ndarray, caption: str) -> np.ndarray:
    """The image with a caption strip below it (matplotlib Agg), uint8 (H', W, 3)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    h, w = rgb.shape[:2]
    strip = 28
    dpi = 100
    fig = Figure(figsize=(w / dpi, (h + strip) / dpi), dpi=dpi)
    ax = fig.add_axes((0, strip / (h + strip), 1, h / (h + strip)))
    ax.imshow(rgb)
    ax.set_axis_off()
    fig.text(0.01, 0.5 * strip / (h + strip), caption, va="center", fontsize=9)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    img = np.asarray(canvas.buffer_rgba())[..., :3]
    return np.ascontiguousarray(img)


def render_real(
    run,
    iterations,
    out_dir,
    *,
    capsule_radius: float = ARM_RADIUS,
    robot: Robot | None = None,
    substeps: int = SUBSTEPS,
    width: int = 800,
    height: int = 600,
) -> list[Path]:
    """Scene images of the URDF robot at given iterations (PyBullet TinyRenderer, headless).

    The robot's meshes at the achieved posture of the replay, the human arms as
    capsules and the nearest pair of points (red spheres) between them.

    Parameters
    ----------
    run : RunRecord, path or scenario name (see :func:`load_run`)
    iterations : int or sequence of int
        Sample indices.
    out_dir : path
        Writes ``real_<iteration>.png`` there.

    Returns
    -------
    list of Path
    """
    import imageio.v3 as iio

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, caption, rgb in _scene_frames(
        run,
        iterations,
        capsule_radius=capsule_radius,
        robot=robot,
        substeps=substeps,
        width=width,
        height=height,
    ):
        path = out / f"real_{i:04d}.png"
        with atomic_path(path) as tmp:
            iio.imwrite(tmp, _captioned(rgb, caption), extension=".png")
        paths.append(path)
    return paths


def real_animation(
    run,
    path,
    stride: int = 10,
    *,
    capsule_radius: float = ARM_RADIUS,
    robot: Robot | None = None,
    substeps: int = SUBSTEPS,
    width: int = 480,
    height: int = 360,
    fps: float = 10.0,
) -> Path:
    """An animation (GIF, or MP4 with imageio-ffmpeg) of every ``stride``-th sample.

    Same scene as :func:`render_real`. The format follows ``path``'s suffix.
    """
    import imageio.v2 as imageio

    if not isinstance(stride, int | np.integer) or stride < 1:
        raise InputError(f"stride: expected an integer >= 1, got {stride!r}")
    path = Path(path)
    if path.suffix.lower() not in (".gif", ".mp4"):
        raise InputError(f"path: expected a .gif or .mp4 file name, got {str(path)!r}")
    record, robot, _ = load_run(run, robot)
    frames = [
        _captioned(rgb, caption)
        for _, caption, rgb in _scene_frames(
            record,
            range(0, record.n_steps, int(stride)),
            capsule_radius=capsule_radius,
            robot=robot,
            substeps=substeps,
            width=width,
            height=height,
        )
    ]
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        if path.suffix.lower() == ".gif":
            imageio.mimsave(tmp, frames, duration=1.0 / fps, loop=0)
        else:
            imageio.mimsave(tmp, frames, fps=fps)
    return path
