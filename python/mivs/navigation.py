"""Visual-path navigation across modalities [DM11, Sec. V-B, Fig. 8].

Learning: the camera follows a path over the MAP and records reference images
with their poses. Navigation: the same gantry over the SATELLITE image of the
same area, at the same scale, runs one MI servo task per reference image and
switches to the next one when it is at rest (small motion per iteration for a
few iterations, a criterion computed from the velocity, never from the true
pose), converging on the last one.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ._validate import as_bins, as_choice, as_count, as_positive
from .camera import CameraIntrinsics
from .geometry import pose_error
from .global_mi import GlobalMIServo
from .mi import MIServo
from .photometric import PhotometricServo
from .servo import Status, StopRule, servo_loop
from .sim.planar import fronto_parallel_pose
from .sim.session import task_scene
from .tasks import TaskConfig, _texture_array

__all__ = ["NavigationConfig", "learn_path", "path_positions", "run_navigation"]

PATHS = ("line", "square", "circle")
#: The most reference images a path takes (more is a mistake in its size or spacing).
MAX_REFERENCES = 10_000
NAVIGATION_METHODS = ("mi", "ssd", "mi-global")
RENDERERS = ("planar", "mujoco")


@dataclass
class NavigationConfig:
    learn_texture: object = "map_mediterranean"
    texture: object = "satellite_mediterranean"
    path: str = "line"  # line | square | circle | a file of "x y" lines (m)
    method: str = "mi"  # mi | ssd | mi-global (the global MI search at the first reference, then mi)
    renderer: str = "planar"
    width_m: float = 2.4
    height: float = 1.0  # flight height above the surface (m)
    spacing: float = 0.05  # between reference images (m)
    size: float = 0.5  # path length (line), side (square) or diameter (circle), m
    # Multimodal MI is far flatter than the map's own H* predicts: a larger gain (10 Newton
    # steps of H* per second-period) and 16 bins (a smaller offset of MI's maximum) made the
    # shipped pair converge; the paper gives no values for this experiment.
    gain: float = 250.0
    dt: float = 0.04
    bins: int = 16
    max_iter_per_reference: int = 150
    max_iter_last: int = 600
    rest_t: float = 2e-5  # switch when the motion per iteration stays below these
    rest_r: float = 2e-3
    patience: int = 5
    tol_t: float = 0.05  # a navigation converged if its last pose is within this of the last reference
    tol_r: float = 2.0

    def validate(self) -> NavigationConfig:
        """Raises ValueError naming the first bad setting (run_navigation calls it)."""
        as_choice(self.method, "method", NAVIGATION_METHODS)
        as_choice(self.renderer, "renderer", RENDERERS)
        for name in ("learn_texture", "texture"):
            _texture_array(getattr(self, name), name)
        for name in ("width_m", "height", "spacing", "gain", "dt", "tol_t", "tol_r"):
            as_positive(getattr(self, name), name)
        for name in ("max_iter_per_reference", "max_iter_last", "patience"):
            as_count(getattr(self, name), name)
        as_bins(self.bins)
        StopRule(rest_t=self.rest_t, rest_r=self.rest_r)  # finite and >= 0
        path_positions(self)
        return self


def path_positions(cfg: NavigationConfig) -> np.ndarray:
    """(n, 2) positions (m) of the reference images on the plane, spacing cfg.spacing."""
    if cfg.path not in PATHS:
        p = Path(str(cfg.path))
        if not p.is_file():
            raise ValueError(f"path: expected {', '.join(PATHS)} or a file of 'x y' lines, got {cfg.path!r}")
        try:
            pts = np.loadtxt(p, ndmin=2)
        except ValueError:
            raise ValueError(f"path: {p} is not a file of 'x y' lines") from None
        if pts.shape[1] != 2 or len(pts) < 2 or not np.isfinite(pts).all():
            raise ValueError(f"path: {p} must hold at least two finite 'x y' lines")
        return _resample(pts, cfg.spacing, "path")
    s = as_positive(cfg.size, "size")
    if cfg.path == "line":
        corners = np.array([[-s / 2, 0.0], [s / 2, 0.0]])
    elif cfg.path == "square":
        h = s / 2
        corners = np.array([[-h, -h], [h, -h], [h, h], [-h, h], [-h, -h]])
    else:
        a = np.linspace(0, 2 * np.pi, 181)
        corners = np.stack([s / 2 * np.cos(a), s / 2 * np.sin(a)], 1)
    return _resample(corners, cfg.spacing, "size")


def _resample(pts: np.ndarray, spacing: float, length: str) -> np.ndarray:
    """``pts`` every ``spacing`` m; ``length``: the setting that made the path this long."""
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(2, int(round(s[-1] / as_positive(spacing, "spacing"))) + 1)
    if n > MAX_REFERENCES:
        raise ValueError(f"{length}, spacing: a path of {s[-1]:.3g} m every {spacing:g} m needs {n} reference "
                         f"images, more than {MAX_REFERENCES}")
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, pts[:, 0]), np.interp(t, s, pts[:, 1])], 1)


def _scene(cfg: NavigationConfig, name: str, camera: CameraIntrinsics):
    """A task scene (planar or MuJoCo, no perturbation) over cfg.learn_texture or cfg.texture."""
    task = TaskConfig(texture=_texture_array(getattr(cfg, name), name), renderer=cfg.renderer, width_m=cfg.width_m)
    return task_scene(task, task.texture_image(), camera)


def learn_path(cfg: NavigationConfig, camera: CameraIntrinsics):
    """Reference images over the learning texture: (poses, images)."""
    positions = path_positions(cfg)
    scene = _scene(cfg, "learn_texture", camera)
    try:
        half = np.array([scene.scene.width_m, scene.scene.height_m]) / 2.0
        off = np.flatnonzero((np.abs(positions) > half + 1e-9).any(axis=1))  # a path along the edge is on it
        if off.size:
            x, y = positions[off[0]]
            raise ValueError(f"path: a reference image at ({x:.2f}, {y:.2f}) m is beyond the map "
                             f"(|x| <= {half[0]:.2f}, |y| <= {half[1]:.2f} m)")
        poses = [fronto_parallel_pose(cfg.height, x, y) for x, y in positions]
        images = [scene.reference(p) for p in poses]
    finally:
        scene.close()
    return poses, images


def run_navigation(cfg: NavigationConfig, progress=None, on_start=None) -> dict:
    """Learns the path on one texture and replays it on the other; a JSON-ready summary
    with ``"trajectory"`` (camera centres) and per-reference records. ``on_start()`` once the
    first reference's law is built; ``progress(k, n, error_m)`` after each reference."""
    cfg.validate()
    camera = CameraIntrinsics.from_fovy(60.0, 320, 240)
    poses, refs = learn_path(cfg, camera)
    scene = _scene(cfg, "texture", camera)
    records, trajectory, overlays = [], [], []
    try:
        pose = scene.start(poses[0])
        trajectory.append(pose[:3, 3].copy())
        for k, (goal, ref) in enumerate(zip(poses, refs, strict=True)):
            last = k == len(poses) - 1
            if cfg.method == "ssd":
                law = PhotometricServo(ref, camera, depth=cfg.height, gain=cfg.gain)
            else:
                law = MIServo(ref, camera, depth=cfg.height, bins=cfg.bins, gain=cfg.gain)
                if cfg.method == "mi-global" and k == 0:  # where the camera may start anywhere
                    law = GlobalMIServo(ref, camera, depth=cfg.height, gain=cfg.gain, fine=law, dt=cfg.dt)
            if k == 0 and on_start is not None:
                on_start()
            stop = StopRule(max_iter=cfg.max_iter_last if last else cfg.max_iter_per_reference, tol_t=0.0,
                            tol_r=0.0, stop_on_success=False, rest_t=cfg.rest_t, rest_r=cfg.rest_r,
                            patience=cfg.patience)
            res = servo_loop(scene.render, law, pose, goal, dt=cfg.dt, stop=stop, move=scene.move)
            pose = res.poses[-1]
            trajectory.extend(p[:3, 3].copy() for p in res.poses[1:])
            et, er = pose_error(pose, goal)
            records.append({"reference": k, "goal_xy_m": [float(goal[0, 3]), float(goal[1, 3])],
                            "error_at_switch_t_m": et, "error_at_switch_r_deg": er, "iterations": res.iterations,
                            "reason": res.reason})
            if k in (0, len(poses) // 2, len(poses) - 1):
                overlays.append((k, ref, scene.render(pose)))
            if progress:
                progress(k + 1, len(poses), et)
            if res.status not in (Status.AT_REST, Status.ITERATION_LIMIT):
                break  # the gantry stopped or the law failed
    finally:
        scene.close()
    learned = np.array([p[:3, 3] for p in poses])
    traj = np.array(trajectory)
    dist = _distance_to_polyline(traj[:, :2], learned[:, :2])
    final_t, final_r = records[-1]["error_at_switch_t_m"], records[-1]["error_at_switch_r_deg"]
    completed = len(records) == len(poses)
    return {
        "converged": bool(completed and final_t < cfg.tol_t and final_r < cfg.tol_r),
        "references": len(poses), "completed_references": len(records),
        "final_error_t_m": final_t, "final_error_r_deg": final_r,
        "mean_path_distance_m": float(dist.mean()), "max_path_distance_m": float(dist.max()),
        "mean_error_at_switch_m": float(np.mean([r["error_at_switch_t_m"] for r in records])),
        "per_reference": records,
        "config": {k: (v if not isinstance(v, np.ndarray) else "<array>") for k, v in asdict(cfg).items()},
        "trajectory": traj.tolist(), "learned": learned.tolist(), "_overlays": overlays,
    }


def _distance_to_polyline(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    a, b = poly[:-1], poly[1:]
    ab = b - a
    denom = np.maximum((ab * ab).sum(1), 1e-18)
    out = np.full(len(points), np.inf)
    for i in range(len(a)):
        t = np.clip(((points - a[i]) @ ab[i]) / denom[i], 0.0, 1.0)
        out = np.minimum(out, np.linalg.norm(points - (a[i] + t[:, None] * ab[i]), axis=1))
    return out


def write_navigation(summary: dict, out_dir) -> Path:
    out = Path(out_dir)
    data = {k: v for k, v in summary.items() if not k.startswith("_")}
    (out / "result.json").write_text(json.dumps(data, indent=2) + "\n")
    return out / "result.json"
