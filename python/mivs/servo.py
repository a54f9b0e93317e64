"""The servo loop shared by every method: render -> law -> velocity -> move.

``servo_loop`` is independent of the scene: it takes a ``render(w_T_c)``
function and a control law object with ``velocity(image)``, and moves an ideal
(kinematic) camera by w_T_c <- w_T_c @ expm(v dt). Scenes with their own
actuation (the MuJoCo gantry) pass a ``move`` function instead.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .geometry import expm_twist, pose_error

__all__ = ["ServoResult", "StopRule", "servo_loop", "trajectory_metrics"]


@dataclass(frozen=True)
class StopRule:
    """When a task stops.

    Converged: the pose error is below (``tol_t`` m, ``tol_r`` deg), or the
    velocity norm has stayed below ``tol_v`` for ``patience`` iterations.
    Failed: ``max_iter`` reached, a non-finite velocity, or a singular law.
    """

    max_iter: int = 300
    tol_t: float = 1e-4
    tol_r: float = 0.01
    tol_v: float = 0.0
    patience: int = 10

    def __post_init__(self) -> None:
        if int(self.max_iter) < 1:
            raise ValueError(f"max_iter: expected >= 1, got {self.max_iter}")
        for name in ("tol_t", "tol_r", "tol_v"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"{name}: expected a finite value >= 0, got {value}")


@dataclass
class ServoResult:
    """What one positioning task did, one entry per iteration."""

    converged: bool = False
    reason: str = ""
    poses: list = field(default_factory=list)  # w_T_c before each iteration's move
    errors_t: list = field(default_factory=list)  # m
    errors_r: list = field(default_factory=list)  # deg
    velocities: list = field(default_factory=list)
    costs: list = field(default_factory=list)
    ms_render: list = field(default_factory=list)
    ms_kernel: list = field(default_factory=list)

    @property
    def iterations(self) -> int:
        return len(self.velocities)

    @property
    def final_error(self) -> tuple[float, float]:
        return self.errors_t[-1], self.errors_r[-1]

    @property
    def initial_error(self) -> tuple[float, float]:
        return self.errors_t[0], self.errors_r[0]


def servo_loop(render, law, w_T_c0, w_T_cd, *, dt=1.0, stop=None, move=None, cost=None) -> ServoResult:
    """Runs one positioning task.

    Parameters
    ----------
    render : callable
        ``render(w_T_c) -> image`` (H, W) in [0, 255].
    law : object
        Has ``velocity(image) -> (6,)`` (e.g. MIServo, PhotometricServo).
    w_T_c0, w_T_cd : ndarray (4, 4)
        Initial and desired camera poses (the desired one is used only to
        measure the error and the convergence criterion).
    dt : float
        Time for which each velocity is applied (s).
    stop : StopRule, optional
    move : callable, optional
        ``move(w_T_c, v, dt) -> w_T_c``; the ideal ``w_T_c @ expm(v dt)`` by default.
    cost : callable, optional
        ``cost(image) -> float`` recorded each iteration (MI or SSD).

    Returns
    -------
    ServoResult
        A diverged or stalled task is a normal result with ``converged=False``
        and its ``reason``.
    """
    stop = stop or StopRule()
    move = move or (lambda pose, v, h: pose @ expm_twist(v * h))
    res = ServoResult()

    def record(pose):
        et, er = pose_error(pose, w_T_cd)
        res.poses.append(pose)
        res.errors_t.append(et)
        res.errors_r.append(er)
        return et < stop.tol_t and er < stop.tol_r

    pose = np.array(w_T_c0, dtype=float)
    if record(pose):
        res.converged, res.reason = True, "pose error below tolerance"
        return res
    slow = 0
    for _ in range(stop.max_iter):
        t0 = time.perf_counter()
        image = render(pose)
        t1 = time.perf_counter()
        try:
            v = np.asarray(law.velocity(image), dtype=float)
        except np.linalg.LinAlgError as exc:
            res.reason = f"singular control law: {exc}"
            return res
        res.ms_render.append(1e3 * (t1 - t0))
        res.ms_kernel.append(1e3 * (time.perf_counter() - t1))
        if cost is not None:
            res.costs.append(float(cost(image)))
        if not np.isfinite(v).all():
            res.reason = "non-finite velocity"
            return res
        res.velocities.append(v)
        pose = move(pose, v, dt)
        if record(pose):
            res.converged, res.reason = True, "pose error below tolerance"
            return res
        slow = slow + 1 if np.linalg.norm(v) < stop.tol_v else 0
        if slow >= stop.patience:
            res.converged, res.reason = True, "velocity below tolerance"
            return res
    res.reason = "iteration limit"
    return res


def trajectory_metrics(positions, goal) -> tuple[float, float]:
    """(path length in m, integral in m^2 of the distance to the straight line to the goal).

    The trajectory metrics of [DM11, Sec. VI-A]: ``positions`` (T, 3) are the
    camera centres, ``goal`` (3,) the desired one. The integral is over the
    path's arc length of the distance from each point to the segment from the
    first position to the goal (trapezoidal rule).
    """
    p = np.asarray(positions, dtype=float).reshape(-1, 3)
    g = np.asarray(goal, dtype=float).reshape(3)
    if len(p) < 2:
        return 0.0, 0.0
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    a, d = p[0], g - p[0]
    dd = float(d @ d)
    s = np.clip(((p - a) @ d) / dd, 0.0, 1.0) if dd > 0 else np.zeros(len(p))
    dist = np.linalg.norm(p - (a + s[:, None] * d), axis=1)
    return float(seg.sum()), float(np.sum(0.5 * (dist[1:] + dist[:-1]) * seg))
