"""The servo loop shared by every method: render -> law -> velocity -> move.

``servo_loop`` is independent of the scene: it takes a ``render(w_T_c)``
function and a control law object with ``velocity(image)``, and moves an ideal
(kinematic) camera by w_T_c <- w_T_c @ expm(v dt). Scenes with their own
actuation (the MuJoCo gantry) pass a ``move`` function instead.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from ._numbers import is_whole
from ._validate import as_count, as_flag, as_nonnegative, as_pose, as_positive, as_real
from .geometry import _expm, _pose_error, _relative_error, _rotation_vector

__all__ = ["Safety", "ServoResult", "Status", "StopRule", "TaskStopped", "servo_loop", "trajectory_metrics"]


class Status(StrEnum):
    """How a servo loop ended (``ServoResult.status``); ``ServoResult.reason`` says it in words."""

    TOLERANCE = "tolerance"  # the pose error fell below the tolerance (stop_on_success)
    AT_REST = "at rest"  # the camera stopped moving (converged or a local optimum)
    ITERATION_LIMIT = "iteration limit"
    DIVERGED = "diverged"  # the error grew beyond StopRule.max_error_t
    STALLED = "stalled"  # the stall rule of a sweep
    LEFT_WORKSPACE = "left the workspace"
    STOPPED = "stopped"  # a TaskStopped from the scene (joint limit) or the law (features lost)
    LAW_FAILURE = "law failure"  # the law's failure rule (e.g. MI collapse)
    SINGULAR = "singular"  # the law's linear system had no solution
    NON_FINITE = "non-finite"  # a velocity, cost or pose that is NaN or inf


class TaskStopped(RuntimeError):
    """Raised by a scene's ``move`` to end a task; its message is the reason and
    ``pose`` where the camera stopped (None: where it was before the move)."""

    def __init__(self, reason: str, pose=None) -> None:
        super().__init__(reason)
        self.pose = pose


def _norm(x: np.ndarray) -> float:
    """Euclidean norm that does not overflow for finite inputs near the float limit: sqrt(y . y)
    of y = x / max|x|, as np.linalg.norm computes it, without its call."""
    m = float(np.abs(x).max())
    return m * math.sqrt((y := x / m).dot(y)) if m > 0 else 0.0


@dataclass(frozen=True)
class Safety:
    """What a loop that commands a robot must enforce.

    Velocities are saturated by scaling the whole twist, so its direction is
    kept, until ``|(vx, vy, vz)| <= max_linear`` (m/s) and ``|(wx, wy, wz)| <=
    max_angular`` (rad/s). The camera centre must stay inside ``workspace``,
    ((xmin, xmax), (ymin, ymax), (zmin, zmax)) in the world frame, if given.
    """

    max_linear: float = float("inf")
    max_angular: float = float("inf")
    workspace: tuple | None = None

    def __post_init__(self) -> None:
        for name in ("max_linear", "max_angular"):
            if not as_real(value := getattr(self, name), name, "a value > 0 (inf allowed)") > 0:
                raise ValueError(f"{name}: expected a value > 0, got {value}")
        if self.workspace is not None:
            try:
                box = np.asarray(self.workspace, dtype=float)
            except (TypeError, ValueError):
                box = np.zeros(0)
            if box.shape != (3, 2) or np.isnan(box).any() or not (box[:, 0] < box[:, 1]).all():
                raise ValueError("workspace: expected ((xmin, xmax), (ymin, ymax), (zmin, zmax)) with each min < max "
                                 f"(m, world frame; inf allowed), got {self.workspace!r}")

    def saturate(self, v: np.ndarray) -> tuple[np.ndarray, bool]:
        """(v scaled to the limits, whether it was scaled)."""
        lin, ang = _norm(v[:3]), _norm(v[3:])
        scale = min(1.0, self.max_linear / lin if lin > 0 else 1.0, self.max_angular / ang if ang > 0 else 1.0)
        return (v * scale, True) if scale < 1.0 else (v, False)

    def inside(self, position) -> bool:
        if self.workspace is None:
            return True
        return all(lo <= p <= hi for p, (lo, hi) in zip(position, self.workspace, strict=True))


@dataclass(frozen=True)
class StopRule:
    """When a task stops, and whether it converged.

    The loop stops as soon as the pose error is below (``tol_t`` m, ``tol_r``
    deg) when ``stop_on_success`` is set, or when the camera is at rest: the
    displacement of one iteration below (``rest_t`` m, ``rest_r`` deg) for
    ``patience`` iterations in a row. It converged if its final pose error is
    below (``tol_t``, ``tol_r``). Failures: ``max_iter``, a non-finite or
    singular law, or a ``TaskStopped`` from the scene (joint limit, workspace)
    or the ``check`` hook (MI collapse). With ``stall_window`` > 0 the task also
    stops ("stalled") when neither the translation nor the rotation error has
    fallen by ``stall_progress`` (a fraction) over the last ``stall_window``
    iterations: an evaluation rule for sweeps, where it ends the runs that creep
    or wander long before ``max_iter`` (it reads the true pose, so a controller
    never uses it).
    """

    max_iter: int = 300
    tol_t: float = 1e-4
    tol_r: float = 0.01
    stop_on_success: bool = True
    rest_t: float = 0.0
    rest_r: float = 0.0
    patience: int = 10
    max_error_t: float = float("inf")  # fail ("diverged") as soon as the error exceeds it (m)
    stall_window: int = 0  # iterations; 0: no stall rule
    stall_progress: float = 0.01

    def __post_init__(self) -> None:
        if not is_whole(self.max_iter) or self.max_iter < 1:
            raise ValueError(f"max_iter: expected a positive integer, got {self.max_iter!r}")
        as_count(self.patience, "patience")
        as_flag(self.stop_on_success, "stop_on_success")
        if not is_whole(self.stall_window) or self.stall_window < 0:
            raise ValueError(f"stall_window: expected a whole number >= 0 of iterations, got {self.stall_window!r}")
        if not as_real(self.max_error_t, "max_error_t", "a value > 0 (m, inf allowed)") > 0:  # NaN never compares
            raise ValueError(f"max_error_t: expected a value > 0 (m, inf allowed), got {self.max_error_t!r}")
        if not 0.0 <= as_real(self.stall_progress, "stall_progress", "a fraction in [0, 1)") < 1.0:
            raise ValueError(f"stall_progress: expected a fraction in [0, 1), got {self.stall_progress}")
        for name in ("tol_t", "tol_r", "rest_t", "rest_r"):
            as_nonnegative(getattr(self, name), name)

    def success(self, et: float, er: float) -> bool:
        return et < self.tol_t and er < self.tol_r

    def stalled(self, errors_t, errors_r) -> bool:
        """Whether the last stall_window iterations cut neither error by stall_progress."""
        w = int(self.stall_window)
        if w == 0 or len(errors_t) <= w:
            return False
        keep = 1.0 - self.stall_progress
        return errors_t[-1] > keep * errors_t[-1 - w] and errors_r[-1] > keep * errors_r[-1 - w]


@dataclass
class ServoResult:
    """What one positioning task did: per pose (iterations + 1 entries) the pose and
    its error, per iteration the velocity, cost and timings."""

    converged: bool = False
    reason: str = ""
    status: Status | None = None  # how the loop ended; None while it runs
    poses: list = field(default_factory=list)  # w_T_c, initial pose first
    errors_t: list = field(default_factory=list)  # m
    errors_r: list = field(default_factory=list)  # deg
    velocities: list = field(default_factory=list)
    costs: list = field(default_factory=list)
    ms_render: list = field(default_factory=list)
    ms_kernel: list = field(default_factory=list)
    events: dict = field(default_factory=dict)  # e.g. {"switch_iteration": 12}

    @property
    def iterations(self) -> int:
        return len(self.velocities)

    @property
    def final_error(self) -> tuple[float, float]:
        return self.errors_t[-1], self.errors_r[-1]

    @property
    def initial_error(self) -> tuple[float, float]:
        return self.errors_t[0], self.errors_r[0]

    def error_components(self, w_T_cd: np.ndarray) -> np.ndarray:
        """(iterations + 1, 6): translation (m) and rotation vector (deg) of cd_T_c."""
        out = []
        for pose in self.poses:
            cd_T_c = np.linalg.inv(w_T_cd) @ pose
            out.append(np.concatenate([cd_T_c[:3, 3], np.degrees(_rotation_vector(cd_T_c[:3, :3]))]))
        return np.array(out)


def servo_loop(render, law, w_T_c0, w_T_cd, *, dt=1.0, stop=None, move=None, cost=None,
               check=None, progress=None, safety=None) -> ServoResult:
    """Runs one positioning task: render -> law -> velocity -> move, until a stop rule.

    Parameters
    ----------
    render : callable
        ``render(w_T_c) -> image`` (H, W) in [0, 255].
    law : object
        Has ``velocity(image) -> (6,)`` (MIServo, PhotometricServo, ...).
    w_T_c0, w_T_cd : ndarray (4, 4)
        Initial and desired camera poses (the desired one only measures errors).
    dt : float
        Time for which each velocity is applied (s).
    stop : StopRule, optional
    move : callable, optional
        ``move(w_T_c, v, dt) -> w_T_c``, ideal ``w_T_c @ expm(v dt)`` by default;
        a scene raises ``TaskStopped`` to end the task (e.g. a joint limit).
    cost : callable, optional
        ``cost(image) -> float`` recorded each iteration (MI or SSD).
    check : callable, optional
        ``check(image, v, cost) -> str | None``: a reason to fail the task now.
    progress : callable, optional
        ``progress(iteration, error_t, error_r)`` after every iteration.
    safety : Safety, optional
        Velocity saturation and workspace; ``events["saturated_iterations"]``
        counts the saturated velocities.

    Returns
    -------
    ServoResult
        A diverged or stalled task is a normal result, ``converged=False`` with
        its ``reason``.
    """
    stop = StopRule() if stop is None else stop
    safety = Safety() if safety is None else safety
    if not isinstance(stop, StopRule):
        raise ValueError(f"stop: expected a StopRule, got {stop!r}")
    if not isinstance(safety, Safety):
        raise ValueError(f"safety: expected a Safety, got {safety!r}")
    if not callable(getattr(law, "velocity", None)):
        raise ValueError(f"law: expected an object with velocity(image), got {law!r}")
    for name, f in (("render", render), ("move", move), ("cost", cost), ("check", check), ("progress", progress)):
        if f is not None and not callable(f):
            raise ValueError(f"{name}: expected a function, got {f!r}")
    dt = as_positive(dt, "dt")
    w_T_cd = as_pose(w_T_cd, "w_T_cd")
    move = move or (lambda pose, v, h: pose @ _expm(v * h))
    res = ServoResult()
    res.events["saturated_iterations"] = 0

    cd_T_w = np.linalg.inv(w_T_cd)

    def record(pose):
        et, er = _relative_error(cd_T_w @ pose)
        res.poses.append(np.array(pose, dtype=float))
        res.errors_t.append(et)
        res.errors_r.append(er)
        return stop.stop_on_success and stop.success(et, er)

    def finish(status, reason):
        res.status = status
        res.reason = reason
        res.converged = stop.success(*res.final_error)
        return res

    pose = np.array(as_pose(w_T_c0, "w_T_c0"), dtype=float)
    if record(pose):
        return finish(Status.TOLERANCE, "pose error below tolerance")
    still = 0
    for _ in range(stop.max_iter):
        t0 = time.perf_counter()
        image = render(pose)
        t1 = time.perf_counter()
        try:
            v = np.asarray(law.velocity(image), dtype=float)
        except np.linalg.LinAlgError as exc:
            return finish(Status.SINGULAR, f"singular control law: {exc}")
        except TaskStopped as exc:  # e.g. a feature-based law without features
            return finish(Status.STOPPED, str(exc))
        if v.shape != (6,):  # a law of the user's (mivs.laws.register) that returns something else
            raise ValueError(f"law: velocity(image) must return (vx, vy, vz, wx, wy, wz), got shape {v.shape}")
        res.ms_render.append(1e3 * (t1 - t0))
        res.ms_kernel.append(1e3 * (time.perf_counter() - t1))
        c = float(cost(image)) if cost is not None else float("nan")
        if cost is not None:
            res.costs.append(c)
        if not np.isfinite(v).all():
            return finish(Status.NON_FINITE, "non-finite velocity")
        if cost is not None and not np.isfinite(c):
            return finish(Status.NON_FINITE, "non-finite cost")
        v, saturated = safety.saturate(v)
        res.events["saturated_iterations"] += int(saturated)
        if check is not None:
            reason = check(image, v, c)
            if reason:
                return finish(Status.LAW_FAILURE, reason)
        res.velocities.append(v)
        with np.errstate(over="ignore"):
            if not np.isfinite(v * dt).all():  # the step overflows: no pose to move to
                return finish(Status.NON_FINITE, "non-finite pose")
        try:
            with np.errstate(over="ignore", invalid="ignore"):  # checked just below
                new_pose = move(pose, v, dt)
        except TaskStopped as exc:
            if exc.pose is not None:
                record(exc.pose)
            return finish(Status.STOPPED, str(exc))
        if not np.isfinite(new_pose).all():
            return finish(Status.NON_FINITE, "non-finite pose")
        step_t, step_r = _pose_error(new_pose, pose)
        pose = new_pose
        if record(pose):
            return finish(Status.TOLERANCE, "pose error below tolerance")
        if not safety.inside(pose[:3, 3]):
            return finish(Status.LEFT_WORKSPACE, "left the workspace")
        if res.errors_t[-1] > stop.max_error_t:
            return finish(Status.DIVERGED, "diverged")
        if stop.stalled(res.errors_t, res.errors_r):
            return finish(Status.STALLED, f"stalled (error down by < {100 * stop.stall_progress:g} % "
                          f"in {stop.stall_window} iterations)")
        if progress is not None:
            progress(res.iterations, res.errors_t[-1], res.errors_r[-1])
        still = still + 1 if (step_t < stop.rest_t and step_r < stop.rest_r) else 0
        if still >= stop.patience:
            ok = stop.success(*res.final_error)
            reason = "at rest within tolerance" if ok else "at rest outside tolerance (local optimum)"
            return finish(Status.AT_REST, reason)
    res = finish(Status.ITERATION_LIMIT, "iteration limit")
    if res.converged:
        res.reason = "within tolerance at the iteration limit"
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
