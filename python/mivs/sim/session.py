"""A task's scene, whatever renders it: the planar renderer or the MuJoCo gantry.

``task_scene(task, texture, camera)`` returns an object with ``reference(w_T_cd)``,
``depth(w_T_cd)``, ``start(w_T_c0) -> pose``, ``render(pose)``, ``move(pose, v, dt) ->
pose`` and ``close()``: what ``run_task`` and navigation drive. ``task`` is a
TaskConfig (its renderer, size, background, perturbation, seed, scene, fovy, width_m).
"""

from __future__ import annotations

import numpy as np

from ..geometry import _expm
from ..servo import TaskStopped
from .common import NOISE_SIGMA, SPLIT_SHADOW, WORKSPACE
from .planar import PlanarScene

__all__ = ["WORKSPACE", "task_scene"]


class PlanarSession:
    """Planar renderer with the image-level perturbations it supports."""

    def __init__(self, cfg, texture, camera):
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
        return pose @ _expm(v * dt)  # the servo loop checked v dt finite

    def close(self):
        pass


class MujocoSession:
    """The MuJoCo gantry: velocity-controlled, perturbations advance with task time."""

    def __init__(self, cfg, texture, camera):
        from .mujoco_scene import GantryScene

        self.cfg = cfg
        self.scene = GantryScene(texture, cfg.width_m, fovy=cfg.fovy, size=cfg.size, scene=cfg.scene,
                                 background=cfg.background, perturb=cfg.perturb, seed=cfg.seed)

    def reference(self, w_T_cd):
        from .mujoco_scene import JointLimitError

        try:
            return self.scene.render(w_T_cd)
        except JointLimitError as exc:
            raise ValueError(f"distance: the desired pose is outside the gantry ({exc})") from None

    def depth(self, w_T_cd):
        d = self.scene.depth(w_T_cd)
        return np.where(d < 0.99 * self.scene.model.vis.map.zfar * self.scene.model.stat.extent, d, np.inf)

    def start(self, w_T_c0):
        from .mujoco_scene import JointLimitError

        try:
            self.scene.set_pose(w_T_c0)
        except JointLimitError as exc:
            raise ValueError(f"start: {exc}") from None
        self.scene.start_task()
        return self.scene.pose()

    def render(self, pose):
        return self.scene.render()

    def move(self, pose, v, dt):
        from .mujoco_scene import JointLimitError

        try:
            self.scene.apply_twist(v, dt)
        except JointLimitError as exc:
            raise TaskStopped(str(exc), pose=self.scene.pose()) from None
        self.scene.advance(dt)
        return self.scene.pose()

    def close(self):
        self.scene.close()


def task_scene(cfg, texture, camera):
    """The scene of a task for its renderer (``cfg.renderer``: "planar" or "mujoco")."""
    return (MujocoSession if cfg.renderer == "mujoco" else PlanarSession)(cfg, texture, camera)
