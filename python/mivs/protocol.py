"""The paper's task geometry: desired poses, start offsets, and the Section V-A starts.

A start is an offset of the desired pose in its own camera frame, 'tx ty tz rx ry
rz' (m, deg; ``geometry.pose_from_offset``). ``look_at_start`` builds the starts of
[DM11, Sec. VI-A]: a camera at a position looking at a point of the plane, turned
about its optical axis.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from ._numbers import is_real
from ._validate import as_choice
from .geometry import pose_from_offset
from .sim.common import DRAPE_RELIEF, SCENES
from .sim.planar import fronto_parallel_pose

__all__ = ["PAPER_TASKS", "desired_pose", "look_at_start", "parse_start", "view_centre"]


def parse_start(text) -> tuple[float, ...]:
    """'tx ty tz rx ry rz' (m, deg) -> 6 floats; raises ValueError naming --start."""
    parts = text.replace(",", " ").split() if isinstance(text, str) else text
    try:
        values = tuple(float(p) for p in parts)
    except (TypeError, ValueError):
        raise ValueError(f"start: expected 6 numbers 'tx ty tz rx ry rz', got {text!r}") from None
    if len(values) != 6 or not all(math.isfinite(v) for v in values):
        raise ValueError(f"start: expected 6 finite numbers 'tx ty tz rx ry rz', got {text!r}")
    return values


def desired_pose(distance: float, tilt_deg: float = 0.0, scene: str = "plane") -> np.ndarray:
    """w_T_cd of a task: ``distance`` above the surface (its mean for the drape), looking
    straight down, then turned by ``tilt_deg`` about its own x axis (a plane seen obliquely)."""
    as_choice(scene, "scene", SCENES)
    if not (is_real(tilt_deg) and abs(tilt_deg) < 90.0):
        raise ValueError(f"tilt: expected an angle in (-90, 90) deg, got {tilt_deg!r}")
    height = distance + (DRAPE_RELIEF / 2 if scene == "drape" else 0.0)
    w_T_cd = fronto_parallel_pose(height)
    return pose_from_offset(w_T_cd, [0.0, 0.0, 0.0, tilt_deg, 0.0, 0.0]) if tilt_deg else w_T_cd


def view_centre(w_T_c: np.ndarray) -> tuple[float, float]:
    """Where the optical axis of w_T_c meets the plane z = 0 (world x, y)."""
    c, d = w_T_c[:3, 3], w_T_c[:3, 2]
    if d[2] * c[2] >= 0:
        raise ValueError("tilt: the optical axis does not meet the plane")
    p = c - c[2] / d[2] * d
    return float(p[0]), float(p[1])


def look_at_start(distance, position, rz_deg, target=(0.0, 0.0), w_T_cd=None) -> tuple[float, ...]:
    """Start offset (camera frame of the desired pose, m and deg) of a camera at
    ``position`` (world, m) looking at ``target`` on the plane, turned by ``rz_deg``
    about its optical axis: the protocol of [DM11, Sec. VI-A]. The desired pose is
    ``w_T_cd``, by default fronto-parallel at ``distance``."""
    c = _point(position, 3, "position")
    if not c[2] > 0.0:
        raise ValueError(f"position: expected a camera above the plane (z > 0), got {c.tolist()}")
    if not is_real(rz_deg):
        raise ValueError(f"rz: expected a finite angle in degrees, got {rz_deg!r}")
    aim = _point(target, 2, "target")
    cd_T_w = np.linalg.inv(fronto_parallel_pose(distance) if w_T_cd is None else w_T_cd)
    return start_offset(cd_T_w, c, rz_deg, aim)


def start_offset(cd_T_w: np.ndarray, c: np.ndarray, rz_deg: float, aim: np.ndarray) -> tuple[float, ...]:
    """``look_at_start`` without its checks, the desired pose inverted by the caller
    (``grid_tasks`` makes tens of thousands of starts of one desired pose)."""
    z = np.array([aim[0], aim[1], 0.0]) - c
    z /= np.linalg.norm(z)
    x = _cross((0.0, -1.0, 0.0), z.tolist())  # not zero: z points down
    x /= np.linalg.norm(x)
    y = _cross(z.tolist(), x.tolist())
    a = math.radians(rz_deg)
    rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    w_T_c = np.eye(4)
    w_T_c[:3, :3] = np.stack([x, y, z], axis=1) @ rz
    w_T_c[:3, 3] = c
    cd_T_c = cd_T_w @ w_T_c
    rvec = cv2.Rodrigues(cd_T_c[:3, :3])[0].ravel()
    return tuple(float(v) for v in np.concatenate([cd_T_c[:3, 3], np.degrees(rvec)]))


def _cross(a, b) -> np.ndarray:
    """a x b of two 3-vectors, the products and differences of ``np.cross`` in its order
    (the same bits), without its per-call axis handling (~10x the arithmetic's time)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _point(values, n: int, name: str) -> np.ndarray:
    try:
        out = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        out = np.zeros(0)
    if out.shape != (n,) or not np.isfinite(out).all():
        raise ValueError(f"{name}: expected {n} finite coordinates (m), got {values!r}")
    return out


#: Start offsets of the Section V-A tasks, chosen to have the paper's initial
#: errors with the camera looking at (or near) the target centre (docs/results.md).
PAPER_TASKS = {
    "nominal": look_at_start(1.0, (0.12, -0.12, 1.05), 8.0),
    "lights": look_at_start(1.0, (-0.10, 0.12, 1.06), 12.0),
    "spotlight": look_at_start(1.0, (0.25, 0.22, 1.12), 16.0),
    "occlusion": look_at_start(1.0, (-0.24, -0.22, 1.12), -18.0),
    "drape": look_at_start(1.0, (0.20, -0.15, 1.12), 18.0),
}
