"""Positioning tasks: one scene, one control law, one start pose, and their summary.

``run_task`` is what ``mivs servo`` and ``mivs demo`` run; scripts and notebooks call
it directly (``mivs.report.run_to`` also writes the outputs ``mivs servo`` writes).
Scene parameters the paper leaves open are set in ``TaskConfig`` and written to every
result file. The laws come from the registry (``mivs.laws``), the starts from
``mivs.protocol``, the scenes from ``mivs.sim.session``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from . import laws
from ._validate import as_bins, as_choice, as_flag, as_image_size, as_nonnegative, as_positive, as_real, as_seed
from .camera import CameraIntrinsics
from .geometry import pose_error, pose_from_offset
from .protocol import PAPER_TASKS, desired_pose, parse_start
from .servo import Safety, ServoResult, StopRule, servo_loop, trajectory_metrics
from .sim.common import BACKGROUNDS, PERTURBATIONS, PLANAR_PERTURBATIONS, SCENES, WORKSPACE
from .sim.planar import visible_fraction
from .sim.session import task_scene
from .textures import MULTIMODAL, TEXTURES, load_image, load_texture

__all__ = ["PAPER_TASKS", "RENDERERS", "TASK_SAFETY", "TASK_STOP", "TaskConfig", "TaskOutcome", "TaskSummary",
           "check_reference", "check_task", "run_comparison", "run_task", "task_stop"]

RENDERERS = ("mujoco", "planar")
#: When a task stops: success within 1 cm and 1 deg (the loose criterion of later work; the
#: final error itself is always reported), at rest once it moves < 1 um and 1e-4 deg per
#: iteration for 10 iterations; no stall rule. ``max_error_t`` is set per task (divergence_bound).
TASK_STOP = StopRule(max_iter=1500, tol_t=1e-2, tol_r=1.0, stop_on_success=False, rest_t=1e-6, rest_r=1e-4,
                     patience=10, stall_window=0, stall_progress=0.01)
#: What the loop enforces: the twist scaled down to 0.5 m/s and 1 rad/s, the camera inside the gantry.
TASK_SAFETY = Safety(max_linear=0.5, max_angular=1.0, workspace=WORKSPACE)


def task_stop(**changes) -> StopRule:
    """TASK_STOP with ``changes`` (e.g. ``task_stop(max_iter=300)``)."""
    return replace(TASK_STOP, **changes)


@dataclass
class TaskConfig:
    """One positioning task. Lengths in m, angles in deg, times in s."""

    method: str = "mi"  # a name of the registry (mivs.laws.names())
    texture: object = "coffee"  # a shipped texture name, an image path, or an array
    # the texture the desired image is rendered from, on the same plane at the desired pose (a
    # multimodal task: a map as the reference, a satellite image as the scene); None: ``texture``
    reference_texture: object = None
    start: tuple = PAPER_TASKS["nominal"]
    scene: str = "plane"
    perturb: str = "none"
    renderer: str = "mujoco"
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
    # further options of the MI law: prefilter_sigma (the finest level's), hessian, and those of CoarseToFineServo
    law_options: dict = field(default_factory=dict)
    mu: float = 0.01  # Levenberg-Marquardt damping of the SSD law
    seed: int = 0
    stop: StopRule = TASK_STOP
    # fail ("diverged") once the translation error exceeds diverge_factor x the initial error, translation
    # plus rotation at the desired distance (so a pure turn has a bound too), + diverge_margin
    diverge_factor: float = 3.0
    diverge_margin: float = 0.1  # m
    safety: Safety = TASK_SAFETY

    @property
    def depth(self) -> float:
        """The constant Z of the laws: the depth of the surface at the image centre."""
        return self.distance / math.cos(math.radians(self.tilt))

    def validate(self) -> TaskConfig:
        laws.check_options(laws.get(self.method), self.law_options, single_level=laws.single_level(self))
        as_choice(self.scene, "scene", SCENES)
        as_choice(self.perturb, "perturb", PERTURBATIONS)
        as_choice(self.renderer, "renderer", RENDERERS)
        as_choice(self.background, "background", BACKGROUNDS)
        self.start = parse_start(self.start)
        if self.renderer == "planar" and (self.scene != "plane" or self.perturb not in PLANAR_PERTURBATIONS):
            raise ValueError(f"renderer: the planar renderer shows scene 'plane' with perturb in "
                             f"{PLANAR_PERTURBATIONS}; use --renderer mujoco for scene={self.scene!r}, "
                             f"perturb={self.perturb!r}")
        if not isinstance(self.stop, StopRule):
            raise ValueError(f"stop: expected a StopRule (e.g. task_stop(max_iter=300)), got {self.stop!r}")
        if not isinstance(self.safety, Safety):
            raise ValueError(f"safety: expected a Safety, got {self.safety!r}")
        for name in ("width_m", "distance", "gain", "dt", "diverge_margin", "diverge_factor"):
            as_positive(getattr(self, name), name)
        as_bins(self.bins)
        as_seed(self.seed)
        as_image_size(self.size)
        as_flag(self.as_printed, "as_printed")
        if self.debias is not None:
            as_flag(self.debias, "debias")
        if not 0.0 < as_real(self.fovy, "fovy", "an angle in (0, 180) deg") < 180.0:
            raise ValueError(f"fovy: expected an angle in (0, 180) deg, got {self.fovy}")
        as_nonnegative(self.mu, "mu")
        if not (np.isfinite(as_real(self.tilt, "tilt", "an angle in degrees")) and abs(self.tilt) <= 60.0):
            raise ValueError(f"tilt: expected an angle within [-60, 60] deg, got {self.tilt}")
        return self

    def texture_image(self) -> np.ndarray:
        return _texture_array(self.texture, "texture")

    def reference_texture_image(self) -> np.ndarray | None:
        return None if self.reference_texture is None else _texture_array(self.reference_texture, "reference_texture")

    def describe(self) -> dict:
        """The JSON of the task (result.json's "config"): every field, the stop rule's and the
        speed limits flattened in (the workspace is the gantry's)."""
        d = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "stop":
                d.update({k: getattr(value, k) for k in STOP_KEYS})
            elif f.name == "safety":
                d.update({k: getattr(value, k) for k in ("max_linear", "max_angular")})
            elif f.name in ("texture", "reference_texture"):
                d[f.name] = "<array>" if isinstance(value, np.ndarray) else None if value is None else str(value)
            elif isinstance(value, tuple):
                d[f.name] = list(value)
            else:
                d[f.name] = dict(value) if isinstance(value, dict) else value
        return d


#: The stop rule's settings a task records (the rest are fixed or set per task).
STOP_KEYS = ("max_iter", "tol_t", "tol_r", "rest_t", "rest_r", "patience", "stall_window", "stall_progress")


def _texture_array(texture, name: str) -> np.ndarray:
    if isinstance(texture, np.ndarray):
        return texture
    p = Path(str(texture))
    if not p.exists() and str(texture) in TEXTURES + MULTIMODAL:
        return load_texture(str(texture))
    return load_image(p, name)


@dataclass
class TaskSummary:
    """What result.json records of a finished task (``to_dict``; ``mivs.report`` adds the history)."""

    method: str
    converged: bool
    reason: str
    iterations: int
    initial_error_t_m: float
    initial_error_r_deg: float
    final_error_t_m: float
    final_error_r_deg: float
    path_length_m: float
    geodesic_integral_m2: float
    ms_per_iteration_render: float
    ms_per_iteration_kernel: float
    initial_visible_fraction: float
    events: dict
    config: dict

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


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
    summary: TaskSummary | None = None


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


def check_fields(options, name: str, taken=frozenset(), by: str = "the sweep") -> None:
    """Raises ValueError unless ``options`` is a dict of TaskConfig fields, none in ``taken`` (set by ``by``)."""
    if not isinstance(options, dict):
        raise ValueError(f"{name}: expected a dict of TaskConfig fields, got {options!r}")
    if set(options) & set(taken):
        raise ValueError(f"{name}: {sorted(set(options) & set(taken))} are set by {by} itself, not extra fields")
    unknown = sorted(set(options) - {f.name for f in fields(TaskConfig)})
    if unknown:
        raise ValueError(f"{name}: {unknown} are not TaskConfig fields")


def check_task(cfg: TaskConfig) -> None:
    """Raises ValueError for what would stop ``run_task`` before it starts."""
    _prepare(cfg)


def _law(cfg: TaskConfig, sim, camera, w_T_cd):
    """The desired image and the task's law built on it (ValueError where the law refuses it)."""
    desired = _desired_image(cfg, sim, camera, w_T_cd)
    depth_map = _filled(sim.depth(w_T_cd)) if laws.get(cfg.method).needs_depth_map else None
    return desired, laws.build(cfg, desired, camera, depth_map)


def check_reference(cfg: TaskConfig) -> None:
    """Raises the ValueError with which the task's law refuses its desired image (too little
    texture, say): the same whatever the start, so a sweep checks it once, not in every task."""
    texture, camera, w_T_cd, _, _ = _prepare(replace(cfg, start=(0.0,) * 6))
    sim = task_scene(cfg, texture, camera)
    try:
        _law(cfg, sim, camera, w_T_cd)
    finally:
        sim.close()


def run_task(cfg: TaskConfig, progress=None, on_frame=None, on_start=None) -> TaskOutcome:
    """Runs one positioning task; ``on_start()`` once its law is built, before the first step.

    Raises
    ------
    ValueError
        Bad configuration, unreadable texture, a start from which the desired
        view is not visible at all, or a pose outside the gantry.
    """
    texture, camera, w_T_cd, w_T_c0, visible = _prepare(cfg)
    sim = task_scene(cfg, texture, camera)
    try:
        desired, law = _law(cfg, sim, camera, w_T_cd)
        if on_start is not None:
            on_start()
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
        stop = replace(cfg.stop, max_error_t=divergence_bound(cfg, et0, er0))
        res = servo_loop(render, law, pose0, w_T_cd, dt=cfg.dt, stop=stop, move=sim.move, cost=law.cost,
                         check=getattr(law, "failure", None), progress=progress, safety=cfg.safety)
        events = getattr(law, "events", None)
        res.events.update(events() if events is not None else {})
        final = sim.render(res.poses[-1])
    finally:
        sim.close()
    out = TaskOutcome(cfg, res, w_T_cd, camera, desired, frames.get("initial", final), final, visible)
    out.summary = summarize(out)
    return out


def summarize(out: TaskOutcome) -> TaskSummary:
    res = out.result
    et0, er0 = res.initial_error
    et, er = res.final_error
    centres = np.array([p[:3, 3] for p in res.poses])
    length, integral = trajectory_metrics(centres, out.w_T_cd[:3, 3])
    return TaskSummary(
        method=out.config.method, converged=bool(res.converged), reason=res.reason, iterations=res.iterations,
        initial_error_t_m=et0, initial_error_r_deg=er0, final_error_t_m=et, final_error_r_deg=er,
        path_length_m=length, geodesic_integral_m2=integral,
        ms_per_iteration_render=float(np.mean(res.ms_render)) if res.ms_render else 0.0,
        ms_per_iteration_kernel=float(np.mean(res.ms_kernel)) if res.ms_kernel else 0.0,
        initial_visible_fraction=out.initial_visible, events=res.events, config=out.config.describe())


def final_pose_error(out: TaskOutcome) -> tuple[float, float]:
    return pose_error(out.result.poses[-1], out.w_T_cd)


def run_comparison(cfg: TaskConfig, methods=None, progress=None) -> list[TaskOutcome]:
    """The same task (scene, perturbation, start) with each method [DM11, Sec. VI-B]
    (default: every registered method)."""
    return [run_task(replace(cfg, method=m), progress=progress) for m in (methods or laws.names())]
