"""Values of input channels as the driver gives them, turned into the channel's symbols and rates.

A Rotation input's derivative is its angular velocity w (dR/dt = [w]x R); a Frame's is a twist (v, w).
Frames are given as a 4x4 matrix or as position + quaternion (x, y, z, qx, qy, qz, qw).
"""

from __future__ import annotations

import numpy as np

from .context import InputChannel
from .errors import SpecError


def _skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def quaternion_matrix(qx: float, qy: float, qz: float, qw: float) -> np.ndarray:
    q = np.array([qw, qx, qy, qz], dtype=float)
    norm = np.linalg.norm(q)
    if norm == 0.0:
        raise SpecError("a quaternion must not be zero")
    w, x, y, z = q / norm
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def _array(value, name: str, what: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise SpecError(f"input {name!r}: the {what} must be numbers, got {value!r}") from None
    if not np.all(np.isfinite(array)):
        raise SpecError(f"input {name!r}: the {what} has a non-finite number")
    return array


def _rotation(value, name: str) -> np.ndarray:
    r = _array(value, name, "value")
    if r.shape == (4,):
        return quaternion_matrix(*r)
    if r.shape != (3, 3):
        raise SpecError(f"input {name!r}: a Rotation is a 3x3 matrix or a quaternion (qx, qy, qz, qw)")
    return r


def _frame(value, name: str) -> tuple[np.ndarray, np.ndarray]:
    f = _array(value, name, "value")
    if f.shape == (4, 4):
        return f[:3, :3], f[:3, 3]
    if f.shape == (7,):
        return quaternion_matrix(*f[3:]), f[:3]
    raise SpecError(f"input {name!r}: a Frame is a 4x4 matrix or position + quaternion (7 numbers)")


def input_components(channel: InputChannel, value, derivative=None) -> tuple[np.ndarray, np.ndarray]:
    """(values, rates) of the channel's symbols, column-major like the channel's graph."""
    name, kind = channel.name, channel.type_name
    size = channel.default.size
    if kind == "Rotation":
        r = _rotation(value, name)
        w = np.zeros(3) if derivative is None else _vector(derivative, name, 3)
        return r.reshape(-1, order="F"), (_skew(w) @ r).reshape(-1, order="F")
    if kind == "Frame":
        r, p = _frame(value, name)
        t = np.zeros(6) if derivative is None else _vector(derivative, name, 6)
        values = np.hstack([r, p[:, None]]).reshape(-1, order="F")
        rates = np.hstack([_skew(t[3:]) @ r, t[:3, None]]).reshape(-1, order="F")
        return values, rates
    values = _vector(value, name, size)
    rates = np.zeros(size) if derivative is None else _vector(derivative, name, size)
    return values, rates


def _vector(value, name: str, size: int) -> np.ndarray:
    array = _array(value, name, "value").reshape(-1)
    if array.size != size:
        raise SpecError(f"input {name!r}: expected {size} number(s), got {array.size}")
    return array
