"""Positioning tasks: one scene, one control law, one start pose, and their outputs.

``run_task`` is what ``mivs servo`` and ``mivs demo`` run; scripts and
notebooks call it directly. Scene parameters the paper leaves open are set in
``TaskConfig`` and written to every result file.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np

from ._validate import as_bins, as_choice, as_positive
from .baselines import SIMULATED_CONTRAST, SIMULATED_TILTS, HybridServo, SiftServo
from .camera import CameraIntrinsics
from .geometry import expm_twist, pose_error, pose_from_offset
from .global_mi import GlobalMIServo
from .mi import AdaptiveGainServo, CoarseToFineServo, MIServo, coarse_to_fine_sigmas
from .photometric import PhotometricServo
from .servo import Safety, ServoResult, StopRule, TaskStopped, servo_loop, trajectory_metrics
from .sim.common import DRAPE_RELIEF, NOISE_SIGMA, SPLIT_SHADOW
from .sim.planar import PlanarScene, fronto_parallel_pose, visible_fraction
from .textures import MULTIMODAL, TEXTURES, load_image, load_texture

__all__ = ["METHODS", "PAPER_TASKS", "RENDERERS", "TaskConfig", "TaskOutcome", "check_task", "parse_start", "run_task"]

METHODS = ("mi", "ssd", "sift", "hybrid", "mi-depth", "mi-adapt", "mi-hybrid", "mi-global")
#: The options of the ``ssd`` law (``as_printed``: none, [CM11]): ViSP's 10-pixel border and its
#: damping 0.01 for 90 iterations then 1e-4, and the 5x5 prefilter in place of its 7-tap
#: derivative filter (both smooth the image gradients; measured in docs/results.md).
SSD_CHOICES = {"prefilter": True, "border": 10, "mu_final": 1e-4, "mu_switch": 90}
RENDERERS = ("mujoco", "planar")
#: What the camera sees beyond the texture: its mean grey level, or black.
BACKGROUNDS = ("mean", "black")
SCENES = ("plane", "drape")
PERTURBATIONS = ("none", "lights", "spotlight", "split", "occlusion", "noise")
#: Perturbations and scenes the planar renderer can show; the others need MuJoCo.
PLANAR_PERTURBATIONS = ("none", "split", "noise")
#: Where the camera centre may go (m): the gantry's range (mivs.sim.mujoco_scene.JOINT_RANGES).
WORKSPACE = ((-3.0, 3.0), (-3.0, 3.0), (0.1, 3.5))
#: MI below this fraction of MI(I*, I*) means the images no longer share information.
MI_COLLAPSE = 0.01


def parse_start(text) -> tuple[float, ...]:
    """'tx ty tz rx ry rz' (m, deg) -> 6 floats; raises ValueError naming --start."""
    if isinstance(text, str):
        parts = text.replace(",", " ").split()
    else:
        parts = list(text)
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
    c = np.asarray(position, dtype=float)
    z = np.array([target[0], target[1], 0.0]) - c
    z /= np.linalg.norm(z)
    x = np.cross([0.0, -1.0, 0.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    a = math.radians(rz_deg)
    rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    w_T_c = np.eye(4)
    w_T_c[:3, :3] = np.stack([x, y, z], axis=1) @ rz
    w_T_c[:3, 3] = c
    cd_T_c = np.linalg.inv(fronto_parallel_pose(distance) if w_T_cd is None else w_T_cd) @ w_T_c
    rvec = cv2.Rodrigues(cd_T_c[:3, :3])[0].ravel()
    return tuple(float(v) for v in np.concatenate([cd_T_c[:3, 3], np.degrees(rvec)]))


#: Start offsets of the Section V-A tasks, chosen to have the paper's initial
#: errors with the camera looking at (or near) the target centre (docs/results.md).
PAPER_TASKS = {
    "nominal": look_at_start(1.0, (0.12, -0.12, 1.05), 8.0),
    "lights": look_at_start(1.0, (-0.10, 0.12, 1.06), 12.0),
    "spotlight": look_at_start(1.0, (0.25, 0.22, 1.12), 16.0),
    "occlusion": look_at_start(1.0, (-0.24, -0.22, 1.12), -18.0),
    "drape": look_at_start(1.0, (0.20, -0.15, 1.12), 18.0),
}


@dataclass
class TaskConfig:
    """One positioning task. Lengths in m, angles in deg, times in s."""

    method: str = "mi"
    texture: object = "coffee"  # a shipped texture name, an image path, or an array
    # the texture the desired image is rendered from, on the same plane at the desired pose (a
    # multimodal task: a map as the reference, a satellite image as the scene); None: ``texture``
    reference_texture: object = None
    start: tuple = PAPER_TASKS["nominal"]
    scene: str = "plane"
    perturb: str = "none"
    renderer: str = "mujoco"
    max_iter: int = 1500
    width_m: float = 2.4  # metric width of the texture
    distance: float = 1.0  # desired camera height above the surface (mean height for the drape)
    tilt: float = 0.0  # desired camera turned about its x axis (deg): the plane seen obliquely
    fovy: float = 60.0
    size: tuple = (320, 240)
    gain: float = 20.0  # lambda (1/s); with dt = 0.04 s each step is 0.8 of the Newton step
    dt: float = 0.04  # control period (s)
    bins: int = 8
    as_printed: bool = False  # the laws as printed: MI with one 5x5 prefilter, undamped, L_MI to 0; SSD as [CM11]
    debias: bool | None = None  # regulate L_MI - L_MI(I*); None: the law's default (ours on, printed off)
    background: str = "mean"  # what the camera sees beyond the texture (planar renderer and MuJoCo)
    law_options: dict = field(default_factory=dict)  # further options of the MI law (CoarseToFineServo)
    mu: float = 0.01  # Levenberg-Marquardt damping of the SSD law
    seed: int = 0
    tol_t: float = 1e-2  # success: final pose error below 1 cm and 1 deg (the loose criterion
    tol_r: float = 1.0  # of later work); the final error itself is always reported
    rest_t: float = 1e-6  # at rest: per-iteration motion below these for `patience` iterations
    rest_r: float = 1e-4
    patience: int = 10
    # fail ("diverged") once the translation error exceeds diverge_factor x the initial error, translation
    # plus rotation at the desired distance (so a pure turn has a bound too), + diverge_margin
    diverge_factor: float = 3.0
    diverge_margin: float = 0.1  # m
    stall_window: int = 0  # iterations; > 0: stop when the error falls by < stall_progress in them
    stall_progress: float = 0.01
    max_linear: float = 0.5  # velocity saturation (m/s, rad/s), applied by scaling the twist
    max_angular: float = 1.0

    def validate(self) -> TaskConfig:
        as_choice(self.method, "method", METHODS)
        as_choice(self.scene, "scene", SCENES)
        as_choice(self.perturb, "perturb", PERTURBATIONS)
        as_choice(self.renderer, "renderer", RENDERERS)
        as_choice(self.background, "background", BACKGROUNDS)
        self.start = parse_start(self.start)
        if self.renderer == "planar" and (self.scene != "plane" or self.perturb not in PLANAR_PERTURBATIONS):
            raise ValueError(f"renderer: the planar renderer shows scene 'plane' with perturb in "
                             f"{PLANAR_PERTURBATIONS}; use --renderer mujoco for scene={self.scene!r}, "
                             f"perturb={self.perturb!r}")
        if isinstance(self.max_iter, bool) or int(self.max_iter) != self.max_iter or self.max_iter < 1:
            raise ValueError(f"max_iter: expected a positive integer, got {self.max_iter!r}")
        for name in ("width_m", "distance", "gain", "dt", "max_linear", "max_angular", "diverge_margin"):
            as_positive(getattr(self, name), name)
        as_bins(self.bins)
        if not (np.isfinite(self.tilt) and abs(self.tilt) <= 60.0):
            raise ValueError(f"tilt: expected an angle within [-60, 60] deg, got {self.tilt}")
        return self

    def texture_image(self) -> np.ndarray:
        return _texture_array(self.texture, "texture")

    def reference_texture_image(self) -> np.ndarray | None:
        return None if self.reference_texture is None else _texture_array(self.reference_texture, "reference_texture")

    def describe(self) -> dict:
        d = asdict(self)
        for key in ("texture", "reference_texture"):
            value = getattr(self, key)
            d[key] = "<array>" if isinstance(value, np.ndarray) else None if value is None else str(value)
        d["start"] = list(self.start)
        d["size"] = list(self.size)
        return d


def _texture_array(texture, name: str) -> np.ndarray:
    if isinstance(texture, np.ndarray):
        return texture
    p = Path(str(texture))
    if not p.exists() and str(texture) in TEXTURES + MULTIMODAL:
        return load_texture(str(texture))
    return load_image(p, name)


@dataclass
class TaskOutcome:
    """A finished task: the loop's record, key images and the summary of result.json."""

    config: TaskConfig
    result: ServoResult
    w_T_cd: np.ndarray
    camera: CameraIntrinsics
    desired: np.ndarray
    initial: np.ndarray
    final: np.ndarray
    initial_visible: float
    summary: dict = field(default_factory=dict)


