"""Rigid-body helpers: the twist exponential and pose errors (4x4 ``a_T_b`` arrays)."""

from __future__ import annotations

import math

import numpy as np

from ._validate import as_pose, as_vector6

__all__ = ["expm_twist", "pose_error", "pose_from_offset", "rotation_angle_deg"]

_SMALL_ANGLE = 1e-9


def _hat(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def expm_twist(v) -> np.ndarray:
    """expm of the twist v = (vx, vy, vz, wx, wy, wz) as a 4x4 transform.

    A camera moving with v for dt goes to ``w_T_c @ expm_twist(v * dt)``.
    """
    return _expm(as_vector6(v, "twist", "(vx, vy, vz, wx, wy, wz)"))


_EYE3 = np.eye(3)
_EYE3.flags.writeable = False


def _expm(v) -> np.ndarray:
    """expm_twist without the check of v (the servo loop's, whose twists are checked finite).
    Runs once per iteration of every servo loop, so it avoids NumPy's per-call overheads
    (np.eye, np.linalg.norm) where that gives the same numbers: sqrt(w . w) is the norm."""
    v = np.asarray(v, dtype=float).reshape(6)
    w = v[3:]
    th = math.sqrt(w.dot(w))
    k = _hat(w)
    if th < _SMALL_ANGLE:
        r = _EYE3 + k
        vm = _EYE3 + 0.5 * k
    else:
        sin = np.sin(th)
        a = sin / th
        b = (1.0 - np.cos(th)) / th**2
        c = (th - sin) / th**3
        r = _EYE3 + a * k + b * k @ k
        vm = _EYE3 + b * k + c * k @ k
    t = np.eye(4)
    t[:3, :3] = r
    t[:3, 3] = vm @ v[:3]
    return t


def rotation_angle_deg(r: np.ndarray) -> float:
    """Angle of a rotation matrix, degrees."""
    c = (float(np.trace(r)) - 1.0) / 2.0
    c = 1.0 if c > 1.0 else -1.0 if c < -1.0 else c  # np.clip's value, NaN kept, without its call
    return float(np.degrees(np.arccos(c)))


def _rotation_vector(r: np.ndarray) -> np.ndarray:
    """The rotation vector (rad) of a rotation matrix: its axis times its angle."""
    angle = np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1))
    axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    if angle < 1e-12:
        return 0.5 * axis
    return angle * axis / (2 * np.sin(angle))


def pose_error(w_T_c: np.ndarray, w_T_cd: np.ndarray) -> tuple[float, float]:
    """(translation norm in m, rotation angle in deg) between current and desired pose."""
    return _pose_error(as_pose(w_T_c, "w_T_c"), as_pose(w_T_cd, "w_T_cd"))


def _pose_error(w_T_c: np.ndarray, w_T_cd: np.ndarray) -> tuple[float, float]:
    """pose_error without the checks of the poses (the servo loop's, whose poses are checked finite)."""
    return _relative_error(np.linalg.inv(w_T_cd) @ w_T_c)


def _relative_error(cd_T_c: np.ndarray) -> tuple[float, float]:
    """(|t|, angle in deg) of a relative pose; |t| = sqrt(t . t) of a contiguous copy of the
    column, as np.linalg.norm computes it."""
    t = cd_T_c[:3, 3].ravel(order="K")
    return math.sqrt(t.dot(t)), rotation_angle_deg(cd_T_c[:3, :3])


def pose_from_offset(w_T_cd: np.ndarray, offset) -> np.ndarray:
    """Pose at ``offset`` = (tx, ty, tz, rx, ry, rz) from the desired one, in its frame.

    Translations in metres, rotations in degrees (a rotation vector), applied as
    w_T_c = w_T_cd @ [R(r), t].
    """
    o = as_vector6(offset, "offset", "(tx, ty, tz, rx, ry, rz)")
    t = expm_twist(np.concatenate([np.zeros(3), np.radians(o[3:])]))
    t[:3, 3] = o[:3]
    return as_pose(w_T_cd, "w_T_cd") @ t
