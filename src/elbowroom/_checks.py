"""Argument validation at the public boundary (inner kernels skip checks)."""

from __future__ import annotations

import math

import numpy as np

from .errors import InputError

# A homogeneous transform's rotation part must be orthonormal to this tolerance.
# 1e-6 admits poses built in single precision (PyBullet, ROS float32 messages)
# while rejecting matrices that are plainly not rotations.
ORTHONORMAL_TOL = 1e-6
#: Coordinates beyond this (m) are rejected as garbage: no robot cell is 1000 km wide,
#: and the bound keeps squares of coordinates far from float overflow.
MAX_COORDINATE = 1e6
#: dtype kinds taken as numbers: floats, signed and unsigned integers. Booleans, complex
#: numbers, strings and Python objects are refused: ``np.asarray(x, float)`` would turn
#: True into 1.0, drop an imaginary part, or parse the string "0.001".
NUMERIC_KINDS = "fiu"
_KIND_NAMES = {
    "b": "booleans",
    "c": "complex numbers",
    "U": "strings",
    "S": "bytes",
    "O": "Python objects",
    "M": "datetimes",
    "m": "timedeltas",
    "V": "records",
}


def numeric_array(value: object, name: str) -> np.ndarray:
    """``value`` as a float64 array of real numbers (any shape); InputError otherwise."""
    if value is None:
        raise InputError(f"{name}: expected an array of numbers, got None")
    if isinstance(value, str | bytes):
        raise InputError(f"{name}: expected a float array, got {type(value).__name__}")
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:  # e.g. ragged nested lists
        raise InputError(f"{name}: expected a float array, got {type(value).__name__}") from exc
    if raw.dtype.kind not in NUMERIC_KINDS:
        what = _KIND_NAMES.get(raw.dtype.kind, str(raw.dtype))
        raise InputError(f"{name}: expected real numbers, got {what} (dtype {raw.dtype})")
    return raw.astype(np.float64, copy=False)


def _real_scalar(value: object, name: str) -> float:
    """A real number: not a bool, a string or bytes (which ``float()`` would accept)."""
    if isinstance(value, bool | np.bool_ | str | bytes):
        raise InputError(f"{name}: expected a number, got {value!r}")
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected a number, got {value!r}") from exc


def as_float_array(value: object, name: str, tail: tuple[int, ...]) -> np.ndarray:
    """Coerce ``value`` to a finite float64 array of shape ``(..., *tail)``.

    Raises
    ------
    InputError
        If the trailing shape differs from ``tail`` or an entry is NaN or infinite.
    """
    arr = numeric_array(value, name)
    nt = len(tail)
    if arr.ndim < nt or arr.shape[arr.ndim - nt :] != tail:
        want = "(..., " + ", ".join(str(t) for t in tail) + ")" if nt else "scalar or array"
        raise InputError(f"{name}: expected shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.size(arr) - np.count_nonzero(np.isfinite(arr)))
        raise InputError(f"{name}: contains {bad} non-finite value(s) (NaN or Inf)")
    return arr


def joint_trajectory(value: object, name: str, min_samples: int) -> np.ndarray:
    """Coerce ``value`` to a finite float64 array of joint vectors, shape (N, 7) with
    N >= ``min_samples``.

    Raises
    ------
    InputError
        As :func:`as_float_array`, or if it is not 2-D or has fewer samples.
    """
    q = as_float_array(value, name, (7,))
    if q.ndim != 2 or len(q) < min_samples:
        raise InputError(f"{name}: expected shape (N, 7) with N >= {min_samples}, got {q.shape}")
    return q


def as_pose(value: object, name: str = "pose") -> np.ndarray:
    """Coerce to homogeneous transforms of shape ``(..., 4, 4)`` and check them."""
    pose = as_float_array(value, name, (4, 4))
    bottom = pose[..., 3, :]
    if np.any(np.abs(bottom - np.array([0.0, 0.0, 0.0, 1.0])) > ORTHONORMAL_TOL):
        raise InputError(f"{name}: last row must be [0, 0, 0, 1]")
    if np.any(np.abs(pose[..., :3, 3]) > MAX_COORDINATE):
        raise InputError(f"{name}: translation beyond {MAX_COORDINATE:g} m")
    rot = pose[..., :3, :3]
    if np.any(np.abs(rot) > 1.0 + ORTHONORMAL_TOL):
        raise InputError(f"{name}: rotation part is not orthonormal (an entry exceeds 1)")
    err = np.abs(np.swapaxes(rot, -1, -2) @ rot - np.eye(3)).max(initial=0.0)
    if err > ORTHONORMAL_TOL:
        raise InputError(
            f"{name}: rotation part is not orthonormal (max |R^T R - I| = {err:.3g},"
            f" tolerance {ORTHONORMAL_TOL:g})"
        )
    det = np.linalg.det(rot)
    if np.any(det < 0.0):
        raise InputError(f"{name}: rotation part has determinant -1 (a reflection)")
    return pose


def positive_scalar(value: object, name: str, *, allow_zero: bool = False) -> float:
    """A finite float > 0 (or >= 0 with ``allow_zero``); not a bool or a string."""
    x = _real_scalar(value, name)
    if not math.isfinite(x):  # (a float: math's test, not numpy's ~1 us scalar call)
        raise InputError(f"{name}: must be finite, got {x}")
    if x < 0.0 or (x == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise InputError(f"{name}: must be {bound}, got {x}")
    return x


def finite_scalar(value: object, name: str) -> float:
    """A finite float; not a bool or a string."""
    x = _real_scalar(value, name)
    if not math.isfinite(x):  # (a float: math's test, not numpy's ~1 us scalar call)
        raise InputError(f"{name}: must be finite, got {x}")
    return x