class _PlanarTask:
    """Planar renderer with the image-level perturbations it supports."""

    def __init__(self, cfg: TaskConfig, texture, camera):
        self.cfg, self.camera = cfg, camera
        self.scene = PlanarScene(texture, cfg.width_m, camera, size=cfg.size, background=cfg.background)
        self.task_scene = self.scene
        self.rng = np.random.default_rng(cfg.seed)
        self.started = False

    def reference(self, w_T_cd):
        return self.scene.render(w_T_cd)

    def depth(self, w_T_cd):
        return self.scene.depth(w_T_cd)

    def start(self, w_T_c0):
        self.started = True
        if self.cfg.perturb == "split":
            tex = self.scene.texture.copy()
            tex[:, tex.shape[1] // 2 :] *= SPLIT_SHADOW
            self.task_scene = PlanarScene(tex, self.cfg.width_m, self.camera, size=self.cfg.size,
                                          background=self.scene.background)  # the wall is not shaded
        return np.array(w_T_c0, dtype=float)

    def render(self, pose):
        img = self.task_scene.render(pose)
        if self.cfg.perturb == "noise" and self.started:
            img = np.clip(img + self.rng.normal(0.0, NOISE_SIGMA, img.shape), 0.0, 255.0)
        return img

    def move(self, pose, v, dt):
        return pose @ expm_twist(v * dt)

    def close(self):
        pass


class _MujocoTask:
    """The MuJoCo gantry: velocity-controlled, perturbations advance with task time."""

    def __init__(self, cfg: TaskConfig, texture, camera):
        from .sim.mujoco_scene import GantryScene

        self.cfg = cfg
        self.scene = GantryScene(texture, cfg.width_m, fovy=cfg.fovy, size=cfg.size, scene=cfg.scene,
                                 background=cfg.background,
                                 perturb=cfg.perturb, seed=cfg.seed)

    def reference(self, w_T_cd):
        from .sim.mujoco_scene import JointLimitError

        try:
            return self.scene.render(w_T_cd)
        except JointLimitError as exc:
            raise ValueError(f"distance: the desired pose is outside the gantry ({exc})") from None

    def depth(self, w_T_cd):
        d = self.scene.depth(w_T_cd)
        return np.where(d < 0.99 * self.scene.model.vis.map.zfar * self.scene.model.stat.extent, d, np.inf)

    def start(self, w_T_c0):
        from .sim.mujoco_scene import JointLimitError

        try:
            self.scene.set_pose(w_T_c0)
        except JointLimitError as exc:
            raise ValueError(f"start: {exc}") from None
        self.scene.start_task()
        return self.scene.pose()

    def render(self, pose):
        return self.scene.render()

    def move(self, pose, v, dt):
        from .sim.mujoco_scene import JointLimitError

        try:
            self.scene.apply_twist(v, dt)
        except JointLimitError as exc:
            raise TaskStopped(str(exc), pose=self.scene.pose()) from None
        self.scene.advance(dt)
        return self.scene.pose()

    def close(self):
        self.scene.close()


def task_scene(cfg: TaskConfig, texture, camera):
    """The scene of a task for its renderer: reference(), depth(), start(), render(), move(), close()."""
    return (_MujocoTask if cfg.renderer == "mujoco" else _PlanarTask)(cfg, texture, camera)


def _mi_collapse(law):
    """The `check` of the MI laws: fail once MI drops below MI_COLLAPSE x MI(I*, I*) at the
    paper's prefilter width. A coarse level of CoarseToFineServo is not checked: its own
    MI(I*, I*) can be a hundredth of the fine one's, and far from the goal its ratio
    drops below MI_COLLAPSE on views that it brings back."""

    def check(image, v, mi):
        if not getattr(law, "at_finest_level", True):
            return None
        floor = MI_COLLAPSE * law.reference_mutual_information
        return f"MI collapse (MI = {mi:.4f} < {floor:.4f})" if mi < floor else None

    return check


def _mi_collapse_once_switched(law, mi_stage):
    """MI's own failure rule for a law that hands over to ``mi_stage`` (``law.switch_iteration``
    set): checked once MI drives the camera."""
    collapse = _mi_collapse(mi_stage)

    def check(image, v, mi):
        return None if law.switch_iteration is None else collapse(image, v, mi)

    return check


def _constant_depth(cfg: TaskConfig) -> float:
    """The constant Z of the laws: the depth of the surface at the image centre."""
    return cfg.distance / math.cos(math.radians(cfg.tilt))


#: Histogram bins of the MI law when the reference comes from another texture (as navigation).
MULTIMODAL_BINS = 16


def mi_law(cfg: TaskConfig, reference, camera, depth=None):
    """The MI law of the task's MI methods: ``CoarseToFineServo`` (eq. 21 with the choices
    of mivs), or with ``as_printed`` the paper's single-level ``MIServo``. Across modalities
    (``reference_texture``), one level at the paper's prefilter with MULTIMODAL_BINS bins,
    regulating L_MI itself, under the adaptive gain of ``mi-adapt`` (docs/math.md)."""
    depth = _constant_depth(cfg) if depth is None else depth
    if cfg.reference_texture is not None and not cfg.as_printed:
        return AdaptiveGainServo(MIServo(reference, camera, depth=depth, bins=MULTIMODAL_BINS, gain=cfg.gain,
                                         debias=bool(cfg.debias), **cfg.law_options))
    if cfg.as_printed:
        return MIServo(reference, camera, depth=depth, bins=cfg.bins, gain=cfg.gain, debias=bool(cfg.debias),
                       **cfg.law_options)
    options = {"sigmas": coarse_to_fine_sigmas(cfg.size[0]), **cfg.law_options}
    return CoarseToFineServo(reference, camera, depth=depth, gain=cfg.gain, bins=cfg.bins,
                             debias=True if cfg.debias is None else cfg.debias, **options)


def _law(cfg: TaskConfig, reference, camera, depth_map=None):
    if cfg.method in ("mi", "mi-depth", "mi-adapt"):
        law = mi_law(cfg, reference, camera, depth_map if cfg.method == "mi-depth" else None)
        if cfg.method == "mi-adapt" and not isinstance(law, AdaptiveGainServo):  # multimodal: adaptive already
            law = AdaptiveGainServo(law)
        return law, law.mutual_information, _mi_collapse(law)
    if cfg.method == "ssd":
        law = PhotometricServo(reference, camera, depth=_constant_depth(cfg), gain=cfg.gain, mu=cfg.mu,
                               **({} if cfg.as_printed else SSD_CHOICES))
        return law, law.cost, None
    if cfg.method == "mi-global":
        law = GlobalMIServo(reference, camera, depth=_constant_depth(cfg), gain=cfg.gain, bins=cfg.bins,
                            fine=mi_law(cfg, reference, camera), dt=cfg.dt, max_linear=cfg.max_linear,
                            max_angular=cfg.max_angular)
        return law, law.cost, _mi_collapse_once_switched(law, law.fine)
    if cfg.method == "sift":
        law = SiftServo(reference, camera, depth=_constant_depth(cfg), gain=cfg.gain)
        return law, law.cost, None
    law = HybridServo(reference, camera, depth=_constant_depth(cfg), gain=cfg.gain,
                      mi=mi_law(cfg, reference, camera),
                      **({"fallback": True, "tilts": SIMULATED_TILTS, "contrast": SIMULATED_CONTRAST}
                         if cfg.method == "mi-hybrid" else {}))
    if cfg.method == "hybrid":
        return law, law.cost, None
    return law, law.cost, _mi_collapse_once_switched(law, law.mi)


def divergence_bound(cfg: TaskConfig, error_t: float, error_r_deg: float) -> float:
    """The translation error (m) beyond which a task has diverged: diverge_factor x the
    initial error, its rotation counted as the arc it sweeps at the desired distance
    (a pure turn about the optical axis has room to detour), + diverge_margin."""
    return cfg.diverge_factor * (error_t + cfg.distance * math.radians(error_r_deg)) + cfg.diverge_margin


def _filled(depth: np.ndarray) -> np.ndarray:
    """A depth map with the pixels that see nothing set to the farthest finite depth."""
    finite = np.isfinite(depth) & (depth > 0)
    if not finite.any():
        raise ValueError("depth: the desired view sees no surface")
    return np.where(finite, depth, depth[finite].max())


def _prepare(cfg: TaskConfig):
    cfg.validate()
    texture = cfg.texture_image()
    cfg.reference_texture_image()  # an unreadable reference texture is refused before the task starts
    camera = CameraIntrinsics.from_fovy(cfg.fovy, *cfg.size)
    w_T_cd = desired_pose(cfg.distance, cfg.tilt, cfg.scene)
    w_T_c0 = pose_from_offset(w_T_cd, cfg.start)
    visible = visible_fraction(camera, cfg.size, w_T_c0, w_T_cd)
    if visible == 0.0:
        raise ValueError("start: the desired view is not visible at all from this start pose")
    return texture, camera, w_T_cd, w_T_c0, visible


def _desired_image(cfg: TaskConfig, sim, camera, w_T_cd) -> np.ndarray:
    """The desired image: the task's scene at w_T_cd, or with ``reference_texture`` that
    texture in its place (the same renderer, plane and background rule)."""
    if cfg.reference_texture is None:
        return sim.reference(w_T_cd)
    other = task_scene(cfg, cfg.reference_texture_image(), camera)
    try:
        return other.reference(w_T_cd)
    finally:
        other.close()


def check_task(cfg: TaskConfig) -> None:
    """Raises ValueError for what would stop ``run_task`` before it starts."""
    _prepare(cfg)


def run_task(cfg: TaskConfig, progress=None, on_frame=None) -> TaskOutcome:
    """Runs one positioning task.

    Raises
    ------
    ValueError
        Bad configuration, unreadable texture, a start from which the desired
        view is not visible at all, or a pose outside the gantry.
    """
    texture, camera, w_T_cd, w_T_c0, visible = _prepare(cfg)
    sim = task_scene(cfg, texture, camera)
    try:
        desired = _desired_image(cfg, sim, camera, w_T_cd)
        depth_map = _filled(sim.depth(w_T_cd)) if cfg.method == "mi-depth" else None
        law, cost, check = _law(cfg, desired, camera, depth_map)
        pose0 = sim.start(w_T_c0)
        frames = {}

        def render(pose):
            img = sim.render(pose)
            frames.setdefault("initial", img)
            frames["final"] = img
            if on_frame is not None:
                on_frame(img, desired)
            return img

        et0, er0 = pose_error(pose0, w_T_cd)
        stop = StopRule(max_iter=cfg.max_iter, tol_t=cfg.tol_t, tol_r=cfg.tol_r, stop_on_success=False,
                        rest_t=cfg.rest_t, rest_r=cfg.rest_r, patience=cfg.patience,
                        max_error_t=divergence_bound(cfg, et0, er0), stall_window=cfg.stall_window,
                        stall_progress=cfg.stall_progress)
        safety = Safety(max_linear=cfg.max_linear, max_angular=cfg.max_angular, workspace=WORKSPACE)
        res = servo_loop(render, law, pose0, w_T_cd, dt=cfg.dt, stop=stop, move=sim.move, cost=cost,
                         check=check, progress=progress, safety=safety)
        if getattr(law, "switch_iteration", None) is not None:
            res.events["switch_iteration"] = law.switch_iteration
            res.events["switch_reason"] = law.switch_reason
        if isinstance(law, GlobalMIServo):
            res.events["global_search_s"] = law.registration_s
            res.events["global_search_evaluations"] = law.registration_evaluations
            res.events["mi_evaluations"] = law.evaluations
        if getattr(law, "switch_iterations", None):
            res.events["switch_iterations"] = list(law.switch_iterations)
            res.events["switch_rules"] = list(law.switch_rules)
        final = sim.render(res.poses[-1])
    finally:
        sim.close()
    out = TaskOutcome(cfg, res, w_T_cd, camera, desired, frames.get("initial", final), final, visible)
    out.summary = summarize(out)
    return out


def summarize(out: TaskOutcome) -> dict:
    res = out.result
    et0, er0 = res.initial_error
    et, er = res.final_error
    centres = np.array([p[:3, 3] for p in res.poses])
    length, integral = trajectory_metrics(centres, out.w_T_cd[:3, 3])
    return {
        "method": out.config.method,
        "converged": bool(res.converged),
        "reason": res.reason,
        "iterations": res.iterations,
        "initial_error_t_m": et0,
        "initial_error_r_deg": er0,
        "final_error_t_m": et,
        "final_error_r_deg": er,
        "path_length_m": length,
        "geodesic_integral_m2": integral,
        "ms_per_iteration_render": float(np.mean(res.ms_render)) if res.ms_render else 0.0,
        "ms_per_iteration_kernel": float(np.mean(res.ms_kernel)) if res.ms_kernel else 0.0,
        "initial_visible_fraction": out.initial_visible,
        "events": res.events,
        "config": out.config.describe(),
    }


def write_summary(out: TaskOutcome, directory) -> Path:
    """result.json: the summary, and the per-iteration history that `mivs figures --from` plots."""
    from .plots import history

    path = Path(directory) / "result.json"
    path.write_text(json.dumps({**out.summary, "history": history(out)}, indent=2) + "\n")
    return path


def error_image(image, reference) -> np.ndarray:
    """128 + (I - I*) / 2 as uint8: grey where the images agree."""
    return np.clip(128.0 + 0.5 * (np.asarray(image, float) - reference), 0, 255).astype(np.uint8)


def final_pose_error(out: TaskOutcome) -> tuple[float, float]:
    return pose_error(out.result.poses[-1], out.w_T_cd)


def run_comparison(cfg: TaskConfig, methods=METHODS, progress=None) -> list[TaskOutcome]:
    """The same task (scene, perturbation, start) with each method [DM11, Sec. VI-B]."""
    outcomes = []
    for method in methods:
        c = TaskConfig(**{**cfg.__dict__, "method": method})
        outcomes.append(run_task(c, progress=progress))
    return outcomes


SUMMARY_KEYS = ("converged", "reason", "iterations", "final_error_t_m", "final_error_r_deg", "path_length_m",
                "geodesic_integral_m2")


def comparison_table(outcomes) -> str:
    """summary.md: one row per method."""
    lines = ["| method | converged | reason | iterations | final error (mm) | final error (deg) | "
             "path length (m) | geodesic integral (m^2) |", "|---|---|---|---|---|---|---|---|"]
    for o in outcomes:
        s = o.summary
        switch = s["events"].get("switch_iteration")
        name = s["method"] + (f" (switch at {switch})" if switch else "")
        lines.append(f"| {name} | {'yes' if s['converged'] else 'no'} | {s['reason']} | {s['iterations']} | "
                     f"{s['final_error_t_m'] * 1e3:.3f} | {s['final_error_r_deg']:.3f} | {s['path_length_m']:.3f} | "
                     f"{s['geodesic_integral_m2']:.4f} |")
    return "\n".join(lines) + "\n"


def write_comparison(outcomes, directory) -> None:
    d = Path(directory)
    summary = {o.summary["method"]: {k: o.summary[k] for k in (*SUMMARY_KEYS, "events")} for o in outcomes}
    summary["config"] = {k: v for k, v in outcomes[0].summary["config"].items() if k != "method"}
    (d / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (d / "summary.md").write_text(comparison_table(outcomes))
